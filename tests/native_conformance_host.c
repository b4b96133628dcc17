/*
 * A strict FMI 2.0 host in C for the native plant (tests/test_fmi_conformance3.py, issue 29): no Python
 * in the process. Linux (dlopen) and win64 under Wine (LoadLibrary), from this one file.
 *
 *   host <AUVPlantNative.so|.dll> <guid> <vr m> <vr psi0> <vr psi> <vr T3> <vr u>
 *
 * Prints "CHECK <name> ok" or "CHECK <name> FAIL <detail>" per check and exits 0 only if all are ok:
 * an output read in Initialization Mode follows what was set; the last successful time is the start time
 * before the first step; a step past the defined stop time is an error and changes nothing; a state of an
 * instance with other parameters continues bit for bit in another instance, stop time included; a
 * truncated state is refused and changes nothing.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifdef _WIN32
#include <windows.h>
#define OPEN(path) ((void *)LoadLibraryA(path))
#define SYMBOL(lib, name) ((void *)GetProcAddress((HMODULE)(lib), name))
#else
#include <dlfcn.h>
#define OPEN(path) dlopen(path, RTLD_NOW | RTLD_LOCAL)
#define SYMBOL(lib, name) dlsym(lib, name)
#endif

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env; (void)name; (void)status; (void)category; (void)message;   /* the checks read statuses */
}

static int failures = 0;

static void check(const char *name, int ok, const char *fmt, ...)
{
    char detail[256] = "";
    va_list args;
    va_start(args, fmt);
    vsnprintf(detail, sizeof detail, fmt, args);
    va_end(args);
    printf("CHECK %s %s%s%s\n", name, ok ? "ok" : "FAIL", ok ? "" : " ", ok ? "" : detail);
    failures += !ok;
}

#define FN(name) name##TYPE *name = (name##TYPE *)SYMBOL(lib, #name)

int main(int argc, char **argv)
{
    if (argc != 8) {
        fprintf(stderr, "usage: %s <binary> <guid> <vr m> <vr psi0> <vr psi> <vr T3> <vr u>\n", argv[0]);
        return 2;
    }
    void *lib = OPEN(argv[1]);
    if (lib == NULL) {
        printf("cannot load %s\n", argv[1]);
        return 2;
    }
    fmi2ValueReference m = (fmi2ValueReference)atoi(argv[3]), psi0 = (fmi2ValueReference)atoi(argv[4]),
        psi = (fmi2ValueReference)atoi(argv[5]), T3 = (fmi2ValueReference)atoi(argv[6]),
        u = (fmi2ValueReference)atoi(argv[7]);
    FN(fmi2Instantiate); FN(fmi2FreeInstance); FN(fmi2SetupExperiment); FN(fmi2EnterInitializationMode);
    FN(fmi2ExitInitializationMode); FN(fmi2SetReal); FN(fmi2GetReal); FN(fmi2DoStep); FN(fmi2GetRealStatus);
    FN(fmi2GetFMUstate); FN(fmi2FreeFMUstate); FN(fmi2SerializedFMUstateSize); FN(fmi2SerializeFMUstate);
    FN(fmi2DeSerializeFMUstate); FN(fmi2SetFMUstate);
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component a = fmi2Instantiate("a", fmi2CoSimulation, argv[2], "file:///unused", &callbacks, 0, 0);
    fmi2Component b = fmi2Instantiate("b", fmi2CoSimulation, argv[2], "file:///unused", &callbacks, 0, 0);
    if (a == NULL || b == NULL) {
        printf("instantiate failed\n");
        return 2;
    }
    fmi2Real value = 0.0, heavy = 35.0, thrust = 100.0, angle, wrong = 0.0;

    /* A: other parameters, a start and a stop time */
    fmi2SetupExperiment(a, fmi2False, 0.0, 0.5, fmi2True, 0.6);
    fmi2SetReal(a, &m, 1, &heavy);
    fmi2EnterInitializationMode(a);
    int in_init = 1;
    for (angle = 0.2; angle > -1.5; angle -= 1.2) {
        fmi2SetReal(a, &psi0, 1, &angle);
        if (fmi2GetReal(a, &psi, 1, &value) != fmi2OK || value != angle) {
            in_init = 0;
            wrong = angle;
        }
    }
    check("initialization_mode_output", in_init, "psi = %.17g after psi0 = %.17g", value, wrong);
    fmi2ExitInitializationMode(a);
    check("last_successful_time_is_the_start", fmi2GetRealStatus(a, fmi2LastSuccessfulTime, &value) == fmi2OK
          && value == 0.5, "%.17g", value);
    fmi2SetReal(a, &T3, 1, &thrust);
    fmi2DoStep(a, 0.5, 0.05, fmi2True);
    fmi2FMUstate state = NULL;
    size_t size = 0;
    fmi2GetFMUstate(a, &state);
    fmi2SerializedFMUstateSize(a, state, &size);
    fmi2Byte *bytes = malloc(size);
    fmi2SerializeFMUstate(a, state, bytes, size);
    fmi2FreeFMUstate(a, &state);
    fmi2Real u_a, u_after;
    fmi2DoStep(a, 0.55, 0.05, fmi2True);
    fmi2GetReal(a, &u, 1, &u_a);
    fmi2Status past = fmi2DoStep(a, 0.6, 0.01, fmi2True);
    fmi2GetReal(a, &u, 1, &u_after);
    check("a_step_past_the_stop_time", past == fmi2Error && u_after == u_a, "status %d, u %.17g -> %.17g", past,
          u_a, u_after);

    /* B: start values, then A's state */
    fmi2SetupExperiment(b, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(b);
    fmi2ExitInitializationMode(b);
    fmi2Status restored = fmi2DeSerializeFMUstate(b, bytes, size, &state);
    restored = restored == fmi2OK ? fmi2SetFMUstate(b, state) : restored;
    fmi2FreeFMUstate(b, &state);
    fmi2Real u_b;
    fmi2SetReal(b, &T3, 1, &thrust);
    fmi2DoStep(b, 0.55, 0.05, fmi2True);
    fmi2GetReal(b, &u, 1, &u_b);
    check("a_state_continues_in_another_instance", restored == fmi2OK && u_b == u_a, "status %d, u %.17g vs %.17g",
          restored, u_b, u_a);
    check("the_stop_time_comes_with_the_state", fmi2DoStep(b, 0.6, 0.01, fmi2True) == fmi2Error, "");
    fmi2Status truncated = fmi2DeSerializeFMUstate(b, bytes, size - 8, &state);
    fmi2GetReal(b, &u, 1, &value);
    check("a_truncated_state_is_refused", truncated == fmi2Error && value == u_b, "status %d", truncated);

    free(bytes);
    fmi2FreeInstance(a);
    fmi2FreeInstance(b);
    printf("%d failed\n", failures);
    return failures ? 1 : 0;
}
