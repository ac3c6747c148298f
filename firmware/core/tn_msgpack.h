/* Canonical msgpack set (docs/protocol.md §6.1): the only encodings a tile core reads
 * (conformance case messages.canonical_encoding). It writes the shortest of them.
 *
 * A conforming sender (docs/protocol.md §6.1, and firmware_proto's encoder) packs
 * floats as float32, integers in their shortest form, booleans as msgpack bool,
 * bytes as bin and text as str. The core reads that, and every unsigned integer width:
 *
 *   array   fixarray 0x90..0x9F (every body and tuple field has <= 15 elements)
 *   uint    positive fixint 0x00..0x7F, 0xCC uint8, 0xCD uint16, 0xCE uint32, and
 *           0xD0/0xD1/0xD2 int8/16/32 holding a value >= 0: any width that holds it
 *           (a negative value is out of every uint range; uint64/int64 are rejected)
 *   float   0xCA float32 only (an integer or a float64 in a float field is rejected)
 *   bool    0xC2 / 0xC3
 *   str     fixstr 0xA0..0xBF or str8 0xD9, valid UTF-8 (no overlong forms, surrogates
 *           or > U+10FFFF)
 *   bin     0xC4 bin8
 *
 * Anything else is bad_body. A body the core accepts re-encodes to its shortest form,
 * which re-encodes to itself (the fuzz test checks both).
 * The host (firmware_proto) stays tolerant, as §6.1 asks of receivers in general.
 * No heap: a reader walks a caller's buffer, a writer fills one and records overflow.
 */
#ifndef TN_MSGPACK_H
#define TN_MSGPACK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef struct {
    const uint8_t *p;
    const uint8_t *end;
} tn_mp_reader;

typedef struct {
    uint8_t *p;
    uint8_t *start;
    uint8_t *end;
    bool overflow;
} tn_mp_writer;

void tn_mp_reader_init(tn_mp_reader *r, const uint8_t *data, size_t len);
/* True when every byte has been consumed (no trailing bytes). */
bool tn_mp_reader_done(const tn_mp_reader *r);
/* A fixarray of exactly `count` elements. */
bool tn_mp_get_array(tn_mp_reader *r, uint32_t count);
/* An unsigned integer in [lo, hi], in any unsigned or signed width up to 32 bits. */
bool tn_mp_get_uint(tn_mp_reader *r, uint32_t *out, uint32_t lo, uint32_t hi);
/* A float32 in [lo, hi] (NaN never is). */
bool tn_mp_get_f32(tn_mp_reader *r, float *out, float lo, float hi);
bool tn_mp_get_bool(tn_mp_reader *r, bool *out);
/* A fixstr of at most `max` UTF-8 bytes (copied, no NUL added). */
bool tn_mp_get_str(tn_mp_reader *r, char *out, uint32_t max, uint8_t *len);
/* A bin8 of at most `max` bytes. */
bool tn_mp_get_bin(tn_mp_reader *r, uint8_t *out, uint32_t max, uint8_t *len);

void tn_mp_writer_init(tn_mp_writer *w, uint8_t *out, size_t cap);
/* Bytes written, or 0 if anything did not fit. */
size_t tn_mp_writer_length(const tn_mp_writer *w);
void tn_mp_put_array(tn_mp_writer *w, uint32_t count);
void tn_mp_put_uint(tn_mp_writer *w, uint32_t v);
void tn_mp_put_f32(tn_mp_writer *w, float v);
void tn_mp_put_bool(tn_mp_writer *w, bool v);
void tn_mp_put_str(tn_mp_writer *w, const char *s, uint8_t len);
void tn_mp_put_bin(tn_mp_writer *w, const uint8_t *b, uint8_t len);

#endif /* TN_MSGPACK_H */
