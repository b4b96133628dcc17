"""Disturbance observer (offset-free MPC) and steady-state target, against the real plant model."""
import math

import numpy as np
import pytest

from auv_model import TABLE1, model
from fmu_controller.estimation.disturbance import DisturbanceEstimator, DisturbanceEstimatorSettings
from fmu_controller.mpc.trim import steady_state_target
from fmu_common.faults import FaultState
from tests.estimation_runs import ALPHA, T_M, case1_run, replay, scaled_params

BIAS = (0.0, 1.0, 3.0)          # constant unknown sway force [N] and yaw moment [N m] on top of eq. (38)
U = 2.718                       # case 1 cruise speed at Tm = 50 N [m/s]


def _estimates(df, params=TABLE1, settings=DisturbanceEstimatorSettings()):
    est = DisturbanceEstimator(settings, params, Tm=T_M)
    t, d = [], []
    for row, e in replay(df, est):
        t.append(row.time)
        d.append(e.d_hat.copy())
    return np.array(t), np.array(d), est


def _equivalent_disturbance(df, params, bias=BIAS):
    """Independent reference: the constant d that makes the prediction model's acceleration equal
    the plant's (without the zero-mean sines) at each sample's state and applied actuators."""
    out = []
    for row in df.itertuples(index=False):
        nu = np.array([row.u, row.v, row.r])
        Th = np.array([row.T1_applied, row.T2_applied, row.T3_applied, row.delta_R_applied])
        a = model.nu_dot(nu, model.tau_from_Theta(row.u, Th, TABLE1), np.asarray(bias), TABLE1)
        out.append(model.M(params) @ a - model.tau_from_Theta(row.u, Th, params)
                   + model.C(nu, params) @ nu + model.D(nu, params) @ nu)
    return np.array(out)


@pytest.mark.parametrize("stuck", [False, True], ids=["healthy", "rudder-stuck"])
def test_constant_yaw_moment_and_sway_force_are_estimated_within_0p3_after_6s(stuck):
    t, d, _ = _estimates(case1_run(stuck=stuck, bias=BIAS))
    late = t >= 6.0                                   # 3 time constants after the start
    np.testing.assert_allclose(d[late, 1:].mean(axis=0), BIAS[1:], atol=0.15)
    assert np.max(np.abs(d[late, 1:] - BIAS[1:])) < 0.3   # ripple of eq. (38) through the low-pass
    assert np.max(np.abs(d[late, 0] - BIAS[0])) < 0.4     # d_X: 0.5 N sine, gain 0.54 at tau = 2 s


def test_without_bias_the_estimate_is_only_the_filtered_sines():
    t, d, _ = _estimates(case1_run(stuck=True))
    late = t >= 6.0
    # eq. (38) leaks with |LP| = 1/sqrt(1 + (omega tau)^2): 0.27 N, 0.19 N, 0.15 N m (+ start-up)
    assert np.all(np.max(np.abs(d[late]), axis=0) < [0.35, 0.25, 0.2])


@pytest.mark.parametrize("k", [0.7, 1.3])
def test_model_30pct_off_the_estimate_absorbs_the_model_error(k):
    df = case1_run(stuck=True, bias=BIAS, stop=12.0)
    p = scaled_params(k)
    t, d, _ = _estimates(df, p)
    ref = _equivalent_disturbance(df, p)
    late = t >= 8.0
    # the estimate is not the bias: it carries the model error at the trim (several N)
    assert np.max(np.abs(ref[late, 1:].mean(axis=0) - BIAS[1:])) > 2.0
    np.testing.assert_allclose(d[late, 1:].mean(axis=0), ref[late, 1:].mean(axis=0), atol=0.3)


