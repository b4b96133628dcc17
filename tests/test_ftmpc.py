"""FTMPC: tube ingredients, prediction model, closed-loop behaviour, robustness."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auv_model import TABLE1, model
from cosim.config.fault import Fault
from cosim.studies.run.closed_loop import heading_error_deg, run
from fmu_controller.mpc.tube_mpc import MPCSettings, TubeMPC
from fmu_controller.mpc.lateral import HEALTHY_INPUTS
from fmu_controller.signals import STATUS_FALLBACK, Measurement
from fmu_common.faults import FaultState
from fmu_controller.supervisor import Supervisor
from auv_model.disturbance import EQ38, EQ40
from fmu_plant.plant import AUVPlantModel

CASE1_FAULT = Fault(time=1.5, rudder_stuck_angle=math.radians(15))


@pytest.fixture(scope="module")
def law():
    return TubeMPC(MPCSettings(horizon=10, Tm=50.0))


@pytest.mark.parametrize("mode", ["healthy", "fault"])
def test_tube_ingredients(law, mode):
    tube = law.modes[mode].tube
    assert max(abs(np.linalg.eigvals(tube.A_K))) < 1                 # A + B K is Schur
    lin = law.lateral.discretise(np.zeros(3), np.array([0, 0, 50.0, 0]), law.u_op, law.modes[mode].inputs)
    A, B, P, K = lin.A, lin.B, tube.P, tube.K
    R = law._force_map(law.u_op, law.modes[mode].inputs)
    R = R.T @ law.R_tau @ R + law.modes[mode].R_Theta
    dare = A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(B.T @ P @ B + R, B.T @ P @ A) + law.Q
    np.testing.assert_allclose(dare, P, rtol=1e-8)                    # P solves the DARE (eq. 23)
    np.testing.assert_allclose(K, -np.linalg.solve(B.T @ P @ B + R, B.T @ P @ A), rtol=1e-10)
    lb, ub = law.modes[mode].lb, law.modes[mode].ub
    assert np.all(tube.lb > lb) and np.all(tube.ub < ub) and np.all(tube.lb < tube.ub)   # tightened inside
    # Omega(eps) is invariant under K and keeps K z inside the tightened bounds (sampled points)
    rng = np.random.default_rng(0)
    L = np.linalg.cholesky(np.linalg.inv(P))
    for _ in range(2000):
        d = rng.normal(size=3)
        z = L @ (d / np.linalg.norm(d)) * math.sqrt(2) * tube.eps * rng.uniform() ** (1 / 3)
        assert 0.5 * z @ P @ z <= tube.eps ** 2 * (1 + 1e-9)
        z_next = tube.A_K @ z
        assert 0.5 * z_next @ P @ z_next <= 0.5 * z @ P @ z + 1e-15
        assert np.all(K @ z >= tube.lb - 1e-9) and np.all(K @ z <= tube.ub + 1e-9)
    # the terminal box lies inside Omega(eps): check its vertices
    for signs in np.array(np.meshgrid(*[[-1, 1]] * 3)).T.reshape(-1, 3):
        v = signs * tube.terminal_box
        assert 0.5 * v @ P @ v <= tube.eps ** 2 * (1 + 1e-9)


def test_error_under_extreme_disturbances_stays_in_the_S_K_box(law):
    tube = law.modes["fault"].tube
    rng = np.random.default_rng(1)
    e = np.zeros(3)
    for _ in range(5000):
        e = tube.A_K @ e + rng.choice([-1.0, 1.0], size=3) * tube.w_bar
        assert np.all(np.abs(e) <= tube.s_bar * (1 + 1e-9))


def test_prediction_model_matches_independent_integration(law):
    """One sampling period of the lateral model vs solve_ivp of eq. (4) with u held."""
    lat = law.lateral
    z0, Theta, u = np.array([0.1, 0.3, -0.2]), np.array([20.0, -10.0, 50.0, 0.2]), 2.0
    tau = model.tau_from_Theta(u, Theta)

    def rhs(t, z):
        nd = model.nu_dot(np.array([u, z[1], z[2]]), tau, np.zeros(3))
        return [z[2], nd[1], nd[2]]
    ref = solve_ivp(rhs, (0, 0.01), z0, rtol=1e-12, atol=1e-12).y[:, -1]
    # RK4 with two sub-steps over T = 0.01 s: local error ~1e-7 on the fast yaw mode
    np.testing.assert_allclose(np.array(lat.F(z0, Theta, u)).ravel(), ref, atol=1e-6)
    lin = lat.discretise(z0, Theta, u, HEALTHY_INPUTS)        # affine model exact at its point
    np.testing.assert_allclose(lin.A @ z0 + lin.B @ Theta[list(HEALTHY_INPUTS)] + lin.c, ref, atol=1e-6)


def _loop(tolerant, fault_info="oracle", fault=CASE1_FAULT, stop=8.0, horizon=10, Tm=50.0, psi_ref=0.0, dist=EQ38):
    sup = Supervisor(TubeMPC(MPCSettings(horizon=horizon, Tm=Tm)), fault_info, tolerant)
    ref = (lambda s: psi_ref) if not callable(psi_ref) else psi_ref
    return run(sup, AUVPlantModel(disturbance=dist), stop, Tm, ref, fault)


def test_ftmpc_holds_heading_without_fault():
    df = _loop(True, fault=None, stop=5.0)
    assert np.max(np.abs(heading_error_deg(df))) < 1.0
    assert df["status"].eq(0).all()


@pytest.mark.parametrize("fault_info", ["oracle", "detect"])
def test_ftmpc_recovers_where_conventional_mpc_does_not(fault_info):
    ft = _loop(True, fault_info)
    mpc = _loop(False, fault_info)
    e_ft, e_mpc = np.abs(heading_error_deg(ft)), np.abs(heading_error_deg(mpc))
    after = ft["time"].to_numpy() >= 4.0
    assert np.max(e_ft[after]) < 1.0                          # FTMPC within 1 deg after the fault
    assert np.mean(e_mpc[after]) > 5 * np.mean(e_ft[after])   # conventional MPC keeps an offset
    assert abs(np.mean(heading_error_deg(mpc)[after])) > 0.2  # a steady heading error, not noise
    # the stuck rudder's moment is carried by the thrusters: N_f = -N_c (eqs. 8, 9)
    u = ft["u"].to_numpy()[after]
    N_f = TABLE1.L1 * ft["T1"].to_numpy()[after] - TABLE1.L2 * ft["T2"].to_numpy()[after]
    N_c = TABLE1.N_uud * u ** 2 * CASE1_FAULT.rudder_stuck_angle
    assert abs(np.mean(N_f + N_c)) < 0.1 * abs(np.mean(N_c))


def test_detection_delay_is_bounded_and_alpha_estimated():
    df = _loop(True, "detect", stop=3.0)
    detected = df[df["fault_detected"]]
    assert not detected.empty
    delay = detected["time"].iloc[0] - CASE1_FAULT.time
    assert 0 <= delay <= 0.05   # persistence 3 samples + the one-sample loop delay
    assert detected["fault_angle_est"].iloc[-1] == pytest.approx(CASE1_FAULT.rudder_stuck_angle, abs=1e-12)


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_detector_never_fires_on_a_healthy_run(case):
    if case == "case1":
        df = _loop(True, "detect", fault=None, stop=6.0)
    else:
        dist = EQ40
        df = _loop(True, "detect", fault=None, stop=25.0, horizon=20, Tm=70.0, dist=dist,
                   psi_ref=lambda s: 0.0 if s[0] <= 55 else -math.pi / 2)
        assert heading_error_deg(df)[-1] == pytest.approx(0.0, abs=1.0)  # the turn happened
    assert not df["fault_detected"].any()


def test_solver_failure_falls_back_and_stays_finite():
    law = TubeMPC(MPCSettings(horizon=10, max_iter=1))
    meas = Measurement(0.0, 0, 0, 0.3, 2.5, 0.1, 0.05, 0.0)
    for _ in range(3):
        cmd = law.step(meas, 0.0, FaultState())
        assert cmd.status == STATUS_FALLBACK
        assert all(math.isfinite(v) for v in (cmd.T1, cmd.T2, cmd.T3, cmd.delta_R_cmd, cmd.cost))
        assert -50 <= cmd.T1 <= 50 and -50 <= cmd.T2 <= 50
    assert law.fallbacks == 3


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="horizon"):
        MPCSettings(horizon=0)
    with pytest.raises(ValueError, match=r"q_psi = -1.0 is outside its range \[0.0, "):
        MPCSettings(q_psi=-1.0)
    with pytest.raises(ValueError, match="weights"):
        MPCSettings(q_psi=0.0)
    with pytest.raises(ValueError, match="solver = 'gurobi' is not one of 'daqp', 'qpoases', 'osqp'"):
        MPCSettings(solver="gurobi")
    with pytest.raises(ValueError, match="fault_info"):
        Supervisor(law=None, fault_info="psychic")


@pytest.mark.parametrize("horizon, moves", [(10, 10), (30, 10), (25, 10), (7, 3), (1, 10)])
@pytest.mark.parametrize("fault", [FaultState(), FaultState(True, math.radians(15))])
def test_condensed_qp_is_the_rolled_out_tube_mpc_cost(horizon, moves, fault):
    """The QP's H, g, constant, terminal rows and the ancillary law (built once per linearisation and
    evaluated per sample) equal eqs. (17), (24)-(27) rolled out step by step for any decision vector."""
    law = TubeMPC(MPCSettings(horizon=horizon, moves=moves, Tm=50.0, disturbance_estimation=False))
    cmd = law.step(Measurement(0.0, 0, 0, 0.2, 2.6, 0.05, -0.02, 0.0), 0.0, fault)
    mode = law.modes["fault" if fault.rudder_stuck else "healthy"]
    k, m, N = mode.kernel, len(mode.inputs), horizon
    nU, n_w = mode.blocking.shape[1], mode.blocking.shape[1] + 4
    A, B = k.A.reshape(3, 3, order="F"), k.B.reshape(3, m, order="F")
    H, A_g = k.H.reshape(n_w, n_w, order="F"), k.A_g.reshape(6, n_w, order="F")
    z_pred, c, J_const = k.aux[0:3], k.aux[3:6], k.aux[6]
    Theta_way = np.array([0.0, 0.0, 50.0, fault.rudder_stuck_angle])   # the first sample: T3 = Tm and the rudder on its way
    np.testing.assert_allclose(z_pred, np.array(law.lateral.F([0.2, 0.05, -0.02], Theta_way, 2.6)).ravel(), atol=1e-15)
    Bt = law._force_map(2.6, mode.inputs)
    R_stage = Bt.T @ law.R_tau @ Bt + mode.R_Theta
    rng = np.random.default_rng(2)
    for _ in range(5):
        w = rng.normal(size=n_w) * np.concatenate([np.full(nU, 10.0), [0.1, 0.1, 0.1], [0.01]])
        Thb, zb, sigma = (mode.blocking @ w[:nU]).reshape(N, m), w[nU:nU + 3], w[-1]
        J = 0.0
        for i in range(N):
            J += 0.5 * zb @ law.Q @ zb + 0.5 * Thb[i] @ R_stage @ Thb[i]
            zb = A @ zb + B @ Thb[i] + c
        J += 0.5 * zb @ mode.tube.P @ zb + law.s.rho_terminal * (0.5 * sigma ** 2 + 1e-3 * sigma)
        assert 0.5 * w @ H @ w + k.g @ w + J_const == pytest.approx(J, rel=1e-9)
        s_N = mode.tube.terminal_box - k.prep.out("uba")[:3]
        np.testing.assert_allclose(A_g @ w + np.tile(s_N, 2), np.concatenate([zb - sigma, zb + sigma]), atol=1e-9)
    # the applied command is the ancillary law of eq. (18) around the optimal nominal plan
    w = mode.plan
    Theta_sel = np.clip(w[:m] + mode.tube.K @ (z_pred - w[nU:nU + 3]), mode.lb, mode.ub)
    np.testing.assert_allclose(np.array([cmd.T1, cmd.T2, cmd.T3, cmd.delta_R_cmd])[list(mode.inputs)], Theta_sel,
                               atol=1e-12)
    np.testing.assert_allclose(mode.z_nominal_next, A @ w[nU:nU + 3] + B @ w[:m] + c, atol=1e-12)


def test_saved_state_continues_the_same_loop():
    """to_dict / load (the FMU state): a law restored mid-run gives the same commands as the original."""
    import json
    calls, law = [], TubeMPC(MPCSettings(horizon=20, Tm=50.0))
    sup = Supervisor(law, "oracle", True)
    original = law.step
    law.step = lambda *a: (calls.append(a), original(*a))[1]
    run(sup, AUVPlantModel(disturbance=EQ38), 2.0, 50.0, lambda s: 0.2, CASE1_FAULT)
    law.step = original
    ref = TubeMPC(MPCSettings(horizon=20, Tm=50.0))
    for a in calls[:120]:
        ref.step(*a)
    saved = json.loads(json.dumps(ref.to_dict()))
    restored = TubeMPC(MPCSettings(horizon=20, Tm=50.0))
    restored.load(saved)
    for a in calls[120:]:
        c1, c2 = ref.step(*a), restored.step(*a)
        assert (c1.T1, c1.T2, c1.delta_R_cmd, c1.status) == pytest.approx((c2.T1, c2.T2, c2.delta_R_cmd, c2.status),
                                                                          abs=1e-9)


# ---------------------------------------------------------------- actuator sets (MPCSettings.actuators)
def _actuator_loop(actuators, tolerant, fault=CASE1_FAULT, stop=5.0, Tm=50.0):
    sup = Supervisor(TubeMPC(MPCSettings(horizon=10, Tm=Tm, actuators=actuators)), "oracle", tolerant)
    return run(sup, AUVPlantModel(disturbance=EQ38), stop, Tm, lambda s: 0.0, fault)


def test_rudder_only_mpc_never_commands_the_thrusters_and_loses_the_heading_after_the_fault():
    """The paper's conventional MPC: rudder alone, no fault response: the stuck rudder turns it away."""
    df = _actuator_loop("rudder", tolerant=False)
    assert df["T1"].eq(0.0).all() and df["T2"].eq(0.0).all()
    e = np.abs(heading_error_deg(df))
    t = df["time"].to_numpy()
    assert np.max(e[t < 1.5]) < 1.0          # holds the heading with the rudder while it is healthy
    assert e[-1] > 10.0                       # and loses it once the rudder sticks (15 deg at 1.5 s)


