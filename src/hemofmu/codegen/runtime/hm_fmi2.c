/* hemofmu runtime: the FMI 2.0 interface, part 1 - instance life cycle, values,
 * directional derivatives (hm_fmi2_state.c: FMU state get/set/serialize; hm_fmi2_modes.c:
 * co-simulation and model exchange).
 *
 * Value references are laid out in contiguous blocks (see hm_model.h): parameters,
 * solver settings, inputs, outputs, states, state derivatives, solver statistics. Every
 * fmi2 function of the standard is exported; call-order checks follow the FMI 2.0 state
 * machine.
 *
 * Long because: the life cycle and the typed get/set calls share their checks (allowed,
 * settable, check_value, the constraint test before anything changes), which keeps them in
 * one file; 19 of its functions are the standard's.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hm_fmi2_internal.h"

void logmsg(hm_instance *inst, fmi2Status status, const char *category,
                   const char *fmt, ...) {
    char text[HM_MSG + 128];
    va_list args;
    if (!inst->cb || !inst->cb->logger) return;
    if (status == fmi2OK && !inst->logging_on) return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    inst->cb->logger(inst->cb->componentEnvironment, inst->name, status, category, "%s", text);
}

int allowed(hm_instance *inst, const char *fn, int states) {
    if (!inst) return 0;
    if (inst->fmi_state & states) return 1;
    logmsg(inst, fmi2Error, "logStatusError", "%s: not allowed in the current state", fn);
    return 0;
}

/* append "; parameters changed since the last good point: A = v, B = w" to inst->msg */
static void name_changed(hm_instance *inst) {
    size_t len = strlen(inst->msg);
    const char *sep = "; parameters changed since the last good point:";
    for (int k = 0; k < HM_NP && len + 1 < HM_MSG; k++) {
        if (!inst->p_changed[k]) continue;
        len += (size_t)snprintf(inst->msg + len, HM_MSG - len, "%s %s = %g", sep,
                                HM_VR_NAMES[HM_VR_P + k], inst->d.p[k]);
        sep = ",";
    }
}

fmi2Status fail(hm_instance *inst, fmi2Status status) {
    name_changed(inst);
    logmsg(inst, status, "logStatusError", "%s", inst->msg);
    if (status == fmi2Error) inst->fmi_state = S_ERROR;
    else if (status == fmi2Discard && inst->fmi_state == S_STEP) inst->fmi_state = S_FAILED;
    return status;
}

void mark_good(hm_instance *inst) {
    memset(inst->p_changed, 0, sizeof inst->p_changed);
}

static void set_defaults(hm_instance *inst) {
    memset(&inst->d, 0, sizeof inst->d);
    memcpy(inst->d.p, HM_P_START, sizeof(double) * HM_NP);
    if (HM_NU) memcpy(inst->d.u, HM_U_START, sizeof(double) * HM_NU);
#define HM_SET_DEFAULT(field, vr, start) inst->d.field = start;
    HM_SOLVER_SETTINGS(HM_SET_DEFAULT)
#undef HM_SET_DEFAULT
    inst->d.dirty = HM_DIRTY_ALL;
}