def test_model_30pct_off_the_target_from_the_estimate_balances_the_true_plant():
    """Offset-free: nominal model + d_hat has its trim where the plant's is (heading held)."""
    df = case1_run(stuck=True, bias=BIAS, stop=12.0)
    p = scaled_params(0.7)
    _, d, _ = _estimates(df, p)
    d_late = d[-300:].mean(axis=0)
    u = float(df["u"].iloc[-300:].mean())
    fault = FaultState(True, ALPHA)

    def true_lateral_residual(d_hat):
        tgt = steady_state_target(d_hat, u, T_M, fault, p)
        assert tgt.exists
        nu = np.array([u, tgt.v, 0.0])
        acc = model.nu_dot(nu, model.tau_from_Theta(u, tgt.Theta, TABLE1), np.asarray(BIAS), TABLE1)
        return (model.M(TABLE1) @ acc)[1:]            # unbalanced [F_Y, N] of the plant [N, N m]

    with_estimate, naive = true_lateral_residual(d_late), true_lateral_residual(np.zeros(3))
    # the yaw moment is balanced to the estimate's ripple; the sway force less well, because the
    # model error in sway is learnt at the run's sway speed, not at the target's v = 0 (~0.7 N)
    assert abs(with_estimate[1]) < 0.3 and abs(with_estimate[0]) < 1.0
    assert abs(naive[1]) > 3 * abs(with_estimate[1]) and abs(naive[0]) > 2 * abs(with_estimate[0])


def test_error_bound_decays_with_the_filter_pole_and_covers_a_drift():
    s = DisturbanceEstimatorSettings(d_persistent_bar=(4.0, 4.0, 4.0), d_rate_bar=(0.0, 0.5, 0.0))
    est = DisturbanceEstimator(s, Tm=T_M)
    nu = np.array([U, 0.0, 0.0])
    n = 300
    for _ in range(n + 1):
        est.update(nu, 0.0)
        est.published([0.0, 0.0, T_M, 0.0])
    beta = math.exp(-0.01 / 2.0)
    expected_const = 4.0 * beta ** n
    assert est.error_bound[0] == pytest.approx(expected_const, rel=1e-9)
    assert est.error_bound[1] == pytest.approx(expected_const + 0.01 * 0.5 * (1 - beta ** n) / (1 - beta), rel=1e-9)
    np.testing.assert_allclose(est.disturbance_bound([0.5, 0.3, 0.5]), 2 * np.array([0.5, 0.3, 0.5]) + est.error_bound)
    est.reset()
    np.testing.assert_allclose(est.error_bound, 4.0)


def test_state_round_trip_continues_identically():
    df = case1_run(stuck=True, bias=BIAS)
    a, b = DisturbanceEstimator(Tm=T_M), DisturbanceEstimator(Tm=T_M)
    rows = list(df.itertuples(index=False))
    gen = replay(df.iloc[:200], a)
    for _ in gen:
        pass
    b.load(a.to_dict())
    for row in rows[200:260]:
        for est in (a, b):
            est.update(np.array([row.u, row.v, row.r]), row.delta_R_applied)
            est.published([row.T1, row.T2, T_M, row.delta_R_cmd])
    np.testing.assert_array_equal(a.d_hat, b.d_hat)


def test_bad_settings_and_inputs_are_refused():
    with pytest.raises(ValueError, match="time_constant"):
        DisturbanceEstimatorSettings(time_constant=0.0)
    with pytest.raises(ValueError, match="d_rate_bar"):
        DisturbanceEstimatorSettings(d_rate_bar=(0.0, -1.0, 0.0))
    with pytest.raises(ValueError, match="finite"):
        DisturbanceEstimator().update([np.nan, 0.0, 0.0], 0.0)


# ---------------------------------------------------------------- steady-state target
def _lateral_balance(tgt, d_hat, fault, u=U, p=TABLE1):
    """[F_Y, N] of eq. (4) at (u, v_target, r = 0) with the target commands, computed independently."""
    Theta = model.apply_thruster_effectiveness(tgt.Theta, *fault.effectiveness)
    nu = np.array([u, tgt.v, 0.0])
    return (model.M(p) @ model.nu_dot(nu, model.tau_from_Theta(u, Theta, p), np.asarray(d_hat), p))[1:]


