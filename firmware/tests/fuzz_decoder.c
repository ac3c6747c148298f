/* Mutation fuzzer of the C decoder (run under -fsanitize=address,undefined).
 *
 *   fuzz_decoder <inputs> <seed> <hex frame>...
 *
 * Each input is built from the seed frames by byte-level mutations (bit flips, byte
 * sets, inserts, deletes, truncation, splices, stray delimiters) or, half the time,
 * by mutating the *decoded* frame and re-framing it with a valid CRC and COBS so the
 * header and body decoders are reached. Every input is fed byte by byte to a
 * receiver. The rules checked: decoding never faults (the sanitizers abort on any
 * out-of-bounds access or undefined behaviour); every frame accepted re-encodes to a
 * frame no longer than itself (the shortest integer widths), which decodes and
 * re-encodes to exactly its own bytes. Prints one summary line; exit 1 on a violated
 * rule.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/tn_cobs.h"
#include "../core/tn_crc32.h"
#include "../core/tn_frame.h"
#include "tn_catalogue_random.h"

#define MAX_SEEDS 64
#define MAX_INPUT 1024

static uint8_t seeds[MAX_SEEDS][TN_MAX_FRAME_WIRE_BYTES];
static size_t seed_len[MAX_SEEDS];

static size_t parse_hex(const char *s, uint8_t *out, size_t cap)
{
    size_t n = 0;
    while (s[0] && s[1] && n < cap) {
        unsigned v;
        if (sscanf(s, "%2x", &v) != 1) break;
        out[n++] = (uint8_t)v;
        s += 2;
    }
    return n;
}

static size_t mutate_bytes(uint8_t *buf, size_t n, tn_rng *rng)
{
    unsigned rounds = 1u + (tn_rng_next(rng) & 3u), k;
    for (k = 0; k < rounds; ++k) {
        uint32_t op = tn_rng_next(rng) % 8u;
        size_t pos = n ? tn_rng_next(rng) % n : 0;
        if (op == 0 && n) {
            buf[pos] ^= (uint8_t)(1u << (tn_rng_next(rng) & 7u));
        } else if (op == 1 && n) {
            buf[pos] = (uint8_t)tn_rng_next(rng);
        } else if (op == 2 && n < MAX_INPUT) {
            memmove(buf + pos + 1, buf + pos, n - pos);
            buf[pos] = (uint8_t)tn_rng_next(rng);
            n += 1;
        } else if (op == 3 && n) {
            memmove(buf + pos, buf + pos + 1, n - pos - 1);
            n -= 1;
        } else if (op == 4 && n) {
            n = pos;
        } else if (op == 5) {
            uint32_t s = tn_rng_next(rng) % MAX_SEEDS;
            size_t add = seed_len[s];
            if (add && n + add <= MAX_INPUT) {
                memcpy(buf + n, seeds[s], add);
                n += add;
            }
        } else if (op == 6 && n) {
            buf[pos] = 0;
        } else {
            size_t j; /* no delimiters: long runs for the too_long path */
            for (j = 0; j < n; ++j) {
                if (buf[j] == 0) buf[j] = 0x55;
            }
        }
    }
    return n;
}

/* Mutate the decoded frame of a seed, then re-frame it with a valid CRC. */
static size_t mutate_decoded(const uint8_t *seed, size_t n, uint8_t *out, tn_rng *rng)
{
    uint8_t raw[TN_MAX_FRAME_WIRE_BYTES];
    size_t raw_len, body, enc;
    unsigned rounds = 1u + (tn_rng_next(rng) & 1u), k;
    if (n < 2) return 0;
    memcpy(raw, seed, n - 1);
    if (!tn_cobs_decode_in_place(raw, n - 1, &raw_len) || raw_len < TN_MIN_DECODED_BYTES) return 0;
    body = raw_len - TN_CRC_SIZE;
    for (k = 0; k < rounds; ++k) {
        uint32_t op = tn_rng_next(rng) % 4u;
        size_t pos = tn_rng_next(rng) % body;
        if (op == 0) {
            raw[pos] ^= (uint8_t)(1u << (tn_rng_next(rng) & 7u));
        } else if (op == 1) {
            raw[pos] = (uint8_t)tn_rng_next(rng);
        } else if (op == 2 && body + TN_CRC_SIZE < sizeof raw - 1) {
            memmove(raw + pos + 1, raw + pos, body - pos);
            raw[pos] = (uint8_t)tn_rng_next(rng);
            body += 1;
        } else if (body > TN_HEADER_SIZE + 1u) {
            memmove(raw + pos, raw + pos + 1, body - pos - 1);
            body -= 1;
        }
    }
    {
        uint32_t crc = tn_crc32(0, raw, body);
        raw[body] = (uint8_t)crc;
        raw[body + 1] = (uint8_t)(crc >> 8);
        raw[body + 2] = (uint8_t)(crc >> 16);
        raw[body + 3] = (uint8_t)(crc >> 24);
    }
    enc = tn_cobs_encode(raw, body + TN_CRC_SIZE, out, MAX_INPUT - 1u);
    if (enc == 0) return 0;
    out[enc] = 0;
    return enc + 1;
}

