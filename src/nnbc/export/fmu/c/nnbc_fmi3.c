/* nnbc_fmi3.c: FMI 3.0 co-simulation interface of an nnbc FMU (part of nnbc, BSD-3-Clause).
 *
 * The FMI 3.0 counterpart of nnbc_fmi2.c, on the same generated model
 * ("nnbc_fmu_model.h/.c"): every variable is a Float64 (an integer code such as
 * "fault" an Int32, held in r[] as a double), value reference = index into r[], plus the independent variable "time" (value reference NNBC_FMU_NR); a
 * communication step is a whole number n >= 1 of samples Ts with the inputs held; the
 * outputs at a communication point are those of the current sample; a non-finite input,
 * parameter or result is an error with a log message from the very step that produces
 * it; a stop time set by fmi3EnterInitializationMode is honoured (a step past it is an
 * error).  No event mode, no intermediate
 * update, no early return.  The functions of other interface types and data types are
 * at the end (generated): they return fmi3Error.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "nnbc_fmu_data.h" /* the instance data, shared with nnbc_fmi2.c */

typedef struct {
    nnbc_data_t d;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    char name[128];
    int logging;
} nnbc_inst_t;

static void logmsg(nnbc_inst_t *c, fmi3Status st, const char *cat, const char *fmt, ...)
{
    char buf[512];
    va_list ap;
    if (!c || !c->log) return;
    if (st == fmi3OK && !c->logging) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->log(c->env, st, cat, buf);
}

static fmi3Status fail(nnbc_inst_t *c, const char *fn, const char *msg)
{
    logmsg(c, fmi3Error, "logStatusError", "%s: %s", fn, msg);
    return fmi3Error;
}

/* ------------------------------------------------------------------ common functions */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[])
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    (void)nCategories;
    (void)categories;
    if (!c) return fmi3Error;
    c->logging = loggingOn ? 1 : 0;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    nnbc_inst_t *c;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (!instantiationToken || strcmp(instantiationToken, NNBC_FMU_GUID) != 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: instantiationToken does not match");
        return NULL;
    }
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: no event mode, no intermediate update");
        return NULL;
    }
    c = (nnbc_inst_t *)calloc(1, sizeof(nnbc_inst_t));
    if (!c) return NULL;
    c->env = instanceEnvironment;
    c->log = logMessage;
    c->logging = loggingOn ? 1 : 0;
    snprintf(c->name, sizeof c->name, "%s", instanceName ? instanceName : "nnbc");
    reset_data(&c->d);
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: only co-simulation");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: only co-simulation");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    (void)toleranceDefined;
    (void)tolerance;
    if (!c) return fmi3Error;
    if (c->d.phase != PH_INSTANTIATED) return fail(c, "fmi3EnterInitializationMode", "wrong state");
    if (!isfinite(startTime)) return fail(c, "fmi3EnterInitializationMode", "non-finite start time");
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(c, "fmi3EnterInitializationMode", "stopTime before startTime (or not a number)");
    c->d.t0 = startTime;
    c->d.stop_defined = stopTimeDefined ? 1 : 0;
    c->d.stop = stopTimeDefined ? stopTime : 0.0;
    c->d.phase = PH_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    const char *msg;
    if (!c) return fmi3Error;
    if (c->d.phase != PH_INIT) return fail(c, "fmi3ExitInitializationMode", "wrong state");
    msg = nnbc_fmu_model_check(c->d.r);
    if (msg) {
        c->d.phase = PH_ERROR;
        return fail(c, "fmi3ExitInitializationMode", msg);
    }
    nnbc_fmu_model_init(&c->d.m, c->d.r);
    nnbc_fmu_model_outputs(&c->d.m, c->d.r);
    c->d.phase = PH_STEP;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    if (!c) return fmi3Error;
    return c->d.phase == PH_STEP ? fmi3OK : fail(c, "fmi3EnterStepMode", "wrong state");
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    if (!c) return fmi3Error;
    c->d.phase = PH_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    if (!c) return fmi3Error;
    reset_data(&c->d);
    return fmi3OK;
}

