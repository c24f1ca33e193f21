/* hemofmu runtime: the FMI 3.0 interface, part 2 - co-simulation (fmi3DoStep with the
 * Radau IIA solver of hm_solver.c, CS event mode) and model exchange (states, derivatives,
 * event indicators, event mode).
 *
 * Co-simulation events: the solver locates each valve event inside fmi3DoStep and switches
 * the mode there itself (as in FMI 2.0), so a step's result does not depend on event mode.
 * With eventModeUsed, a step in which a mode switched returns eventHandlingNeeded: at the
 * step's end, or, if the importer allowed early return, at the first event (earlyReturn,
 * lastSuccessfulTime = the event's time, the mode already switched); the importer's
 * fmi3EnterEventMode - fmi3UpdateDiscreteStates - fmi3EnterStepMode then finds no further
 * discrete change unless it sets new values there.
 */
#include <math.h>
#include <string.h>

#include "hm_fmi3_internal.h"

/* ---- co-simulation ---- */
/* the mode switches of the trajectory delivered up to the current point (the counter also
 * holds those of the step kept past it) */
static double delivered_switches(const hm_data *d) {
    return d->counters[HM_STAT_MODE_SWITCHES] - (d->ahead ? d->ahead_switches : 0.0);
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean no_prior, fmi3Boolean *event_needed, fmi3Boolean *terminate,
                      fmi3Boolean *early_return, fmi3Float64 *last_time) {
    hm_instance *inst = instance;
    (void)no_prior;
    if (!allowed3(inst, "fmi3DoStep", S_STEP, HM_CS)) return fmi3Error;
    *event_needed = fmi3False;
    *terminate = fmi3False;
    *early_return = fmi3False;
    *last_time = inst->d.t;
    if (fabs(t - inst->d.t) > 1e-9 * (1.0 + fabs(t))) {
        return error3(inst, "fmi3DoStep: communication point %.12g s is not the current "
                "time %.12g s", t, inst->d.t);
    }
    if (!(h >= 0.0) || !isfinite(h)) {
        return error3(inst, "fmi3DoStep: step %g s is not >= 0", h);
    }
    double switches = delivered_switches(&inst->d);
    int stopped = 0;
    int early = inst->event_mode_used && inst->early_return_allowed;
    memcpy(inst->before_step, &inst->d, sizeof(hm_data));
    if (hm_advance_to_event(inst, t + h, early ? &stopped : NULL) != HM_OK) {
        /* fmi3Discard: the FMU is as before the call (the standard's condition), so an
         * importer may retry a shorter step or restore an FMU state */
        memcpy(&inst->d, inst->before_step, sizeof(hm_data));
        hm_name_changed(inst);
        logmsg3(inst, fmi3Discard, "%s", inst->msg);
        return fmi3Discard;
    }
    hm_mark_good(inst);
    *last_time = inst->d.t;
    *early_return = stopped ? fmi3True : fmi3False;
    *event_needed = inst->event_mode_used && delivered_switches(&inst->d) > switches;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3EnterStepMode", S_EVENT, HM_CS)) return fmi3Error;
    inst->fmi_state = S_STEP;
    return fmi3OK;
}

/* ---- event mode (both interface types) ---- */
fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3EnterEventMode", inst && inst->type == HM_CS ? S_STEP : S_CONT, 0))
        return fmi3Error;
    if (inst->type == HM_CS && !inst->event_mode_used) {
        return error3(inst, "fmi3EnterEventMode: instantiated with eventModeUsed = false");
    }
    inst->fmi_state = S_EVENT;
    return fmi3OK;
}

