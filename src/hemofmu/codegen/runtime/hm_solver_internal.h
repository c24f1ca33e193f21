/* hemofmu runtime: what the solver's files share (never exported: the shared object is
 * built with -fvisibility=hidden).
 *
 *   hm_solver.c         initialization, algebraics, advancing across communication points
 *                       (the step kept past a point, dense output), outputs
 *   hm_lu.c             LU with partial pivoting for sparse matrices
 *   hm_stage.c          the Radau IIA stage equations: factorisation, Newton, the
 *                       collocation polynomial (predictor and dense output)
 *   hm_error_control.c  one accepted step: error estimate, step levels, retries
 *   hm_events.c         locating a guard zero inside a step
 *   hm_modes.c          the switching rule: signed guards, consistent modes, latches
 *   hm_realtime.c       the real-time mode: fixed steps ending on communication points
 */
#ifndef HM_SOLVER_INTERNAL_H
#define HM_SOLVER_INTERNAL_H

#include "hm_runtime.h"

/* ---- the real-time mode's bounds (solver.realtime = 1; hm_realtime.c): every doStep
 * takes ceil(communication step / step_max) fixed steps, plus one per located event ---- */
#define RT_MAX_NEWTON 8          /* stage Newton iterations per solve */
#define RT_MAX_FACTORIZATIONS 2  /* stage-Jacobian factorisations per solve */
#define RT_ACCEPT_ERR 1e3        /* a solve stopped at its cap is kept if its last update
                                  * was below RT_ACCEPT_ERR Newton tolerances (0.1 %) */
#define RT_LAST_RESORT_ERR 1e5   /* after the halvings: its best iterate, if below this (10 %;
                                  * the valve kinks' 2-cycles, measured 1e4-2.5e4) */
#define RT_MAX_EVENTS 2          /* events located per doStep; later switches at step ends */
#define RT_MAX_HALVINGS 3        /* steps halved per doStep after Newton failed */
#define RT_MAX_LOCATE_SOLVES 3   /* stage solves locating one event ... */
#define RT_EVENT_TIME_TOL 1e-6   /* ... to this (s; the default mode: 1e-10 s) */
#define RT_MAX_ROOT_EVALS 16     /* guard evaluations per root search on a polynomial */
#define RT_MAX_DIPS 1            /* interior-dip retries per step */
#define RT_MAX_Z_NEWTON 10       /* Newton iterations on the algebraics per solve */

static inline int hm_realtime(const hm_data *d) { return d->realtime != 0.0; }
/* the step size is error-controlled (else fixed steps, no error estimate) */
static inline int hm_error_controlled(const hm_data *d) {
    return d->step_min < d->step_max && !hm_realtime(d);
}
/* count a real-time bound reached and accepted */
static inline void hm_bound_hit(hm_data *d) {
    d->counters[HM_STAT_REALTIME_BOUND_HITS] += 1.0;
}

/* the predictor and the dense output are the 2-stage collocation polynomial */
typedef char hm_two_stages[HM_NSTAGE == 2 ? 1 : -1];

/* ---- LU (hm_lu.c): the factors' nonzeros column by column, values stored contiguously
 * (compressed sparse columns) with the reciprocal diagonal, so that a solve touches only
 * them ---- */
typedef struct {
    int *l_start, *l_row, *u_start, *u_row;
    double *l_val, *u_val, *inv_diag;
} lu_pattern;

/* factorise the column-major n x n matrix a in place, rows interchanged as in piv */
int hm_lu_factor(int n, double *a, int *piv, lu_pattern pat);
/* b := A^-1 b with the factors of hm_lu_factor */
void hm_lu_solve(int n, const int *piv, lu_pattern pat, double *b);

/* ---- CasADi calls: the model functions' arguments (t, x, z, u, p, m, d); functions
 * without d ignore it ---- */
typedef int (*casadi_fn)(const double **, double **, long long int *, double *, int);

static inline void model_args(hm_instance *inst, const double *t, const double *x,
                              const double *z) {
    inst->arg[HM_ARG_MODEL_T] = t; inst->arg[HM_ARG_MODEL_X] = x;
    inst->arg[HM_ARG_MODEL_Z] = z; inst->arg[HM_ARG_MODEL_U] = inst->d.u;
    inst->arg[HM_ARG_MODEL_P] = inst->d.p; inst->arg[HM_ARG_MODEL_M] = inst->d.m;
    inst->arg[HM_ARG_MODEL_D] = inst->d.latch;
}

