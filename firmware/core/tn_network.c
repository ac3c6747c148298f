/* Sending (tilenet/agent/network.py): one port, a frame we originate, a frame we forward,
 * a reply; link liveness and LinkState. The one forwarding path re-frames the raw bytes a
 * receiver holds with hops + 1 (tn_reframe_with_hops): nothing else is ever changed. */
#include <string.h>

#include "tn_internal.h"

uint16_t tn_next_seq(tn_tile *t)
{
    t->seq = (uint16_t)(t->seq + 1u);
    return t->seq;
}

uint8_t tn_port_dir(const tn_tile *t, uint8_t port)
{
    return tn_direction_of_port(port, t->yaw);
}

uint8_t tn_dir_port(const tn_tile *t, uint8_t direction)
{
    return tn_port_of_direction(direction, t->yaw);
}

bool tn_enumerated(const tn_tile *t)
{
    return tn_is_tile_address(t->address);
}

static bool connected(const tn_tile *t, uint8_t port)
{
    return (t->config.connected & (1u << port)) != 0;
}

static bool write_frame(tn_tile *t, uint8_t port, const uint8_t *frame, size_t len)
{
    tn_port_state *ps = &t->ports[port];
    if (!connected(t, port) || ps->disabled) return false;
    if (!t->hal->write(t->hal->ctx, port, frame, len)) {
        ps->tx_dropped += 1u;
        t->counters.tx_dropped += 1u;
        return false;
    }
    ps->tx_frames += 1u;
    return true;
}

bool tn_send_on(tn_tile *t, uint8_t port, const tn_header *h, const tn_body *body)
{
    uint8_t frame[TN_MAX_FRAME_WIRE_BYTES];
    tn_header hh = *h;
    size_t n;
    if (!connected(t, port) || t->ports[port].disabled) return false;
    if (port != TN_PORT_USB) hh.hops = (uint8_t)(hh.hops + 1u);
    n = tn_encode(&hh, body, frame, sizeof frame);
    if (n == 0) return false;
    return write_frame(t, port, frame, n);
}

void tn_forward_frame(tn_tile *t, uint8_t *raw, size_t raw_len, uint8_t hops, uint8_t directions,
                      uint8_t arrival)
{
    uint8_t frame[TN_MAX_FRAME_WIRE_BYTES];
    size_t n;
    uint8_t d;
    (void)arrival; /* never among `directions`: routing excludes it */
    if (directions & TN_USB_BIT) {
        n = tn_reframe_with_hops(raw, raw_len, hops, frame, sizeof frame);
        if (n > 0) (void)write_frame(t, TN_PORT_USB, frame, n);
    }
    if (directions & 0x0Fu) {
        n = tn_reframe_with_hops(raw, raw_len, (uint8_t)(hops + 1u), frame, sizeof frame);
        if (n == 0) {
            t->counters.route_drops += 1u;
            return;
        }
        for (d = 0; d < 4u; ++d) {
            if (directions & TN_DIR_BIT(d)) (void)write_frame(t, tn_dir_port(t, d), frame, n);
        }
    }
    t->counters.forwarded += 1u;
}

void tn_send_on_links(tn_tile *t, const tn_header *h, const tn_body *body)
{
    uint8_t frame[TN_MAX_FRAME_WIRE_BYTES];
    tn_header hh = *h;
    size_t n;
    uint8_t p;
    hh.hops = (uint8_t)(hh.hops + 1u); /* encoded once, as it leaves on a link */
    n = tn_encode(&hh, body, frame, sizeof frame);
    if (n == 0) return;
    for (p = 0; p < 4u; ++p) (void)write_frame(t, p, frame, n);
}

void tn_forward(tn_tile *t, const tn_header *h, const tn_body *body, uint8_t directions,
                uint8_t arrival)
{
    uint8_t raw[TN_MAX_DECODED_BYTES];
    size_t n = tn_encode_raw(h, body, raw, sizeof raw);
    if (n > 0) tn_forward_frame(t, raw, n, h->hops, directions, arrival);
}

void tn_originate(tn_tile *t, const tn_header *h, const tn_body *body)
{
    tn_route_decision d = tn_route(&t->route, h->dst, h->hops, h->hop_limit, TN_NO_PORT);
    if (d.deliver) return; /* addressed to ourselves: nothing to send */
    if (!d.forward) {
        t->counters.route_drops += 1u;
        return;
    }
    tn_forward(t, h, body, d.forward, TN_NO_PORT);
}

tn_header tn_reply_header(const tn_tile *t, const tn_message *request)
{
    tn_header h;
    memset(&h, 0, sizeof h);
    h.flags = TN_FLAG_RESPONSE;
    h.seq = request->h.seq;
    h.src = t->address;
    h.dst = request->h.src;
    h.hop_limit = TN_DEFAULT_HOP_LIMIT;
    return h;
}

void tn_reply_route(tn_tile *t, uint8_t port, bool link_local, const tn_header *h,
                    const tn_body *body)
{
    tn_route_decision d;
    if (link_local || (port == TN_PORT_USB && h->dst == TN_ADDR_HOST)) {
        (void)tn_send_on(t, port, h, body);
        return;
    }
    d = tn_route(&t->route, h->dst, h->hops, h->hop_limit, TN_NO_PORT);
    if (d.forward) {
        tn_forward(t, h, body, d.forward, TN_NO_PORT);
    } else if (!d.deliver) {
        (void)tn_send_on(t, port, h, body); /* unroutable: the arrival port is the way back */
    }
}

void tn_reply_to(tn_tile *t, uint8_t port, const tn_message *request, const tn_body *body)
{
    tn_header h = tn_reply_header(t, request);
    tn_reply_route(t, port, request->h.dst == TN_ADDR_LOCAL, &h, body);
}

bool tn_port_up(const tn_tile *t, uint8_t port, uint64_t now)
{
    const tn_port_state *ps = &t->ports[port];
    if (port == TN_PORT_USB) return connected(t, port);
    return connected(t, port) && !ps->disabled && ps->heard &&
           now - ps->last_rx_us <= t->config.link_timeout_us;
}

void tn_refresh_links(tn_tile *t, uint64_t now)
{
    uint8_t up = 0, p;
    for (p = 0; p < 4u; ++p) {
        if (tn_port_up(t, p, now)) up = (uint8_t)(up | TN_DIR_BIT(tn_port_dir(t, p)));
    }
    if (up != t->route.links_up) {
        t->route.links_up = up;
        tn_send_link_state(t, now);
    }
}

void tn_send_link_state(tn_tile *t, uint64_t now)
{
    tn_header h;
    tn_body b;
    uint8_t p, d;
    if (!tn_enumerated(t)) return;
    t->next_link_state_us = now + t->config.linkstate_period_us;
    memset(&h, 0, sizeof h);
    h.seq = tn_next_seq(t);
    h.src = t->address;
    h.dst = TN_ADDR_LOCAL;
    h.hop_limit = 0;
    b.type = TN_TYPE_LINK_STATE;
    for (d = 0; d < 4u; ++d) b.as.link_state.up[d] = (t->route.links_up & TN_DIR_BIT(d)) != 0;
    for (p = 0; p < 4u; ++p) (void)tn_send_on(t, p, &h, &b);
}
