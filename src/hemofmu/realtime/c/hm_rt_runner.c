/* hemofmu real-time runner: the paced patient loop of realtime/patient_runner.py in C, so
 * that no interpreter or garbage collector can pause a period (realtime/c_runner.py builds
 * it, does the handshake in Python and hands this program the socket and the agreement).
 *
 * Period k starts at start + k * period (absolute deadlines: clock_nanosleep with
 * TIMER_ABSTIME to `spin_ns` before the start, then a spin on the monotonic clock):
 *   1. (k > 0) drain the socket (the policies of hm_rt_link.c), in lockstep wait for the
 *      answer to period k - 1; the watchdog; set the inputs; fmi2DoStep to t_k = k / rate;
 *   2. get the sent outputs (and the kernel's solver.realtime_bound_hits), send DATA k.
 * Every period is written into a table allocated and touched before the loop and saved
 * after it (the columns of realtime/record.py); SIGINT or SIGTERM ends the loop at the next
 * period. Arguments are key=value (c_runner.py lists them). With `free=FILE` there is no
 * socket and no clock: the inputs are FILE's rows (float64, cycled) and the periods run
 * back to back, to measure the kernel's compute time per period alone.
 */
#include <errno.h>
#include <math.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <time.h>

#include "hm_rt_fmu.h"
#include "hm_rt_link.h"

#define MAX_VRS RT_MAX_VALUES
/* realtime/record.py TIMING_COLUMNS, in order */
enum { T_T, T_WAKE, T_COMPUTE, T_SENT, T_MISSED, T_FRESH, T_ECHO, T_ROUND_TRIP, T_SAFE,
       T_STEP, T_REFRESH, T_BOUNDS, T_CPU, N_TIMING };

typedef struct {
    const char *so, *guid, *resources, *record, *summary, *free_inputs, *peer_host;
    int fd, peer_port, rate, lockstep, priority, split;
    long periods;
    long long watchdog_ns, spin_ns;
    fmi2ValueReference send[MAX_VRS], inputs[MAX_VRS], start_vr[MAX_VRS], stat_vr;
    double start_value[MAX_VRS];
    int n_send, n_inputs, n_start, has_stat;
} rt_config;

static volatile sig_atomic_t stop_signal = 0;

/* this thread's CPU time, ns: a period's compute without the time the scheduler gave others */
static int64_t cpu_ns(void) {
    struct timespec now;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &now);
    return (int64_t)now.tv_sec * 1000000000LL + now.tv_nsec;
}
static void on_signal(int number) { stop_signal = number; }

static int parse_vrs(const char *text, fmi2ValueReference *vrs, double *values) {
    int n = 0;
    char *end;
    while (*text && n < MAX_VRS) {
        vrs[n] = (fmi2ValueReference)strtoul(text, &end, 10);
        if (values && *end == ':') values[n] = strtod(end + 1, &end);
        n++;
        text = *end ? end + 1 : end;
    }
    return n;
}

