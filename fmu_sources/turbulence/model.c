/*
 * model.c -- Turbulence FMU: Dryden gusts in body axes (dryden.c) driven by the FMU's own generator
 * (fmu_rng.c) or by external noise inputs, plus the steady wind with an optional MIL-F-8785C
 * logarithmic shear. Method, frames and sources: docs/turbulence.md.
 *
 * Time grid: the noise is drawn and the filters advance on the fixed internal grid
 * t_k = start_time + k * sample_time, independent of the communication step; the outputs at a
 * communication point are those of the last grid point at or before it (so the same seed gives the
 * same samples at any communication step that is a multiple of sample_time).
 */
#include <string.h>

#include "config.h"

enum { TURB_SHEAR_NONE = 0, TURB_SHEAR_TERMINAL = 1, TURB_SHEAR_OTHER = 2 };

static int turb_parse_shear(const char *s, int32_t *out) {
    static const char *const names[] = {"none", "terminal", "other"};
    for (int i = 0; i < 3; i++) {
        if (strcmp(s, names[i]) == 0) {
            *out = i;
            return 0;
        }
    }
    return -1;
}

/* Every parameter check; also caches the parsed strings in the model state. */
static fmi2Status turb_check_parameters(FmuInstance *c) {
    DrydenLevel level;
    DrydenSpec spec;
    int32_t shear;
    if (dryden_parse_level(M(intensity), &level) != 0) {
        fmu_log_error(c, "intensity = '%s' is not valid: expected none, light, moderate or severe.", M(intensity));
        return fmi2Error;
    }
    if (dryden_parse_spec(M(spec), &spec) != 0) {
        fmu_log_error(c, "spec = '%s' is not valid: expected MIL-F-8785C or MIL-HDBK-1797.", M(spec));
        return fmi2Error;
    }
    if (turb_parse_shear(M(wind_shear), &shear) != 0) {
        fmu_log_error(c, "wind_shear = '%s' is not valid: expected none, terminal or other.", M(wind_shear));
        return fmi2Error;
    }
    const struct {
        const char *name;
        double value;
        int strict;
        const char *unit;
    } pos[] = {{"sigma_u", M(sigma_u), 0, "m/s"},      {"sigma_v", M(sigma_v), 0, "m/s"},
               {"sigma_w", M(sigma_w), 0, "m/s"},      {"length_u", M(length_u), 1, "m"},
               {"length_v", M(length_v), 1, "m"},      {"length_w", M(length_w), 1, "m"},
               {"wingspan", M(wingspan), 1, "m"},      {"sample_time", M(sample_time), 1, "s"},
               {"wind_speed", M(wind_speed), 0, "m/s"}};
    for (size_t i = 0; i < sizeof pos / sizeof pos[0]; i++) {
        const int bad = pos[i].strict ? !(pos[i].value > 0.0) : !(pos[i].value >= 0.0);
        if (bad) {
            fmu_log_error(c, "%s = %g %s is not valid: expected %s.", pos[i].name, pos[i].value, pos[i].unit,
                          pos[i].strict ? "a value > 0" : "a value >= 0");
            return fmi2Error;
        }
    }
    S(level) = (int32_t)level;
    S(spec) = (int32_t)spec;
    S(shear) = shear;
    return fmi2OK;
}

/* Intensity in use at altitude h (internal MIL-F-8785C lengths); also updates the eff_* locals. */
static void turb_intensity(FmuInstance *c, double h, DrydenIntensity *in) {
    if (M(explicit_intensity)) {
        in->sigma_u = M(sigma_u);
        in->sigma_v = M(sigma_v);
        in->sigma_w = M(sigma_w);
        in->L_u = M(length_u);
        in->L_v = M(length_v);
        in->L_w = M(length_w);
        dryden_lengths_from_spec((DrydenSpec)S(spec), in);
    } else {
        dryden_table_intensity((DrydenLevel)S(level), h, in);
    }
    DrydenIntensity shown = *in;
    dryden_lengths_to_spec((DrydenSpec)S(spec), &shown);
    M(eff_sigma_u) = shown.sigma_u;
    M(eff_sigma_v) = shown.sigma_v;
    M(eff_sigma_w) = shown.sigma_w;
    M(eff_length_u) = shown.L_u;
    M(eff_length_v) = shown.L_v;
    M(eff_length_w) = shown.L_w;
}

/* Steady wind in NED. With shear, the MIL-F-8785C logarithmic profile (MathWorks Wind Shear Model):
 * u(h) = W20 ln(h/z0) / ln(20 ft/z0), h clamped to 3..1000 ft, W20 = wind_speed. */
