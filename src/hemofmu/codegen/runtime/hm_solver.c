/* hemofmu runtime: the solver's entry points (hm_runtime.h): initialization, the
 * algebraic equations, advancing to a communication point (the step kept past it, dense
 * output), outputs. The step itself is in hm_error_control.c, hm_stage.c, hm_events.c and
 * hm_modes.c (their jobs: hm_solver_internal.h).
 *
 * Co-simulation integrates the hybrid DAE with the 2-stage Radau IIA method (order 3,
 * L-stable, stiffly accurate), modes held fixed within a step. After each step the signed
 * guards (2 m - 1) g are checked; if one is negative the switching time is located on the
 * step's collocation polynomial by Illinois regula falsi (hm_events.c), the step is cut
 * there, the mode toggles (hm_modes.c) and the algebraics are re-solved. The step length is error-controlled between step_min and
 * step_max, on levels step_max / 2^k, and steps end on multiples of their level and on
 * events, never on communication points: a point inside a step is read off the step's
 * collocation polynomial (hm_advance), so communication points change no result unless
 * new values are set there.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "hm_solver_internal.h"

/* ---- algebraic equations at fixed t, x, m ---- */
int hm_solve_z(hm_instance *inst) {
    hm_data *d = &inst->d;
    double r[HM_ARR(HM_NZ)], jac[HM_ARR(HM_NZ * HM_NZ)];
    int piv[HM_ARR(HM_NZ)], l_start[HM_NZ + 1], u_start[HM_NZ + 1];
    int l_row[HM_ARR(HM_NZ * HM_NZ)], u_row[HM_ARR(HM_NZ * HM_NZ)];
    double l_val[HM_ARR(HM_NZ * HM_NZ)], u_val[HM_ARR(HM_NZ * HM_NZ)], inv_diag[HM_ARR(HM_NZ)];
    lu_pattern pat = {l_start, l_row, u_start, u_row, l_val, u_val, inv_diag};
    if (HM_NZ == 0) return HM_OK;
    /* the real-time mode's cap holds after initialization (the start solve is not paced) */
    const int cap = hm_realtime(d) && d->initialized ? RT_MAX_Z_NEWTON : 50;
    for (int it = 0; it < cap; it++) {
        inst->res[HM_RES_ALG_ALG] = r; inst->res[HM_RES_ALG_J] = jac;
        call_model(inst, hm_alg, d->t, d->x, d->z);
        d->counters[HM_STAT_RESIDUAL_EVALUATIONS] += 1.0;
        if (hm_lu_factor(HM_NZ, jac, piv, pat) != HM_OK) break;
        hm_lu_solve(HM_NZ, piv, pat, r);
        for (int i = 0; i < HM_NZ; i++) d->z[i] -= r[i];
        if (scaled_norm(HM_NZ, r, d->z, 1e-3 * d->tolerance) < 1.0) return HM_OK;
    }
    snprintf(inst->msg, HM_MSG, "algebraic equations (for %s) not solvable at t = %.9g s",
             HM_ALGEBRAICS, d->t);
    return HM_FAIL;
}

int hm_initialize(hm_instance *inst) {
    hm_data *d = &inst->d;
    inst->arg[HM_ARG_START_P] = d->p;
    inst->res[HM_RES_START_X0] = d->x; inst->res[HM_RES_START_Z0] = d->z;
    inst->res[HM_RES_START_D0] = d->latch;
    hm_start(inst->arg, inst->res, inst->iw, inst->w, 0);
    for (int i = 0; i < HM_NM; i++) d->m[i] = 0.0;
    d->lu_valid = 0;
    d->lu_static = 0;
    d->prev_valid = 0;
    d->ahead = 0;
    d->contraction = 1.0;
    for (int i = 0; i < HM_NM; i++) d->event_level[i] = 0.0;
    d->event_mode = 0;
    d->h_next = d->step_max;
    d->dirty = 0;
    double latch_start[HM_ARR(HM_ND)];  /* the start modes are no event: latches keep d0 */
    memcpy(latch_start, d->latch, sizeof latch_start);
    int status = hm_consistent_modes(inst);
    memcpy(d->latch, latch_start, sizeof latch_start);
    return status;
}

/* New values at a communication point: the algebraics and modes are made consistent with
 * them. The stage factorisation and the last step's polynomial (Newton's predictor) are
 * discarded, except in the real-time mode when only inputs changed: Newton started on the
 * old polynomial with the old factorisation still converges to the tolerance (simplified
 * Newton), and a refactorisation and an Euler start at every period cost more than the step
 * (docs/guide/realtime.md). */
int hm_refresh(hm_instance *inst) {
    if (!inst->d.dirty) return HM_OK;
    int keep = inst->d.dirty == HM_DIRTY_INPUTS && hm_realtime(&inst->d);
    inst->d.dirty = 0;
    if (keep) {
        double m_before[HM_ARR(HM_NM)];
        memcpy(m_before, inst->d.m, sizeof m_before);
        int status = hm_consistent_modes(inst);
        if (memcmp(m_before, inst->d.m, sizeof m_before) != 0) inst->d.prev_valid = 0;
        return status;
    }
    inst->d.lu_valid = 0;
    inst->d.prev_valid = 0;
    /* new values hold from the communication point on: start there; the switches of the
     * step kept past it are undone with it (solver.mode_switches counts the switches of the
     * trajectory delivered, not of look-ahead that a master's new inputs discard) */
    if (inst->d.ahead) inst->d.counters[HM_STAT_MODE_SWITCHES] -= inst->d.ahead_switches;
    inst->d.ahead = 0;
    return hm_consistent_modes(inst);
}

