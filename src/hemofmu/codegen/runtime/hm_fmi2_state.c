/* hemofmu runtime: the FMI 2.0 interface, FMU state - get, set, free, serialize and
 * deserialize a copy of the instance's data (hm_saved: the solver state with the step kept
 * past a communication point, so a restored state continues bit for bit); a state read
 * back is checked (magic, sizes, finite values) before anything changes.
 */
#include <stdlib.h>
#include <string.h>

#include "hm_fmi2_internal.h"

static int valid_state(hm_instance *inst, const char *fn, const hm_saved *s) {
    const char *why = hm_state_problem(s);
    if (why) logmsg(inst, fmi2Error, "logStatusError", "%s: %s", fn, why);
    return why == NULL;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    hm_instance *inst = c;
    if (!allowed(inst, "fmi2GetFMUstate", S_ANY | S_ERROR)) return fmi2Error;
    if (!state) return no_such(inst, "fmi2GetFMUstate (state is NULL)", 1);
    hm_saved *s = *state ? *state : inst->cb->allocateMemory(1, sizeof(hm_saved));
    if (!s) return fmi2Error;
    hm_save(inst, s);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    hm_instance *inst = c;
    const hm_saved *s = state;
    if (!allowed(inst, "fmi2SetFMUstate", S_ANY | S_ERROR)) return fmi2Error;
    if (!valid_state(inst, "fmi2SetFMUstate", s)) return fmi2Error;
    /* a state taken before initialization holds no start state to continue from: it
     * restores the parameters and settings of an instance not yet initialized, whose
     * initialization then computes the start state as a fresh instance's does */
    if (!s->d.initialized && !(inst->fmi_state & (S_INSTANTIATED | S_INIT))) {
        logmsg(inst, fmi2Error, "logStatusError", "fmi2SetFMUstate: the state was taken "
               "before initialization ended; set it before fmi2ExitInitializationMode "
               "(after fmi2Reset, for one)");
        return fmi2Error;  /* nothing was changed */
    }
    inst->d = s->d;
    hm_mark_good(inst);
    /* a restored state is a good point: a master can retry a discarded step from it */
    if (inst->fmi_state == S_FAILED) inst->fmi_state = S_STEP;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    hm_instance *inst = c;
    if (!inst || !state) return fmi2Error;
    if (*state) inst->cb->freeMemory(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)state;
    if (!c || !size) return fmi2Error;
    *size = sizeof(hm_saved);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    hm_instance *inst = c;
    if (!inst || !state || !bytes || size < sizeof(hm_saved)) return fmi2Error;
    memcpy(bytes, state, sizeof(hm_saved));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    hm_instance *inst = c;
    hm_saved probe;
    if (!inst || !bytes || !state) return fmi2Error;
    if (size != sizeof(hm_saved)) {
        logmsg(inst, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: %zu bytes, expected"
               " %zu", size, sizeof(hm_saved));
        return fmi2Error;
    }
    memcpy(&probe, bytes, sizeof probe);
    if (!valid_state(inst, "fmi2DeSerializeFMUstate", &probe)) return fmi2Error;
    hm_saved *s = inst->cb->allocateMemory(1, sizeof(hm_saved));
    if (!s) return fmi2Error;
    *s = probe;
    *state = s;
    return fmi2OK;
}

