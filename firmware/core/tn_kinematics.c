/* Single-precision tile kinematics (see tn_kinematics.h). */
#include "tn_kinematics.h"

#include <math.h>

#include "tn_angles.h"

/* Below this sin φ the tilt direction is meaningless in single precision. */
#define FLAT_EPS 1e-6f

void tn_tile_geometry_default(tn_tile_geometry *g)
{
    static const float az[3] = {TN_PI_F / 3.0f, TN_PI_F, 5.0f * TN_PI_F / 3.0f};
    int i;
    g->half_leg = 140.0f / 2.0f;
    g->base_radius = 44.01f;
    for (i = 0; i < 3; ++i) {
        g->cos_az[i] = cosf(az[i]);
        g->sin_az[i] = sinf(az[i]);
    }
    g->theta_min = 0.0f;
    g->theta_max = 0x1.38c354p+0f; /* 7π/18 rounded to nearest binary32 (float arithmetic rounds up) */
}

/* A_i = sin φ cos(δ − Φᵢ) for each leg. */
static void leg_tilts(const tn_tile_geometry *g, float delta, float sin_phi, float a_i[3])
{
    float cd = cosf(delta), sd = sinf(delta);
    int i;
    for (i = 0; i < 3; ++i) a_i[i] = sin_phi * (cd * g->cos_az[i] + sd * g->sin_az[i]);
}

uint8_t tn_joint_angles_from_pose(const tn_tile_geometry *g, float delta, float phi, float r,
                                  float theta[3], float dtheta_dr[3])
{
    float a_i[3], out[3], slope[3];
    float b = cosf(phi);
    uint8_t reason = TN_IK_OK;
    int i;
    if (!(r >= 0.0f) || !isfinite(delta) || !isfinite(phi)) return TN_IK_UNREACHABLE;
    leg_tilts(g, delta, sinf(phi), a_i);
    for (i = 0; i < 3; ++i) {
        float rho = g->half_leg * sqrtf(a_i[i] * a_i[i] + b * b);
        float s = (0.5f * r - g->base_radius * a_i[i]) / rho;
        float c;
        if (!(s >= -1.0f && s <= 1.0f)) return TN_IK_UNREACHABLE;
        c = sqrtf((1.0f - s) * (1.0f + s));
        out[i] = atan2f(s * b - c * a_i[i], c * b + s * a_i[i]);
        slope[i] = c > 0.0f ? 0.5f / (rho * c) : 0.0f;
        if (out[i] > g->theta_max) {
            reason = TN_IK_ABOVE_MAX;
        } else if (out[i] < g->theta_min && reason == TN_IK_OK) {
            reason = TN_IK_BELOW_MIN;
        }
    }
    if (reason != TN_IK_OK) return reason;
    for (i = 0; i < 3; ++i) {
        theta[i] = out[i];
        if (dtheta_dr != 0) dtheta_dr[i] = slope[i];
    }
    return TN_IK_OK;
}

void tn_pose_from_joint_angles(const tn_tile_geometry *g, const float theta[3], float *delta,
                               float *phi, float *r)
{
    float k[3][3], e1[3], e2[3], n[3], norm, horiz, d;
    int i;
    for (i = 0; i < 3; ++i) {
        float radial = g->base_radius + g->half_leg * cosf(theta[i]);
        k[i][0] = radial * g->cos_az[i];
        k[i][1] = radial * g->sin_az[i];
        k[i][2] = g->half_leg * sinf(theta[i]);
    }
    for (i = 0; i < 3; ++i) {
        e1[i] = k[1][i] - k[0][i];
        e2[i] = k[2][i] - k[0][i];
    }
    n[0] = e1[1] * e2[2] - e1[2] * e2[1];
    n[1] = e1[2] * e2[0] - e1[0] * e2[2];
    n[2] = e1[0] * e2[1] - e1[1] * e2[0];
    norm = sqrtf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (n[2] < 0.0f) norm = -norm; /* legs are numbered counter-clockwise: n points up */
    for (i = 0; i < 3; ++i) n[i] /= norm;
    *r = 2.0f * (n[0] * k[0][0] + n[1] * k[0][1] + n[2] * k[0][2]);
    horiz = sqrtf(n[0] * n[0] + n[1] * n[1]);
    *phi = atan2f(horiz, n[2]);
    if (horiz < FLAT_EPS) {
        *delta = 0.0f;
        return;
    }
    d = atan2f(n[1], n[0]);
    if (d < 0.0f) d += TN_TWO_PI_F;
    if (d >= TN_TWO_PI_F) d = 0.0f;
    *delta = d;
}

