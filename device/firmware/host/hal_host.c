/* The host build's hardware layer: the firmware's own app.c, board logic and protocol code,
 * run on Linux with a pseudo-terminal for USART1 and a small simulated plant for the ADC. The
 * tests (tests/firmware) drive it with the service's SerialBoard over the pty.
 *
 *   shieldcare-fw-host [--link PATH] [--watchdog-reset]
 *
 * Prints "PTY <slave path>" on stdout once the pty exists (and points the symlink PATH at it).
 * Reads injection commands, one per line, on stdin, answering "ok <line>" (or "error <line>")
 * on stdout once applied:
 *   force I N     sensor I (0-6) reads N newtons (the plant's contact force is overridden)
 *   raw I COUNTS  sensor I reads these ADC counts (e.g. 4095: saturated, 0: unplugged)
 *   clear         remove every override
 *   supply KPA    the supply pressure
 *   hatch 0|1     the bed's hip hatch input (1 = open)
 *   stats         print the firmware's counters and applied outputs ("stats k=v ...")
 *   watch 1|0     after every cycle, print the same as "cycle k=v ...": the last SENSOR
 *                 report (time, status, faults, f0..f6 in mN) and the outputs that cycle drove
 * SIGTERM/SIGINT or EOF on stdin stop it. */
#define _DEFAULT_SOURCE
#define _XOPEN_SOURCE 700

#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "app.h"
#include "hal.h"

#define PERIOD_NS 5000000L
#define WATCHDOG_US 25000u /* what the IWDG allows on the board: counted here, not reset */

static int master_fd = -1, slave_fd = -1;
static struct timespec t0;
static struct timespec deadline;
static volatile sig_atomic_t stopping;
static bool boot_by_watchdog;
static uint32_t last_kick_us, watchdog_late, tx_dropped; /* tx_dropped: whole frames */

/* --- the simulated plant ------------------------------------------------------------------ */
/* Each joint's cylinder moves at a speed proportional to the valve's offset from its 5 V centre
 * while its solenoid is open, and holds while locked. Past a contact point the keel presses
 * the body: force grows linearly with penetration (a spring), read by the joint's sensors. */
#define MAX_SPEED_UM_PER_CYCLE 100.0 /* 20 mm/s at a full 5 V offset */
#define CONTACT_UM 25000.0
#define STIFFNESS_MN_PER_UM 0.5 /* 0.5 N/mm */
#define LIFT_TRAVEL_CYCLES 400  /* 2 s end to end */

static const int JOINT_OF_SENSOR[N_SENSORS] = {0, 0, 1, 1, 2, 2, 3};
static double pos_um[N_JOINTS];
static int lift_pos; /* 0 = down .. LIFT_TRAVEL_CYCLES = up */
static struct bl_outputs driven;
static bool hatch_open = true;
static double supply_kpa = 118.3;
static int override_kind[N_SENSORS]; /* 0 none, 1 force, 2 raw */
static double override_value[N_SENSORS];
static uint32_t noise_state = 12345u;
static const struct calib cal = CALIB_DEFAULT;

static int noise(void) /* -1, 0 or +1 count: a little life in the readings */
{
    noise_state = noise_state * 1103515245u + 12345u;
    return (int)((noise_state >> 16) % 3u) - 1;
}

static void plant_step(void)
{
    double speed = MAX_SPEED_UM_PER_CYCLE * ((double)driven.valve_mv - 5000.0) / 5000.0;
    for (int j = 0; j < N_JOINTS; j++) {
        if (!(driven.solenoid_mask & (1u << j)))
            continue; /* locked */
        pos_um[j] += speed;
        if (pos_um[j] < 0.0)
            pos_um[j] = 0.0;
        if (pos_um[j] > STROKE_UM)
            pos_um[j] = STROKE_UM;
    }
    lift_pos += driven.lift;
    if (lift_pos < 0)
        lift_pos = 0;
    if (lift_pos > LIFT_TRAVEL_CYCLES)
        lift_pos = LIFT_TRAVEL_CYCLES;
}

static double clamp(double v, double lo, double hi)
{
    return v != v ? lo : v < lo ? lo : v > hi ? hi : v; /* NaN reads as lo */
}

static uint16_t counts_of(double value, double full_scale)
{
    double c = clamp(value / full_scale * ADC_MAX + 0.5, 0.0, ADC_MAX);
    return (uint16_t)c;
}

void hal_read_inputs(struct hal_inputs *in)
{
    plant_step(); /* the plant moves under the outputs driven since the last sample */
    for (int i = 0; i < N_SENSORS; i++) {
        double pen = pos_um[JOINT_OF_SENSOR[i]] - CONTACT_UM;
        double mn = pen > 0.0 ? pen * STIFFNESS_MN_PER_UM * (i % 2 ? 0.9 : 1.0) : 0.0;
        if (override_kind[i] == 1) /* clamped before the conversion: no UB on "force 0 1e30" */
            mn = clamp(override_value[i] * 1000.0, -1e6, 1e6);
        int raw = calib_counts(&cal, (int32_t)mn) + noise();
        if (override_kind[i] == 2)
            raw = (int)clamp(override_value[i], -1.0, ADC_MAX + 1.0);
        in->raw[i] = (uint16_t)(raw < 0 ? 0 : raw > (int)ADC_MAX ? (int)ADC_MAX : raw);
    }
    in->supply_raw = counts_of(supply_kpa, 400.0);
    for (int j = 0; j < N_JOINTS; j++)
        in->stroke_raw[j] = counts_of(pos_um[j], STROKE_UM);
    in->lift_down = lift_pos == 0;
    in->lift_up = lift_pos == LIFT_TRAVEL_CYCLES;
    in->hatch_open = hatch_open;
}

