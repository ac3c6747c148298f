/* The receive path (tilenet/agent/receive.py): every decoded frame goes through one
 * routing decision; broadcasts are de-duplicated before it; frames for this tile are run
 * through the request table under the message contract (generated tn_type_info). */
#include <string.h>

#include "tn_crc32.h"
#include "tn_internal.h"

tn_reply tn_refused(uint8_t code, uint32_t detail)
{
    tn_reply r;
    memset(&r, 0, sizeof r);
    r.kind = TN_ANSWER_REFUSED;
    r.code = code;
    r.detail = detail;
    return r;
}

tn_reply tn_answer_none(void)
{
    tn_reply r;
    memset(&r, 0, sizeof r);
    r.kind = TN_ANSWER_NONE;
    return r;
}

static uint32_t now_ms(uint64_t now)
{
    return (uint32_t)(now / 1000u);
}

static void nack_body(tn_body *b, uint8_t type, uint8_t code, uint8_t hops, uint32_t detail)
{
    b->type = TN_TYPE_NACK;
    b->as.nack.request_type = type;
    b->as.nack.code = code;
    b->as.nack.request_hops = hops;
    b->as.nack.detail = detail;
}

/* The answer the flag rule gives an executed request (firmware_proto.contract), into
 * `out`; false = no answer. A unicast request with ACK_REQUESTED gets its typed reply or an
 * Ack; one without gets none unless it is a query; a broadcast is never answered. */
static bool success_answer(const tn_message *msg, const tn_type_info *info, const tn_reply *r,
                           tn_body *out)
{
    bool asked = (msg->h.flags & TN_FLAG_ACK_REQUESTED) != 0;
    if (info->role != TN_ROLE_REQUEST || msg->h.dst == TN_ADDR_BROADCAST) return false;
    if (!asked && !info->query) return false;
    if (info->reply != 0u) {
        if (r->kind != TN_ANSWER_BODY) return false;
        *out = r->body;
        return true;
    }
    out->type = TN_TYPE_ACK;
    out->as.ack.request_type = msg->h.type;
    out->as.ack.request_hops = msg->h.hops;
    return true;
}

/* Run the handler under the latch rule; the answer (false: none). */
static bool execute(tn_tile *t, tn_handler handler, const tn_type_info *info, uint8_t port,
                    const tn_message *msg, uint64_t now, bool repeat, tn_body *out)
{
    tn_reply r;
    if (info->motion && tn_latched(t)) {
        r = tn_refused(TN_NACK_LATCHED, 0);
    } else {
        r = handler(t, msg, port, now);
    }
    if (r.kind == TN_ANSWER_REFUSED) {
        t->counters.refused += 1u;
        if (info->role != TN_ROLE_REQUEST || msg->h.dst == TN_ADDR_BROADCAST) return false;
        nack_body(out, msg->h.type, r.code, msg->h.hops, r.detail);
        return true;
    }
    /* §7.2.1: requests carried out, queries included, as the contract's `counted` says
     * (not Assign); a repeated query (answered afresh, a duplicate) is not counted. */
    if (info->counted && !repeat) {
        t->counters.executed += 1u;
    }
    return success_answer(msg, info, &r, out);
}

/* Execute a request addressed to this tile (or LOCAL, or broadcast) and answer it. */
static void deliver(tn_tile *t, uint8_t port, const tn_message *msg, const uint8_t *raw,
                    uint64_t now)
{
    const tn_type_info *info = tn_type_info_of(msg->h.type);
    tn_handler handler = tn_handler_of(msg->h.type);
    tn_body answer;
    bool answered, filtered, dedup, repeat = false;
    uint32_t crc = 0;
    if ((msg->h.flags & TN_FLAG_RESPONSE) || info == NULL || handler == NULL) {
        t->counters.responses_ignored += 1u;
        return;
    }
    /* A unicast request under the duplicate rule is known by (src, seq, type, body CRC).
     * Only commands are cached: a repeated query is answered afresh (tn_reply_cache.h). */
    filtered = info->dedup && msg->h.dst != TN_ADDR_BROADCAST;
    dedup = filtered && !info->query;
    if (filtered) {
        crc = tn_crc32(0, raw + TN_HEADER_SIZE, (size_t)msg->raw_len - TN_HEADER_SIZE - TN_CRC_SIZE);
    }
    if (dedup) {
        tn_reply_entry *e = tn_reply_cache_lookup(&t->replies, msg->h.src, msg->h.seq,
                                                  msg->h.type, crc, now_ms(now));
        if (e != NULL) {
            t->counters.duplicates += 1u;
            if (e->reply_type != 0u && tn_body_decode(e->reply_type, e->reply, e->reply_len,
                                                      &answer)) {
                tn_reply_to(t, port, msg, &answer);
            }
            return;
        }
    }
    if (filtered && info->query) {
        repeat = tn_query_seen(&t->queries, msg->h.src, msg->h.seq, msg->h.type, crc, now_ms(now));
        if (repeat) t->counters.duplicates += 1u;
    }
    answered = execute(t, handler, info, port, msg, now, repeat, &answer);
    if (dedup) {
        uint8_t bytes[TN_REPLY_BODY_MAX];
        size_t n = answered ? tn_body_encode(&answer, bytes, sizeof bytes) : 0u;
        tn_reply_cache_store(&t->replies, msg->h.src, msg->h.seq, msg->h.type, crc, now_ms(now),
                             n > 0 ? answer.type : 0u, bytes, (uint32_t)n);
    }
    if (answered) tn_reply_to(t, port, msg, &answer);
}

