/* The fixed-rate loop (tilenet/agent/setpoint_loop.py): start a committed move when its
 * time has come, tick the generator, command the motors, read the encoders, check the
 * watchdog, do the housekeeping (link liveness, NeighbourPose, LinkState) and send a
 * due state-stream frame. */
#include <string.h>

#include "tn_internal.h"

void tn_command_motors(tn_tile *t, bool feedforward)
{
    float shaft[3], vel[3];
    int i;
    for (i = 0; i < 3; ++i) {
        float zero = (float)t->calibration.zero[i] * TN_RAD_PER_COUNT;
        float dir = t->calibration.reversed[i] ? -1.0f : 1.0f;
        shaft[i] = zero + dir * t->setpoint.theta[i];
        vel[i] = feedforward ? dir * t->setpoint.velocity_ff[i] : 0.0f;
    }
    t->hal->motor_command(t->hal->ctx, shaft, vel);
}

void tn_watchdog_trip(tn_tile *t, uint64_t now)
{
    if (!tn_gen_estopped(&t->gen)) tn_hold_here(t, now);
    t->safe_hold = true;
}

void tn_motor_fault_trip(tn_tile *t, uint64_t now)
{
    t->staged.active = false;
    if (!tn_gen_estopped(&t->gen)) tn_hold_here(t, now);
    t->safe_hold = true;
}

/* Read the encoders and apply the motor fault rules; a valid reading becomes measured. */
static void read_and_check(tn_tile *t, uint64_t now)
{
    float reading[3];
    tn_read_encoders(t, reading);
    if (!t->motor.fault) {
        if (tn_motor_watch_check(&t->motor, t->setpoint.theta, reading, now, true)) {
            tn_motor_fault_trip(t, now);
        } else {
            memcpy(t->measured, reading, sizeof t->measured);
        }
    } else if (!(t->motor.fault & TN_FAULT_ENCODER) && tn_readings_valid(reading)) {
        memcpy(t->measured, reading, sizeof t->measured);
    }
}

void tn_indicate(tn_tile *t, uint64_t now)
{
    /* 2 Hz: on for the first 250 ms of every 500 ms while identifying, then off. */
    bool on = now < t->identify_until_us && (now / 250000u) % 2u == 0u;
    if (on == t->indicator_on) return;
    t->indicator_on = on;
    if (t->hal->indicator != NULL) t->hal->indicator(t->hal->ctx, on);
}

void tn_housekeeping(tn_tile *t, uint64_t now)
{
    t->next_housekeeping_us = now + t->config.neighbour_period_us;
    tn_refresh_links(t, now);
    tn_announce(t, now);
    if (now >= t->next_link_state_us) tn_send_link_state(t, now);
}

void tn_tick(tn_tile *t, uint64_t now)
{
    if (t->pending.active && now >= t->pending.start_us) tn_start_committed(t, now);
    tn_gen_tick(&t->gen, now, &t->setpoint);
    t->have_setpoint = true;
    tn_command_motors(t, true);
    read_and_check(t, now);
    t->counters.ticks += 1u;
    if (tn_watchdog_check(&t->watchdog, now)) tn_watchdog_trip(t, now);
    if (now >= t->next_housekeeping_us) tn_housekeeping(t, now);
    if (tn_stream_due(&t->stream, now)) tn_send_state(t, t->stream.dst);
    if (t->identify_until_us != 0u || t->indicator_on) tn_indicate(t, now);
}