void hal_set_outputs(const struct bl_outputs *out) { driven = *out; }
void hal_safe_outputs(void) { driven = (struct bl_outputs){BL_VENT_VALVE_MV, BL_VENT_MASK, 0}; }

/* --- time ----------------------------------------------------------------------------------- */
static int64_t ns_since(const struct timespec *a, const struct timespec *b)
{
    return (int64_t)(b->tv_sec - a->tv_sec) * 1000000000LL + (b->tv_nsec - a->tv_nsec);
}

uint32_t hal_now_us(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (uint32_t)(ns_since(&t0, &now) / 1000);
}

static void advance(struct timespec *t, long ns)
{
    t->tv_nsec += ns;
    while (t->tv_nsec >= 1000000000L) {
        t->tv_nsec -= 1000000000L;
        t->tv_sec++;
    }
}

/* Absolute deadlines: the 5 ms period does not drift; a late cycle is counted as missed ticks
 * and the schedule restarts from now (as the board's SysTick flag would be found set twice). */
uint32_t hal_wait_cycle(void)
{
    advance(&deadline, PERIOD_NS);
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    int64_t late = ns_since(&deadline, &now);
    if (late >= PERIOD_NS) {
        deadline = now;
        return (uint32_t)(late / PERIOD_NS);
    }
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, NULL) == EINTR && !stopping) {
    }
    return 0;
}

void hal_watchdog_kick(void)
{
    uint32_t now = hal_now_us();
    if (last_kick_us && now - last_kick_us > WATCHDOG_US)
        watchdog_late++; /* on the board the IWDG would have reset it */
    last_kick_us = now;
}

bool hal_reset_by_watchdog(void) { return boot_by_watchdog; }

void hal_board_id(uint8_t id[BOARD_ID_SIZE])
{
    static const uint8_t host_id[BOARD_ID_SIZE] = {'F', 'W', 'H', 'O', 'S', 'T', 0, 0, 0, 0, 0, 0};
    uint32_t pid = (uint32_t)getpid();
    memcpy(id, host_id, BOARD_ID_SIZE);
    for (int i = 0; i < 4; i++)
        id[8 + i] = (uint8_t)(pid >> (8 * i));
}

/* --- the pty (USART1) ----------------------------------------------------------------------- */
static void open_pty(const char *link)
{
    master_fd = posix_openpt(O_RDWR | O_NOCTTY);
    if (master_fd < 0 || grantpt(master_fd) || unlockpt(master_fd)) {
        perror("posix_openpt");
        exit(1);
    }
    const char *path = ptsname(master_fd);
    /* keep the slave open ourselves: a read of the master then never fails with EIO while the
     * host has the port closed (between reconnects) */
    slave_fd = open(path, O_RDWR | O_NOCTTY);
    struct termios tio;
    if (slave_fd < 0 || tcgetattr(slave_fd, &tio)) {
        perror("pty slave");
        exit(1);
    }
    cfmakeraw(&tio);
    tcsetattr(slave_fd, TCSANOW, &tio);
    fcntl(master_fd, F_SETFL, fcntl(master_fd, F_GETFL) | O_NONBLOCK);
    if (link) {
        char tmp[4096];
        snprintf(tmp, sizeof tmp, "%s.%ld.tmp", link, (long)getpid());
        unlink(tmp);
        if (symlink(path, tmp) || rename(tmp, link)) {
            perror("--link");
            exit(1);
        }
    }
    printf("PTY %s\n", path);
    fflush(stdout);
}

size_t hal_serial_read(uint8_t *buf, size_t max)
{
    ssize_t n = read(master_fd, buf, max);
    return n > 0 ? (size_t)n : 0;
}

void hal_serial_write(const uint8_t *buf, size_t n)
{
    /* a pty has no "free space" query: a frame that cannot start is dropped whole (counted,
     * like the board's full TX ring); one the kernel takes in part is finished, waiting for
     * room a few ms at most, so the wire never carries half a frame */
    const size_t whole = n;
    int tries = 0;
    while (n) {
        ssize_t k = write(master_fd, buf, n);
        if (k > 0) {
            buf += k;
            n -= (size_t)k;
            continue;
        }
        if (n == whole) { /* nothing of it written: drop it whole */
            tx_dropped++;
            return;
        }
        if (++tries > 50) { /* the host stopped reading mid-frame: give up on the rest */
            tx_dropped++;
            return;
        }
        struct timespec pause = {0, 100000L};
        nanosleep(&pause, NULL);
    }
}