/* ---- instance life cycle ---- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String location, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging_on) {
    (void)location; (void)visible;
    if (!cb || !cb->allocateMemory || !cb->freeMemory) return NULL;
    if (!guid || strcmp(guid, HM_GUID) != 0) {
        if (cb->logger)
            cb->logger(cb->componentEnvironment, name ? name : "?", fmi2Error, "logStatusError",
                       "fmi2Instantiate: wrong GUID %s, expected %s", guid ? guid : "(null)",
                       HM_GUID);
        return NULL;
    }
    if ((type == fmi2CoSimulation && !HM_HAS_CS) || (type == fmi2ModelExchange && !HM_HAS_ME)) {
        if (cb->logger)
            cb->logger(cb->componentEnvironment, name ? name : "?", fmi2Error, "logStatusError",
                       "fmi2Instantiate: this FMU was not built for that FMI type");
        return NULL;
    }
    hm_instance *inst = cb->allocateMemory(1, sizeof(hm_instance));
    if (!inst) return NULL;
    memset(inst, 0, sizeof *inst);
    inst->cb = cb;
    inst->type = type;
    inst->logging_on = logging_on;
    snprintf(inst->name, sizeof inst->name, "%s", name ? name : "hemofmu");
    set_defaults(inst);
    inst->fmi_state = S_INSTANTIATED;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    hm_instance *inst = c;
    if (inst) inst->cb->freeMemory(inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String categories[]) {
    hm_instance *inst = c;
    (void)n; (void)categories;
    if (!allowed(inst, "fmi2SetDebugLogging", S_ANY)) return fmi2Error;
    inst->logging_on = on;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    hm_instance *inst = c;
    (void)stop_defined; (void)stop;
    if (!allowed(inst, "fmi2SetupExperiment", S_INSTANTIATED)) return fmi2Error;
    if (tol_defined && tol > 0.0 && tol < inst->d.tolerance) inst->d.tolerance = tol;
    inst->d.t = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2EnterInitializationMode", S_INSTANTIATED)) return fmi2Error;
    inst->fmi_state = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2ExitInitializationMode", S_INIT)) return fmi2Error;
    if (ensure_current(inst) != HM_OK) return fail(inst, fmi2Error);
    inst->d.initialized = 1;
    inst->d.last_good_t = inst->d.t;
    mark_good(inst);
    inst->fmi_state = inst->type == fmi2CoSimulation ? S_STEP : S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2Terminate", S_INIT | S_RUNNING | S_FAILED)) return fmi2Error;
    inst->fmi_state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    hm_instance *inst = c;
    if (!inst) return fmi2Error;
    set_defaults(inst);
    mark_good(inst);
    inst->fmi_state = S_INSTANTIATED;
    return fmi2OK;
}

/* ---- values ---- */
int ensure_current(hm_instance *inst) {
    /* initialization starts from the start values, unless the state of an initialized
     * instance was set */
    if (inst->fmi_state == S_INIT && !inst->d.initialized) return hm_initialize(inst);
    /* model exchange in continuous time: the algebraics follow the new values, the modes
     * change only in event mode (fmi2NewDiscreteStates) */
    if (inst->fmi_state == S_CONT) return inst->d.dirty ? hm_solve_z(inst) : HM_OK;
    return hm_refresh(inst);
}

