/* hemofmu web shim: the FMU's fmi2 co-simulation calls behind a handful of plain functions
 * that JavaScript can call through Emscripten (numbers and pointers only), plus the two
 * things a browser has no FMI master for: the logger (each instance keeps its last message,
 * read by hm_web_message) and the allocation callbacks (calloc/free of the module's heap).
 *
 * Nothing of the model is here: the value references, their names and units come from the
 * generated JavaScript API (hemofmu.web.api), rendered from the FMU's variable table.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "hm_model.h"

#define HM_WEB_API __attribute__((used, visibility("default")))
#define HM_WEB_MESSAGE 1024

typedef struct {
    fmi2CallbackFunctions cb;
    fmi2Component fmu;
    char message[HM_WEB_MESSAGE];
} hm_web;

static void web_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                       fmi2String category, fmi2String format, ...) {
    hm_web *w = env;
    va_list args;
    (void)instance; (void)category;
    if (!w || status == fmi2OK) return;
    va_start(args, format);
    vsnprintf(w->message, sizeof w->message, format, args);
    va_end(args);
}

static void *web_allocate(size_t n, size_t size) { return calloc(n, size); }

/* a new co-simulation instance, not yet initialized (set parameters, then hm_web_start) */
HM_WEB_API hm_web *hm_web_new(void) {
    hm_web *w = calloc(1, sizeof *w);
    if (!w) return NULL;
    w->cb.logger = web_logger;
    w->cb.allocateMemory = web_allocate;
    w->cb.freeMemory = free;
    w->cb.componentEnvironment = w;
    w->fmu = fmi2Instantiate("hemofmu", fmi2CoSimulation, HM_GUID, "", &w->cb, fmi2False,
                             fmi2False);
    if (!w->fmu) {
        free(w);
        return NULL;
    }
    return w;
}

HM_WEB_API void hm_web_free(hm_web *w) {
    if (!w) return;
    fmi2FreeInstance(w->fmu);
    free(w);
}

/* the last error or warning the FMU logged ("" if none since hm_web_clear_message) */
HM_WEB_API const char *hm_web_message(hm_web *w) { return w->message; }
HM_WEB_API void hm_web_clear_message(hm_web *w) { w->message[0] = '\0'; }

/* setup (start time t0, s), enter and exit initialization mode */
HM_WEB_API int hm_web_start(hm_web *w, double t0) {
    int status = fmi2SetupExperiment(w->fmu, fmi2False, 0.0, t0, fmi2False, 0.0);
    if (status <= fmi2Warning) status = fmi2EnterInitializationMode(w->fmu);
    if (status <= fmi2Warning) status = fmi2ExitInitializationMode(w->fmu);
    return status;
}

/* fmi2Reset: back to instantiated, every value at its start (set again, then start) */
HM_WEB_API int hm_web_reset(hm_web *w) { return fmi2Reset(w->fmu); }

HM_WEB_API int hm_web_set(hm_web *w, unsigned vr, double value) {
    fmi2ValueReference r = vr;
    return fmi2SetReal(w->fmu, &r, 1, &value);
}

/* n values at once (vrs and values in the module's heap) */
HM_WEB_API int hm_web_set_many(hm_web *w, const unsigned *vrs, unsigned n,
                               const double *values) {
    return fmi2SetReal(w->fmu, vrs, n, values);
}

HM_WEB_API int hm_web_get_many(hm_web *w, const unsigned *vrs, unsigned n, double *values) {
    return fmi2GetReal(w->fmu, vrs, n, values);
}

/* one fmi2DoStep from t (s) over h (s) */
HM_WEB_API int hm_web_step(hm_web *w, double t, double h) {
    return fmi2DoStep(w->fmu, t, h, fmi2True);
}

/* a copy of the instance's state (NULL on failure); restore with hm_web_restore */
HM_WEB_API void *hm_web_save(hm_web *w) {
    fmi2FMUstate state = NULL;
    return fmi2GetFMUstate(w->fmu, &state) <= fmi2Warning ? state : NULL;
}

HM_WEB_API int hm_web_restore(hm_web *w, void *state) { return fmi2SetFMUstate(w->fmu, state); }

HM_WEB_API int hm_web_free_state(hm_web *w, void *state) {
    fmi2FMUstate s = state;
    return fmi2FreeFMUstate(w->fmu, &s);
}