static int parse(int argc, char **argv, rt_config *cfg) {
    memset(cfg, 0, sizeof *cfg);
    cfg->fd = -1;
    cfg->rate = 1000;
    cfg->spin_ns = 100000;
    cfg->watchdog_ns = 100000000;
    for (int i = 1; i < argc; i++) {
        char *eq = strchr(argv[i], '=');
        if (!eq) return -1;
        *eq = 0;
        const char *k = argv[i], *v = eq + 1;
        if (!strcmp(k, "so")) cfg->so = v;
        else if (!strcmp(k, "guid")) cfg->guid = v;
        else if (!strcmp(k, "resources")) cfg->resources = v;
        else if (!strcmp(k, "record")) cfg->record = v;
        else if (!strcmp(k, "summary")) cfg->summary = v;
        else if (!strcmp(k, "free")) cfg->free_inputs = v;
        else if (!strcmp(k, "fd")) cfg->fd = atoi(v);
        else if (!strcmp(k, "peer_host")) cfg->peer_host = v;
        else if (!strcmp(k, "peer_port")) cfg->peer_port = atoi(v);
        else if (!strcmp(k, "rate")) cfg->rate = atoi(v);
        else if (!strcmp(k, "periods")) cfg->periods = atol(v);
        else if (!strcmp(k, "watchdog_ns")) cfg->watchdog_ns = atoll(v);
        else if (!strcmp(k, "spin_ns")) cfg->spin_ns = atoll(v);
        else if (!strcmp(k, "lockstep")) cfg->lockstep = atoi(v);
        else if (!strcmp(k, "priority")) cfg->priority = atoi(v);
        else if (!strcmp(k, "split")) cfg->split = atoi(v);
        else if (!strcmp(k, "send")) cfg->n_send = parse_vrs(v, cfg->send, NULL);
        else if (!strcmp(k, "inputs")) cfg->n_inputs = parse_vrs(v, cfg->inputs, NULL);
        else if (!strcmp(k, "start")) cfg->n_start = parse_vrs(v, cfg->start_vr, cfg->start_value);
        else if (!strcmp(k, "stat")) { cfg->stat_vr = (fmi2ValueReference)atol(v); cfg->has_stat = 1; }
        else return -1;
    }
    return cfg->so && cfg->guid && cfg->record && cfg->summary && cfg->periods > 0 &&
           (cfg->free_inputs || (cfg->fd >= 0 && cfg->peer_host)) ? 0 : -1;
}

/* sleep to `deadline` (monotonic ns): clock_nanosleep to spin_ns before it, then spin */
static int64_t wait_until(int64_t deadline, int64_t spin_ns) {
    int64_t sleep_to = deadline - spin_ns;
    if (rt_now_ns() < sleep_to) {
        struct timespec at = {sleep_to / 1000000000LL, sleep_to % 1000000000LL};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &at, NULL) == EINTR)
            if (stop_signal) break;
    }
    int64_t now;
    while ((now = rt_now_ns()) < deadline && !stop_signal) {}
    return now;
}

static double *read_free_inputs(const char *path, int n_inputs, long *rows) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long bytes = ftell(f);
    fseek(f, 0, SEEK_SET);
    *rows = bytes / (8L * n_inputs);
    double *table = malloc((size_t)bytes + 8);
    if (table && fread(table, 8, (size_t)(*rows * n_inputs), f) != (size_t)(*rows * n_inputs)) {
        free(table);
        table = NULL;
    }
    fclose(f);
    return table;
}

static const char *scheduling(int priority) {
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {}  /* best effort: no page faults later */
    prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0);  /* wake-ups to the ns, not the 50 us default */
    if (priority <= 0) return "SCHED_OTHER";
    struct sched_param param = {.sched_priority = priority};
    return sched_setscheduler(0, SCHED_FIFO, &param) == 0 ? "SCHED_FIFO"
                                                          : "SCHED_OTHER (SCHED_FIFO refused)";
}

typedef struct {
    rt_config *cfg;
    rt_fmu *fmu;
    rt_link *link;
    double *table, *current, *free_table;
    long free_rows, rows;
    int ncols, tripped;
    int64_t start, used_echo, last_sample_ns;
    char ended[128];
} rt_loop;