/* A wire frame (delimiter included) decodes, and re-encodes to exactly its own bytes. */
static bool reencodes_to_itself(const uint8_t *frame, size_t wire)
{
    uint8_t block[TN_MAX_FRAME_WIRE_BYTES], again[TN_MAX_FRAME_WIRE_BYTES];
    tn_message msg;
    if (wire < 2 || frame[wire - 1] != 0) return false;
    memcpy(block, frame, wire - 1);
    if (tn_decode_block(block, wire - 1, &msg) != TN_DECODE_OK) return false;
    return tn_encode(&msg.h, &msg.body, again, sizeof again) == wire &&
           memcmp(again, frame, wire) == 0;
}

int main(int argc, char **argv)
{
    static uint8_t input[MAX_INPUT + TN_MAX_FRAME_WIRE_BYTES];
    static tn_rx rx;
    unsigned long inputs, seed_value, i, accepted = 0;
    unsigned long kinds[TN_N_ERROR_KINDS] = {0};
    unsigned n_seeds = 0;
    int a;
    tn_rng rng;
    if (argc < 4) {
        fprintf(stderr, "usage: fuzz_decoder <inputs> <seed> <hex frame>...\n");
        return 2;
    }
    inputs = strtoul(argv[1], NULL, 10);
    seed_value = strtoul(argv[2], NULL, 10);
    for (a = 3; a < argc && n_seeds < MAX_SEEDS; ++a) {
        seed_len[n_seeds] = parse_hex(argv[a], seeds[n_seeds], TN_MAX_FRAME_WIRE_BYTES);
        if (seed_len[n_seeds] > 0) n_seeds += 1;
    }
    if (n_seeds == 0) {
        fprintf(stderr, "fuzz_decoder: no seed frames\n");
        return 2;
    }
    rng.s = (uint32_t)seed_value;
    for (i = 0; i < inputs; ++i) {
        uint32_t s = tn_rng_next(&rng) % n_seeds;
        size_t n, k;
        if ((tn_rng_next(&rng) & 15u) == 0) {
            /* Several seeds back to back, delimiters stripped, then one: > 255 bytes. */
            size_t j;
            n = 0;
            while (n < 600) {
                uint32_t t = tn_rng_next(&rng) % n_seeds;
                memcpy(input + n, seeds[t], seed_len[t]);
                n += seed_len[t];
            }
            for (j = 0; j < n; ++j) {
                if (input[j] == 0) input[j] = 0x33;
            }
            input[n++] = 0;
        } else if (tn_rng_next(&rng) & 1u) {
            n = mutate_decoded(seeds[s], seed_len[s], input, &rng);
        } else {
            n = seed_len[s];
            memcpy(input, seeds[s], n);
            n = mutate_bytes(input, n, &rng);
        }
        tn_rx_init(&rx);
        for (k = 0; k < n; ++k) {
            tn_rx_event ev = tn_rx_push(&rx, input[k]);
            if (ev == TN_RX_TOO_LONG) {
                kinds[TN_ERR_TOO_LONG] += 1;
            } else if (ev == TN_RX_BLOCK) {
                uint8_t copy[TN_MAX_ENCODED_BYTES], again[TN_MAX_FRAME_WIRE_BYTES];
                tn_message msg;
                size_t len = rx.len, wire;
                uint8_t kind;
                memcpy(copy, rx.buf, len);
                kind = tn_decode_block(rx.buf, len, &msg);
                tn_rx_next(&rx);
                if (kind != TN_DECODE_OK) {
                    kinds[kind] += 1;
                    continue;
                }
                accepted += 1;
                wire = tn_encode(&msg.h, &msg.body, again, sizeof again);
                if (wire == 0 || wire > len + 1 || !reencodes_to_itself(again, wire)) {
                    fprintf(stderr, "fuzz_decoder: input %lu: accepted frame does not "
                                    "re-encode to a shortest form that is stable\n", i);
                    return 1;
                }
                /* A re-encoding of the same length may differ from the input: §6.1's
                   canonical set accepts an int16/int32 holding a uint, which is as long
                   as the uint16/uint32 it re-encodes to (fuzz seed 2, input 148280: a
                   Ping nonce as int32 0xd2 re-encoded as uint32 0xce). Shortest and
                   stable, checked above, is the rule. */
            }
        }
    }
    printf("FUZZ inputs=%lu accepted=%lu cobs=%lu too_long=%lu truncated=%lu crc=%lu "
           "bad_version=%lu bad_schema=%lu unknown_type=%lu bad_body=%lu\n",
           inputs, accepted, kinds[0], kinds[1], kinds[2], kinds[3], kinds[4], kinds[5],
           kinds[6], kinds[7]);
    return 0;
}