def test_rudder_first_ftmpc_keeps_the_thrusters_idle_in_cruise_and_hands_over_on_the_fault():
    df = _actuator_loop("rudder_first", tolerant=True)
    t = df["time"].to_numpy()
    thrust = (df["T1"].abs() + df["T2"].abs()).to_numpy()
    assert thrust[(t > 0.5) & (t < 1.5)].mean() < 1.0      # rudder holds the heading before the fault
    assert thrust[t > 3.0].mean() > 5.0                      # thrusters carry the stuck rudder after it
    assert np.max(np.abs(heading_error_deg(df))[t > 3.0]) < 0.5


def test_rudder_first_uses_the_thrusters_where_the_rudder_has_no_authority():
    """At rest the rudder makes no moment (its force grows with u^2): a heading error is corrected by
    T1, T2, and their share falls as the AUV gathers speed. (A larger error saturates the weak rudder
    at any speed and brings the thrusters in too: the same QP, as much as the error is worth.)"""
    law = TubeMPC(MPCSettings(horizon=10, Tm=50.0, actuators="rudder_first"))
    at_rest = law.step(Measurement(0.0, 0, 0, math.radians(0.2), 0.0, 0, 0, 0), 0.0, FaultState())
    law = TubeMPC(MPCSettings(horizon=10, Tm=50.0, actuators="rudder_first"))
    cruising = law.step(Measurement(0.0, 0, 0, math.radians(0.2), law.u_op, 0, 0, 0), 0.0, FaultState())
    moment = lambda c: abs(c.T1 - c.T2)                       # noqa: E731 - differential thrust
    assert moment(at_rest) > 1.0
    assert moment(cruising) < 0.1 * moment(at_rest) and abs(cruising.delta_R_cmd) > abs(at_rest.delta_R_cmd)


def test_unknown_actuator_set_is_refused():
    with pytest.raises(ValueError, match="actuators"):
        MPCSettings(actuators="thrusters")
