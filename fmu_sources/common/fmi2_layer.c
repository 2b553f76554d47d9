/*
 * fmi2_layer.c -- the FMI 2.0 Co-Simulation API, implemented once for every fourd-cosim model.
 *
 * Follows the FMI 2.0.4 standard, section 4 (Co-Simulation) and its state machine (Fig. 9 there),
 * in the style of modelica/Reference-FMUs: one allowed-state mask per function, every rejected call
 * returns fmi2Error with a logged reason, and the instance keeps no global state.
 *
 * Two kinds of fmi2Error:
 *  - a call rejected before it did anything (illegal state, bad arguments, unknown value reference,
 *    NaN/Inf, out-of-range value, read-only variable): logged, and the instance is left as it was;
 *  - a failure while computing (initialisation, doStep): the instance goes to the Error state, in
 *    which only Get*, GetStatus, SetFMUstate, Reset and FreeInstance are accepted.
 *
 * Every call answers in bounded time: fmi2DoStep takes at most FMU_MAX_STEPS_PER_CALL of the model's
 * internal steps (fmu_model.h) and refuses a longer communication step before the model runs.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <ctype.h>

#include "config.h"

#ifndef MODEL_GUID
#error "MODEL_GUID must be defined (by the generated all.c)"
#endif
#ifndef MODEL_IDENTIFIER
#error "MODEL_IDENTIFIER must be defined (by the generated all.c)"
#endif

#define FMU_STR_(x) #x
#define FMU_STR(x) FMU_STR_(x)

/* ---- the variable table, expanded from variables.h ---------------------------------------------- */

#define FMU_CAUS_parameter FMU_C_PARAMETER
#define FMU_CAUS_input FMU_C_INPUT
#define FMU_CAUS_output FMU_C_OUTPUT
#define FMU_CAUS_local FMU_C_LOCAL
#define FMU_VARI_fixed FMU_V_FIXED
#define FMU_VARI_tunable FMU_V_TUNABLE
#define FMU_VARI_continuous FMU_V_CONTINUOUS
#define FMU_VARI_discrete FMU_V_DISCRETE

typedef struct {
    const char *name;
    int vr; /* first value reference */
    int n; /* number of scalars (arrays) */
    FmuType type;
    FmuCausality causality;
    FmuVariability variability;
    size_t offset; /* of the first element in FmuValues */
    double min, max;
    const char *unit;
} FmuVarInfo;