/* ---------------------------------------------------------------- variable access */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    size_t i;
    if (!c) return fmi3Error;
    if (nValues != nValueReferences) return fail(c, "fmi3GetFloat64", "nValues != nValueReferences");
    if (nValueReferences > 0 && (!valueReferences || !values))
        return fail(c, "fmi3GetFloat64", "null array");
    if (c->d.phase != PH_ERROR) nnbc_fmu_model_outputs(&c->d.m, c->d.r);
    for (i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        if (vr == NNBC_FMU_NR) {
            values[i] = now(&c->d);
        } else if (vr < NNBC_FMU_NR && !nnbc_fmu_var_int[vr]) {
            values[i] = c->d.r[vr];
        } else {
            return fail(c, "fmi3GetFloat64", "unknown value reference");
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    size_t i;
    if (!c) return fmi3Error;
    if (nValues != nValueReferences) return fail(c, "fmi3SetFloat64", "nValues != nValueReferences");
    if (nValueReferences > 0 && (!valueReferences || !values))
        return fail(c, "fmi3SetFloat64", "null array");
    if (c->d.phase == PH_TERMINATED || c->d.phase == PH_ERROR)
        return fail(c, "fmi3SetFloat64", "wrong state");
    for (i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        int kind;
        if (vr >= NNBC_FMU_NR || nnbc_fmu_var_int[vr])
            return fail(c, "fmi3SetFloat64", "unknown or read-only value reference");
        kind = nnbc_fmu_var_kind[vr];
        if (kind == NNBC_VAR_OUTPUT || kind == NNBC_VAR_CONSTANT) {
            logmsg(c, fmi3Error, "logStatusError", "fmi3SetFloat64: %s cannot be set",
                   nnbc_fmu_var_name[vr]);
            return fmi3Error;
        }
        if (kind == NNBC_VAR_FIXED && c->d.phase == PH_STEP) {
            logmsg(c, fmi3Error, "logStatusError",
                   "fmi3SetFloat64: %s is fixed after initialization", nnbc_fmu_var_name[vr]);
            return fmi3Error;
        }
        if (!isfinite(values[i])) {
            logmsg(c, fmi3Error, "logStatusError", "fmi3SetFloat64: non-finite value for %s",
                   nnbc_fmu_var_name[vr]);
            return fmi3Error;
        }
    }
    for (i = 0; i < nValueReferences; i++) c->d.r[valueReferences[i]] = values[i];
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    size_t i;
    if (!c) return fmi3Error;
    if (nValues != nValueReferences) return fail(c, "fmi3GetInt32", "nValues != nValueReferences");
    if (nValueReferences > 0 && (!valueReferences || !values))
        return fail(c, "fmi3GetInt32", "null array");
    if (c->d.phase != PH_ERROR) nnbc_fmu_model_outputs(&c->d.m, c->d.r);
    for (i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        if (vr >= NNBC_FMU_NR || !nnbc_fmu_var_int[vr])
            return fail(c, "fmi3GetInt32", "not an Int32 variable");
        values[i] = (fmi3Int32)c->d.r[vr];
    }
    return fmi3OK;
}

/* ---------------------------------------------------------------------- FMU state */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    nnbc_data_t *s;
    if (!c || !FMUState) return fmi3Error;
    s = (nnbc_data_t *)*FMUState;
    if (!s) {
        s = (nnbc_data_t *)malloc(sizeof(nnbc_data_t));
        if (!s) return fail(c, "fmi3GetFMUState", "out of memory");
    }
    memcpy(s, &c->d, sizeof *s);
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    if (!c || !FMUState) return fmi3Error;
    memcpy(&c->d, FMUState, sizeof c->d);
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    if (!instance || !FMUState) return fmi3Error;
    free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size)
{
    (void)FMUState;
    if (!instance || !size) return fmi3Error;
    *size = sizeof(nnbc_data_t) + sizeof NNBC_FMU_GUID;
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    if (!c || !FMUState || !serializedState) return fmi3Error;
    if (size < sizeof(nnbc_data_t) + sizeof NNBC_FMU_GUID)
        return fail(c, "fmi3SerializeFMUState", "buffer too small");
    memcpy(serializedState, NNBC_FMU_GUID, sizeof NNBC_FMU_GUID);
    memcpy(serializedState + sizeof NNBC_FMU_GUID, FMUState, sizeof(nnbc_data_t));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    nnbc_data_t *s;
    if (!c || !serializedState || !FMUState) return fmi3Error;
    if (size != sizeof(nnbc_data_t) + sizeof NNBC_FMU_GUID ||
        memcmp(serializedState, NNBC_FMU_GUID, sizeof NNBC_FMU_GUID) != 0)
        return fail(c, "fmi3DeserializeFMUState", "not a state of this FMU");
    s = (nnbc_data_t *)*FMUState;
    if (!s) {
        s = (nnbc_data_t *)malloc(sizeof(nnbc_data_t));
        if (!s) return fail(c, "fmi3DeserializeFMUState", "out of memory");
    }
    memcpy(s, serializedState + sizeof NNBC_FMU_GUID, sizeof *s);
    *FMUState = s;
    return fmi3OK;
}

