"""Thruster effectiveness estimator: detection delay, accuracy, no false alarms, observability."""
import json

import numpy as np
import pytest

from fmu_controller.estimation.effectiveness import EffectivenessEstimator, EffectivenessEstimatorSettings
from tests.estimation_runs import STUCK_AT, T_M, case1_run, case2_turn_run, replay

BIAS = (0.0, 1.0, 3.0)


def _run(df, settings=EffectivenessEstimatorSettings(), rudder_known=True):
    est = EffectivenessEstimator(settings, Tm=T_M)
    hist = [(row.time, *e.estimate, *e.observable) for row, e in replay(df, est, rudder_known=rudder_known)]
    return np.array(hist), est


@pytest.mark.parametrize("bias", [(0.0, 0.0, 0.0), BIAS], ids=["eq38", "eq38+bias"])
def test_T2_at_half_is_detected_within_0p5s_of_coming_into_use_and_within_10pct(bias):
    """Case 1 (detect): at 1.5 s the rudder sticks at 15 deg and T2 drops to 0.5; from then the
    thrusters carry the yaw moment (T2 ~ -15..-30 N), before that they idle (|T| < 3 N)."""
    hist, est = _run(case1_run(stuck=True, T2_effectiveness=0.5, bias=bias))
    assert est.detected[1] and not est.detected[0]
    delay = est.detection_time[1] - STUCK_AT
    assert 0.0 < delay <= 0.5
    assert abs(est.estimate[1] - 0.5) <= 0.05                         # within 10 % of 0.5
    after = hist[:, 0] >= est.detection_time[1]
    assert np.max(np.abs(hist[after, 2] - 0.5)) <= 0.05
    assert abs(est.reported[1] - est.estimate[1]) < 0.75 * 0.05 and est.reported[1] in (0.45, 0.5, 0.55)
    assert est.estimate[0] > 0.9


@pytest.mark.parametrize("run", [
    pytest.param(lambda: case1_run(stuck=False), id="case1-healthy"),
    pytest.param(lambda: case1_run(stuck=False, bias=BIAS), id="case1-healthy+bias"),
    pytest.param(lambda: case1_run(stuck=True), id="case1-rudder-stuck"),
    pytest.param(lambda: case1_run(stuck=True, bias=BIAS), id="case1-rudder-stuck+bias"),
    pytest.param(lambda: case2_turn_run(), id="case2-turn"),
])
def test_no_false_alarm_with_healthy_thrusters(run):
    hist, est = _run(run())
    assert not est.detected.any()
    assert np.all(hist[:, 1:3] > 0.9)


def test_stuck_rudder_is_not_taken_for_a_T2_fault_even_before_it_is_detected():
    """The measured rudder angle explains the stuck rudder's force (eq. 9), so a detector that never
    latches (rudder_known_stuck always False) changes nothing: no T2 alarm."""
    _, est = _run(case1_run(stuck=True), rudder_known=False)
    assert not est.detected.any() and est.estimate[1] > 0.9


@pytest.mark.parametrize("e2, detected", [(0.72, True), (0.88, False)])
def test_effectiveness_on_either_side_of_the_0p8_threshold(e2, detected):
    _, est = _run(case1_run(stuck=True, T2_effectiveness=e2))
    assert bool(est.detected[1]) is detected
    assert abs(est.estimate[1] - e2) <= 0.05


def test_an_idle_thruster_cannot_be_observed_and_its_estimate_freezes():
    """No rudder fault: the healthy MPC keeps |T_i| below a few N, the excitation check fails, and a
    T2 at half effectiveness from t = 0 stays unseen: estimate 1, observable False, no detection."""
    hist, est = _run(case1_run(stuck=False, T2_effectiveness=0.5))
    assert not hist[:, 3:5].any()
    assert np.all(hist[:, 1:3] == 1.0) and not est.detected.any()


def test_state_round_trip_continues_identically():
    df = case1_run(stuck=True, T2_effectiveness=0.5)
    a, b = EffectivenessEstimator(Tm=T_M), EffectivenessEstimator(Tm=T_M)
    for _ in replay(df.iloc[:170], a):
        pass
    b.load(a.to_dict())
    prev = df.iloc[169].delta_R_applied
    for row in df.iloc[170:260].itertuples(index=False):
        for est in (a, b):
            est.update(row.time, np.array([row.u, row.v, row.r]), prev, bool(row.fault_detected))
            est.published([row.T1, row.T2, T_M, row.delta_R_cmd])
        prev = row.delta_R_applied
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.detected, b.detected)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="forgetting"):
        EffectivenessEstimatorSettings(forgetting=1.5)
    with pytest.raises(ValueError, match="threshold"):
        EffectivenessEstimatorSettings(threshold=1.0)


