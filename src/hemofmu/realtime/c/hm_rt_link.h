/* hemofmu real-time runner: the UDP link after the handshake (the layout and policies of
 * realtime/protocol.py and realtime/link.py, which the handshake and the docs' layout table
 * come from; this is the C side of the same DATA exchange). */
#ifndef HM_RT_LINK_H
#define HM_RT_LINK_H

#include <netinet/in.h>
#include <stdint.h>

#define RT_HEADER_SIZE 32
#define RT_VERSION 1
#define RT_MAX_VALUES 64
enum { RT_HELLO = 1, RT_ACCEPT = 2, RT_REFUSE = 3, RT_DATA = 4, RT_BYE = 5 };
#define RT_FLAG_SAFE_STATE 1

/* the counters of realtime/link.py's Counters, in its order */
#define RT_COUNTERS(X) X(sent) X(received) X(malformed) X(foreign) X(out_of_order) X(lost) \
    X(unexpected) X(held) X(missed_deadlines) X(watchdog_trips) X(ignored_after_trip)
enum {
#define RT_COUNTER_ENUM(name) C_##name,
    RT_COUNTERS(RT_COUNTER_ENUM)
#undef RT_COUNTER_ENUM
    RT_NCOUNTERS
};
extern const char *const RT_COUNTER_NAMES[RT_NCOUNTERS];

typedef struct {
    int fd;
    struct sockaddr_in peer;
    int receive_count;        /* values per DATA datagram from the peer */
    int64_t last_sequence;    /* of the last accepted DATA, -1 before */
    uint64_t sequence;        /* of the next DATA sent */
    int peer_stopped;         /* BYE received */
    uint64_t counters[RT_NCOUNTERS];
    int64_t first_period[RT_NCOUNTERS];  /* period of each counter's first event, -1 */
    int64_t period;           /* the period being run (for first_period) */
} rt_link;

/* the newest accepted DATA of one drain */
typedef struct {
    int valid;
    uint64_t sequence, echo;
    int64_t received_ns;
    double values[RT_MAX_VALUES];
} rt_sample;

int64_t rt_now_ns(void);
void rt_link_init(rt_link *link, int fd, const char *host, int port, int receive_count);
void rt_count(rt_link *link, int counter, uint64_t amount);
/* read every datagram waiting (non-blocking), apply the policies; newest accepted DATA in
 * *sample (sample->valid stays as it was if none) */
void rt_drain(rt_link *link, rt_sample *sample);
/* wait until a datagram is readable or timeout_ns has passed */
void rt_wait_readable(const rt_link *link, int64_t timeout_ns);
/* one DATA datagram of n values, stamped now, with the next sequence number */
void rt_send_values(rt_link *link, const double *values, int n, uint8_t flags);
void rt_send_bye(rt_link *link);

#endif
