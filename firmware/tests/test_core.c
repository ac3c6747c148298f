/* C unit tests of the tile core's pieces that need no Python reference.
 * Prints one line per failed check and a closing "N passed, M failed" line. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "../core/tn_cobs.h"
#include "../core/tn_crc32.h"
#include "../core/tn_frame.h"
#include "../core/tn_motor_faults.h"
#include "../core/tn_msgpack.h"
#include "../core/tn_reply_cache.h"
#include "../core/tn_trajectory.h"

static unsigned passed, failed;

#define CHECK(cond)                                                      \
    do {                                                                 \
        if (cond) {                                                      \
            passed += 1;                                                 \
        } else {                                                         \
            failed += 1;                                                 \
            printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond);       \
        }                                                                \
    } while (0)

static void test_crc_check_value(void)
{
    const uint8_t digits[] = "123456789";
    CHECK(tn_crc32(0, digits, 9) == TN_CRC_CHECK_VALUE);
    /* Continuation equals one pass. */
    CHECK(tn_crc32(tn_crc32(0, digits, 4), digits + 4, 5) == TN_CRC_CHECK_VALUE);
}

static void test_cobs_round_trips_and_canonical_long_block(void)
{
    uint8_t in[254], enc[300], buf[300];
    size_t n, out_len, i;
    for (i = 0; i < sizeof in; ++i) in[i] = (uint8_t)(i % 7 == 3 ? 0 : i + 1);
    n = tn_cobs_encode(in, sizeof in, enc, sizeof enc);
    CHECK(n > 0 && memchr(enc, 0, n) == NULL);
    memcpy(buf, enc, n);
    CHECK(tn_cobs_decode_in_place(buf, n, &out_len) && out_len == sizeof in);
    CHECK(memcmp(buf, in, sizeof in) == 0);
    /* 254 non-zero bytes: one 0xFF block and no trailing code byte (canonical form). */
    for (i = 0; i < sizeof in; ++i) in[i] = 0x11;
    n = tn_cobs_encode(in, sizeof in, enc, sizeof enc);
    CHECK(n == 255 && enc[0] == 0xFF);
    /* A code past the end is rejected. */
    buf[0] = 5;
    buf[1] = 1;
    CHECK(!tn_cobs_decode_in_place(buf, 2, &out_len));
    /* Too small an output buffer fails cleanly. */
    CHECK(tn_cobs_encode(in, 10, enc, 5) == 0);
}

/* The canonical set of §6.1: every integer width that holds the value is read; what lies
 * outside the set (float64, uint64, negative values for a uint, bad UTF-8) is rejected. */
static void test_msgpack_reads_the_canonical_set_only(void)
{
    tn_mp_reader r;
    uint32_t u;
    float f;
    static const uint8_t uint16_small[] = {0xCD, 0x00, 0x05};
    static const uint8_t uint8_small[] = {0xCC, 0x05};
    static const uint8_t float64[] = {0xCB, 0x3F, 0xF0, 0, 0, 0, 0, 0, 0};
    static const uint8_t fixint[] = {0x05};
    static const uint8_t nan32[] = {0xCA, 0x7F, 0xC0, 0x00, 0x00};
    static const uint8_t bad_utf8[] = {0xA2, 0xC0, 0x80}; /* overlong NUL */
    static const uint8_t surrogate[] = {0xA3, 0xED, 0xA0, 0x80};
    static const uint8_t int8_small[] = {0xD0, 0x05};
    static const uint8_t int32_small[] = {0xD2, 0x00, 0x00, 0x00, 0x05};
    static const uint8_t int8_minus1[] = {0xD0, 0xFF};
    static const uint8_t negfix[] = {0xFF};
    static const uint8_t uint64_small[] = {0xCF, 0, 0, 0, 0, 0, 0, 0, 0x05};
    static const uint8_t str8[] = {0xD9, 0x02, 'o', 'k'};
    char s[8];
    uint8_t len;
    tn_mp_reader_init(&r, uint16_small, sizeof uint16_small);
    CHECK(tn_mp_get_uint(&r, &u, 0, 100) && u == 5 && tn_mp_reader_done(&r));
    tn_mp_reader_init(&r, uint8_small, sizeof uint8_small);
    CHECK(tn_mp_get_uint(&r, &u, 0, 100) && u == 5 && tn_mp_reader_done(&r));
    tn_mp_reader_init(&r, int8_small, sizeof int8_small);
    CHECK(tn_mp_get_uint(&r, &u, 0, 100) && u == 5 && tn_mp_reader_done(&r));
    tn_mp_reader_init(&r, int32_small, sizeof int32_small);
    CHECK(tn_mp_get_uint(&r, &u, 0, 100) && u == 5 && tn_mp_reader_done(&r));
    tn_mp_reader_init(&r, int8_minus1, sizeof int8_minus1);
    CHECK(!tn_mp_get_uint(&r, &u, 0, 100));
    tn_mp_reader_init(&r, negfix, sizeof negfix);
    CHECK(!tn_mp_get_uint(&r, &u, 0, 100));
    tn_mp_reader_init(&r, uint64_small, sizeof uint64_small);
    CHECK(!tn_mp_get_uint(&r, &u, 0, 100));
    tn_mp_reader_init(&r, str8, sizeof str8);
    CHECK(tn_mp_get_str(&r, s, 8, &len) && len == 2 && memcmp(s, "ok", 2) == 0);
    tn_mp_reader_init(&r, fixint, sizeof fixint);
    CHECK(tn_mp_get_uint(&r, &u, 0, 100) && u == 5 && tn_mp_reader_done(&r));
    tn_mp_reader_init(&r, fixint, sizeof fixint);
    CHECK(!tn_mp_get_uint(&r, &u, 6, 100)); /* out of range */
    tn_mp_reader_init(&r, float64, sizeof float64);
    CHECK(!tn_mp_get_f32(&r, &f, -10.0f, 10.0f));
    tn_mp_reader_init(&r, nan32, sizeof nan32);
    CHECK(!tn_mp_get_f32(&r, &f, -10.0f, 10.0f));
    tn_mp_reader_init(&r, bad_utf8, sizeof bad_utf8);
    CHECK(!tn_mp_get_str(&r, s, 8, &len));
    tn_mp_reader_init(&r, surrogate, sizeof surrogate);
    CHECK(!tn_mp_get_str(&r, s, 8, &len));
}

