/* Selftest model: first-order lag, RK4 sub-steps. Exercises every variable kind of the FMI layer. */
#include <string.h>
#include "config.h"

static void selftest_outputs(FmuInstance *c) {
    double w = 0.0;
    for (int i = 0; i < 4; i++) w += M(weights[i]);
    M(y) = S(x);
    M(y_out) = M(flag) ? -S(x) : S(x);
    M(y_sum) = S(x) * w;
}

void model_reset(FmuInstance *c) { S(x) = M(y0); }

static fmi2Status selftest_check(FmuInstance *c) {
    if (strcmp(M(label), "lag") != 0 && strcmp(M(label), "LAG") != 0) {
        fmu_log_error(c, "label = '%s' is not valid: expected 'lag' or 'LAG'.", M(label));
        return fmi2Error;
    }
    if (M(mode) == 3) {
        fmu_log_error(c, "mode = 3 makes initialization fail (by design, for tests).");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status model_init_outputs(FmuInstance *c) {
    if (selftest_check(c) != fmi2OK) return fmi2Error;
    S(x) = M(y0);
    selftest_outputs(c);
    return fmi2OK;
}

fmi2Status model_initialize(FmuInstance *c) {
    if (model_init_outputs(c) != fmi2OK) return fmi2Error;
    M(steps) = 0;
    return fmi2OK;
}

static double selftest_f(const FmuInstance *c, double x) { return (c->d.v.k * c->d.v.u - x) / c->d.v.tau; }

double model_internal_step(const FmuInstance *c, const char **name) {
    *name = "dt_internal";
    return M(dt_internal);
}

fmi2Status model_do_step(FmuInstance *c, double t, double h) {
    int n = (int)ceil(h / M(dt_internal) - 1e-9);
    double dt = h / (n < 1 ? 1 : n);
    (void)t;
    for (int i = 0; i < n; i++) {
        double x = S(x);
        double k1 = selftest_f(c, x), k2 = selftest_f(c, x + 0.5 * dt * k1);
        double k3 = selftest_f(c, x + 0.5 * dt * k2), k4 = selftest_f(c, x + dt * k3);
        S(x) = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4);
    }
    M(steps)++;
    selftest_outputs(c);
    return fmi2OK;
}

fmi2Status model_parameters_changed(FmuInstance *c) {
    fmu_log_info(c, "tunable parameters changed at t = %g (k = %g).", c->d.time, M(k));
    selftest_outputs(c);
    return fmi2OK;
}
