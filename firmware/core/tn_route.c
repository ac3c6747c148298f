/* Routing (see tn_route.h and firmware_proto/routing.py, whose rules this follows exactly). */
#include "tn_route.h"

#include "generated/tn_catalogue.h"

bool tn_is_tile_address(uint16_t address)
{
    return (address >> 8) <= TN_MAX_COORD && (address & 0xFFu) <= TN_MAX_COORD;
}

uint8_t tn_opposite(uint8_t direction)
{
    return (uint8_t)((direction + 2u) % 4u);
}

uint8_t tn_direction_of_port(uint8_t port, uint8_t yaw)
{
    if (port == TN_PORT_USB) return TN_PORT_USB;
    return (uint8_t)((port + 4u - yaw % 4u) % 4u);
}

uint8_t tn_port_of_direction(uint8_t direction, uint8_t yaw)
{
    if (direction == TN_PORT_USB) return TN_PORT_USB;
    return (uint8_t)((direction + yaw) % 4u);
}

/* Candidate directions in order (_candidates): productive X, productive Y, then the
 * detours; with onward_only, only the moves that make progress or go sideways. */
static int candidates(int r0, int c0, int r1, int c1, bool onward_only, uint8_t out[4])
{
    int n = 0;
    int x = c1 != c0 ? (c1 > c0 ? (int)TN_PORT_E : (int)TN_PORT_W) : -1;
    int y = r1 != r0 ? (r1 > r0 ? (int)TN_PORT_S : (int)TN_PORT_N) : -1;
    if (x >= 0) out[n++] = (uint8_t)x;
    if (y >= 0) out[n++] = (uint8_t)y;
    if (onward_only) {
        if (x < 0 || y < 0) {
            out[n++] = (uint8_t)(y < 0 ? TN_PORT_N : TN_PORT_E);
            out[n++] = (uint8_t)(y < 0 ? TN_PORT_S : TN_PORT_W);
        }
        return n;
    }
    if (x >= 0 && y >= 0) {
        out[n++] = tn_opposite((uint8_t)x);
        out[n++] = tn_opposite((uint8_t)y);
    } else if (x >= 0) {
        out[n++] = TN_PORT_N;
        out[n++] = TN_PORT_S;
        out[n++] = tn_opposite((uint8_t)x);
    } else if (y >= 0) {
        out[n++] = TN_PORT_E;
        out[n++] = TN_PORT_W;
        out[n++] = tn_opposite((uint8_t)y);
    }
    return n;
}

static void step(int *r, int *c, uint8_t d)
{
    if (d == TN_PORT_N) *r -= 1;
    if (d == TN_PORT_S) *r += 1;
    if (d == TN_PORT_E) *c += 1;
    if (d == TN_PORT_W) *c -= 1;
}

/* One-hop look-ahead: the neighbour in direction p has an onward link other than back. */
static bool neighbour_leads_on(const tn_route_context *ctx, uint8_t p, int r0, int c0, int r1,
                               int c1)
{
    uint8_t onward[4];
    int nr = r0, nc = c0, n, i;
    if (!(ctx->neighbour_known & TN_DIR_BIT(p))) return true;
    step(&nr, &nc, p);
    if ((nr == r1 && nc == c1) || nr < 0 || nc < 0 || nr > (int)TN_MAX_COORD ||
        nc > (int)TN_MAX_COORD) {
        return true;
    }
    n = candidates(nr, nc, r1, c1, true, onward);
    for (i = 0; i < n; ++i) {
        if ((ctx->neighbour_links[p] & TN_DIR_BIT(onward[i])) && onward[i] != tn_opposite(p)) {
            return true;
        }
    }
    return false;
}

uint8_t tn_next_hop(const tn_route_context *ctx, uint16_t target, uint8_t arrival)
{
    int r0 = ctx->me >> 8, c0 = ctx->me & 0xFF, r1 = target >> 8, c1 = target & 0xFF;
    uint8_t cand[4];
    int n, i;
    if (r0 == r1 && c0 == c1) return TN_NO_PORT;
    n = candidates(r0, c0, r1, c1, false, cand);
    for (i = 0; i < n; ++i) {
        uint8_t p = cand[i];
        if (!(ctx->links_up & TN_DIR_BIT(p)) || p == arrival) continue;
        if (!neighbour_leads_on(ctx, p, r0, c0, r1, c1)) continue;
        return p;
    }
    return TN_NO_PORT;
}

tn_route_decision tn_route(const tn_route_context *ctx, uint16_t dst, uint8_t hops,
                           uint8_t hop_limit, uint8_t arrival)
{
    tn_route_decision d = {false, 0u, TN_DROP_NONE};
    uint16_t target;
    uint8_t port;
    if (dst == TN_ADDR_LOCAL || dst == ctx->me) {
        d.deliver = true;
        return d;
    }
    if (dst == TN_ADDR_BROADCAST) {
        uint8_t dir;
        d.deliver = true;
        if (hops >= hop_limit) {
            d.drop = TN_DROP_HOP_LIMIT;
            return d;
        }
        for (dir = 0; dir < 4u; ++dir) {
            if ((ctx->links_up & TN_DIR_BIT(dir)) && dir != arrival) d.forward |= TN_DIR_BIT(dir);
        }
        return d;
    }
    if (dst == TN_ADDR_HOST) {
        if (ctx->host_attached) {
            if (arrival == TN_PORT_USB) {
                d.drop = TN_DROP_NO_ROUTE;
            } else {
                d.forward = TN_USB_BIT;
            }
            return d;
        }
        if (!ctx->root_known) {
            d.drop = TN_DROP_NOT_ENUMERATED;
            return d;
        }
        target = ctx->root;
    } else if (tn_is_tile_address(dst)) {
        target = dst;
    } else {
        d.drop = TN_DROP_BAD_ADDRESS;
        return d;
    }
    if (!tn_is_tile_address(ctx->me)) {
        d.drop = TN_DROP_NOT_ENUMERATED;
        return d;
    }
    if (ctx->rows && ctx->cols && ((target >> 8) >= ctx->rows || (target & 0xFFu) >= ctx->cols)) {
        d.drop = TN_DROP_NO_ROUTE;
        return d;
    }
    if (hops >= hop_limit) {
        d.drop = TN_DROP_HOP_LIMIT;
        return d;
    }
    port = tn_next_hop(ctx, target, arrival);
    if (port == TN_NO_PORT) {
        d.drop = TN_DROP_NO_ROUTE;
        return d;
    }
    d.forward = TN_DIR_BIT(port);
    return d;
}
