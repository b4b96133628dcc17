"""Metrics and figures on synthetic runs whose figures of merit are known by construction."""
import math

import numpy as np
import pandas as pd
import pytest

from cosim.studies.analysis import metrics

from cosim.studies.figures import plots

H = 0.01


def synthetic(n=1001, fault=2.0, settle=5.0):
    """A run: heading error 5 deg between the fault and `settle`, 0.5 deg after; psi wraps past pi."""
    t = np.arange(n) * H
    e = np.where((t >= fault) & (t < settle), math.radians(5.0), math.radians(0.5))
    e[t < fault] = 0.0
    psi_ref = np.full(n, math.pi - 0.001)
    T1 = np.where(t >= 8.5, 20.0, 50.0 * np.sin(t))
    return pd.DataFrame({
        "time": t,
        "plant.x": t, "plant.y": 0.1 * t, "plant.psi": psi_ref + e, "plant.delta_R": np.full(n, 0.26),
        "guidance.psi_ref": psi_ref, "guidance.x_ref": t, "guidance.y_ref": np.zeros(n),
        "guidance.position_error": np.abs(np.sin(t)),
        "controller.T1": T1, "controller.T2": -T1,
        "controller.solve_time": np.r_[0.0, np.full(n - 1, 0.002)], "controller.cost": np.r_[0.0, np.full(n - 1, 3.0)],
        "controller.status": np.r_[0, np.where(np.arange(n - 1) % 100 == 0, 1, 0)],
        "controller.fault_detected": t >= fault + 0.05,
    })


def test_metrics_of_a_known_run():
    m = metrics.controller_metrics(synthetic(), 2.0)
    assert m["max_abs_heading_error_after_fault_deg"] == pytest.approx(5.0, abs=1e-9)  # through the +-pi wrap
    assert m["heading_settling_time_after_fault_s"] == pytest.approx(3.0)
    assert m["final_heading_error_deg"] == pytest.approx(0.5, abs=1e-9)
    assert m["max_position_error_m"] == pytest.approx(1.0, abs=1e-4)
    assert m["T1_peak_abs_N"] == pytest.approx(50.0, abs=1e-4) and m["T1_steady_N"] == 20.0
    assert m["T2_steady_N"] == -20.0
    assert m["solve_time_mean_ms"] == pytest.approx(2.0) and m["solve_time_p99_ms"] == pytest.approx(2.0)
    assert m["cost_mean"] == pytest.approx(3.0)
    assert m["detection_delay_s"] == pytest.approx(0.05)
    assert m["status_nonzero_samples"] == 10 and m["solver_fallback_samples"] == 10


def test_settling_is_none_when_the_error_never_returns_to_the_band():
    m = metrics.controller_metrics(synthetic(settle=99.0), 2.0)
    assert m["heading_settling_time_after_fault_s"] is None


def test_metrics_of_missing_signals_are_left_out():
    assert metrics.controller_metrics(pd.DataFrame({"time": [0.0, 0.01], "a.b": [1, 2]}), None) == {}


