/* hemofmu runtime: the FMI 3.0 interface, part 1 - instance life cycle and Float64 values
 * (hm_fmi3_modes.c: co-simulation and model exchange; hm_fmi3_state.c: FMU states;
 * hm_fmi3_derivatives.c: directional and adjoint derivatives; hm_fmi3_stubs.c: the
 * functions of fmi3Functions.h for what the model does not have). It shares the solver and
 * the value checks (hm_values.c) with the FMI 2.0 layer.
 *
 * The state machine follows the FMI 3.0 standard's tables for model exchange and
 * co-simulation (allowed3 masks per call). Every variable is a Float64; the model has no
 * integer, boolean, string or binary variables and no clocks: the valves are state events,
 * which event indicators (model exchange) and CS event mode (eventHandlingNeeded, early
 * return at an event when the importer allows it) make visible.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hm_fmi3_internal.h"

void logmsg3(hm_instance *inst, fmi3Status status, const char *fmt, ...) {
    char text[HM_MSG + 128];
    va_list args;
    if (!inst->logger) return;
    if (status == fmi3OK && !inst->logging_on) return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    inst->logger(inst->env, status, status == fmi3OK ? "logAll" : "logStatusError", text);
}

fmi3Status error3(hm_instance *inst, const char *fmt, ...) {
    char text[HM_MSG + 128];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    logmsg3(inst, fmi3Error, "%s", text);
    inst->fmi_state = S_TERMINATED;
    return fmi3Error;
}

int allowed3(hm_instance *inst, const char *fn, int states, int type) {
    if (!inst) return 0;
    if ((inst->fmi_state & states) && (!type || inst->type == type)) return 1;
    error3(inst, "%s: not allowed in the current state%s", fn,
           type && inst->type != type ? " (nor for this interface type)" : "");
    return 0;
}

fmi3Status fail3(hm_instance *inst, fmi3Status status) {
    hm_name_changed(inst);
    logmsg3(inst, status, "%s", inst->msg);
    if (status == fmi3Error) inst->fmi_state = S_TERMINATED;
    return status;
}

fmi3Status no_such3(hm_instance *inst, const char *fn, size_t n) {
    if (!inst) return fmi3Error;
    if (n == 0) return fmi3OK;
    return error3(inst, "%s: the model has no such variables", fn);
}

/* ---- instance life cycle ---- */
const char *fmi3GetVersion(void) { return fmi3Version; }

static hm_instance *instantiate(fmi3String name, fmi3String token, int type, int logging_on,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logger) {
    const char *label = name ? name : "hemofmu";
    if (!token || strcmp(token, HM_GUID) != 0) {
        if (logger) {
            char text[256];
            snprintf(text, sizeof text, "fmi3Instantiate: wrong instantiation token %s, "
                     "expected %s", token ? token : "(null)", HM_GUID);
            logger(env, fmi3Error, "logStatusError", text);
        }
        return NULL;
    }
    if ((type == HM_CS && !HM_HAS_CS) || (type == HM_ME && !HM_HAS_ME)) {
        if (logger) logger(env, fmi3Error, "logStatusError",
                           "fmi3Instantiate: this FMU was not built for that interface type");
        return NULL;
    }
    hm_instance *inst = calloc(1, sizeof(hm_instance));
    if (!inst) return NULL;
    inst->before_step = type == HM_CS ? malloc(sizeof(hm_data)) : NULL;
    if (type == HM_CS && !inst->before_step) {
        free(inst);
        return NULL;
    }
    inst->type = type;
    inst->env = env;
    inst->logger = logger;
    inst->logging_on = logging_on;
    snprintf(inst->name, sizeof inst->name, "%s", label);
    hm_set_defaults(inst);
    inst->fmi_state = S_INSTANTIATED;
    return inst;
}

/* resourcePath: the model needs no resources (everything is compiled in) */
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token,
                                          fmi3String resource_path, fmi3Boolean visible,
                                          fmi3Boolean logging_on, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback logger) {
    (void)resource_path; (void)visible;
    return instantiate(name, token, HM_ME, logging_on, env, logger);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resource_path, fmi3Boolean visible,
    fmi3Boolean logging_on, fmi3Boolean event_mode_used, fmi3Boolean early_return_allowed,
    const fmi3ValueReference required[], size_t n_required, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback logger, fmi3IntermediateUpdateCallback intermediate_update) {
    (void)resource_path; (void)visible; (void)required; (void)intermediate_update;
    if (n_required > 0) {
        if (logger) logger(env, fmi3Error, "logStatusError", "fmi3InstantiateCoSimulation: "
                           "the FMU provides no intermediate variables");
        return NULL;
    }
    hm_instance *inst = instantiate(name, token, HM_CS, logging_on, env, logger);
    if (inst) {
        inst->event_mode_used = event_mode_used;
        inst->early_return_allowed = early_return_allowed;
    }
    return inst;
}

