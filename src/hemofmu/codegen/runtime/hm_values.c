/* hemofmu runtime: the variables' values, shared by the FMI 2.0 and 3.0 layers - start
 * values, where a value reference is held, the checks of a set call (bounds, fixed
 * parameters, step bounds, parameter constraints; nothing changes unless all pass), and
 * the rows and columns of the directional derivatives.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "hm_runtime.h"

void hm_set_defaults(hm_instance *inst) {
    memset(&inst->d, 0, sizeof inst->d);
    memcpy(inst->d.p, HM_P_START, sizeof(double) * HM_NP);
    if (HM_NU) memcpy(inst->d.u, HM_U_START, sizeof(double) * HM_NU);
#define HM_SET_DEFAULT(field, vr, start) inst->d.field = start;
    HM_SOLVER_SETTINGS(HM_SET_DEFAULT)
#undef HM_SET_DEFAULT
    inst->d.dirty = HM_DIRTY_ALL;
}

void hm_name_changed(hm_instance *inst) {
    size_t len = strlen(inst->msg);
    const char *sep = "; parameters changed since the last good point:";
    for (int k = 0; k < HM_NP && len + 1 < HM_MSG; k++) {
        if (!inst->p_changed[k]) continue;
        len += (size_t)snprintf(inst->msg + len, HM_MSG - len, "%s %s = %g", sep,
                                HM_VR_NAMES[HM_VR_P + k], inst->d.p[k]);
        sep = ",";
    }
}

void hm_mark_good(hm_instance *inst) {
    memset(inst->p_changed, 0, sizeof inst->p_changed);
}

/* where a settable variable (parameter, solver setting, input: r < HM_VR_Y) is held */
static double *settable(hm_data *d, unsigned r) {
    if (r < HM_VR_SOLVER) return &d->p[r - HM_VR_P];
#define HM_SETTING_SLOT(field, vr, start) if (r == vr) return &d->field;
    HM_SOLVER_SETTINGS(HM_SETTING_SLOT)
#undef HM_SETTING_SLOT
    return &d->u[r - HM_VR_U];
}

int hm_get_value(hm_instance *inst, unsigned r, double *value) {
    if (r < HM_VR_Y) *value = *settable(&inst->d, r);
    else if (r < HM_VR_X) *value = inst->y[r - HM_VR_Y];
    else if (r < HM_VR_DX) *value = inst->d.x[r - HM_VR_X];
    else if (r < HM_VR_STATS) *value = inst->xdot[r - HM_VR_DX];
    else if (r < HM_VR_END) *value = inst->d.counters[r - HM_VR_STATS];
    else return HM_FAIL;
    return HM_OK;
}

static int parameter_error(hm_instance *inst, const char *fn, unsigned r, double v,
                           int running, int continuous) {
    const char *name = HM_VR_NAMES[r];
    int k = (int)(r - HM_VR_P);
    if (HM_P_POSITIVE[k] && !(v > 0.0))
        snprintf(inst->msg, HM_MSG, "%s: %s = %g must be > 0", fn, name, v);
    else if (v > HM_P_MAX[k])
        snprintf(inst->msg, HM_MSG, "%s: %s = %g exceeds its maximum %g", fn, name, v,
                 HM_P_MAX[k]);
    else if (v < HM_P_MIN[k])
        snprintf(inst->msg, HM_MSG, "%s: %s = %g is below its minimum %g", fn, name, v,
                 HM_P_MIN[k]);
    else if (!HM_P_TUNABLE[k] && running)
        snprintf(inst->msg, HM_MSG, "%s: %s is fixed after initialization", fn, name);
    else if (continuous)
        snprintf(inst->msg, HM_MSG, "%s: %s is a parameter: set it in event mode, "
                 "not in continuous-time mode", fn, name);
    else
        return HM_OK;
    return HM_FAIL;
}

