"""The fixed-step master on tiny test FMUs: connections by name, step ordering, event timing, atomic output, CLI."""
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from cosim.config.case import Connection, load_case
from cosim.config.scenario import parse_scenario
from cosim.engine.loop import RunError, run_system
from cosim.engine.system import FmuConfig, System, build_system
from cosim.master import main

ROOT = Path(__file__).resolve().parent.parent
H = 0.01


def chain(test_fmus, events=(), stop=0.1, gain_params=None, connections=None):
    """source.count -> gain.u (and odd -> flag, n -> m), stepped source first."""
    connections = connections or [Connection("source", "count", "gain", "u"),
                                  Connection("source", "odd", "gain", "flag"),
                                  Connection("source", "n", "gain", "m")]
    scenario = parse_scenario({"events": list(events)}) if events else None
    return System("t", (FmuConfig("source", test_fmus["Source"]),
                        FmuConfig("gain", test_fmus["Gain"], dict(gain_params or {}))),
                  tuple(connections), stop, H, scenario)


def ev(time, action, value=None, variable="u", model="gain"):
    e = {"time": time, "model": model, "variable": variable, "action": action}
    if action != "reset":
        e["value"] = value
    return e


def test_records_every_output_of_every_fmu_at_every_point(test_fmus):
    df = run_system(chain(test_fmus))
    assert list(df.columns) == ["time", "source.count", "source.n", "source.odd",
                                "gain.y", "gain.flag_out", "gain.m_out", "gain.tag_out"]
    assert len(df) == 11
    assert df["time"].tolist() == [n * H for n in range(11)]  # integer step counter, t = n*h exactly
    assert df["source.count"].tolist() == list(range(11))
    assert (df["gain.tag_out"] == "gain!").all()


def test_string_parameters_reach_the_fmu(test_fmus):
    df = run_system(chain(test_fmus, gain_params={"tag": "heading"}))
    assert (df["gain.tag_out"] == "heading!").all()


def test_jacobi_delays_a_signal_by_one_step_per_connection(test_fmus):
    df = run_system(chain(test_fmus, gain_params={"k": 3.0}), coupling="jacobi")
    # at t_n the gain shows k * u(t_{n-1}): it stepped on the source's output at the step's start
    assert df["gain.y"].tolist() == [0.0, 0.0] + [3.0 * (n - 1) for n in range(2, 11)]
    assert df["gain.m_out"].tolist() == [0, 0] + list(range(1, 10))
    assert df["gain.flag_out"].tolist() == [False, False] + [bool((n - 1) % 2) for n in range(2, 11)]


def test_gauss_seidel_feeds_the_freshest_output_in_the_listed_order(test_fmus):
    df = run_system(chain(test_fmus, gain_params={"k": 3.0}), coupling="gauss-seidel")
    # source stepped first, so the gain steps on the source's output at t + h: no delay
    assert df["gain.y"].tolist() == [0.0] + [3.0 * n for n in range(1, 11)]
    assert df["gain.m_out"].tolist() == list(range(11))


def test_connection_is_by_name_not_by_position(test_fmus):
    df = run_system(chain(test_fmus, connections=[Connection("source", "n", "gain", "m")]))
    assert (df["gain.y"] == 0.0).all() and df["gain.m_out"].tolist()[2:] == list(range(1, 10))


def test_override_bias_and_reset_apply_at_the_right_step(test_fmus):
    events = [ev(0.03, "override", 100.0), ev(0.05, "reset"), ev(0.07 - 5e-10, "bias", 0.5),
              ev(0.09, "reset"), ev(0.02, "override", True, variable="flag"), ev(0.04, "bias", 10, variable="m")]
    df = run_system(chain(test_fmus, events, gain_params={"k": 3.0}))
    y = df["gain.y"].tolist()
    # the input of step n (t_n -> t_n+1) carries an event due at t_n; the gain shows it at t_n+1
    assert y == [0.0, 0.0, 3.0, 6.0, 300.0, 300.0, 15.0, 18.0, 22.5, 25.5, 27.0]
    assert df["gain.flag_out"].tolist()[3:] == [True] * 8
    assert df["gain.m_out"].tolist() == [0, 0, 1, 2, 3, 14, 15, 16, 17, 18, 19]


def test_events_at_time_zero_are_in_force_from_initialisation(test_fmus):
    events = [ev(0.0, "override", 5.0, variable="k"), ev(0.0, "override", 7.0)]
    df = run_system(chain(test_fmus, events))
    assert df["gain.y"].tolist()[1:] == [35.0] * 10


