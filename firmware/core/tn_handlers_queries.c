/* Simple requests (tilenet/agent/handlers/queries.py): Ping, GetInfo, GetState,
 * StreamState, Heartbeat. */
#include <string.h>

#include "tn_internal.h"

static tn_reply body_reply(void)
{
    tn_reply r = tn_answer_none();
    r.kind = TN_ANSWER_BODY;
    return r;
}

tn_reply handle_ping(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    tn_reply r = body_reply();
    (void)t;
    (void)port;
    (void)now;
    r.body.type = TN_TYPE_PONG;
    r.body.as.pong.nonce = msg->body.as.ping.nonce;
    r.body.as.pong.request_hops = msg->h.hops;
    return r;
}

tn_reply handle_identify(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    float seconds = msg->body.as.identify.seconds;
    (void)port;
    /* Blink until now + seconds (0 stops it); any mode, nothing moves (§7: Identify). */
    t->identify_until_us = seconds > 0.0f ? now + (uint64_t)(seconds * 1e6f + 0.5f) : 0u;
    tn_indicate(t, now);
    return tn_answer_none();
}

tn_reply handle_get_info(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    tn_reply r = body_reply();
    tn_msg_info *info = &r.body.as.info;
    (void)msg;
    (void)port;
    (void)now;
    r.body.type = TN_TYPE_INFO;
    info->firmware_len = t->config.firmware_len;
    memcpy(info->firmware, t->config.firmware, t->config.firmware_len);
    info->protocol_version = TN_PROTOCOL_VERSION;
    info->schema_fingerprint = TN_SCHEMA_FINGERPRINT;
    info->unique_id_len = t->config.unique_id_len;
    memcpy(info->unique_id, t->config.unique_id, t->config.unique_id_len);
    info->capabilities = t->config.capabilities;
    return r;
}

tn_reply handle_get_state(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    tn_reply r = body_reply();
    (void)msg;
    (void)port;
    (void)now;
    tn_state_report(t, &r.body);
    return r;
}

tn_reply handle_stream_state(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    (void)port;
    (void)tn_start_stream(t, msg->body.as.stream_state.rate, msg->h.src, now);
    return tn_answer_none();
}

tn_reply handle_heartbeat(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    (void)msg;
    (void)port;
    tn_watchdog_feed(&t->watchdog, now);
    return tn_answer_none();
}
