/* Random in-range message bodies for tests (tn_catalogue_random.c is generated). */
#ifndef TN_CATALOGUE_RANDOM_H
#define TN_CATALOGUE_RANDOM_H

#include "../core/generated/tn_catalogue.h"

/* xorshift32: deterministic for a seed. */
typedef struct {
    uint32_t s;
} tn_rng;

uint32_t tn_rng_next(tn_rng *rng);
uint32_t tn_rng_uint(tn_rng *rng, uint32_t lo, uint32_t hi);
float tn_rng_f32(tn_rng *rng, float lo, float hi);
/* Random valid UTF-8 of at most max bytes into out; returns its length. */
uint8_t tn_rng_utf8(tn_rng *rng, char *out, uint32_t max);

void tn_body_random(uint8_t type, tn_body *b, tn_rng *rng);

#endif /* TN_CATALOGUE_RANDOM_H */
