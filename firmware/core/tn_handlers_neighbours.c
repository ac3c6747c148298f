/* Link-local neighbour state (tilenet/agent/handlers/neighbours.py): NeighbourPose and
 * LinkState, periodic and never de-duplicated nor answered. */
#include <string.h>

#include "tn_internal.h"

tn_reply handle_neighbour_pose(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    const tn_msg_neighbour_pose *b = &msg->body.as.neighbour_pose;
    float current[3], target[3];
    if (port == TN_PORT_USB) return tn_answer_none();
    t->ports[port].neighbour = msg->h.src;
    current[0] = b->delta;
    current[1] = b->phi;
    current[2] = b->r;
    target[0] = b->target_delta;
    target[1] = b->target_phi;
    target[2] = b->target_r;
    tn_neighbours_update(t, tn_port_dir(t, port), msg->h.src, current, target, now);
    if (msg->h.src == TN_ADDR_UNASSIGNED && tn_enumerated(t)) tn_assign_neighbour(t, port);
    return tn_answer_none();
}

tn_reply handle_link_state(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    uint8_t d, dir, links = 0;
    (void)now;
    if (port == TN_PORT_USB || !tn_is_tile_address(msg->h.src) || !tn_enumerated(t)) {
        return tn_answer_none(); /* an unassigned sender's directions mean nothing yet */
    }
    dir = tn_port_dir(t, port);
    for (d = 0; d < 4u; ++d) {
        if (msg->body.as.link_state.up[d]) links = (uint8_t)(links | TN_DIR_BIT(d));
    }
    t->route.neighbour_links[dir] = links;
    t->route.neighbour_known = (uint8_t)(t->route.neighbour_known | TN_DIR_BIT(dir));
    return tn_answer_none();
}
