"""Sweeps on a local Dask cluster: same results as the master run by run, failures recorded, resume."""
import json
import math
import textwrap

import pandas as pd
import pytest

from cosim.engine.loop import run_system
from cosim.engine.system import validate_system
from cosim.engine.twin import fault_free
from cosim.hosting.variables import describe
from cosim.studies.analysis import metrics
from cosim.studies.analysis.alarms import false_alarms
from cosim.config import sweep_spec
from cosim.cli import sweep_command as command
from cosim.studies.sweep import plan, runner, store
from cosim.studies.sweep.analysis import trim_check

pytestmark = pytest.mark.xdist_group("sweep")   # one local cluster at a time on a 2-core machine

SMALL = """
description = "case 1 cut to 3 s: three fault types, FTMPC and MPC"
base_case = "case1"
stop_time = 3.0
[fixed]
fault_info = "oracle"
fault_time = 1.0
rudder_stuck_angle_deg = 20.0
effectiveness = 0.0
[grid]
controller = ["ftmpc", "mpc"]
fault_type = ["rudder_stuck", "T1_effectiveness", "rudder_stuck_at_current"]
"""

FAILING = """
description = "one run whose plant blows up (disturbance 1e300 times eq. 38): fails inside its worker"
base_case = "case1"
stop_time = 2.0
[fixed]
controller = "ftmpc"
fault_type = "rudder_stuck"
fault_time = 1.0
rudder_stuck_angle_deg = 10.0
[grid]
disturbance_scale = [1.0, 1e300]
"""