@pytest.mark.parametrize("e2, detected", [(0.559, True), (0.561, False)])
def test_a_model_known_within_30pct_moves_the_threshold_to_0p8_times_0p7(e2, detected):
    """model_uncertainty = 0.3: a thrust loss is declared below 0.8 x (1 - 0.3) = 0.56, just below
    is a fault, just above is not (the latch after ``persistence`` excited samples)."""
    est = EffectivenessEstimator(EffectivenessEstimatorSettings(model_uncertainty=0.3))
    est.observable[:] = True
    est.theta[1] = e2 - 1.0
    for k in range(est.s.persistence):
        est._detect(0.01 * k)
    assert bool(est.detected[1]) is detected


@pytest.mark.parametrize("T2_effectiveness, detected", [(1.0, False), (0.5, True)], ids=["healthy-T2", "T2-half"])
def test_a_model_0p7_off_reads_a_healthy_thruster_as_0p7_and_the_allowance_keeps_it_from_a_false_alarm(
        T2_effectiveness, detected):
    """With the prediction model's damping, added mass and rudder coefficients 0.7x the plant's, the
    force residual measures T2 against a model that under-predicts its own damping: a healthy T2
    reads about 0.7 (quasi-steady L2 e2 T2 = -N_r r with N_r 0.7x), indistinguishable from a lost
    thrust while T2 is the only actuator moving. Allowing for the 30 % (model_uncertainty = 0.3)
    removes the false alarm and still detects T2 at half effectiveness (read as about 0.35)."""
    from tests.estimation_runs import scaled_params

    df = case1_run(stuck=True, T2_effectiveness=T2_effectiveness, bias=BIAS, stop=8.0)
    for uncertainty, alarm in ((0.0, True), (0.3, detected)):
        est = EffectivenessEstimator(EffectivenessEstimatorSettings(model_uncertainty=uncertainty),
                                     scaled_params(0.7), T_M)
        for _ in replay(df, est):
            pass
        assert bool(est.detected[1]) is alarm, (uncertainty, est.estimate)
        assert abs(est.estimate[1] - 0.7 * T2_effectiveness) <= 0.05


@pytest.mark.parametrize("grace", [0, 5, 30])
def test_a_thruster_at_its_limit_counts_as_excited_for_exactly_limit_grace_samples(grace):
    """T1 moving (+-20 N, well above excitation_std) and then held at +50 N: excited on the first
    ``limit_grace`` samples its acting command is at the limit, not on the next one."""
    settings = EffectivenessEstimatorSettings(limit_grace=grace)
    est = EffectivenessEstimator(settings, Tm=T_M)
    commands = [20.0 * (-1) ** k for k in range(100)] + [50.0] * 60
    acting = [0.0] * settings.command_delay + commands          # CommandHistory: published -> acts `delay` later
    nu = np.array([1.5, 0.0, 0.0])
    at_limit_excited = []
    for k, T1 in enumerate(commands):
        est.update(k * settings.sample_time, nu, 0.0)
        if acting[k] == 50.0:
            at_limit_excited.append(bool(est.observable[0]))
        est.published([T1, 0.0, T_M, 0.0])
    assert at_limit_excited[:grace] == [True] * grace          # the step onto the limit carries e1
    assert not any(at_limit_excited[grace:])                   # then it is held: frozen


def test_limit_grace_must_not_be_negative():
    with pytest.raises(ValueError, match="limit_grace"):
        EffectivenessEstimatorSettings(limit_grace=-1)


def test_a_restored_state_keeps_the_count_of_samples_at_the_limit():
    """Saved 10 samples into T1's time at its limit and restored into a fresh estimator, the grace
    ends on the same sample in both (the count is part of the FMU state)."""
    commands = [20.0 * (-1) ** k for k in range(100)] + [50.0] * 60
    nu = np.array([1.5, 0.0, 0.0])
    a = EffectivenessEstimator(Tm=T_M)
    b = None
    seen = {"a": [], "b": []}
    for k, T1 in enumerate(commands):
        if k == 112:
            b = EffectivenessEstimator(Tm=T_M)
            b.load(a.to_dict())
        for name, est in (("a", a), ("b", b)):
            if est is None:
                continue
            est.update(k * 0.01, nu, 0.0)
            seen[name].append(bool(est.observable[0]))
            est.published([T1, 0.0, T_M, 0.0])
    assert seen["b"] == seen["a"][112:] and True in seen["b"] and False in seen["b"]


@pytest.mark.parametrize("nu, delta", [([np.nan, 0.0, 0.0], 0.0), ([1.5, np.inf, 0.0], 0.0),
                                       ([np.inf, -np.inf, 0.0], 0.0), ([1.5, 0.0, 0.0], np.nan)])
def test_a_non_finite_measurement_is_refused_and_changes_nothing(nu, delta):
    est = EffectivenessEstimator(Tm=T_M)
    est.update(0.0, [1.5, 0.0, 0.0], 0.0)
    before = json.dumps(est.to_dict())           # (NaN detection times compare equal as text)
    with pytest.raises(ValueError, match="finite"):
        est.update(0.01, nu, delta)
    assert json.dumps(est.to_dict()) == before