def test_figures_are_written(tmp_path):
    results = {"mpc": synthetic(), "ftmpc": synthetic(settle=3.0)}
    paths = plots.make_figures(results, tmp_path, fault_time=2.0, labels={"mpc": "MPC", "ftmpc": "FTMPC"},
                               figures={"trajectory": "4a"}, title="case")
    assert sorted(p.name for p in paths) == ["efforts.png", "errors.png", "heading.png", "solve_time.png",
                                             "trajectory.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_block_means_of_100_samples():
    np.testing.assert_allclose(plots.block_means(np.r_[np.ones(100), 3 * np.ones(50)]), [1.0, 3.0])


# ---------------------------------------------------------------- fault effect against the fault-free twin
def twin_pair(deviation_deg, fault=2.0, n=1001):
    """A run and its twin: the twin's psi_ref + 0.1 rad sine (a reference-like wander that must cancel),
    the run the same plus ``deviation_deg(t)`` [deg] from the fault on; the run's y is 1 m off after it."""
    t = np.arange(n) * H
    base = math.pi - 0.001 + 0.1 * np.sin(t)            # wraps past +pi with the deviation
    dev = np.where(t >= fault - 1e-9, np.vectorize(deviation_deg)(t), 0.0)
    twin = pd.DataFrame({"time": t, "plant.x": t, "plant.y": 0 * t, "plant.psi": base})
    run = pd.DataFrame({"time": t, "plant.x": t, "plant.y": np.where(t >= fault, 1.0, 0.0),
                        "plant.psi": base + np.radians(dev)})
    return run, twin


def test_twin_deviation_ignores_what_the_twin_also_does():
    run, twin = twin_pair(lambda t: 4.0 if t < 5.0 else -0.2)
    fe = metrics.fault_effect(run, twin, 2.0)
    assert fe["max_heading_deviation_deg"] == pytest.approx(4.0, abs=1e-9)   # through the +-pi wrap
    assert fe["recovery_time_s"] == pytest.approx(3.0)
    assert fe["steady_offset_deg"] == pytest.approx(-0.2, abs=1e-9)
    assert fe["max_position_deviation_m"] == pytest.approx(1.0)


def test_identical_twin_has_no_fault_effect():
    run, twin = twin_pair(lambda t: 0.0)
    assert metrics.fault_effect(run, twin, 2.0) == {"max_heading_deviation_deg": 0.0, "recovery_time_s": 0.0,
                                                   "steady_offset_deg": 0.0, "max_position_deviation_m": 1.0}


@pytest.mark.parametrize("tail_deg, recovered", [(0.5 - 1e-6, True), (-(0.5 - 1e-6), True),
                                                 (0.5 + 1e-6, False), (-(0.5 + 1e-6), False)])
def test_recovery_at_the_half_degree_band_boundary(tail_deg, recovered):
    """Just inside |psi - psi_twin| < 0.5 deg to the end is recovered (2 s after the fault), just outside
    is never (exactly 0.5 deg is a matter of float rounding in ssa, so it is not asserted)."""
    run, twin = twin_pair(lambda t: 3.0 if t < 4.0 else tail_deg)
    fe = metrics.fault_effect(run, twin, 2.0)
    if recovered:
        assert fe["recovery_time_s"] == pytest.approx(2.0)
    else:
        assert fe["recovery_time_s"] is None


def test_twin_on_another_time_grid_is_refused():
    run, twin = twin_pair(lambda t: 0.0)
    with pytest.raises(ValueError, match="time grid"):
        metrics.fault_effect(run, twin.iloc[:-1], 2.0)


def test_cost_and_controllability_do_not_apply_to_bftc():
    m = metrics.mark_not_applicable(metrics.controller_metrics(synthetic(), 2.0), "build/BFTC.fmu")
    assert m["cost_mean"] is None and m["controllable"] is None
    assert metrics.mark_not_applicable(metrics.controller_metrics(synthetic(), 2.0), "FTMPC")["cost_mean"] == 3.0


def test_fault_free_twin_drops_the_timeline_events_only():
    from cosim.config.fault import Fault, FaultTimeline
    from cosim.config.scenario import parse_scenario
    from cosim.engine.system import System
    from cosim.engine.twin import fault_free
    faults = FaultTimeline([Fault(time=1.0, rudder_stuck_angle=0.2), Fault(time=3.0, T2_effectiveness=0.0)])
    other = {"time": 2.0, "model": "plant", "variable": "dist_X_amp", "action": "override", "value": 0.1}
    scenario = parse_scenario({"events": faults.events("plant", "controller") + [other]}, None)
    system = System("s", (), (), 5.0, 0.01, scenario, faults=faults)
    twin = fault_free(system)
    assert [(e.model, e.variable) for e in twin.scenario.events] == [("plant", "dist_X_amp")]
    assert not twin.faults
    assert fault_free(System("s", (), (), 5.0, 0.01, None)).scenario is None


def test_summary_timing_comes_from_the_run_and_is_null_for_another_engine():
    import pandas as pd

    from cosim.engine.loop import RunTiming
    from cosim.studies.analysis.metrics import run_timing

    df = pd.DataFrame({"time": [0.0, 0.01, 0.02]})
    assert run_timing(df) is None                      # e.g. libcosim's results
    df.attrs["run"] = RunTiming(startup_s=0.5, loop_s=0.004, simulated_s=0.02,
                                do_step_s={"plant": [0.001, 0.002], "controller": [0.0005, 0.0005]})
    t = run_timing(df)
    assert t["wall_time_s"] == 0.004 and t["startup_s"] == 0.5
    assert t["real_time_factor"] == pytest.approx(5.0)            # 0.02 s simulated in 0.004 s of loop
    assert t["master_ms_per_step"] == pytest.approx((0.004 - 0.004) / 2 * 1e3)
    assert t["do_step_median_ms"] == {"plant": pytest.approx(1.5), "controller": pytest.approx(0.5)}
