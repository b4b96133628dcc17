/* What the C files of AUVPlantNative.fmu share: the variable table (plant_model.h, generated), the
 * instance and the functions of plant_policy.c and plant_step.c. */
#ifndef PLANT_INSTANCE_H
#define PLANT_INSTANCE_H

#include <stddef.h>

#include "fmi2Functions.h"

typedef enum { VAR_REAL, VAR_BOOLEAN } VarType;
typedef enum { CAUS_INPUT, CAUS_PARAMETER, CAUS_OUTPUT } Causality;
typedef enum { CHECK_NONE, CHECK_FINITE, CHECK_RANGE, CHECK_LIMIT } Check;
typedef struct {
    const char *name;
    VarType type;
    Causality causality;
    double start, lo, hi;   /* accepted values lo <= v <= hi (CHECK_RANGE, CHECK_LIMIT) */
    Check check;
    const char *bound;      /* "[min, max] unit" or "+-limit unit", as the Python FMU words it */
    int min_param, max_param;   /* value references of the parameters that bound it too, or -1 */
    const char *unit;       /* " rad", " N", ... or "" */
} VarInfo;

#include "plant_model.h"

#define FAILURE_LEN 512
#define MAX_SUBSTEPS 1e9    /* a step of more than 1e6 s (1e9 RK4 sub-steps) is refused */

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEP_COMPLETE, PHASE_TERMINATED } Phase;

typedef struct {            /* everything an FMU state holds */
    double v[N_VARS];       /* every variable by value reference (Booleans as 0/1) */
    double x[6];            /* [x, y, psi, u, v, r] */
    double rudder_applied;  /* rudder angle applied over the last step [rad] */
    int latched;            /* stuck-at-current fault holds the rudder at latched_angle */
    double latched_angle;
    double last_time;       /* end of the last successful step (fmi2LastSuccessfulTime); the start time before */
    int stop_defined;       /* fmi2SetupExperiment's stop time: a step ending past it is refused */
    double stop_time;
    int refused;            /* the last step (at refused_at) was refused for a bad input */
    double refused_at;
    char failure[FAILURE_LEN];  /* non-empty: the instance failed (latched), steps are refused */
} Core;

typedef struct {
    char tag[64];           /* MODEL_GUID: a serialized state from another FMU is refused */
    Core core;
    int phase;              /* the FMI state it was taken in, restored with it */
} Snapshot;

typedef struct {
    Core c;
    Phase phase;
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int logging_on;
} Instance;

/* plant_policy.c: messages and the input policy of fmu_common/slave.py */
void py_repr(double v, char *out, size_t n);
void log_msg(const Instance *in, fmi2Status status, const char *fmt, ...);
fmi2Status fail(Instance *in, const char *fmt, ...);
int refusal(const Instance *in, fmi2ValueReference vr, char *out, size_t n);
int first_refused(const Instance *in, Causality causality, char *out, size_t n);
int parameter_problem(const Instance *in, char *out, size_t n);

/* plant_step.c: the plant of fmu_plant/plant.py (AUVPlant.on_exit_initialization, AUVPlantModel.advance) */
fmi2Status plant_initialise(Instance *in);
fmi2Status plant_step(Instance *in, double t, double h);

#endif
