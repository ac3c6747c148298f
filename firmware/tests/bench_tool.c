/* Frames handled per second by one C tile core (for firmware/bench/frames_per_second.py).
 *
 * Reads hex wire frames, one per line, until EOF; feeds them in order to one tile's USB
 * port (the first is expected to enumerate it) and prints
 *   "BENCH frames=<n> seconds=<s> frames_per_s=<f> replies=<r>"
 * Replies are encoded and handed to a HAL that discards them (counted).
 * With --replies, prints instead one line per input frame: the hex of every frame the
 * tile sent while handling it, space-separated (the behaviour differential test). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../core/tn_tile.h"

static unsigned long replies;
static bool print_replies;

static bool hal_write(void *ctx, uint8_t port, const uint8_t *frame, size_t len)
{
    size_t i;
    (void)ctx;
    (void)port;
    replies += 1;
    if (print_replies) {
        putchar(' ');
        for (i = 0; i < len; ++i) printf("%02x", frame[i]);
    }
    return true;
}

static size_t hal_read(void *ctx, uint8_t port, uint8_t *buf, size_t cap)
{
    (void)ctx;
    (void)port;
    (void)buf;
    (void)cap;
    return 0;
}

static void hal_motor(void *ctx, const float s[3], const float v[3])
{
    (void)ctx;
    (void)s;
    (void)v;
}

static uint8_t hal_encoders(void *ctx, uint16_t counts[3])
{
    (void)ctx;
    counts[0] = counts[1] = counts[2] = 1820; /* 40°: the neutral pose */
    return 0u;
}

static bool hal_load(void *ctx, uint8_t *buf, size_t len)
{
    (void)ctx;
    (void)buf;
    (void)len;
    return false;
}

static bool hal_save(void *ctx, const uint8_t *buf, size_t len)
{
    (void)ctx;
    (void)buf;
    (void)len;
    return true;
}

static uint64_t hal_micros(void *ctx)
{
    (void)ctx;
    return 0;
}

static double seconds_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

int main(int argc, char **argv)
{
    static const tn_hal hal = {NULL, hal_write, hal_read, hal_motor, hal_encoders,
                               hal_load, hal_save, hal_micros, NULL, NULL};
    static char line[1024];
    static tn_tile tile;
    size_t cap = 1u << 16, count = 0, total = 0, i;
    uint8_t *frames = malloc(cap * 64u);
    uint16_t *lens = malloc(cap * sizeof *lens);
    tn_tile_config cfg;
    tn_array_geometry geom;
    double t0, t1;
    if (frames == NULL || lens == NULL) return 1;
    print_replies = argc > 1 && strcmp(argv[1], "--replies") == 0;
    while (count < cap && fgets(line, sizeof line, stdin) != NULL) {
        size_t n = 0;
        const char *s = line;
        unsigned v;
        while (n < 64u && sscanf(s, "%2x", &v) == 1) {
            frames[count * 64u + n++] = (uint8_t)v;
            s += 2;
        }
        lens[count++] = (uint16_t)n;
    }
    tn_tile_config_default(&cfg);
    cfg.connected = (uint8_t)(1u << TN_PORT_USB);
    tn_array_geometry_default(&geom);
    tn_tile_init(&tile, &hal, &cfg, &geom, 0);
    t0 = seconds_now();
    for (i = 0; i < count; ++i) {
        /* 100 µs of tile time per frame: the caches age as on a busy link. */
        tn_tile_on_bytes(&tile, TN_PORT_USB, frames + i * 64u, lens[i], (uint64_t)i * 100u);
        if (print_replies) putchar('\n');
        total += 1;
    }
    t1 = seconds_now();
    if (!print_replies) {
        printf("BENCH frames=%lu seconds=%.6f frames_per_s=%.0f replies=%lu\n",
               (unsigned long)total, t1 - t0, (double)total / (t1 - t0), replies);
    }
    free(frames);
    free(lens);
    return 0;
}
