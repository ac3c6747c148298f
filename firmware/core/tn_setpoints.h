/* Fixed-rate setpoint generation for one tile's legs (port of tilenet/setpoints.py).
 *
 * The tile's loop calls tn_gen_tick at the setpoint rate and hands the setpoint to the
 * motors. Commands (move_to, hold, vibrate, emergency_stop, release) change what later
 * ticks emit. Modes: MOVE follows a trajectory (a new move blends from the sampled state);
 * HOLD brakes at acc_max and holds; VIBRATE moves to the centre, then oscillates r by
 * A·sin(2πf·t) (θ from the IK at every tick, feed-forward ∂θ/∂r·dr/dt); ESTOP brakes and
 * holds, latched until release. Every candidate passes the guard: finite and within the
 * θ limits (1e-6 rad rounding allowance, then clamped), or the generator trips to hold.
 * Time is µs on the caller's clock; angles rad (tile frame), amplitude mm, frequency Hz.
 */
#ifndef TN_SETPOINTS_H
#define TN_SETPOINTS_H

#include <stdbool.h>
#include <stdint.h>

#include "tn_kinematics.h"
#include "tn_trajectory.h"

#define TN_GEN_HOLD 0u
#define TN_GEN_MOVE 1u
#define TN_GEN_VIBRATE 2u
#define TN_GEN_ESTOP 3u

#define TN_SETPOINT_OK 0u
#define TN_SETPOINT_OUT_OF_LIMITS 1u
#define TN_SETPOINT_NOT_FINITE 2u

/* Why a command was refused (nothing changed). */
#define TN_GEN_REFUSED_LIMITS 1u
#define TN_GEN_REFUSED_ESTOP 2u
#define TN_GEN_REFUSED_VALUE 3u

typedef struct {
    float theta[3];       /* rad */
    float velocity_ff[3]; /* rad/s */
    bool moving;
    uint8_t mode;  /* TN_GEN_* */
    uint8_t fault; /* TN_SETPOINT_* */
} tn_setpoint;

typedef struct {
    bool active;
    float delta, phi, r;   /* centre pose, tile frame */
    float amplitude;       /* mm, what the limits allow */
    float requested;       /* mm */
    float omega;           /* rad/s */
    uint32_t period_us;    /* the phase wraps on this whole-µs period */
    uint64_t start_us;     /* oscillation phase 0 */
    float centre_theta[3]; /* rad */
} tn_vibration;

typedef struct {
    const tn_tile_geometry *geom; /* θ limits and the IK of the vibration */
    float rate_hz, vel_max, acc_max;
    uint8_t mode;
    uint8_t fault;
    tn_trajectory traj;
    uint64_t t_start_us;
    tn_vibration vib;
    float last_theta[3];
} tn_setpoint_generator;

/* theta0 must lie within the limits (false otherwise, generator unusable). */
bool tn_gen_init(tn_setpoint_generator *g, const tn_tile_geometry *geom, const float theta0[3],
                 uint64_t now_us, float rate_hz, float vel_max, float acc_max);
uint8_t tn_gen_move_to(tn_setpoint_generator *g, const float target[3], uint64_t now_us);
void tn_gen_hold(tn_setpoint_generator *g, uint64_t now_us);
void tn_gen_emergency_stop(tn_setpoint_generator *g, uint64_t now_us);
void tn_gen_release(tn_setpoint_generator *g, uint64_t now_us);
uint8_t tn_gen_vibrate(tn_setpoint_generator *g, uint64_t now_us, float amplitude, float frequency);
void tn_gen_tick(tn_setpoint_generator *g, uint64_t now_us, tn_setpoint *out);
bool tn_gen_estopped(const tn_setpoint_generator *g);
/* Where the current profile comes to rest, rad. */
const float *tn_gen_target(const tn_setpoint_generator *g);

#endif /* TN_SETPOINTS_H */
