"""The three paper cases end to end through the built FMUs and the master (``python -m cosim.master``).

Behaviour asserted on the measured trajectories, and the runs compared with the committed golden
tables (``python -m cosim.golden --update`` regenerates those on purpose).
"""
import math

import numpy as np
import pytest

from cosim.studies.paper import golden_tables as golden
from cosim.studies.run.results import run_case_into

pytestmark = pytest.mark.slow
# one xdist group per case, so that with ``--dist loadgroup`` each case runs once, on one worker
CASE_PARAMS = {c: pytest.param(c, marks=pytest.mark.xdist_group(c)) for c in golden.CASES}
all_cases = pytest.mark.parametrize("results", list(CASE_PARAMS.values()), indirect=True)


@pytest.fixture(scope="module")
def results(request, tmp_path_factory):
    return run_case_into(request.param, tmp_path_factory.mktemp(request.param) / "out",
                    plots=request.param == "case1")


def heading_error_deg(df):
    e = df["plant.psi"] - df["guidance.psi_ref"]
    return np.degrees((e + math.pi) % (2 * math.pi) - math.pi)


@all_cases
def test_outputs_written(results):
    files = {p.name for p in results.folder.iterdir()}
    assert "summary.json" in files and {f"{c}.csv" for c in results.summary["controllers"]} <= files
    if results.case == "case1":
        assert {"trajectory.png", "heading.png", "errors.png", "efforts.png", "solve_time.png"} <= files
    for df in results.traces.values():
        assert {"time", "plant.psi", "controller.T1", "guidance.psi_ref"} <= set(df.columns)
        assert np.isfinite(df.select_dtypes("number").to_numpy()).all()


@all_cases
def test_ftmpc_settles_to_the_reference_after_the_fault(results):
    ft = results.summary["controllers"]["ftmpc"]
    assert ft["heading_settling_time_after_fault_s"] is not None
    e = heading_error_deg(results.traces["ftmpc"])
    assert np.max(np.abs(e[-100:])) < 1.0                      # the last second within 1 deg
    assert ft["detection_delay_s"] is not None and 0 <= ft["detection_delay_s"] <= 0.05
    assert ft["solver_fallback_samples"] == 0


@all_cases
def test_conventional_mpc_ends_with_a_larger_heading_error(results):
    e_ft = np.abs(heading_error_deg(results.traces["ftmpc"])[-200:]).mean()
    for c in ("mpc", "mpc_all"):
        e_mpc = np.abs(heading_error_deg(results.traces[c])[-200:]).mean()
        assert e_mpc > 5 * e_ft, c


def _at(df, t):
    return int(np.argmin(np.abs(df["time"].to_numpy() - t)))


@all_cases
def test_papers_mpc_loses_the_heading_after_the_fault(results):
    """Section 4: the conventional MPC (rudder only, no fault response) "rapidly diverges" (case 1),
    "-100 deg at 12 s and continued to diverge" (case 2), "fails to maintain stable control" (case 3)."""
    fault = results.summary["fault_time_s"]
    mpc = results.traces["mpc"]
    assert abs(heading_error_deg(mpc).iloc[_at(mpc, fault + 5.0)]) > 10.0
    assert results.summary["controllers"]["mpc"]["fault_effect"]["recovery_time_s"] is None


@all_cases
def test_ftmpc_recovers_and_its_fault_effect_is_smaller_than_both_mpcs(results):
    """FTMPC ends within 0.5 deg of its fault-free twin and below both MPCs' offsets; its peak deviation
    is below the paper's MPC's everywhere and below the all-actuator MPC's in cases 1 and 2. In case 3
    the fault comes during an LOS corner flown on saturated thrusters by both, and the peak is set by
    the shifted corner (FTMPC 35.6 deg, MPC over all actuators 34.3 deg): not asserted there."""
    c = results.summary["controllers"]
    ft = c["ftmpc"]["fault_effect"]
    assert abs(heading_error_deg(results.traces["ftmpc"]).iloc[-1]) < 0.5
    assert ft["recovery_time_s"] is not None and abs(ft["steady_offset_deg"]) < 0.5
    for other in ("mpc", "mpc_all"):
        assert abs(ft["steady_offset_deg"]) < abs(c[other]["fault_effect"]["steady_offset_deg"]), other
    others = ("mpc",) if results.case == "case3" else ("mpc", "mpc_all")
    for other in others:
        assert ft["max_heading_deviation_deg"] < c[other]["fault_effect"]["max_heading_deviation_deg"], other


@pytest.mark.parametrize("results", [CASE_PARAMS["case2"]], indirect=True)
def test_case2_rudder_holds_the_heading_before_the_fault_with_idle_thrusters(results):
    """Fig. 9: T1 = T2 = 0 before the fault; the rudder alone holds the pre-fault heading."""
    for c in ("ftmpc", "mpc"):
        df = results.traces[c]
        t = df["time"].to_numpy()
        w = (t >= 7.5) & (t <= 9.5)
        assert (df["controller.T1"].abs() + df["controller.T2"].abs())[w].mean() < 1.0, c
        assert np.max(np.abs(heading_error_deg(df)[w])) < 1.0, c


@all_cases
def test_fault_free_twins_are_written(results):
    assert {f"{c}.csv" for c in results.summary["controllers"]} <= {p.name for p in (results.folder / "twin").iterdir()}
    assert results.summary["fault_free_twin"] is True


@pytest.mark.parametrize("results", [CASE_PARAMS["case3"]], indirect=True)
def test_case3_position_error_ranking(results):
    """The paper: max position error FTMPC 9.8 m < BFTC 16.7 m. With our model the maximum is set
    by the Z path's sharp corners (reached at the thrusters' limit by every controller), not by the
    fault, so FTMPC and BFTC agree within half a metre (docs/reproduction.md explains)."""
    c = results.summary["controllers"]
    assert abs(c["ftmpc"]["max_position_error_m"] - c["bftc"]["max_position_error_m"]) < 0.5
    assert c["ftmpc"]["final_position_error_m"] < 0.5 and c["bftc"]["final_position_error_m"] < 0.5


@all_cases
def test_runs_match_the_golden_tables(results):
    assert golden.compare(results.case, results.traces) == []
