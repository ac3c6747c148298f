/* What a tile reports (tilenet/agent/reports.py): StateReport, NeighbourReport, the
 * state stream paced to the link budget (tilenet/agent/streaming.py). */
#include <string.h>

#include "tn_internal.h"

static float clip_pi(float x)
{
    return x < -TN_PI_F ? -TN_PI_F : x > TN_PI_F ? TN_PI_F : x;
}

static uint8_t mode_of(const tn_tile *t)
{
    if (tn_gen_estopped(&t->gen)) return TN_MODE_ESTOP;
    if (t->watchdog.latched || t->safe_hold || t->motor.fault) return TN_MODE_SAFE_HOLD;
    if (t->gen.mode == TN_GEN_VIBRATE) return TN_MODE_VIBRATING;
    if (t->have_setpoint && t->setpoint.moving) return TN_MODE_MOVING;
    return TN_MODE_IDLE;
}

void tn_state_report(tn_tile *t, tn_body *out)
{
    tn_msg_state_report *s = &out->as.state_report;
    const float *target = tn_gen_target(&t->gen);
    float pose[3];
    uint16_t faults = 0;
    int i;
    out->type = TN_TYPE_STATE_REPORT;
    if (t->watchdog.latched) faults |= TN_FAULT_WATCHDOG_LATCHED;
    if (tn_gen_estopped(&t->gen)) faults |= TN_FAULT_ESTOP_LATCHED;
    if (!t->calibrated) faults |= TN_FAULT_NOT_CALIBRATED;
    if (!tn_enumerated(t)) faults |= TN_FAULT_NOT_ENUMERATED;
    if (t->saturated) faults |= TN_FAULT_SATURATED;
    faults |= t->motor.fault; /* ENCODER / MOTOR, latched until Resume */
    tn_current_pose_now(t, pose);
    s->delta = pose[0];
    s->phi = pose[1];
    s->r = pose[2];
    for (i = 0; i < 3; ++i) {
        s->joint_target[i] = clip_pi(target[i]);
        s->joint_measured[i] = clip_pi(t->measured[i]);
    }
    s->moving = t->have_setpoint && t->setpoint.moving;
    s->mode = mode_of(t);
    s->faults = faults;
    memcpy(s->decode_errors, t->decode_errors, sizeof s->decode_errors);
    s->route_drops = t->counters.route_drops;
    s->executed = t->counters.executed;
}

void tn_neighbour_report(tn_tile *t, uint64_t now, tn_body *out)
{
    tn_msg_neighbour_report *r = &out->as.neighbour_report;
    uint8_t p;
    out->type = TN_TYPE_NEIGHBOUR_REPORT;
    r->yaw = t->yaw;
    for (p = 0; p < 4u; ++p) {
        r->link_up[p] = tn_port_up(t, p, now);
        r->neighbour[p] = t->ports[p].neighbour;
        r->neighbour_port[p] = t->ports[p].neighbour_port;
        r->miswired[p] = t->ports[p].miswired;
    }
}

static tn_header own_header(tn_tile *t, uint16_t dst)
{
    tn_header h;
    memset(&h, 0, sizeof h);
    h.seq = tn_next_seq(t);
    h.src = t->address;
    h.dst = dst;
    h.hop_limit = TN_DEFAULT_HOP_LIMIT;
    return h;
}

void tn_send_state(tn_tile *t, uint16_t dst)
{
    tn_body b;
    tn_header h = own_header(t, dst);
    tn_state_report(t, &b);
    if (dst == TN_ADDR_HOST && t->host_attached) {
        (void)tn_send_on(t, TN_PORT_USB, &h, &b);
    } else {
        tn_originate(t, &h, &b);
    }
}

void tn_report_neighbours(tn_tile *t, uint64_t now)
{
    tn_body b;
    tn_header h = own_header(t, TN_ADDR_HOST);
    tn_neighbour_report(t, now, &b);
    if (t->host_attached) {
        (void)tn_send_on(t, TN_PORT_USB, &h, &b);
    } else {
        tn_originate(t, &h, &b);
    }
}

float tn_start_stream(tn_tile *t, float rate, uint16_t dst, uint64_t now)
{
    /* §1.3: the array size learned at enumeration; a tile that does not know it assumes
     * 1024 tiles. Every report crosses the root's link: share × frames/s ÷ tiles. */
    uint32_t tiles = (uint32_t)t->route.rows * (uint32_t)t->route.cols;
    float frames_per_s = t->variables[TN_CFG_LINK_BAUD] /
                         (float)(TN_STATE_REPORT_WIRE_BYTES * TN_BITS_PER_BYTE);
    float cap = t->config.stream_share * frames_per_s / (float)(tiles ? tiles : 1024u);
    float granted = tn_stream_start(&t->stream, rate, cap, now);
    t->stream.dst = dst;
    t->variables[TN_CFG_STREAM_RATE] = granted;
    return granted;
}
