/* Motor fault detection (see tn_motor_faults.h; tilenet/agent/motor_faults.py). */
#include "tn_motor_faults.h"

#include <math.h>
#include <string.h>

#include "generated/tn_catalogue.h"
#include "tn_angles.h"

/* |diff| wrapped into [−π, π), rad. */
static float wrapped_abs(float diff)
{
    float d = fmodf(diff + TN_PI_F, TN_TWO_PI_F);
    if (d < 0.0f) d += TN_TWO_PI_F;
    return fabsf(d - TN_PI_F);
}

bool tn_readings_valid(const float reading[3])
{
    return isfinite(reading[0]) && isfinite(reading[1]) && isfinite(reading[2]);
}

void tn_motor_watch_init(tn_motor_watch *w)
{
    memset(w, 0, sizeof *w);
    w->joint = TN_NO_JOINT;
}

static uint8_t latch(tn_motor_watch *w, uint8_t fault, int joint)
{
    w->fault = fault;
    w->joint = (uint8_t)joint;
    w->trips += 1u;
    memset(w->over, 0, sizeof w->over);
    return fault;
}

/* `bound`: the largest plausible change since the last reading, rad. */
static bool encoder_implausible(const tn_motor_watch *w, int i, float reading, float bound)
{
    if (!isfinite(reading)) return true;
    if (!w->have_last) return false;
    return wrapped_abs(reading - w->last_reading[i]) > bound;
}

uint8_t tn_motor_watch_check(tn_motor_watch *w, const float commanded[3], const float reading[3],
                             uint64_t now, bool energised)
{
    float bound;
    int i;
    if (w->fault) return 0u;
    bound = TN_MAX_JOINT_SPEED * ((float)(now - w->last_us) * 1e-6f) +
            (float)TN_ENCODER_SLACK_COUNTS * TN_RAD_PER_COUNT;
    for (i = 0; i < 3; ++i) {
        if (encoder_implausible(w, i, reading[i], bound)) return latch(w, TN_FAULT_ENCODER, i);
    }
    memcpy(w->last_reading, reading, sizeof w->last_reading);
    w->have_last = true;
    w->last_us = now;
    for (i = 0; i < 3; ++i) {
        if (wrapped_abs(commanded[i] - reading[i]) <= TN_STALL_ERROR) {
            w->over[i] = false;
            continue;
        }
        if (!w->over[i]) {
            w->over[i] = true;
            w->over_since_us[i] = now;
        }
        if (now - w->over_since_us[i] >= TN_STALL_TIME_US) {
            if (energised) return latch(w, TN_FAULT_MOTOR, i);
            w->over[i] = false;
        }
    }
    return 0u;
}

void tn_motor_watch_rebase(tn_motor_watch *w, const float reading[3], uint64_t now)
{
    if (tn_readings_valid(reading)) {
        memcpy(w->last_reading, reading, sizeof w->last_reading);
        w->have_last = true;
        w->last_us = now;
    }
    memset(w->over, 0, sizeof w->over);
}

bool tn_motor_watch_resume(tn_motor_watch *w, const float reading[3], const float held[3],
                           uint64_t now)
{
    int i;
    if (!w->fault) return true;
    if (w->fault & TN_FAULT_ENCODER) {
        if (!tn_readings_valid(reading)) return false;
        for (i = 0; i < 3; ++i) {
            if (wrapped_abs(reading[i] - held[i]) > TN_STALL_ERROR) return false;
        }
    }
    w->fault = 0u;
    w->joint = TN_NO_JOINT;
    tn_motor_watch_rebase(w, reading, now);
    return true;
}
