/* Angle constants of the core, single precision, one definition for every file. */
#ifndef TN_ANGLES_H
#define TN_ANGLES_H

#define TN_PI_F 3.14159265358979323846f
#define TN_TWO_PI_F 6.28318530717958647692f
#define TN_HALF_PI_F 1.57079632679489661923f
/* One encoder count of a joint, rad (TN_ENCODER_COUNTS a turn: generated/tn_catalogue.h). */
#define TN_RAD_PER_COUNT (TN_TWO_PI_F / (float)TN_ENCODER_COUNTS)

#endif /* TN_ANGLES_H */
