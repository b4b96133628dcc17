"""heading_error_rms_deg, false_alarm and false_alarms_per_hour on hand-made traces."""
import math

import numpy as np
import pandas as pd
import pytest

from cosim.config.fault import Fault, FaultTimeline
from cosim.studies.analysis.alarms import false_alarms, onsets
from cosim.studies.analysis.metrics import controller_metrics

H = 0.01
T_F = 1.0


def trace(T=10.0, psi=None, detected=None, t1=None, t2=None):
    t = np.round(np.arange(int(round(T / H)) + 1) * H, 10)
    df = pd.DataFrame({"time": t, "plant.psi": np.zeros_like(t) if psi is None else psi(t),
                       "guidance.psi_ref": np.zeros_like(t)})
    df["controller.fault_detected"] = np.zeros_like(t, bool) if detected is None else detected(t)
    df["controller.T1_effectiveness_est"] = np.ones_like(t) if t1 is None else t1(t)
    df["controller.T2_effectiveness_est"] = np.ones_like(t) if t2 is None else t2(t)
    return df


RUDDER = FaultTimeline([Fault(time=T_F, rudder_stuck_angle=0.2)])
THRUSTER = FaultTimeline([Fault(time=T_F, T1_effectiveness=0.5)])


def test_heading_rms_after_the_fault():
    # 10 deg before the fault (left out), a sine of amplitude 2 deg over whole periods after it
    psi = lambda t: np.where(t < T_F, math.radians(10), math.radians(2) * np.sin(2 * np.pi * (t - T_F)))  # noqa: E731
    m = controller_metrics(trace(T=T_F + 8.0, psi=psi), T_F)
    assert m["heading_error_rms_deg"] == pytest.approx(2 / math.sqrt(2), rel=2e-3)
    const = controller_metrics(trace(psi=lambda t: np.full_like(t, math.radians(-3.0))), T_F)
    assert const["heading_error_rms_deg"] == pytest.approx(3.0, rel=1e-12)


@pytest.mark.parametrize("t_alarm, false", [(T_F - H, True), (T_F, True), (T_F + H, False), (5.0, False)])
def test_rudder_alarm_at_or_before_the_fault_is_false(t_alarm, false):
    df = trace(detected=lambda t: t >= t_alarm - 1e-9)
    assert false_alarms(df, RUDDER, H, twin=trace())["false_alarm"] is false


def test_alarm_of_a_fault_that_is_not_there():
    late = lambda t: t >= 3.0  # noqa: E731
    low = lambda t: np.where(t >= 3.0, 0.5, 1.0)  # noqa: E731
    assert false_alarms(trace(detected=late), THRUSTER, H, trace())["false_alarm"]      # rudder: not there
    assert not false_alarms(trace(t1=low), THRUSTER, H, trace())["false_alarm"]         # T1: there
    assert false_alarms(trace(t2=low), THRUSTER, H, trace())["false_alarm"]             # T2: healthy
    assert false_alarms(trace(t1=low), RUDDER, H, trace())["false_alarm"]               # T1 in a rudder run
    assert false_alarms(trace(detected=late), None, H)["false_alarm"]                   # no fault at all
    assert not false_alarms(trace(), None, H)["false_alarm"]


def test_rate_counts_onsets_in_the_twin_and_wrong_alarms_after_the_fault():
    twin = trace(detected=lambda t: ((t > 2) & (t < 3)) | (t > 6))          # two onsets in 10 s
    run = trace(detected=lambda t: t > T_F + 0.2)                           # the true detection
    assert onsets(twin["controller.fault_detected"].to_numpy()) == 2
    r = false_alarms(run, RUDDER, H, twin)
    assert not r["false_alarm"]
    # exposure: the twin's 10 s plus the run's 9 s after the fault
    assert r["false_alarms_per_hour"] == pytest.approx(2 / 19.0 * 3600)
    # a thruster-only run whose rudder detector fires once after the fault: one more
    r = false_alarms(run, THRUSTER, H, twin)
    assert r["false_alarm"] and r["false_alarms_per_hour"] == pytest.approx(3 / 19.0 * 3600)
    # a quiet twin and a quiet run: zero; no twin: no rate
    assert false_alarms(run, RUDDER, H, trace())["false_alarms_per_hour"] == 0.0
    assert false_alarms(run, RUDDER, H, None)["false_alarms_per_hour"] is None
    # a run without fault is its own twin
    r = false_alarms(trace(detected=lambda t: t > 5), None, H)
    assert r["false_alarms_per_hour"] == pytest.approx(1 / 10.0 * 3600)


def test_a_run_without_detectors_has_no_alarm_metrics():
    df = trace().drop(columns=["controller.fault_detected", "controller.T1_effectiveness_est",
                               "controller.T2_effectiveness_est"])
    assert false_alarms(df, RUDDER, H, df) == {}


def test_each_detector_is_judged_against_its_own_fault():
    """Rudder at 1 s, T1 at 4 s: a T1 alarm at 3 s is false although it comes after the first fault."""
    both = FaultTimeline([Fault(time=T_F, rudder_stuck_angle=0.2), Fault(time=4.0, T1_effectiveness=0.0)])
    early = lambda t: np.where(t >= 3.0, 0.0, 1.0)  # noqa: E731
    late = lambda t: np.where(t >= 4.1, 0.0, 1.0)  # noqa: E731
    assert false_alarms(trace(t1=early), both, H, trace())["false_alarm"]
    assert not false_alarms(trace(t1=late), both, H, trace())["false_alarm"]