/* the sample for period k's step, the watchdog, the inputs set; the round trip (ns) */
static double take_sample(rt_loop *L, long k) {
    rt_config *cfg = L->cfg;
    rt_link *link = L->link;
    double round_trip = NAN;
    if (cfg->free_inputs) {
        memcpy(L->current, L->free_table + ((k - 1) % L->free_rows) * cfg->n_inputs,
               8 * (size_t)cfg->n_inputs);
        return round_trip;
    }
    rt_sample sample = {0};
    rt_drain(link, &sample);
    while (cfg->lockstep && (!sample.valid || (int64_t)sample.echo < k - 1)) {
        int64_t remaining = L->last_sample_ns + cfg->watchdog_ns - rt_now_ns();
        if (remaining <= 0 || link->peer_stopped || stop_signal) break;
        rt_wait_readable(link, remaining);
        rt_drain(link, &sample);
    }
    if (sample.valid && (int64_t)sample.echo >= k) {
        rt_count(link, C_malformed, 1);  /* answers a sample not sent yet */
        sample.valid = 0;
    }
    if (sample.valid) {
        L->last_sample_ns = sample.received_ns;
        if (L->tripped) link->counters[C_ignored_after_trip]++;
    }
    if (!L->tripped && rt_now_ns() - L->last_sample_ns > cfg->watchdog_ns) {
        L->tripped = 1;
        rt_count(link, C_watchdog_trips, 1);
    }
    if (L->tripped) {
        for (int i = 0; i < cfg->n_inputs; i++) L->current[i] = 0.0;  /* the safe state */
    } else if (sample.valid) {
        memcpy(L->current, sample.values, 8 * (size_t)cfg->n_inputs);
        L->used_echo = (int64_t)sample.echo;
        round_trip = (double)(sample.received_ns - L->start) -
                     L->table[L->used_echo * L->ncols + T_SENT];
    }
    if (!L->tripped && L->used_echo < k - 1) rt_count(link, C_held, 1);
    return round_trip;
}

/* period k; 0 to go on, -1 when the kernel failed */
static int period(rt_loop *L, long k) {
    rt_config *cfg = L->cfg;
    rt_fmu *fmu = L->fmu;
    int64_t period_ns = 1000000000LL / cfg->rate;
    int64_t scheduled = L->start + k * period_ns;
    int64_t wake = cfg->free_inputs ? rt_now_ns() : wait_until(scheduled, cfg->spin_ns);
    double round_trip = NAN, step_ns = NAN, refresh_ns = NAN, out[MAX_VRS + 1];
    double *row = L->table + k * L->ncols;
    int64_t cpu = cpu_ns();
    if (L->link) L->link->period = k;
    if (k > 0) {
        round_trip = take_sample(L, k);
        fmu->set_real(fmu->c, cfg->inputs, (size_t)cfg->n_inputs, L->current);
        int64_t before = rt_now_ns();
        if (cfg->split) {  /* the refresh of the new inputs, timed apart from the step */
            fmu->get_real(fmu->c, NULL, 0, NULL);
            refresh_ns = (double)(rt_now_ns() - before);
            before = rt_now_ns();
        }
        double t0 = (double)(k - 1) / cfg->rate, t1 = (double)k / cfg->rate;
        fmi2Status status = fmu->do_step(fmu->c, t0, t1 - t0, fmi2True);
        step_ns = (double)(rt_now_ns() - before);
        if (status != fmi2OK && status != fmi2Warning) {
            snprintf(L->ended, sizeof L->ended, "the kernel failed at period %ld", k);
            return -1;
        }
    }
    fmi2ValueReference vrs[MAX_VRS + 1];
    memcpy(vrs, cfg->send, sizeof(fmi2ValueReference) * (size_t)cfg->n_send);
    vrs[cfg->n_send] = cfg->stat_vr;
    fmu->get_real(fmu->c, vrs, (size_t)(cfg->n_send + cfg->has_stat), out);
    if (L->link) rt_send_values(L->link, out, cfg->n_send, L->tripped ? RT_FLAG_SAFE_STATE : 0);
    int64_t finish = rt_now_ns();
    cpu = cpu_ns() - cpu;
    int missed = !cfg->free_inputs && finish > scheduled + period_ns;
    if (missed) L->link->counters[C_missed_deadlines]++;
    double timing[N_TIMING] = {
        (double)k / cfg->rate, (double)(wake - scheduled), (double)(finish - wake),
        (double)(finish - L->start), missed, L->used_echo >= k - 1 && !L->tripped,
        (double)L->used_echo, round_trip, L->tripped, step_ns, refresh_ns,
        cfg->has_stat ? out[cfg->n_send] : NAN, (double)cpu};
    memcpy(row, timing, sizeof timing);
    memcpy(row + N_TIMING, out, 8 * (size_t)cfg->n_send);
    memcpy(row + N_TIMING + cfg->n_send, L->current, 8 * (size_t)cfg->n_inputs);
    L->rows = k + 1;
    return 0;
}