/* the point t (within the last step, which ended at ahead_t) on that step's collocation
 * polynomial, with the algebraics solved there: the communication point's values */
static int view_at(hm_instance *inst, double t) {
    hm_data *d = &inst->d;
    double xz[HM_ARR(HM_NX + HM_NZ)];
    hm_previous_polynomial(d, 1.0 - (d->ahead_t - t) / d->prev_h, xz);
    memcpy(d->x, xz, HM_NX * sizeof(double));
    memcpy(d->z, xz + HM_NX, HM_NZ * sizeof(double));
    d->t = t;
    d->last_good_t = t;
    return hm_solve_z(inst);
}

/* keep the point the last step ended at aside (d then shows a point inside that step),
 * with the modes and latches after it; d's modes and latches go back to those the step
 * was taken in */
static void keep_ahead(hm_data *d, const double *m_step, const double *latch_step,
                       double switches_before) {
    d->ahead = 1;
    d->ahead_switches = d->counters[HM_STAT_MODE_SWITCHES] - switches_before;
    d->ahead_t = d->t;
    memcpy(d->ahead_xz, d->x, HM_NX * sizeof(double));
    memcpy(d->ahead_xz + HM_NX, d->z, HM_NZ * sizeof(double));
    memcpy(d->ahead_m, d->m, sizeof d->m);
    memcpy(d->ahead_latch, d->latch, sizeof d->latch);
    memcpy(d->m, m_step, sizeof d->m);
    memcpy(d->latch, latch_step, sizeof d->latch);
}

/* go on from the point kept aside */
static void resume_ahead(hm_data *d) {
    d->ahead = 0;
    d->t = d->ahead_t;
    memcpy(d->x, d->ahead_xz, HM_NX * sizeof(double));
    memcpy(d->z, d->ahead_xz + HM_NX, HM_NZ * sizeof(double));
    memcpy(d->m, d->ahead_m, sizeof d->m);
    memcpy(d->latch, d->ahead_latch, sizeof d->latch);
}

/* Advance to the communication point t_end. Steps end on multiples of their level (so of
 * step_max) and on events, not on communication points: a step that ends past t_end is kept
 * and t_end's values are read off its collocation polynomial, with the modes and latches
 * the step was taken in (dense output, as CVODE's CV_NORMAL mode and RADAU5's CONTR5), so
 * communication points change no step. The next call continues from the step's end (and
 * its modes, if it ended at an event), unless new values were set at t_end: hm_refresh
 * then restarts from t_end's values. */
int hm_advance(hm_instance *inst, double t_end) {
    return hm_advance_to_event(inst, t_end, NULL);
}

/* hm_advance, which with `stopped` given stops early at the first event (a step that ended
 * at a guard zero, before t_end), sets *stopped and leaves d->t there */
int hm_advance_to_event(hm_instance *inst, double t_end, int *stopped) {
    hm_data *d = &inst->d;
    const double reached = 1e-12 * (1.0 + fabs(t_end));
    if (stopped) *stopped = 0;
    if (hm_realtime(d)) return hm_rt_advance(inst, t_end);
    if (hm_refresh(inst) != HM_OK) return HM_FAIL;
    if (d->ahead) {
        if (d->ahead_t - t_end >= -reached) return view_at(inst, t_end);
        int at_event = d->ahead_switches > 0.0;  /* the kept step ended at an event */
        resume_ahead(d);
        if (stopped && at_event) {
            d->last_good_t = d->t;
            *stopped = 1;
            return HM_OK;
        }
    }
    while (t_end - d->t > reached) {
        /* the next multiple of the step level clearly ahead (within 1e-6 counts as reached);
         * levels divide step_max, so steps also end on its multiples */
        double level = fmin(d->step_max, fmax(d->step_min, d->h_next));
        double grid = (floor(d->t / level + 1e-6) + 1.0) * level;
        double target = fabs(grid - t_end) <= 1e-6 * level ? t_end : grid;
        /* a step that may end past t_end: its modes and latches, for t_end */
        int past = target > t_end;
        double m_step[HM_ARR(HM_NM)], latch_step[HM_ARR(HM_ND)];
        double switches_before = d->counters[HM_STAT_MODE_SWITCHES];
        if (past) {
            memcpy(m_step, d->m, sizeof m_step);
            memcpy(latch_step, d->latch, sizeof latch_step);
        }
        double events_before = d->counters[HM_STAT_EVENTS];
        if (hm_step_once(inst, target - d->t, level) != HM_OK) return HM_FAIL;
        if (past && d->t - t_end > reached) {
            keep_ahead(d, m_step, latch_step, switches_before);
            return view_at(inst, t_end);
        }
        d->last_good_t = d->t;
        if (stopped && d->counters[HM_STAT_EVENTS] > events_before && t_end - d->t > reached) {
            *stopped = 1;
            return HM_OK;
        }
    }
    d->t = t_end;
    return HM_OK;
}

void hm_outputs(hm_instance *inst) {
    inst->res[HM_RES_OUTPUT_Y] = inst->y;
    call_model(inst, hm_output, inst->d.t, inst->d.x, inst->d.z);
}

void hm_derivatives(hm_instance *inst) {
    double alg[HM_ARR(HM_NZ)];
    inst->res[HM_RES_DAE_ODE] = inst->xdot; inst->res[HM_RES_DAE_ALG] = alg;
    call_model(inst, hm_dae, inst->d.t, inst->d.x, inst->d.z);
}

void hm_sensitivities(hm_instance *inst) {
    inst->res[HM_RES_SENS_J] = inst->sens;
    call_model(inst, hm_sens, inst->d.t, inst->d.x, inst->d.z);
}
