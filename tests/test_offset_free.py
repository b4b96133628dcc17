"""Offset-free (FT)MPC (MPCSettings.disturbance_estimation) and thruster fault detection in the
supervisor (issue 12), in process through ``cosim.studies.run.closed_loop`` (the master's timing).

Done-when figures: a constant unknown yaw moment of 3 N m (and 1 N of sway force) on top of
eq. (38), the rudder stuck at 15 deg at 1.5 s: FTMPC's steady heading error (mean |e_psi| over
the last 2 s of 12 s) below 0.1 deg with oracle and detected faults, T2 healthy or at half
effectiveness, the prediction model 1x or 0.7x / 1.3x off the plant.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pandas as pd
import pytest

from cosim.config.fault import Fault
from cosim.studies.run.closed_loop import heading_error_deg, run
from auv_model import model
from cosim.studies.analysis import metrics
from estimation_runs import EQ38, BiasedDisturbance, scaled_params
from fmu_controller.mpc import tube_mpc as ftmpc_mod
from fmu_controller.mpc.trim import steady_state_target
from fmu_controller.estimation.effectiveness import EffectivenessEstimator
from fmu_controller.mpc.tube_mpc import MPCSettings, TubeMPC
from fmu_controller.signals import STATUS_NOT_CONTROLLABLE
from fmu_common.faults import FaultState
from fmu_controller.supervisor import Supervisor
from fmu_plant.plant import AUVPlantModel

T_M = 50.0
BIAS = (0.0, 1.0, 3.0)
STEADY_BAND_DEG = 0.1
STOP = 12.0


@lru_cache(maxsize=None)
def closed(fault_info="oracle", T2=1.0, k=1.0, estimation=True, bias=BIAS, alpha_deg=15.0, stop=STOP,
           actuators="rudder_first", stuck=True, alpha_error_deg=0.0) -> tuple[pd.DataFrame, Supervisor]:
    """The closed loop; ``alpha_error_deg``: the law is told the stuck angle this much off (``_AlphaOff``)."""
    law = TubeMPC(MPCSettings(horizon=10, Tm=T_M, actuators=actuators, disturbance_estimation=estimation),
                  scaled_params(k))
    sup = Supervisor(_AlphaOff(law, math.radians(alpha_error_deg)) if alpha_error_deg else law, fault_info, True)
    fault = Fault(time=1.5, rudder_stuck_angle=math.radians(alpha_deg) if stuck else None, T2_effectiveness=T2)
    df = run(sup, AUVPlantModel(disturbance=BiasedDisturbance(EQ38, bias)), stop, T_M, lambda s: 0.0, fault)
    return df, sup


def steady_error_deg(df: pd.DataFrame, window: float = 2.0) -> float:
    e = heading_error_deg(df)
    return float(np.mean(np.abs(e[df["time"].to_numpy() >= df["time"].iloc[-1] - window])))


@pytest.mark.parametrize("fault_info", ["oracle", "detect"])
@pytest.mark.parametrize("T2, k", [(1.0, 1.0), (0.5, 1.0), (1.0, 0.7), (0.5, 1.3)])
def test_constant_yaw_moment_and_stuck_rudder_leave_no_steady_heading_error(fault_info, T2, k):
    df, _ = closed(fault_info, T2, k)
    assert steady_error_deg(df) < STEADY_BAND_DEG
    assert (df["status"] != 2).all()


class _AlphaOff:
    """The law told the stuck angle with an error (as a noisy detector's estimate can have it)."""

    def __init__(self, law, error):
        self.law, self.error = law, error

    def __getattr__(self, name):
        return getattr(self.law, name)

    def step(self, meas, psi_ref, fault):
        if fault.rudder_stuck:
            fault = FaultState.belief(True, fault.rudder_stuck_angle + self.error, fault.effectiveness)
        return self.law.step(meas, psi_ref, fault)


@pytest.mark.parametrize("error_deg", [-2.0, 3.0])
def test_an_error_in_the_stuck_angle_is_absorbed_by_the_disturbance_estimate(error_deg):
    """The disturbance estimate explains the stuck rudder with the angle the law predicts with, so the
    force the wrong alpha misses is absorbed like any persistent disturbance: the steady heading error is
    that of the run told the right angle (within 0.01 deg; explained with the measured angle instead, the
    error was 0.06-0.07 deg), and d_hat moves by the stuck rudder's force between the two angles (eq. 9)."""
    (df, sup), (df0, sup0) = (closed(bias=(0.0, 0.0, 0.0), alpha_error_deg=e) for e in (error_deg, 0.0))
    assert abs(steady_error_deg(df) - steady_error_deg(df0)) < 0.01
    assert (df["status"] != 2).all()
    u = float(df["u"].iloc[-1])
    missed = np.asarray(model.tau_c(u, T_M, math.radians(15.0)) - model.tau_c(u, T_M, math.radians(15.0 + error_deg)),
                        dtype=float).ravel()
    assert sup.law.d_hat[1:] - sup0.law.d_hat[1:] == pytest.approx(missed[1:], rel=0.1)


def test_without_estimation_the_same_bias_leaves_an_offset():
    """The comparison the setting is for: off, 3 N m leave ~0.08 deg; on, ~0.01 deg (and 5x less)."""
    off, on = steady_error_deg(closed(estimation=False)[0]), steady_error_deg(closed()[0])
    assert on < off / 4


def test_steady_band_boundary():
    """The band check itself, just inside and just outside 0.1 deg."""
    t = np.arange(0.0, 4.0, 0.01)
    for e, inside in ((0.0999, True), (0.1001, False)):
        df = pd.DataFrame({"time": t, "psi": np.radians(np.full_like(t, e)), "psi_ref": 0.0})
        assert (steady_error_deg(df) < STEADY_BAND_DEG) is inside


def test_estimation_off_is_the_law_as_before():
    """disturbance_estimation = false: y_t = 0 and d_hat = 0 in the kernel, the commands of the shipped law."""
    a, _ = closed(estimation=False, bias=(0.0, 0.0, 0.0), stop=3.0)
    law = TubeMPC(MPCSettings(horizon=10, Tm=T_M, actuators="rudder_first", disturbance_estimation=False))
    assert law.estimator is None and law.tube_disturbance_bound().tolist() == [0.5, 0.3, 0.5]
    assert np.isfinite(a[["T1", "T2", "delta_R_cmd"]].to_numpy()).all()


def test_tube_is_built_for_the_estimate_error():
    """W = 2 d_bar + tau rate_bar = (1.2, 0.8, 1.2); the fault mode's thrusters lose 1.2-1.5 N more."""
    off = TubeMPC(MPCSettings(horizon=10, Tm=T_M, actuators="rudder_first", disturbance_estimation=False))
    on = TubeMPC(MPCSettings(horizon=10, Tm=T_M, actuators="rudder_first", disturbance_estimation=True))
    np.testing.assert_allclose(on.tube_disturbance_bound(), [1.2, 0.8, 1.2])
    t_off, t_on = off.modes["fault"].tube, on.modes["fault"].tube
    np.testing.assert_allclose(t_on.ub, [47.958, 47.505], atol=2e-3)
    np.testing.assert_allclose(t_off.ub, [49.152, 48.972], atol=2e-3)
    assert np.all(t_on.s_bar > 2.0 * t_off.s_bar)


# ------------------------------------------------------------------ steady-state target
def _law_with(fault: FaultState, d_hat=(0.0, 0.0, 0.0), u=2.718):
    law = TubeMPC(MPCSettings(horizon=10, Tm=T_M, disturbance_estimation=True))
    inputs, mode, law.last_mode, e4 = law._selection(fault)
    law.d_hat = np.asarray(d_hat, dtype=float)
    return law, law._steady_target(mode, fault, u, e4)


def test_target_with_one_lateral_thruster_holds_the_heading_and_lets_the_sway_drift():
    """T1 dead, rudder stuck at +15 deg: the lone T2 trims at ~18 N with v != 0 (docs/estimation.md)."""
    fault = FaultState.belief(True, math.radians(15.0), (0.0, 1.0))
    law, target = _law_with(fault)
    assert target.exists and target.y[0] == 0.0 and target.y[2] == 0.0
    assert abs(target.y[1]) > 1e-3                      # sway drifts
    assert abs(abs(target.y[3]) - 18.06) < 0.2          # T2 [N]


def test_no_trim_is_status_2():
    """T2 dead and the rudder stuck at 30 deg with 3 N m against it: the lone T1 cannot trim."""
    df, sup = closed("oracle", T2=0.0, alpha_deg=30.0, stop=4.0)
    assert (df["status"].iloc[200:] == STATUS_NOT_CONTROLLABLE).any()
    assert not sup.law.target.exists


def test_target_is_recomputed_only_past_its_tolerance(monkeypatch):
    fault = FaultState()
    law, first = _law_with(fault, d_hat=(0.0, 0.0, 0.0))
    calls = []

    def counting(*args, **kwargs):       # the target's solves, counted
        calls.append(1)
        return steady_state_target(*args, **kwargs)
    monkeypatch.setattr(ftmpc_mod, "steady_state_target", counting)
    inputs, mode, _, e4 = law._selection(fault)
    law.d_hat = np.array([0.0, 0.0, ftmpc_mod.TARGET_D_TOL * 0.99])
    assert law._steady_target(mode, fault, 2.718, e4) is first and not calls
    law.d_hat = np.array([0.0, 0.0, ftmpc_mod.TARGET_D_TOL * 1.01])
    assert law._steady_target(mode, fault, 2.718, e4) is not first and calls


# ------------------------------------------------------------------ thruster detection
def test_half_effective_T2_is_detected_once_in_use_and_estimated_within_10_percent():
    """Case 1 detect: T2 at 0.5 from 1.5 s, when the rudder sticks and the thrusters take over."""
    _, sup = closed("detect", T2=0.5)
    delay = float(sup.thrusters.detection_time[1]) - 1.5
    assert 0.0 < delay < 0.5
    assert abs(sup.effectiveness_estimate[1] - 0.5) <= 0.05
    assert sup.effectiveness_estimate[0] == 1.0


@pytest.mark.parametrize("stuck", [False, True])
def test_no_thruster_false_alarm_in_healthy_or_rudder_only_runs(stuck):
    _, sup = closed("detect", stuck=stuck, stop=8.0)
    assert not sup.thrusters.detected.any()
    assert sup.effectiveness_estimate == (1.0, 1.0)


def test_detection_just_below_and_just_above_the_threshold():
    """The latch: an excited estimate just below 0.8 for ``persistence`` samples is a fault, just above is not."""
    for e, detected in ((0.799, True), (0.801, False)):
        est = EffectivenessEstimator()
        est.observable[:] = True
        est.theta[1] = e - 1.0
        for k in range(est.s.persistence):
            est._detect(0.01 * k)
        assert bool(est.detected[1]) is detected
        assert bool(est.reported[1] < 1.0) is detected


def test_thruster_detection_metrics():
    t = np.arange(0.0, 3.0, 0.01)
    est = np.where(t >= 1.8, 0.5, 1.0)
    df = pd.DataFrame({"time": t, "controller.T1_effectiveness_est": 1.0, "controller.T2_effectiveness_est": est})

    from cosim.config.fault import Fault, FaultTimeline
    m = metrics.thruster_detection(df, FaultTimeline([Fault(time=1.5, T2_effectiveness=0.5)]), 0.01)
    assert abs(m["T2_detection_delay_s"] - 0.3) < 1e-9 and m["T2_effectiveness_error"] == 0.0
    assert m["thruster_false_alarm"] is False
    assert metrics.thruster_detection(df, FaultTimeline(), 0.01)["thruster_false_alarm"] is True


# ------------------------------------------------------------------ through the FMUs
@pytest.mark.slow
@pytest.mark.parametrize("fault_info", ["oracle", "detect"])
def test_through_the_fmus_constant_yaw_moment_and_stuck_rudder(fault_info):
    """FTMPC.fmu (rudder_first, disturbance_estimation = true) with the plant FMU's d_N = 3 N m,
    d_Y = 1 N, eq. (38), the rudder stuck at 15 deg at 1.5 s and T2 at half effectiveness: steady
    heading error below 0.1 deg; the outputs T*_effectiveness_est are there and report the loss."""
    from cosim.fmus.builder import ensure_built
    from cosim.hosting.instance import FmuInstance
    from tests.test_controller_fmus import EQ38 as EQ38_PARAMS, MEAS, CMD

    paths = ensure_built(["AUVPlant", "FTMPC"])
    outs = CMD + ["status", "T1_effectiveness_est", "T2_effectiveness_est"]
    h, alpha, rows = 0.01, math.radians(15.0), []
    with FmuInstance(paths["AUVPlant"], "plant") as plant, FmuInstance(paths["FTMPC"], "controller") as ctrl:
        plant.initialize(parameters=EQ38_PARAMS)
        ctrl.initialize(parameters={"Tm": T_M, "horizon": 10, "actuators": "rudder_first", "fault_info": fault_info,
                                    "disturbance_estimation": True})
        for k in range(int(round(10.0 / h))):
            t = k * h
            y, c = plant.get(list(MEAS)), ctrl.get(outs)
            stuck = t >= 1.5 - 1e-9
            e2 = 0.5 if stuck else 1.0
            plant.set({**{n: c[n] for n in CMD}, "rudder_stuck": stuck, "rudder_stuck_angle": alpha if stuck else 0.0,
                       "T2_effectiveness": e2, "d_N": 3.0, "d_Y": 1.0})
            ctrl.set({**{MEAS[n]: y[n] for n in MEAS}, "psi_ref": 0.0, "fault_rudder_stuck": stuck,
                      "fault_rudder_stuck_angle": alpha if stuck else 0.0, "fault_T2_effectiveness": e2})
            plant.do_step(t, h)
            ctrl.do_step(t, h)
            rows.append({"time": t, "psi": y["psi"], "psi_ref": 0.0, **c})
    df = pd.DataFrame(rows)
    assert steady_error_deg(df) < STEADY_BAND_DEG
    assert df["T1_effectiveness_est"].iloc[-1] == 1.0
    assert abs(df["T2_effectiveness_est"].iloc[-1] - 0.5) <= 0.05


def _samples(law, speeds):
    """Step ``law`` at rest in heading with surge speeds ``speeds`` (one a sample); per sample, whether it
    recomputed the steady-state target and whether it re-linearised."""
    from fmu_controller.signals import Measurement
    linearised = []
    original = law._linearise

    def record(*args, **kwargs):
        linearised.append(True)
        return original(*args, **kwargs)
    law._linearise = record
    out = []
    for k, u in enumerate(speeds):
        linearised.clear()
        key = law._target_key
        law.step(Measurement(0.01 * k, 0.0, 0.0, 0.0, u, 0.0, 0.0, 0.0), 0.0, FaultState())
        out.append((key is not None and law._target_key is not key, bool(linearised)))
    return out


@pytest.mark.parametrize("estimation", [True, False])
def test_a_sample_that_recomputes_the_target_leaves_a_due_relinearisation_to_the_next(estimation):
    """u jumps by 0.1 m/s (beyond TARGET_U_TOL and relin_tol's 0.05): with the offset-free law that
    sample recomputes the target and the next re-linearises; the paper's law (no target per sample)
    re-linearises at once."""
    law = TubeMPC(MPCSettings(horizon=10, Tm=50.0, disturbance_estimation=estimation))
    per_sample = _samples(law, [1.5] * 5 + [1.6] * 3)
    jump = 5
    if estimation:
        assert per_sample[jump] == (True, False) and per_sample[jump + 1] == (False, True)
    else:
        assert per_sample[jump] == (False, True) and per_sample[jump + 1] == (False, False)


def test_a_relinearisation_is_deferred_once_at_most_when_every_sample_recomputes_the_target():
    """u ramps 0.1 m/s a sample (the target due at every sample, as under a noisy d_hat): the
    re-linearisation waits one sample, never two in a row."""
    linearised = [lin for _, lin in _samples(TubeMPC(MPCSettings(horizon=10, Tm=50.0)),
                                             [1.0 + 0.1 * k for k in range(12)])]
    assert linearised[0]                                           # the first linearisation is not deferred
    assert not any(not a and not b for a, b in zip(linearised[1:], linearised[2:]))
    assert linearised.count(True) >= 6
