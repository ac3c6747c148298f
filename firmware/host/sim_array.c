/* The host build's simulated array (see sim_array.h). The motor model is SimpleFOC's
 * angle mode reduced to its outer loop — ω = P·(θ* − θ) + ω_ff, clipped to the velocity
 * limit, integrated at 0.5 ms substeps — with an AS5048A reading floor(θ/LSB) mod 16384.
 * P = 50 /s and the 20 rad/s limit are stated assumptions (a stepper under SimpleFOC's
 * default angle P of 20 with a velocity loop is of that order); the conformance cases
 * only need the legs to settle within 2 counts, which any stable P gives within ~0.2 s. */
#include "sim_array.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/tn_angles.h"

#define MOTOR_P 50.0f           /* 1/s, angle loop gain (assumption, see above) */
#define MOTOR_VLIMIT 20.0f      /* rad/s */
#define MOTOR_SUBSTEP_US 500u
#define LSB TN_RAD_PER_COUNT

static sim_tile *tile_at(sim_array *a, int r, int c)
{
    if (r < 0 || c < 0 || r >= a->rows || c >= a->cols) return NULL;
    return &a->tiles[r * a->cols + c];
}

/* The tile and port at the other end of tile s's physical port p (yaw 0). */
static sim_tile *peer(sim_array *a, const sim_tile *s, uint8_t p, uint8_t *peer_port)
{
    static const int dr[4] = {-1, 0, 1, 0}, dc[4] = {0, 1, 0, -1};
    *peer_port = tn_opposite(p);
    return tile_at(a, s->row + dr[p], s->col + dc[p]);
}

static void inbox_put(sim_inbox *in, const uint8_t *data, uint32_t n)
{
    uint32_t i;
    for (i = 0; i < n && in->len < SIM_INBOX_BYTES; ++i) {
        in->data[(in->head + in->len) % SIM_INBOX_BYTES] = data[i];
        in->len += 1u;
    }
}

static size_t hal_read(void *ctx, uint8_t port, uint8_t *buf, size_t cap)
{
    sim_inbox *in = &((sim_tile *)ctx)->inbox[port];
    size_t n = 0;
    while (n < cap && in->len > 0) {
        buf[n++] = in->data[in->head];
        in->head = (in->head + 1u) % SIM_INBOX_BYTES;
        in->len -= 1u;
    }
    return n;
}

static bool line_send(sim_line *l, const uint8_t *frame, size_t len, uint64_t now, float baud)
{
    uint64_t start;
    uint32_t i, slot;
    if (l->len + len > SIM_QUEUE_BYTES || l->frames >= 64u) {
        l->dropped += 1u;
        return false;
    }
    for (i = 0; i < len; ++i) l->data[(l->head + l->len + i) % SIM_QUEUE_BYTES] = frame[i];
    l->len += (uint32_t)len;
    start = l->busy_until > now ? l->busy_until : now;
    l->busy_until = start + (uint64_t)((float)len * (float)TN_BITS_PER_BYTE * 1e6f / baud + 0.5f);
    slot = (l->frame_head + l->frames) % 64u;
    l->frame_end[slot] = (uint32_t)len;
    l->frame_due[slot] = l->busy_until;
    l->frames += 1u;
    return true;
}

static bool hal_write(void *ctx, uint8_t port, const uint8_t *frame, size_t len)
{
    sim_tile *s = ctx;
    sim_array *a = s->array;
    uint8_t pp;
    if (port == TN_PORT_USB) {
        uint32_t i;
        if (s != &a->tiles[0] || a->usb_out_len + len > sizeof a->usb_out) {
            a->usb_dropped += 1u;
            return false;
        }
        for (i = 0; i < len; ++i) {
            a->usb_out[(a->usb_out_head + a->usb_out_len + i) % sizeof a->usb_out] = frame[i];
        }
        a->usb_out_len += (uint32_t)len;
        a->frames_to_host += 1u;
        return true;
    }
    if (peer(a, s, port, &pp) == NULL) return false;
    return line_send(&a->lines[(size_t)(s - a->tiles) * 4u + port], frame, len, a->now, a->baud);
}

