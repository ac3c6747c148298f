/* Canonical msgpack subset (see tn_msgpack.h for the accepted encodings). */
#include "tn_msgpack.h"

#include <string.h>

void tn_mp_reader_init(tn_mp_reader *r, const uint8_t *data, size_t len)
{
    r->p = data;
    r->end = data + len;
}

bool tn_mp_reader_done(const tn_mp_reader *r)
{
    return r->p == r->end;
}

static bool have(const tn_mp_reader *r, size_t n)
{
    return (size_t)(r->end - r->p) >= n;
}

bool tn_mp_get_array(tn_mp_reader *r, uint32_t count)
{
    if (count > 15u || !have(r, 1) || r->p[0] != (uint8_t)(0x90u | count)) return false;
    r->p += 1;
    return true;
}

static uint32_t be(const uint8_t *p, unsigned n)
{
    uint32_t v = 0;
    unsigned i;
    for (i = 0; i < n; ++i) v = (v << 8) | p[i];
    return v;
}

bool tn_mp_get_uint(tn_mp_reader *r, uint32_t *out, uint32_t lo, uint32_t hi)
{
    uint32_t v;
    uint8_t tag;
    if (!have(r, 1)) return false;
    tag = r->p[0];
    if (tag <= 0x7Fu) {
        v = tag;
        r->p += 1;
    } else if (tag == 0xCCu && have(r, 2)) {
        v = r->p[1];
        r->p += 2;
    } else if (tag == 0xCDu && have(r, 3)) {
        v = be(r->p + 1, 2);
        r->p += 3;
    } else if (tag == 0xCEu && have(r, 5)) {
        v = be(r->p + 1, 4);
        r->p += 5;
    } else if ((tag == 0xD0u && have(r, 2)) || (tag == 0xD1u && have(r, 3)) ||
               (tag == 0xD2u && have(r, 5))) {
        /* int8/16/32: a non-negative value is read as the uint it holds */
        unsigned n = tag == 0xD0u ? 1u : tag == 0xD1u ? 2u : 4u;
        if (r->p[1] & 0x80u) return false; /* negative: below every uint range */
        v = be(r->p + 1, n);
        r->p += 1u + n;
    } else {
        return false; /* negative fixint, uint64/int64, or not an integer */
    }
    if (v < lo || v > hi) return false;
    *out = v;
    return true;
}

bool tn_mp_get_f32(tn_mp_reader *r, float *out, float lo, float hi)
{
    uint32_t bits;
    float v;
    if (!have(r, 5) || r->p[0] != 0xCAu) return false;
    bits = be(r->p + 1, 4);
    memcpy(&v, &bits, sizeof v);
    if (!(lo <= v && v <= hi)) return false; /* also rejects NaN */
    r->p += 5;
    *out = v;
    return true;
}

bool tn_mp_get_bool(tn_mp_reader *r, bool *out)
{
    if (!have(r, 1) || (r->p[0] != 0xC2u && r->p[0] != 0xC3u)) return false;
    *out = r->p[0] == 0xC3u;
    r->p += 1;
    return true;
}

/* Length of the UTF-8 sequence starting at s[0..n), 0 if it is not well-formed. */
static unsigned utf8_sequence(const uint8_t *s, size_t n)
{
    uint8_t c = s[0];
    unsigned len, i;
    uint32_t cp;
    if (c < 0x80u) return 1;
    if (c >= 0xC2u && c <= 0xDFu) {
        len = 2;
        cp = c & 0x1Fu;
    } else if (c >= 0xE0u && c <= 0xEFu) {
        len = 3;
        cp = c & 0x0Fu;
    } else if (c >= 0xF0u && c <= 0xF4u) {
        len = 4;
        cp = c & 0x07u;
    } else {
        return 0;
    }
    if (n < len) return 0;
    for (i = 1; i < len; ++i) {
        if ((s[i] & 0xC0u) != 0x80u) return 0;
        cp = (cp << 6) | (s[i] & 0x3Fu);
    }
    if ((len == 3 && cp < 0x800u) || (len == 4 && cp < 0x10000u)) return 0; /* overlong */
    if (cp > 0x10FFFFu || (cp >= 0xD800u && cp <= 0xDFFFu)) return 0;
    return len;
}