void fmi3FreeInstance(fmi3Instance instance) {
    hm_instance *inst = instance;
    if (!inst) return;
    free(inst->before_step);
    free(inst);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n,
                               const fmi3String categories[]) {
    hm_instance *inst = instance;
    (void)n; (void)categories;
    if (!allowed3(inst, "fmi3SetDebugLogging", S_ANY, 0)) return fmi3Error;
    inst->logging_on = on;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tol_defined,
                                       fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stop_defined, fmi3Float64 stop) {
    hm_instance *inst = instance;
    (void)stop_defined; (void)stop;
    if (!allowed3(inst, "fmi3EnterInitializationMode", S_INSTANTIATED, 0)) return fmi3Error;
    if (tol_defined && tol > 0.0 && tol < inst->d.tolerance) inst->d.tolerance = tol;
    inst->d.t = start;
    inst->fmi_state = S_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3ExitInitializationMode", S_INIT, 0)) return fmi3Error;
    if (current3(inst) != HM_OK) return fail3(inst, fmi3Error);
    inst->d.initialized = 1;
    inst->d.last_good_t = inst->d.t;
    hm_mark_good(inst);
    inst->fmi_state = inst->type == HM_CS && !inst->event_mode_used ? S_STEP : S_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3Terminate", S_RUNNING, 0)) return fmi3Error;
    inst->fmi_state = S_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    hm_instance *inst = instance;
    if (!inst) return fmi3Error;
    hm_set_defaults(inst);
    hm_mark_good(inst);
    inst->fmi_state = S_INSTANTIATED;
    return fmi3OK;
}

/* ---- values ---- */
int current3(hm_instance *inst) {
    /* initialization starts from the start values, unless the state of an initialized
     * instance was set */
    if (inst->fmi_state == S_INIT && !inst->d.initialized) return hm_initialize(inst);
    /* model exchange in continuous time: the algebraics follow the new values, the modes
     * change only in event mode (fmi3UpdateDiscreteStates) */
    if (inst->fmi_state == S_CONT) return inst->d.dirty ? hm_solve_z(inst) : HM_OK;
    return hm_refresh(inst);
}

void indicators3(hm_instance *inst, double *g) {
    if (HM_NM) hm_guards(inst, g);
    /* the guard of mode m shifted by (2 m - 1) eps: at the located root the guard is past
     * zero, and after the toggle the indicator sits at -2 eps, clear of zero */
    for (int i = 0; i < HM_NM; i++) g[i] += (2.0 * inst->d.m[i] - 1.0) * HM_EVENT_EPS;
}

/* before initialization only the variables with start values have values: parameters,
 * solver settings, inputs (the standard's Instantiated state) */
static fmi3Status start_values(hm_instance *inst, const fmi3ValueReference vr[], size_t n,
                               fmi3Float64 value[]) {
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= HM_VR_Y || hm_get_value(inst, vr[i], &value[i]) != HM_OK) {
            return error3(inst, "fmi3GetFloat64: value reference %u has no start value "
                    "(it is computed in initialization mode)", vr[i]);
        }
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          fmi3Float64 value[], size_t n_values) {
    hm_instance *inst = instance;
    double g[HM_ARR(HM_NM)];
    if (!allowed3(inst, "fmi3GetFloat64", S_VALUES, 0)) return fmi3Error;
    if (n_values != n) {
        return error3(inst, "fmi3GetFloat64: %zu values for %zu scalar variables",
                n_values, n);
    }
    if (inst->fmi_state == S_INSTANTIATED) return start_values(inst, vr, n, value);
    if (current3(inst) != HM_OK) return fail3(inst, fmi3Error);
    hm_outputs(inst);
    hm_derivatives(inst);
    indicators3(inst, g);
    for (size_t i = 0; i < n; i++) {
        fmi3ValueReference r = vr[i];
        if (r == HM_VR_TIME) value[i] = inst->d.t;
        else if (r >= HM_VR_INDICATOR && r < HM_VR_END3) value[i] = g[r - HM_VR_INDICATOR];
        else if (hm_get_value(inst, r, &value[i]) != HM_OK) {
            return error3(inst, "fmi3GetFloat64: unknown value reference %u", r);
        }
    }
    return fmi3OK;
}

/* in continuous-time mode only inputs may be set (the standard's table); the value checks
 * (bounds, fixed parameters, step bounds, constraints) are FMI 2.0's (hm_values.c) */
fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 value[], size_t n_values) {
    hm_instance *inst = instance;
    int states = S_INSTANTIATED | S_INIT | S_EVENT | S_CONT | S_STEP;
    if (!allowed3(inst, "fmi3SetFloat64", states, 0)) return fmi3Error;
    if (n_values != n) {
        return error3(inst, "fmi3SetFloat64: %zu values for %zu scalar variables",
                n_values, n);
    }
    if (hm_set_values(inst, "fmi3SetFloat64", vr, n, value,
                      (inst->fmi_state & S_RUNNING) != 0,
                      (inst->fmi_state & S_CONT) != 0) != HM_OK) {
        return error3(inst, "%s", inst->msg);  /* nothing was changed */
    }
    return fmi3OK;
}
