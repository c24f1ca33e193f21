/* hemofmu runtime: error control. One accepted step: the local error estimate, the step
 * levels step_max / 2^k with hysteresis, the step after an event, retries of a rejected or
 * failed step. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "hm_solver_internal.h"

#define MAX_HALVINGS 12
#define MAX_DIPS 4      /* retries of one step shortened to a guard's interior dip */
#define SAFETY 0.9
#define FACTOR_MIN 0.2
#define FACTOR_MAX 4.0
#define GROW_ERR 0.05    /* error control: a level grows only below this error ... */
#define KEEP_ERR 1.0     /* ... and is kept up to this one (hysteresis) */

/* each state's typical magnitude in its unit: the absolute part of its error scale */
static const double X_TYPICAL[HM_ARR(HM_NX)] = HM_X_TYPICAL;

/* The local error estimate of the converged stages, in units of the error tolerance: the
 * difference to the embedded order-2 solution x0 + h (f0 + b1 f1 + b2 f2) with an explicit
 * first node (Hairer & Wanner, Solving ODEs II, IV.8, eq. 8.19, here for 2 stages; the
 * weights make it exact for linear x). With f_i h = (A^-1 Z)_i, Z_i = X_i - x0, it is
 * h f0 - 9/2 Z1 + 1/2 Z2. It needs no earlier step, so it holds right after a start or an
 * event. It is filtered through the stage iteration matrix (I - h A J, the last
 * factorisation) so that stiff components, which the L-stable method damps, do not shrink
 * the step (Shampine's filter, as RADAU5's (I - h gamma0 J)^-1). State i is scaled by
 * error_tolerance (X_TYPICAL[i] + |x_i|), RADAU5's atol + rtol |x| with atol the state's
 * typical magnitude times the tolerance. */
static double step_error(hm_instance *inst, double h) {
    const double *slope = inst->slope;
    const int n = HM_NX + HM_NZ;
    hm_data *d = &inst->d;
    const double *w = inst->stage_w;
    double e[HM_NW], worst = 0.0;
    for (int i = 0; i < n; i++) {
        double diff = i < HM_NX ? h * slope[i] - 4.5 * (w[i] - d->x[i]) +
                                  0.5 * (w[n + i] - d->x[i]) : 0.0;
        e[i] = diff;
        e[n + i] = diff;
    }
    hm_stage_matrix_solve(d, e);
    for (int k = 0; k < HM_NSTAGE; k++)
        for (int i = 0; i < HM_NX; i++) {
            double q = fabs(e[k * n + i]) /
                       (d->error_tolerance * (X_TYPICAL[i] + fabs(w[n + i])));
            if (!(q <= worst)) worst = q;  /* also catches NaN */
        }
    return worst;
}

static void accept(hm_instance *inst, double h) {
    const double *w = hm_end_x(inst);
    hm_data *d = &inst->d;
    memcpy(d->prev_start, d->x, HM_NX * sizeof(double));
    memcpy(d->prev_start + HM_NX, d->z, HM_NZ * sizeof(double));
    memcpy(d->prev_w, inst->stage_w, sizeof d->prev_w);
    d->prev_h = h;
    d->prev_valid = 1;
    memcpy(inst->d.x, w, HM_NX * sizeof(double));
    memcpy(inst->d.z, w + HM_NX, HM_NZ * sizeof(double));
    inst->d.t += h;
    inst->d.counters[HM_STAT_STEPS] += 1.0;
}

/* The step-size controller: desired h_new = h clamp(SAFETY err^(-1/3), FACTOR_MIN,
 * FACTOR_MAX) for the order-2 estimate (err ~ h^3), rounded down to a level
 * step_max / 2^k (at least step_min). Levels keep the step, and so its factorisation,
 * unchanged while the error allows it, and their steps end on multiples of step_max.
 * Hysteresis: a level with an error in (GROW_ERR, KEEP_ERR] is kept (a level's error
 * changes 8x between levels; without it steps doubled at 0.09 and halved at 0.73, each
 * change a factorisation). */
static double step_level(const hm_data *d, double h, double err) {
    if (err > GROW_ERR && err <= KEEP_ERR) return h;
    double factor = err > 0.0 ? SAFETY * pow(err, -1.0 / 3.0) : FACTOR_MAX;
    double desired = h * fmin(FACTOR_MAX, fmax(FACTOR_MIN, factor));
    double level = d->step_max;
    while (level > desired && 0.5 * level >= d->step_min) level *= 0.5;
    return fmax(d->step_min, level);
}

/* The first step after an event starts at the level proposed after the first step after
 * the last event of the same mode (the first mode that toggled), if there was one. The
 * transient after a valve event sets the step there, and the level from before the event
 * was rejected once or twice (an error of about 300 at 8 ms, 8 at 1.25 ms in `normal`),
 * each rejection a factorisation and a Newton solve. */
static void start_after_event(hm_data *d, const double *m_before) {
    d->event_mode = 0;
    for (int i = 0; i < HM_NM && !d->event_mode; i++)
        if (d->m[i] != m_before[i]) d->event_mode = i + 1;
    if (d->event_mode && d->event_level[d->event_mode - 1] > 0.0)
        d->h_next = d->event_level[d->event_mode - 1];
}