/* Append the φ in (0, hi) where P sin φ + Q cos φ = k (at most two). */
static int sinusoid_roots(float p, float q, float k, float hi, float *out)
{
    float rho = sqrtf(p * p + q * q), psi, base;
    int n = 0, j;
    if (!(rho > 0.0f) || fabsf(k) > rho) return 0;
    psi = atan2f(q, p);
    base = asinf(k / rho);
    for (j = 0; j < 2; ++j) {
        float phi = (j == 0 ? base : TN_PI_F - base) - psi;
        while (phi < 0.0f) phi += TN_TWO_PI_F;
        while (phi >= TN_TWO_PI_F) phi -= TN_TWO_PI_F;
        if (phi > 0.0f && phi < hi) out[n++] = phi;
    }
    return n;
}

/* Append the φ in (0, hi) where a leg with cos(δ − Φᵢ) = c loses its real solution:
 * (r/2 − R c x)² = a²(c² x² + 1 − x²), x = sin φ ∈ (0, 1]. */
static int boundary_roots(const tn_tile_geometry *g, float c, float r, float hi, float *out)
{
    float a2 = g->half_leg * g->half_leg, rr = g->base_radius;
    float qa = rr * rr * c * c - a2 * c * c + a2;
    float qb = -r * rr * c;
    float qc = 0.25f * r * r - a2;
    float disc = qb * qb - 4.0f * qa * qc, sq, x[2];
    int n = 0, j;
    if (!(disc >= 0.0f) || qa == 0.0f) return 0;
    sq = sqrtf(disc);
    x[0] = (-qb - sq) / (2.0f * qa);
    x[1] = (-qb + sq) / (2.0f * qa);
    for (j = 0; j < 2; ++j) {
        float phi;
        if (!(x[j] > 0.0f && x[j] <= 1.0f)) continue;
        phi = asinf(x[j]);
        if (phi > 0.0f && phi < hi) out[n++] = phi;
    }
    return n;
}

static void sort_floats(float *v, int n)
{
    int i, j;
    for (i = 1; i < n; ++i) {
        float x = v[i];
        for (j = i; j > 0 && v[j - 1] > x; --j) v[j] = v[j - 1];
        v[j] = x;
    }
}

static int ik_ok(const tn_tile_geometry *g, float delta, float phi, float r, float theta[3],
                 uint32_t *count)
{
    *count += 1u;
    return tn_joint_angles_from_pose(g, delta, phi, r, theta, 0) == TN_IK_OK;
}

/* The first critical φ above which the pose is unreachable, given φ = 0 reachable. */
static float first_boundary(const tn_tile_geometry *g, float delta, float phi, float r,
                            uint32_t *count, float *below)
{
    float cand[20], tmp[3];
    int n = 0, i;
    for (i = 0; i < 3; ++i) {
        float c = cosf(delta) * g->cos_az[i] + sinf(delta) * g->sin_az[i];
        float lims[2];
        int j;
        lims[0] = g->theta_min;
        lims[1] = g->theta_max;
        for (j = 0; j < 2; ++j) {
            float p = c * (g->half_leg * cosf(lims[j]) + g->base_radius);
            float q = g->half_leg * sinf(lims[j]);
            n += sinusoid_roots(p, q, 0.5f * r, phi, cand + n);
        }
        n += boundary_roots(g, c, r, phi, cand + n);
    }
    sort_floats(cand, n);
    *below = 0.0f;
    for (i = 0; i < n; ++i) {
        float next = i + 1 < n ? cand[i + 1] : phi;
        if (!ik_ok(g, delta, 0.5f * (cand[i] + next), r, tmp, count)) return cand[i];
        *below = cand[i];
    }
    return phi; /* no flip found: float error near a double root; the polish handles it */
}

