/* The OS floor for a periodic loop: clock_nanosleep(TIMER_ABSTIME) on CLOCK_MONOTONIC with a busy load.
 * usage: c_floor HZ SECONDS LOAD_US FIFO_PRIO CPU   (FIFO_PRIO 0 = leave the policy, CPU -1 = no pinning)
 * prints one JSON object: lateness percentiles in µs, cycles, overruns, the periods skipped after overruns (as
 * the scheduler skips them), the loop rate that leaves (HZ × cycles / (cycles + skipped)), the wake-ups a whole
 * period or more late (the scheduler's missed deadlines) and those over 5 ms: what no loop here can beat. */
#define _GNU_SOURCE
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/prctl.h>
#include <time.h>

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}
static int cmp(const void *a, const void *b) {
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return (x > y) - (x < y);
}
static double pct(int64_t *v, long n, double q) {
    long i = (long)(q * n + 0.999999) - 1;
    if (i < 0) i = 0;
    if (i >= n) i = n - 1;
    return v[i] / 1000.0;
}
int main(int argc, char **argv) {
    if (argc < 6) { fprintf(stderr, "usage: %s HZ SECONDS LOAD_US FIFO_PRIO CPU\n", argv[0]); return 2; }
    double hz = atof(argv[1]), seconds = atof(argv[2]), load_us = atof(argv[3]);
    int prio = atoi(argv[4]), cpu = atoi(argv[5]);
    prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0);
    if (cpu >= 0) { cpu_set_t set; CPU_ZERO(&set); CPU_SET(cpu, &set); sched_setaffinity(0, sizeof set, &set); }
    int fifo_ok = 0;
    if (prio > 0) { struct sched_param sp = {.sched_priority = prio}; fifo_ok = sched_setscheduler(0, SCHED_FIFO, &sp) == 0; }
    int64_t period = (int64_t)(1e9 / hz + 0.5);
    long n = (long)(seconds * hz);
    int64_t *late = malloc(sizeof(int64_t) * n);
    long overruns = 0, skipped = 0, missed = 0, stalls5 = 0;
    int64_t start = now_ns(), deadline = start;
    for (long i = 0; i < n; i++) {
        struct timespec ts = {deadline / 1000000000LL, deadline % 1000000000LL};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) != 0) {}
        int64_t wake = now_ns();
        late[i] = wake - deadline;
        if (late[i] >= period) missed++;  /* the scheduler's missed_deadlines */
        if (late[i] > 5000000) stalls5++;
        int64_t end = wake + (int64_t)(load_us * 1000);
        while (now_ns() < end) {}
        deadline += period;
        int64_t t = now_ns();
        if (t >= deadline) {
            int64_t k = (t - deadline) / period + 1;
            overruns++;
            skipped += k;
            deadline += k * period;
        }
    }
    qsort(late, n, sizeof(int64_t), cmp);
    printf("{\"cycles\": %ld, \"fifo\": %s, \"overruns\": %ld, \"skipped_periods\": %ld, \"loop_hz\": %.3f, "
           "\"missed_deadlines\": %ld, \"stalls_over_5ms\": %ld, \"lateness_us\": {\"p50\": %.3f, \"p99\": %.3f, "
           "\"p999\": %.3f, \"max\": %.3f}}\n", n, fifo_ok ? "true" : "false", overruns, skipped,
           hz * n / (double)(n + skipped), missed, stalls5,
           pct(late, n, 0.5), pct(late, n, 0.99), pct(late, n, 0.999), late[n - 1] / 1000.0);
    return 0;
}
