/* hemofmu real-time runner: the UDP link after the handshake, with the receive policies of
 * realtime/link.py: a datagram from any address but the peer is dropped (foreign), one that
 * breaks the layout or speaks another version is dropped (malformed, never a crash), a DATA
 * datagram whose sequence is not above the last accepted one is dropped (out_of_order), a
 * gap counts the missing sequence numbers as lost. Each counter notes the period of its
 * first event; the runner reports them after the loop (no I/O but the socket in it). */
#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>

#include "hm_rt_link.h"

const char *const RT_COUNTER_NAMES[RT_NCOUNTERS] = {
#define RT_COUNTER_NAME(name) #name,
    RT_COUNTERS(RT_COUNTER_NAME)
#undef RT_COUNTER_NAME
};

static const char MAGIC[4] = {'H', 'M', 'R', 'T'};

int64_t rt_now_ns(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (int64_t)now.tv_sec * 1000000000LL + now.tv_nsec;
}

void rt_link_init(rt_link *link, int fd, const char *host, int port, int receive_count) {
    memset(link, 0, sizeof *link);
    link->fd = fd;
    link->peer.sin_family = AF_INET;
    link->peer.sin_port = htons((uint16_t)port);
    inet_pton(AF_INET, host, &link->peer.sin_addr);
    link->receive_count = receive_count;
    link->last_sequence = -1;
    for (int i = 0; i < RT_NCOUNTERS; i++) link->first_period[i] = -1;
}

void rt_count(rt_link *link, int counter, uint64_t amount) {
    if (link->counters[counter] == 0) link->first_period[counter] = link->period;
    link->counters[counter] += amount;
}

/* little-endian fields (the hosts this runs on are little-endian: protocol.py) */
static uint64_t get_u64(const unsigned char *p) { uint64_t v; memcpy(&v, p, 8); return v; }
static uint16_t get_u16(const unsigned char *p) { uint16_t v; memcpy(&v, p, 2); return v; }

static void put_header(unsigned char *p, uint8_t kind, uint8_t flags, uint64_t sequence,
                       uint64_t stamp, uint64_t echo) {
    uint16_t version = RT_VERSION;
    memcpy(p, MAGIC, 4);
    memcpy(p + 4, &version, 2);
    p[6] = kind;
    p[7] = flags;
    memcpy(p + 8, &sequence, 8);
    memcpy(p + 16, &stamp, 8);
    memcpy(p + 24, &echo, 8);
}

/* one datagram from `from`: the policies; 1 if it is an accepted DATA (in *sample) */
static int accept_datagram(rt_link *link, const unsigned char *d, ssize_t size,
                           const struct sockaddr_in *from, rt_sample *sample) {
    if (from->sin_addr.s_addr != link->peer.sin_addr.s_addr ||
        from->sin_port != link->peer.sin_port) {
        rt_count(link, C_foreign, 1);
        return 0;
    }
    if (size < RT_HEADER_SIZE || memcmp(d, MAGIC, 4) != 0 || d[6] < RT_HELLO ||
        d[6] > RT_BYE || get_u16(d + 4) != RT_VERSION) {
        rt_count(link, C_malformed, 1);
        return 0;
    }
    if (d[6] == RT_BYE) {
        link->peer_stopped = 1;
        return 0;
    }
    if (d[6] != RT_DATA) {
        rt_count(link, C_unexpected, 1);
        return 0;
    }
    int n = link->receive_count;
    if (size != RT_HEADER_SIZE + 8 * (ssize_t)n) {
        rt_count(link, C_malformed, 1);
        return 0;
    }
    double values[RT_MAX_VALUES];
    memcpy(values, d + RT_HEADER_SIZE, 8 * (size_t)n);
    for (int i = 0; i < n; i++)
        if (!isfinite(values[i])) {
            rt_count(link, C_malformed, 1);
            return 0;
        }
    int64_t sequence = (int64_t)get_u64(d + 8);
    if (sequence <= link->last_sequence) {
        rt_count(link, C_out_of_order, 1);
        return 0;
    }
    if (sequence > link->last_sequence + 1)
        rt_count(link, C_lost, (uint64_t)(sequence - link->last_sequence - 1));
    link->last_sequence = sequence;
    link->counters[C_received]++;
    sample->valid = 1;
    sample->sequence = (uint64_t)sequence;
    sample->echo = get_u64(d + 24);
    sample->received_ns = rt_now_ns();
    memcpy(sample->values, values, 8 * (size_t)n);
    return 1;
}

void rt_drain(rt_link *link, rt_sample *sample) {
    unsigned char buffer[65536];
    for (;;) {
        struct sockaddr_in from;
        socklen_t length = sizeof from;
        ssize_t size = recvfrom(link->fd, buffer, sizeof buffer, MSG_DONTWAIT,
                                (struct sockaddr *)&from, &length);
        if (size < 0) {
            if (errno == EINTR) continue;
            return;  /* EAGAIN: nothing more waiting */
        }
        accept_datagram(link, buffer, size, &from, sample);
    }
}

void rt_wait_readable(const rt_link *link, int64_t timeout_ns) {
    struct pollfd fd = {link->fd, POLLIN, 0};
    int ms = timeout_ns > 0 ? (int)((timeout_ns + 999999) / 1000000) : 0;
    poll(&fd, 1, ms);
}

static void send_datagram(rt_link *link, const unsigned char *d, size_t size) {
    sendto(link->fd, d, size, 0, (const struct sockaddr *)&link->peer, sizeof link->peer);
}

void rt_send_values(rt_link *link, const double *values, int n, uint8_t flags) {
    unsigned char d[RT_HEADER_SIZE + 8 * RT_MAX_VALUES];
    put_header(d, RT_DATA, flags, link->sequence++, (uint64_t)rt_now_ns(), 0);
    memcpy(d + RT_HEADER_SIZE, values, 8 * (size_t)n);
    send_datagram(link, d, RT_HEADER_SIZE + 8 * (size_t)n);
    link->counters[C_sent]++;
}

void rt_send_bye(rt_link *link) {
    unsigned char d[RT_HEADER_SIZE];
    put_header(d, RT_BYE, 0, link->sequence, (uint64_t)rt_now_ns(), 0);
    send_datagram(link, d, sizeof d);
}
