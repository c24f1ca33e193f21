/* hemofmu runtime: the Radau IIA stage equations of one step of length h from
 * d->(t, x, z), stages in inst->stage_w: the stage Jacobian's factorisation, simplified and
 * full Newton, and the step's collocation polynomial (Newton's predictor, dense output). */
#include <math.h>
#include <string.h>

#include "hm_solver_internal.h"
#include "hm_stage_lu.h"

#define MAX_NEWTON 10
#define SLOW_RATE 0.5    /* error control: contraction that asks for a fresh factorisation */
#define RATE_FLOOR 0.03  /* error control: least contraction assumed for a first iterate */

static const double RADAU_C[HM_NSTAGE] = HM_RADAU_C;

/* The stage Jacobian is factorised in a static order of its equations and unknowns
 * (HM_SLU_GATHER, HM_SLU_SCATTER from codegen/stage_lu.py: each equation matched to an
 * unknown with a structurally nonzero diagonal, then a minimum-degree order). With pivots
 * on that diagonal the structure of the factors is the same for every mode and value, and
 * the generated hm_slu_factor / hm_slu_solve (codegen/stage_lu_c.py) are straight-line code
 * over it: `normal`'s 40 x 40 matrix takes 1005 multiply-adds to factorise and 399 to solve.
 * When a diagonal pivot is too small for threshold pivoting, the matrix goes to the
 * partial-pivoting LU of hm_lu.c. Either choice depends on the matrix only, not on the history,
 * so a restored FMU state continues bit for bit. */
static lu_pattern stage_pattern(hm_data *d) {
    lu_pattern pat = {d->l_start, d->l_row, d->u_start, d->u_row, d->l_val, d->u_val,
                      d->inv_diag};
    return pat;
}

typedef char hm_static_lu_fits[HM_SLU_NNZ_L <= HM_LU_OFF_DIAG &&
                               HM_SLU_NNZ_U <= HM_LU_OFF_DIAG ? 1 : -1];

static int factor_stage_jacobian(hm_instance *inst, double h) {
    hm_data *d = &inst->d;
    double jac[HM_SLU_NNZ_A];
    stage_args(inst, inst->stage_w, &h);
    inst->res[HM_RES_STAGE_JAC_J] = jac;
    hm_stage_jac(inst->arg, inst->res, inst->iw, inst->w, 0);
    d->counters[HM_STAT_FACTORIZATIONS] += 1.0;
    d->lu_static = hm_slu_factor(jac, d->l_val, d->u_val, d->inv_diag) == 0;
    if (d->lu_static) {
        d->lu_valid = 1;
    } else {
        memset(inst->lu_work, 0, sizeof inst->lu_work);
        for (int k = 0; k < HM_NW; k++)
            for (int q = HM_SLU_A_START[k]; q < HM_SLU_A_START[k + 1]; q++)
                inst->lu_work[HM_SLU_A_ROW[q] + k * HM_NW] = jac[HM_SLU_A_SOURCE[q]];
        d->lu_valid = hm_lu_factor(HM_NW, inst->lu_work, d->piv, stage_pattern(d)) == HM_OK;
    }
    d->lu_h = h;
    memcpy(d->lu_m, d->m, sizeof d->lu_m);
    return d->lu_valid ? HM_OK : HM_FAIL;
}

/* v := (stage Jacobian)^-1 v with the cached factorisation */
void hm_stage_matrix_solve(hm_data *d, double *v) {
    double b[HM_NW];
    for (int k = 0; k < HM_NW; k++) b[k] = v[HM_SLU_GATHER[k]];  /* equations, factorised order */
    if (d->lu_static) hm_slu_solve(d->l_val, d->u_val, d->inv_diag, b);
    else hm_lu_solve(HM_NW, d->piv, stage_pattern(d), b);
    for (int k = 0; k < HM_NW; k++) v[HM_SLU_SCATTER[k]] = b[k];  /* unknowns, stage order */
}

/* simplified Newton keeps a factorisation made for a step within 20 % of this one (it then
 * contracts a little slower) and for the same modes */