uint8_t tn_saturate_pose(const tn_tile_geometry *g, float delta, float phi, float r,
                         float *phi_out, float theta[3], uint32_t *evaluations)
{
    uint32_t count = 0;
    float boundary, lo, x;
    uint8_t flat;
    int step;
    count += 1u;
    if (tn_joint_angles_from_pose(g, delta, phi, r, theta, 0) == TN_IK_OK) {
        *phi_out = phi;
        if (evaluations != 0) *evaluations = count;
        return TN_IK_OK;
    }
    count += 1u;
    flat = tn_joint_angles_from_pose(g, delta, 0.0f, r, theta, 0);
    if (flat != TN_IK_OK) {
        if (evaluations != 0) *evaluations = count;
        return flat;
    }
    boundary = first_boundary(g, delta, phi, r, &count, &lo);
    /* Round down onto a φ this IK accepts. Single-precision IK is exact to ~1e-7 rad, so
     * the closed-form boundary can be a few hundred ulps too high: step down by 1, 2, 4, …
     * ulps (at most 12 steps, < 4096 ulps in all); the φ lost is under twice what was needed. */
    x = boundary;
    {
        float ulp = x - nextafterf(x, 0.0f);
        for (step = 0; step < 12; ++step) {
            if (ik_ok(g, delta, x, r, theta, &count)) break;
            x = x - ulp > lo ? x - ulp : lo;
            ulp *= 2.0f;
        }
    }
    if (step == 12) {
        /* Not expected; a bounded bisection between the reachable lo and x keeps it safe. */
        float hi = x;
        int k;
        for (k = 0; k < 24; ++k) {
            float mid = 0.5f * (lo + hi);
            if (ik_ok(g, delta, mid, r, theta, &count)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        x = lo;
        if (!ik_ok(g, delta, x, r, theta, &count)) {
            x = 0.0f;
            (void)ik_ok(g, delta, x, r, theta, &count);
        }
    }
    *phi_out = x;
    if (evaluations != 0) *evaluations = count;
    return TN_IK_OK;
}

/* r at which a leg with tilt term a_i (and B = cos φ) reaches s, the bent-root sine. */
static float r_at(const tn_tile_geometry *g, float a_i, float rho, float s)
{
    return 2.0f * (rho * s + g->base_radius * a_i);
}

float tn_vibration_amplitude(const tn_tile_geometry *g, float delta, float phi, float r,
                             float requested)
{
    float a_i[3], b = cosf(phi), lo = 0.0f, hi = 1e30f, tmp[3], amp;
    int i;
    if (tn_joint_angles_from_pose(g, delta, phi, r, tmp, 0) != TN_IK_OK) return 0.0f;
    leg_tilts(g, delta, sinf(phi), a_i);
    for (i = 0; i < 3; ++i) {
        float rho = g->half_leg * sqrtf(a_i[i] * a_i[i] + b * b);
        float psi = atan2f(a_i[i], b);
        /* θ = asin(s) − ψ grows with s, and s grows with r: the limits bound r. */
        float s_lo = g->theta_min + psi > -0.5f * TN_PI_F ? sinf(g->theta_min + psi) : -1.0f;
        float s_hi = g->theta_max + psi < 0.5f * TN_PI_F ? sinf(g->theta_max + psi) : 1.0f;
        float r_lo = r_at(g, a_i[i], rho, s_lo), r_hi = r_at(g, a_i[i], rho, s_hi);
        if (r_lo > lo) lo = r_lo;
        if (r_hi < hi) hi = r_hi;
    }
    amp = requested;
    if (r - lo < amp) amp = r - lo;
    if (hi - r < amp) amp = hi - r;
    amp -= 1e-4f; /* keep clear of the limit by 0.1 µm against rounding */
    return amp > 0.0f ? amp : 0.0f;
}
