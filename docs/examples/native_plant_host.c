/* A minimal FMI 2.0 co-simulation host in C for AUVPlantNative.fmu (or any FMU with Real and Boolean
 * ports and String parameters, e.g. GuidanceNative.fmu): no Python anywhere in the process. Linux (dlopen) and Windows (LoadLibrary) alike.
 *
 *   cc docs/examples/native_plant_host.c -o native_plant_host -ldl
 *   ./native_plant_host <unzipped>/binaries/linux64/AUVPlantNative.so '<guid>' [options] < schedule.txt
 *
 * options: --resources URI   fmuResourceLocation for fmi2Instantiate (a Python FMU needs its resources/)
 *          --time            print, instead of the outputs, each step's wall time: "t cycle doStep" [s],
 *                            the cycle being set inputs, doStep, get outputs (CLOCK_MONOTONIC)
 *          --string VR=TEXT  a String parameter, set before fmi2EnterInitializationMode (repeatable)
 *
 * stdin: a header, then one row per communication point (whitespace-separated):
 *   R n vr_1 .. vr_n         Real inputs, set before every step
 *   B m vr_1 .. vr_m         Boolean inputs (0/1)
 *   O k vr_1 .. vr_k         Real outputs, printed after initialisation and after every step
 *   P j vr_1 value_1 ..      Real parameters, set before fmi2EnterInitializationMode
 *   t h r_1 .. r_n b_1 .. b_m   (the first row's inputs are set during initialisation too)
 * stdout: one line per communication point, "t y_1 .. y_k" with 17 significant digits; the last
 * line says whether a libpython is mapped into the process (Linux). Exit 1 on a non-OK status.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifdef _WIN32
#include <windows.h>
#define LOAD(path) ((void *)LoadLibraryA(path))
#define SYMBOL(lib, name) ((void *)GetProcAddress((HMODULE)(lib), name))
#else
#include <dlfcn.h>
#define LOAD(path) dlopen(path, RTLD_NOW | RTLD_LOCAL)
#define SYMBOL(lib, name) dlsym(lib, name)
#endif

#include "fmi2Functions.h"

#define MAXV 64

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] status %d %s: ", name, (int)status, category);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fprintf(stderr, "\n");
}

static int read_list(const char *tag, int *n, unsigned *vr, double *value) {
    char t[4];
    int i;
    if (scanf("%3s %d", t, n) != 2 || strcmp(t, tag) != 0 || *n < 0 || *n > MAXV) return 0;
    for (i = 0; i < *n; i++) {
        if (scanf("%u", &vr[i]) != 1) return 0;
        if (value && scanf("%lf", &value[i]) != 1) return 0;
    }
    return 1;
}

static double now(void) {
#ifdef _WIN32
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
#endif
}

#define CHECK(call) do { fmi2Status s_ = (call); if (s_ != fmi2OK) { \
    fprintf(stderr, "%s returned status %d\n", #call, (int)s_); return 1; } } while (0)

int main(int argc, char **argv) {
    void *lib;
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2SetStringTYPE *set_string;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2Component c;
    unsigned rvr[MAXV], bvr[MAXV], ovr[MAXV], pvr[MAXV], svr[MAXV];
    fmi2String sval[MAXV];
    double pval[MAXV], r[MAXV], y[MAXV], t, h, t0, t1, t2, t3;
    fmi2Boolean b[MAXV];
    int nr, nb, no, np, ns = 0, i, first = 1, python = 0, timing = 0;
    const char *resources = "";

    for (i = 3; i < argc; i++) {
        if (strcmp(argv[i], "--time") == 0) timing = 1;
        else if (strcmp(argv[i], "--resources") == 0 && i + 1 < argc) resources = argv[++i];
        else if (strcmp(argv[i], "--string") == 0 && i + 1 < argc && ns < MAXV && strchr(argv[i + 1], '=')) {
            svr[ns] = (unsigned)strtoul(argv[++i], NULL, 10);
            sval[ns++] = strchr(argv[i], '=') + 1;
        }
        else argc = 0;
    }
    if (argc < 3) {
        fprintf(stderr, "usage: %s <FMU shared library> <GUID> [--resources URI] [--time] [--string VR=TEXT]... "
                "< schedule\n", argv[0]);
        return 2;
    }
    lib = LOAD(argv[1]);
    if (lib == NULL) { fprintf(stderr, "cannot load %s\n", argv[1]); return 1; }
    instantiate = (fmi2InstantiateTYPE *)SYMBOL(lib, "fmi2Instantiate");
    setup = (fmi2SetupExperimentTYPE *)SYMBOL(lib, "fmi2SetupExperiment");
    enter = (fmi2EnterInitializationModeTYPE *)SYMBOL(lib, "fmi2EnterInitializationMode");
    exit_init = (fmi2ExitInitializationModeTYPE *)SYMBOL(lib, "fmi2ExitInitializationMode");
    set_real = (fmi2SetRealTYPE *)SYMBOL(lib, "fmi2SetReal");
    set_boolean = (fmi2SetBooleanTYPE *)SYMBOL(lib, "fmi2SetBoolean");
    set_string = (fmi2SetStringTYPE *)SYMBOL(lib, "fmi2SetString");
    get_real = (fmi2GetRealTYPE *)SYMBOL(lib, "fmi2GetReal");
    do_step = (fmi2DoStepTYPE *)SYMBOL(lib, "fmi2DoStep");
    terminate = (fmi2TerminateTYPE *)SYMBOL(lib, "fmi2Terminate");
    free_instance = (fmi2FreeInstanceTYPE *)SYMBOL(lib, "fmi2FreeInstance");
    if (!instantiate || !setup || !enter || !exit_init || !set_real || !set_boolean || !set_string || !get_real || !do_step
        || !terminate || !free_instance) {
        fprintf(stderr, "%s lacks an FMI 2.0 co-simulation function\n", argv[1]);
        return 1;
    }
    if (!read_list("R", &nr, rvr, NULL) || !read_list("B", &nb, bvr, NULL) || !read_list("O", &no, ovr, NULL)
        || !read_list("P", &np, pvr, pval)) {
        fprintf(stderr, "bad schedule header\n");
        return 2;
    }
    c = instantiate("plant", fmi2CoSimulation, argv[2], resources, &callbacks, fmi2False, fmi2True);
    if (c == NULL) { fprintf(stderr, "fmi2Instantiate failed\n"); return 1; }
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(set_real(c, pvr, (size_t)np, pval));
    if (ns > 0) CHECK(set_string(c, svr, (size_t)ns, sval));
    CHECK(enter(c));
    while (scanf("%lf %lf", &t, &h) == 2) {
        for (i = 0; i < nr; i++) if (scanf("%lf", &r[i]) != 1) return 2;
        for (i = 0; i < nb; i++) { int v; if (scanf("%d", &v) != 1) return 2; b[i] = v ? fmi2True : fmi2False; }
        if (first) {
            CHECK(set_real(c, rvr, (size_t)nr, r));
            CHECK(set_boolean(c, bvr, (size_t)nb, b));
            CHECK(exit_init(c));
            CHECK(get_real(c, ovr, (size_t)no, y));
            if (!timing) {
                printf("%.17g", t);
                for (i = 0; i < no; i++) printf(" %.17g", y[i]);
                printf("\n");
            }
            first = 0;
        }
        t0 = now();
        CHECK(set_real(c, rvr, (size_t)nr, r));
        CHECK(set_boolean(c, bvr, (size_t)nb, b));
        t1 = now();
        CHECK(do_step(c, t, h, fmi2True));
        t2 = now();
        CHECK(get_real(c, ovr, (size_t)no, y));
        t3 = now();
        if (timing) {
            printf("%.17g %.9e %.9e\n", t + h, t3 - t0, t2 - t1);
            continue;
        }
        printf("%.17g", t + h);
        for (i = 0; i < no; i++) printf(" %.17g", y[i]);
        printf("\n");
    }
    CHECK(terminate(c));
    free_instance(c);
#ifndef _WIN32
    {
        FILE *maps = fopen("/proc/self/maps", "r");
        char line[1024];
        while (maps && fgets(line, sizeof line, maps))
            if (strstr(line, "libpython")) python = 1;
        if (maps) fclose(maps);
    }
#endif
    printf("libpython mapped: %s\n", python ? "yes" : "no");
    return 0;
}