bool tn_mp_get_str(tn_mp_reader *r, char *out, uint32_t max, uint8_t *len)
{
    uint32_t n, i, head;
    if (!have(r, 1)) return false;
    if ((r->p[0] & 0xE0u) == 0xA0u) { /* fixstr */
        n = r->p[0] & 0x1Fu;
        head = 1u;
    } else if (r->p[0] == 0xD9u && have(r, 2)) { /* str8 */
        n = r->p[1];
        head = 2u;
    } else {
        return false;
    }
    if (n > max || !have(r, head + n)) return false;
    for (i = 0; i < n;) {
        unsigned step = utf8_sequence(r->p + head + i, n - i);
        if (step == 0) return false;
        i += step;
    }
    memcpy(out, r->p + head, n);
    *len = (uint8_t)n;
    r->p += head + n;
    return true;
}

bool tn_mp_get_bin(tn_mp_reader *r, uint8_t *out, uint32_t max, uint8_t *len)
{
    uint32_t n;
    if (!have(r, 2) || r->p[0] != 0xC4u) return false;
    n = r->p[1];
    if (n > max || !have(r, 2u + n)) return false;
    memcpy(out, r->p + 2, n);
    *len = (uint8_t)n;
    r->p += 2u + n;
    return true;
}

void tn_mp_writer_init(tn_mp_writer *w, uint8_t *out, size_t cap)
{
    w->p = out;
    w->start = out;
    w->end = out + cap;
    w->overflow = false;
}

size_t tn_mp_writer_length(const tn_mp_writer *w)
{
    return w->overflow ? 0u : (size_t)(w->p - w->start);
}

static void put(tn_mp_writer *w, const uint8_t *bytes, size_t n)
{
    if (w->overflow || (size_t)(w->end - w->p) < n) {
        w->overflow = true;
        return;
    }
    memcpy(w->p, bytes, n);
    w->p += n;
}

static void put_be(tn_mp_writer *w, uint8_t tag, uint32_t v, unsigned n)
{
    uint8_t b[5];
    unsigned i;
    b[0] = tag;
    for (i = 0; i < n; ++i) b[1 + i] = (uint8_t)(v >> (8u * (n - 1u - i)));
    put(w, b, 1u + n);
}

void tn_mp_put_array(tn_mp_writer *w, uint32_t count)
{
    uint8_t b = (uint8_t)(0x90u | (count & 0x0Fu));
    if (count > 15u) {
        w->overflow = true;
        return;
    }
    put(w, &b, 1);
}

void tn_mp_put_uint(tn_mp_writer *w, uint32_t v)
{
    if (v <= 0x7Fu) {
        uint8_t b = (uint8_t)v;
        put(w, &b, 1);
    } else if (v <= 0xFFu) {
        put_be(w, 0xCCu, v, 1);
    } else if (v <= 0xFFFFu) {
        put_be(w, 0xCDu, v, 2);
    } else {
        put_be(w, 0xCEu, v, 4);
    }
}

void tn_mp_put_f32(tn_mp_writer *w, float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    put_be(w, 0xCAu, bits, 4);
}

void tn_mp_put_bool(tn_mp_writer *w, bool v)
{
    uint8_t b = v ? 0xC3u : 0xC2u;
    put(w, &b, 1);
}

void tn_mp_put_str(tn_mp_writer *w, const char *s, uint8_t len)
{
    uint8_t tag = (uint8_t)(0xA0u | (len & 0x1Fu));
    if (len > 31u) {
        w->overflow = true;
        return;
    }
    put(w, &tag, 1);
    put(w, (const uint8_t *)s, len);
}

void tn_mp_put_bin(tn_mp_writer *w, const uint8_t *b, uint8_t len)
{
    uint8_t head[2];
    head[0] = 0xC4u;
    head[1] = len;
    put(w, head, 2);
    put(w, b, len);
}
