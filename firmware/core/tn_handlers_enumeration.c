/* Enumeration (tilenet/agent/handlers/enumeration.py): Enumerate, Assign, GetNeighbours,
 * and the identity they give a tile. */
#include <string.h>

#include "tn_internal.h"

/* Become `address` with mounting `yaw` under (root, epoch) in a rows × cols grid (0 =
 * unknown), dropping the old identity's neighbour table and link states. */
static void take_identity(tn_tile *t, uint16_t address, uint8_t yaw, uint16_t root,
                          uint32_t epoch, uint8_t rows, uint8_t cols, uint64_t now)
{
    t->address = address;
    t->yaw = yaw;
    t->epoch = epoch;
    memset(t->neighbours, 0, sizeof t->neighbours); /* filed by directions the yaw defined */
    t->route.me = address;
    t->route.root = root;
    t->route.root_known = true;
    t->route.host_attached = t->host_attached;
    t->route.rows = rows;
    t->route.cols = cols;
    t->route.neighbour_known = 0;
    t->route.links_up = 0;
    tn_refresh_links(t, now);
    tn_send_link_state(t, now);
}

static void send_assign_on(tn_tile *t, uint8_t port, uint8_t depth)
{
    tn_header h;
    tn_body b;
    memset(&h, 0, sizeof h);
    h.seq = tn_next_seq(t);
    h.src = t->address;
    h.dst = TN_ADDR_LOCAL;
    h.hop_limit = 1;
    b.type = TN_TYPE_ASSIGN;
    b.as.assign.direction = tn_port_dir(t, port);
    b.as.assign.sender_port = port;
    b.as.assign.root = t->route.root;
    b.as.assign.rows = t->route.rows;
    b.as.assign.cols = t->route.cols;
    b.as.assign.depth = depth;
    b.as.assign.epoch = t->epoch;
    (void)tn_send_on(t, port, &h, &b);
}

static void send_assigns(tn_tile *t, uint8_t exclude, uint32_t depth)
{
    uint8_t p;
    for (p = 0; p < 4u; ++p) {
        if (p == exclude || !(t->config.connected & (1u << p))) continue;
        send_assign_on(t, p, (uint8_t)(depth > 255u ? 255u : depth));
    }
}

/* A restarted or late neighbour (it announced itself UNASSIGNED): enumerate it from here. */
void tn_assign_neighbour(tn_tile *t, uint8_t port)
{
    send_assign_on(t, port, 1);
}

tn_reply handle_enumerate(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    const tn_msg_enumerate *b = &msg->body.as.enumerate;
    uint16_t address;
    uint8_t p;
    if ((b->rows && b->row >= b->rows) || (b->cols && b->col >= b->cols)) {
        return tn_refused(TN_NACK_BAD_VALUE, 0);
    }
    address = (uint16_t)((b->row << 8) | b->col);
    t->host_attached = port == TN_PORT_USB;
    for (p = 0; p < 4u; ++p) t->ports[p].miswired = false;
    take_identity(t, address, b->yaw, address, b->epoch, b->rows, b->cols, now);
    send_assigns(t, TN_NO_PORT, 1);
    tn_report_neighbours(t, now);
    return tn_answer_none();
}

tn_reply handle_assign(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    const tn_msg_assign *b = &msg->body.as.assign;
    tn_port_state *ps = &t->ports[port];
    int row, col;
    uint8_t yaw, p;
    uint16_t address;
    if (port == TN_PORT_USB || b->direction > TN_PORT_W || !tn_is_tile_address(msg->h.src)) {
        return tn_refused(TN_NACK_BAD_VALUE, 0);
    }
    row = msg->h.src >> 8;
    col = msg->h.src & 0xFF;
    row += b->direction == TN_PORT_S ? 1 : b->direction == TN_PORT_N ? -1 : 0;
    col += b->direction == TN_PORT_E ? 1 : b->direction == TN_PORT_W ? -1 : 0;
    yaw = (uint8_t)((port + 4u - tn_opposite(b->direction)) % 4u); /* yaw_from_link */
    ps->neighbour = msg->h.src;
    ps->neighbour_port = b->sender_port;
    if (row < 0 || col < 0 || row > (int)TN_MAX_COORD || col > (int)TN_MAX_COORD) {
        ps->miswired = true;
        return tn_refused(TN_NACK_BAD_VALUE, 0);
    }
    address = (uint16_t)((row << 8) | col);
    if (!tn_enumerated(t) || b->root != t->route.root || b->epoch != t->epoch) {
        /* First assignment, or another enumeration (root or epoch differs, §7.4.4):
         * drop the old identity, take this one and report again. */
        for (p = 0; p < 4u; ++p) t->ports[p].miswired = false;
        t->host_attached = false;
        take_identity(t, address, yaw, b->root, b->epoch, b->rows, b->cols, now);
        send_assigns(t, port, (uint32_t)b->depth + 1u);
        tn_report_neighbours(t, now);
    } else if (address != t->address || yaw != t->yaw) {
        ps->miswired = true;
    }
    return tn_answer_none();
}

tn_reply handle_get_neighbours(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    tn_reply r = tn_answer_none();
    (void)msg;
    (void)port;
    r.kind = TN_ANSWER_BODY;
    tn_neighbour_report(t, now, &r.body);
    return r;
}
