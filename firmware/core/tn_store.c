/* Persistence through the HAL (tilenet/agent/persistence.py): one record holding the
 * calibration and the configuration variables, checked by magic, version and CRC-32.
 *
 *   off size
 *   0   4    magic "TNS1"
 *   4   1    flags: bit 0 calibration valid
 *   5   6    zero[3], u16 little-endian, encoder counts
 *   11  1    reversed bits, leg i = bit i
 *   12  48   variables THETA_MIN..VIBRATE_FREQUENCY, float32 little-endian (STREAM_RATE
 *            is stored but never restored: a stream is not resumed after a power cycle)
 *   60  4    CRC-32 of bytes 0..59
 */
#include <string.h>

#include "tn_crc32.h"
#include "tn_internal.h"

#define RECORD_BYTES 64u

static void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

bool tn_store_save(tn_tile *t)
{
    uint8_t rec[RECORD_BYTES];
    uint32_t k;
    int i;
    memset(rec, 0, sizeof rec);
    memcpy(rec, "TNS1", 4);
    rec[4] = t->calibrated ? 1u : 0u;
    for (i = 0; i < 3; ++i) {
        rec[5 + 2 * i] = (uint8_t)(t->calibration.zero[i] & 0xFFu);
        rec[6 + 2 * i] = (uint8_t)(t->calibration.zero[i] >> 8);
        if (t->calibration.reversed[i]) rec[11] = (uint8_t)(rec[11] | (1u << i));
    }
    for (k = 1; k <= TN_CFG_COUNT; ++k) {
        uint32_t bits;
        memcpy(&bits, &t->variables[k], sizeof bits);
        put_u32(rec + 12 + 4 * (k - 1u), bits);
    }
    put_u32(rec + 60, tn_crc32(0, rec, 60));
    if (t->hal->store_save == NULL || !t->hal->store_save(t->hal->ctx, rec, sizeof rec)) {
        t->counters.store_failures += 1u;
        return false;
    }
    return true;
}

void tn_store_load(tn_tile *t)
{
    uint8_t rec[RECORD_BYTES];
    uint32_t k;
    int i;
    if (t->hal->store_load == NULL || !t->hal->store_load(t->hal->ctx, rec, sizeof rec)) return;
    if (memcmp(rec, "TNS1", 4) != 0 || get_u32(rec + 60) != tn_crc32(0, rec, 60)) return;
    if (rec[4] & 1u) {
        for (i = 0; i < 3; ++i) {
            uint16_t z = (uint16_t)(rec[5 + 2 * i] | (rec[6 + 2 * i] << 8));
            t->calibration.zero[i] = (uint16_t)(z % TN_ENCODER_COUNTS);
            t->calibration.reversed[i] = (rec[11] >> i) & 1u;
        }
        t->calibrated = true;
        t->calibration_persisted = true;
    }
    for (k = 1; k <= TN_CFG_COUNT; ++k) {
        uint32_t bits = get_u32(rec + 12 + 4 * (k - 1u));
        float v;
        memcpy(&v, &bits, sizeof v);
        /* Out-of-range values are ignored: a stale store never stops a tile from booting. */
        if (k != TN_CFG_STREAM_RATE && tn_config_specs[k].lo <= v && v <= tn_config_specs[k].hi) {
            t->variables[k] = v;
        }
    }
    if (!(t->variables[TN_CFG_THETA_MIN] < t->variables[TN_CFG_THETA_MAX])) {
        t->variables[TN_CFG_THETA_MIN] = tn_config_specs[TN_CFG_THETA_MIN].dflt;
        t->variables[TN_CFG_THETA_MAX] = tn_config_specs[TN_CFG_THETA_MAX].dflt;
    }
}
