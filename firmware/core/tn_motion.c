/* The Motion service (tilenet/agent/motion.py): IK in the tile's own frame, saturation,
 * the strain check, trajectory start and stop, the neighbour announcement. */
#include <math.h>
#include <string.h>

#include "tn_internal.h"
#include "tn_strain.h"

static float wrap_pi(float a)
{
    while (a >= TN_PI_F) a -= TN_TWO_PI_F;
    while (a < -TN_PI_F) a += TN_TWO_PI_F;
    return a;
}

static float clampf(float x, float lo, float hi)
{
    return x < lo ? lo : x > hi ? hi : x;
}

static float yaw_rad(const tn_tile *t)
{
    return (float)t->yaw * TN_HALF_PI_F;
}

void tn_pose_from_theta(const tn_tile *t, const float theta[3], float pose[3])
{
    float d, p, r;
    tn_pose_from_joint_angles(&t->geometry, theta, &d, &p, &r);
    /* Clamped into the wire ranges: δ [−π, π), φ [0, π/2], r [0, 500] mm. */
    pose[0] = p < 1e-6f ? 0.0f : wrap_pi(d + yaw_rad(t));
    pose[1] = clampf(p, 0.0f, TN_HALF_PI_F);
    pose[2] = clampf(r, 0.0f, 500.0f);
}

void tn_read_encoders(tn_tile *t, float reading[3])
{
    uint16_t counts[3];
    uint8_t invalid;
    int i;
    invalid = t->hal->encoder_read(t->hal->ctx, counts);
    for (i = 0; i < 3; ++i) {
        int32_t diff = (int32_t)counts[i] - (int32_t)t->calibration.zero[i];
        diff = ((diff % (int32_t)TN_ENCODER_COUNTS) + (int32_t)TN_ENCODER_COUNTS) %
               (int32_t)TN_ENCODER_COUNTS;
        if (diff >= (int32_t)(TN_ENCODER_COUNTS / 2u)) diff -= (int32_t)TN_ENCODER_COUNTS;
        if (t->calibration.reversed[i]) diff = -diff;
        reading[i] = (invalid & (1u << i)) ? NAN : (float)diff * TN_RAD_PER_COUNT;
    }
}

void tn_read_measured(tn_tile *t)
{
    float reading[3];
    tn_read_encoders(t, reading);
    if (tn_readings_valid(reading)) memcpy(t->measured, reading, sizeof t->measured);
}

void tn_current_pose_now(tn_tile *t, float pose[3])
{
    tn_pose_from_theta(t, t->measured, pose);
    memcpy(t->current_pose, pose, sizeof t->current_pose);
}

bool tn_latched(const tn_tile *t)
{
    return t->watchdog.latched || t->motor.fault != 0u || tn_gen_estopped(&t->gen);
}

tn_reply tn_solve_pose(tn_tile *t, float delta, float phi, float r, bool saturate,
                       float theta[3], float pose[3], bool *saturated)
{
    float delta_tile = delta - yaw_rad(t), phi_taken;
    uint8_t reason;
    while (delta_tile < 0.0f) delta_tile += TN_TWO_PI_F;
    while (delta_tile >= TN_TWO_PI_F) delta_tile -= TN_TWO_PI_F;
    reason = tn_joint_angles_from_pose(&t->geometry, delta_tile, phi, r, theta, NULL);
    pose[0] = delta;
    pose[2] = r;
    *saturated = false;
    if (reason == TN_IK_OK) {
        pose[1] = phi;
        return tn_answer_none();
    }
    if (!saturate) return tn_refused(TN_NACK_UNREACHABLE_POSE, reason);
    /* φ' is already a float32 this IK accepts and ≤ φ: the reported pose is reachable as
     * it arrives (§7.2). */
    if (tn_saturate_pose(&t->geometry, delta_tile, phi, r, &phi_taken, theta, NULL) != TN_IK_OK) {
        return tn_refused(TN_NACK_UNREACHABLE_POSE, reason);
    }
    pose[1] = phi_taken;
    *saturated = true;
    return tn_answer_none();
}

tn_reply tn_check_strain(tn_tile *t, const float pose[3], uint64_t now)
{
    uint8_t d;
    if (!tn_enumerated(t)) return tn_answer_none();
    d = tn_neighbours_violation(t, pose, now);
    return d == TN_NO_PORT ? tn_answer_none() : tn_refused(TN_NACK_STRAIN_LIMIT, d);
}

