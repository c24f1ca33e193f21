/* hemofmu runtime: the switching rule. Mode i is consistent while its signed guard
 * (2 m_i - 1) g_i is >= 0; inconsistent modes are toggled one at a time, the most negative
 * signed guard first (the first of equal ones), the algebraics re-solved after each, until
 * all are consistent. A guard that is NaN (the model evaluated to NaN) is a failure naming
 * its mode, not a choice. solve/reference.py keeps the same rule (the two are compared on
 * every guard pattern of a table-driven model, NaN entries included, in
 * tests/codegen/test_runtime_switching.py). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "hm_solver_internal.h"

void hm_guards(hm_instance *inst, double *g) {
    inst->res[HM_RES_GUARD_G] = g;
    call_model(inst, hm_guard, inst->d.t, inst->d.x, inst->d.z);
}

/* the guards g at (t, x, z) in the instance's modes */
static void guards_at(hm_instance *inst, double t, const double *x, const double *z,
                      double *g) {
    inst->res[HM_RES_GUARD_G] = g;
    call_model(inst, hm_guard, t, x, z);
}

/* the smallest signed guard (2 m_i - 1) g_i, its index in *which if given; NaN skipped */
static double min_signed(const hm_data *d, const double *g, int *which) {
    double worst = INFINITY;
    for (int i = 0; i < HM_NM; i++) {
        double s = (2.0 * d->m[i] - 1.0) * g[i];
        if (s < worst) { worst = s; if (which) *which = i; }
    }
    return worst;
}

double hm_min_signed_guard(hm_instance *inst, double t, const double *x, const double *z,
                           int *which) {
    double g[HM_ARR(HM_NM)];
    if (HM_NM == 0) return INFINITY;
    guards_at(inst, t, x, z, g);
    return min_signed(&inst->d, g, which);
}

/* the first guard that is NaN, or -1 */
static int nan_guard(const double *g) {
    for (int i = 0; i < HM_NM; i++)
        if (isnan(g[i])) return i;
    return -1;
}

/* the latches after the modes went from m_before to d->m */
static void update_latches(hm_instance *inst, const double *m_before) {
    double latch[HM_ARR(HM_ND)];
    if (HM_ND == 0) return;
    model_args(inst, &inst->d.t, inst->d.x, inst->d.z);
    inst->arg[HM_ARG_LATCH_M_PREV] = m_before;
    inst->res[HM_RES_LATCH_D_NEXT] = latch;
    hm_latch(inst->arg, inst->res, inst->iw, inst->w, 0);
    memcpy(inst->d.latch, latch, sizeof latch);
}

int hm_consistent_modes(hm_instance *inst) {
    hm_data *d = &inst->d;
    double m_before[HM_ARR(HM_NM)];
    memcpy(m_before, d->m, sizeof m_before);
    for (int k = 0; k < 4 * HM_NM + 2; k++) {
        double g[HM_ARR(HM_NM)];
        int which = -1;
        if (hm_solve_z(inst) != HM_OK) return HM_FAIL;
        if (HM_NM) guards_at(inst, d->t, d->x, d->z, g);
        int nan = nan_guard(g);
        if (nan >= 0) {
            snprintf(inst->msg, HM_MSG, "the guard of mode %s is NaN at t = %.9g s (the model "
                     "evaluated to NaN there)", HM_MODE_NAMES[nan], d->t);
            return HM_FAIL;
        }
        if (min_signed(d, g, &which) >= 0.0) {
            update_latches(inst, m_before);
            return HM_OK;
        }
        d->m[which] = 1.0 - d->m[which];
        d->counters[HM_STAT_MODE_SWITCHES] += 1.0;
    }
    snprintf(inst->msg, HM_MSG, "no consistent valve/flow-direction modes at t = %.9g s", d->t);
    return HM_FAIL;
}
