/* hemofmu runtime: the FMI 3.0 functions for what the model does not have, exported because
 * an importer loads every function of fmi3Functions.h (as the Reference-FMUs do): variables
 * of types other than Float64 (calls for no variables succeed, any other is an error, in the
 * states where the standard allows the call), clocks and scheduled execution, configuration
 * mode (no structural parameters), variable dependencies (not declared) and output
 * derivatives; each unsupported call logs why and returns fmi3Error.
 */
#include "hm_fmi3_internal.h"

#define S_SET (S_INSTANTIATED | S_INIT | S_EVENT | S_CONT | S_STEP)

#define GET_STUB(T) \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, \
                          fmi3##T values[], size_t n_values) { \
        (void)vr; (void)values; (void)n_values; \
        if (!allowed3(instance, "fmi3Get" #T, S_VALUES, 0)) return fmi3Error; \
        return no_such3(instance, "fmi3Get" #T, n); \
    }
#define SET_STUB(T) \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, \
                          const fmi3##T values[], size_t n_values) { \
        (void)vr; (void)values; (void)n_values; \
        if (!allowed3(instance, "fmi3Set" #T, S_SET, 0)) return fmi3Error; \
        return no_such3(instance, "fmi3Set" #T, n); \
    }
#define TYPE_STUBS(T) GET_STUB(T) SET_STUB(T)

TYPE_STUBS(Float32) TYPE_STUBS(Int8) TYPE_STUBS(UInt8) TYPE_STUBS(Int16) TYPE_STUBS(UInt16)
TYPE_STUBS(Int32) TYPE_STUBS(UInt32) TYPE_STUBS(Int64) TYPE_STUBS(UInt64)
TYPE_STUBS(Boolean) TYPE_STUBS(String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                         size_t sizes[], fmi3Binary values[], size_t n_values) {
    (void)vr; (void)sizes; (void)values; (void)n_values;
    if (!allowed3(instance, "fmi3GetBinary", S_VALUES, 0)) return fmi3Error;
    return no_such3(instance, "fmi3GetBinary", n);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                         const size_t sizes[], const fmi3Binary values[], size_t n_values) {
    (void)vr; (void)sizes; (void)values; (void)n_values;
    if (!allowed3(instance, "fmi3SetBinary", S_SET, 0)) return fmi3Error;
    return no_such3(instance, "fmi3SetBinary", n);
}

/* ---- clocks (none), output derivatives (none) ---- */
#define CLOCK_STUB(name, ...) \
    fmi3Status fmi3##name(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, \
                          __VA_ARGS__) { \
        (void)vr; \
        return no_such3(instance, "fmi3" #name " (the model has no clocks)", n); \
    }

CLOCK_STUB(GetClock, fmi3Clock values[])
CLOCK_STUB(SetClock, const fmi3Clock values[])
CLOCK_STUB(GetIntervalDecimal, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
CLOCK_STUB(GetIntervalFraction, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
           fmi3IntervalQualifier qualifiers[])
CLOCK_STUB(GetShiftDecimal, fmi3Float64 shifts[])
CLOCK_STUB(GetShiftFraction, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
CLOCK_STUB(SetIntervalDecimal, const fmi3Float64 intervals[])
CLOCK_STUB(SetIntervalFraction, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
CLOCK_STUB(SetShiftDecimal, const fmi3Float64 shifts[])
CLOCK_STUB(SetShiftFraction, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
CLOCK_STUB(GetOutputDerivatives, const fmi3Int32 orders[], fmi3Float64 values[],
           size_t n_values)

static fmi3Status unsupported(fmi3Instance instance, const char *what) {
    return instance ? error3(instance, "%s", what) : fmi3Error;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String name, fmi3String token, fmi3String resource_path, fmi3Boolean visible,
    fmi3Boolean logging_on, fmi3InstanceEnvironment env, fmi3LogMessageCallback logger,
    fmi3ClockUpdateCallback clock_update, fmi3LockPreemptionCallback lock,
    fmi3UnlockPreemptionCallback unlock) {
    (void)name; (void)token; (void)resource_path; (void)visible; (void)logging_on;
    (void)clock_update; (void)lock; (void)unlock;
    if (logger) logger(env, fmi3Error, "logStatusError", "fmi3InstantiateScheduledExecution: "
                       "the FMU supports co-simulation and model exchange only");
    return NULL;
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates: the model has no clocks");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clock,
                                      fmi3Float64 time) {
    (void)clock; (void)time;
    return unsupported(instance, "fmi3ActivateModelPartition: no scheduled execution");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode: the model has no structural "
                       "parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode: the model has no structural "
                       "parameters");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr,
                                               size_t *n) {
    (void)vr; (void)n;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies: dependencies are not "
                       "declared");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t element_of_dependent[],
                                       fmi3ValueReference independents[],
                                       size_t element_of_independents[],
                                       fmi3DependencyKind kinds[], size_t n) {
    (void)dependent; (void)element_of_dependent; (void)independents;
    (void)element_of_independents; (void)kinds; (void)n;
    return unsupported(instance, "fmi3GetVariableDependencies: dependencies are not declared");
}