static int lu_usable(const hm_data *d, double h) {
    return d->lu_valid && fabs(h - d->lu_h) <= 0.2 * d->lu_h &&
           memcmp(d->lu_m, d->m, sizeof d->lu_m) == 0;
}

/* Simplified Newton with the cached factorisation; when it converges slowly it switches
 * to full Newton (a fresh factorisation at every iterate) for the rest of the solve, and
 * gives up when full Newton has diverged twice (the caller halves the step: the iterates
 * of a step too long for a new mode oscillated for all 20 iterations, each refactorised;
 * giving up at the first divergence halved steps that would have converged).
 * Converged when the last update is below the Newton tolerance (scaled by 1 + |w|).
 * With error control on, also when the remaining Newton error, estimated from the
 * contraction rate theta as theta / (1 - theta) ||dw|| (Hairer & Wanner, Solving ODEs II,
 * IV.8, eq. 8.10-8.11, RADAU5's test), is below the Newton tolerance; a first iterate is
 * judged with the last solve's rate, at least RATE_FLOOR (the last rate alone, often
 * 1e-8 after a fresh factorisation, accepted first iterates that raised the beat-start
 * error 100x). Tied to the error tolerance (RADAU5's kappa 0.03) the test left 1.8e-5
 * (`normal`) and 4.8e-5 (`lvad`) beat-start errors, above the 1e-5 aimed at. With error
 * control on, a slow contraction (above SLOW_RATE, not 0.25) first refreshes the
 * factorisation once and only then switches to full Newton. In the real-time mode the solve
 * stops after RT_MAX_NEWTON iterations with at most RT_MAX_FACTORIZATIONS factorisations
 * (a slow contraction refreshes it, never full Newton; an iterate that did not halve the
 * last update takes half of its own, which breaks the 2-cycles Newton falls into at the
 * ventricle's kR kink); a solve stopped there is kept, and
 * counted as a bound hit, if its last update was below RT_ACCEPT_ERR tolerances; else it
 * fails with the iterate of the smallest update in inst->stage_w, that update in
 * inst->rt_best_err (hm_step_once's last resort). */
int hm_newton_stages(hm_instance *inst, double h) {
    hm_data *d = &inst->d;
    double *w = inst->stage_w, *r = inst->stage_r, best[HM_NW];
    double previous = INFINITY, err = INFINITY;
    inst->rt_best_err = INFINITY;
    int full = 0, refresh = 0, fresh = 0, diverging = 0, factorizations = 0;
    int controlled = hm_error_controlled(d), rt = hm_realtime(d);
    for (int it = 0; it < (rt ? RT_MAX_NEWTON : 2 * MAX_NEWTON); it++) {
        if (full || refresh || !lu_usable(d, h)) {
            if (factor_stage_jacobian(inst, h) != HM_OK) return HM_FAIL;
            fresh = 1;
            refresh = 0;
            factorizations++;
        }
        stage_args(inst, w, &h);
        inst->res[HM_RES_STAGE_R] = r;
        hm_stage(inst->arg, inst->res, inst->iw, inst->w, 0);
        d->counters[HM_STAT_RESIDUAL_EVALUATIONS] += 1.0;
        hm_stage_matrix_solve(d, r);
        for (int i = 0; i < HM_NW; i++) w[i] -= r[i];
        d->counters[HM_STAT_NEWTON_ITERATIONS] += 1.0;
        err = scaled_norm(HM_NW, r, w, d->tolerance);
        if (err < 1.0) return HM_OK;
        if (!isfinite(err)) break;
        if (rt && err < inst->rt_best_err) {
            inst->rt_best_err = err;
            memcpy(best, w, sizeof best);
        }
        if (controlled) {
            double rate = it > 0 ? err / previous : fmax(d->contraction, RATE_FLOOR);
            if (it > 0) d->contraction = rate;
            if (rate < 0.9 && rate / (1.0 - rate) * err <= 1.0) return HM_OK;
        }
        if (full && err > previous && ++diverging == 2) return HM_FAIL;
        if (rt) {
            if (err > 0.25 * previous && factorizations < RT_MAX_FACTORIZATIONS) refresh = 1;
            if (err > 0.5 * previous)  /* not contracting (a kink's 2-cycle): half the update */
                for (int i = 0; i < HM_NW; i++) w[i] += 0.5 * r[i];
        } else if (err > (controlled ? SLOW_RATE : 0.25) * previous) {
            if (controlled && !fresh) refresh = 1;
            else full = 1;
        }
        previous = err;
    }
    if (rt && err < RT_ACCEPT_ERR) {
        hm_bound_hit(d);
        return HM_OK;
    }
    if (rt && isfinite(inst->rt_best_err)) memcpy(w, best, sizeof best);
    return HM_FAIL;  /* not converged, or not finite */
}