static int write_results(const rt_loop *L, const char *sched) {
    FILE *f = fopen(L->cfg->record, "wb");
    if (!f) return -1;
    size_t n = (size_t)L->rows * (size_t)L->ncols;
    int ok = fwrite(L->table, 8, n, f) == n;
    fclose(f);
    f = fopen(L->cfg->summary, "w");
    if (!f) return -1;
    fprintf(f, "ended=%s\nrows=%ld\ncolumns=%d\nscheduling=%s\n", L->ended, L->rows, L->ncols,
            sched);
    for (int i = 0; L->link && i < RT_NCOUNTERS; i++)
        fprintf(f, "counter.%s=%llu\nfirst.%s=%lld\n", RT_COUNTER_NAMES[i],
                (unsigned long long)L->link->counters[i], RT_COUNTER_NAMES[i],
                (long long)L->link->first_period[i]);
    fclose(f);
    return ok ? 0 : -1;
}

int main(int argc, char **argv) {
    rt_config cfg;
    rt_fmu fmu = {0};
    rt_link link;
    struct sigaction action = {0};
    action.sa_handler = on_signal;  /* first: a stop sent while the FMU loads is kept */
    sigaction(SIGINT, &action, NULL);
    sigaction(SIGTERM, &action, NULL);
    if (parse(argc, argv, &cfg) != 0) {
        fprintf(stderr, "hm_rt_runner: bad arguments (key=value; see realtime/c_runner.py)\n");
        return 2;
    }
    rt_loop L = {.cfg = &cfg, .fmu = &fmu, .link = cfg.free_inputs ? NULL : &link,
                 .used_echo = -1, .ended = "completed"};
    L.ncols = N_TIMING + cfg.n_send + cfg.n_inputs;
    L.table = malloc(sizeof(double) * (size_t)cfg.periods * (size_t)L.ncols);
    L.current = calloc((size_t)cfg.n_inputs + 1, sizeof(double));
    if (cfg.free_inputs && !(L.free_table = read_free_inputs(cfg.free_inputs, cfg.n_inputs,
                                                             &L.free_rows))) {
        fprintf(stderr, "hm_rt_runner: cannot read the inputs %s\n", cfg.free_inputs);
        return 2;
    }
    if (!L.table || !L.current || rt_fmu_open(&fmu, cfg.so, cfg.guid, cfg.resources,
                                              cfg.start_vr, cfg.start_value, cfg.n_start))
        return 2;
    for (long i = 0; i < cfg.periods * L.ncols; i++) L.table[i] = NAN;  /* touched: no faults */
    if (L.link) rt_link_init(&link, cfg.fd, cfg.peer_host, cfg.peer_port, cfg.n_inputs);
    fmu.get_real(fmu.c, cfg.inputs, (size_t)cfg.n_inputs, L.current);  /* the start inputs */
    const char *sched = scheduling(cfg.priority);
    L.start = L.last_sample_ns = rt_now_ns();
    for (long k = 0; k < cfg.periods; k++) {
        if (stop_signal || (L.link && link.peer_stopped)) {
            snprintf(L.ended, sizeof L.ended, "%s", stop_signal == SIGINT ? "SIGINT"
                     : stop_signal == SIGTERM ? "SIGTERM" : "the device said BYE");
            break;
        }
        if (period(&L, k) != 0) break;
    }
    if (L.link) rt_send_bye(&link);
    rt_fmu_close(&fmu);
    return write_results(&L, sched) == 0 ? 0 : 1;
}
