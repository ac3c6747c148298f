/* Setpoint generator (see tn_setpoints.h). */
#include "tn_setpoints.h"

#include <math.h>
#include <string.h>

#include "tn_angles.h"

#define LIMIT_TOL 1e-6f

static float seconds_since(uint64_t now_us, uint64_t start_us)
{
    if (now_us <= start_us) return -(float)(start_us - now_us) * 1e-6f;
    return (float)(now_us - start_us) * 1e-6f;
}

static bool theta_ok(const tn_setpoint_generator *g, const float th[3])
{
    int i;
    for (i = 0; i < 3; ++i) {
        if (!isfinite(th[i]) || th[i] < g->geom->theta_min || th[i] > g->geom->theta_max) {
            return false;
        }
    }
    return true;
}

static void start(tn_setpoint_generator *g, uint8_t mode, uint64_t now_us)
{
    g->mode = mode;
    g->t_start_us = now_us;
    g->vib.active = false;
    g->fault = TN_SETPOINT_OK;
}

static bool vibrating(const tn_setpoint_generator *g, uint64_t now_us)
{
    return g->vib.active && now_us >= g->vib.start_us;
}

/* The commanded (q, v) to blend from. */
static void state(const tn_setpoint_generator *g, uint64_t now_us, float q[3], float v[3])
{
    int i;
    if (vibrating(g, now_us) || g->fault != TN_SETPOINT_OK) {
        for (i = 0; i < 3; ++i) {
            q[i] = g->last_theta[i];
            v[i] = 0.0f;
        }
        return;
    }
    tn_trajectory_sample(&g->traj, seconds_since(now_us, g->t_start_us), q, v);
}

bool tn_gen_init(tn_setpoint_generator *g, const tn_tile_geometry *geom, const float theta0[3],
                 uint64_t now_us, float rate_hz, float vel_max, float acc_max)
{
    memset(g, 0, sizeof *g);
    g->geom = geom;
    g->rate_hz = rate_hz;
    g->vel_max = vel_max;
    g->acc_max = acc_max;
    if (!theta_ok(g, theta0)) return false;
    tn_plan_hold(&g->traj, theta0);
    start(g, TN_GEN_HOLD, now_us);
    memcpy(g->last_theta, theta0, sizeof g->last_theta);
    return true;
}

uint8_t tn_gen_move_to(tn_setpoint_generator *g, const float target[3], uint64_t now_us)
{
    float q[3], v[3];
    tn_trajectory tr;
    if (!theta_ok(g, target)) return TN_GEN_REFUSED_LIMITS;
    if (g->mode == TN_GEN_ESTOP) return TN_GEN_REFUSED_ESTOP;
    state(g, now_us, q, v);
    if (!tn_plan_move(&tr, q, v, target, g->vel_max, g->acc_max)) return TN_GEN_REFUSED_VALUE;
    g->traj = tr;
    start(g, TN_GEN_MOVE, now_us);
    return 0;
}

/* Back to the vibration's centre from the last setpoint. */
static void plan_to_centre(tn_setpoint_generator *g)
{
    static const float zero[3] = {0.0f, 0.0f, 0.0f};
    if (!tn_plan_move(&g->traj, g->last_theta, zero, g->vib.centre_theta, g->vel_max,
                      g->acc_max)) {
        tn_plan_hold(&g->traj, g->last_theta);
    }
}

/* Decelerate from the state at now_us at acc_max to rest; at rest already, hold there. */
static void plan_stop_here(tn_setpoint_generator *g, uint64_t now_us)
{
    float q[3], v[3];
    state(g, now_us, q, v);
    if (!tn_plan_stop(&g->traj, q, v, g->acc_max)) tn_plan_hold(&g->traj, g->last_theta);
}

void tn_gen_hold(tn_setpoint_generator *g, uint64_t now_us)
{
    if (g->mode == TN_GEN_ESTOP) return;
    if (vibrating(g, now_us)) {
        plan_to_centre(g);
    } else {
        plan_stop_here(g, now_us);
    }
    start(g, TN_GEN_HOLD, now_us);
}

void tn_gen_emergency_stop(tn_setpoint_generator *g, uint64_t now_us)
{
    if (g->mode == TN_GEN_ESTOP) return;
    if (vibrating(g, now_us)) {
        tn_plan_hold(&g->traj, g->last_theta);
    } else {
        plan_stop_here(g, now_us);
    }
    start(g, TN_GEN_ESTOP, now_us);
}

void tn_gen_release(tn_setpoint_generator *g, uint64_t now_us)
{
    if (g->mode != TN_GEN_ESTOP && g->fault == TN_SETPOINT_OK) return;
    plan_stop_here(g, now_us);
    start(g, TN_GEN_HOLD, now_us);
}

