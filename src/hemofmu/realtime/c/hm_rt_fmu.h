/* hemofmu real-time runner: one co-simulation instance of an FMU's shared library, loaded
 * with dlopen and driven through its fmi2 functions. */
#ifndef HM_RT_FMU_H
#define HM_RT_FMU_H

#include "fmi2Functions.h"

typedef struct {
    void *library;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
} rt_fmu;

/* load `so`, instantiate (guid, resources URI), set the start values (vr, value pairs) and
 * initialize at t = 0; 0 on success, else -1 with the reason on stderr */
int rt_fmu_open(rt_fmu *fmu, const char *so, const char *guid, const char *resources,
                const fmi2ValueReference *start_vr, const double *start_value, int n_start);
void rt_fmu_close(rt_fmu *fmu);

#endif
