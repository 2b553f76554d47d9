#ifndef SELFTEST_CONFIG_H
#define SELFTEST_CONFIG_H
struct ModelState {
    double x; /* the lag state */
};
#define MODEL_VARIABLES "variables.h"
#include "fmu_model.h"
#endif
