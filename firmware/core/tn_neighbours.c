/* What the neighbours last announced, by array direction, and the strain check against
 * it (tilenet/agent/neighbours.py, NeighbourTable). The geometry of one sheet edge is
 * tn_strain.c. Times are µs on the HAL clock; poses array frame (δ, φ, r) rad and mm. */
#include <string.h>

#include "tn_internal.h"
#include "tn_strain.h"

void tn_neighbours_update(tn_tile *t, uint8_t direction, uint16_t address,
                          const float current[3], const float target[3], uint64_t now)
{
    tn_neighbour_entry *e = &t->neighbours[direction];
    e->known = true;
    e->address = address;
    e->heard_us = now;
    memcpy(e->current, current, sizeof e->current);
    memcpy(e->target, target, sizeof e->target);
}

void tn_neighbours_forget(tn_tile *t, uint8_t direction)
{
    t->neighbours[direction].known = false;
}

bool tn_neighbours_fresh(const tn_tile *t, uint8_t direction, uint64_t now)
{
    const tn_neighbour_entry *e = &t->neighbours[direction];
    return e->known && now - e->heard_us <= t->config.link_timeout_us;
}

uint8_t tn_neighbours_violation(const tn_tile *t, const float target[3], uint64_t now)
{
    uint8_t d;
    float limit = t->array.material_length * (1.0f + t->variables[TN_CFG_STRAIN_MARGIN]);
    for (d = 0; d < 4u; ++d) {
        if (!tn_neighbours_fresh(t, d, now)) continue;
        if (tn_edge_alpha(&t->array, target, t->neighbours[d].target, d) > limit) return d;
    }
    return TN_NO_PORT;
}