static void motor_advance(sim_tile *s, uint64_t now)
{
    while (s->motor_t + MOTOR_SUBSTEP_US <= now) {
        int i;
        for (i = 0; i < 3; ++i) {
            float w;
            if (s->fault[i] == SIM_FAULT_STALL) continue; /* jammed where it is */
            w = MOTOR_P * (s->target[i] - s->shaft[i]) + s->feedforward[i];
            if (w > MOTOR_VLIMIT) w = MOTOR_VLIMIT;
            if (w < -MOTOR_VLIMIT) w = -MOTOR_VLIMIT;
            s->shaft[i] += w * ((float)MOTOR_SUBSTEP_US * 1e-6f);
        }
        s->motor_t += MOTOR_SUBSTEP_US;
    }
}

static void hal_motor_command(void *ctx, const float shaft[3], const float velocity[3])
{
    sim_tile *s = ctx;
    motor_advance(s, s->array->now);
    memcpy(s->target, shaft, sizeof s->target);
    memcpy(s->feedforward, velocity, sizeof s->feedforward);
}

static uint8_t hal_encoder_read(void *ctx, uint16_t counts[3])
{
    sim_tile *s = ctx;
    uint8_t invalid = 0;
    int i;
    motor_advance(s, s->array->now);
    for (i = 0; i < 3; ++i) {
        long c = (long)floorf(s->shaft[i] / LSB);
        c %= (long)TN_ENCODER_COUNTS;
        if (c < 0) c += (long)TN_ENCODER_COUNTS;
        if (s->fault[i] == SIM_FAULT_ENCODER_JUMP) c = (c + (long)(TN_ENCODER_COUNTS / 4u)) % (long)TN_ENCODER_COUNTS;
        counts[i] = (uint16_t)c;
        if (s->fault[i] == SIM_FAULT_ENCODER_INVALID) invalid = (uint8_t)(invalid | (1u << i));
    }
    return invalid;
}

static bool hal_store_load(void *ctx, uint8_t *buf, size_t len)
{
    sim_tile *s = ctx;
    if (!s->stored || len > sizeof s->store) return false;
    memcpy(buf, s->store, len);
    return true;
}

static bool hal_store_save(void *ctx, const uint8_t *buf, size_t len)
{
    sim_tile *s = ctx;
    if (len > sizeof s->store) return false;
    memcpy(s->store, buf, len);
    s->stored = true;
    return true;
}

static void hal_indicator(void *ctx, bool on)
{
    sim_tile *s = ctx;
    s->indicator_on = on;
    if (on) s->indicator_blinks += 1u;
}

/* InjectMotorFault: what the leg's encoder reports, or a jammed leg (SIM_FAULT_*). */
static void hal_inject_motor_fault(void *ctx, uint8_t joint, uint8_t kind)
{
    sim_tile *s = ctx;
    if (joint < 3u) {
        motor_advance(s, s->array->now); /* a stall jams the leg where it is now */
        s->fault[joint] = kind;
    }
}

static uint64_t hal_micros(void *ctx)
{
    return ((sim_tile *)ctx)->array->now;
}

