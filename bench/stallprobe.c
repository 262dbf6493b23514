/* A machine stall probe for bench/soak.py: one thread per CPU, pinned, at the control loop's
 * real-time priority (SCHED_FIFO 10 when permitted), wakes every PERIOD_US on an absolute
 * CLOCK_MONOTONIC grid and records each wake-up later than THRESH_US.  It holds no GIL and
 * shares nothing with the service, so a late wake-up here at the moment the loop missed a
 * deadline is the machine's (the hypervisor taking the vCPU, the kernel), not the service's.
 *
 * Usage: stallprobe SECONDS [PERIOD_US=1000] [THRESH_US=2000]; SIGTERM or SIGINT ends it early
 * (within one period) and it still reports.
 * Output on stdout, one line per stall: "stall <cpu> <monotonic_s> <late_ms>", then one
 * summary line per CPU: "cpu <cpu> wakeups <n> max_ms <x> over_1ms <n> over_5ms <n>".
 */
#define _GNU_SOURCE
#include <pthread.h>
#include <signal.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>

#define MAX_EVENTS 4096
#define MAX_CPUS 64

struct probe {
    int cpu;
    long n, over1, over5;
    double max_ms;
    int events;
    double at[MAX_EVENTS], late[MAX_EVENTS];
};

static volatile sig_atomic_t stop;
static void on_signal(int sig) { (void)sig; stop = 1; }

static double seconds, period_us = 1000, thresh_us = 2000;

static double ts(const struct timespec *t) { return (double)t->tv_sec + (double)t->tv_nsec * 1e-9; }

static void *run(void *arg) {
    struct probe *p = arg;
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(p->cpu, &set);
    pthread_setaffinity_np(pthread_self(), sizeof set, &set);
    struct sched_param sp = {.sched_priority = 10};
    pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp); /* best effort */
    struct timespec next, now;
    clock_gettime(CLOCK_MONOTONIC, &next);
    double end = ts(&next) + seconds;
    long step = (long)(period_us * 1000);
    for (;;) {
        next.tv_nsec += step;
        while (next.tv_nsec >= 1000000000L) { next.tv_nsec -= 1000000000L; next.tv_sec++; }
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
        clock_gettime(CLOCK_MONOTONIC, &now);
        double late_us = (ts(&now) - ts(&next)) * 1e6;
        p->n++;
        if (late_us > 1000) p->over1++;
        if (late_us > 5000) p->over5++;
        if (late_us / 1000 > p->max_ms) p->max_ms = late_us / 1000;
        if (late_us > thresh_us && p->events < MAX_EVENTS) {
            p->at[p->events] = ts(&next);
            p->late[p->events++] = late_us / 1000;
        }
        if (late_us > period_us) next = now; /* resume on a fresh grid */
        if (stop || ts(&now) >= end) break;
    }
    return NULL;
}

int main(int argc, char **argv) {
    if (argc < 2) { fprintf(stderr, "usage: %s SECONDS [PERIOD_US] [THRESH_US]\n", argv[0]); return 2; }
    seconds = atof(argv[1]);
    if (argc > 2) period_us = atof(argv[2]);
    if (argc > 3) thresh_us = atof(argv[3]);
    struct sigaction sa = {.sa_handler = on_signal};
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
    if (ncpu < 1 || ncpu > MAX_CPUS) ncpu = 1;
    static struct probe probes[MAX_CPUS];
    pthread_t th[MAX_CPUS];
    for (int i = 0; i < ncpu; i++) { probes[i].cpu = i; pthread_create(&th[i], NULL, run, &probes[i]); }
    for (int i = 0; i < ncpu; i++) pthread_join(th[i], NULL);
    for (int i = 0; i < ncpu; i++)
        for (int k = 0; k < probes[i].events; k++)
            printf("stall %d %.6f %.3f\n", i, probes[i].at[k], probes[i].late[k]);
    for (int i = 0; i < ncpu; i++)
        printf("cpu %d wakeups %ld max_ms %.3f over_1ms %ld over_5ms %ld\n", i, probes[i].n,
               probes[i].max_ms, probes[i].over1, probes[i].over5);
    return 0;
}
