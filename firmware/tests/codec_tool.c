/* Line-oriented driver of the C codec, for the Python differential tests.
 *
 *   D <hex frame>      decode one wire frame (delimiter included) and re-encode it:
 *                      prints "OK <hex>" or "ERR <kind>" (kind as in ERROR_KINDS)
 *   R <seed> <count>   print <count> random valid frames (every type in turn), one hex
 *                      frame per line, from generated in-range bodies and random headers
 *   S <hex frame>      every single-byte substitution of the frame (delimiter included),
 *                      each fed byte by byte to a fresh receiver: "SUBST <accepted> <tried>"
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/tn_frame.h"
#include "tn_catalogue_random.h"

static const char *const kinds[TN_N_ERROR_KINDS] = {
    "cobs", "too_long", "truncated", "crc", "bad_version", "bad_schema", "unknown_type",
    "bad_body"};

static int hexval(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

static size_t parse_hex(const char *s, uint8_t *out, size_t cap)
{
    size_t n = 0;
    while (s[0] && s[1] && n < cap) {
        int hi = hexval(s[0]), lo = hexval(s[1]);
        if (hi < 0 || lo < 0) break;
        out[n++] = (uint8_t)(hi * 16 + lo);
        s += 2;
    }
    return n;
}

static void print_hex(const char *prefix, const uint8_t *b, size_t n)
{
    size_t i;
    fputs(prefix, stdout);
    for (i = 0; i < n; ++i) printf("%02x", b[i]);
    putchar('\n');
}

static void decode_line(const char *hex)
{
    static uint8_t frame[4096];
    uint8_t out[TN_MAX_FRAME_WIRE_BYTES];
    tn_message msg;
    size_t n = parse_hex(hex, frame, sizeof frame), wire;
    uint8_t kind;
    if (n > 0 && frame[n - 1] == 0) n -= 1;
    if (n > TN_MAX_ENCODED_BYTES) {
        printf("ERR too_long\n");
        return;
    }
    if (n == 0 || memchr(frame, 0, n) != NULL) {
        printf("ERR cobs\n");
        return;
    }
    kind = tn_decode_block(frame, n, &msg);
    if (kind != TN_DECODE_OK) {
        printf("ERR %s\n", kinds[kind]);
        return;
    }
    wire = tn_encode(&msg.h, &msg.body, out, sizeof out);
    if (wire == 0) {
        printf("ERR reencode\n");
        return;
    }
    print_hex("OK ", out, wire);
}

static void random_frames(uint32_t seed, unsigned count)
{
    uint8_t types[256];
    unsigned n_types = 0, id;
    tn_rng rng;
    unsigned i;
    rng.s = seed;
    for (id = 0; id < 256u; ++id) { /* every type of the generated catalogue, in id order */
        if (tn_type_info_of((uint8_t)id) != NULL) types[n_types++] = (uint8_t)id;
    }
    for (i = 0; i < count; ++i) {
        tn_body body;
        tn_header h;
        uint8_t out[TN_MAX_FRAME_WIRE_BYTES];
        size_t wire;
        tn_body_random(types[i % n_types], &body, &rng);
        h.flags = (uint8_t)tn_rng_uint(&rng, 0u, 255u);
        h.seq = (uint16_t)tn_rng_uint(&rng, 0u, 0xFFFFu);
        h.src = (uint16_t)tn_rng_uint(&rng, 0u, 0xFFFFu);
        h.dst = (uint16_t)tn_rng_uint(&rng, 0u, 0xFFFFu);
        h.hops = (uint8_t)tn_rng_uint(&rng, 0u, 255u);
        h.hop_limit = (uint8_t)tn_rng_uint(&rng, 0u, 255u);
        wire = tn_encode(&h, &body, out, sizeof out);
        if (wire == 0) {
            printf("ERR encode type 0x%02x\n", body.type);
            continue;
        }
        print_hex("", out, wire);
    }
}

/* Messages a fresh receiver decodes from frame[0..n), fed byte by byte. */
static unsigned accepted_messages(const uint8_t *frame, size_t n)
{
    static tn_rx rx;
    tn_message msg;
    unsigned got = 0;
    size_t i;
    tn_rx_init(&rx);
    for (i = 0; i < n; ++i) {
        if (tn_rx_push(&rx, frame[i]) == TN_RX_BLOCK) {
            if (tn_decode_block(rx.buf, rx.len, &msg) == TN_DECODE_OK) got += 1;
            tn_rx_next(&rx);
        }
    }
    return got;
}

static void substitutions(const char *hex)
{
    uint8_t frame[TN_MAX_FRAME_WIRE_BYTES], mutated[TN_MAX_FRAME_WIRE_BYTES];
    size_t n = parse_hex(hex, frame, sizeof frame), pos;
    unsigned accepted = 0, tried = 0, value;
    for (pos = 0; pos < n; ++pos) {
        memcpy(mutated, frame, n);
        for (value = 0; value < 256u; ++value) {
            if (value == frame[pos]) continue;
            mutated[pos] = (uint8_t)value;
            accepted += accepted_messages(mutated, n);
            tried += 1;
        }
    }
    printf("SUBST %u %u\n", accepted, tried);
}

int main(void)
{
    static char line[16384];
    while (fgets(line, sizeof line, stdin) != NULL) {
        char *end = line + strlen(line);
        while (end > line && (end[-1] == '\n' || end[-1] == '\r')) *--end = '\0';
        if (line[0] == 'D' && line[1] == ' ') {
            decode_line(line + 2);
        } else if (line[0] == 'R' && line[1] == ' ') {
            unsigned long seed = 0, count = 0;
            if (sscanf(line + 2, "%lu %lu", &seed, &count) == 2) {
                random_frames((uint32_t)seed, (unsigned)count);
            }
        } else if (line[0] == 'S' && line[1] == ' ') {
            substitutions(line + 2);
        } else if (line[0] == 'Q') {
            break;
        } else {
            printf("ERR command\n");
        }
        fflush(stdout);
    }
    return 0;
}