bool sim_array_create(sim_array *a, int rows, int cols, float baud, uint64_t now)
{
    tn_array_geometry geom;
    tn_tile_geometry tg;
    float neutral[3];
    int r, c, i;
    memset(a, 0, sizeof *a);
    a->rows = rows;
    a->cols = cols;
    a->baud = baud;
    a->now = now;
    a->tiles = calloc((size_t)(rows * cols), sizeof *a->tiles);
    a->lines = calloc((size_t)(rows * cols) * 4u, sizeof *a->lines);
    if (a->tiles == NULL || a->lines == NULL) return false;
    tn_array_geometry_default(&geom);
    tn_tile_geometry_default(&tg);
    if (tn_joint_angles_from_pose(&tg, 0.0f, 0.0f, 90.0f, neutral, NULL) != TN_IK_OK) return false;
    for (r = 0; r < rows; ++r) {
        for (c = 0; c < cols; ++c) {
            sim_tile *s = tile_at(a, r, c);
            tn_tile_config cfg;
            uint8_t p, pp;
            s->array = a;
            s->row = r;
            s->col = c;
            s->motor_t = now;
            for (i = 0; i < 3; ++i) s->shaft[i] = s->target[i] = neutral[i];
            s->hal.ctx = s;
            s->hal.write = hal_write;
            s->hal.read = hal_read;
            s->hal.motor_command = hal_motor_command;
            s->hal.encoder_read = hal_encoder_read;
            s->hal.store_load = hal_store_load;
            s->hal.store_save = hal_store_save;
            s->hal.micros = hal_micros;
            s->hal.indicator = hal_indicator;
            s->hal.inject_motor_fault = hal_inject_motor_fault;
            tn_tile_config_default(&cfg);
            cfg.capabilities |= TN_CAP_FAULT_INJECTION; /* hal_inject_motor_fault */
            cfg.connected = (r == 0 && c == 0) ? (uint8_t)(1u << TN_PORT_USB) : 0u;
            for (p = 0; p < 4u; ++p) {
                if (peer(a, s, p, &pp) != NULL) cfg.connected = (uint8_t)(cfg.connected | (1u << p));
            }
            /* A hardware serial of its own: "FW", a version byte, row, col. */
            cfg.unique_id_len = 8;
            memcpy(cfg.unique_id, "FWC\x01", 4);
            cfg.unique_id[4] = (uint8_t)r;
            cfg.unique_id[5] = (uint8_t)c;
            cfg.unique_id[6] = (uint8_t)rows;
            cfg.unique_id[7] = (uint8_t)cols;
            tn_tile_init(&s->tile, &s->hal, &cfg, &geom, now);
        }
    }
    return true;
}

void sim_array_destroy(sim_array *a)
{
    free(a->tiles);
    free(a->lines);
    a->tiles = NULL;
    a->lines = NULL;
}

static void deliver_lines(sim_array *a)
{
    size_t k, n = (size_t)(a->rows * a->cols) * 4u;
    for (k = 0; k < n; ++k) {
        sim_line *l = &a->lines[k];
        sim_tile *from = &a->tiles[k / 4u];
        uint8_t pp;
        sim_tile *to = peer(a, from, (uint8_t)(k % 4u), &pp);
        while (l->frames > 0 && l->frame_due[l->frame_head] <= a->now) {
            uint32_t len = l->frame_end[l->frame_head], i;
            uint8_t frame[TN_MAX_FRAME_WIRE_BYTES];
            for (i = 0; i < len; ++i) frame[i] = l->data[(l->head + i) % SIM_QUEUE_BYTES];
            l->head = (l->head + len) % SIM_QUEUE_BYTES;
            l->len -= len;
            l->frame_head = (l->frame_head + 1u) % 64u;
            l->frames -= 1u;
            if (to != NULL) inbox_put(&to->inbox[pp], frame, len);
        }
    }
}

void sim_array_step(sim_array *a, uint64_t now)
{
    int i;
    a->now = now;
    deliver_lines(a);
    for (i = 0; i < a->rows * a->cols; ++i) tn_tile_poll(&a->tiles[i].tile);
}

void sim_array_from_host(sim_array *a, const uint8_t *data, size_t len)
{
    const uint8_t *p = data;
    size_t i;
    for (i = 0; i < len; ++i) {
        if (data[i] == 0) a->frames_from_host += 1u;
    }
    inbox_put(&a->tiles[0].inbox[TN_PORT_USB], p, (uint32_t)len);
}

uint64_t sim_array_next_event(const sim_array *a)
{
    uint64_t next = UINT64_MAX;
    size_t k, n = (size_t)(a->rows * a->cols);
    for (k = 0; k < n; ++k) {
        if (a->tiles[k].tile.next_tick_us < next) next = a->tiles[k].tile.next_tick_us;
    }
    for (k = 0; k < n * 4u; ++k) {
        const sim_line *l = &a->lines[k];
        if (l->frames > 0 && l->frame_due[l->frame_head] < next) next = l->frame_due[l->frame_head];
    }
    return next;
}

void sim_array_final_hold(sim_array *a, uint64_t now)
{
    int i;
    a->now = now;
    for (i = 0; i < a->rows * a->cols; ++i) tn_tile_final_hold(&a->tiles[i].tile, now);
}
