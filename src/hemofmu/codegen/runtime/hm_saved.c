/* hemofmu runtime: an FMU state (hm_saved: the instance's data with this FMU's magic, size
 * and GUID), shared by the FMI 2.0 and 3.0 layers: taking one, and checking one read back
 * (magic, size, GUID, finite values, modes and flags) before anything changes.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "hm_runtime.h"

#define STATE_MAGIC 0x686d666dU

void hm_save(const hm_instance *inst, hm_saved *s) {
    s->magic = STATE_MAGIC;
    s->size = sizeof(hm_saved);
    snprintf(s->guid, sizeof s->guid, "%s", HM_GUID);
    s->d = inst->d;
}

static int all_finite(const double *v, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

const char *hm_state_problem(const hm_saved *s) {
    const hm_data *d = s ? &s->d : NULL;
    const char *why = NULL;
    if (!s || s->magic != STATE_MAGIC || s->size != sizeof(hm_saved) ||
        memcmp(s->guid, HM_GUID, sizeof HM_GUID) != 0)
        why = "not a state of this FMU";
    else if (!isfinite(d->t) || !all_finite(d->x, HM_NX) || !all_finite(d->z, HM_NZ) ||
             !all_finite(d->u, HM_NU) || !all_finite(d->p, HM_NP) ||
             !all_finite(d->latch, HM_ND) || !all_finite(d->ahead_xz, HM_NX + HM_NZ) ||
             !isfinite(d->ahead_t) || !isfinite(d->ahead_switches) ||
             !all_finite(d->ahead_latch, HM_ND))
        why = "it holds a value that is not finite";
    else
        for (int i = 0; i < HM_NM; i++)
            if ((d->m[i] != 0.0 && d->m[i] != 1.0) ||
                (d->ahead_m[i] != 0.0 && d->ahead_m[i] != 1.0))
                why = "it holds a mode other than 0 or 1";
    if (!why && d->initialized != 0 && d->initialized != 1)
        why = "its initialized flag is neither 0 nor 1";
    return why;
}