/* where a settable variable (parameter, solver setting, input: r < HM_VR_Y) is held */
static double *settable(hm_data *d, fmi2ValueReference r) {
    if (r < HM_VR_SOLVER) return &d->p[r - HM_VR_P];
#define HM_SETTING_SLOT(field, vr, start) if (r == vr) return &d->field;
    HM_SOLVER_SETTINGS(HM_SETTING_SLOT)
#undef HM_SETTING_SLOT
    return &d->u[r - HM_VR_U];
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2GetReal", S_AFTER_INST)) return fmi2Error;
    if (ensure_current(inst) != HM_OK) return fail(inst, fmi2Error);
    hm_outputs(inst);
    hm_derivatives(inst);
    for (size_t i = 0; i < n; i++) {
        fmi2ValueReference r = vr[i];
        if (r < HM_VR_Y) value[i] = *settable(&inst->d, r);
        else if (r < HM_VR_X) value[i] = inst->y[r - HM_VR_Y];
        else if (r < HM_VR_DX) value[i] = inst->d.x[r - HM_VR_X];
        else if (r < HM_VR_STATS) value[i] = inst->xdot[r - HM_VR_DX];
        else if (r < HM_VR_END) value[i] = inst->d.counters[r - HM_VR_STATS];
        else {
            logmsg(inst, fmi2Error, "logStatusError", "fmi2GetReal: unknown value reference %u", r);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

static int check_value(hm_instance *inst, fmi2ValueReference r, double v) {
    const char *name = r < HM_VR_END ? HM_VR_NAMES[r] : "?";
    if (!isfinite(v)) {
        snprintf(inst->msg, HM_MSG, "fmi2SetReal: %s = %g is not finite", name, v);
        return HM_FAIL;
    }
    if (r < HM_VR_SOLVER) {
        int k = (int)(r - HM_VR_P);
        if (HM_P_POSITIVE[k] && !(v > 0.0)) {
            snprintf(inst->msg, HM_MSG, "fmi2SetReal: %s = %g must be > 0", name, v);
            return HM_FAIL;
        }
        if (v > HM_P_MAX[k]) {
            snprintf(inst->msg, HM_MSG, "fmi2SetReal: %s = %g exceeds its maximum %g", name, v,
                     HM_P_MAX[k]);
            return HM_FAIL;
        }
        if (v < HM_P_MIN[k]) {
            snprintf(inst->msg, HM_MSG, "fmi2SetReal: %s = %g is below its minimum %g", name, v,
                     HM_P_MIN[k]);
            return HM_FAIL;
        }
        if (!HM_P_TUNABLE[k] && (inst->fmi_state & S_RUNNING)) {
            snprintf(inst->msg, HM_MSG, "fmi2SetReal: %s is fixed after initialization", name);
            return HM_FAIL;
        }
        if (inst->fmi_state & S_CONT) {
            snprintf(inst->msg, HM_MSG, "fmi2SetReal: %s is a parameter: set it in event mode, "
                     "not in continuous-time mode", name);
            return HM_FAIL;
        }
        return HM_OK;
    }
    if (r == HM_VR_REALTIME) {
        if (!(v == 0.0 || v == 1.0) || (inst->fmi_state & S_RUNNING)) {
            snprintf(inst->msg, HM_MSG, "fmi2SetReal: %s must be 0 or 1 and set before "
                     "initialization ends", name);
            return HM_FAIL;
        }
        return HM_OK;
    }
    if (r >= HM_VR_SOLVER && r < HM_VR_U) {
        if (!(v > 0.0) || (inst->fmi_state & S_RUNNING)) {
            snprintf(inst->msg, HM_MSG, "fmi2SetReal: %s must be > 0 and set before "
                     "initialization ends", name);
            return HM_FAIL;
        }
        return HM_OK;
    }
    if (r >= HM_VR_U && r < HM_VR_Y) return HM_OK;
    snprintf(inst->msg, HM_MSG, "fmi2SetReal: %s (value reference %u) cannot be set", name, r);
    return HM_FAIL;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2SetReal", S_INSTANTIATED | S_INIT | S_RUNNING)) return fmi2Error;
    double trial[HM_ARR(HM_NP)], g[HM_ARR(HM_NCONSTRAINT)];
    /* the step bounds (codegen/variables.py STEP_BOUNDS) as they would be after the call */
    double low = *settable(&inst->d, HM_VR_BOUND_LOW);
    double high = *settable(&inst->d, HM_VR_BOUND_HIGH);
    memcpy(trial, inst->d.p, sizeof trial);
    for (size_t i = 0; i < n; i++) {
        if (check_value(inst, vr[i], value[i]) != HM_OK) {
            logmsg(inst, fmi2Error, "logStatusError", "%s", inst->msg);
            return fmi2Error;  /* nothing was changed */
        }
        if (vr[i] < HM_VR_SOLVER) trial[vr[i] - HM_VR_P] = value[i];
        else if (vr[i] == HM_VR_BOUND_LOW) low = value[i];
        else if (vr[i] == HM_VR_BOUND_HIGH) high = value[i];
    }
    if (low > high) {
        logmsg(inst, fmi2Error, "logStatusError", "fmi2SetReal: %s = %g exceeds %s = %g",
               HM_VR_NAMES[HM_VR_BOUND_LOW], low, HM_VR_NAMES[HM_VR_BOUND_HIGH], high);
        return fmi2Error;  /* nothing was changed */
    }
    inst->arg[HM_ARG_CONSTRAINT_P] = trial;
    inst->res[HM_RES_CONSTRAINT_G] = g;
    hm_constraint(inst->arg, inst->res, inst->iw, inst->w, 0);
    for (int k = 0; k < HM_NCONSTRAINT; k++)
        if (!(g[k] > 0.0)) {
            logmsg(inst, fmi2Error, "logStatusError", "fmi2SetReal: %s", HM_CONSTRAINT_MSGS[k]);
            return fmi2Error;  /* nothing was changed */
        }
    /* a value set again unchanged (masters often set every input at every communication
     * point) leaves the solver's state alone: the step taken past the point, the factors */
    for (size_t i = 0; i < n; i++) {
        fmi2ValueReference r = vr[i];
        double *slot = settable(&inst->d, r);
        if (*slot == value[i]) continue;
        if (r < HM_VR_SOLVER) inst->p_changed[r - HM_VR_P] = 1;
        *slot = value[i];
        /* inputs alone keep the real-time mode's factorisation and predictor (hm_refresh) */
        int input = r >= HM_VR_U && r < HM_VR_Y;
        if (!input) inst->d.dirty = HM_DIRTY_ALL;
        else if (!inst->d.dirty) inst->d.dirty = HM_DIRTY_INPUTS;
    }
    return fmi2OK;
}

fmi2Status no_such(hm_instance *inst, const char *fn, size_t n) {
    if (!inst) return fmi2Error;
    if (n == 0) return fmi2OK;
    logmsg(inst, fmi2Error, "logStatusError", "%s: the model has no such variables", fn);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    (void)vr; (void)value; return no_such(c, "fmi2GetInteger", n);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean value[]) {
    (void)vr; (void)value; return no_such(c, "fmi2GetBoolean", n);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
    (void)vr; (void)value; return no_such(c, "fmi2GetString", n);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
    (void)vr; (void)value; return no_such(c, "fmi2SetInteger", n);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean value[]) {
    (void)vr; (void)value; return no_such(c, "fmi2SetBoolean", n);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
    (void)vr; (void)value; return no_such(c, "fmi2SetString", n);
}

/* ---- directional derivatives: unknowns = outputs or derivatives, knowns = states/inputs ---- */
static int sens_row(fmi2ValueReference r) {
    if (r >= HM_VR_Y && r < HM_VR_X) return (int)(r - HM_VR_Y);
    if (r >= HM_VR_DX && r < HM_VR_STATS) return HM_NY + (int)(r - HM_VR_DX);
    return -1;
}

static int sens_col(fmi2ValueReference r) {
    if (r >= HM_VR_X && r < HM_VR_DX) return (int)(r - HM_VR_X);
    if (r >= HM_VR_U && r < HM_VR_Y) return HM_NX + (int)(r - HM_VR_U);
    return -1;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[],
                                        size_t n_unknown, const fmi2ValueReference known[],
                                        size_t n_known, const fmi2Real dv_known[],
                                        fmi2Real dv_unknown[]) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2GetDirectionalDerivative", S_AFTER_INST)) return fmi2Error;
    if (ensure_current(inst) != HM_OK) return fail(inst, fmi2Error);
    hm_sensitivities(inst);
    for (size_t i = 0; i < n_unknown; i++) {
        int row = sens_row(unknown[i]);
        if (row < 0) {
            logmsg(inst, fmi2Error, "logStatusError", "fmi2GetDirectionalDerivative: value "
                   "reference %u is not an output or derivative", unknown[i]);
            return fmi2Error;
        }
        double sum = 0.0;
        for (size_t j = 0; j < n_known; j++) {
            int col = sens_col(known[j]);
            if (col < 0) {
                logmsg(inst, fmi2Error, "logStatusError", "fmi2GetDirectionalDerivative: value "
                       "reference %u is not a state or input", known[j]);
                return fmi2Error;
            }
            sum += inst->sens[row + col * HM_NS_ROWS] * dv_known[j];
        }
        dv_unknown[i] = sum;
    }
    return fmi2OK;
}