/* model exchange: the modes switch here, to those consistent with the guards; co-simulation:
 * the solver switched them inside the step, so only new values set in event mode count */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *update_needed,
                                    fmi3Boolean *terminate, fmi3Boolean *nominals_changed,
                                    fmi3Boolean *values_changed, fmi3Boolean *next_defined,
                                    fmi3Float64 *next_time) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3UpdateDiscreteStates", S_EVENT, 0)) return fmi3Error;
    if (inst->type == HM_ME) inst->d.dirty = HM_DIRTY_ALL;
    if (hm_refresh(inst) != HM_OK) return fail3(inst, fmi3Error);
    hm_mark_good(inst);
    *update_needed = fmi3False;
    *terminate = fmi3False;
    *nominals_changed = fmi3False;
    *values_changed = fmi3False;  /* modes toggle; x is never reset */
    *next_defined = fmi3False;
    *next_time = 0.0;
    return fmi3OK;
}

/* ---- model exchange ---- */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3EnterContinuousTimeMode", S_EVENT, HM_ME)) return fmi3Error;
    inst->fmi_state = S_CONT;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean no_set_prior,
                                       fmi3Boolean *enter_event_mode, fmi3Boolean *terminate) {
    hm_instance *inst = instance;
    (void)no_set_prior;
    if (!allowed3(inst, "fmi3CompletedIntegratorStep", S_CONT, HM_ME)) return fmi3Error;
    *enter_event_mode = fmi3False;  /* every event is a state event: the indicators say it */
    *terminate = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 t) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3SetTime", S_EVENT | S_CONT, HM_ME)) return fmi3Error;
    inst->d.t = t;
    return hm_solve_z(inst) == HM_OK ? fmi3OK : fail3(inst, fmi3Error);
}

static int states_size(hm_instance *inst, const char *fn, size_t nx) {
    if (nx == HM_NX) return 1;
    error3(inst, "%s: %zu continuous states, the model has %d", fn, nx, HM_NX);
    return 0;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3SetContinuousStates", S_CONT, HM_ME)) return fmi3Error;
    if (!states_size(inst, "fmi3SetContinuousStates", nx)) return fmi3Error;
    memcpy(inst->d.x, x, sizeof(double) * HM_NX);
    return hm_solve_z(inst) == HM_OK ? fmi3OK : fail3(inst, fmi3Error);
}

#define S_MODEL (S_INIT | S_EVENT | S_CONT | S_TERMINATED)

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3GetContinuousStates", S_MODEL, HM_ME)) return fmi3Error;
    if (!states_size(inst, "fmi3GetContinuousStates", nx)) return fmi3Error;
    if (current3(inst) != HM_OK) return fail3(inst, fmi3Error);
    memcpy(x, inst->d.x, sizeof(double) * HM_NX);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[],
                                             size_t nx) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3GetContinuousStateDerivatives", S_MODEL, HM_ME)) return fmi3Error;
    if (!states_size(inst, "fmi3GetContinuousStateDerivatives", nx)) return fmi3Error;
    if (current3(inst) != HM_OK) return fail3(inst, fmi3Error);
    hm_derivatives(inst);
    memcpy(dx, inst->xdot, sizeof(double) * HM_NX);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 g[], size_t ni) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3GetEventIndicators", S_MODEL, HM_ME)) return fmi3Error;
    if (ni != HM_NM) {
        return error3(inst, "fmi3GetEventIndicators: %zu indicators, the model has %d", ni,
                      HM_NM);
    }
    if (current3(inst) != HM_OK) return fail3(inst, fmi3Error);
    indicators3(inst, g);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominal[],
                                             size_t nx) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3GetNominalsOfContinuousStates", S_MODEL, HM_ME)) return fmi3Error;
    if (!states_size(inst, "fmi3GetNominalsOfContinuousStates", nx)) return fmi3Error;
    for (size_t i = 0; i < nx; i++) nominal[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    if (!allowed3(instance, "fmi3GetNumberOfEventIndicators", S_ANY, HM_ME)) return fmi3Error;
    *n = HM_NM;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    if (!allowed3(instance, "fmi3GetNumberOfContinuousStates", S_ANY, HM_ME)) return fmi3Error;
    *n = HM_NX;
    return fmi3OK;
}
