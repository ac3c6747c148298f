/* Motor fault detection (tilenet/agent/motor_faults.py, MotorWatch): an implausible
 * encoder (Fault ENCODER) or a stalled leg (Fault MOTOR) latches and the tile goes to safe
 * hold. Angles rad (joint angles, tile frame, calibration applied), times µs on the HAL
 * clock; an invalid reading (the HAL's error flag) is NaN. The four limits are
 * MOTOR_FAULT_LIMITS' (tests/test_firmware_faults.py checks they agree). */
#ifndef TN_MOTOR_FAULTS_H
#define TN_MOTOR_FAULTS_H

#include <stdbool.h>
#include <stdint.h>

#define TN_MAX_JOINT_SPEED 40.0f  /* rad/s: fastest a leg can physically turn */
#define TN_ENCODER_SLACK_COUNTS 2 /* quantisation allowance of the jump bound, counts */
#define TN_STALL_ERROR 0.1f       /* rad: following error beyond which a leg may stall */
#define TN_STALL_TIME_US 200000u  /* µs the following error must stay beyond it */
#define TN_NO_JOINT 0xFFu

typedef struct {
    bool have_last;         /* a valid reading has been seen */
    float last_reading[3];  /* rad, the last valid reading */
    uint64_t last_us;       /* its time */
    bool over[3];           /* following error beyond the bound since over_since_us */
    uint64_t over_since_us[3];
    uint8_t fault;          /* latched TN_FAULT_ENCODER / TN_FAULT_MOTOR, 0 when healthy */
    uint8_t joint;          /* the leg that tripped, TN_NO_JOINT */
    uint32_t trips;
} tn_motor_watch;

void tn_motor_watch_init(tn_motor_watch *w);
/* Both rules on this period's command and reading; returns the fault that latched now
 * (0 otherwise, and nothing is checked while one is latched). `energised` says whether
 * the motors are powered (an unpowered leg's error is not a stall). */
uint8_t tn_motor_watch_check(tn_motor_watch *w, const float commanded[3], const float reading[3],
                             uint64_t now, bool energised);
/* A new hold or calibration: the jump check restarts from `reading` (if valid), the
 * following errors from zero; a latched fault stays. */
void tn_motor_watch_rebase(tn_motor_watch *w, const float reading[3], uint64_t now);
/* Resume: clear the latch if the cause is gone; true when no fault remains. ENCODER
 * clears only when every reading is valid and within TN_STALL_ERROR of `held` (the last
 * valid reading, what the tile has held since the trip); MOTOR always clears. */
bool tn_motor_watch_resume(tn_motor_watch *w, const float reading[3], const float held[3],
                           uint64_t now);
bool tn_readings_valid(const float reading[3]);

#endif /* TN_MOTOR_FAULTS_H */
