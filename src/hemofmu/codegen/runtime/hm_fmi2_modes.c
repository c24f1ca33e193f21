/* hemofmu runtime: the FMI 2.0 interface, part 2 - co-simulation (doStep with the Radau IIA
 * solver of hm_solver.c) and model exchange (states, derivatives, event indicators). */
#include <math.h>
#include <string.h>

#include "hm_fmi2_internal.h"

#define HM_EVENT_EPS 1e-7

/* ---- co-simulation ---- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return no_such(c, "fmi2SetRealInputDerivatives", n);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return no_such(c, "fmi2GetRealOutputDerivatives", n);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    hm_instance *inst = c;
    (void)no_prior;
    if (!allowed(inst, "fmi2DoStep", S_STEP)) return fmi2Error;
    if (fabs(t - inst->d.t) > 1e-9 * (1.0 + fabs(t))) {
        logmsg(inst, fmi2Error, "logStatusError", "fmi2DoStep: communication point %.12g s is "
               "not the current time %.12g s", t, inst->d.t);
        return fmi2Error;
    }
    if (!(h >= 0.0) || !isfinite(h)) {
        logmsg(inst, fmi2Error, "logStatusError", "fmi2DoStep: step %g s is not >= 0", h);
        return fmi2Error;
    }
    if (hm_advance(inst, t + h) != HM_OK)  /* the state stays at fmi2LastSuccessfulTime */
        return fail(inst, fmi2Discard);
    hm_mark_good(inst);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    hm_instance *inst = c;
    if (!inst) return fmi2Error;
    logmsg(inst, fmi2Error, "logStatusError", "fmi2CancelStep: doStep is synchronous");
    return fmi2Error;
}

#define S_STATUS (S_STEP | S_FAILED | S_TERMINATED)

/* doStep is synchronous: there is never a pending step to report on */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value) {
    hm_instance *inst = c;
    (void)kind; (void)value;
    if (!allowed(inst, "fmi2GetStatus", S_STATUS)) return fmi2Error;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2GetRealStatus", S_STATUS)) return fmi2Error;
    if (kind != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    *value = inst->d.last_good_t;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value) {
    (void)c; (void)kind; (void)value; return fmi2Discard;
}

/* fmi2Terminated: after a discarded step the slave cannot go on from where it stopped (only
 * from a restored FMU state), so it asks to terminate */
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2GetBooleanStatus", S_STATUS)) return fmi2Error;
    if (kind != fmi2Terminated || !value) return fmi2Discard;
    *value = inst->fmi_state == S_FAILED ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value) {
    (void)c; (void)kind; (void)value; return fmi2Discard;
}

/* ---- model exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component c) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2EnterEventMode", S_EVENT | S_CONT)) return fmi2Error;
    inst->fmi_state = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2NewDiscreteStates", S_EVENT)) return fmi2Error;
    inst->d.dirty = HM_DIRTY_ALL;
    if (hm_refresh(inst) != HM_OK) return fail(inst, fmi2Error);
    hm_mark_good(inst);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;  /* modes toggle; x is never reset */
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2EnterContinuousTimeMode", S_EVENT)) return fmi2Error;
    inst->fmi_state = S_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean no_set_prior,
                                       fmi2Boolean *enter_event_mode, fmi2Boolean *terminate) {
    hm_instance *inst = c;
    (void)no_set_prior;
    if (!allowed(inst, "fmi2CompletedIntegratorStep", S_CONT)) return fmi2Error;
    *enter_event_mode = fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2SetTime", S_EVENT | S_CONT)) return fmi2Error;
    inst->d.t = t;
    return hm_solve_z(inst) == HM_OK ? fmi2OK : fail(inst, fmi2Error);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2SetContinuousStates", S_EVENT | S_CONT)) return fmi2Error;
    if (nx != HM_NX) return no_such(inst, "fmi2SetContinuousStates", 1);
    memcpy(inst->d.x, x, sizeof(double) * HM_NX);
    return hm_solve_z(inst) == HM_OK ? fmi2OK : fail(inst, fmi2Error);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2GetContinuousStates", S_AFTER_INST)) return fmi2Error;
    if (nx != HM_NX) return no_such(inst, "fmi2GetContinuousStates", 1);
    if (ensure_current(inst) != HM_OK) return fail(inst, fmi2Error);
    memcpy(x, inst->d.x, sizeof(double) * HM_NX);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2GetDerivatives", S_AFTER_INST)) return fmi2Error;
    if (nx != HM_NX) return no_such(inst, "fmi2GetDerivatives", 1);
    if (ensure_current(inst) != HM_OK) return fail(inst, fmi2Error);
    hm_derivatives(inst);
    memcpy(dx, inst->xdot, sizeof(double) * HM_NX);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real g[], size_t ni) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2GetEventIndicators", S_AFTER_INST)) return fmi2Error;
    if (ni != HM_NM) return no_such(inst, "fmi2GetEventIndicators", 1);
    if (ensure_current(inst) != HM_OK) return fail(inst, fmi2Error);
    if (HM_NM) hm_guards(inst, g);
    /* hysteresis: the indicator of mode m is g + (2 m - 1) eps, so at the located root the
     * guard is already past zero (the mode toggles in fmi2NewDiscreteStates) and after the
     * toggle the indicator sits at -2 eps, clear of zero, instead of being parked at 0 where
     * an integrator's root finder would deactivate it */
    for (int i = 0; i < HM_NM; i++) g[i] += (2.0 * inst->d.m[i] - 1.0) * HM_EVENT_EPS;
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real nominal[], size_t nx) {
    (void)c;
    for (size_t i = 0; i < nx; i++) nominal[i] = 1.0;
    return fmi2OK;
}
