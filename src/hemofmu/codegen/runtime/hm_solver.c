/* hemofmu runtime: Newton, LU, the Radau IIA step and event location.
 *
 * Co-simulation integrates the hybrid DAE with the 2-stage Radau IIA method (order 3,
 * L-stable, stiffly accurate), modes held fixed within a step. After each step the signed
 * guards (2 m - 1) g are checked; if one is negative the switching time is located by
 * Illinois regula falsi on the step length (each trial a full Newton solve, the first
 * trial from the collocation polynomial), the step is cut there, the mode toggles and
 * the algebraics are re-solved. The step length is error-controlled between step_min and
 * step_max, on levels step_max / 2^k, and steps end on multiples of their level and on
 * events, never on communication points: a point inside a step is read off the step's
 * collocation polynomial (hm_advance), so communication points change no result unless
 * new values are set there.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "hm_runtime.h"
#include "hm_stage_lu.h"

#define MAX_NEWTON 10
#define MAX_HALVINGS 12
#define EVENT_TIME_TOL 1e-10
#define SAFETY 0.9
#define FACTOR_MIN 0.2
#define FACTOR_MAX 4.0
#define SLOW_RATE 0.5    /* error control: contraction that asks for a fresh factorisation */
#define RATE_FLOOR 0.03  /* error control: least contraction assumed for a first iterate */
#define GROW_ERR 0.05    /* error control: a level grows only below this error ... */
#define KEEP_ERR 1.0     /* ... and is kept up to this one (hysteresis) */

static const double RADAU_C[HM_NSTAGE] = HM_RADAU_C;
/* each state's typical magnitude in its unit: the absolute part of its error scale */
static const double X_TYPICAL[HM_ARR(HM_NX)] = HM_X_TYPICAL;
/* the predictor and the dense output below are the 2-stage collocation polynomial */
typedef char hm_two_stages[HM_NSTAGE == 2 ? 1 : -1];

/* ---- LU with partial pivoting, column-major, skipping the zeros of sparse matrices ---- */
typedef struct {
    int *l_start, *l_row, *u_start, *u_row;
    double *l_val, *u_val, *inv_diag;
} lu_pattern;

/* the factors' nonzeros column by column, values stored contiguously (compressed sparse
 * columns) with the reciprocal diagonal, so that a solve touches only them */
static void record_pattern(int n, const double *a, lu_pattern pat) {
    int nl = 0, nu = 0;
    for (int k = 0; k < n; k++) {
        pat.l_start[k] = nl;
        pat.u_start[k] = nu;
        for (int i = k + 1; i < n; i++)
            if (a[i + k * n] != 0.0) { pat.l_val[nl] = a[i + k * n]; pat.l_row[nl++] = i; }
        for (int i = 0; i < k; i++)
            if (a[i + k * n] != 0.0) { pat.u_val[nu] = a[i + k * n]; pat.u_row[nu++] = i; }
        pat.inv_diag[k] = 1.0 / a[k + k * n];
    }
    pat.l_start[n] = nl;
    pat.u_start[n] = nu;
}

static int lu_factor(int n, double *a, int *piv, lu_pattern pat) {
    int *rows = pat.l_row;  /* scratch for the current column's nonzero rows */
    for (int k = 0; k < n; k++) {
        int p = k;
        double best = fabs(a[k + k * n]);
        for (int i = k + 1; i < n; i++)
            if (fabs(a[i + k * n]) > best) { best = fabs(a[i + k * n]); p = i; }
        piv[k] = p;
        if (best == 0.0 || !isfinite(best)) return HM_FAIL;
        if (p != k)
            for (int j = 0; j < n; j++) {
                double tmp = a[k + j * n]; a[k + j * n] = a[p + j * n]; a[p + j * n] = tmp;
            }
        double inv = 1.0 / a[k + k * n];
        int count = 0;
        for (int i = k + 1; i < n; i++)
            if (a[i + k * n] != 0.0) { a[i + k * n] *= inv; rows[count++] = i; }
        for (int j = k + 1; j < n; j++) {
            double f = a[k + j * n];
            if (f != 0.0)
                for (int q = 0; q < count; q++) a[rows[q] + j * n] -= a[rows[q] + k * n] * f;
        }
    }
    record_pattern(n, a, pat);
    return HM_OK;
}