def test_tunable_parameter_and_unconnected_input_follow_the_schedule(test_fmus):
    events = [ev(0.02, "override", 1.0, variable="offset"), ev(0.05, "reset", variable="offset")]
    df = run_system(chain(test_fmus, events, gain_params={"k": 0.0, "offset": 0.25},
                          connections=[Connection("source", "n", "gain", "m")]))
    # offset is the case's 0.25, overridden to 1.0 from step 2, back to 0.25 from step 5
    assert df["gain.y"].tolist() == [0.0, 0.25, 0.25, 1.0, 1.0, 1.0, 0.25, 0.25, 0.25, 0.25, 0.25]


def test_failed_fmu_call_names_instance_time_and_the_fmus_message(test_fmus):
    with pytest.raises(RunError) as err:
        run_system(chain(test_fmus, gain_params={"fail_at": 0.05}))
    message = str(err.value)
    assert message.startswith("gain: doStep at t = 0.05 failed")
    assert "FMU said: deliberate failure at t = 0.05" in message


def test_loading_an_fmu_leaves_the_installed_pythonfmu_in_place(test_fmus):
    import pythonfmu.builder
    run_system(chain(test_fmus))
    assert (Path(pythonfmu.builder.__file__).parent / "resources" / "binaries").is_dir()  # builds still work


def test_fmu_log_messages_reach_the_caller(test_fmus):
    seen = []
    with pytest.raises(RunError):
        run_system(chain(test_fmus, gain_params={"fail_at": 0.0}), on_log=seen.append)
    assert any(m.instance == "gain" and m.status == "ERROR" and "deliberate" in m.message for m in seen)


# ---------------------------------------------------------------- the command line and its output
CASE = """
description = "source -> controller (a gain)"
stop_time = 0.1
step = 0.01
{scenario}
connections = ["source.count -> controller.u", "source.odd -> controller.flag", "source.n -> controller.m"]

[fmus.source]
fmu = "{source}"

[fmus.controller]
parameters = {{ k = 2.0 }}

[controllers.good]
fmu = "{gain}"
parameters = {{ k = 3.0 }}

[controllers.bad]
fmu = "{gain}"
parameters = {{ fail_at = 0.05 }}
"""


def write_case(tmp_path, test_fmus, events=None, text=None):
    scenario = ""
    if events is not None:
        (tmp_path / "s.json").write_text(json.dumps({"events": events, "end": 0.1}))
        scenario = 'scenario = "s.json"'
    path = tmp_path / "tiny.toml"
    path.write_text(text if text is not None else
                    CASE.format(scenario=scenario, source=test_fmus["Source"], gain=test_fmus["Gain"]))
    return path


