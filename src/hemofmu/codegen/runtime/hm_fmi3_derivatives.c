/* hemofmu runtime: the FMI 3.0 interface, partial derivatives of the outputs and state
 * derivatives [y; xdot] with respect to the states and inputs [x; u] (the algebraics
 * eliminated): fmi3GetDirectionalDerivative multiplies by the seed in CasADi's forward mode
 * (hm_fwd: J seed), fmi3GetAdjointDerivative in its reverse mode (hm_adj: J^T seed), each
 * a generated function of its own (codegen/kernel.py derivative_functions); neither forms J.
 */
#include <string.h>

#include "hm_fmi3_internal.h"

#define S_PARTIALS (S_INIT | S_EVENT | S_CONT | S_STEP | S_TERMINATED)

typedef int (*product_fn)(const double **, double **, long long int *, double *, int);

/* hm_fwd and hm_adj take their arguments in the same slots */
typedef char hm_same_layout[HM_ARG_FWD_SEED == HM_ARG_ADJ_SEED && HM_ARG_FWD_D == HM_ARG_ADJ_D
                            ? 1 : -1];

/* scatter `seed` (by value references `in`: rows [y; xdot] if in_rows, else columns
 * [x; u]) into a full vector, call the product `f`, gather the result at `out` (the other
 * kind); logs and returns fmi3Error for a value reference of the wrong kind */
static fmi3Status product(hm_instance *inst, const char *fn, product_fn f, int in_rows,
                          const fmi3ValueReference in[], size_t n_in, const double seed[],
                          const fmi3ValueReference out[], size_t n_out, double result[]) {
    double full_seed[HM_NS_ROWS + HM_NS_COLS], full_out[HM_NS_ROWS + HM_NS_COLS];
    memset(full_seed, 0, sizeof full_seed);
    for (size_t j = 0; j < n_in + n_out; j++) {
        int is_in = j < n_in;
        fmi3ValueReference r = is_in ? in[j] : out[j - n_in];
        int rows = is_in ? in_rows : !in_rows;
        int k = rows ? hm_unknown_row(r) : hm_known_col(r);
        if (k < 0) {
            return error3(inst, "%s: value reference %u is not %s", fn, r,
                    rows ? "an output or state derivative" : "a state or input");
        }
        if (is_in) full_seed[k] += seed[j];
    }
    inst->arg[HM_ARG_FWD_T] = &inst->d.t; inst->arg[HM_ARG_FWD_X] = inst->d.x;
    inst->arg[HM_ARG_FWD_Z] = inst->d.z; inst->arg[HM_ARG_FWD_U] = inst->d.u;
    inst->arg[HM_ARG_FWD_P] = inst->d.p; inst->arg[HM_ARG_FWD_M] = inst->d.m;
    inst->arg[HM_ARG_FWD_D] = inst->d.latch; inst->arg[HM_ARG_FWD_SEED] = full_seed;
    inst->res[HM_RES_FWD_SENS] = full_out;
    f(inst->arg, inst->res, inst->iw, inst->w, 0);
    for (size_t i = 0; i < n_out; i++)
        result[i] = full_out[in_rows ? hm_known_col(out[i]) : hm_unknown_row(out[i])];
    return fmi3OK;
}

static int sizes_match(hm_instance *inst, const char *fn, size_t n_seed, size_t want_seed,
                       size_t n_sens, size_t want_sens) {
    if (n_seed == want_seed && n_sens == want_sens) return 1;
    error3(inst, "%s: %zu seeds and %zu sensitivities, expected %zu and %zu", fn, n_seed,
           n_sens, want_seed, want_sens);
    return 0;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference
                                        unknowns[], size_t n_unknowns,
                                        const fmi3ValueReference knowns[], size_t n_knowns,
                                        const fmi3Float64 seed[], size_t n_seed,
                                        fmi3Float64 sensitivity[], size_t n_sensitivity) {
    hm_instance *inst = instance;
    const char *fn = "fmi3GetDirectionalDerivative";
    if (!allowed3(inst, fn, S_PARTIALS, 0)) return fmi3Error;
    if (!sizes_match(inst, fn, n_seed, n_knowns, n_sensitivity, n_unknowns)) return fmi3Error;
    if (current3(inst) != HM_OK) return fail3(inst, fmi3Error);
    return product(inst, fn, hm_fwd, 0, knowns, n_knowns, seed, unknowns, n_unknowns,
                   sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t n_unknowns, const fmi3ValueReference knowns[],
                                    size_t n_knowns, const fmi3Float64 seed[], size_t n_seed,
                                    fmi3Float64 sensitivity[], size_t n_sensitivity) {
    hm_instance *inst = instance;
    const char *fn = "fmi3GetAdjointDerivative";
    if (!allowed3(inst, fn, S_PARTIALS, 0)) return fmi3Error;
    if (!sizes_match(inst, fn, n_seed, n_unknowns, n_sensitivity, n_knowns)) return fmi3Error;
    if (current3(inst) != HM_OK) return fail3(inst, fmi3Error);
    return product(inst, fn, hm_adj, 1, unknowns, n_unknowns, seed, knowns, n_knowns,
                   sensitivity);
}
