/* hemofmu runtime: what the two FMI 2.0 files share (never exported: the shared object
 * is built with -fvisibility=hidden). */
#ifndef HM_FMI2_INTERNAL_H
#define HM_FMI2_INTERNAL_H

#include "hm_runtime.h"

/* the states of the FMI 2.0 state machines; S_FAILED is co-simulation's stepFailed (after
 * fmi2DoStep returned fmi2Discard): outputs, status, FMU states, terminate and reset only */
enum { S_INSTANTIATED = 1, S_INIT = 2, S_STEP = 4, S_EVENT = 8, S_CONT = 16, S_TERMINATED = 32,
       S_ERROR = 64, S_FAILED = 128 };
#define S_RUNNING (S_STEP | S_EVENT | S_CONT)
#define S_AFTER_INST (S_INIT | S_RUNNING | S_TERMINATED | S_FAILED)
#define S_ANY (S_INSTANTIATED | S_AFTER_INST)

/* log through the master's callback (fmi2OK messages only with debug logging on) */
void logmsg(hm_instance *inst, fmi2Status status, const char *category, const char *fmt, ...);
/* 1 if the instance is in one of `states`, else log the call-order error and return 0 */
int allowed(hm_instance *inst, const char *fn, int states);
/* log inst->msg (naming the parameters changed since the last good point, if any);
 * fmi2Error puts the instance into the error state, a discarded step into stepFailed */
fmi2Status fail(hm_instance *inst, fmi2Status status);
/* algebraics and modes up to date (re-initialised while in initialization mode) */
int ensure_current(hm_instance *inst);
/* the error for calls about variables of a type the model does not have */
fmi2Status no_such(hm_instance *inst, const char *fn, size_t n);

#endif
