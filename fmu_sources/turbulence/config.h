/* Turbulence FMU: model state (plain data, saved byte for byte in FMU states). */
#ifndef TURBULENCE_CONFIG_H
#define TURBULENCE_CONFIG_H

#include <stdint.h>
#include "dryden.h"
#include "fmu_rng.h"

struct ModelState {
    FmuRng rng[4]; /* one stream per noise channel: u, v, w, p */
    DrydenStates x; /* filter states */
    DrydenCoeffs k; /* discrete filters for the last (intensity, V, b, Ts) */
    int64_t n_samples; /* internal samples taken since the start time */
    int32_t level; /* DrydenLevel parsed from `intensity` */
    int32_t spec; /* DrydenSpec parsed from `spec` */
    int32_t shear; /* 0 none, 1 terminal (z0 = 0.15 ft), 2 other (z0 = 2 ft) */
    int32_t warned_slow; /* a low-airspeed warning was logged */
};

#define MODEL_VARIABLES "variables.h"
#include "fmu_model.h"

#endif