/* f at (t, x, z) and the instance's u, p, m, d; the caller has set inst->res */
static inline void call_model(hm_instance *inst, casadi_fn f, double t, const double *x,
                              const double *z) {
    model_args(inst, &t, x, z);
    f(inst->arg, inst->res, inst->iw, inst->w, 0);
}

/* the stage functions' arguments: stages w of a step of length *h from the current point */
static inline void stage_args(hm_instance *inst, const double *w, const double *h) {
    inst->arg[HM_ARG_STAGES_W] = w; inst->arg[HM_ARG_STAGES_T0] = &inst->d.t;
    inst->arg[HM_ARG_STAGES_H] = h; inst->arg[HM_ARG_STAGES_X0] = inst->d.x;
    inst->arg[HM_ARG_STAGES_U] = inst->d.u; inst->arg[HM_ARG_STAGES_P] = inst->d.p;
    inst->arg[HM_ARG_STAGES_M] = inst->d.m;
}

/* max |dx_i| / (tol (1 + |x_i|)), NaN as infinite */
static inline double scaled_norm(int n, const double *dx, const double *x, double tol) {
    double worst = 0.0;
    for (int i = 0; i < n; i++) {
        double e = fabs(dx[i]) / (tol * (1.0 + fabs(x[i])));
        if (!(e <= worst)) worst = e;  /* also catches NaN */
    }
    return worst;
}

/* ---- the Radau IIA stages (hm_stage.c); stages in inst->stage_w ---- */
/* stage solve from the current point with length h, started from the last step's
 * polynomial or x'(0) in inst->slope; on success the end point is the last stage */
int hm_try_step(hm_instance *inst, double h);
/* Newton on the stage equations of length h from the stages in inst->stage_w */
int hm_newton_stages(hm_instance *inst, double h);
/* v := (stage Jacobian)^-1 v with the cached factorisation */
void hm_stage_matrix_solve(hm_data *d, double *v);
/* the end point [x; z] of the stages in inst->stage_w */
const double *hm_end_x(const hm_instance *inst);
/* [x; z] at theta (in units of h) on the collocation polynomial of a step from the
 * current point with stages w */
void hm_polynomial_point(const hm_instance *inst, const double *w, double th, double *out);
/* the stages of a step of length h from the current point, predicted on the polynomial of
 * stages w of a step of length h_w from the same point */
void hm_stages_on_polynomial(hm_instance *inst, const double *w, double h_w, double h);
/* [x; z] at theta (in units of the last step, 0 at its start) on the last step's
 * collocation polynomial */
void hm_previous_polynomial(const hm_data *d, double th, double *out);
/* the last step's polynomial predicts the stages of a step of length h */
int hm_polynomial_predicts(const hm_data *d, double h);

/* ---- modes (hm_modes.c) ---- */
/* the smallest signed guard (2 m_i - 1) g_i at (t, x, z), its index in *which if given;
 * NaN guards are skipped here (event location), hm_consistent_modes fails on them */
double hm_min_signed_guard(hm_instance *inst, double t, const double *x, const double *z,
                           int *which);

/* ---- events (hm_events.c) ---- */
/* the smallest signed guard at the end of the stages in inst->stage_w (step h) */
double hm_end_guard(hm_instance *inst, double h);
double hm_guard_dip(hm_instance *inst, double h);
/* the first guard zero in (0, h] of the solved step in inst->stage_w, in *h_event; leaves
 * the step to just past it in inst->stage_w */
int hm_locate_event(hm_instance *inst, double h, double *h_event);

/* ---- the real-time mode (hm_realtime.c) ---- */
/* advance to t_end in fixed steps that end on it, within the RT_* bounds */
int hm_rt_advance(hm_instance *inst, double t_end);

/* ---- error control (hm_error_control.c) ---- */
/* one accepted step of length h (cut at a guard zero, retried shorter); `level` is the
 * controller's step, of which h may be a part */
int hm_step_once(hm_instance *inst, double h, double level);

#endif
