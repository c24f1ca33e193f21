/* hemofmu runtime: the model-independent part of every generated FMU.
 *
 * The generated files describe the model: hm_model.h (sizes, value references, parameter
 * metadata, solver settings, GUID), hm_kernel.c/.h and hm_kernel_sens.c/.h (CasADi functions),
 * hm_kernel_slots.h (their argument and result slots by name), hm_stage_lu.c/.h (the stage
 * Jacobian's LU); this runtime is never edited per model. All numerical state of an instance lives in hm_data, so FMU state save/restore
 * and serialisation are plain copies and reproduce a continuation bit for bit.
 */
#ifndef HM_RUNTIME_H
#define HM_RUNTIME_H

#include "hm_model.h"
#if HM_FMI_VERSION == 3
#include "fmi3Functions.h"
#else
#include "fmi2Functions.h"
#endif
#include "hm_kernel.h"
#include "hm_kernel_sens.h"
#include "hm_kernel_slots.h"

#define HM_NW (HM_NSTAGE * (HM_NX + HM_NZ))
#define HM_NS_ROWS (HM_NY + HM_NX)
#define HM_NS_COLS (HM_NX + HM_NU)
#define HM_ARR(n) ((n) > 0 ? (n) : 1)
#define HM_LU_OFF_DIAG HM_ARR(HM_NW * (HM_NW - 1) / 2)  /* at most below (above) the diagonal */
#define HM_MSG 512

typedef struct {
    double t;
    double x[HM_ARR(HM_NX)];
    double z[HM_ARR(HM_NZ)];
    double u[HM_ARR(HM_NU)];
    double p[HM_ARR(HM_NP)];
    double m[HM_ARR(HM_NM)];
    double latch[HM_ARR(HM_ND)];  /* latches: discrete values set at events, read by outputs */
    /* the solver settings (step_min, step_max, tolerance, error_tolerance: their meaning is
     * in codegen/variables.py SOLVER_SETTINGS) */
#define HM_DECLARE_SETTING(field, vr, start) double field;
    HM_SOLVER_SETTINGS(HM_DECLARE_SETTING)
#undef HM_DECLARE_SETTING
    int initialized;      /* initialization ended (here or in the instance a state was
                           * taken from): initialization mode keeps x, z, m instead of
                           * computing the start state */
    double h_next;        /* the step the controller proposes next (s) */
    double last_good_t;   /* fmi2LastSuccessfulTime */
    int dirty;            /* parameters/inputs/states changed: re-solve z and the modes
                           * (HM_DIRTY_INPUTS: only inputs, HM_DIRTY_ALL: anything) */
    int lu_valid;         /* cached stage-Jacobian factorisation usable */
    int lu_static;        /* ... and on the static pattern (else partial pivoting) */
    double lu_h;
    double contraction;   /* the last stage Newton's contraction rate (error control) */
    double event_level[HM_ARR(HM_NM)];  /* error control: the step level proposed after the
                                           first step after the last event of each mode */
    int event_mode;       /* error control: 1 + the mode whose event the step follows, or 0 */
    double lu_m[HM_ARR(HM_NM)];
    int piv[HM_NW];
    /* the factors' nonzeros, column by column: values below the diagonal of L and above the
     * diagonal of U, 1 / the diagonal of U; on the static structure (lu_static, rows in
     * hm_stage_lu.c) or with partial pivoting (rows here, interchanges in piv) */
    int l_start[HM_NW + 1], l_row[HM_LU_OFF_DIAG];
    int u_start[HM_NW + 1], u_row[HM_LU_OFF_DIAG];
    double l_val[HM_LU_OFF_DIAG], u_val[HM_LU_OFF_DIAG], inv_diag[HM_NW];
    int prev_valid;       /* the last step's collocation polynomial can predict the next */
    double prev_h;
    double prev_start[HM_ARR(HM_NX + HM_NZ)];
    double prev_w[HM_NW];
    /* dense output: the last step ended past the communication point d->t, at ahead_t with
     * [x; z] = ahead_xz and the modes and latches ahead_m, ahead_latch (after the event it
     * ended at, if it did); d->x, d->z are that step's collocation polynomial at d->t, d->m
     * and d->latch the modes and latches it was taken in; ahead_switches the mode switches
     * that step made past d->t, taken back from the counter if new values discard it */
    int ahead;
    double ahead_t;
    double ahead_switches;
    double ahead_xz[HM_ARR(HM_NX + HM_NZ)];
    double ahead_m[HM_ARR(HM_NM)];
    double ahead_latch[HM_ARR(HM_ND)];
    double counters[HM_NSTATS];  /* steps, Newton iterations, factorisations, mode switches,
                                  * located events, rejected steps */
} hm_data;

