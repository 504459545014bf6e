/* nnbc_fmi2.c: FMI 2.0 co-simulation interface of an nnbc FMU (part of nnbc, BSD-3-Clause).
 *
 * Generic: the model is the generated "nnbc_fmu_model.h/.c" (a state struct, the Real
 * variables by value reference, one-sample step and output functions).  This file keeps
 * the FMI state machine, the variable access rules and the fixed sample time:
 *
 *   - every variable is a Real (an integer code such as "fault" an Integer, held in r[]
 *     as a double), value reference = index into r[];
 *   - a communication step must be a whole number n >= 1 of samples Ts; the inputs are
 *     held over the step (zero-order hold) and the model advances n samples;
 *   - at a communication point the outputs are those of the current sample, computed
 *     from the state (and, for a model with direct feedthrough, the current inputs);
 *   - a non-finite input, parameter or result is an error (fmi2Error with a log
 *     message) from the very step that produces it, never a silent NaN;
 *   - a stop time set by fmi2SetupExperiment is honoured: a step past it is an error.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "nnbc_fmu_data.h" /* the instance data, shared with nnbc_fmi3.c */

typedef struct {
    nnbc_data_t d;
    const fmi2CallbackFunctions *cb;
    char name[128];
    int logging;
} nnbc_inst_t;

static void logmsg(nnbc_inst_t *c, fmi2Status st, const char *cat, const char *fmt, ...)
{
    char buf[512];
    va_list ap;
    if (!c || !c->cb || !c->cb->logger) return;
    if (st == fmi2OK && !c->logging) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->cb->logger(c->cb->componentEnvironment, c->name, st, cat, "%s", buf);
}

static fmi2Status fail(nnbc_inst_t *c, const char *fn, const char *msg)
{
    logmsg(c, fmi2Error, "logStatusError", "%s: %s", fn, msg);
    return fmi2Error;
}

