/* Motion requests (tilenet/agent/handlers/motion.py): SetPose, SetJointAngles, Hold,
 * Vibrate, StagePose / Commit, Stop, EmergencyStop, Resume. A refusal never moves a motor. */
#include <string.h>

#include "tn_internal.h"

static tn_reply pose_taken(const float pose[3], bool saturated, uint8_t hops)
{
    tn_reply r = tn_answer_none();
    r.kind = TN_ANSWER_BODY;
    r.body.type = TN_TYPE_POSE_TAKEN;
    r.body.as.pose_taken.delta = pose[0];
    r.body.as.pose_taken.phi = pose[1];
    r.body.as.pose_taken.r = pose[2];
    r.body.as.pose_taken.saturated = saturated;
    r.body.as.pose_taken.request_hops = hops;
    return r;
}

tn_reply handle_set_pose(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    const tn_msg_set_pose *b = &msg->body.as.set_pose;
    float theta[3], pose[3];
    bool saturated;
    tn_reply r;
    (void)port;
    /* Poses are array-frame: without the mounting yaw δ cannot be converted. */
    if (!tn_enumerated(t)) return tn_refused(TN_NACK_NOT_ENUMERATED, 0);
    r = tn_solve_pose(t, b->delta, b->phi, b->r, b->saturate, theta, pose, &saturated);
    if (r.kind == TN_ANSWER_REFUSED) return r;
    r = tn_check_strain(t, pose, now);
    if (r.kind == TN_ANSWER_REFUSED) return r;
    r = tn_start_move(t, theta, pose, now, saturated);
    if (r.kind == TN_ANSWER_REFUSED) return r;
    return pose_taken(pose, saturated, msg->h.hops);
}

tn_reply handle_set_joint_angles(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    const float *theta = msg->body.as.set_joint_angles.theta;
    float pose[3];
    tn_reply r;
    uint32_t i;
    (void)port;
    for (i = 0; i < 3u; ++i) {
        if (!(t->geometry.theta_min <= theta[i] && theta[i] <= t->geometry.theta_max)) {
            return tn_refused(TN_NACK_JOINT_LIMIT, i + 1u);
        }
    }
    tn_pose_from_theta(t, theta, pose);
    r = tn_check_strain(t, pose, now);
    if (r.kind == TN_ANSWER_REFUSED) return r;
    return tn_start_move(t, theta, pose, now, false);
}

tn_reply handle_hold(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    (void)msg;
    (void)port;
    if (tn_gen_estopped(&t->gen)) return tn_answer_none(); /* holding; the latch stays */
    tn_hold_here(t, now);
    t->safe_hold = true;
    tn_announce(t, now);
    return tn_answer_none();
}

tn_reply handle_vibrate(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    const tn_msg_vibrate *b = &msg->body.as.vibrate;
    (void)port;
    if (b->amplitude == 0.0f) {
        if (t->gen.mode == TN_GEN_VIBRATE) tn_gen_hold(&t->gen, now);
        return tn_answer_none();
    }
    if (tn_gen_vibrate(&t->gen, now, b->amplitude, b->frequency) != 0) {
        return tn_refused(TN_NACK_BAD_VALUE, 0);
    }
    t->safe_hold = false;
    return tn_answer_none();
}

tn_reply handle_stage_pose(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    const tn_msg_stage_pose *b = &msg->body.as.stage_pose;
    float theta[3], pose[3];
    bool saturated;
    tn_reply r;
    (void)port;
    (void)now;
    if (!tn_enumerated(t)) return tn_refused(TN_NACK_NOT_ENUMERATED, 0);
    r = tn_solve_pose(t, b->delta, b->phi, b->r, b->saturate, theta, pose, &saturated);
    if (r.kind == TN_ANSWER_REFUSED) return r;
    /* No strain check: after the Commit the neighbours move to their own staged poses,
     * which this tile cannot know; the host checks the whole staged set (§7.3). */
    t->staged.active = true;
    t->staged.batch = b->batch;
    memcpy(t->staged.theta, theta, sizeof theta);
    memcpy(t->staged.pose, pose, sizeof pose);
    t->staged.saturated = saturated;
    return pose_taken(pose, saturated, msg->h.hops);
}

tn_reply handle_commit(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    const tn_msg_commit *b = &msg->body.as.commit;
    float hop_us, offset_us;
    (void)port;
    if (!t->staged.active || t->staged.batch != b->batch) {
        return tn_refused(TN_NACK_NO_STAGED_MOVE, b->batch);
    }
    t->staged.active = false;
    /* t_start = t_rx + max(0, D − h·T_hop), T_hop = n·10/baud + HOP_LATENCY (§7.3). */
    hop_us = (float)msg->wire_len * (float)TN_BITS_PER_BYTE * 1e6f /
                 t->variables[TN_CFG_LINK_BAUD] +
             t->variables[TN_CFG_HOP_LATENCY];
    offset_us = (float)b->start_delay_us - (float)msg->h.hops * hop_us;
    if (offset_us < 0.0f) offset_us = 0.0f;
    t->saturated = t->staged.saturated;
    t->pending.active = true;
    t->pending.start_us = now + (uint64_t)(offset_us + 0.5f);
    memcpy(t->pending.theta, t->staged.theta, sizeof t->pending.theta);
    memcpy(t->pending.pose, t->staged.pose, sizeof t->pending.pose);
    return tn_answer_none();
}

tn_reply handle_stop(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    (void)msg;
    (void)port;
    tn_stop(t, now); /* §7.3: Stop discards a staged move */
    return tn_answer_none();
}

tn_reply handle_emergency_stop(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    (void)msg;
    (void)port;
    tn_emergency_stop(t, now);
    return tn_answer_none();
}

tn_reply handle_resume(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    (void)msg;
    (void)port;
    tn_watchdog_resume(&t->watchdog); /* and disarmed until the next Heartbeat */
    if (tn_gen_estopped(&t->gen)) tn_gen_release(&t->gen, now);
    if (t->motor.fault) {
        float reading[3];
        tn_read_encoders(t, reading);
        if (tn_motor_watch_resume(&t->motor, reading, t->measured, now)) tn_hold_here(t, now);
    }
    return tn_answer_none();
}
