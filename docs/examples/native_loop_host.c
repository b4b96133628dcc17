/* A closed loop of two FMUs in C, no Python in the process: AUVPlantNative.fmu driven by a fixed command,
 * GuidanceNative.fmu fed the plant's position. Linux (dlopen) and Windows (LoadLibrary) alike.
 *
 *   cc docs/examples/native_loop_host.c -I <unzipped FMU>/sources -o native_loop_host -ldl
 *   ./native_loop_host plant.so '<plant guid>' guidance.so '<guidance guid>' [--string VR=TEXT]... < loop.txt
 *
 * --string VR=TEXT: a String parameter of the guidance (its mode, waypoints), set before initialisation.
 * stdin (whitespace-separated; value references of the FMU named):
 *   P j vr_1 value_1 ..      plant Real parameters
 *   Q j vr_1 value_1 ..      guidance Real parameters
 *   C j vr_1 value_1 ..      the plant's command: Real inputs, set once and held
 *   L m out_1 in_1 ..        the coupling: plant output out_i into guidance input in_i
 *   O k vr_1 .. vr_k         plant outputs printed
 *   G k vr_1 .. vr_k         guidance outputs printed
 *   N steps h                steps of h seconds from t = 0
 * Both are initialised (the guidance from the plant's initial outputs), then per step the plant's outputs
 * at t go into the guidance and both step from t to t + h (Jacobi, as cosim.master's default). stdout: one
 * line per communication point, "t y_1 .. y_k g_1 .. g_k" with 17 significant digits (the guidance's
 * outputs are those of the plant's position at t - h, as the master's), then whether a libpython is
 * mapped into the process (Linux). Exit 1 on a non-OK status, 2 on bad input. */
#include "fmi2_host.h"

static void print_row(double t, const double *y, int no, const double *g, int ng) {
    int i;
    printf("%.17g", t);
    for (i = 0; i < no; i++) printf(" %.17g", y[i]);
    for (i = 0; i < ng; i++) printf(" %.17g", g[i]);
    printf("\n");
}

int main(int argc, char **argv) {
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    Fmi2 pf, gf;
    fmi2Component plant, guidance;
    unsigned pvr[MAXV], qvr[MAXV], cvr[MAXV], lout[MAXV], lin[MAXV], ovr[MAXV], gvr[MAXV], svr[MAXV];
    double pval[MAXV], qval[MAXV], cval[MAXV], link[MAXV], y[MAXV], g[MAXV], h, t;
    fmi2String sval[MAXV];
    char tag[4];
    int np, nq, nc, nl, no, ng, ns = 0, steps, k, i;

    for (i = 5; i < argc; i++)
        if (!string_option(&i, argc, argv, svr, sval, &ns)) argc = 0;
    if (argc < 5) {
        fprintf(stderr, "usage: %s <plant library> <plant GUID> <guidance library> <guidance GUID> "
                "[--string VR=TEXT]... < loop\n", argv[0]);
        return 2;
    }
    if (!load_fmi2(argv[1], &pf) || !load_fmi2(argv[3], &gf)) return 1;
    if (!read_list("P", &np, pvr, pval, NULL) || !read_list("Q", &nq, qvr, qval, NULL)
        || !read_list("C", &nc, cvr, cval, NULL) || !read_list("L", &nl, lout, NULL, lin)
        || !read_list("O", &no, ovr, NULL, NULL) || !read_list("G", &ng, gvr, NULL, NULL)
        || scanf("%3s %d %lf", tag, &steps, &h) != 3 || strcmp(tag, "N") != 0) {
        fprintf(stderr, "bad loop description\n");
        return 2;
    }
    plant = pf.instantiate("plant", fmi2CoSimulation, argv[2], "", &callbacks, fmi2False, fmi2True);
    guidance = gf.instantiate("guidance", fmi2CoSimulation, argv[4], "", &callbacks, fmi2False, fmi2True);
    if (plant == NULL || guidance == NULL) { fprintf(stderr, "fmi2Instantiate failed\n"); return 1; }
    CHECK(pf.setup(plant, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(gf.setup(guidance, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(pf.set_real(plant, pvr, (size_t)np, pval));
    CHECK(gf.set_real(guidance, qvr, (size_t)nq, qval));
    if (ns > 0) CHECK(gf.set_string(guidance, svr, (size_t)ns, sval));
    CHECK(pf.enter(plant));
    CHECK(gf.enter(guidance));
    CHECK(pf.set_real(plant, cvr, (size_t)nc, cval));
    CHECK(pf.exit_init(plant));
    CHECK(pf.get_real(plant, lout, (size_t)nl, link));
    CHECK(gf.set_real(guidance, lin, (size_t)nl, link));
    CHECK(gf.exit_init(guidance));
    CHECK(pf.get_real(plant, ovr, (size_t)no, y));
    CHECK(gf.get_real(guidance, gvr, (size_t)ng, g));
    print_row(0.0, y, no, g, ng);
    for (k = 0; k < steps; k++) {
        t = k * h;
        CHECK(pf.get_real(plant, lout, (size_t)nl, link));     /* the plant's position at t */
        CHECK(gf.set_real(guidance, lin, (size_t)nl, link));
        CHECK(pf.do_step(plant, t, h, fmi2True));
        CHECK(gf.do_step(guidance, t, h, fmi2True));
        CHECK(pf.get_real(plant, ovr, (size_t)no, y));
        CHECK(gf.get_real(guidance, gvr, (size_t)ng, g));
        print_row((k + 1) * h, y, no, g, ng);
    }
    CHECK(pf.terminate(plant));
    CHECK(gf.terminate(guidance));
    pf.free_instance(plant);
    gf.free_instance(guidance);
    printf("libpython mapped: %s\n", python_mapped() ? "yes" : "no");
    return 0;
}