TARGET_CASES = [
    # id, fault, d_hat, exists, sway drifts by more than 0.01 m/s (the least-effort member of the family
    # lets v drift a little wherever that saves effort: q_v v^2 against the split weights)
    ("healthy", FaultState(), (0.0, 1.0, 3.0), True, False),
    ("rudder-stuck-both-thrusters", FaultState(True, ALPHA), (0.0, 1.0, 3.0), True, False),
    ("rudder-stuck-T2-half", FaultState.belief(True, ALPHA, (1.0, 0.5)), (0.0, 1.0, 3.0), True, False),
    ("rudder-stuck-T2-only", FaultState.belief(True, ALPHA, (0.0, 1.0)), (0.0, 1.0, 3.0), True, True),
    # T2 and the rudder push nearly along the same [F_Y, N] direction (-0.67 vs -0.64 N m per N),
    # so holding v = 0 with them alone needs more than their limits: the sway drifts
    ("T1-dead-rudder-free", FaultState.belief(False, 0.0, (0.0, 1.0)), (0.0, 1.0, 3.0), True, True),
]


@pytest.mark.parametrize("fault, d_hat, exists, drifts", [c[1:] for c in TARGET_CASES], ids=[c[0] for c in TARGET_CASES])
def test_target_holds_the_heading_within_the_limits(fault, d_hat, exists, drifts):
    tgt = steady_state_target(d_hat, U, T_M, fault)
    assert tgt.exists is exists and tgt.reason == ""
    assert (abs(tgt.v) > 0.01) is drifts
    np.testing.assert_allclose(_lateral_balance(tgt, d_hat, fault), 0.0, atol=1e-3)
    assert np.all(np.abs(tgt.Theta[:2]) <= 50.0 + 1e-9) and abs(tgt.Theta[3]) <= math.pi / 6 + 1e-12
    if fault.rudder_stuck:
        assert tgt.Theta[3] == ALPHA
    for i in (0, 1):
        if fault.effectiveness[i] < 0.01:
            assert tgt.Theta[i] == 0.0


def test_lone_T2_against_the_stuck_rudder_needs_18N_and_lone_T1_cannot():
    """docs/ftmpc.md: at 2.72 m/s against +15 deg a lone T2 needs 18 N, a lone T1 51 N of its 50 N."""
    t2 = steady_state_target(np.zeros(3), U, T_M, FaultState.belief(True, ALPHA, (0.0, 1.0)))
    assert t2.exists and abs(t2.Theta[1]) == pytest.approx(18.06, abs=0.05)
    t1 = steady_state_target(np.zeros(3), U, T_M, FaultState.belief(True, ALPHA, (1.0, 0.0)))
    assert not t1.exists
    assert "T1 at the limit" in t1.reason and "yaw moment" in t1.reason
    assert t1.Theta[0] == pytest.approx(50.0)
    assert abs(t1.residual[1]) > 0.1                    # the yaw moment it cannot give [N m]


def test_target_lets_the_sway_drift_where_holding_v_0_is_beyond_the_limits():
    """Both thrusters, rudder stuck at 0, d_hat = (0, 90 N, 30 N m): v = 0 needs T1 + T2 = -90 and
    0.67 (T1 - T2) = -30, i.e. T1 = -67.4 N (beyond 50 N); with the sway free the heading holds."""
    d_hat, fault = (0.0, 90.0, 30.0), FaultState(True, 0.0)
    T1_v0 = 0.5 * (-90.0 - 30.0 / TABLE1.L1)
    assert abs(T1_v0) > 50.0
    tgt = steady_state_target(d_hat, U, T_M, fault)
    assert tgt.exists and tgt.sway_drifts
    np.testing.assert_allclose(_lateral_balance(tgt, d_hat, fault), 0.0, atol=1e-3)


def test_no_actuator_left_is_no_trim_with_a_reason():
    tgt = steady_state_target((0.0, 1.0, 3.0), U, T_M, FaultState.belief(True, ALPHA, (0.0, 0.0)))
    assert not tgt.exists and "no usable actuator" in tgt.reason and tgt.usable == ()
