/* Synchronised trapezoid profiles (see tn_trajectory.h); function names follow
 * tilenet/trajectory.py (_direction, _min_time, _duration, _coast_speed_for, _fill_leg). */
#include "tn_trajectory.h"

#include <math.h>

/* Below this a distance (rad) or speed (rad/s) counts as zero: far below one encoder
 * count (3.8e-4 rad) and near single precision's resolution at 1 rad. */
#define EPS 1e-7f

static bool finite3(const float v[3])
{
    return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]);
}

/* +1/−1: which way to travel after accounting for braking distance; 0: no motion. */
static float direction(float d, float v0, float a)
{
    float overshoot = d - v0 * fabsf(v0) / (2.0f * a);
    if (fabsf(overshoot) > EPS) return overshoot > 0.0f ? 1.0f : -1.0f;
    if (fabsf(v0) > EPS) return v0 > 0.0f ? 1.0f : -1.0f;
    return 0.0f;
}

/* Duration of the accelerate-coast-brake profile with coast speed vc. */
static float duration_of(float dist, float u0, float vc, float a)
{
    float d1, t1, coast;
    if (vc <= EPS) return fabsf(u0) / a;
    if (vc >= u0) {
        d1 = (vc * vc - u0 * u0) / (2.0f * a);
        t1 = (vc - u0) / a;
    } else {
        d1 = (u0 * u0 - vc * vc) / (2.0f * a);
        t1 = (u0 - vc) / a;
    }
    coast = dist - d1 - vc * vc / (2.0f * a);
    if (coast < 0.0f) coast = 0.0f;
    return t1 + coast / vc + vc / a;
}

/* Minimum duration and its coast speed, in the frame where travel is positive. */
static float min_time(float dist, float u0, float a, float vmax, float *vc_out)
{
    float e = dist + u0 * u0 / (2.0f * a);
    float peak = sqrtf(a * e > 0.0f ? a * e : 0.0f);
    float vc = peak < vmax ? peak : vmax;
    *vc_out = vc;
    return duration_of(dist, u0, vc, a);
}

/* The coast speed that makes the profile last `duration` (≥ the minimum). */
static float coast_speed_for(float dist, float u0, float a, float vmax, float duration)
{
    float vc_fast, e, b, disc, denom, v;
    float t_min = min_time(dist, u0, a, vmax, &vc_fast);
    if (duration <= t_min + 1e-6f) return vc_fast;
    if (u0 > EPS) {
        float c = dist - u0 * u0 / (2.0f * a);
        if (c <= EPS) return 0.0f;
        if (duration >= u0 / a + c / u0) {
            v = c / (duration - u0 / a);
            return v < vc_fast ? v : vc_fast;
        }
    }
    e = dist + u0 * u0 / (2.0f * a);
    b = a * duration + u0;
    disc = b * b - 4.0f * a * e;
    if (disc < 0.0f) disc = 0.0f;
    denom = b + sqrtf(disc);
    if (!(denom > 0.0f)) return vc_fast;
    v = 2.0f * a * e / denom; /* the smaller root, without cancellation */
    return v < vc_fast ? v : vc_fast;
}

/* Write leg i's segments for coast speed vc; return its end time. */
static float fill_leg(tn_trajectory *tr, int i, float q0, float v0, float q1, float s, float vc,
                      float a)
{
    float u0 = s * v0, dist = s * (q1 - q0), acc1, t1, d1, d3, coast, t2, t3;
    int k;
    if (s == 0.0f || (vc <= EPS && fabsf(u0) <= EPS)) {
        for (k = 0; k < TN_TRAJ_SEGMENTS; ++k) {
            tr->t_knots[i][k] = 0.0f;
            tr->q_knots[i][k] = q1;
            tr->v_knots[i][k] = 0.0f;
            tr->a_seg[i][k] = 0.0f;
        }
        return 0.0f;
    }
    acc1 = vc >= u0 ? a : -a;
    t1 = fabsf(vc - u0) / a;
    d1 = (vc * vc - u0 * u0) / (2.0f * acc1);
    d3 = vc * vc / (2.0f * a);
    coast = dist - d1 - d3;
    if (coast < 0.0f) coast = 0.0f;
    t2 = vc > EPS ? coast / vc : 0.0f;
    t3 = vc / a;
    tr->t_knots[i][0] = 0.0f;
    tr->t_knots[i][1] = t1;
    tr->t_knots[i][2] = t1 + t2;
    tr->t_knots[i][3] = t1 + t2 + t3;
    tr->v_knots[i][0] = v0;
    tr->v_knots[i][1] = s * vc;
    tr->v_knots[i][2] = s * vc;
    tr->v_knots[i][3] = 0.0f;
    tr->a_seg[i][0] = s * acc1;
    tr->a_seg[i][1] = 0.0f;
    tr->a_seg[i][2] = -s * a;
    tr->a_seg[i][3] = 0.0f;
    tr->q_knots[i][0] = q0;
    tr->q_knots[i][1] = q0 + s * d1;
    tr->q_knots[i][2] = q0 + s * (d1 + coast);
    tr->q_knots[i][3] = q1;
    return t1 + t2 + t3;
}