/* ------------------------------------------------------------------ common functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    (void)nCategories;
    (void)categories;
    if (!c) return fmi2Error;
    c->logging = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    nnbc_inst_t *c;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "fmi2Instantiate: only co-simulation");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, NNBC_FMU_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "fmi2Instantiate: GUID %s does not match %s",
                              fmuGUID ? fmuGUID : "(null)", NNBC_FMU_GUID);
        return NULL;
    }
    c = (nnbc_inst_t *)functions->allocateMemory(1, sizeof(nnbc_inst_t));
    if (!c) return NULL;
    memset(c, 0, sizeof *c);
    c->cb = functions;
    c->logging = loggingOn ? 1 : 0;
    snprintf(c->name, sizeof c->name, "%s", instanceName ? instanceName : "nnbc");
    reset_data(&c->d);
    return c;
}

void fmi2FreeInstance(fmi2Component comp)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    if (c) c->cb->freeMemory(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    if (!c) return fmi2Error;
    if (c->d.phase != PH_INSTANTIATED) return fail(c, "fmi2SetupExperiment", "wrong state");
    if (!isfinite(startTime)) return fail(c, "fmi2SetupExperiment", "non-finite start time");
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(c, "fmi2SetupExperiment", "stopTime before startTime (or not a number)");
    c->d.t0 = startTime;
    c->d.stop_defined = stopTimeDefined ? 1 : 0;
    c->d.stop = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    if (!c) return fmi2Error;
    if (c->d.phase != PH_INSTANTIATED) return fail(c, "fmi2EnterInitializationMode", "wrong state");
    c->d.phase = PH_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    const char *msg;
    if (!c) return fmi2Error;
    if (c->d.phase != PH_INIT) return fail(c, "fmi2ExitInitializationMode", "wrong state");
    msg = nnbc_fmu_model_check(c->d.r);
    if (msg) {
        c->d.phase = PH_ERROR;
        return fail(c, "fmi2ExitInitializationMode", msg);
    }
    nnbc_fmu_model_init(&c->d.m, c->d.r);
    nnbc_fmu_model_outputs(&c->d.m, c->d.r);
    c->d.phase = PH_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    if (!c) return fmi2Error;
    c->d.phase = PH_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    if (!c) return fmi2Error;
    reset_data(&c->d);
    return fmi2OK;
}

/* ---------------------------------------------------------------- variable access */
fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    size_t i;
    if (!c) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fail(c, "fmi2GetReal", "null array");
    /* direct feedthrough: the outputs follow the inputs set since the last step */
    if (c->d.phase != PH_ERROR) nnbc_fmu_model_outputs(&c->d.m, c->d.r);
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= NNBC_FMU_NR || nnbc_fmu_var_int[vr[i]])
            return fail(c, "fmi2GetReal", "unknown value reference (or an Integer)");
        value[i] = c->d.r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    size_t i;
    if (!c) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fail(c, "fmi2SetReal", "null array");
    if (c->d.phase == PH_TERMINATED || c->d.phase == PH_ERROR)
        return fail(c, "fmi2SetReal", "wrong state");
    for (i = 0; i < nvr; i++) {
        int kind;
        if (vr[i] >= NNBC_FMU_NR || nnbc_fmu_var_int[vr[i]])
            return fail(c, "fmi2SetReal", "unknown value reference (or an Integer)");
        kind = nnbc_fmu_var_kind[vr[i]];
        if (kind == NNBC_VAR_OUTPUT || kind == NNBC_VAR_CONSTANT) {
            logmsg(c, fmi2Error, "logStatusError", "fmi2SetReal: %s cannot be set",
                   nnbc_fmu_var_name[vr[i]]);
            return fmi2Error;
        }
        if (kind == NNBC_VAR_FIXED && c->d.phase == PH_STEP) {
            logmsg(c, fmi2Error, "logStatusError",
                   "fmi2SetReal: %s is fixed after initialization", nnbc_fmu_var_name[vr[i]]);
            return fmi2Error;
        }
        if (!isfinite(value[i])) {
            logmsg(c, fmi2Error, "logStatusError", "fmi2SetReal: non-finite value for %s",
                   nnbc_fmu_var_name[vr[i]]);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) c->d.r[vr[i]] = value[i];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    size_t i;
    if (!c) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fail(c, "fmi2GetInteger", "null array");
    if (c->d.phase != PH_ERROR) nnbc_fmu_model_outputs(&c->d.m, c->d.r);
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= NNBC_FMU_NR || !nnbc_fmu_var_int[vr[i]])
            return fail(c, "fmi2GetInteger", "not an Integer variable");
        value[i] = (fmi2Integer)c->d.r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((nnbc_inst_t *)comp, "fmi2GetBoolean", "no Boolean variables");
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((nnbc_inst_t *)comp, "fmi2GetString", "no String variables");
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((nnbc_inst_t *)comp, "fmi2SetInteger", "no Integer variables");
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((nnbc_inst_t *)comp, "fmi2SetBoolean", "no Boolean variables");
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((nnbc_inst_t *)comp, "fmi2SetString", "no String variables");
}

