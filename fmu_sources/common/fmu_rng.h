/*
 * fmu_rng.h -- the FMUs' random numbers (turbulence noise, aircraft sensor noise): xoshiro256** 1.0 (Blackman & Vigna,
 * "Scrambled linear pseudorandom number generators", ACM TOMS 47(4), 2021; reference code at
 * prng.di.unimi.it), seeded through splitmix64, and standard-normal deviates by Marsaglia's polar
 * method (Marsaglia & Bray, SIAM Review 6(3), 1964).
 *
 * The generator is plain data (no pointers, no globals), so it lives in the FMU's ModelState and is
 * part of every saved FMU state. Streams (e.g. the turbulence's four noise channels) are 2^128 draws apart
 * (xoshiro256 jump), so they never overlap. The integer sequence is bit-identical on every platform;
 * the normal deviates use log() and sqrt(), so they are bit-identical for a given libm (the same
 * binary on the same system), which is what FMU-state replay and seed reproducibility rely on.
 */
#ifndef FMU_RNG_H
#define FMU_RNG_H

#include <stdint.h>

typedef struct {
    uint64_t s[4]; /* xoshiro256** state (never all zero) */
    double spare; /* second deviate of the last polar pair */
    int32_t has_spare; /* 1 when spare is valid */
    int32_t reserved;
} FmuRng;

/* Seed: state = four splitmix64 outputs from `seed`, then `stream` jumps of 2^128 draws. */
void fmu_rng_seed(FmuRng *r, uint64_t seed, unsigned stream);

/* Next 64-bit output of xoshiro256**. */
uint64_t fmu_rng_next(FmuRng *r);

/* Uniform double in [0, 1) with 53 random bits. */
double fmu_rng_uniform(FmuRng *r);

/* Standard normal deviate N(0, 1). */
double fmu_rng_normal(FmuRng *r);

#endif
