/* α for edge neighbours (see tn_strain.h). Under the mirror model the plate never yaws,
 * Rz(δ)·Ry(2φ)·Rz(−δ), so corners computed with the array-frame δ are already in
 * array-frame NE, NW, SW, SE order whatever the tiles' mounting yaws
 * (tilenet.frames.plate_corners_array relabels them to the same effect). */
#include "tn_strain.h"

#include <math.h>

enum { NE = 0, NW = 1, SW = 2, SE = 3 };

/* The four plate top corners about the tile's own O_B, array axes, mm. */
static void plate_corners(const tn_array_geometry *g, const float pose[3], float out[4][3])
{
    static const float signs[4][2] = {{1.0f, 1.0f}, {-1.0f, 1.0f}, {-1.0f, -1.0f}, {1.0f, -1.0f}};
    float cd = cosf(pose[0]), sd = sinf(pose[0]), c2 = cosf(2.0f * pose[1]),
          s2 = sinf(2.0f * pose[1]), sp = sinf(pose[1]), cp = cosf(pose[1]);
    float centre[3], rot[3][3], half = 0.5f * g->effector_width;
    int k, i, j;
    centre[0] = pose[2] * sp * cd;
    centre[1] = pose[2] * sp * sd;
    centre[2] = pose[2] * cp;
    /* Rz(δ) Ry(2φ) Rz(−δ) */
    rot[0][0] = cd * cd * c2 + sd * sd;
    rot[0][1] = cd * sd * c2 - cd * sd;
    rot[0][2] = cd * s2;
    rot[1][0] = sd * cd * c2 - sd * cd;
    rot[1][1] = sd * sd * c2 + cd * cd;
    rot[1][2] = sd * s2;
    rot[2][0] = -s2 * cd;
    rot[2][1] = -s2 * sd;
    rot[2][2] = c2;
    for (k = 0; k < 4; ++k) {
        float local[3];
        local[0] = signs[k][0] * half;
        local[1] = signs[k][1] * half;
        local[2] = g->effector_height;
        for (i = 0; i < 3; ++i) {
            out[k][i] = centre[i];
            for (j = 0; j < 3; ++j) out[k][i] += rot[i][j] * local[j];
        }
    }
}

float tn_edge_alpha(const tn_array_geometry *g, const float pose[3], const float other[3],
                    uint8_t direction)
{
    /* (A corner, B corner) pairs of the facing edges, B in `direction` of A (EDGE_CORNERS). */
    static const int pairs[4][2][2] = {
        {{NW, SW}, {NE, SE}}, /* N: offset (-1, 0) */
        {{NE, NW}, {SE, SW}}, /* E: offset (0, 1) */
        {{SW, NW}, {SE, NE}}, /* S: offset (1, 0) */
        {{NW, NE}, {SW, SE}}, /* W: offset (0, -1) */
    };
    static const float offset[4][2] = {{0.0f, 1.0f}, {1.0f, 0.0f}, {0.0f, -1.0f}, {-1.0f, 0.0f}};
    float a[4][3], b[4][3], best = 0.0f;
    int k;
    plate_corners(g, pose, a);
    plate_corners(g, other, b);
    for (k = 0; k < 2; ++k) {
        const float *pa = a[pairs[direction][k][0]], *pb = b[pairs[direction][k][1]];
        float dx = pb[0] + offset[direction][0] * g->spacing - pa[0];
        float dy = pb[1] + offset[direction][1] * g->spacing - pa[1];
        float dz = pb[2] - pa[2];
        float dist = sqrtf(dx * dx + dy * dy + dz * dz);
        if (dist > best) best = dist;
    }
    return best;
}
