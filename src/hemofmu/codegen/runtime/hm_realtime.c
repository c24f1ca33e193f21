/* hemofmu runtime: the real-time mode (solver.realtime = 1), a bounded cost per doStep.
 *
 * A communication step of length H is taken in n = ceil(H / step_max) equal fixed steps that
 * end on the communication point (no step kept past it, so no look-ahead for new inputs to
 * discard; the default mode's 2 ms steps at 1 ms exchanges threw every other step away),
 * plus one step per located event or interior dip, at most RT_MAX_EVENTS per doStep; later
 * mode switches in the same doStep happen at the end of the step that crosses them. Each
 * stage solve is capped (RT_MAX_NEWTON iterations, RT_MAX_FACTORIZATIONS factorisations),
 * event location too (RT_MAX_LOCATE_SOLVES solves to RT_EVENT_TIME_TOL, RT_MAX_ROOT_EVALS
 * guard evaluations per search), the algebraics' Newton (RT_MAX_Z_NEWTON); a step whose
 * Newton fails is halved, at most RT_MAX_HALVINGS times per doStep, and the rest of the
 * doStep keeps the shorter step; none is retried for its error. A bound reached is counted in
 * solver.realtime_bound_hits and the step goes on; a step that cannot be kept (Newton's
 * last update above RT_ACCEPT_ERR tolerances, a non-finite value) fails the doStep with a
 * message (fmi2Discard). So a doStep takes at most 2^RT_MAX_HALVINGS n + RT_MAX_EVENTS
 * steps of at most 2 + RT_MAX_LOCATE_SOLVES stage solves each (and RT_MAX_HALVINGS failed
 * ones), fixed in advance; the measured distribution
 * is in benchmarks/bench_rt_kernel.py.
 */
#include <math.h>

#include "hm_solver_internal.h"

int hm_rt_advance(hm_instance *inst, double t_end) {
    hm_data *d = &inst->d;
    const double reached = 1e-12 * (1.0 + fabs(t_end));
    if (hm_refresh(inst) != HM_OK) return HM_FAIL;
    d->ahead = 0;
    inst->rt_events_left = RT_MAX_EVENTS;
    inst->rt_halvings_left = RT_MAX_HALVINGS;
    inst->rt_step_cap = d->step_max;
    while (t_end - d->t > reached) {
        double left = t_end - d->t;
        double pieces = ceil(left / inst->rt_step_cap - 1e-9);
        double h = left / fmax(pieces, 1.0);
        if (hm_step_once(inst, h, h) != HM_OK) return HM_FAIL;
        d->last_good_t = d->t;
    }
    d->t = t_end;
    d->last_good_t = t_end;
    return HM_OK;
}