/* one accepted step of length h, cut at the first guard zero (also one between the step's
 * ends, hm_guard_dip: the step is shortened to it first), retried shorter while the
 * error estimate of the (cut) step exceeds the tolerance (down to step_min) or Newton
 * fails (halved, down to any length). `level` is the controller's step, of which h may
 * be a part. In the real-time mode a step is halved only RT_MAX_HALVINGS times per doStep
 * (each a bound hit; after them the best Newton iterate is taken if its update is below
 * RT_LAST_RESORT_ERR, also a bound hit), never for its error, at most RT_MAX_DIPS dips are
 * looked for, and once
 * the doStep's RT_MAX_EVENTS events are located a crossing guard switches its mode at the
 * step's end (a bound hit). */
int hm_step_once(hm_instance *inst, double h, double level) {
    hm_data *d = &inst->d;
    double alg[HM_ARR(HM_NZ)];
    int rt = hm_realtime(d), controlled = hm_error_controlled(d);
    int halvings = 0, dips = 0, max_halvings = rt ? inst->rt_halvings_left : MAX_HALVINGS;
    int max_dips = rt ? (inst->rt_events_left > 0 ? RT_MAX_DIPS : 0) : MAX_DIPS;
    /* x'(0): for the error estimate and the Euler start (h only shrinks in the loop below,
     * so a polynomial that predicts the first try predicts every retry); fixed steps
     * skipped it at 7 % of their instructions */
    if (controlled || !hm_polynomial_predicts(d, h)) {
        inst->res[HM_RES_DAE_ODE] = inst->slope; inst->res[HM_RES_DAE_ALG] = alg;
        call_model(inst, hm_dae, d->t, d->x, d->z);
    }
    for (;;) {
        if (hm_try_step(inst, h) != HM_OK) {
            if (rt && halvings >= max_halvings && inst->rt_best_err < RT_LAST_RESORT_ERR) {
                hm_bound_hit(d);  /* the last resort: the best iterate, reported */
                accept(inst, h);
                d->prev_valid = 0;
                return hm_consistent_modes(inst);
            }
            if (++halvings > max_halvings) break;
            h *= 0.5;
            if (rt) {  /* one of the doStep's few halvings: its rest keeps the shorter step */
                inst->rt_halvings_left--;
                inst->rt_step_cap = fmin(inst->rt_step_cap, h);
                hm_bound_hit(d);
            }
            level = fmin(level, h);
            continue;
        }
        /* a step that crosses a guard is first cut at the zero: the estimate of a step
         * across the kink rejected it at about one step per event */
        double step = h;
        int event = hm_end_guard(inst, h) < 0.0;
        /* a guard that dips below zero inside the step and comes back (no sign change at
         * its ends): the step is retried to the first interior point where it is negative,
         * whose end then crosses and is cut at the zero */
        if (!event && dips < max_dips) {
            double th = hm_guard_dip(inst, h);
            if (th < 1.0) {
                dips++;
                if (rt) inst->rt_events_left--;  /* a dip ends the step early, as an event */
                h *= th;
                continue;
            }
        }
        if (event && rt && inst->rt_events_left <= 0) {
            hm_bound_hit(d);  /* the switch is taken at the step's end, unlocated */
            accept(inst, step);
            d->prev_valid = 0;
            return hm_consistent_modes(inst);
        }
        if (event && hm_locate_event(inst, h, &step) != HM_OK) {
            if (++halvings > max_halvings) break;
            h *= 0.5;
            level = fmin(level, h);
            continue;
        }
        /* fixed steps (step_min = step_max) need no estimate */
        double err = controlled ? step_error(inst, step) : 0.0;
        if (err > 1.0 && step > d->step_min * (1.0 + 1e-6)) {
            d->counters[HM_STAT_REJECTED_STEPS] += 1.0;
            level = fmin(step_level(d, step, err), 0.5 * level);
            h = fmin(h, level);
            continue;
        }
        /* a partial step (to an event or a communication point) says little about the level */
        d->h_next = step < 0.5 * level ? level
                                       : step_level(d, level, err * pow(level / step, 3.0));
        if (event) {
            accept(inst, step);
            d->counters[HM_STAT_EVENTS] += 1.0;
            if (rt) inst->rt_events_left--;
            d->prev_valid = 0;
            double m_before[HM_ARR(HM_NM)];
            memcpy(m_before, d->m, sizeof m_before);
            int status = hm_consistent_modes(inst);
            if (controlled) start_after_event(d, m_before);
            return status;
        }
        if (d->event_mode) d->event_level[d->event_mode - 1] = d->h_next;
        d->event_mode = 0;
        accept(inst, h);
        return HM_OK;
    }
    if (rt)
        snprintf(inst->msg, HM_MSG, "real-time step: Newton did not converge within %d "
                 "iterations at t = %.9g s (step %.3g s, after the doStep's %d halvings)",
                 RT_MAX_NEWTON, d->t, h, RT_MAX_HALVINGS);
    else
        snprintf(inst->msg, HM_MSG, "Newton did not converge at t = %.9g s even with step "
                 "%.3g s", d->t, h);
    return HM_FAIL;
}
