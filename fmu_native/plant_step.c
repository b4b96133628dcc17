/* The plant of AUVPlantNative.fmu around the generated dynamics (auv_plant_dynamics.c): what
 * fmu_plant/plant.py's AUVPlantModel.advance and AUVPlant do per step, with the faults, and the
 * sub-steps of auv_model.compiled.substeps. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plant_instance.h"
#include "auv_plant_dynamics.h"

#define MAX_SUBSTEPS 1e9    /* a step of more than 1e6 s (1e9 RK4 sub-steps) is refused */

static void parameters(const Instance *in, double *P) {
    int i;
    for (i = 0; i < N_P; i++) P[i] = in->c.v[P_VR[i]];
}

/* saturate -> thruster effectiveness -> rudder held (fmu_plant.plant.actuator_chain) */
static void chain(const Instance *in, const double *P, int hold, double angle, double *Theta) {
    const double *v = in->c.v;
    double cmd[4], fault[4];
    const double *arg[3];
    double *res[1];
    cmd[0] = v[VR_T1]; cmd[1] = v[VR_T2]; cmd[2] = v[VR_T3]; cmd[3] = v[VR_delta_R_cmd];
    fault[0] = v[VR_T1_effectiveness]; fault[1] = v[VR_T2_effectiveness]; fault[2] = hold; fault[3] = angle;
    arg[0] = cmd; arg[1] = fault; arg[2] = P;
    res[0] = Theta;
    plant_chain(arg, res, NULL, NULL, 0);
}

static void tau(double u, const double *Theta, const double *P, double *out) {
    const double *arg[3];
    double *res[1];
    arg[0] = &u; arg[1] = Theta; arg[2] = P;
    res[0] = out;
    plant_tau(arg, res, NULL, NULL, 0);
}

/* AUVPlant._publish: state, applied rudder angle and tau at the end of the step into the outputs. */
static void publish(Instance *in, const double *Theta, const double *tau_end) {
    double *v = in->c.v;
    v[VR_x] = in->c.x[0]; v[VR_y] = in->c.x[1]; v[VR_psi] = in->c.x[2];
    v[VR_u] = in->c.x[3]; v[VR_v] = in->c.x[4]; v[VR_r] = in->c.x[5];
    v[VR_delta_R] = Theta[3];
    v[VR_tau_X] = tau_end[0]; v[VR_tau_Y] = tau_end[1]; v[VR_tau_N] = tau_end[2];
}

static int first_nonfinite_output(const Instance *in) {
    int vr;
    for (vr = 0; vr < N_VARS; vr++)
        if (VARS[vr].causality == CAUS_OUTPUT && VARS[vr].type == VAR_REAL && !isfinite(in->c.v[vr])) return vr;
    return -1;
}

/* AUVPlant.on_exit_initialization (SafeSlave.exit_initialization_mode around it): parameters and inputs
 * checked, the initial state, outputs published; a failure latches. */
fmi2Status plant_initialise(Instance *in) {
    char reason[512];
    double P[N_P], Theta[4], tau0[4];
    int vr;
    if (first_refused(in, CAUS_PARAMETER, reason, sizeof reason) || first_refused(in, CAUS_INPUT, reason, sizeof reason)
        || parameter_problem(in, reason, sizeof reason))
        return fail(in, "initialisation failed: %s", reason);
    in->c.x[0] = in->c.v[VR_x0]; in->c.x[1] = in->c.v[VR_y0]; in->c.x[2] = in->c.v[VR_psi0];
    in->c.x[3] = in->c.v[VR_u0]; in->c.x[4] = in->c.v[VR_v0]; in->c.x[5] = in->c.v[VR_r0];
    in->c.rudder_applied = 0.0;   /* as AUVPlantModel: the initial outputs do not count as a step */
    in->c.latched = 0;
    parameters(in, P);
    chain(in, P, 0, 0.0, Theta);   /* the faults act from the first step on (AUVPlant.on_exit_initialization) */
    tau(in->c.x[3], Theta, P, tau0);
    publish(in, Theta, tau0);
    vr = first_nonfinite_output(in);
    if (vr >= 0) {
        char r[40];
        py_repr(in->c.v[vr], r, sizeof r);
        return fail(in, "initialisation failed: output %s = %s is not finite", VARS[vr].name, r);
    }
    return fmi2OK;
}

/* One step from t to t + h, as AUVPlantModel.advance with SafeSlave.do_step around it; the caller has
 * checked the state the instance is in. */
