/* hemofmu runtime: locating a guard zero inside a step (event location). */
#include <math.h>
#include <string.h>

#include "hm_solver_internal.h"

#define EVENT_TIME_TOL 1e-10

/* the event-time tolerance: RT_EVENT_TIME_TOL in the real-time mode */
static double event_time_tol(const hm_data *d) {
    return hm_realtime(d) ? RT_EVENT_TIME_TOL : EVENT_TIME_TOL;
}
#define DIP_CHECKS 3  /* interior points per step where a guard's dip is looked for */

double hm_end_guard(hm_instance *inst, double h) {
    const double *x = hm_end_x(inst);
    return hm_min_signed_guard(inst, inst->d.t + h, x, x + HM_NX, NULL);
}

/* the smallest signed guard at theta (in units of h) on the polynomial of stages w */
static double polynomial_guard(hm_instance *inst, const double *w, double h, double th) {
    double xi[HM_ARR(HM_NX + HM_NZ)];
    hm_polynomial_point(inst, w, th, xi);
    return hm_min_signed_guard(inst, inst->d.t + th * h, xi, xi + HM_NX, NULL);
}

/* The first of DIP_CHECKS evenly spaced interior points theta of the solved step (stages
 * w, step h) where the smallest signed guard on its collocation polynomial is negative, or
 * 1 if there is none. A guard that dips below zero and comes back inside one step changes
 * no sign between the step's ends, which is all that root finders check (CVODE, LSODAR's
 * roots, Scilab's: roots of even multiplicity are missed; the CIF simulator bounds the
 * interval between two checks for the same reason): an open valve whose flow reverses for
 * a moment while the pressure across it turns back would stay open with a reverse flow. */
double hm_guard_dip(hm_instance *inst, double h) {
    for (int k = 1; k <= DIP_CHECKS; k++) {
        double th = (double)k / (DIP_CHECKS + 1);
        if (polynomial_guard(inst, inst->stage_w, h, th) < 0.0) return th;
    }
    return 1.0;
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
    const double tol = 0.25 * event_time_tol(&inst->d) / h, margin = 0.1 * tol;
    double widths[2] = {INFINITY, INFINITY};  /* the bracket before each of the last two trials */
    int kept = 0;  /* +1: lo was kept by the last trial, -1: hi was */
    const int evals = hm_realtime(&inst->d) ? RT_MAX_ROOT_EVALS : 200;
    for (int it = 0; it < evals && hi - lo > tol; it++) {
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

/* Locate the first guard zero in (0, h] of the solved step in stage_w; leaves the step to
 * just past it in stage_w. The zero is found on the step's collocation polynomial (dense
 * output, as Radau codes and CVODE do); a step is then solved to it (Newton started on the
 * same polynomial), and the zero found again on that step's own polynomial, extrapolated
 * when the step stopped short, until a step has crossed and its own polynomial puts the
 * zero within EVENT_TIME_TOL of its end. Trials stay inside the bracket (a, b] of steps
 * that have not / have crossed (bisection when a predicted zero leaves it). The real-time
 * mode locates to RT_EVENT_TIME_TOL and stops after RT_MAX_LOCATE_SOLVES solves at the
 * shortest step that has crossed, or, at a solve that does not converge within its bounds,
 * at the trial point on the last solved polynomial (each a bound hit). */
int hm_locate_event(hm_instance *inst, double h, double *h_event) {
    double poly[HM_NW], crossed[HM_NW], poly_h = h, a = 0.0, b = h;
    const int rt = hm_realtime(&inst->d);
    const double tol = event_time_tol(&inst->d);
    memcpy(poly, inst->stage_w, sizeof poly);
    memcpy(crossed, inst->stage_w, sizeof crossed);
    double c = polynomial_root(inst, poly, h, 1.0) * h + 0.5 * tol;
    int located = 0;
    for (int it = 0; it < (rt ? RT_MAX_LOCATE_SOLVES : 60) && b - a > tol; it++) {
        if (!(c > a && c < b)) c = 0.5 * (a + b);
        hm_stages_on_polynomial(inst, poly, poly_h, c);
        if (hm_newton_stages(inst, c) != HM_OK) {
            if (!rt) return HM_FAIL;
            /* real-time: the step is cut at c on the last solved step's polynomial, not
             * solved there (a bound hit) */
            hm_stages_on_polynomial(inst, poly, poly_h, c);
            if (hm_end_guard(inst, c) < 0.0) {
                b = c;
                memcpy(crossed, inst->stage_w, sizeof crossed);
            }
            break;
        }
        memcpy(poly, inst->stage_w, sizeof poly);
        poly_h = c;
        if (hm_end_guard(inst, c) < 0.0) {
            b = c;
            memcpy(crossed, inst->stage_w, sizeof crossed);
            double zero = polynomial_root(inst, poly, c, 1.0) * c;
            if (c - zero <= tol) { located = 1; break; }
            c = zero + 0.5 * tol;
        } else {
            a = c;
            c = polynomial_root(inst, poly, c, b / c) * c + 0.5 * tol;
        }
    }
    if (rt && !located && b - a > tol) hm_bound_hit(&inst->d);
    *h_event = b;
    memcpy(inst->stage_w, crossed, sizeof crossed);
    return HM_OK;
}
