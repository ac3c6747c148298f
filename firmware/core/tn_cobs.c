/* COBS (Cheshire & Baker 1999), the same walk as firmware_proto.cobs. */
#include "tn_cobs.h"

size_t tn_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    size_t code_at = 0, o = 1, i;
    uint8_t code = 1;
    if (cap == 0) return 0;
    for (i = 0; i < n; ++i) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
            if (o > cap) return 0;
            continue;
        }
        if (o >= cap) return 0;
        out[o++] = in[i];
        if (++code == 0xFFu) {
            out[code_at] = code;
            if (i + 1 == n) return o; /* canonical: a final full block has no trailing code */
            code_at = o++;
            code = 1;
            if (o > cap) return 0;
        }
    }
    out[code_at] = code;
    return o;
}

bool tn_cobs_decode_in_place(uint8_t *buf, size_t n, size_t *out_len)
{
    size_t i = 0, o = 0;
    if (n == 0) return false;
    while (i < n) {
        uint8_t code = buf[i];
        size_t j, k;
        if (code == 0) return false;
        j = i + code;
        if (j > n) return false;
        for (k = i + 1; k < j; ++k) {
            if (buf[k] == 0) return false;
            buf[o++] = buf[k];
        }
        i = j;
        if (code != 0xFFu && i < n) buf[o++] = 0;
    }
    *out_len = o;
    return true;
}