fmi2Status plant_step(Instance *in, double t, double h) {
    char reason[512], rt[40], rh[40];
    double P[N_P], Theta[4], tau_end[3], x[6], xn[6], ph[12], phn[12], nd, dt, angle = 0.0;
    const double *arg[6];
    double *res[2];
    long long i, n;
    int hold = 0, k, vr;
#define T_TEXT (py_repr(t, rt, sizeof rt), rt)   /* formatted only where a message is logged: it costs a step */
    if (in->c.failure[0]) {
        log_msg(in, fmi2Error, "step at t = %s refused: instance failed earlier (%s)", T_TEXT, in->c.failure);
        return fmi2Error;
    }
    nd = ceil(h / MAX_SUBSTEP - 1e-9);   /* auv_model.compiled.substeps */
    if (!(h > 0.0) || !isfinite(h) || !isfinite(t) || !(nd <= MAX_SUBSTEPS)) {
        py_repr(h, rh, sizeof rh);
        log_msg(in, fmi2Error, "step at t = %s refused, state unchanged: the communication step size h = %s must be "
                "finite, > 0 and at most 1e6 s, at a finite time", T_TEXT, rh);
        return fmi2Error;
    }
    if (first_refused(in, CAUS_INPUT, reason, sizeof reason)
        || (in->c.v[VR_rudder_stuck] != 0.0 && refusal(in, VR_rudder_stuck_angle, reason, sizeof reason))) {
        /* (AUVPlant.on_step: the stuck angle within this plant's [delta_R_min, delta_R_max] too, while stuck)
         * fmu_common.fmi2: fmi2Discard; the same step asked again with the input still refused, fmi2Error */
        if (in->c.refused && in->c.refused_at == t) {
            log_msg(in, fmi2Error, "step at t = %s refused again, state unchanged: %s (the input is still refused: "
                    "fix it, or reset or restore the FMU)", T_TEXT, reason);
            return fmi2Error;
        }
        in->c.refused = 1;
        in->c.refused_at = t;
        log_msg(in, fmi2Discard, "step at t = %s refused, state unchanged: %s", T_TEXT, reason);
        return fmi2Discard;
    }
    in->c.refused = 0;
    parameters(in, P);
    if (in->c.v[VR_rudder_stuck_at_current] != 0.0 && !in->c.latched) {   /* AUVPlantModel.latch */
        in->c.latched = 1;
        in->c.latched_angle = in->c.rudder_applied;
    } else if (in->c.v[VR_rudder_stuck_at_current] == 0.0) {
        in->c.latched = 0;
    }
    if (in->c.v[VR_rudder_stuck] != 0.0) {                                 /* AUVPlantModel.rudder_hold */
        angle = in->c.v[VR_rudder_stuck_angle];
        hold = 1;
    } else if (in->c.latched) {
        hold = 1;
        angle = in->c.latched_angle;
    }
    chain(in, P, hold, angle, Theta);
    n = nd < 1.0 ? 1 : (long long)nd;
    dt = h / (double)n;
    memcpy(x, in->c.x, sizeof x);
    arg[0] = &t; arg[1] = &dt; arg[2] = P;
    res[0] = ph;
    plant_phasor(arg, res, NULL, NULL, 0);   /* the sinusoidal disturbance's phase at t, exactly */
    arg[0] = x; arg[1] = Theta; arg[2] = in->c.v + VR_d_X; arg[3] = P; arg[4] = ph; arg[5] = &dt;
    res[0] = xn; res[1] = phn;
    for (i = 0; i < n; i++) {
        plant_substep(arg, res, NULL, NULL, 0);
        memcpy(x, xn, sizeof x);
        memcpy(ph, phn, sizeof ph);
    }
    for (k = 0; k < 6; k++) {
        if (!isfinite(x[k])) {
            py_repr(h, rh, sizeof rh);
            return fail(in, "step at t = %s failed: integration from t = %s over h = %s gave a non-finite state", T_TEXT, rt, rh);
        }
    }
    memcpy(in->c.x, x, sizeof x);
    in->c.rudder_applied = Theta[3];
    tau(x[3], Theta, P, tau_end);
    publish(in, Theta, tau_end);
    vr = first_nonfinite_output(in);
    if (vr >= 0) {
        char r[40];
        py_repr(in->c.v[vr], r, sizeof r);
        return fail(in, "step at t = %s failed: output %s = %s is not finite", T_TEXT, VARS[vr].name, r);
    }
    in->c.last_time = t + h;
    return fmi2OK;
#undef T_TEXT
}
