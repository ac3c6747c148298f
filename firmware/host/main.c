/* tilenet-fw-host: an R×C array of C tile cores in real time, its USB port on a pty.
 *
 *   tilenet-fw-host [--array RxC] [--baud N] [--duration S] [--link PATH]
 *
 * Prints the pty's path (e.g. /dev/pts/7) alone on one line to stdout, as `tilenet sim
 * serve` does, and a description on stderr; serves until SIGINT/SIGTERM or --duration,
 * then leaves every tile in safe hold and prints a one-line summary to stderr (exit 0).
 * Bad arguments get one line on stderr and exit 2. Open the path with any tool that talks
 * to a USB-attached array: `tilenet conformance --port /dev/pts/7 --grid 4x4`.
 */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "sim_array.h"

static volatile sig_atomic_t stop_requested;

static void on_signal(int sig)
{
    (void)sig;
    stop_requested = 1;
}

static uint64_t monotonic_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

typedef struct {
    int rows, cols;
    double baud, duration_s;
    const char *link;
} options;

static int usage(const char *problem)
{
    fprintf(stderr, "tilenet-fw-host: error: %s\n", problem);
    fprintf(stderr, "usage: tilenet-fw-host [--array RxC] [--baud N] [--duration S] "
                    "[--link PATH]\n");
    return 2;
}

static int parse(int argc, char **argv, options *o)
{
    int i;
    o->rows = 4;
    o->cols = 4;
    o->baud = 1e6;
    o->duration_s = 0.0;
    o->link = NULL;
    for (i = 1; i < argc; ++i) {
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        char tail;
        if (strcmp(argv[i], "--array") == 0 && v) {
            if (sscanf(v, "%dx%d%c", &o->rows, &o->cols, &tail) != 2 || o->rows < 1 ||
                o->cols < 1 || o->rows > 64 || o->cols > 64) {
                return usage("--array must be RxC with 1 <= R, C <= 64, e.g. 4x4");
            }
        } else if (strcmp(argv[i], "--baud") == 0 && v) {
            if (sscanf(v, "%lf%c", &o->baud, &tail) != 1 || !(o->baud >= 9600.0) ||
                o->baud > 12e6) {
                return usage("--baud must be a number in 9600..12000000");
            }
        } else if (strcmp(argv[i], "--duration") == 0 && v) {
            if (sscanf(v, "%lf%c", &o->duration_s, &tail) != 1 || !(o->duration_s > 0.0)) {
                return usage("--duration must be a number of seconds > 0");
            }
        } else if (strcmp(argv[i], "--link") == 0 && v) {
            o->link = v;
        } else {
            char line[160];
            snprintf(line, sizeof line, "unknown or incomplete argument '%s'", argv[i]);
            return usage(line);
        }
        i += 1;
    }
    return 0;
}

/* A pty pair in raw mode; we keep the slave open so clients may close and reopen it. */
static int open_pty(int *master, int *slave, char *path, size_t cap)
{
    struct termios tio;
    const char *name;
    *master = posix_openpt(O_RDWR | O_NOCTTY);
    if (*master < 0 || grantpt(*master) != 0 || unlockpt(*master) != 0) return -1;
    name = ptsname(*master);
    if (name == NULL) return -1;
    snprintf(path, cap, "%s", name);
    *slave = open(path, O_RDWR | O_NOCTTY);
    if (*slave < 0) return -1;
    if (tcgetattr(*slave, &tio) == 0) {
        cfmakeraw(&tio);
        tcsetattr(*slave, TCSANOW, &tio);
    }
    if (tcgetattr(*master, &tio) == 0) {
        cfmakeraw(&tio);
        tcsetattr(*master, TCSANOW, &tio);
    }
    return fcntl(*master, F_SETFL, fcntl(*master, F_GETFL) | O_NONBLOCK);
}

/* Host → root USB, and root USB → host (what the pty does not take now waits). */
static void pump_usb(sim_array *a, int master)
{
    uint8_t buf[4096];
    ssize_t n;
    while ((n = read(master, buf, sizeof buf)) > 0) sim_array_from_host(a, buf, (size_t)n);
    while (a->usb_out_len > 0) {
        uint32_t chunk = a->usb_out_len;
        uint32_t to_end = (uint32_t)sizeof a->usb_out - a->usb_out_head;
        if (chunk > to_end) chunk = to_end;
        n = write(master, a->usb_out + a->usb_out_head, chunk);
        if (n <= 0) break; /* EAGAIN: nobody reads; the ring keeps what fits */
        a->usb_out_head = (a->usb_out_head + (uint32_t)n) % (uint32_t)sizeof a->usb_out;
        a->usb_out_len -= (uint32_t)n;
    }
}

static void serve(sim_array *a, int master, uint64_t t_end)
{
    while (!stop_requested) {
        uint64_t now = monotonic_us(), next;
        struct pollfd pfd;
        int wait_ms;
        if (t_end && now >= t_end) break;
        pump_usb(a, master);
        sim_array_step(a, now);
        pump_usb(a, master);
        next = sim_array_next_event(a);
        now = monotonic_us();
        wait_ms = next > now ? (int)((next - now) / 1000u) : 0;
        if (wait_ms > 2) wait_ms = 2;
        pfd.fd = master;
        pfd.events = POLLIN;
        if (wait_ms > 0) (void)poll(&pfd, 1, wait_ms);
    }
}

int main(int argc, char **argv)
{
    static sim_array array;
    options o;
    int master = -1, slave = -1, rc = parse(argc, argv, &o);
    char path[256];
    uint64_t start;
    struct sigaction sa;
    if (rc != 0) return rc;
    if (open_pty(&master, &slave, path, sizeof path) != 0) {
        fprintf(stderr, "tilenet-fw-host: error: cannot open a pseudo-terminal: %s\n",
                strerror(errno));
        return 1;
    }
    start = monotonic_us();
    if (!sim_array_create(&array, o.rows, o.cols, (float)o.baud, start)) {
        fprintf(stderr, "tilenet-fw-host: error: out of memory for a %dx%d array\n", o.rows,
                o.cols);
        return 1;
    }
    if (o.link != NULL) {
        unlink(o.link);
        if (symlink(path, o.link) != 0) {
            fprintf(stderr, "tilenet-fw-host: error: cannot link %s: %s\n", o.link,
                    strerror(errno));
            return 1;
        }
    }
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    printf("%s\n", path);
    fflush(stdout);
    fprintf(stderr, "tilenet-fw-host: %dx%d array of C tile cores on %s; Ctrl-C to stop\n",
            o.rows, o.cols, path);
    serve(&array, master, o.duration_s > 0.0 ? start + (uint64_t)(o.duration_s * 1e6) : 0u);
    sim_array_final_hold(&array, monotonic_us());
    fprintf(stderr,
            "tilenet-fw-host: stopped; %llu frame(s) in, %llu out, %u dropped; %d tile(s) "
            "closed energised, holding\n",
            (unsigned long long)array.frames_from_host, (unsigned long long)array.frames_to_host,
            array.usb_dropped, o.rows * o.cols);
    if (o.link != NULL) unlink(o.link);
    sim_array_destroy(&array);
    close(slave);
    close(master);
    return 0;
}
