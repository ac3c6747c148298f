/* Time-optimal synchronised joint profiles, single precision (port of tilenet/trajectory.py).
 *
 * Each leg gets a bang-coast-bang profile from (q0, v0) to rest at q1: accelerate at ±a to
 * a coast speed vc, coast, brake at a. Every leg takes the duration of the slowest one
 * (each leg's coast speed is solved for that duration), so all arrive together. A new
 * command mid-move is planned from the sampled (q, v): position and velocity continuous.
 * Units: rad, rad/s, rad/s², s from the profile's start.
 */
#ifndef TN_TRAJECTORY_H
#define TN_TRAJECTORY_H

#include <stdbool.h>

/* Segments per leg: accelerate, coast, decelerate, hold (the hold has no end). */
#define TN_TRAJ_SEGMENTS 4

typedef struct {
    float t_knots[3][TN_TRAJ_SEGMENTS]; /* s, start of each segment */
    float q_knots[3][TN_TRAJ_SEGMENTS]; /* rad */
    float v_knots[3][TN_TRAJ_SEGMENTS]; /* rad/s */
    float a_seg[3][TN_TRAJ_SEGMENTS];   /* rad/s² */
    float q_end[3];                     /* rad, where each leg rests */
    float duration;                     /* s, when the last leg comes to rest */
} tn_trajectory;

/* Plan a synchronised move; false (trajectory unchanged) for non-finite input or limits ≤ 0. */
bool tn_plan_move(tn_trajectory *tr, const float q0[3], const float v0[3], const float q1[3],
                  float vel_max, float acc_max);
/* Brake each leg at acc_max to rest, then hold (not synchronised: emergency stop). */
bool tn_plan_stop(tn_trajectory *tr, const float q0[3], const float v0[3], float acc_max);
/* Hold q at rest from t = 0. */
void tn_plan_hold(tn_trajectory *tr, const float q[3]);
/* Position and velocity of each leg t s after the start (t < 0 as 0). */
void tn_trajectory_sample(const tn_trajectory *tr, float t, float q[3], float v[3]);
/* Minimum rest-to-rest time over |distance| rad, s. */
float tn_min_duration_from_rest(float distance, float vel_max, float acc_max);

#endif /* TN_TRAJECTORY_H */