static void test_receiver_too_long_then_resync(void)
{
    static tn_rx rx;
    unsigned i, too_long = 0, blocks = 0;
    tn_rx_init(&rx);
    for (i = 0; i < 300; ++i) too_long += tn_rx_push(&rx, 0x41) == TN_RX_TOO_LONG;
    CHECK(too_long == 1);
    CHECK(tn_rx_push(&rx, 0) == TN_RX_NONE); /* the end of the skipped run */
    CHECK(tn_rx_push(&rx, 0) == TN_RX_NONE); /* idle fill */
    for (i = 0; i < 5; ++i) blocks += tn_rx_push(&rx, 0x42) == TN_RX_BLOCK;
    CHECK(tn_rx_push(&rx, 0) == TN_RX_BLOCK && rx.len == 5 && blocks == 0);
}

static void test_reframe_changes_only_hops(void)
{
    tn_header h = {0, 0, 0, TN_FLAG_ACK_REQUESTED, 77, TN_ADDR_HOST, 0x0102, 3, 128};
    tn_body b;
    tn_message m;
    uint8_t wire[TN_MAX_FRAME_WIRE_BYTES], again[TN_MAX_FRAME_WIRE_BYTES];
    uint8_t block[TN_MAX_FRAME_WIRE_BYTES];
    size_t n, n2;
    b.type = TN_TYPE_PING;
    b.as.ping.nonce = 0xC0FFEEu;
    n = tn_encode(&h, &b, wire, sizeof wire);
    CHECK(n > 0);
    memcpy(block, wire, n - 1);
    CHECK(tn_decode_block(block, n - 1, &m) == TN_DECODE_OK && m.h.hops == 3);
    n2 = tn_reframe_with_hops(block, m.raw_len, 4, again, sizeof again);
    h.hops = 4;
    CHECK(n2 == tn_encode(&h, &b, wire, sizeof wire) && memcmp(again, wire, n2) == 0);
}

static void test_trajectory_arrives_synchronised_within_limits(void)
{
    tn_trajectory tr;
    const float q0[3] = {0.7f, 0.2f, 1.1f}, v0[3] = {0.0f, 0.5f, -0.3f};
    const float q1[3] = {0.3f, 1.0f, 1.1f};
    float q[3], v[3], t, vmax = 6.98f, amax = 2.618f, prev[3] = {0.0f, 0.5f, -0.3f};
    int i, ok = 1;
    CHECK(tn_plan_move(&tr, q0, v0, q1, vmax, amax));
    for (t = 0.0f; t <= tr.duration + 0.1f; t += 0.004f) {
        tn_trajectory_sample(&tr, t, q, v);
        for (i = 0; i < 3; ++i) {
            if (fabsf(v[i]) > vmax * 1.0001f) ok = 0;
            if (fabsf(v[i] - prev[i]) > amax * 0.004f * 1.01f + 1e-5f) ok = 0;
            prev[i] = v[i];
        }
    }
    CHECK(ok);
    tn_trajectory_sample(&tr, tr.duration, q, v);
    for (i = 0; i < 3; ++i) CHECK(q[i] == q1[i] && v[i] == 0.0f);
}

