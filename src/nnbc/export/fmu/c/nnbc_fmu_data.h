/* nnbc_fmu_data.h: the data of an nnbc FMU instance, the same behind the FMI 2.0 and the
 * FMI 3.0 interface (nnbc_fmi2.c, nnbc_fmi3.c; part of nnbc, BSD-3-Clause): the model
 * state, the variables by value reference, the sample counter and the phase of the FMI
 * state machine.  An FMU state (get/set/serialize) is a copy of this struct.
 */
#ifndef NNBC_FMU_DATA_H
#define NNBC_FMU_DATA_H

#include <math.h>
#include <string.h>

#include "nnbc_fmu_model.h"

enum { PH_INSTANTIATED, PH_INIT, PH_STEP, PH_TERMINATED, PH_ERROR };

typedef struct {
    nnbc_fmu_model_t m;       /* model state */
    double r[NNBC_FMU_NR];    /* the variables (Real / Float64) by value reference */
    double t0;                /* start time */
    double stop;              /* stop time, if stop_defined */
    long long k;              /* samples since the start */
    int stop_defined;         /* the master set a stop time (setupExperiment/enterInit.) */
    int phase;
} nnbc_data_t;

/* the time of the current sample */
static double now(const nnbc_data_t *d)
{
    return d->t0 + (double)d->k * NNBC_FMU_TS;
}

/* the tolerance of a time comparison: a millionth of a sample */
#define NNBC_TIME_TOL (1e-6 * NNBC_FMU_TS)

/* NULL if n more samples stay within the stop time, else why not (FMI 2.0 4.2.4 and
   FMI 3.0 fmi3EnterInitializationMode: computing past a defined stopTime is an error) */
static const char *past_stop(const nnbc_data_t *d, long long n)
{
    if (d->stop_defined && d->t0 + (double)(d->k + n) * NNBC_FMU_TS > d->stop + NNBC_TIME_TOL)
        return "the step ends past the stop time set by the master";
    return NULL;
}

/* the name of the first output of r that is not finite, NULL if all are */
static const char *nonfinite_output(const double *r)
{
    int i;
    for (i = 0; i < NNBC_FMU_NR; i++)
        if (nnbc_fmu_var_kind[i] == NNBC_VAR_OUTPUT && !isfinite(r[i]))
            return nnbc_fmu_var_name[i];
    return NULL;
}

/* start values, zero history, the outputs of that state: at instantiation and reset */
static void reset_data(nnbc_data_t *d)
{
    memset(d, 0, sizeof *d);
    memcpy(d->r, nnbc_fmu_var_start, sizeof d->r);
    nnbc_fmu_model_init(&d->m, d->r);
    nnbc_fmu_model_outputs(&d->m, d->r);
    d->phase = PH_INSTANTIATED;
}

#endif