bool tn_plan_move(tn_trajectory *tr, const float q0[3], const float v0[3], const float q1[3],
                  float vel_max, float acc_max)
{
    float dirs[3], duration = 0.0f, end = 0.0f, vc;
    int i;
    if (!finite3(q0) || !finite3(v0) || !finite3(q1)) return false;
    if (!(isfinite(vel_max) && vel_max > 0.0f && isfinite(acc_max) && acc_max > 0.0f)) {
        return false;
    }
    for (i = 0; i < 3; ++i) {
        dirs[i] = direction(q1[i] - q0[i], v0[i], acc_max);
        if (dirs[i] != 0.0f) {
            float t = min_time(dirs[i] * (q1[i] - q0[i]), dirs[i] * v0[i], acc_max, vel_max, &vc);
            if (t > duration) duration = t;
        }
    }
    for (i = 0; i < 3; ++i) {
        float leg_end;
        vc = 0.0f;
        if (dirs[i] != 0.0f) {
            vc = coast_speed_for(dirs[i] * (q1[i] - q0[i]), dirs[i] * v0[i], acc_max, vel_max,
                                 duration);
        }
        leg_end = fill_leg(tr, i, q0[i], v0[i], q1[i], dirs[i], vc, acc_max);
        if (leg_end > end) end = leg_end;
        tr->q_end[i] = q1[i];
    }
    tr->duration = end;
    return true;
}

bool tn_plan_stop(tn_trajectory *tr, const float q0[3], const float v0[3], float acc_max)
{
    float end = 0.0f;
    int i, k;
    if (!finite3(q0) || !finite3(v0) || !(isfinite(acc_max) && acc_max > 0.0f)) return false;
    for (i = 0; i < 3; ++i) {
        float q = q0[i], v = v0[i];
        float t_stop = fabsf(v) / acc_max;
        float q_rest = q + v * fabsf(v) / (2.0f * acc_max);
        tr->q_end[i] = q_rest;
        tr->t_knots[i][0] = 0.0f;
        tr->q_knots[i][0] = q;
        tr->v_knots[i][0] = v;
        tr->a_seg[i][0] = t_stop > 0.0f ? -copysignf(acc_max, v) : 0.0f;
        for (k = 1; k < TN_TRAJ_SEGMENTS; ++k) {
            tr->t_knots[i][k] = t_stop;
            tr->q_knots[i][k] = q_rest;
            tr->v_knots[i][k] = 0.0f;
            tr->a_seg[i][k] = 0.0f;
        }
        if (t_stop > end) end = t_stop;
    }
    tr->duration = end;
    return true;
}

void tn_plan_hold(tn_trajectory *tr, const float q[3])
{
    static const float zero[3] = {0.0f, 0.0f, 0.0f};
    (void)tn_plan_stop(tr, q, zero, 1.0f);
}

void tn_trajectory_sample(const tn_trajectory *tr, float t, float q[3], float v[3])
{
    int i;
    if (t >= tr->duration) {
        for (i = 0; i < 3; ++i) {
            q[i] = tr->q_end[i];
            v[i] = 0.0f;
        }
        return;
    }
    if (t < 0.0f) t = 0.0f;
    for (i = 0; i < 3; ++i) {
        const float *tk = tr->t_knots[i];
        int k = t >= tk[3] ? 3 : t >= tk[2] ? 2 : t >= tk[1] ? 1 : 0;
        float dt = t - tk[k], a = tr->a_seg[i][k], v0 = tr->v_knots[i][k];
        q[i] = tr->q_knots[i][k] + v0 * dt + 0.5f * a * dt * dt;
        v[i] = v0 + a * dt;
    }
}

float tn_min_duration_from_rest(float distance, float vel_max, float acc_max)
{
    float d = fabsf(distance);
    if (d * acc_max <= vel_max * vel_max) return 2.0f * sqrtf(d / acc_max);
    return d / vel_max + vel_max / acc_max;
}