/* ---------------------------------------------------------------------- FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    nnbc_data_t *s;
    if (!c || !state) return fmi2Error;
    s = (nnbc_data_t *)*state;
    if (!s) {
        s = (nnbc_data_t *)c->cb->allocateMemory(1, sizeof(nnbc_data_t));
        if (!s) return fail(c, "fmi2GetFMUstate", "out of memory");
    }
    memcpy(s, &c->d, sizeof *s);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    if (!c || !state) return fmi2Error;
    memcpy(&c->d, state, sizeof c->d);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    if (!c || !state) return fmi2Error;
    if (*state) c->cb->freeMemory(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size)
{
    (void)state;
    if (!comp || !size) return fmi2Error;
    *size = sizeof(nnbc_data_t) + sizeof NNBC_FMU_GUID;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    if (!c || !state || !bytes) return fmi2Error;
    if (size < sizeof(nnbc_data_t) + sizeof NNBC_FMU_GUID)
        return fail(c, "fmi2SerializeFMUstate", "buffer too small");
    memcpy(bytes, NNBC_FMU_GUID, sizeof NNBC_FMU_GUID);
    memcpy(bytes + sizeof NNBC_FMU_GUID, state, sizeof(nnbc_data_t));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    nnbc_data_t *s;
    if (!c || !bytes || !state) return fmi2Error;
    if (size != sizeof(nnbc_data_t) + sizeof NNBC_FMU_GUID ||
        memcmp(bytes, NNBC_FMU_GUID, sizeof NNBC_FMU_GUID) != 0)
        return fail(c, "fmi2DeSerializeFMUstate", "not a state of this FMU");
    s = (nnbc_data_t *)*state;
    if (!s) {
        s = (nnbc_data_t *)c->cb->allocateMemory(1, sizeof(nnbc_data_t));
        if (!s) return fail(c, "fmi2DeSerializeFMUstate", "out of memory");
    }
    memcpy(s, bytes + sizeof NNBC_FMU_GUID, sizeof *s);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown;
    (void)nUnknown;
    (void)vKnown;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail((nnbc_inst_t *)comp, "fmi2GetDirectionalDerivative", "not provided");
}

/* -------------------------------------------------------------------- co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((nnbc_inst_t *)comp, "fmi2SetRealInputDerivatives",
                "sampled model: inputs are held over a step");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((nnbc_inst_t *)comp, "fmi2GetRealOutputDerivatives", "not provided");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    double steps, t;
    long long n, j;
    const char *msg;
    int st;
    fmi2Status status = fmi2OK;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    if (c->d.phase != PH_STEP) return fail(c, "fmi2DoStep", "wrong state");
    t = now(&c->d);
    if (!(fabs(currentCommunicationPoint - t) <= 1e-6 * NNBC_FMU_TS)) {
        logmsg(c, fmi2Error, "logStatusError",
               "fmi2DoStep: communication point %.17g is not the FMU's time %.17g",
               currentCommunicationPoint, t);
        return fmi2Error;
    }
    steps = communicationStepSize / NNBC_FMU_TS;
    n = (long long)floor(steps + 0.5);
    if (!(n >= 1 && fabs(steps - (double)n) <= 1e-6)) {
        logmsg(c, fmi2Error, "logStatusError",
               "fmi2DoStep: step size %.17g is not a whole number of samples of %.17g s",
               communicationStepSize, (double)NNBC_FMU_TS);
        return fmi2Error;
    }
    msg = past_stop(&c->d, n);
    if (msg) {
        logmsg(c, fmi2Error, "logStatusError",
               "fmi2DoStep: the step to %.17g s ends past the stop time %.17g s",
               t + (double)n * NNBC_FMU_TS, c->d.stop);
        return fmi2Error;
    }
    msg = nnbc_fmu_model_check(c->d.r);
    if (msg) return fail(c, "fmi2DoStep", msg);
    for (j = 0; j < n; j++) {
        msg = NULL;
        st = nnbc_fmu_model_step(&c->d.m, c->d.r, &msg);
        if (st == NNBC_STEP_ERROR) {
            c->d.phase = PH_ERROR;
            logmsg(c, fmi2Error, "logStatusError", "fmi2DoStep: %s at t = %.17g s",
                   msg ? msg : "step failed", now(&c->d));
            return fmi2Error;
        }
        if (st == NNBC_STEP_WARNING) {
            logmsg(c, fmi2Warning, "logStatusWarning", "fmi2DoStep: %s at t = %.17g s",
                   msg ? msg : "warning", now(&c->d));
            status = fmi2Warning;
        }
        c->d.k += 1;
    }
    nnbc_fmu_model_outputs(&c->d.m, c->d.r);
    msg = nonfinite_output(c->d.r);
    if (msg) { /* the step that produced it fails, not the next one */
        c->d.phase = PH_ERROR;
        logmsg(c, fmi2Error, "logStatusError", "fmi2DoStep: non-finite output %s at t = %.17g s",
               msg, now(&c->d));
        return fmi2Error;
    }
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component comp)
{
    return fail((nnbc_inst_t *)comp, "fmi2CancelStep", "steps are synchronous");
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return fail((nnbc_inst_t *)comp, "fmi2GetStatus", "steps are synchronous");
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    if (!c || !value) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = now(&c->d);
        return fmi2OK;
    }
    return fail(c, "fmi2GetRealStatus", "unsupported status kind");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return fail((nnbc_inst_t *)comp, "fmi2GetIntegerStatus", "unsupported status kind");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value)
{
    nnbc_inst_t *c = (nnbc_inst_t *)comp;
    if (!c || !value) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fail(c, "fmi2GetBooleanStatus", "unsupported status kind");
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return fail((nnbc_inst_t *)comp, "fmi2GetStringStatus", "unsupported status kind");
}
