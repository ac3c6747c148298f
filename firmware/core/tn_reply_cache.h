/* Duplicate filters, memory-conscious (firmware_proto/dedup.py, tilenet/agent/reply_cache.py).
 *
 * Flood filter: broadcasts seen, by (src, seq), for the 2 s window: a copy already seen is
 * neither executed nor forwarded again (§9.2). 8 bytes an entry, TN_FLOOD_ENTRIES of them.
 *
 * Reply cache: the rule is "cache only replies that must be replayed". A query (GetState,
 * Ping, Get*) changes nothing, so a repeat is simply answered afresh and never enters the
 * cache. A command (SetPose, StagePose, SetConfig, Stop, ...) must not run twice, so its
 * (src, seq), its identity (type and a CRC-32 of its body bytes) and the answer it got are
 * kept for the window: the answer's msgpack body is at most TN_REPLY_BODY_MAX bytes
 * (PoseTaken, the largest, is 19), so an entry is 40 bytes. TN_REPLY_ENTRIES entries keep
 * every command of the window as long as a tile receives fewer than TN_REPLY_ENTRIES
 * commands per window — 32 commands/s to one tile over 2 s, and far more over the 0.41 s a
 * sender actually retransmits (§11.1); past that the oldest entry is forgotten first and a
 * very late retransmission of it would run again. A different request reusing a (src, seq)
 * replaces the entry.
 *
 * Query filter: the last TN_QUERY_ENTRIES queries (src, seq, type, body CRC) of the
 * window, no reply: a retransmitted query is answered afresh but counted a duplicate, not
 * executed again (StateReport.executed, §7.2.1). 16 bytes an entry.
 * Times are ms (uint32, wrap-safe differences).
 */
#ifndef TN_REPLY_CACHE_H
#define TN_REPLY_CACHE_H

#include <stdbool.h>
#include <stdint.h>

#ifndef TN_FLOOD_ENTRIES
#define TN_FLOOD_ENTRIES 256u
#endif
#ifndef TN_REPLY_ENTRIES
#define TN_REPLY_ENTRIES 64u
#endif
#ifndef TN_QUERY_ENTRIES
#define TN_QUERY_ENTRIES 16u
#endif
#define TN_REPLY_BODY_MAX 24u
#define TN_DEDUP_WINDOW_MS 2000u

typedef struct {
    uint16_t src, seq;
    uint32_t t_ms;
} tn_flood_entry;

typedef struct {
    tn_flood_entry e[TN_FLOOD_ENTRIES];
    uint16_t head, count;
} tn_flood_filter;

typedef struct {
    bool used;
    uint8_t type;        /* request type id */
    uint8_t reply_type;  /* 0: the request was not answered */
    uint8_t reply_len;
    uint16_t src, seq;
    uint32_t body_crc;   /* identity of the request's body */
    uint32_t t_ms;       /* first seen */
    uint8_t reply[TN_REPLY_BODY_MAX];
} tn_reply_entry;

typedef struct {
    tn_reply_entry e[TN_REPLY_ENTRIES];
} tn_reply_cache;

typedef struct {
    uint16_t src, seq;
    uint8_t type;
    uint32_t body_crc;
    uint32_t t_ms;
} tn_query_entry;

typedef struct {
    tn_query_entry e[TN_QUERY_ENTRIES];
    uint16_t head, count;
} tn_query_filter;

/* True if the same query (src, seq, type, body CRC) was seen within the window; otherwise
 * record it (the oldest is forgotten first) and return false. */
bool tn_query_seen(tn_query_filter *f, uint16_t src, uint16_t seq, uint8_t type,
                   uint32_t body_crc, uint32_t now_ms);

void tn_flood_init(tn_flood_filter *f);
/* True if (src, seq) was seen within the window; otherwise record it and return false. */
bool tn_flood_seen(tn_flood_filter *f, uint16_t src, uint16_t seq, uint32_t now_ms);

void tn_reply_cache_init(tn_reply_cache *c);
/* The live entry for the same request (src, seq, type, body CRC), or NULL. A live entry
 * for another request under the same (src, seq) is dropped. */
tn_reply_entry *tn_reply_cache_lookup(tn_reply_cache *c, uint16_t src, uint16_t seq,
                                      uint8_t type, uint32_t body_crc, uint32_t now_ms);
/* Record the request and its answer (reply_type 0 = none; body bytes ≤ TN_REPLY_BODY_MAX,
 * else it is recorded as executed without a replayable answer). */
void tn_reply_cache_store(tn_reply_cache *c, uint16_t src, uint16_t seq, uint8_t type,
                          uint32_t body_crc, uint32_t now_ms, uint8_t reply_type,
                          const uint8_t *reply, uint32_t reply_len);

#endif /* TN_REPLY_CACHE_H */
