/* hemofmu runtime: the FMI 2.0 interface, part 1 - instance life cycle, values,
 * directional derivatives (hm_fmi2_state.c: FMU state get/set/serialize; hm_fmi2_modes.c:
 * co-simulation and model exchange).
 *
 * Value references are laid out in contiguous blocks (see hm_model.h): parameters,
 * solver settings, inputs, outputs, states, state derivatives, solver statistics. Every
 * fmi2 function of the standard is exported; call-order checks follow the FMI 2.0 state
 * machine.
 * The value checks (bounds, constraints, step bounds) are shared with the FMI 3.0 layer
 * (hm_values.c).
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

fmi2Status fail(hm_instance *inst, fmi2Status status) {
    hm_name_changed(inst);
    logmsg(inst, status, "logStatusError", "%s", inst->msg);
    if (status == fmi2Error) inst->fmi_state = S_ERROR;
    else if (status == fmi2Discard && inst->fmi_state == S_STEP) inst->fmi_state = S_FAILED;
    return status;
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
    hm_set_defaults(inst);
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
    hm_mark_good(inst);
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
    hm_set_defaults(inst);
    hm_mark_good(inst);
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

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2GetReal", S_AFTER_INST)) return fmi2Error;
    if (ensure_current(inst) != HM_OK) return fail(inst, fmi2Error);
    hm_outputs(inst);
    hm_derivatives(inst);
    for (size_t i = 0; i < n; i++)
        if (hm_get_value(inst, vr[i], &value[i]) != HM_OK) {
            logmsg(inst, fmi2Error, "logStatusError", "fmi2GetReal: unknown value reference %u",
                   vr[i]);
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2SetReal", S_INSTANTIATED | S_INIT | S_RUNNING)) return fmi2Error;
    if (hm_set_values(inst, "fmi2SetReal", vr, n, value, (inst->fmi_state & S_RUNNING) != 0,
                      (inst->fmi_state & S_CONT) != 0) != HM_OK) {
        logmsg(inst, fmi2Error, "logStatusError", "%s", inst->msg);
        return fmi2Error;  /* nothing was changed */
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
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[],
                                        size_t n_unknown, const fmi2ValueReference known[],
                                        size_t n_known, const fmi2Real dv_known[],
                                        fmi2Real dv_unknown[]) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2GetDirectionalDerivative", S_AFTER_INST)) return fmi2Error;
    if (ensure_current(inst) != HM_OK) return fail(inst, fmi2Error);
    hm_sensitivities(inst);
    for (size_t i = 0; i < n_unknown; i++) {
        int row = hm_unknown_row(unknown[i]);
        if (row < 0) {
            logmsg(inst, fmi2Error, "logStatusError", "fmi2GetDirectionalDerivative: value "
                   "reference %u is not an output or derivative", unknown[i]);
            return fmi2Error;
        }
        double sum = 0.0;
        for (size_t j = 0; j < n_known; j++) {
            int col = hm_known_col(known[j]);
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