static void test_flood_filter_window_and_capacity(void)
{
    static tn_flood_filter f;
    unsigned i, seen = 0;
    tn_flood_init(&f);
    CHECK(!tn_flood_seen(&f, 0xFFFD, 7, 1000));
    CHECK(tn_flood_seen(&f, 0xFFFD, 7, 2999));  /* inside the 2 s window */
    CHECK(!tn_flood_seen(&f, 0xFFFD, 7, 5100)); /* expired: new again */
    for (i = 0; i < TN_FLOOD_ENTRIES; ++i) seen += tn_flood_seen(&f, 1, (uint16_t)i, 6000);
    CHECK(seen == 0);
    CHECK(tn_flood_seen(&f, 1, 5, 6001)); /* all 256 remembered */
}

static void test_reply_cache_replays_only_the_same_request(void)
{
    static tn_reply_cache c;
    static const uint8_t pose_taken[19] = {0x95};
    tn_reply_entry *e;
    unsigned i;
    tn_reply_cache_init(&c);
    tn_reply_cache_store(&c, 0xFFFD, 9, TN_TYPE_SET_POSE, 0xAABBCCDDu, 100, TN_TYPE_POSE_TAKEN,
                         pose_taken, sizeof pose_taken);
    e = tn_reply_cache_lookup(&c, 0xFFFD, 9, TN_TYPE_SET_POSE, 0xAABBCCDDu, 500);
    CHECK(e != NULL && e->reply_type == TN_TYPE_POSE_TAKEN && e->reply_len == 19);
    /* Another body under the same (src, seq) is a new request, and forgets the old one. */
    CHECK(tn_reply_cache_lookup(&c, 0xFFFD, 9, TN_TYPE_SET_POSE, 0x11111111u, 600) == NULL);
    CHECK(tn_reply_cache_lookup(&c, 0xFFFD, 9, TN_TYPE_SET_POSE, 0xAABBCCDDu, 700) == NULL);
    /* Expired after the window. */
    tn_reply_cache_store(&c, 0xFFFD, 10, TN_TYPE_STOP, 1u, 1000, 0u, NULL, 0);
    CHECK(tn_reply_cache_lookup(&c, 0xFFFD, 10, TN_TYPE_STOP, 1u, 2999) != NULL);
    CHECK(tn_reply_cache_lookup(&c, 0xFFFD, 10, TN_TYPE_STOP, 1u, 3001) == NULL);
    /* Full: the oldest entry is the one forgotten. */
    for (i = 0; i < TN_REPLY_ENTRIES + 1u; ++i) {
        tn_reply_cache_store(&c, 0xFFFD, (uint16_t)(100 + i), TN_TYPE_STOP, 1u, 4000 + i, 0u, NULL,
                             0);
    }
    CHECK(tn_reply_cache_lookup(&c, 0xFFFD, 100, TN_TYPE_STOP, 1u, 4100) == NULL);
    CHECK(tn_reply_cache_lookup(&c, 0xFFFD, 101, TN_TYPE_STOP, 1u, 4100) != NULL);
    CHECK(sizeof(tn_reply_entry) <= 40u);
}

/* MotorWatch: an invalid reading or a jump beyond ω·dt + slack latches ENCODER at once; a
 * following error beyond 0.1 rad latches MOTOR only after 0.2 s, and not when unpowered;
 * Resume clears ENCODER only with valid readings, MOTOR always. */