uint32_t hal_serial_lost(void) { return tx_dropped; }

void hal_init(void)
{
    clock_gettime(CLOCK_MONOTONIC, &t0);
    t0.tv_sec -= 1; /* board time starts at 1 s: 0 is never a real time stamp */
    deadline = t0;
    advance(&deadline, 1000000000L);
}

/* --- injection commands on stdin ------------------------------------------------------------ */
static bool watching; /* "watch 1": a "cycle ..." line after every cycle */

static void print_stats(const struct app *a, const char *prefix)
{
    const struct proto_stats *r = &a->rx.stats;
    const struct proto_sensor *s = &a->last;
    printf("%s cycles=%u sensor=%u hellos=%u commands=%u ignored=%u acks=%u faults=%u "
           "overruns=%u frames_ok=%u crc_errors=%u length_errors=%u bad_payload=%u "
           "unknown_type=%u unexpected_type=%u sequence_errors=%u watchdog_late=%u "
           "tx_dropped=%u serial_lost=%u session=%d latched=%u valve_mv=%u mask=%u lift=%d "
           "time=%u status=%u sensor_faults=%u cmd_seq=%u",
           prefix, a->counts.cycles, a->counts.sensor_frames, a->counts.hellos,
           a->counts.commands, a->counts.commands_ignored, a->counts.acks, a->counts.faults,
           a->counts.overruns, r->frames_ok, r->crc_errors, r->length_errors, r->bad_payload,
           r->unknown_type, r->unexpected_type, r->sequence_errors, watchdog_late, tx_dropped,
           a->counts.serial_lost, a->session, a->bl.latched, a->applied.valve_mv,
           a->applied.solenoid_mask, a->applied.lift, s->board_time_us, s->status, s->faults,
           s->cmd_seq);
    for (int i = 0; i < N_SENSORS; i++) /* the last sample's forces, mN (32767 = NaN) */
        printf(" f%d=%d", i, s->force_mn[i]);
    printf("\n");
}

static void command(const struct app *a, char *line)
{
    int i;
    double v;
    line[strcspn(line, "\r\n")] = '\0';
    if (sscanf(line, "force %d %lf", &i, &v) == 2 && i >= 0 && i < N_SENSORS) {
        override_kind[i] = 1;
        override_value[i] = v;
    } else if (sscanf(line, "raw %d %lf", &i, &v) == 2 && i >= 0 && i < N_SENSORS) {
        override_kind[i] = 2;
        override_value[i] = v;
    } else if (strcmp(line, "clear") == 0) {
        memset(override_kind, 0, sizeof override_kind);
    } else if (sscanf(line, "supply %lf", &v) == 1) {
        supply_kpa = v;
    } else if (sscanf(line, "hatch %d", &i) == 1) {
        hatch_open = i != 0;
    } else if (sscanf(line, "watch %d", &i) == 1) {
        watching = i != 0;
    } else if (strcmp(line, "stats") == 0) {
        print_stats(a, "stats"); /* its own answer: no "ok" */
        fflush(stdout);
        return;
    } else {
        printf("error %s\n", line);
        fflush(stdout);
        return;
    }
    printf("ok %s\n", line);
    fflush(stdout);
}

static bool poll_stdin(const struct app *a)
{
    static char line[256];
    static size_t len;
    char c;
    ssize_t n;
    while ((n = read(STDIN_FILENO, &c, 1)) == 1) {
        if (c == '\n') {
            line[len] = '\0';
            command(a, line);
            len = 0;
        } else if (len < sizeof line - 1) {
            line[len++] = c;
        }
    }
    return !(n == 0); /* EOF: the test that started us is gone */
}

static void on_signal(int sig)
{
    (void)sig;
    stopping = 1;
}

int main(int argc, char **argv)
{
    const char *link = NULL;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--link") == 0 && i + 1 < argc) {
            link = argv[++i];
        } else if (strcmp(argv[i], "--watchdog-reset") == 0) {
            boot_by_watchdog = true; /* as if RCC_CSR.IWDGRSTF were set at boot */
        } else {
            fprintf(stderr, "usage: %s [--link PATH] [--watchdog-reset]\n", argv[0]);
            return 2;
        }
    }
    hal_safe_outputs(); /* first, as on the board */
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    signal(SIGPIPE, SIG_IGN);
    fcntl(STDIN_FILENO, F_SETFL, fcntl(STDIN_FILENO, F_GETFL) | O_NONBLOCK);
    hal_init();
    open_pty(link);
    static struct app a;
    app_init(&a, hal_now_us(), hal_reset_by_watchdog());
    uint32_t missed = 0;
    while (!stopping) {
        app_cycle(&a, missed);
        if (watching) { /* the state right after this cycle: its SENSOR frame, its outputs */
            print_stats(&a, "cycle");
            fflush(stdout);
        }
        hal_watchdog_kick();
        if (!poll_stdin(&a))
            break;
        missed = hal_wait_cycle();
    }
    print_stats(&a, "stats");
    if (link)
        unlink(link);
    return 0;
}
