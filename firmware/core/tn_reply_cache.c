/* Duplicate filters (see tn_reply_cache.h). */
#include "tn_reply_cache.h"

#include <string.h>

static bool live(uint32_t t_ms, uint32_t now_ms)
{
    return (uint32_t)(now_ms - t_ms) <= TN_DEDUP_WINDOW_MS;
}

void tn_flood_init(tn_flood_filter *f)
{
    memset(f, 0, sizeof *f);
}

bool tn_flood_seen(tn_flood_filter *f, uint16_t src, uint16_t seq, uint32_t now_ms)
{
    uint16_t i, idx;
    for (i = 0; i < f->count; ++i) {
        const tn_flood_entry *e;
        idx = (uint16_t)((f->head + TN_FLOOD_ENTRIES - 1u - i) % TN_FLOOD_ENTRIES);
        e = &f->e[idx];
        if (!live(e->t_ms, now_ms)) break; /* older ones are older still */
        if (e->src == src && e->seq == seq) return true;
    }
    f->e[f->head].src = src;
    f->e[f->head].seq = seq;
    f->e[f->head].t_ms = now_ms;
    f->head = (uint16_t)((f->head + 1u) % TN_FLOOD_ENTRIES);
    if (f->count < TN_FLOOD_ENTRIES) f->count += 1u;
    return false;
}

bool tn_query_seen(tn_query_filter *f, uint16_t src, uint16_t seq, uint8_t type,
                   uint32_t body_crc, uint32_t now_ms)
{
    uint16_t i, idx;
    tn_query_entry *n;
    for (i = 0; i < f->count; ++i) {
        const tn_query_entry *e;
        idx = (uint16_t)((f->head + TN_QUERY_ENTRIES - 1u - i) % TN_QUERY_ENTRIES);
        e = &f->e[idx];
        if (!live(e->t_ms, now_ms)) break;
        if (e->src == src && e->seq == seq && e->type == type && e->body_crc == body_crc) {
            return true;
        }
    }
    n = &f->e[f->head];
    n->src = src;
    n->seq = seq;
    n->type = type;
    n->body_crc = body_crc;
    n->t_ms = now_ms;
    f->head = (uint16_t)((f->head + 1u) % TN_QUERY_ENTRIES);
    if (f->count < TN_QUERY_ENTRIES) f->count += 1u;
    return false;
}

void tn_reply_cache_init(tn_reply_cache *c)
{
    memset(c, 0, sizeof *c);
}

tn_reply_entry *tn_reply_cache_lookup(tn_reply_cache *c, uint16_t src, uint16_t seq,
                                      uint8_t type, uint32_t body_crc, uint32_t now_ms)
{
    uint32_t i;
    for (i = 0; i < TN_REPLY_ENTRIES; ++i) {
        tn_reply_entry *e = &c->e[i];
        if (!e->used || e->src != src || e->seq != seq) continue;
        if (!live(e->t_ms, now_ms)) {
            e->used = false;
            continue;
        }
        if (e->type == type && e->body_crc == body_crc) return e;
        e->used = false; /* another request under a reused seq: it is new */
    }
    return NULL;
}

void tn_reply_cache_store(tn_reply_cache *c, uint16_t src, uint16_t seq, uint8_t type,
                          uint32_t body_crc, uint32_t now_ms, uint8_t reply_type,
                          const uint8_t *reply, uint32_t reply_len)
{
    tn_reply_entry *slot = NULL;
    uint32_t i, oldest_age = 0;
    for (i = 0; i < TN_REPLY_ENTRIES; ++i) {
        tn_reply_entry *e = &c->e[i];
        uint32_t age = (uint32_t)(now_ms - e->t_ms);
        if (!e->used || !live(e->t_ms, now_ms)) {
            slot = e;
            break;
        }
        if (slot == NULL || age > oldest_age) {
            slot = e;
            oldest_age = age;
        }
    }
    slot->used = true;
    slot->src = src;
    slot->seq = seq;
    slot->type = type;
    slot->body_crc = body_crc;
    slot->t_ms = now_ms;
    slot->reply_type = reply_len <= TN_REPLY_BODY_MAX ? reply_type : 0u;
    slot->reply_len = (uint8_t)(reply_len <= TN_REPLY_BODY_MAX ? reply_len : 0u);
    if (slot->reply_len > 0) memcpy(slot->reply, reply, slot->reply_len);
}
