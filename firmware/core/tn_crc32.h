/* CRC-32/ISO-HDLC (the zlib CRC): poly 0x04C11DB7 reflected, init and xorout 0xFFFFFFFF,
 * check value 0xCBF43926 for "123456789" (docs/protocol.md §2.3). */
#ifndef TN_CRC32_H
#define TN_CRC32_H

#include <stddef.h>
#include <stdint.h>

/* CRC of data[0..n), continuing from `crc` (start with 0). */
uint32_t tn_crc32(uint32_t crc, const uint8_t *data, size_t n);

#endif /* TN_CRC32_H */