static void lu_solve(int n, const int *piv, lu_pattern pat, double *b) {
    for (int k = 0; k < n; k++)  /* rows were swapped whole: permute b first (LAPACK getrs) */
        if (piv[k] != k) { double tmp = b[k]; b[k] = b[piv[k]]; b[piv[k]] = tmp; }
    for (int k = 0; k < n; k++) {
        double bk = b[k];
        if (bk != 0.0)
            for (int q = pat.l_start[k]; q < pat.l_start[k + 1]; q++)
                b[pat.l_row[q]] -= pat.l_val[q] * bk;
    }
    for (int k = n - 1; k >= 0; k--) {
        b[k] *= pat.inv_diag[k];
        double bk = b[k];
        if (bk != 0.0)
            for (int q = pat.u_start[k]; q < pat.u_start[k + 1]; q++)
                b[pat.u_row[q]] -= pat.u_val[q] * bk;
    }
}

/* ---- CasADi calls: args (t, x, z, u, p, m, d); functions without d ignore it ---- */
typedef int (*casadi_fn)(const double **, double **, long long int *, double *, int);

static void model_args(hm_instance *inst, const double *t, const double *x, const double *z) {
    inst->arg[0] = t; inst->arg[1] = x; inst->arg[2] = z;
    inst->arg[3] = inst->d.u; inst->arg[4] = inst->d.p; inst->arg[5] = inst->d.m;
    inst->arg[6] = inst->d.latch;
}

static void call_model(hm_instance *inst, casadi_fn f, double t, const double *x,
                       const double *z, double *out0, double *out1) {
    model_args(inst, &t, x, z);
    inst->res[0] = out0; inst->res[1] = out1;
    f(inst->arg, inst->res, inst->iw, inst->w, 0);
}

static double scaled_norm(int n, const double *dx, const double *x, double tol) {
    double worst = 0.0;
    for (int i = 0; i < n; i++) {
        double e = fabs(dx[i]) / (tol * (1.0 + fabs(x[i])));
        if (!(e <= worst)) worst = e;  /* also catches NaN */
    }
    return worst;
}

/* ---- algebraic equations at fixed t, x, m ---- */
int hm_solve_z(hm_instance *inst) {
    hm_data *d = &inst->d;
    double r[HM_ARR(HM_NZ)], jac[HM_ARR(HM_NZ * HM_NZ)];
    int piv[HM_ARR(HM_NZ)], l_start[HM_NZ + 1], u_start[HM_NZ + 1];
    int l_row[HM_ARR(HM_NZ * HM_NZ)], u_row[HM_ARR(HM_NZ * HM_NZ)];
    double l_val[HM_ARR(HM_NZ * HM_NZ)], u_val[HM_ARR(HM_NZ * HM_NZ)], inv_diag[HM_ARR(HM_NZ)];
    lu_pattern pat = {l_start, l_row, u_start, u_row, l_val, u_val, inv_diag};
    if (HM_NZ == 0) return HM_OK;
    for (int it = 0; it < 50; it++) {
        call_model(inst, hm_alg, d->t, d->x, d->z, r, jac);
        d->counters[HM_STAT_RESIDUAL_EVALUATIONS] += 1.0;
        if (lu_factor(HM_NZ, jac, piv, pat) != HM_OK) break;
        lu_solve(HM_NZ, piv, pat, r);
        for (int i = 0; i < HM_NZ; i++) d->z[i] -= r[i];
        if (scaled_norm(HM_NZ, r, d->z, 1e-3 * d->tolerance) < 1.0) return HM_OK;
    }
    snprintf(inst->msg, HM_MSG, "algebraic equations (for %s) not solvable at t = %.9g s",
             HM_ALGEBRAICS, d->t);
    return HM_FAIL;
}

void hm_guards(hm_instance *inst, double *g) {
    call_model(inst, hm_guard, inst->d.t, inst->d.x, inst->d.z, g, NULL);
}

static double min_signed_guard(hm_instance *inst, double t, const double *x, const double *z,
                               int *which) {
    double g[HM_ARR(HM_NM)], worst = INFINITY;
    if (HM_NM == 0) return worst;
    call_model(inst, hm_guard, t, x, z, g, NULL);
    for (int i = 0; i < HM_NM; i++) {
        double s = (2.0 * inst->d.m[i] - 1.0) * g[i];
        if (s < worst) { worst = s; if (which) *which = i; }
    }
    return worst;
}

/* the latches after the modes went from m_before to d->m */
static void update_latches(hm_instance *inst, const double *m_before) {
    double latch[HM_ARR(HM_ND)];
    if (HM_ND == 0) return;
    model_args(inst, &inst->d.t, inst->d.x, inst->d.z);
    inst->arg[7] = m_before;
    inst->res[0] = latch;
    hm_latch(inst->arg, inst->res, inst->iw, inst->w, 0);
    memcpy(inst->d.latch, latch, sizeof latch);
}

