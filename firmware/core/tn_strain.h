/* The material (strain) check against one edge neighbour (port of
 * tilenet.workspace.material.alpha for the mirror plate model): α is the larger distance
 * between corresponding corners of the two facing plate edges, array frame, mm. */
#ifndef TN_STRAIN_H
#define TN_STRAIN_H

#include <stdint.h>

#include "tn_tile.h"

/* α between this tile at `pose` and the neighbour in array `direction` at `other`
 * (poses array frame: δ rad, φ rad, r mm). */
float tn_edge_alpha(const tn_array_geometry *g, const float pose[3], const float other[3],
                    uint8_t direction);

#endif /* TN_STRAIN_H */
