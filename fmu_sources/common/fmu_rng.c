/*
 * fmu_rng.c -- xoshiro256** with splitmix64 seeding and polar-method normals (see fmu_rng.h).
 */
#include <math.h>

#include "fmu_rng.h"

static uint64_t fmu_rng_rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

/* splitmix64 (Steele, Lea & Flood, OOPSLA 2014), the seeding generator the xoshiro authors advise */
static uint64_t fmu_rng_splitmix64(uint64_t *x) {
    uint64_t z = (*x += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

uint64_t fmu_rng_next(FmuRng *r) {
    uint64_t *s = r->s;
    const uint64_t result = fmu_rng_rotl(s[1] * 5, 7) * 9;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = fmu_rng_rotl(s[3], 45);
    return result;
}

/* Advance by 2^128 draws (the reference jump polynomial). */
static void fmu_rng_jump(FmuRng *r) {
    static const uint64_t jump[] = {UINT64_C(0x180ec6d33cfd0aba), UINT64_C(0xd5a61266f0c9392c),
                                    UINT64_C(0xa9582618e03fc9aa), UINT64_C(0x39abdc4529b1661c)};
    uint64_t s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    for (int i = 0; i < 4; i++) {
        for (int b = 0; b < 64; b++) {
            if (jump[i] & (UINT64_C(1) << b)) {
                s0 ^= r->s[0];
                s1 ^= r->s[1];
                s2 ^= r->s[2];
                s3 ^= r->s[3];
            }
            (void)fmu_rng_next(r);
        }
    }
    r->s[0] = s0;
    r->s[1] = s1;
    r->s[2] = s2;
    r->s[3] = s3;
}

void fmu_rng_seed(FmuRng *r, uint64_t seed, unsigned stream) {
    uint64_t x = seed;
    for (int i = 0; i < 4; i++) r->s[i] = fmu_rng_splitmix64(&x);
    if ((r->s[0] | r->s[1] | r->s[2] | r->s[3]) == 0) r->s[0] = 1; /* cannot happen; keeps the invariant */
    for (unsigned k = 0; k < stream; k++) fmu_rng_jump(r);
    r->spare = 0.0;
    r->has_spare = 0;
    r->reserved = 0;
}

double fmu_rng_uniform(FmuRng *r) { return (double)(fmu_rng_next(r) >> 11) * 0x1.0p-53; }

double fmu_rng_normal(FmuRng *r) {
    if (r->has_spare) {
        r->has_spare = 0;
        return r->spare;
    }
    double u, v, s;
    do {
        u = 2.0 * fmu_rng_uniform(r) - 1.0;
        v = 2.0 * fmu_rng_uniform(r) - 1.0;
        s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double m = sqrt(-2.0 * log(s) / s);
    r->spare = v * m;
    r->has_spare = 1;
    return u * m;
}
