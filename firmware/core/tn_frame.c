/* Frames (see tn_frame.h). */
#include "tn_frame.h"

#include "tn_cobs.h"
#include "tn_crc32.h"

static void put_le16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static uint16_t get_le16(const uint8_t *p)
{
    return (uint16_t)(p[0] | (p[1] << 8));
}

static void put_le32(uint8_t *p, uint32_t v)
{
    put_le16(p, (uint16_t)(v & 0xFFFFu));
    put_le16(p + 2, (uint16_t)(v >> 16));
}

static uint32_t get_le32(const uint8_t *p)
{
    return (uint32_t)get_le16(p) | ((uint32_t)get_le16(p + 2) << 16);
}

void tn_header_pack(const tn_header *h, uint8_t out[TN_HEADER_SIZE])
{
    out[0] = h->version;
    out[1] = h->type;
    out[2] = h->schema;
    out[3] = h->flags;
    put_le16(out + 4, h->seq);
    put_le16(out + 6, h->src);
    put_le16(out + 8, h->dst);
    out[10] = h->hops;
    out[11] = h->hop_limit;
}

void tn_header_unpack(const uint8_t in[TN_HEADER_SIZE], tn_header *h)
{
    h->version = in[0];
    h->type = in[1];
    h->schema = in[2];
    h->flags = in[3];
    h->seq = get_le16(in + 4);
    h->src = get_le16(in + 6);
    h->dst = get_le16(in + 8);
    h->hops = in[10];
    h->hop_limit = in[11];
}

uint8_t tn_decode_block(uint8_t *block, size_t n, tn_message *out)
{
    size_t raw;
    const tn_type_info *info;
    if (!tn_cobs_decode_in_place(block, n, &raw)) return TN_ERR_COBS;
    if (raw < TN_MIN_DECODED_BYTES) return TN_ERR_TRUNCATED;
    if (tn_crc32(0, block, raw - TN_CRC_SIZE) != get_le32(block + raw - TN_CRC_SIZE)) {
        return TN_ERR_CRC;
    }
    tn_header_unpack(block, &out->h);
    out->wire_len = (uint16_t)(n + 1u);
    out->raw_len = (uint16_t)raw;
    if (out->h.version != TN_PROTOCOL_VERSION) return TN_ERR_BAD_VERSION;
    info = tn_type_info_of(out->h.type);
    if (info == NULL) return TN_ERR_UNKNOWN_TYPE;
    if (out->h.schema != info->schema) return TN_ERR_BAD_SCHEMA;
    if (!tn_body_decode(out->h.type, block + TN_HEADER_SIZE,
                        raw - TN_HEADER_SIZE - TN_CRC_SIZE, &out->body)) {
        return TN_ERR_BAD_BODY;
    }
    return TN_DECODE_OK;
}

static size_t frame_raw(uint8_t *raw, size_t n, uint8_t *out, size_t cap)
{
    size_t enc;
    put_le32(raw + n, tn_crc32(0, raw, n));
    if (cap > TN_MAX_FRAME_WIRE_BYTES) cap = TN_MAX_FRAME_WIRE_BYTES;
    if (cap < 2) return 0;
    enc = tn_cobs_encode(raw, n + TN_CRC_SIZE, out, cap - 1u);
    if (enc == 0 || enc > TN_MAX_ENCODED_BYTES) return 0;
    out[enc] = TN_DELIMITER;
    return enc + 1u;
}

size_t tn_encode_raw(const tn_header *h, const tn_body *body, uint8_t *raw, size_t cap)
{
    tn_header hh = *h;
    const tn_type_info *info = tn_type_info_of(body->type);
    size_t len;
    if (info == NULL || cap < TN_MIN_DECODED_BYTES) return 0;
    if (cap > TN_MAX_DECODED_BYTES) cap = TN_MAX_DECODED_BYTES;
    hh.version = TN_PROTOCOL_VERSION;
    hh.type = body->type;
    hh.schema = info->schema;
    tn_header_pack(&hh, raw);
    len = tn_body_encode(body, raw + TN_HEADER_SIZE, cap - TN_HEADER_SIZE - TN_CRC_SIZE);
    if (len == 0) return 0;
    put_le32(raw + TN_HEADER_SIZE + len, tn_crc32(0, raw, TN_HEADER_SIZE + len));
    return TN_HEADER_SIZE + len + TN_CRC_SIZE;
}

size_t tn_encode(const tn_header *h, const tn_body *body, uint8_t *out, size_t cap)
{
    uint8_t raw[TN_MAX_DECODED_BYTES];
    size_t n = tn_encode_raw(h, body, raw, sizeof raw);
    if (n == 0) return 0;
    return frame_raw(raw, n - TN_CRC_SIZE, out, cap);
}

size_t tn_reframe_with_hops(uint8_t *raw, size_t n, uint8_t hops, uint8_t *out, size_t cap)
{
    if (n < TN_MIN_DECODED_BYTES || n > TN_MAX_DECODED_BYTES) return 0;
    raw[10] = hops;
    return frame_raw(raw, n - TN_CRC_SIZE, out, cap);
}

void tn_rx_init(tn_rx *rx)
{
    rx->len = 0;
    rx->skipping = false;
}

tn_rx_event tn_rx_push(tn_rx *rx, uint8_t byte)
{
    if (byte == TN_DELIMITER) {
        if (rx->skipping) {
            rx->skipping = false;
            return TN_RX_NONE;
        }
        return rx->len > 0 ? TN_RX_BLOCK : TN_RX_NONE;
    }
    if (rx->skipping) return TN_RX_NONE;
    if (rx->len >= TN_MAX_ENCODED_BYTES) {
        rx->len = 0;
        rx->skipping = true;
        return TN_RX_TOO_LONG;
    }
    rx->buf[rx->len++] = byte;
    return TN_RX_NONE;
}

void tn_rx_next(tn_rx *rx)
{
    rx->len = 0;
}
