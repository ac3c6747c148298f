/* Frames: header, body, CRC, COBS (docs/protocol.md §2-§4) and the per-port receiver.
 *
 *     wire frame = COBS( header[12] || body[msgpack] || crc32_le[4] ) || 0x00
 *
 * Decoding checks, stopping at the first failure (each counted under its TN_ERR_*):
 * cobs, truncated, crc, bad_version, unknown_type, bad_schema, bad_body. For the last
 * four the header is intact and `tn_message.h` is valid, so the receiver can nack.
 */
#ifndef TN_FRAME_H
#define TN_FRAME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "generated/tn_catalogue.h"

typedef struct {
    uint8_t version;
    uint8_t type;
    uint8_t schema;
    uint8_t flags;
    uint16_t seq;
    uint16_t src;
    uint16_t dst;
    uint8_t hops;
    uint8_t hop_limit;
} tn_header;

/* A decoded frame: header, body and the sizes a receiver needs (Commit timing uses
 * the wire size; forwarding re-uses the raw decoded bytes). */
typedef struct {
    tn_header h;
    tn_body body;
    uint16_t wire_len; /* COBS block + delimiter, bytes */
    uint16_t raw_len;  /* header + body + CRC, bytes */
} tn_message;

/* Result of tn_decode_block: TN_DECODE_OK or a TN_ERR_* index. */
#define TN_DECODE_OK 0xFFu

void tn_header_pack(const tn_header *h, uint8_t out[TN_HEADER_SIZE]);
void tn_header_unpack(const uint8_t in[TN_HEADER_SIZE], tn_header *h);

/* Decode one COBS block (delimiter stripped) in place: afterwards block[0..raw_len) holds
 * the raw frame. Returns TN_DECODE_OK (out filled) or the error kind; for header errors
 * (TN_ERR_BAD_VERSION and later) out->h is valid too. Never reads past block[n-1]. */
uint8_t tn_decode_block(uint8_t *block, size_t n, tn_message *out);

/* Encode body with header fields from h (version and schema are set from the catalogue,
 * type from the body) into out; returns the wire length with the delimiter, or 0 if it
 * would exceed TN_MAX_FRAME_WIRE_BYTES or cap. */
size_t tn_encode(const tn_header *h, const tn_body *body, uint8_t *out, size_t cap);

/* The raw frame (header || body || crc, CRC computed) of a message, as a receiver holds
 * it after decoding: the input of tn_reframe_with_hops. Returns its length, 0 if too long. */
size_t tn_encode_raw(const tn_header *h, const tn_body *body, uint8_t *raw, size_t cap);

/* Re-frame the raw decoded bytes raw[0..n) (header || body || crc) with `hops` set and
 * the CRC recomputed: the one forwarding path, the only change a forwarder makes.
 * raw is modified; returns the wire length written to out, 0 if it does not fit. */
size_t tn_reframe_with_hops(uint8_t *raw, size_t n, uint8_t hops, uint8_t *out, size_t cap);

/* ---- the per-port receiver: bytes in, COBS blocks out ---- */
typedef struct {
    uint8_t buf[TN_MAX_ENCODED_BYTES];
    uint16_t len;
    bool skipping; /* after a too_long run, until the next delimiter */
} tn_rx;

typedef enum { TN_RX_NONE = 0, TN_RX_BLOCK, TN_RX_TOO_LONG } tn_rx_event;

void tn_rx_init(tn_rx *rx);
/* Feed one byte. TN_RX_BLOCK: rx->buf[0..rx->len) is a complete block (the caller decodes
 * it, then calls tn_rx_next). TN_RX_TOO_LONG: more than TN_MAX_ENCODED_BYTES arrived
 * without a delimiter, reported once; bytes are skipped up to the next delimiter.
 * Empty frames (two delimiters) are idle fill and produce nothing. */
tn_rx_event tn_rx_push(tn_rx *rx, uint8_t byte);
void tn_rx_next(tn_rx *rx);

#endif /* TN_FRAME_H */