/* -------------------------------------------------------------------- co-simulation */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    nnbc_inst_t *c = (nnbc_inst_t *)instance;
    double steps, t;
    long long n, j;
    const char *msg;
    int st;
    fmi3Status status = fmi3OK;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi3Error;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = now(&c->d);
    if (c->d.phase != PH_STEP) return fail(c, "fmi3DoStep", "wrong state");
    t = now(&c->d);
    if (!(fabs(currentCommunicationPoint - t) <= 1e-6 * NNBC_FMU_TS)) {
        logmsg(c, fmi3Error, "logStatusError",
               "fmi3DoStep: communication point %.17g is not the FMU's time %.17g",
               currentCommunicationPoint, t);
        return fmi3Error;
    }
    steps = communicationStepSize / NNBC_FMU_TS;
    n = (long long)floor(steps + 0.5);
    if (!(n >= 1 && fabs(steps - (double)n) <= 1e-6)) {
        logmsg(c, fmi3Error, "logStatusError",
               "fmi3DoStep: step size %.17g is not a whole number of samples of %.17g s",
               communicationStepSize, (double)NNBC_FMU_TS);
        return fmi3Error;
    }
    msg = past_stop(&c->d, n);
    if (msg) {
        logmsg(c, fmi3Error, "logStatusError",
               "fmi3DoStep: the step to %.17g s ends past the stop time %.17g s",
               t + (double)n * NNBC_FMU_TS, c->d.stop);
        return fmi3Error;
    }
    msg = nnbc_fmu_model_check(c->d.r);
    if (msg) return fail(c, "fmi3DoStep", msg);
    for (j = 0; j < n; j++) {
        msg = NULL;
        st = nnbc_fmu_model_step(&c->d.m, c->d.r, &msg);
        if (st == NNBC_STEP_ERROR) {
            c->d.phase = PH_ERROR;
            logmsg(c, fmi3Error, "logStatusError", "fmi3DoStep: %s at t = %.17g s",
                   msg ? msg : "step failed", now(&c->d));
            if (lastSuccessfulTime) *lastSuccessfulTime = now(&c->d);
            return fmi3Error;
        }
        if (st == NNBC_STEP_WARNING) {
            logmsg(c, fmi3Warning, "logStatusWarning", "fmi3DoStep: %s at t = %.17g s",
                   msg ? msg : "warning", now(&c->d));
            status = fmi3Warning;
        }
        c->d.k += 1;
    }
    nnbc_fmu_model_outputs(&c->d.m, c->d.r);
    msg = nonfinite_output(c->d.r);
    if (msg) { /* the step that produced it fails, not the next one */
        c->d.phase = PH_ERROR;
        logmsg(c, fmi3Error, "logStatusError", "fmi3DoStep: non-finite output %s at t = %.17g s",
               msg, now(&c->d));
        return fmi3Error;
    }
    if (lastSuccessfulTime) *lastSuccessfulTime = now(&c->d);
    return status;
}