static void turb_wind(FmuInstance *c, double h) {
    double speed = M(wind_speed);
    if (S(shear) != TURB_SHEAR_NONE) {
        const double z0 = S(shear) == TURB_SHEAR_TERMINAL ? 0.15 : 2.0; /* ft */
        double h_ft = h / DRYDEN_FT;
        h_ft = h_ft < 3.0 ? 3.0 : (h_ft > 1000.0 ? 1000.0 : h_ft);
        speed *= log(h_ft / z0) / log(20.0 / z0);
    }
    /* wind_direction is where the wind comes from: the air moves the opposite way */
    M(wind_north) = -speed * cos(M(wind_direction));
    M(wind_east) = -speed * sin(M(wind_direction));
    M(wind_down) = M(wind_vertical);
}

static void turb_outputs(FmuInstance *c) {
    double g[6];
    dryden_outputs(&S(k), &S(x), g);
    M(gust_u) = g[0];
    M(gust_v) = g[1];
    M(gust_w) = g[2];
    M(gust_p) = g[3];
    M(gust_q) = g[4];
    M(gust_r) = g[5];
    turb_wind(c, M(altitude));
}

/* Airspeed for the filters: below DRYDEN_V_MIN (or negative) it is clamped, with one warning. */
static double turb_airspeed(FmuInstance *c) {
    const double V = M(airspeed);
    if (V >= DRYDEN_V_MIN) return V;
    if (!S(warned_slow)) {
        fmu_log_warning(c,
                        "airspeed = %g m/s at t = %g s is below %g m/s: the Dryden filters use %g m/s "
                        "(the frozen-field model needs forward speed).",
                        V, c->d.time, DRYDEN_V_MIN, DRYDEN_V_MIN);
        S(warned_slow) = 1;
    }
    return DRYDEN_V_MIN;
}

static fmi2Status turb_update_filters(FmuInstance *c, double V) {
    DrydenIntensity in;
    turb_intensity(c, M(altitude), &in);
    if (dryden_coeffs_current(&S(k), &in, V, M(wingspan), M(sample_time))) return fmi2OK;
    const int st = dryden_discretise(&in, V, M(wingspan), M(sample_time), &S(k));
    if (st != 0) {
        fmu_log_error(c,
                      "discretising the Dryden filters failed (%s) for airspeed = %g m/s, altitude = %g m, "
                      "wingspan = %g m, sample_time = %g s.",
                      st < 0 ? "invalid arguments" : fla_status_str(st), V, M(altitude), M(wingspan), M(sample_time));
        return fmi2Error;
    }
    return fmi2OK;
}

void model_reset(FmuInstance *c) { memset(&c->d.s, 0, sizeof c->d.s); }

fmi2Status model_init_outputs(FmuInstance *c) {
    DrydenIntensity in;
    if (turb_check_parameters(c) != fmi2OK) return fmi2Error;
    turb_intensity(c, M(altitude), &in);
    turb_outputs(c); /* the filters start at rest: zero gusts */
    return fmi2OK;
}

fmi2Status model_initialize(FmuInstance *c) {
    if (turb_check_parameters(c) != fmi2OK) return fmi2Error;
    if (!(M(airspeed) > 0.0)) {
        fmu_log_error(c,
                      "airspeed = %g m/s at initialization is not valid: expected > 0 (the Dryden "
                      "frozen-field model needs forward speed).",
                      M(airspeed));
        return fmi2Error;
    }
    for (unsigned i = 0; i < 4; i++) fmu_rng_seed(&S(rng[i]), (uint64_t)(uint32_t)M(seed), i);
    memset(&S(x), 0, sizeof S(x));
    S(n_samples) = 0;
    S(warned_slow) = 0;
    S(k).valid = 0;
    if (turb_update_filters(c, turb_airspeed(c)) != fmi2OK) return fmi2Error;
    turb_outputs(c);
    return fmi2OK;
}

double model_internal_step(const FmuInstance *c, const char **name) {
    *name = "sample_time";
    return M(sample_time);
}

fmi2Status model_do_step(FmuInstance *c, double t, double h) {
    const double Ts = M(sample_time);
    /* last grid index at or before t + h (tolerant to rounding of t + h); the layer bounds h to
     * FMU_MAX_STEPS_PER_CALL samples, so at most that many + 1 are drawn here */
    const int64_t target = (int64_t)floor((t + h - c->d.start_time) / Ts + 1e-6);
    if (target > S(n_samples)) {
        if (turb_update_filters(c, turb_airspeed(c)) != fmi2OK) return fmi2Error;
        const double ext[4] = {M(noise_u), M(noise_v), M(noise_w), M(noise_p)};
        while (S(n_samples) < target) {
            double eta[4];
            for (int i = 0; i < 4; i++) eta[i] = M(noise_input) ? ext[i] : fmu_rng_normal(&S(rng[i]));
            dryden_step(&S(k), &S(x), eta);
            S(n_samples)++;
        }
    }
    turb_outputs(c);
    return fmi2OK;
}

fmi2Status model_parameters_changed(FmuInstance *c) {
    DrydenIntensity in;
    if (turb_check_parameters(c) != fmi2OK) return fmi2Error;
    turb_intensity(c, M(altitude), &in);
    turb_wind(c, M(altitude));
    return fmi2OK;
}
