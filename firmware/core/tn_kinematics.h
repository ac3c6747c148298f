/* Kinematics of one tile in single precision: pose (δ, φ, r) ⇄ leg angles θ, and
 * saturation. A port of tilenet/kinematics.py (same equations, same names where C allows).
 *
 * Tile frame (origin O_B, z up), mm and rad. Leg i: base on a circle of radius R at
 * azimuth Φᵢ, halves of length a = l/2, θᵢ from the base plane, knees folding outward:
 * Mᵢ = (R + a cos θᵢ)·uᵢ + a sin θᵢ·ẑ. Every knee lies on the mid-plane of O_B O_E, so
 * with O_E = r·n, n = (sin φ cos δ, sin φ sin δ, cos φ):
 *
 *     a·(Aᵢ cos θᵢ + B sin θᵢ) = r/2 − R·Aᵢ,   Aᵢ = sin φ cos(δ − Φᵢ),  B = cos φ
 *
 * θᵢ = asin(s) − ψ with s = (r/2 − R·Aᵢ)/(a·ρ), ρ = √(Aᵢ² + B²), ψ = atan2(Aᵢ, B) (the
 * bent-leg root), evaluated as one atan2. |s| > 1 has no solution. Deterministic: the
 * same inputs give the same bits (no iteration whose length depends on the data beyond
 * the bounded saturation polish, see tn_saturate_pose).
 */
#ifndef TN_KINEMATICS_H
#define TN_KINEMATICS_H

#include <stdint.h>

typedef struct {
    float half_leg;    /* a = l/2, mm */
    float base_radius; /* R, mm */
    float cos_az[3];   /* cos Φᵢ */
    float sin_az[3];   /* sin Φᵢ */
    float theta_min;   /* rad */
    float theta_max;   /* rad */
} tn_tile_geometry;

/* Why a pose has no admissible leg angles (as tilenet.kinematics.IKFailure). */
#define TN_IK_OK 0u
#define TN_IK_UNREACHABLE 1u
#define TN_IK_BELOW_MIN 2u
#define TN_IK_ABOVE_MAX 3u

/* The paper's tile: l = 140 mm, R = 44.01 mm, Φ = π/3, π, 5π/3, θ ∈ [0, 7π/18]
 * (tilenet.geometry.TileGeometry defaults; a test compares them). */
void tn_tile_geometry_default(tn_tile_geometry *g);

/* Inverse kinematics, tile frame. Returns TN_IK_*; theta (rad) is written only when OK.
 * dtheta_dr (rad/mm, may be NULL) receives ∂θᵢ/∂r at this pose. */
uint8_t tn_joint_angles_from_pose(const tn_tile_geometry *g, float delta, float phi, float r,
                                  float theta[3], float dtheta_dr[3]);

/* Forward kinematics: θ (rad) → (δ ∈ [0, 2π), φ, r) in the tile frame; δ := 0 when the
 * plate is flat to single precision (sin φ < 1e-6). */
void tn_pose_from_joint_angles(const tn_tile_geometry *g, const float theta[3], float *delta,
                               float *phi, float *r);

/* Saturation (docs/protocol.md §7.2): the largest reachable φ' ≤ phi at the same δ and r,
 * rounded down to a float32 this IK accepts, and its θ. Returns TN_IK_OK, or the reason φ'
 * = 0 itself fails. Closed form: every φ where some leg meets a limit or loses its real
 * solution is computed directly (at most 6 per leg); one IK per interval between them
 * finds the first unreachable one; a bounded polish (≤ 8 float steps) makes the result
 * pass the IK. `evaluations` (may be NULL) counts the IK evaluations used. */
uint8_t tn_saturate_pose(const tn_tile_geometry *g, float delta, float phi, float r,
                         float *phi_out, float theta[3], uint32_t *evaluations);

/* The largest amplitude A ≤ requested (mm) such that every r in [r − A, r + A] is
 * reachable at (δ, φ): θᵢ is monotonic in r, so the interval's ends bound it (closed form).
 * Returns 0 when (δ, φ, r) itself is not reachable. */
float tn_vibration_amplitude(const tn_tile_geometry *g, float delta, float phi, float r,
                             float requested);

#endif /* TN_KINEMATICS_H */