/* value at theta (in units of the last step) of the last step's collocation polynomial
 * through (0, start), (c1, stage 1), (1, stage 2), for unknown i of a stage vector */
static void lagrange(double th, double *l) {
    double c1 = RADAU_C[0];
    l[0] = (th - c1) * (th - 1.0) / c1;
    l[1] = th * (th - 1.0) / (c1 * (c1 - 1.0));
    l[2] = th * (th - c1) / (1.0 - c1);
}

/* [x; z] at theta (in units of the last step, 0 at its start) on the last step's
 * collocation polynomial */
void hm_previous_polynomial(const hm_data *d, double th, double *out) {
    const int n = HM_NX + HM_NZ;
    double l[3];
    lagrange(th, l);
    for (int i = 0; i < n; i++)
        out[i] = l[0] * d->prev_start[i] + l[1] * d->prev_w[i] + l[2] * d->prev_w[n + i];
}

/* the last step's collocation polynomial predicts the stages of a step of length h: there
 * is a usable last step (not after a start, an event, new values) and h is not much longer */
int hm_polynomial_predicts(const hm_data *d, double h) {
    return d->prev_valid && h <= 4.0 * d->prev_h;
}

/* Newton start: the last step's collocation polynomial extrapolated to the new stage times,
 * or, when it does not predict them, the explicit Euler line x0 + c h x'(0) with the
 * algebraics held */
static void initial_stages(hm_instance *inst, double h, const double *slope) {
    const int n = HM_NX + HM_NZ;
    hm_data *d = &inst->d;
    int polynomial = hm_polynomial_predicts(d, h);
    for (int k = 0; k < HM_NSTAGE; k++) {
        double *stage = inst->stage_w + k * n;
        if (polynomial) {
            hm_previous_polynomial(d, 1.0 + RADAU_C[k] * h / d->prev_h, stage);
        } else {
            for (int i = 0; i < HM_NX; i++) stage[i] = d->x[i] + RADAU_C[k] * h * slope[i];
            memcpy(stage + HM_NX, d->z, HM_NZ * sizeof(double));
        }
    }
}

/* stage solve from the current point with length h; on success the end point is in the
 * last stage of inst->stage_w */
int hm_try_step(hm_instance *inst, double h) {
    initial_stages(inst, h, inst->slope);
    return hm_newton_stages(inst, h);
}

const double *hm_end_x(const hm_instance *inst) {
    return inst->stage_w + (HM_NSTAGE - 1) * (HM_NX + HM_NZ);
}

/* [x; z] at theta (in units of h) on the collocation polynomial of a step from the
 * current point with stages w */
void hm_polynomial_point(const hm_instance *inst, const double *w, double th, double *out) {
    const int n = HM_NX + HM_NZ;
    double l[3];
    lagrange(th, l);
    for (int i = 0; i < HM_NX; i++) out[i] = l[0] * inst->d.x[i] + l[1] * w[i] + l[2] * w[n + i];
    for (int i = 0; i < HM_NZ; i++)
        out[HM_NX + i] = l[0] * inst->d.z[i] + l[1] * w[HM_NX + i] + l[2] * w[n + HM_NX + i];
}

/* the stages of a step of length h from the current point, predicted on the polynomial of
 * stages w of a step of length h_w from the same point */
void hm_stages_on_polynomial(hm_instance *inst, const double *w, double h_w, double h) {
    const int n = HM_NX + HM_NZ;
    for (int k = 0; k < HM_NSTAGE; k++)
        hm_polynomial_point(inst, w, RADAU_C[k] * h / h_w, inst->stage_w + k * n);
}