static void drop(tn_tile *t, uint8_t port, const tn_message *msg, uint8_t reason)
{
    t->counters.route_drops += 1u;
    if ((msg->h.flags & TN_FLAG_ACK_REQUESTED) && !(msg->h.flags & TN_FLAG_RESPONSE) &&
        (reason == TN_DROP_NO_ROUTE || reason == TN_DROP_HOP_LIMIT)) {
        tn_body b;
        tn_header h = tn_reply_header(t, msg);
        nack_body(&b, msg->h.type, reason == TN_DROP_HOP_LIMIT ? TN_NACK_HOP_LIMIT : TN_NACK_NO_ROUTE,
                  msg->h.hops, msg->h.dst);
        tn_reply_route(t, port, false, &h, &b);
    }
}

static void note_heard(tn_tile *t, uint8_t port, uint64_t now)
{
    tn_port_state *ps = &t->ports[port];
    bool was_down = !ps->heard || now - ps->last_rx_us > t->config.link_timeout_us;
    ps->rx_frames += 1u;
    ps->heard = true;
    ps->last_rx_us = now;
    if (port != TN_PORT_USB && was_down) tn_refresh_links(t, now); /* the link came (back) up */
}

void tn_on_message(tn_tile *t, uint8_t port, tn_message *msg, uint8_t *raw, uint64_t now)
{
    uint8_t arrival = tn_port_dir(t, port);
    tn_route_decision d;
    note_heard(t, port, now);
    if (msg->h.dst == TN_ADDR_BROADCAST) {
        if (tn_flood_seen(&t->flood, msg->h.src, msg->h.seq, now_ms(now))) {
            t->counters.flood_duplicates += 1u;
            return;
        }
        d = tn_route(&t->route, msg->h.dst, msg->h.hops, msg->h.hop_limit, arrival);
        /* Forward first (Commit timing counts store-and-forward hops); re-framing changes
         * only the hops byte and the CRC, so the body the delivery reads is intact. */
        if (d.forward) tn_forward_frame(t, raw, msg->raw_len, msg->h.hops, d.forward, arrival);
        deliver(t, port, msg, raw, now);
        return;
    }
    if (msg->h.dst == TN_ADDR_LOCAL) {
        deliver(t, port, msg, raw, now);
        return;
    }
    if (msg->h.dst == TN_ADDR_HOST && port == TN_PORT_USB) return; /* our own, looped back */
    d = tn_route(&t->route, msg->h.dst, msg->h.hops, msg->h.hop_limit, arrival);
    if (d.deliver) {
        deliver(t, port, msg, raw, now);
    } else if (d.forward) {
        tn_forward_frame(t, raw, msg->raw_len, msg->h.hops, d.forward, arrival);
    } else {
        drop(t, port, msg, d.drop);
    }
}

/* The Nack for an intact frame we cannot use (nack_for_error). */
static void nack_for_error(uint8_t kind, const tn_header *h, tn_body *b)
{
    uint8_t code = TN_NACK_INTERNAL;
    uint32_t detail = 0;
    if (kind == TN_ERR_BAD_VERSION) {
        code = TN_NACK_VERSION_MISMATCH;
        detail = TN_PROTOCOL_VERSION;
    } else if (kind == TN_ERR_BAD_SCHEMA) {
        code = TN_NACK_SCHEMA_MISMATCH;
        detail = TN_SCHEMA_FINGERPRINT;
    } else if (kind == TN_ERR_UNKNOWN_TYPE) {
        code = TN_NACK_UNKNOWN_TYPE;
        detail = h->type;
    } else if (kind == TN_ERR_BAD_BODY) {
        code = TN_NACK_BAD_BODY;
    }
    nack_body(b, h->type, code, h->hops, detail);
}

void tn_on_error(tn_tile *t, uint8_t port, uint8_t kind, tn_message *msg, uint8_t *raw,
                 uint64_t now)
{
    const tn_header *h = &msg->h;
    uint8_t arrival = tn_port_dir(t, port);
    tn_route_decision d;
    t->decode_errors[kind] += 1u;
    if (kind < TN_ERR_BAD_VERSION) return; /* no header can be trusted: dropped silently */
    note_heard(t, port, now);
    if (h->dst == TN_ADDR_BROADCAST) {
        if (tn_flood_seen(&t->flood, h->src, h->seq, now_ms(now))) return;
        d = tn_route(&t->route, h->dst, h->hops, h->hop_limit, arrival);
        if (d.forward) tn_forward_frame(t, raw, msg->raw_len, h->hops, d.forward, arrival);
        return;
    }
    if (h->dst == TN_ADDR_LOCAL || h->dst == t->address) {
        if (!(h->flags & TN_FLAG_RESPONSE)) {
            tn_body b;
            nack_for_error(kind, h, &b);
            tn_reply_to(t, port, msg, &b);
        }
        return;
    }
    d = tn_route(&t->route, h->dst, h->hops, h->hop_limit, arrival);
    if (d.forward) {
        tn_forward_frame(t, raw, msg->raw_len, h->hops, d.forward, arrival);
    } else {
        t->counters.route_drops += 1u;
    }
}
