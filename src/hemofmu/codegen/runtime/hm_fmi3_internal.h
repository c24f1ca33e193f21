/* hemofmu runtime: what the FMI 3.0 files share (never exported: the shared object is
 * built with -fvisibility=hidden). */
#ifndef HM_FMI3_INTERNAL_H
#define HM_FMI3_INTERNAL_H

#include "hm_runtime.h"
#include "hm_kernel_adj.h"

/* the states of the FMI 3.0 state machines (model exchange and co-simulation, as the
 * standard's tables, docs/2_3_common_states.adoc and 4_2_co-simulation_api.adoc of
 * modelica/fmi-standard; configuration, reconfiguration, clock activation and intermediate
 * update modes are never entered). A call that returns fmi3Error leaves the instance
 * Terminated, as the standard says; a call refused for the state it came in changes nothing */
enum { S_INSTANTIATED = 1, S_INIT = 2, S_STEP = 4, S_EVENT = 8, S_CONT = 16, S_TERMINATED = 32 };
#define S_RUNNING (S_STEP | S_EVENT | S_CONT)
#define S_VALUES (S_INSTANTIATED | S_INIT | S_RUNNING | S_TERMINATED)
#define S_ANY S_VALUES

/* the interface types, in hm_instance.type */
enum { HM_ME = 1, HM_CS = 2 };

/* value references after the variable table's (codegen/render3.py): the independent
 * variable time, then one event indicator per mode */
#define HM_VR_TIME HM_VR_END
#define HM_VR_INDICATOR (HM_VR_END + 1)
#define HM_VR_END3 (HM_VR_INDICATOR + HM_NM)

/* the event indicators' hysteresis (as FMI 2.0's, hm_fmi2_modes.c) */
#define HM_EVENT_EPS 1e-7

/* log through the importer's callback (fmi3OK messages only with debug logging on) */
void logmsg3(hm_instance *inst, fmi3Status status, const char *fmt, ...);
/* log an error, which leaves the instance Terminated (the standard); returns fmi3Error */
fmi3Status error3(hm_instance *inst, const char *fmt, ...);
/* 1 if the instance is in one of `states` (and, unless 0, of interface type `type`), else
 * log the call-order error (the instance is then Terminated) and return 0 */
int allowed3(hm_instance *inst, const char *fn, int states, int type);
/* log inst->msg (naming the parameters changed since the last good point, if any); with
 * fmi3Error the instance is Terminated */
fmi3Status fail3(hm_instance *inst, fmi3Status status);
/* algebraics and modes up to date (re-initialised while in initialization mode) */
int current3(hm_instance *inst);
/* the event indicators g (HM_NM of them): the guards shifted by the hysteresis */
void indicators3(hm_instance *inst, double *g);
/* the error for calls about variables of a type the model does not have */
fmi3Status no_such3(hm_instance *inst, const char *fn, size_t n);

#endif