def write_spec(tmp_path, text, name):
    path = tmp_path / f"{name}.toml"
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                           scheduler_kwargs={"dashboard": False})
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def small(client, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep")
    spec = sweep_spec.load_spec(write_spec(tmp, SMALL, "small"))
    result = runner.run_sweep(spec, tmp / "out", client=client, progress=False)
    return spec, result


def comparable(m):
    return {k: v for k, v in m.items() if not k.startswith("solve_time")}   # wall-clock, differs run to run


def test_sweep_on_two_workers_gives_the_masters_results_run_by_run(small):
    spec, result = small
    df = result.table
    assert len(df) == 6 and df["ok"].all() and result.failed == 0
    hosts = {json.loads((result.out_dir / "runs" / f"{k}.json").read_text())["host"] for k in df["key"]}
    assert len(hosts) == 2                                     # both workers ran some
    for run in plan.expand(spec):
        system, fault_t = plan.make_system(spec.case, run)
        system = validate_system(system, {f.name: describe(f.fmu) for f in system.fmus})
        df_run = run_system(system, run["coupling"])
        expected = metrics.controller_metrics(df_run, fault_t, metrics.on_grid(system.faults.rudder_time, system.step))
        expected.update(metrics.thruster_detection(df_run, system.faults, system.step))
        twin = run_system(fault_free(system), run["coupling"])
        expected.update(false_alarms(df_run, system.faults, system.step, twin))
        expected["fault_effect"] = metrics.fault_effect(df_run, twin, fault_t)
        expected.update(trim_check(run, df_run, plan.run_fault(run)))   # the sweep's own trim check of the plant
        stored = json.loads((result.out_dir / "runs" / f"{run['key']}.json").read_text())
        assert comparable(stored["metrics"]) == comparable(expected), run
        row = df[df["key"] == run["key"]].iloc[0]
        fe = expected["fault_effect"]                          # recovery is judged against the fault-free twin
        assert row["max_heading_error_deg"] == fe["max_heading_deviation_deg"]
        assert bool(row["recovered"]) == (fe["recovery_time_s"] is not None)


def test_sweep_outputs_table_and_figures(small):
    _, result = small
    table = store.load_results(result.out_dir)
    assert sorted(table["key"]) == sorted(result.table["key"])
    assert set(sweep_spec.RESULT_COLUMNS) <= set(table.columns)
    names = {p.name for p in result.figures}
    assert "recovered_fraction.png" in names
    assert {"heatmap_recovery_time_rudder_stuck.png", "heatmap_max_heading_error_rudder_stuck.png",
            "heatmap_recovery_time_T1_effectiveness.png"} <= names
    assert all(p.stat().st_size > 1000 for p in result.figures)
    info = json.loads((result.out_dir / "sweep.json").read_text())
    assert info["runs"] == 6 and info["workers"] == 2 and info["runs_per_minute"] > 0


def test_resume_skips_finished_runs(small, client):
    spec, result = small
    runs_dir = result.out_dir / "runs"
    before = {p.name: p.stat().st_mtime_ns for p in runs_dir.glob("*.json")}
    again = runner.run_sweep(spec, result.out_dir, client=client, progress=False, plots=False)
    assert again.submitted == 0 and again.skipped == 6
    assert {p.name: p.stat().st_mtime_ns for p in runs_dir.glob("*.json")} == before
    victim = sorted(before)[0]
    (runs_dir / victim).unlink()                               # as if interrupted before this one finished
    third = runner.run_sweep(spec, result.out_dir, client=client, progress=False, plots=False)
    assert third.submitted == 1 and third.skipped == 5
    assert {p.name for p in runs_dir.glob("*.json")} == set(before)
    pd.testing.assert_frame_equal(third.table.drop(columns=["elapsed_s", "host"] + [c for c in third.table
                                                                                     if "solve_time" in c]),
                                  result.table.drop(columns=["elapsed_s", "host"] + [c for c in result.table
                                                                                      if "solve_time" in c]))


def test_a_run_that_raises_in_its_worker_is_recorded_and_the_rest_complete(client, tmp_path):
    spec = sweep_spec.load_spec(write_spec(tmp_path, FAILING, "failing"))
    result = runner.run_sweep(spec, tmp_path / "out", client=client, progress=False, plots=False, keep_traces=True)
    df = result.table.set_index("disturbance_scale")
    assert result.failed == 1
    assert not df.loc[1e300, "ok"] and "plant" in df.loc[1e300, "error"]
    assert df.loc[1.0, "ok"] and df.loc[1.0, "max_heading_error_deg"] < 1.0
    record = json.loads((tmp_path / "out" / "runs" / f"{df.loc[1e300, 'key']}.json").read_text())
    assert record["ok"] is False and record["error"]
    trace = pd.read_csv(tmp_path / "out" / "traces" / f"{df.loc[1.0, 'key']}.csv")
    assert len(trace) == 201 and trace["plant.delta_R"].iloc[-1] == pytest.approx(math.radians(10.0))


# ---------------------------------------------------------------- the spec, without a cluster
def test_axes_a_fault_type_does_not_use_are_dropped_and_runs_deduplicated(tmp_path):
    spec = sweep_spec.load_spec(write_spec(tmp_path, """
        base_case = "case1"
        [grid]
        fault_type = ["rudder_stuck", "T2_effectiveness", "none"]
        rudder_stuck_angle_deg = {start = -30, stop = 30, num = 5}
        effectiveness = [0.0, 0.5]
    """, "dedupe"))
    runs = plan.expand(spec)
    by_type = {t: [r for r in runs if r["fault_type"] == t] for t in ("rudder_stuck", "T2_effectiveness", "none")}
    assert [r["rudder_stuck_angle_deg"] for r in by_type["rudder_stuck"]] == [-30.0, -15.0, 0.0, 15.0, 30.0]
    assert all(r["effectiveness"] is None for r in by_type["rudder_stuck"])
    assert sorted(r["effectiveness"] for r in by_type["T2_effectiveness"]) == [0.0, 0.5]
    assert len(by_type["none"]) == 1 and by_type["none"][0]["fault_time"] is None
    assert by_type["T2_effectiveness"][0]["fault_time"] == 1.5            # the base case's fault time
    assert len({r["key"] for r in runs}) == len(runs) == 8


def test_random_draws_follow_the_seed_and_the_bounds(tmp_path):
    text = """
        base_case = "case1"
        [random]
        n = 25
        seed = {seed}
        rudder_stuck_angle_deg = {{min = -30, max = 30}}
        fault_time = {{min = 1.0, max = 4.0}}
        controller = ["ftmpc", "bftc"]
    """
    a = plan.expand(sweep_spec.load_spec(write_spec(tmp_path, text.format(seed=7), "a")))
    b = plan.expand(sweep_spec.load_spec(write_spec(tmp_path, text.format(seed=7), "b")))
    c = plan.expand(sweep_spec.load_spec(write_spec(tmp_path, text.format(seed=8), "c")))
    assert [r["key"] for r in a] == [r["key"] for r in b] != [r["key"] for r in c]
    assert all(-30 <= r["rudder_stuck_angle_deg"] <= 30 and 1.0 <= r["fault_time"] <= 4.0 for r in a)
    assert {r["controller"] for r in a} == {"ftmpc", "bftc"}


@pytest.mark.parametrize("body, message", [
    ('base_case = "case1"\n[grid]\nalpha = [1]', r"\[grid\] alpha: not an allowed name: Input should be 'controller'"),
    ('base_case = "case1"\n[grid]\ncontroller = ["pid"]', "controller 'pid'"),
    ('base_case = "case1"\n[grid]\nfault_type = ["rudder_stuck+gremlins"]', "gremlins"),
    ('base_case = "case9"', "no case named 'case9'"),
    ('base_case = "case1"\nstop_time = 1.005', "whole number"),
    ('base_case = "case1"\n[random]\nseed = 1', r"\[random\] n: missing"),
    ('base_case = "case1"\n[grid]\nrudder_stuck_angle_deg = [10, 95]', r"rudder_stuck_angle_deg = 95.0 is outside \[-30, 30\]"),
    ('base_case = "case1"\n[fixed]\nfault_type = "T1_effectiveness"\neffectiveness = 1.01', r"\[fixed\] effectiveness: effectiveness = 1.01 is outside \[0, 1\]"),
])
def test_bad_specs_are_refused_with_a_message(tmp_path, body, message):
    path = write_spec(tmp_path, body, "bad")
    with pytest.raises(sweep_spec.SweepError, match=message):
        sweep_spec.load_spec(path)
    assert command.main([str(path), "--dry-run"]) == 2


def test_shipped_specs_are_valid():
    small = plan.expand(sweep_spec.load_spec("case1_alpha"))
    envelope = plan.expand(sweep_spec.load_spec("envelope"))
    assert 4 <= len(small) <= 10 < len(envelope)
    assert {r["controller"] for r in envelope} == {"ftmpc", "mpc", "mpc_all", "bftc"}
    assert {r["fault_info"] for r in envelope} == {"oracle", "detect"}
