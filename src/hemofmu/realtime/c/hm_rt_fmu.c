/* hemofmu real-time runner: loading an FMU's shared library and initializing one
 * co-simulation instance (the FMI 2.0 calls fmu/instance.py makes through fmpy). */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "hm_rt_fmu.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s %d %s] ", name, (int)status, category);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void *allocate(size_t n, size_t size) { return calloc(n, size); }

static const fmi2CallbackFunctions CALLBACKS = {logger, allocate, free, NULL, NULL};

#define RT_BIND(field, symbol) \
    if (!(fmu->field = (symbol##TYPE *)dlsym(fmu->library, #symbol))) { \
        fprintf(stderr, "hm_rt_runner: %s not in %s\n", #symbol, so); return -1; }

int rt_fmu_open(rt_fmu *fmu, const char *so, const char *guid, const char *resources,
                const fmi2ValueReference *start_vr, const double *start_value, int n_start) {
    fmu->library = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!fmu->library) {
        fprintf(stderr, "hm_rt_runner: cannot load %s: %s\n", so, dlerror());
        return -1;
    }
    RT_BIND(instantiate, fmi2Instantiate)
    RT_BIND(free_instance, fmi2FreeInstance)
    RT_BIND(setup, fmi2SetupExperiment)
    RT_BIND(enter_init, fmi2EnterInitializationMode)
    RT_BIND(exit_init, fmi2ExitInitializationMode)
    RT_BIND(set_real, fmi2SetReal)
    RT_BIND(get_real, fmi2GetReal)
    RT_BIND(do_step, fmi2DoStep)
    RT_BIND(terminate, fmi2Terminate)
    fmu->c = fmu->instantiate("patient", fmi2CoSimulation, guid, resources, &CALLBACKS,
                              fmi2False, fmi2False);
    if (!fmu->c) {
        fprintf(stderr, "hm_rt_runner: fmi2Instantiate failed\n");
        return -1;
    }
    if (fmu->setup(fmu->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        (n_start && fmu->set_real(fmu->c, start_vr, (size_t)n_start, start_value) != fmi2OK) ||
        fmu->enter_init(fmu->c) != fmi2OK || fmu->exit_init(fmu->c) != fmi2OK) {
        fprintf(stderr, "hm_rt_runner: the FMU did not initialize\n");
        return -1;
    }
    return 0;
}

void rt_fmu_close(rt_fmu *fmu) {
    if (fmu->c) {
        fmu->terminate(fmu->c);
        fmu->free_instance(fmu->c);
    }
    if (fmu->library) dlclose(fmu->library);
}