void tn_hold_measured(tn_tile *t, uint64_t now)
{
    float theta0[3];
    int i;
    /* An untrusted reading (invalid, or any while ENCODER is latched) is not held: the
     * last valid one is. */
    if (!(t->motor.fault & TN_FAULT_ENCODER)) tn_read_measured(t);
    tn_motor_watch_rebase(&t->motor, t->measured, now);
    for (i = 0; i < 3; ++i) {
        theta0[i] = clampf(t->measured[i], t->geometry.theta_min, t->geometry.theta_max);
    }
    (void)tn_gen_init(&t->gen, &t->geometry, theta0, now, t->variables[TN_CFG_SETPOINT_RATE],
                      t->variables[TN_CFG_VEL_MAX], t->variables[TN_CFG_ACC_MAX]);
    t->pending.active = false;
    tn_current_pose_now(t, t->current_pose);
}

void tn_hold_here(tn_tile *t, uint64_t now)
{
    tn_hold_measured(t, now);
    memcpy(t->target_pose, t->current_pose, sizeof t->target_pose);
}

/* Motion._brake: discard pending and staged moves, brake to rest (latched or not). */
static void brake(tn_tile *t, uint64_t now, bool latch)
{
    t->pending.active = false;
    t->staged.active = false;
    if (latch) {
        tn_gen_emergency_stop(&t->gen, now);
    } else {
        tn_gen_hold(&t->gen, now);
    }
    tn_pose_from_theta(t, tn_gen_target(&t->gen), t->target_pose);
}

void tn_stop(tn_tile *t, uint64_t now) { brake(t, now, false); }

void tn_emergency_stop(tn_tile *t, uint64_t now) { brake(t, now, true); }

tn_reply tn_start_move(tn_tile *t, const float theta[3], const float pose[3], uint64_t now,
                       bool saturated)
{
    if (tn_gen_move_to(&t->gen, theta, now) != 0) return tn_refused(TN_NACK_JOINT_LIMIT, 0);
    memcpy(t->target_pose, pose, sizeof t->target_pose);
    t->saturated = saturated;
    t->safe_hold = false;
    t->pending.active = false;
    tn_announce(t, now);
    return tn_answer_none();
}

void tn_start_committed(tn_tile *t, uint64_t now)
{
    tn_pending_start p = t->pending;
    t->pending.active = false;
    /* Planned from the requested start: tiles whose ticks are not aligned start together. */
    if (tn_gen_move_to(&t->gen, p.theta, p.start_us < now ? p.start_us : now) != 0) return;
    memcpy(t->target_pose, p.pose, sizeof t->target_pose);
    t->safe_hold = false;
    tn_announce(t, now);
}

void tn_announce(tn_tile *t, uint64_t now)
{
    tn_header h;
    tn_body b;
    float cur[3];
    (void)now;
    tn_current_pose_now(t, cur);
    memset(&h, 0, sizeof h);
    h.seq = tn_next_seq(t);
    h.src = t->address;
    h.dst = TN_ADDR_LOCAL;
    h.hop_limit = 1;
    b.type = TN_TYPE_NEIGHBOUR_POSE;
    b.as.neighbour_pose.delta = cur[0];
    b.as.neighbour_pose.phi = cur[1];
    b.as.neighbour_pose.r = cur[2];
    b.as.neighbour_pose.target_delta = t->target_pose[0];
    b.as.neighbour_pose.target_phi = t->target_pose[1];
    b.as.neighbour_pose.target_r = t->target_pose[2];
    tn_send_on_links(t, &h, &b);
}

void tn_apply_variables(tn_tile *t, uint64_t now)
{
    float *v = t->variables;
    t->geometry.theta_min = v[TN_CFG_THETA_MIN];
    t->geometry.theta_max = v[TN_CFG_THETA_MAX];
    t->gen.vel_max = v[TN_CFG_VEL_MAX];
    t->gen.acc_max = v[TN_CFG_ACC_MAX];
    tn_watchdog_set_timeout(&t->watchdog, (uint32_t)(v[TN_CFG_HEARTBEAT_TIMEOUT] * 1e6f), now);
    t->period_us = (uint32_t)(1e6f / v[TN_CFG_SETPOINT_RATE] + 0.5f);
}