def test_cli_writes_one_csv_per_controller_and_a_summary(tmp_path, test_fmus, capsys):
    case = write_case(tmp_path, test_fmus, events=[ev(0.03, "override", 100.0, model="controller")])
    out = tmp_path / "out"
    assert main([str(case), "--controllers", "good", "--out", str(out), "--no-plots", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["good.csv", "summary.json"]
    df = pd.read_csv(out / "good.csv")
    assert list(df.columns) == ["time", "source.count", "source.n", "source.odd",
                                "controller.y", "controller.flag_out", "controller.m_out", "controller.tag_out"]
    assert df["controller.y"].tolist()[3:6] == [6.0, 300.0, 300.0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["case"] == "tiny" and list(summary["controllers"]) == ["good"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_failed_run_leaves_the_previous_results_intact(tmp_path, test_fmus, capsys):
    case = write_case(tmp_path, test_fmus)
    out = tmp_path / "out"
    assert main([str(case), "--controllers", "good", "--out", str(out), "--no-plots", "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert main([str(case), "--out", str(out), "--no-plots", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1].startswith("error: tiny [bad]: controller: doStep at t = 0.05 failed")
    assert "deliberate failure" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before   # no bad.csv, good.csv unchanged
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary left


def test_a_failed_first_run_leaves_no_output_directory(tmp_path, test_fmus, capsys):
    case = write_case(tmp_path, test_fmus)
    out = tmp_path / "fresh"
    assert main([str(case), "--controllers", "good,bad", "--out", str(out), "--no-plots", "--quiet"]) == 1
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]


def test_coupling_option_changes_the_step_order(tmp_path, test_fmus, capsys):
    case = write_case(tmp_path, test_fmus)
    for coupling, expected in (("jacobi", 3.0), ("gauss-seidel", 6.0)):
        out = tmp_path / coupling
        assert main([str(case), "--controllers", "good", "--out", str(out), "--no-plots", "--quiet",
                     "--coupling", coupling]) == 0
        assert pd.read_csv(out / "good.csv")["controller.y"].iloc[2] == expected


@pytest.mark.parametrize("args, fragment", [
    (["--coupling", "euler"], "invalid choice: 'euler'"),
    (["--fault-info", "psychic"], "invalid choice: 'psychic'"),
    (["--frobnicate"], "unrecognized arguments: --frobnicate"),
    (["--controllers", "good,ftmpc"], "unknown controller(s) ['ftmpc'] for tiny; choose from good, bad"),
    (["--fault-info", "oracle"], "--fault-info sets fault_info (Gain.fmu): no such parameter"),
])
def test_bad_arguments_exit_2_with_the_reason(tmp_path, test_fmus, capsys, args, fragment):
    case = write_case(tmp_path, test_fmus)
    assert main([str(case), "--out", str(tmp_path / "o"), "--no-plots"] + args) == 2
    assert fragment in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_bad_schedule_exits_2_before_running(tmp_path, test_fmus, capsys):
    case = write_case(tmp_path, test_fmus, events=[ev(0.05, "override", 1e6, model="controller")])
    assert main([str(case), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("error: tiny.toml: s.json event 0 (override controller.u at t = 0.05 s): u = 1000000.0 is outside "
                   "its declared range [-500, 500]")


def test_cli_exit_codes_from_a_real_process(tmp_path, test_fmus):
    def run(*args):
        return subprocess.run([sys.executable, "-m", "cosim.master", *args], capture_output=True, text=True,
                              cwd=tmp_path, timeout=120)
    helped = run("--help")
    assert helped.returncode == 0
    for option in ("--controllers", "--out", "--no-plots", "--fault-info", "--coupling", "--seed", "--quiet"):
        assert option in helped.stdout
    missing = run("case9")
    assert missing.returncode == 2
    assert missing.stderr.strip() == ("error: no case named 'case9'; known cases: case1, case1_sea, case2, case2_los, case3 "
                                      "(or give a path to a .toml)")
    case = write_case(tmp_path, test_fmus)
    failed = run(str(case), "--no-plots", "--quiet")
    assert failed.returncode == 1 and "error: tiny [bad]" in failed.stderr
    assert not (tmp_path / "results").exists()   # nothing at all: no results/tiny, no temporary (the runs come first)
    good = run(str(case), "--no-plots", "--controllers", "good")
    assert good.returncode == 0, good.stderr
    assert (tmp_path / "results" / "tiny" / "good.csv").exists()   # default: results/<case>/


def test_case_system_puts_the_chosen_controller_into_the_controller_instance(tmp_path, test_fmus):
    case = load_case(write_case(tmp_path, test_fmus))
    system = build_system(case, "bad", {"offset": 1.0}, validate=False)
    assert system.fmu("controller").fmu == test_fmus["Gain"]
    assert system.fmu("controller").parameters == {"k": 2.0, "fail_at": 0.05, "offset": 1.0}
    assert build_system(case, "good", validate=False).fmu("controller").parameters == {"k": 3.0}


def test_a_run_reports_its_timing_beside_its_results(test_fmus):
    df = run_system(chain(test_fmus))
    timing = df.attrs["run"]
    n_steps = len(df) - 1
    assert set(timing.do_step_s) == {"source", "gain"}
    assert all(len(v) == n_steps and min(v) > 0 for v in timing.do_step_s.values())
    assert timing.simulated_s == pytest.approx(df["time"].iloc[-1])
    assert 0 < timing.master_s < timing.loop_s and timing.startup_s > 0
    assert timing.real_time_factor == pytest.approx(timing.simulated_s / timing.loop_s)


def test_no_twin_leaves_the_fault_effect_null_and_a_fault_free_system_is_its_own_twin(tmp_path, test_fmus):
    case = write_case(tmp_path, test_fmus, events=[ev(0.03, "override", 100.0, model="controller")])
    for flags, expected in ((["--no-twin"], None), ([], {"max_heading_deviation_deg": None, "recovery_time_s": None,
                                                         "steady_offset_deg": None,
                                                         "max_position_deviation_m": None})):
        out = tmp_path / f"out{len(flags)}"
        assert main([str(case), "--controllers", "good", "--out", str(out), "--no-plots", "--quiet", *flags]) == 0
        summary = json.loads((out / "summary.json").read_text())
        assert summary["controllers"]["good"]["fault_effect"] == expected   # the tiny system has no psi, x, y
        assert summary["fault_free_twin"] is (expected is not None)
        assert not (out / "twin").exists()                                  # no fault events: nothing extra run