typedef struct {
    hm_data d;
    int fmi_state;
    /* parameters set to a new value since the last good point, named when a step fails */
    unsigned char p_changed[HM_ARR(HM_NP)];
    int logging_on;
    char name[128];
#if HM_FMI_VERSION == 3
    /* the FMI 3.0 layer's (hm_fmi3.c): interface type, the importer's logger and its
     * environment, CS event mode and early return allowed, the data before the current
     * fmi3DoStep (restored if the step is discarded) */
    int type;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    int event_mode_used, early_return_allowed;
    hm_data *before_step;
#else
    fmi2Type type;
    const fmi2CallbackFunctions *cb;
#endif
    /* scratch for CasADi calls and the solver; not part of the FMU state */
    const double *arg[HM_SZ_ARG];
    double *res[HM_SZ_RES];
    long long int iw[HM_ARR(HM_SZ_IW)];
    double w[HM_ARR(HM_SZ_W)];
    double stage_w[HM_NW], stage_r[HM_NW];
    double lu_work[HM_NW * HM_NW];  /* the stage matrix for partial pivoting (dense) */
    double slope[HM_ARR(HM_NX)];  /* x'(t) at the start of the step being solved */
    double sens[HM_ARR(HM_NS_ROWS * HM_NS_COLS)];
    int rt_events_left;   /* real-time mode: events still located in this doStep, */
    int rt_halvings_left; /* ... and halvings still allowed; */
    double rt_step_cap;   /* ... the longest step (step_max, halved by each halving) */
    double rt_best_err;   /* the smallest update of the last failed real-time Newton solve */
    double y[HM_ARR(HM_NY)];
    double xdot[HM_ARR(HM_NX)];
    char msg[HM_MSG];
} hm_instance;

enum { HM_OK = 0, HM_FAIL = 1 };
enum { HM_DIRTY_ALL = 1, HM_DIRTY_INPUTS = 2 };

/* an FMU state (hm_saved.c): the instance's data with this FMU's magic, size and GUID */
typedef struct { unsigned magic; unsigned size; char guid[64]; hm_data d; } hm_saved;
void hm_save(const hm_instance *inst, hm_saved *s);
/* why `s` is not a state this FMU can restore (NULL if it is) */
const char *hm_state_problem(const hm_saved *s);

/* values (hm_values.c), shared by the FMI 2.0 and 3.0 layers: `fn` names the FMI call in
 * messages; `running` (initialization ended) and `continuous` (model exchange's
 * continuous-time mode) are the caller's state */
void hm_set_defaults(hm_instance *inst);
int hm_set_values(hm_instance *inst, const char *fn, const unsigned vr[], size_t n,
                  const double value[], int running, int continuous);
int hm_get_value(hm_instance *inst, unsigned r, double *value);
/* inst->msg += the parameters changed since the last good point; forget them (mark_good) */
void hm_name_changed(hm_instance *inst);
void hm_mark_good(hm_instance *inst);
/* the row of an output or derivative among [y; xdot], the column of a state or input among
 * [x; u] (directional derivatives), or -1 */
int hm_unknown_row(unsigned r);
int hm_known_col(unsigned r);

/* solver (hm_solver.c): each returns HM_OK, or HM_FAIL with inst->msg set */
int hm_initialize(hm_instance *inst);
int hm_solve_z(hm_instance *inst);
int hm_consistent_modes(hm_instance *inst);
int hm_advance(hm_instance *inst, double t_end);
int hm_advance_to_event(hm_instance *inst, double t_end, int *stopped);
int hm_refresh(hm_instance *inst);
void hm_outputs(hm_instance *inst);
void hm_derivatives(hm_instance *inst);
void hm_guards(hm_instance *inst, double *g);
void hm_sensitivities(hm_instance *inst);

#endif