int hm_consistent_modes(hm_instance *inst) {
    hm_data *d = &inst->d;
    double m_before[HM_ARR(HM_NM)];
    memcpy(m_before, d->m, sizeof m_before);
    for (int k = 0; k < 4 * HM_NM + 2; k++) {
        int which = -1;
        if (hm_solve_z(inst) != HM_OK) return HM_FAIL;
        if (min_signed_guard(inst, d->t, d->x, d->z, &which) >= 0.0) {
            update_latches(inst, m_before);
            return HM_OK;
        }
        d->m[which] = 1.0 - d->m[which];
        d->counters[HM_STAT_MODE_SWITCHES] += 1.0;
    }
    snprintf(inst->msg, HM_MSG, "no consistent valve/flow-direction modes at t = %.9g s", d->t);
    return HM_FAIL;
}

int hm_initialize(hm_instance *inst) {
    hm_data *d = &inst->d;
    inst->arg[0] = d->p;
    inst->res[0] = d->x; inst->res[1] = d->z; inst->res[2] = d->latch;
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

int hm_refresh(hm_instance *inst) {
    if (!inst->d.dirty) return HM_OK;
    inst->d.dirty = 0;
    inst->d.lu_valid = 0;
    inst->d.prev_valid = 0;
    inst->d.ahead = 0;  /* new values hold from the communication point on: start there */
    return hm_consistent_modes(inst);
}

/* ---- one Radau IIA step of length h from d->(t, x, z); stages into inst->stage_w ---- */

/* The stage Jacobian is factorised in a static order of its equations and unknowns
 * (HM_SLU_GATHER, HM_SLU_SCATTER from codegen/stage_lu.py: each equation matched to an
 * unknown with a structurally nonzero diagonal, then a minimum-degree order). With pivots
 * on that diagonal the structure of the factors is the same for every mode and value, and
 * the generated hm_slu_factor / hm_slu_solve (codegen/stage_lu_c.py) are straight-line code
 * over it: `normal`'s 40 x 40 matrix takes 1005 multiply-adds to factorise and 399 to solve.
 * When a diagonal pivot is too small for threshold pivoting, the matrix goes to the
 * partial-pivoting LU above. Either choice depends on the matrix only, not on the history,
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
    inst->arg[0] = inst->stage_w; inst->arg[1] = &d->t; inst->arg[2] = &h; inst->arg[3] = d->x;
    inst->arg[4] = d->u; inst->arg[5] = d->p; inst->arg[6] = d->m;
    inst->res[0] = jac;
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
        d->lu_valid = lu_factor(HM_NW, inst->lu_work, d->piv, stage_pattern(d)) == HM_OK;
    }
    d->lu_h = h;
    memcpy(d->lu_m, d->m, sizeof d->lu_m);
    return d->lu_valid ? HM_OK : HM_FAIL;
}

/* v := (stage Jacobian)^-1 v with the cached factorisation */
static void stage_solve(hm_data *d, double *v) {
    double b[HM_NW];
    for (int k = 0; k < HM_NW; k++) b[k] = v[HM_SLU_GATHER[k]];  /* equations, factorised order */
    if (d->lu_static) hm_slu_solve(d->l_val, d->u_val, d->inv_diag, b);
    else lu_solve(HM_NW, d->piv, stage_pattern(d), b);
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
 * factorisation once and only then switches to full Newton. */
static int newton_stages(hm_instance *inst, double h) {
    hm_data *d = &inst->d;
    double *w = inst->stage_w, *r = inst->stage_r;
    double previous = INFINITY;
    int full = 0, refresh = 0, fresh = 0, diverging = 0;
    int controlled = d->step_min < d->step_max;
    for (int it = 0; it < 2 * MAX_NEWTON; it++) {
        if (full || refresh || !lu_usable(d, h)) {
            if (factor_stage_jacobian(inst, h) != HM_OK) return HM_FAIL;
            fresh = 1;
            refresh = 0;
        }
        inst->arg[0] = w; inst->arg[1] = &d->t; inst->arg[2] = &h; inst->arg[3] = d->x;
        inst->arg[4] = d->u; inst->arg[5] = d->p; inst->arg[6] = d->m;
        inst->res[0] = r;
        hm_stage(inst->arg, inst->res, inst->iw, inst->w, 0);
        d->counters[HM_STAT_RESIDUAL_EVALUATIONS] += 1.0;
        stage_solve(d, r);
        for (int i = 0; i < HM_NW; i++) w[i] -= r[i];
        d->counters[HM_STAT_NEWTON_ITERATIONS] += 1.0;
        double err = scaled_norm(HM_NW, r, w, d->tolerance);
        if (err < 1.0) return HM_OK;
        if (!isfinite(err)) return HM_FAIL;
        if (controlled) {
            double rate = it > 0 ? err / previous : fmax(d->contraction, RATE_FLOOR);
            if (it > 0) d->contraction = rate;
            if (rate < 0.9 && rate / (1.0 - rate) * err <= 1.0) return HM_OK;
        }
        if (full && err > previous && ++diverging == 2) return HM_FAIL;
        if (err > (controlled ? SLOW_RATE : 0.25) * previous) {
            if (controlled && !fresh) refresh = 1;
            else full = 1;
        }
        previous = err;
    }
    return HM_FAIL;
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
static void previous_polynomial(const hm_data *d, double th, double *out) {
    const int n = HM_NX + HM_NZ;
    double l[3];
    lagrange(th, l);
    for (int i = 0; i < n; i++)
        out[i] = l[0] * d->prev_start[i] + l[1] * d->prev_w[i] + l[2] * d->prev_w[n + i];
}

/* the last step's collocation polynomial predicts the stages of a step of length h: there
 * is a usable last step (not after a start, an event, new values) and h is not much longer */
static int polynomial_predicts(const hm_data *d, double h) {
    return d->prev_valid && h <= 4.0 * d->prev_h;
}

/* Newton start: the last step's collocation polynomial extrapolated to the new stage times,
 * or, when it does not predict them, the explicit Euler line x0 + c h x'(0) with the
 * algebraics held */
static void initial_stages(hm_instance *inst, double h, const double *slope) {
    const int n = HM_NX + HM_NZ;
    hm_data *d = &inst->d;
    int polynomial = polynomial_predicts(d, h);
    for (int k = 0; k < HM_NSTAGE; k++) {
        double *stage = inst->stage_w + k * n;
        if (polynomial) {
            previous_polynomial(d, 1.0 + RADAU_C[k] * h / d->prev_h, stage);
        } else {
            for (int i = 0; i < HM_NX; i++) stage[i] = d->x[i] + RADAU_C[k] * h * slope[i];
            memcpy(stage + HM_NX, d->z, HM_NZ * sizeof(double));
        }
    }
}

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
    stage_solve(d, e);
    for (int k = 0; k < HM_NSTAGE; k++)
        for (int i = 0; i < HM_NX; i++) {
            double q = fabs(e[k * n + i]) /
                       (d->error_tolerance * (X_TYPICAL[i] + fabs(w[n + i])));
            if (!(q <= worst)) worst = q;  /* also catches NaN */
        }
    return worst;
}

/* stage solve from the current point with length h; on success the end point is in the
 * last stage of inst->stage_w */
static int try_step(hm_instance *inst, double h) {
    initial_stages(inst, h, inst->slope);
    return newton_stages(inst, h);
}

static const double *end_x(const hm_instance *inst) {
    return inst->stage_w + (HM_NSTAGE - 1) * (HM_NX + HM_NZ);
}

static double end_guard(hm_instance *inst, double h) {
    const double *x = end_x(inst);
    return min_signed_guard(inst, inst->d.t + h, x, x + HM_NX, NULL);
}

/* [x; z] at theta (in units of h) on the collocation polynomial of a step from the
 * current point with stages w */
static void polynomial_point(const hm_instance *inst, const double *w, double th, double *out) {
    const int n = HM_NX + HM_NZ;
    double l[3];
    lagrange(th, l);
    for (int i = 0; i < HM_NX; i++) out[i] = l[0] * inst->d.x[i] + l[1] * w[i] + l[2] * w[n + i];
    for (int i = 0; i < HM_NZ; i++)
        out[HM_NX + i] = l[0] * inst->d.z[i] + l[1] * w[HM_NX + i] + l[2] * w[n + HM_NX + i];
}

/* the smallest signed guard at theta (in units of h) on the polynomial of stages w */
static double polynomial_guard(hm_instance *inst, const double *w, double h, double th) {
    double xi[HM_ARR(HM_NX + HM_NZ)];
    polynomial_point(inst, w, th, xi);
    return min_signed_guard(inst, inst->d.t + th * h, xi, xi + HM_NX, NULL);
}

/* theta in (0, th_end] where the guard on the polynomial of stages w (step h) goes negative,
 * to a quarter of EVENT_TIME_TOL; th_end if it is not negative there (th_end > 1
 * extrapolates a step that stopped short of the zero). Illinois regula falsi on the bracket
 * (Dowell & Jarratt 1971, as CVODE's root finding): a trial within a tenth of the tolerance
 * of an end moves that far inside, so that the bracket closes from both sides, and a trial
 * that did not halve the bracket of two trials before is followed by a bisection. 7-10
 * guard evaluations per call in `normal` and `lvad`, where bisection alone took
 * log2(h / tolerance) + 1, 27-30. */
static double polynomial_root(hm_instance *inst, const double *w, double h, double th_end) {
    double lo = 0.0, hi = th_end, g_lo = polynomial_guard(inst, w, h, 0.0);
    double g_hi = polynomial_guard(inst, w, h, hi);
    if (g_hi >= 0.0) return hi;
    const double tol = 0.25 * EVENT_TIME_TOL / h, margin = 0.1 * tol;
    double widths[2] = {INFINITY, INFINITY};  /* the bracket before each of the last two trials */
    int kept = 0;  /* +1: lo was kept by the last trial, -1: hi was */
    for (int it = 0; it < 200 && hi - lo > tol; it++) {
        double th = hi - g_hi * (hi - lo) / (g_hi - g_lo);
        if (hi - lo > 0.5 * widths[it % 2]) th = 0.5 * (lo + hi);
        widths[it % 2] = hi - lo;
        th = fmin(fmax(th, lo + margin), hi - margin);  /* also catches NaN */
        double g = polynomial_guard(inst, w, h, th);
        if (g < 0.0) {
            hi = th; g_hi = g;
            if (kept == 1) g_lo *= 0.5;
            kept = 1;
        } else {
            lo = th; g_lo = g;
            if (kept == -1) g_hi *= 0.5;
            kept = -1;
        }
    }
    return hi;
}

/* the stages of a step of length h from the current point, predicted on the polynomial of
 * stages w of a step of length h_w from the same point */
static void stages_on_polynomial(hm_instance *inst, const double *w, double h_w, double h) {
    const int n = HM_NX + HM_NZ;
    for (int k = 0; k < HM_NSTAGE; k++)
        polynomial_point(inst, w, RADAU_C[k] * h / h_w, inst->stage_w + k * n);
}

/* Locate the first guard zero in (0, h] of the solved step in stage_w; leaves the step to
 * just past it in stage_w. The zero is found on the step's collocation polynomial (dense
 * output, as Radau codes and CVODE do); a step is then solved to it (Newton started on the
 * same polynomial), and the zero found again on that step's own polynomial, extrapolated
 * when the step stopped short, until a step has crossed and its own polynomial puts the
 * zero within EVENT_TIME_TOL of its end. Trials stay inside the bracket (a, b] of steps
 * that have not / have crossed (bisection when a predicted zero leaves it). */
static int locate_event(hm_instance *inst, double h, double *h_event) {
    double poly[HM_NW], crossed[HM_NW], poly_h = h, a = 0.0, b = h;
    memcpy(poly, inst->stage_w, sizeof poly);
    memcpy(crossed, inst->stage_w, sizeof crossed);
    double c = polynomial_root(inst, poly, h, 1.0) * h + 0.5 * EVENT_TIME_TOL;
    for (int it = 0; it < 60 && b - a > EVENT_TIME_TOL; it++) {
        if (!(c > a && c < b)) c = 0.5 * (a + b);
        stages_on_polynomial(inst, poly, poly_h, c);
        if (newton_stages(inst, c) != HM_OK) return HM_FAIL;
        memcpy(poly, inst->stage_w, sizeof poly);
        poly_h = c;
        if (end_guard(inst, c) < 0.0) {
            b = c;
            memcpy(crossed, inst->stage_w, sizeof crossed);
            double zero = polynomial_root(inst, poly, c, 1.0) * c;
            if (c - zero <= EVENT_TIME_TOL) break;
            c = zero + 0.5 * EVENT_TIME_TOL;
        } else {
            a = c;
            c = polynomial_root(inst, poly, c, b / c) * c + 0.5 * EVENT_TIME_TOL;
        }
    }
    *h_event = b;
    memcpy(inst->stage_w, crossed, sizeof crossed);
    return HM_OK;
}

static void accept(hm_instance *inst, double h) {
    const double *w = end_x(inst);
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

/* one accepted step of length h, cut at the first guard zero, retried shorter while the
 * error estimate of the (cut) step exceeds the tolerance (down to step_min) or Newton
 * fails (halved, down to any length). `level` is the controller's step, of which h may
 * be a part. */
static int step_once(hm_instance *inst, double h, double level) {
    hm_data *d = &inst->d;
    double alg[HM_ARR(HM_NZ)];
    int halvings = 0;
    /* x'(0): for the error estimate and the Euler start (h only shrinks in the loop below,
     * so a polynomial that predicts the first try predicts every retry); fixed steps
     * skipped it at 7 % of their instructions */
    if (d->step_min < d->step_max || !polynomial_predicts(d, h))
        call_model(inst, hm_dae, d->t, d->x, d->z, inst->slope, alg);
    for (;;) {
        if (try_step(inst, h) != HM_OK) {
            if (++halvings > MAX_HALVINGS) break;
            h *= 0.5;
            level = fmin(level, h);
            continue;
        }
        /* a step that crosses a guard is first cut at the zero: the estimate of a step
         * across the kink rejected it at about one step per event */
        double step = h;
        int event = end_guard(inst, h) < 0.0;
        if (event && locate_event(inst, h, &step) != HM_OK) {
            if (++halvings > MAX_HALVINGS) break;
            h *= 0.5;
            level = fmin(level, h);
            continue;
        }
        /* fixed steps (step_min = step_max) need no estimate */
        double err = d->step_min < d->step_max ? step_error(inst, step) : 0.0;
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
            d->prev_valid = 0;
            double m_before[HM_ARR(HM_NM)];
            memcpy(m_before, d->m, sizeof m_before);
            int status = hm_consistent_modes(inst);
            if (d->step_min < d->step_max) start_after_event(d, m_before);
            return status;
        }
        if (d->event_mode) d->event_level[d->event_mode - 1] = d->h_next;
        d->event_mode = 0;
        accept(inst, h);
        return HM_OK;
    }
    snprintf(inst->msg, HM_MSG, "Newton did not converge at t = %.9g s even with step %.3g s",
             d->t, h);
    return HM_FAIL;
}

/* the point t (within the last step, which ended at ahead_t) on that step's collocation
 * polynomial, with the algebraics solved there: the communication point's values */
static int view_at(hm_instance *inst, double t) {
    hm_data *d = &inst->d;
    double xz[HM_ARR(HM_NX + HM_NZ)];
    previous_polynomial(d, 1.0 - (d->ahead_t - t) / d->prev_h, xz);
    memcpy(d->x, xz, HM_NX * sizeof(double));
    memcpy(d->z, xz + HM_NX, HM_NZ * sizeof(double));
    d->t = t;
    d->last_good_t = t;
    return hm_solve_z(inst);
}

/* keep the point the last step ended at aside (d then shows a point inside that step),
 * with the modes and latches after it; d's modes and latches go back to those the step
 * was taken in */
static void keep_ahead(hm_data *d, const double *m_step, const double *latch_step) {
    d->ahead = 1;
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
    hm_data *d = &inst->d;
    const double reached = 1e-12 * (1.0 + fabs(t_end));
    if (hm_refresh(inst) != HM_OK) return HM_FAIL;
    if (d->ahead) {
        if (d->ahead_t - t_end >= -reached) return view_at(inst, t_end);
        resume_ahead(d);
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
        if (past) {
            memcpy(m_step, d->m, sizeof m_step);
            memcpy(latch_step, d->latch, sizeof latch_step);
        }
        if (step_once(inst, target - d->t, level) != HM_OK) return HM_FAIL;
        if (past && d->t - t_end > reached) {
            keep_ahead(d, m_step, latch_step);
            return view_at(inst, t_end);
        }
        d->last_good_t = d->t;
    }
    d->t = t_end;
    return HM_OK;
}

void hm_outputs(hm_instance *inst) {
    call_model(inst, hm_output, inst->d.t, inst->d.x, inst->d.z, inst->y, NULL);
}

void hm_derivatives(hm_instance *inst) {
    double alg[HM_ARR(HM_NZ)];
    call_model(inst, hm_dae, inst->d.t, inst->d.x, inst->d.z, inst->xdot, alg);
}

void hm_sensitivities(hm_instance *inst) {
    call_model(inst, hm_sens, inst->d.t, inst->d.x, inst->d.z, inst->sens, NULL);
}