static const FmuVarInfo fmu_vars[] = {
#define FMU_REAL(name, caus, vari, start, mn, mx, unit, desc)                                                          \
    {#name, VR_##name, 1, FMU_T_REAL, FMU_CAUS_##caus, FMU_VARI_##vari, offsetof(FmuValues, name), (mn), (mx), unit},
#define FMU_INT(name, caus, vari, start, mn, mx, desc)                                                                 \
    {#name, VR_##name, 1, FMU_T_INT, FMU_CAUS_##caus, FMU_VARI_##vari, offsetof(FmuValues, name), (mn), (mx), ""},
#define FMU_BOOL(name, caus, vari, start, desc)                                                                        \
    {#name, VR_##name, 1, FMU_T_BOOL, FMU_CAUS_##caus, FMU_VARI_##vari, offsetof(FmuValues, name), 0, 1, ""},
#define FMU_STRING(name, caus, vari, start, desc)                                                                      \
    {#name, VR_##name, 1, FMU_T_STRING, FMU_CAUS_##caus, FMU_VARI_##vari, offsetof(FmuValues, name), 0, 0, ""},
#define FMU_REAL_ARRAY(name, n, caus, vari, start, mn, mx, unit, desc)                                                 \
    {#name, VR_##name, (n), FMU_T_REAL, FMU_CAUS_##caus, FMU_VARI_##vari, offsetof(FmuValues, name), (mn), (mx), unit},
#include MODEL_VARIABLES
#undef FMU_REAL
#undef FMU_INT
#undef FMU_BOOL
#undef FMU_STRING
#undef FMU_REAL_ARRAY
    {NULL, VR__end, 0, FMU_T_REAL, FMU_C_LOCAL, FMU_V_FIXED, 0, 0, 0, ""}};

#define FMU_NVARS ((int)(sizeof(fmu_vars) / sizeof(fmu_vars[0])) - 1)

static void fmu_copy_string(char *dst, const char *src) {
    size_t n = strlen(src);
    if (n >= FMU_STRING_MAX) n = FMU_STRING_MAX - 1;
    memcpy(dst, src, n);
    dst[n] = '\0';
}

static void fmu_apply_start_values(FmuValues *v) {
    memset(v, 0, sizeof(*v));
#define FMU_REAL(name, caus, vari, start, ...) v->name = (start);
#define FMU_INT(name, caus, vari, start, ...) v->name = (start);
#define FMU_BOOL(name, caus, vari, start, ...) v->name = (start) ? 1 : 0;
#define FMU_STRING(name, caus, vari, start, ...) fmu_copy_string(v->name, start);
#define FMU_REAL_ARRAY(name, n, caus, vari, start, ...)                                                                \
    for (int i_ = 0; i_ < (n); i_++) v->name[i_] = (start);
#include MODEL_VARIABLES
#undef FMU_REAL
#undef FMU_INT
#undef FMU_BOOL
#undef FMU_STRING
#undef FMU_REAL_ARRAY
}

#if defined(__GNUC__)
/* Entry of every value reference, filled when the library is loaded (before any call, so read-only
 * afterwards): fmu_lookup in O(1). Every get and set looks up each value reference, and a binary search
 * there cost as much as the models' doStep (docs/performance.md). Other compilers: the search below. */
static short fmu_vr_entry[VR__end];
static int fmu_vr_indexed;

__attribute__((constructor)) static void fmu_index_value_references(void) {
    for (int i = 0; i < FMU_NVARS; i++)
        for (int j = 0; j < fmu_vars[i].n; j++) fmu_vr_entry[fmu_vars[i].vr + j] = (short)i;
    fmu_vr_indexed = 1;
}
#endif

/* Binary search: entries are in value-reference order because the enum follows declaration order. */
static const FmuVarInfo *fmu_lookup(fmi2ValueReference vr, int *index) {
    int lo = 0, hi = FMU_NVARS - 1;
    *index = 0;
#if defined(__GNUC__)
    if (fmu_vr_indexed && vr < (fmi2ValueReference)VR__end && fmu_vars[fmu_vr_entry[vr]].vr <= (int)vr) {
        const FmuVarInfo *e = &fmu_vars[fmu_vr_entry[vr]];
        if ((int)vr < e->vr + e->n) {
            *index = (int)vr - e->vr;
            return e;
        }
    }
#endif
    while (lo <= hi) {
        int mid = (lo + hi) / 2;
        const FmuVarInfo *e = &fmu_vars[mid];
        if ((int)vr < e->vr)
            hi = mid - 1;
        else if ((int)vr >= e->vr + e->n)
            lo = mid + 1;
        else {
            *index = (int)vr - e->vr;
            return e;
        }
    }
    return NULL;
}

static const char *fmu_type_name(FmuType t) {
    switch (t) {
        case FMU_T_REAL: return "Real";
        case FMU_T_INT: return "Integer";
        case FMU_T_BOOL: return "Boolean";
        default: return "String";
    }
}

/* ---- logging --------------------------------------------------------------------------------------- */

enum { FMU_LOG_EVENTS = 1, FMU_LOG_WARNING = 2, FMU_LOG_ERROR = 4 };
static const char *const fmu_log_category_names[] = {"logEvents", "logStatusWarning", "logStatusError"};

static void fmu_vlog(FmuInstance *c, fmi2Status status, int category, const char *fmt, va_list ap) {
    char raw[1024], escaped[2048];
    const char *cat_name;
    size_t j = 0;
    if (!c || !c->cb.logger) return;
    if (category != FMU_LOG_ERROR && !(c->logging_on && (c->log_categories & category))) return;
    vsnprintf(raw, sizeof raw, fmt, ap);
    /* The logger's message is a printf format: escape '%' so that no host expands it. */
    for (size_t i = 0; raw[i] && j + 2 < sizeof escaped; i++) {
        if (raw[i] == '%') escaped[j++] = '%';
        escaped[j++] = raw[i];
    }
    escaped[j] = '\0';
    cat_name = category == FMU_LOG_ERROR ? fmu_log_category_names[2]
        : category == FMU_LOG_WARNING    ? fmu_log_category_names[1]
                                         : fmu_log_category_names[0];
    c->cb.logger(c->cb.componentEnvironment, c->instance_name, status, cat_name, escaped);
}

void fmu_log_error(FmuInstance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fmu_vlog(c, fmi2Error, FMU_LOG_ERROR, fmt, ap);
    va_end(ap);
}

void fmu_log_warning(FmuInstance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fmu_vlog(c, fmi2Warning, FMU_LOG_WARNING, fmt, ap);
    va_end(ap);
}

void fmu_log_info(FmuInstance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fmu_vlog(c, fmi2OK, FMU_LOG_EVENTS, fmt, ap);
    va_end(ap);
}

/* ---- state checks ---------------------------------------------------------------------------------- */

#define ALL_LIVE                                                                                                       \
    (FMU_S_INSTANTIATED | FMU_S_INIT | FMU_S_STEP_COMPLETE | FMU_S_STEP_FAILED | FMU_S_TERMINATED | FMU_S_ERROR)
#define MASK_GET (FMU_S_INIT | FMU_S_STEP_COMPLETE | FMU_S_STEP_FAILED | FMU_S_TERMINATED | FMU_S_ERROR)
#define MASK_SET (FMU_S_INSTANTIATED | FMU_S_INIT | FMU_S_STEP_COMPLETE)
#define MASK_STATE_GET (FMU_S_INSTANTIATED | FMU_S_INIT | FMU_S_STEP_COMPLETE | FMU_S_STEP_FAILED | FMU_S_TERMINATED)
#define MASK_STATE_SET (ALL_LIVE)

static const char *fmu_state_name(int s) {
    switch (s) {
        case FMU_S_INSTANTIATED: return "Instantiated";
        case FMU_S_INIT: return "InitializationMode";
        case FMU_S_STEP_COMPLETE: return "StepComplete";
        case FMU_S_STEP_FAILED: return "StepFailed";
        case FMU_S_TERMINATED: return "Terminated";
        case FMU_S_ERROR: return "Error";
        default: return "unknown";
    }
}

static int fmu_allowed(FmuInstance *c, const char *fname, int mask) {
    if (!c) return 0;
    if (!(c->d.fmi_state & mask)) {
        fmu_log_error(c, "%s: illegal call sequence: not allowed in state %s.", fname, fmu_state_name(c->d.fmi_state));
        return 0;
    }
    return 1;
}

#define BEGIN(fname, mask)                                                                                             \
    FmuInstance *c = (FmuInstance *)comp;                                                                              \
    if (!fmu_allowed(c, fname, mask)) return fmi2Error;

/* ---- resource location ----------------------------------------------------------------------------- */

static int fmu_hex(int ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* file:///a%20b, file:/a%20b, file://localhost/a%20b -> /a b; returns 0 when not a file URI. */
static int fmu_decode_file_uri(const char *uri, char *out, size_t n) {
    const char *p;
    size_t j = 0;
    if (!uri || strncmp(uri, "file:", 5) != 0) return 0;
    p = uri + 5;
    if (strncmp(p, "//localhost/", 12) == 0)
        p += 11;
    else if (strncmp(p, "///", 3) == 0)
        p += 2;
    else if (strncmp(p, "//", 2) == 0)
        return 0; /* remote host: not a local path */
    for (; *p && j + 1 < n; p++) {
        if (*p == '%' && fmu_hex(p[1]) >= 0 && fmu_hex(p[2]) >= 0) {
            out[j++] = (char)(fmu_hex(p[1]) * 16 + fmu_hex(p[2]));
            p += 2;
        } else {
            out[j++] = *p;
        }
    }
    while (j > 1 && out[j - 1] == '/') j--; /* tolerate a trailing slash */
    out[j] = '\0';
    return 1;
}

/* ---- common functions ------------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", ALL_LIVE)
    if (nCategories > 0 && !categories) {
        fmu_log_error(c, "fmi2SetDebugLogging: categories is NULL but nCategories = %zu.", nCategories);
        return fmi2Error;
    }
    int mask = 0;
    for (size_t i = 0; i < nCategories; i++) {
        int found = 0;
        for (int k = 0; k < 3; k++) {
            if (categories[i] && strcmp(categories[i], fmu_log_category_names[k]) == 0) {
                mask |= 1 << k;
                found = 1;
            }
        }
        if (!found) {
            fmu_log_error(c,
                          "fmi2SetDebugLogging: unknown log category '%s' (expected logEvents, "
                          "logStatusWarning or logStatusError).",
                          categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
    }
    c->logging_on = loggingOn ? 1 : 0;
    c->log_categories = nCategories == 0 ? (FMU_LOG_EVENTS | FMU_LOG_WARNING | FMU_LOG_ERROR) : mask;
    return fmi2OK;
}

static void fmu_reset_data(FmuInstance *c) {
    memset(&c->d, 0, sizeof c->d);
    fmu_apply_start_values(&c->d.v);
    c->d.fmi_state = FMU_S_INSTANTIATED;
    c->outputs_valid = 0;
    model_reset(c);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    FmuInstance *c;
    (void)visible;
    if (!functions || !functions->logger) return NULL; /* nobody to tell */
    if (!instanceName || !instanceName[0]) {
        functions->logger(functions->componentEnvironment, "?", fmi2Error, "logStatusError",
                          "fmi2Instantiate: missing instance name.");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: " FMU_STR(
                              MODEL_IDENTIFIER) " supports Co-Simulation only (fmuType must be fmi2CoSimulation).");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: wrong GUID (this binary is " MODEL_GUID ").");
        return NULL;
    }
    c = (FmuInstance *)calloc(1, sizeof(FmuInstance));
    if (!c) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: out of memory.");
        return NULL;
    }
    c->cb = *functions;
    strncpy(c->instance_name, instanceName, sizeof c->instance_name - 1); /* calloc'd: terminated */
    c->logging_on = loggingOn ? 1 : 0;
    c->log_categories = FMU_LOG_EVENTS | FMU_LOG_WARNING | FMU_LOG_ERROR;
    if (fmuResourceLocation && fmuResourceLocation[0]) {
        if (!fmu_decode_file_uri(fmuResourceLocation, c->resource_dir, sizeof c->resource_dir)) {
            fmu_log_warning(c, "fmi2Instantiate: resource location '%s' is not a local file URI; ignored.",
                            fmuResourceLocation);
            c->resource_dir[0] = '\0';
        }
    }
    fmu_reset_data(c);
    fmu_log_info(c, "fmi2Instantiate: %s, resources at '%s'.", FMU_STR(MODEL_IDENTIFIER), c->resource_dir);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    FmuInstance *c = (FmuInstance *)comp;
    if (!c) return;
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment", FMU_S_INSTANTIATED)
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime)) {
        fmu_log_error(c, "fmi2SetupExperiment: startTime = %g is not finite.", startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && (!isfinite(stopTime) || stopTime < startTime)) {
        fmu_log_error(c, "fmi2SetupExperiment: stopTime = %g must be finite and >= startTime = %g.", stopTime,
                      startTime);
        return fmi2Error;
    }
    c->d.start_time = startTime;
    c->d.base_time = startTime;
    c->d.time = startTime;
    c->d.stop_time_defined = stopTimeDefined ? 1 : 0;
    c->d.stop_time = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    BEGIN("fmi2EnterInitializationMode", FMU_S_INSTANTIATED)
    c->d.fmi_state = FMU_S_INIT;
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    BEGIN("fmi2ExitInitializationMode", FMU_S_INIT)
    fmi2Status s = model_initialize(c);
    if (s > fmi2Warning) {
        c->d.fmi_state = FMU_S_ERROR;
        return fmi2Error;
    }
    c->outputs_valid = 1;
    c->d.params_dirty = 0;
    c->d.fmi_state = FMU_S_STEP_COMPLETE;
    return s;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    BEGIN("fmi2Terminate", FMU_S_STEP_COMPLETE | FMU_S_STEP_FAILED)
    c->d.fmi_state = FMU_S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    BEGIN("fmi2Reset", ALL_LIVE)
    fmu_reset_data(c);
    return fmi2OK;
}

/* ---- get / set ------------------------------------------------------------------------------------- */

/* Make outputs current before a get in initialization mode (the plant trims here). */
static fmi2Status fmu_ensure_outputs(FmuInstance *c, const char *fname) {
    if (c->d.fmi_state != FMU_S_INIT || c->outputs_valid) return fmi2OK;
    fmi2Status s = model_init_outputs(c);
    if (s > fmi2Warning) {
        fmu_log_error(c,
                      "%s: the outputs cannot be computed from the current parameters and inputs "
                      "(see the previous message).",
                      fname);
        c->d.fmi_state = FMU_S_ERROR;
        return fmi2Error;
    }
    c->outputs_valid = 1;
    return s;
}

static fmi2Status fmu_check_vrs(FmuInstance *c, const char *fname, const fmi2ValueReference vr[], size_t nvr,
                                const void *values) {
    if (nvr > 0 && (!vr || !values)) {
        fmu_log_error(c, "%s: NULL value-reference or value array with nvr = %zu.", fname, nvr);
        return fmi2Error;
    }
    return fmi2OK;
}

static const FmuVarInfo *fmu_find(FmuInstance *c, const char *fname, fmi2ValueReference vr, FmuType type, int *index) {
    const FmuVarInfo *e = fmu_lookup(vr, index);
    if (!e) {
        fmu_log_error(c, "%s: unknown value reference %u.", fname, (unsigned)vr);
        return NULL;
    }
    if (e->type != type) {
        fmu_log_error(c, "%s: value reference %u is %s '%s', not %s.", fname, (unsigned)vr, fmu_type_name(e->type),
                      e->name, fmu_type_name(type));
        return NULL;
    }
    return e;
}

/* May this variable be written now? (FMI 2.0 section 4.2.4 and Table of allowed calls.) */
static int fmu_may_set(FmuInstance *c, const char *fname, const FmuVarInfo *e, int index) {
    const char *why = NULL;
    if (e->causality == FMU_C_OUTPUT || e->causality == FMU_C_LOCAL) {
        why = "it is an output/local (read-only)";
    } else if (c->d.fmi_state == FMU_S_STEP_COMPLETE && e->causality == FMU_C_PARAMETER &&
               e->variability != FMU_V_TUNABLE) {
        why = "it is a fixed parameter and the FMU is initialized (only inputs and tunable parameters "
              "may be set in StepComplete)";
    }
    if (why) {
        if (e->n > 1)
            fmu_log_error(c, "%s: cannot set '%s[%d]': %s.", fname, e->name, index + 1, why);
        else
            fmu_log_error(c, "%s: cannot set '%s': %s.", fname, e->name, why);
        return 0;
    }
    return 1;
}

static void fmu_mark_set(FmuInstance *c, const FmuVarInfo *e) {
    c->outputs_valid = 0;
    if (c->d.fmi_state == FMU_S_STEP_COMPLETE && e->causality == FMU_C_PARAMETER) c->d.params_dirty = 1;
}

#define VALUE_PTR(T, e, idx) ((T *)((char *)&c->d.v + (e)->offset) + (idx))

/* One body for the four getters: check every value reference first (a rejected call writes
 * nothing), make the outputs current, then copy by type. */
static fmi2Status fmu_get(fmi2Component comp, const char *fname, FmuType type, const fmi2ValueReference vr[],
                          size_t nvr, void *value) {
    BEGIN(fname, MASK_GET)
    if (fmu_check_vrs(c, fname, vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        int idx;
        if (!fmu_find(c, fname, vr[i], type, &idx)) return fmi2Error;
    }
    if (fmu_ensure_outputs(c, fname) > fmi2Warning) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        int idx = 0;
        const FmuVarInfo *e = fmu_lookup(vr[i], &idx);
        switch (type) {
            case FMU_T_REAL: ((fmi2Real *)value)[i] = *VALUE_PTR(double, e, idx); break;
            case FMU_T_INT: ((fmi2Integer *)value)[i] = *VALUE_PTR(int32_t, e, idx); break;
            case FMU_T_BOOL: ((fmi2Boolean *)value)[i] = *VALUE_PTR(int32_t, e, idx) ? fmi2True : fmi2False; break;
            case FMU_T_STRING: /* valid until the next set on this instance */
                ((fmi2String *)value)[i] = (const char *)&c->d.v + e->offset;
                break;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return fmu_get(comp, "fmi2GetReal", FMU_T_REAL, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return fmu_get(comp, "fmi2GetInteger", FMU_T_INT, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return fmu_get(comp, "fmi2GetBoolean", FMU_T_BOOL, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    return fmu_get(comp, "fmi2GetString", FMU_T_STRING, vr, nvr, (void *)value);
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN("fmi2SetReal", MASK_SET)
    if (fmu_check_vrs(c, "fmi2SetReal", vr, nvr, value)) return fmi2Error;
    /* Check everything first so that a rejected call changes nothing. */
    for (size_t i = 0; i < nvr; i++) {
        int idx;
        const FmuVarInfo *e = fmu_find(c, "fmi2SetReal", vr[i], FMU_T_REAL, &idx);
        if (!e || !fmu_may_set(c, "fmi2SetReal", e, idx)) return fmi2Error;
        if (!isfinite(value[i])) {
            if (e->n > 1)
                fmu_log_error(c, "fmi2SetReal: %s[%d] = %g is not a finite number.", e->name, idx + 1, value[i]);
            else
                fmu_log_error(c, "fmi2SetReal: %s = %g is not a finite number.", e->name, value[i]);
            return fmi2Error;
        }
        if (value[i] < e->min || value[i] > e->max) {
            if (e->n > 1)
                fmu_log_error(c, "fmi2SetReal: %s[%d] = %.17g is out of range: expected %g <= value <= %g (%s).",
                              e->name, idx + 1, value[i], e->min, e->max, e->unit[0] ? e->unit : "1");
            else
                fmu_log_error(c, "fmi2SetReal: %s = %.17g is out of range: expected %g <= value <= %g (%s).", e->name,
                              value[i], e->min, e->max, e->unit[0] ? e->unit : "1");
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) {
        int idx;
        const FmuVarInfo *e = fmu_lookup(vr[i], &idx);
        *VALUE_PTR(double, e, idx) = value[i];
        fmu_mark_set(c, e);
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", MASK_SET)
    if (fmu_check_vrs(c, "fmi2SetInteger", vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        int idx;
        const FmuVarInfo *e = fmu_find(c, "fmi2SetInteger", vr[i], FMU_T_INT, &idx);
        if (!e || !fmu_may_set(c, "fmi2SetInteger", e, idx)) return fmi2Error;
        if ((double)value[i] < e->min || (double)value[i] > e->max) {
            fmu_log_error(c, "fmi2SetInteger: %s = %d is out of range: expected %g <= value <= %g.", e->name,
                          (int)value[i], e->min, e->max);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) {
        int idx;
        const FmuVarInfo *e = fmu_lookup(vr[i], &idx);
        *VALUE_PTR(int32_t, e, idx) = value[i];
        fmu_mark_set(c, e);
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", MASK_SET)
    if (fmu_check_vrs(c, "fmi2SetBoolean", vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        int idx;
        const FmuVarInfo *e = fmu_find(c, "fmi2SetBoolean", vr[i], FMU_T_BOOL, &idx);
        if (!e || !fmu_may_set(c, "fmi2SetBoolean", e, idx)) return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        int idx;
        const FmuVarInfo *e = fmu_lookup(vr[i], &idx);
        *VALUE_PTR(int32_t, e, idx) = value[i] ? 1 : 0;
        fmu_mark_set(c, e);
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    BEGIN("fmi2SetString", MASK_SET)
    if (fmu_check_vrs(c, "fmi2SetString", vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        int idx;
        const FmuVarInfo *e = fmu_find(c, "fmi2SetString", vr[i], FMU_T_STRING, &idx);
        if (!e || !fmu_may_set(c, "fmi2SetString", e, idx)) return fmi2Error;
        if (!value[i]) {
            fmu_log_error(c, "fmi2SetString: %s: NULL string.", e->name);
            return fmi2Error;
        }
        if (strlen(value[i]) >= FMU_STRING_MAX) {
            fmu_log_error(c, "fmi2SetString: %s: string of %zu characters is too long (at most %d).", e->name,
                          strlen(value[i]), FMU_STRING_MAX - 1);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) {
        int idx;
        const FmuVarInfo *e = fmu_lookup(vr[i], &idx);
        fmu_copy_string((char *)&c->d.v + e->offset, value[i]);
        fmu_mark_set(c, e);
    }
    return fmi2OK;
}

/* ---- FMU state ------------------------------------------------------------------------------------- */

#define FMU_BLOB_MAGIC 0x53434446u /* "FDCS" */
#define FMU_BLOB_VERSION 1u

typedef struct {
    uint32_t magic;
    uint32_t version;
    uint32_t data_size;
    uint32_t reserved;
    char guid[64];
    FmuData d;
} FmuBlob;

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    BEGIN("fmi2GetFMUstate", MASK_STATE_GET)
    if (!state) {
        fmu_log_error(c, "fmi2GetFMUstate: FMUstate pointer is NULL.");
        return fmi2Error;
    }
    FmuBlob *b = (FmuBlob *)*state;
    if (!b) {
        b = (FmuBlob *)calloc(1, sizeof(FmuBlob));
        if (!b) {
            fmu_log_error(c, "fmi2GetFMUstate: out of memory.");
            return fmi2Error;
        }
    } else if (b->magic != FMU_BLOB_MAGIC) {
        fmu_log_error(c, "fmi2GetFMUstate: *FMUstate is not NULL and not a state of this FMU.");
        return fmi2Error;
    }
    b->magic = FMU_BLOB_MAGIC;
    b->version = FMU_BLOB_VERSION;
    b->data_size = (uint32_t)sizeof(FmuData);
    fmu_copy_string(b->guid, MODEL_GUID);
    b->d = c->d;
    *state = (fmi2FMUstate)b;
    return fmi2OK;
}

static int fmu_blob_ok(FmuInstance *c, const char *fname, const FmuBlob *b) {
    if (!b || b->magic != FMU_BLOB_MAGIC) {
        fmu_log_error(c, "%s: not a state of a fourd-cosim FMU.", fname);
        return 0;
    }
    if (b->version != FMU_BLOB_VERSION || b->data_size != sizeof(FmuData) || strcmp(b->guid, MODEL_GUID) != 0) {
        fmu_log_error(c,
                      "%s: state was saved by another build (version %u, size %u, GUID %.40s); this FMU is "
                      "version %u, size %u, GUID %s.",
                      fname, b->version, b->data_size, b->guid, FMU_BLOB_VERSION, (unsigned)sizeof(FmuData),
                      MODEL_GUID);
        return 0;
    }
    if (b->d.fmi_state == FMU_S_ERROR || !(b->d.fmi_state & ALL_LIVE)) {
        fmu_log_error(c, "%s: the saved state is not restorable (state %d).", fname, b->d.fmi_state);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    BEGIN("fmi2SetFMUstate", MASK_STATE_SET)
    const FmuBlob *b = (const FmuBlob *)state;
    if (!fmu_blob_ok(c, "fmi2SetFMUstate", b)) return fmi2Error;
    c->d = b->d;
    c->outputs_valid = c->d.fmi_state != FMU_S_INIT;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    BEGIN("fmi2FreeFMUstate", ALL_LIVE)
    if (!state) {
        fmu_log_error(c, "fmi2FreeFMUstate: FMUstate pointer is NULL.");
        return fmi2Error;
    }
    if (*state) {
        FmuBlob *b = (FmuBlob *)*state;
        if (b->magic != FMU_BLOB_MAGIC) {
            fmu_log_error(c, "fmi2FreeFMUstate: not a state of this FMU.");
            return fmi2Error;
        }
        b->magic = 0;
        free(b);
    }
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", ALL_LIVE)
    if (!size || !state || ((FmuBlob *)state)->magic != FMU_BLOB_MAGIC) {
        fmu_log_error(c, "fmi2SerializedFMUstateSize: invalid state or size pointer.");
        return fmi2Error;
    }
    *size = sizeof(FmuBlob);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte serialized[], size_t size) {
    BEGIN("fmi2SerializeFMUstate", ALL_LIVE)
    if (!state || !serialized || ((FmuBlob *)state)->magic != FMU_BLOB_MAGIC) {
        fmu_log_error(c, "fmi2SerializeFMUstate: invalid state or buffer.");
        return fmi2Error;
    }
    if (size < sizeof(FmuBlob)) {
        fmu_log_error(c, "fmi2SerializeFMUstate: buffer of %zu bytes is too small (need %zu).", size, sizeof(FmuBlob));
        return fmi2Error;
    }
    memcpy(serialized, state, sizeof(FmuBlob));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serialized[], size_t size, fmi2FMUstate *state) {
    BEGIN("fmi2DeSerializeFMUstate", ALL_LIVE)
    FmuBlob tmp;
    if (!serialized || !state) {
        fmu_log_error(c, "fmi2DeSerializeFMUstate: NULL buffer or state pointer.");
        return fmi2Error;
    }
    if (size != sizeof(FmuBlob)) {
        fmu_log_error(c, "fmi2DeSerializeFMUstate: %zu bytes given, a state of this FMU has %zu.", size,
                      sizeof(FmuBlob));
        return fmi2Error;
    }
    memcpy(&tmp, serialized, sizeof tmp);
    tmp.guid[sizeof tmp.guid - 1] = '\0';
    if (!fmu_blob_ok(c, "fmi2DeSerializeFMUstate", &tmp)) return fmi2Error;
    FmuBlob *b = (FmuBlob *)*state;
    if (b && b->magic != FMU_BLOB_MAGIC) {
        fmu_log_error(c, "fmi2DeSerializeFMUstate: *FMUstate is not NULL and not a state of this FMU.");
        return fmi2Error;
    }
    if (!b) {
        b = (FmuBlob *)malloc(sizeof(FmuBlob));
        if (!b) {
            fmu_log_error(c, "fmi2DeSerializeFMUstate: out of memory.");
            return fmi2Error;
        }
    }
    *b = tmp;
    *state = (fmi2FMUstate)b;
    return fmi2OK;
}

/* ---- not provided (capability flags are false); exported so every importer can bind them ----------- */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    BEGIN("fmi2GetDirectionalDerivative", ALL_LIVE)
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    fmu_log_error(c, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false).");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN("fmi2SetRealInputDerivatives", ALL_LIVE)
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    fmu_log_error(c, "fmi2SetRealInputDerivatives: not provided (canInterpolateInputs=false).");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    BEGIN("fmi2GetRealOutputDerivatives", ALL_LIVE)
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    fmu_log_error(c, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0).");
    return fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    BEGIN("fmi2CancelStep", ALL_LIVE)
    fmu_log_error(c, "fmi2CancelStep: doStep never runs asynchronously in this FMU.");
    return fmi2Error;
}

/* ---- doStep ---------------------------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN("fmi2DoStep", FMU_S_STEP_COMPLETE)
    (void)noSetFMUStatePriorToCurrentPoint;
    const double tol = 1e-9 * fmax(1.0, fabs(c->d.time));
    if (!isfinite(t) || !isfinite(h) || h <= 0.0) {
        fmu_log_error(c,
                      "fmi2DoStep: expected finite currentCommunicationPoint and communicationStepSize > 0, "
                      "got t = %g, h = %g.",
                      t, h);
        return fmi2Error;
    }
    if (fabs(t - c->d.time) > tol) {
        fmu_log_error(c, "fmi2DoStep: expected currentCommunicationPoint = %.17g (the FMU's time), got %.17g.",
                      c->d.time, t);
        return fmi2Error;
    }
    const char *step_name = "";
    const double dt = model_internal_step(c, &step_name);
    if (!(h <= (double)FMU_MAX_STEPS_PER_CALL * dt * (1.0 + 1e-9))) {
        fmu_log_error(c,
                      "fmi2DoStep: communicationStepSize h = %g s is %.3g internal steps of %s = %g s: "
                      "expected at most %d internal steps per call (h <= %g s); split the step.",
                      h, h / dt, step_name, dt, FMU_MAX_STEPS_PER_CALL, (double)FMU_MAX_STEPS_PER_CALL * dt);
        return fmi2Error;
    }
    if (c->d.stop_time_defined && c->d.time + h > c->d.stop_time + 1e-9 * fmax(1.0, fabs(c->d.stop_time))) {
        fmu_log_error(c, "fmi2DoStep: step to %.17g goes past stopTime = %.17g.", c->d.time + h, c->d.stop_time);
        return fmi2Error;
    }
    if (c->d.params_dirty) {
        c->d.params_dirty = 0;
        if (model_parameters_changed(c) > fmi2Warning) {
            c->d.fmi_state = FMU_S_ERROR;
            return fmi2Error;
        }
    }
    fmi2Status s = model_do_step(c, c->d.time, h);
    if (s > fmi2Warning) {
        c->d.fmi_state = FMU_S_ERROR;
        return fmi2Error;
    }
    /* time = base + n*h: no rounding error accumulates over a run with a constant step. */
    if (h == c->d.last_h) {
        c->d.n_steps++;
    } else {
        c->d.base_time = c->d.time;
        c->d.last_h = h;
        c->d.n_steps = 1;
    }
    c->d.time = c->d.base_time + (double)c->d.n_steps * h;
    c->outputs_valid = 1;
    return s;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN("fmi2GetStatus", MASK_GET)
    (void)s;
    (void)value;
    fmu_log_error(c, "fmi2GetStatus: no asynchronous step is ever pending in this FMU.");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN("fmi2GetRealStatus", MASK_GET)
    if (s != fmi2LastSuccessfulTime || !value) {
        fmu_log_error(c, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available.");
        return fmi2Discard;
    }
    *value = c->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN("fmi2GetIntegerStatus", MASK_GET)
    (void)s;
    (void)value;
    fmu_log_error(c, "fmi2GetIntegerStatus: no integer status is defined.");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN("fmi2GetBooleanStatus", MASK_GET)
    if (s != fmi2Terminated || !value) {
        fmu_log_error(c, "fmi2GetBooleanStatus: only fmi2Terminated is available.");
        return fmi2Discard;
    }
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    BEGIN("fmi2GetStringStatus", MASK_GET)
    (void)s;
    (void)value;
    fmu_log_error(c, "fmi2GetStringStatus: no string status is defined.");
    return fmi2Discard;
}

/* ---- Model Exchange functions: this is a Co-Simulation FMU ---------------------------------------- */

#define ME_ONLY(fname)                                                                                                 \
    FmuInstance *c = (FmuInstance *)comp;                                                                              \
    if (c) fmu_log_error(c, fname ": this is a Co-Simulation FMU (no Model Exchange).");                               \
    return fmi2Error;

fmi2Status fmi2EnterEventMode(fmi2Component comp){ME_ONLY("fmi2EnterEventMode")} fmi2Status
    fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    (void)info;
    ME_ONLY("fmi2NewDiscreteStates")
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp){ME_ONLY("fmi2EnterContinuousTimeMode")} fmi2Status
    fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSet, fmi2Boolean *enterEventMode,
                                fmi2Boolean *terminate) {
    (void)noSet;
    (void)enterEventMode;
    (void)terminate;
    ME_ONLY("fmi2CompletedIntegratorStep")
}
fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    (void)time;
    ME_ONLY("fmi2SetTime")
}
fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    (void)x;
    (void)nx;
    ME_ONLY("fmi2SetContinuousStates")
}
fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx) {
    (void)derivatives;
    (void)nx;
    ME_ONLY("fmi2GetDerivatives")
}
fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    (void)ni;
    ME_ONLY("fmi2GetEventIndicators")
}
fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    (void)x;
    (void)nx;
    ME_ONLY("fmi2GetContinuousStates")
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    (void)x_nominal;
    (void)nx;
    ME_ONLY("fmi2GetNominalsOfContinuousStates")
}