uint8_t tn_gen_vibrate(tn_setpoint_generator *g, uint64_t now_us, float amplitude, float frequency)
{
    float q[3], v[3], centre[3], delta, phi, r, allowed;
    tn_vibration vib;
    if (!(isfinite(amplitude) && amplitude >= 0.0f)) return TN_GEN_REFUSED_VALUE;
    if (!(isfinite(frequency) && frequency > 0.0f && frequency <= 0.5f * g->rate_hz)) {
        return TN_GEN_REFUSED_VALUE;
    }
    if (g->mode == TN_GEN_ESTOP) return TN_GEN_REFUSED_ESTOP;
    if (vibrating(g, now_us)) {
        memcpy(centre, g->vib.centre_theta, sizeof centre);
        plan_to_centre(g);
    } else {
        state(g, now_us, q, v);
        memcpy(centre, g->traj.q_end, sizeof centre);
        if (!tn_plan_move(&g->traj, q, v, centre, g->vel_max, g->acc_max)) {
            return TN_GEN_REFUSED_VALUE;
        }
    }
    tn_pose_from_joint_angles(g->geom, centre, &delta, &phi, &r);
    allowed = tn_vibration_amplitude(g->geom, delta, phi, r, amplitude);
    vib.active = true;
    vib.delta = delta;
    vib.phi = phi;
    vib.r = r;
    vib.amplitude = allowed;
    vib.requested = amplitude;
    vib.omega = TN_TWO_PI_F * frequency;
    vib.period_us = (uint32_t)(1e6f / frequency + 0.5f);
    vib.start_us = now_us + (uint64_t)(g->traj.duration * 1e6f + 0.5f);
    memcpy(vib.centre_theta, centre, sizeof centre);
    start(g, TN_GEN_VIBRATE, now_us);
    g->vib = vib;
    return 0;
}

static void trip(tn_setpoint_generator *g, uint8_t fault, tn_setpoint *out)
{
    int i;
    g->fault = fault;
    g->vib.active = false;
    if (g->mode != TN_GEN_ESTOP) g->mode = TN_GEN_HOLD;
    tn_plan_hold(&g->traj, g->last_theta);
    for (i = 0; i < 3; ++i) {
        out->theta[i] = g->last_theta[i];
        out->velocity_ff[i] = 0.0f;
    }
    out->moving = false;
    out->mode = g->mode;
    out->fault = fault;
}

/* The final check every candidate passes. */
static void guard(tn_setpoint_generator *g, const float th[3], const float vel[3], bool moving,
                  tn_setpoint *out)
{
    float lo = g->geom->theta_min, hi = g->geom->theta_max;
    int i;
    for (i = 0; i < 3; ++i) {
        if (!isfinite(th[i]) || !isfinite(vel[i])) {
            trip(g, TN_SETPOINT_NOT_FINITE, out);
            return;
        }
        if (th[i] < lo - LIMIT_TOL || th[i] > hi + LIMIT_TOL) {
            trip(g, TN_SETPOINT_OUT_OF_LIMITS, out);
            return;
        }
    }
    for (i = 0; i < 3; ++i) {
        float t = th[i] < lo ? lo : th[i] > hi ? hi : th[i];
        g->last_theta[i] = t;
        out->theta[i] = t;
        out->velocity_ff[i] = moving ? vel[i] : 0.0f;
    }
    out->moving = moving;
    out->mode = g->mode;
    out->fault = g->fault;
}

static void vibration_at(const tn_setpoint_generator *g, uint64_t now_us, float th[3], float v[3])
{
    const tn_vibration *vib = &g->vib;
    float dth[3], t, phase, dr_dt;
    int i;
    if (vib->amplitude == 0.0f) {
        for (i = 0; i < 3; ++i) {
            th[i] = vib->centre_theta[i];
            v[i] = 0.0f;
        }
        return;
    }
    t = (float)((now_us - vib->start_us) % vib->period_us) * 1e-6f;
    phase = vib->omega * t;
    dr_dt = vib->amplitude * vib->omega * cosf(phase);
    if (tn_joint_angles_from_pose(g->geom, vib->delta, vib->phi,
                                  vib->r + vib->amplitude * sinf(phase), th, dth) != TN_IK_OK) {
        for (i = 0; i < 3; ++i) {
            th[i] = NAN; /* the guard trips: never a setpoint outside the limits */
            v[i] = 0.0f;
        }
        return;
    }
    for (i = 0; i < 3; ++i) v[i] = dth[i] * dr_dt;
}

void tn_gen_tick(tn_setpoint_generator *g, uint64_t now_us, tn_setpoint *out)
{
    float th[3], v[3];
    float t;
    if (vibrating(g, now_us)) {
        vibration_at(g, now_us, th, v);
        guard(g, th, v, true, out);
        return;
    }
    t = seconds_since(now_us, g->t_start_us);
    if (t >= g->traj.duration) {
        static const float zero[3] = {0.0f, 0.0f, 0.0f};
        guard(g, g->traj.q_end, zero, false, out);
        return;
    }
    tn_trajectory_sample(&g->traj, t, th, v);
    guard(g, th, v, true, out);
}

bool tn_gen_estopped(const tn_setpoint_generator *g)
{
    return g->mode == TN_GEN_ESTOP;
}

const float *tn_gen_target(const tn_setpoint_generator *g)
{
    return g->traj.q_end;
}