static void test_motor_watch_rules(void)
{
    tn_motor_watch w;
    float cmd[3] = {0.5f, 0.5f, 0.5f}, rd[3] = {0.5f, 0.5f, 0.5f};
    const float held[3] = {0.5f, 0.5f + 40.0f * 0.004f, 0.5f}; /* the last valid reading */
    uint64_t t = 1000000u;
    tn_motor_watch_init(&w);
    CHECK(tn_motor_watch_check(&w, cmd, rd, t, true) == 0u);
    rd[1] = 0.5f + 40.0f * 0.004f; /* exactly ω·dt: within the bound (slack 2 counts) */
    CHECK(tn_motor_watch_check(&w, cmd, rd, t + 4000u, true) == 0u);
    rd[1] = 0.5f + 40.0f * 0.004f + 0.17f; /* a jump */
    CHECK(tn_motor_watch_check(&w, cmd, rd, t + 8000u, true) == TN_FAULT_ENCODER);
    CHECK(w.fault == TN_FAULT_ENCODER && w.joint == 1u && w.trips == 1u);
    CHECK(tn_motor_watch_check(&w, cmd, rd, t + 12000u, true) == 0u); /* latched: no re-check */
    rd[2] = NAN;
    CHECK(!tn_motor_watch_resume(&w, rd, held, t + 16000u) && w.fault == TN_FAULT_ENCODER);
    rd[1] = 0.5f + 1.5708f; /* valid but a quarter turn off what was held: still a fault */
    rd[2] = 0.5f;
    CHECK(!tn_motor_watch_resume(&w, rd, held, t + 18000u) && w.fault == TN_FAULT_ENCODER);
    rd[1] = 0.5f + 40.0f * 0.004f;
    CHECK(tn_motor_watch_resume(&w, rd, held, t + 20000u) && w.fault == 0u && w.joint == TN_NO_JOINT);
    cmd[1] = rd[1]; /* leg 1 now rests where it read */
    rd[0] = NAN;
    CHECK(tn_motor_watch_check(&w, cmd, rd, t + 24000u, true) == TN_FAULT_ENCODER);
    rd[0] = 0.5f;
    CHECK(tn_motor_watch_resume(&w, rd, held, t + 28000u));
    /* stall: leg 0 commanded 0.2 rad away and not moving */
    cmd[0] = 0.7f;
    t += 40000u;
    {
        uint32_t k;
        for (k = 0; k < 50u; ++k) { /* 0.196 s over the bound: no trip yet */
            CHECK(tn_motor_watch_check(&w, cmd, rd, t + k * 4000u, true) == 0u);
        }
        CHECK(tn_motor_watch_check(&w, cmd, rd, t + 50u * 4000u, true) == TN_FAULT_MOTOR);
        CHECK(w.joint == 0u);
        rd[0] = 0.52f; /* MOTOR clears whatever the reading (the jump check rebases) */
        CHECK(tn_motor_watch_resume(&w, rd, held, t + 51u * 4000u) && w.fault == 0u);
        t += 52u * 4000u;
        for (k = 0; k <= 60u; ++k) { /* unpowered: never a stall */
            CHECK(tn_motor_watch_check(&w, cmd, rd, t + k * 4000u, false) == 0u);
        }
    }
    /* a transient excursion shorter than 0.2 s does not trip */
    tn_motor_watch_init(&w);
    rd[0] = rd[1] = rd[2] = 0.5f;
    cmd[1] = cmd[2] = 0.5f;
    cmd[0] = 0.5f;
    CHECK(tn_motor_watch_check(&w, cmd, rd, t, true) == 0u);
    cmd[0] = 0.7f;
    CHECK(tn_motor_watch_check(&w, cmd, rd, t + 4000u, true) == 0u);
    CHECK(tn_motor_watch_check(&w, cmd, rd, t + 150000u, true) == 0u);
    cmd[0] = 0.5f;
    CHECK(tn_motor_watch_check(&w, cmd, rd, t + 154000u, true) == 0u);
    cmd[0] = 0.7f;
    CHECK(tn_motor_watch_check(&w, cmd, rd, t + 300000u, true) == 0u);
}

/* The query filter: a repeat of the same query within the window is seen; another body
 * under the same (src, seq), or the window passed, is new; the oldest is forgotten first. */
static void test_query_filter_marks_repeats(void)
{
    static tn_query_filter f;
    uint16_t k;
    memset(&f, 0, sizeof f);
    CHECK(!tn_query_seen(&f, 0xFFFD, 7, 0x20, 0xAB, 1000u));
    CHECK(tn_query_seen(&f, 0xFFFD, 7, 0x20, 0xAB, 1400u));
    CHECK(!tn_query_seen(&f, 0xFFFD, 7, 0x20, 0xAC, 1500u)); /* another body */
    CHECK(!tn_query_seen(&f, 0xFFFD, 7, 0x20, 0xAB, 1000u + TN_DEDUP_WINDOW_MS + 1u));
    for (k = 0; k < TN_QUERY_ENTRIES; ++k) {
        CHECK(!tn_query_seen(&f, 0xFFFD, (uint16_t)(100u + k), 0x05, 0, 5000u));
    }
    CHECK(tn_query_seen(&f, 0xFFFD, 100u + TN_QUERY_ENTRIES - 1u, 0x05, 0, 5001u));
    CHECK(!tn_query_seen(&f, 0xFFFD, 7, 0x20, 0xAC, 5002u)); /* long gone */
}

int main(void)
{
    test_crc_check_value();
    test_cobs_round_trips_and_canonical_long_block();
    test_msgpack_reads_the_canonical_set_only();
    test_receiver_too_long_then_resync();
    test_reframe_changes_only_hops();
    test_trajectory_arrives_synchronised_within_limits();
    test_flood_filter_window_and_capacity();
    test_reply_cache_replays_only_the_same_request();
    test_motor_watch_rules();
    test_query_filter_marks_repeats();
    printf("%u passed, %u failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
