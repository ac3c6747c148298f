/* Deterministic random values for the C tests (xorshift32). */
#include "tn_catalogue_random.h"

uint32_t tn_rng_next(tn_rng *rng)
{
    uint32_t x = rng->s ? rng->s : 0x9E3779B9u;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    rng->s = x;
    return x;
}

uint32_t tn_rng_uint(tn_rng *rng, uint32_t lo, uint32_t hi)
{
    uint32_t span = hi - lo;
    uint32_t pick = tn_rng_next(rng) & 7u;
    if (pick == 0u) return lo; /* the bounds, often */
    if (pick == 1u) return hi;
    if (span == 0xFFFFFFFFu) return tn_rng_next(rng);
    return lo + tn_rng_next(rng) % (span + 1u);
}

float tn_rng_f32(tn_rng *rng, float lo, float hi)
{
    uint32_t pick = tn_rng_next(rng) & 7u;
    float u, v;
    if (pick == 0u) return lo;
    if (pick == 1u) return hi;
    u = (float)(tn_rng_next(rng) >> 8) * (1.0f / 16777216.0f);
    v = lo + (hi - lo) * u;
    if (v < lo) v = lo;
    if (v > hi) v = hi;
    return v;
}

uint8_t tn_rng_utf8(tn_rng *rng, char *out, uint32_t max)
{
    /* ASCII, 2-byte (é), 3-byte (€) and 4-byte (U+1F600) characters. */
    static const char *const pieces[] = {"a", "Z", "0", " ", "\xC3\xA9", "\xE2\x82\xAC",
                                         "\xF0\x9F\x98\x80"};
    static const uint8_t sizes[] = {1, 1, 1, 1, 2, 3, 4};
    uint32_t target = tn_rng_uint(rng, 0u, max), n = 0;
    while (n < target) {
        uint32_t k = tn_rng_next(rng) % 7u, j;
        if (n + sizes[k] > max) break;
        for (j = 0; j < sizes[k]; ++j) out[n + j] = pieces[k][j];
        n += sizes[k];
    }
    return (uint8_t)n;
}
