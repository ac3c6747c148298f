/* Consistent Overhead Byte Stuffing, canonical form (docs/protocol.md §2.1), no heap. */
#ifndef TN_COBS_H
#define TN_COBS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* Encode in[0..n) into out (cap bytes, no delimiter written); returns the encoded
 * length, or 0 if it does not fit. The output contains no 0x00. */
size_t tn_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);

/* Decode the block buf[0..n) in place (the output never overtakes the input); returns
 * false if a code byte points past the end (or the block is empty or holds a 0x00). */
bool tn_cobs_decode_in_place(uint8_t *buf, size_t n, size_t *out_len);

#endif /* TN_COBS_H */