static int check_value(hm_instance *inst, const char *fn, unsigned r, double v, int running,
                       int continuous) {
    const char *name = r < HM_VR_END ? HM_VR_NAMES[r] : "?";
    if (!isfinite(v)) {
        snprintf(inst->msg, HM_MSG, "%s: %s = %g is not finite", fn, name, v);
        return HM_FAIL;
    }
    if (r < HM_VR_SOLVER) return parameter_error(inst, fn, r, v, running, continuous);
    if (r == HM_VR_REALTIME) {
        if (!(v == 0.0 || v == 1.0) || running) {
            snprintf(inst->msg, HM_MSG, "%s: %s must be 0 or 1 and set before "
                     "initialization ends", fn, name);
            return HM_FAIL;
        }
        return HM_OK;
    }
    if (r >= HM_VR_SOLVER && r < HM_VR_U) {
        if (!(v > 0.0) || running) {
            snprintf(inst->msg, HM_MSG, "%s: %s must be > 0 and set before "
                     "initialization ends", fn, name);
            return HM_FAIL;
        }
        return HM_OK;
    }
    if (r >= HM_VR_U && r < HM_VR_Y) return HM_OK;
    snprintf(inst->msg, HM_MSG, "%s: %s (value reference %u) cannot be set", fn, name, r);
    return HM_FAIL;
}

int hm_set_values(hm_instance *inst, const char *fn, const unsigned vr[], size_t n,
                  const double value[], int running, int continuous) {
    double trial[HM_ARR(HM_NP)], g[HM_ARR(HM_NCONSTRAINT)];
    /* the step bounds (codegen/variables.py STEP_BOUNDS) as they would be after the call */
    double low = *settable(&inst->d, HM_VR_BOUND_LOW);
    double high = *settable(&inst->d, HM_VR_BOUND_HIGH);
    memcpy(trial, inst->d.p, sizeof trial);
    for (size_t i = 0; i < n; i++) {
        if (check_value(inst, fn, vr[i], value[i], running, continuous) != HM_OK)
            return HM_FAIL;  /* nothing was changed */
        if (vr[i] < HM_VR_SOLVER) trial[vr[i] - HM_VR_P] = value[i];
        else if (vr[i] == HM_VR_BOUND_LOW) low = value[i];
        else if (vr[i] == HM_VR_BOUND_HIGH) high = value[i];
    }
    if (low > high) {
        snprintf(inst->msg, HM_MSG, "%s: %s = %g exceeds %s = %g", fn,
                 HM_VR_NAMES[HM_VR_BOUND_LOW], low, HM_VR_NAMES[HM_VR_BOUND_HIGH], high);
        return HM_FAIL;
    }
    inst->arg[HM_ARG_CONSTRAINT_P] = trial;
    inst->res[HM_RES_CONSTRAINT_G] = g;
    hm_constraint(inst->arg, inst->res, inst->iw, inst->w, 0);
    for (int k = 0; k < HM_NCONSTRAINT; k++)
        if (!(g[k] > 0.0)) {
            snprintf(inst->msg, HM_MSG, "%s: %s", fn, HM_CONSTRAINT_MSGS[k]);
            return HM_FAIL;
        }
    /* a value set again unchanged (masters often set every input at every communication
     * point) leaves the solver's state alone: the step taken past the point, the factors */
    for (size_t i = 0; i < n; i++) {
        unsigned r = vr[i];
        double *slot = settable(&inst->d, r);
        if (*slot == value[i]) continue;
        if (r < HM_VR_SOLVER) inst->p_changed[r - HM_VR_P] = 1;
        *slot = value[i];
        /* inputs alone keep the real-time mode's factorisation and predictor (hm_refresh) */
        int input = r >= HM_VR_U && r < HM_VR_Y;
        if (!input) inst->d.dirty = HM_DIRTY_ALL;
        else if (!inst->d.dirty) inst->d.dirty = HM_DIRTY_INPUTS;
    }
    return HM_OK;
}

int hm_unknown_row(unsigned r) {
    if (r >= HM_VR_Y && r < HM_VR_X) return (int)(r - HM_VR_Y);
    if (r >= HM_VR_DX && r < HM_VR_STATS) return HM_NY + (int)(r - HM_VR_DX);
    return -1;
}

int hm_known_col(unsigned r) {
    if (r >= HM_VR_X && r < HM_VR_DX) return (int)(r - HM_VR_X);
    if (r >= HM_VR_U && r < HM_VR_Y) return HM_NX + (int)(r - HM_VR_U);
    return -1;
}
