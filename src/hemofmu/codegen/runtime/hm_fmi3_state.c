/* hemofmu runtime: the FMI 3.0 interface, FMU states - get, set, free, serialize and
 * deserialize a copy of the instance's data (hm_saved.c, shared with FMI 2.0: the solver
 * state with the step kept past a communication point, so a restored state continues bit
 * for bit); a state read back is checked before anything changes.
 */
#include <stdlib.h>
#include <string.h>

#include "hm_fmi3_internal.h"

static int valid_state(hm_instance *inst, const char *fn, const hm_saved *s) {
    const char *why = hm_state_problem(s);
    if (why) error3(inst, "%s: %s", fn, why);
    return why == NULL;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state) {
    hm_instance *inst = instance;
    if (!allowed3(inst, "fmi3GetFMUState", S_ANY, 0)) return fmi3Error;
    if (!state) return no_such3(inst, "fmi3GetFMUState (state is NULL)", 1);
    hm_saved *s = *state ? *state : malloc(sizeof(hm_saved));
    if (!s) return fmi3Error;
    hm_save(inst, s);
    *state = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state) {
    hm_instance *inst = instance;
    const hm_saved *s = state;
    if (!allowed3(inst, "fmi3SetFMUState", S_ANY, 0)) return fmi3Error;
    if (!valid_state(inst, "fmi3SetFMUState", s)) return fmi3Error;
    /* a state taken before initialization restores the parameters and settings of an
     * instance not yet initialized (as in FMI 2.0, hm_fmi2_state.c) */
    if (!s->d.initialized && !(inst->fmi_state & (S_INSTANTIATED | S_INIT))) {
        return error3(inst, "fmi3SetFMUState: the state was taken before initialization "
                      "ended; set it before fmi3ExitInitializationMode");
    }
    inst->d = s->d;
    hm_mark_good(inst);
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state) {
    if (!instance || !state) return fmi3Error;
    free(*state);
    *state = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state,
                                      size_t *size) {
    (void)state;
    if (!instance || !size) return fmi3Error;
    *size = sizeof(hm_saved);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte bytes[],
                                 size_t size) {
    if (!instance || !state || !bytes || size < sizeof(hm_saved)) return fmi3Error;
    memcpy(bytes, state, sizeof(hm_saved));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte bytes[], size_t size,
                                   fmi3FMUState *state) {
    hm_instance *inst = instance;
    hm_saved probe;
    if (!inst || !bytes || !state) return fmi3Error;
    if (size != sizeof(hm_saved)) {
        return error3(inst, "fmi3DeserializeFMUState: %zu bytes, expected %zu", size,
                sizeof(hm_saved));
    }
    memcpy(&probe, bytes, sizeof probe);
    if (!valid_state(inst, "fmi3DeserializeFMUState", &probe)) return fmi3Error;
    hm_saved *s = malloc(sizeof(hm_saved));
    if (!s) return fmi3Error;
    *s = probe;
    *state = s;
    return fmi3OK;
}
