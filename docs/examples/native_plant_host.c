/* A minimal FMI 2.0 co-simulation host in C for AUVPlantNative.fmu (or any FMU with Real and Boolean
 * ports and String parameters, e.g. GuidanceNative.fmu): no Python anywhere in the process. Linux (dlopen)
 * and Windows (LoadLibrary) alike.
 *
 *   cc docs/examples/native_plant_host.c -I <unzipped FMU>/sources -o native_plant_host -ldl
 *   (fmi2_host.h, beside this file, loads the library; the FMU's sources/ have the FMI 2.0 headers)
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
#include "fmi2_host.h"

int main(int argc, char **argv) {
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    Fmi2 f;
    fmi2Component c;
    unsigned rvr[MAXV], bvr[MAXV], ovr[MAXV], pvr[MAXV], svr[MAXV];
    fmi2String sval[MAXV];
    double pval[MAXV], r[MAXV], y[MAXV], t, h, t0, t1, t2, t3;
    fmi2Boolean b[MAXV];
    int nr, nb, no, np, ns = 0, i, first = 1, timing = 0;
    const char *resources = "";

    for (i = 3; i < argc; i++) {
        if (strcmp(argv[i], "--time") == 0) timing = 1;
        else if (strcmp(argv[i], "--resources") == 0 && i + 1 < argc) resources = argv[++i];
        else if (!string_option(&i, argc, argv, svr, sval, &ns)) argc = 0;
    }
    if (argc < 3) {
        fprintf(stderr, "usage: %s <FMU shared library> <GUID> [--resources URI] [--time] [--string VR=TEXT]... "
                "< schedule\n", argv[0]);
        return 2;
    }
    if (!load_fmi2(argv[1], &f)) return 1;
    if (!read_list("R", &nr, rvr, NULL, NULL) || !read_list("B", &nb, bvr, NULL, NULL) || !read_list("O", &no, ovr, NULL, NULL)
        || !read_list("P", &np, pvr, pval, NULL)) {
        fprintf(stderr, "bad schedule header\n");
        return 2;
    }
    c = f.instantiate("plant", fmi2CoSimulation, argv[2], resources, &callbacks, fmi2False, fmi2True);
    if (c == NULL) { fprintf(stderr, "fmi2Instantiate failed\n"); return 1; }
    CHECK(f.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(f.set_real(c, pvr, (size_t)np, pval));
    if (ns > 0) CHECK(f.set_string(c, svr, (size_t)ns, sval));
    CHECK(f.enter(c));
    while (scanf("%lf %lf", &t, &h) == 2) {
        for (i = 0; i < nr; i++) if (scanf("%lf", &r[i]) != 1) return 2;
        for (i = 0; i < nb; i++) { int v; if (scanf("%d", &v) != 1) return 2; b[i] = v ? fmi2True : fmi2False; }
        if (first) {
            CHECK(f.set_real(c, rvr, (size_t)nr, r));
            CHECK(f.set_boolean(c, bvr, (size_t)nb, b));
            CHECK(f.exit_init(c));
            CHECK(f.get_real(c, ovr, (size_t)no, y));
            if (!timing) {
                printf("%.17g", t);
                for (i = 0; i < no; i++) printf(" %.17g", y[i]);
                printf("\n");
            }
            first = 0;
        }
        t0 = now();
        CHECK(f.set_real(c, rvr, (size_t)nr, r));
        CHECK(f.set_boolean(c, bvr, (size_t)nb, b));
        t1 = now();
        CHECK(f.do_step(c, t, h, fmi2True));
        t2 = now();
        CHECK(f.get_real(c, ovr, (size_t)no, y));
        t3 = now();
        if (timing) {
            printf("%.17g %.9e %.9e\n", t + h, t3 - t0, t2 - t1);
            continue;
        }
        printf("%.17g", t + h);
        for (i = 0; i < no; i++) printf(" %.17g", y[i]);
        printf("\n");
    }
    CHECK(f.terminate(c));
    f.free_instance(c);
    printf("libpython mapped: %s\n", python_mapped() ? "yes" : "no");
    return 0;
}
