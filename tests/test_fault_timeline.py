"""Faults as one object to the end: a case's [fault]/[[fault]] tables and its scenario file's fault
events form one timeline, which the twin and every metric read (issue: Restructure 2, item 3)."""
import json
import math

import numpy as np
import pandas as pd
import pytest

from cosim.config.case import load_case
from cosim.config.errors import CaseError, ScenarioError
from cosim.config.fault import Fault, FaultTimeline, faults_in_events
from cosim.config.scenario import parse_scenario
from cosim.studies.analysis import metrics


def case_copy(tmp_path, fault_block: str, stop: float = 10.0, scenario: dict | None = None):
    """case1.toml with its [fault] replaced (and a scenario file next to it when given)."""
    from cosim.config.case import CASES_DIR
    text = (CASES_DIR / "case1.toml").read_text()
    head, rest = text.split("[fault]", 1)
    rest = rest[rest.index("\n[", 1):]     # drop the [fault] table's keys
    head = head.replace("stop_time = 10.0", f"stop_time = {stop}")
    if scenario is not None:
        (tmp_path / "more.json").write_text(json.dumps(scenario))
        head = head.replace("connections = [", 'scenario = "more.json"\nconnections = [', 1)
    path = tmp_path / "mine.toml"
    path.write_text(head + fault_block + rest)
    return path


def estimates(t, drops):
    """A controller trace whose thruster estimates drop to ``value`` at ``time``: {k: (time, value)}."""
    cols = {"time": t}
    for k in (1, 2):
        cols[f"controller.T{k}_effectiveness_est"] = np.ones_like(t)
        if k in drops:
            when, value = drops[k]
            cols[f"controller.T{k}_effectiveness_est"] = np.where(t >= when, value, 1.0)
    return pd.DataFrame(cols)


def test_a_thruster_fault_in_the_scenario_file_joins_the_timeline_and_is_scored_as_a_fault(tmp_path):
    """The defect: a second fault at 5 s from the scenario file was scored as a thruster false alarm."""
    scenario = {"defaults": {"model": "plant", "action": "override"},
                "events": [{"time": 5.0, "variable": "T2_effectiveness", "value": 0.5}]}
    case = case_copy(tmp_path, "[fault]\ntime = 1.5\nrudder_stuck_angle = 0.2617993877991494\n", scenario=scenario)
    faults = load_case(case).faults
    assert [f.time for f in faults] == [1.5, 5.0]
    assert faults.thruster(2) == (5.0, 0.5) and faults.rudder_time == 1.5
    df = estimates(np.arange(0.0, 10.0, 0.01), {2: (5.2, 0.5)})
    m = metrics.thruster_detection(df, faults, 0.01)
    assert m["thruster_false_alarm"] is False
    assert m["T2_detection_delay_s"] == pytest.approx(0.2, abs=1e-9) and m["T2_effectiveness_error"] == 0.0
    # the oracle is told the scenario file's fault too: the timeline makes both events
    events = {(e.model, e.variable, e.time) for e in load_case(case).scenario.events}
    assert ("controller", "fault_T2_effectiveness", 5.0) in events and ("plant", "T2_effectiveness", 5.0) in events


def test_two_faults_of_a_case_file_are_scored_each_against_its_own_time(tmp_path):
    case = case_copy(tmp_path, "[[fault]]\ntime = 1.0\nT1_effectiveness = 0.0\n"
                               "[[fault]]\ntime = 4.0\nT2_effectiveness = 0.6\n")
    faults = load_case(case).faults
    assert faults.thruster(1) == (1.0, 0.0) and faults.thruster(2) == (4.0, 0.6) and faults.rudder_time is None
    t = np.arange(0.0, 10.0, 0.01)
    good = metrics.thruster_detection(estimates(t, {1: (1.1, 0.0), 2: (4.3, 0.6)}), faults, 0.01)
    assert good["thruster_false_alarm"] is False
    assert good["T1_detection_delay_s"] == pytest.approx(0.1, abs=1e-9)
    assert good["T2_detection_delay_s"] == pytest.approx(0.3, abs=1e-9)
    # T2 reported low before its own fault (but after T1's): a false alarm
    early = metrics.thruster_detection(estimates(t, {1: (1.1, 0.0), 2: (3.0, 0.6)}), faults, 0.01)
    assert early["thruster_false_alarm"] is True


def test_the_summary_records_the_timeline_as_data(tmp_path):
    case = load_case(case_copy(tmp_path, "[[fault]]\ntime = 1.0\nrudder_stuck_angle = 0.1\n"
                                         "[[fault]]\ntime = 4.0\nT2_effectiveness = 0.0\n"))
    data = case.faults.to_data()
    assert data == [{"time_s": 1.0, "components": ["rudder_stuck"], "rudder_stuck_angle_rad": 0.1,
                     "rudder_stuck_angle_deg": math.degrees(0.1)},
                    {"time_s": 4.0, "components": ["T2_effectiveness"], "T2_effectiveness": 0.0}]


def test_a_dead_thruster_keeps_its_zero_in_the_timeline_and_its_events():
    """effectiveness 0.0 is the lower end of [0, 1]: an `if e:` would drop it."""
    timeline = FaultTimeline([Fault(time=2.0, T2_effectiveness=0.0)])
    assert timeline.thruster(2) == (2.0, 0.0)
    assert {(e["model"], e["variable"], e["value"]) for e in timeline.events("plant", "controller")} == {
        ("plant", "T2_effectiveness", 0.0), ("controller", "fault_T2_effectiveness", 0.0)}


def test_a_fault_after_the_stop_time_is_one_problem_naming_the_fault(tmp_path):
    with pytest.raises(CaseError) as err:
        load_case(case_copy(tmp_path, "[fault]\ntime = 30.0\nrudder_stuck_angle = 0.2\n"))
    text = str(err.value)
    assert text.startswith("mine.toml: [fault] time: 30.0 s is after stop_time = 10.0 s")
    assert "problems" not in text and "<scenario>" not in text


@pytest.mark.parametrize("time, inside", [(9.99, True), (10.0, True), (10.01, False)])
def test_the_last_possible_fault_time_is_the_stop_time(tmp_path, time, inside):
    path = case_copy(tmp_path, f"[fault]\ntime = {time}\nrudder_stuck_angle = 0.2\n")
    if inside:
        assert load_case(path).faults.first_time == time
    else:
        with pytest.raises(CaseError, match=r"\[fault\] time"):
            load_case(path)


def test_scenario_events_split_into_faults_and_the_rest():
    s = parse_scenario({"defaults": {"action": "override"}, "events": [
        {"time": 1.0, "model": "plant", "variable": "rudder_stuck", "value": True},
        {"time": 1.0, "model": "plant", "variable": "rudder_stuck_angle", "value": -0.1},
        {"time": 1.0, "model": "controller", "variable": "fault_rudder_stuck", "value": True},
        {"time": 1.0, "model": "controller", "variable": "fault_rudder_stuck_angle", "value": -0.1},
        {"time": 2.0, "model": "plant", "variable": "d_N", "value": 3.0},
        {"time": 3.0, "model": "plant", "variable": "T1_effectiveness", "value": 1.0}]}, None)
    faults, rest = faults_in_events(s.events, "plant")
    assert faults == [Fault(time=1.0, rudder_stuck_angle=-0.1)]
    assert [(e.variable, e.time) for e in rest] == [("d_N", 2.0), ("T1_effectiveness", 3.0)]   # 1.0: healthy


def test_a_stuck_rudder_event_without_an_angle_is_refused_naming_the_event(tmp_path):
    scenario = {"defaults": {"model": "plant", "action": "override"},
                "events": [{"time": 5.0, "variable": "rudder_stuck", "value": True}]}
    with pytest.raises(ScenarioError, match=r"more\.json: event 0: rudder_stuck = true at 5\.0 s without"):
        load_case(case_copy(tmp_path, "", scenario=scenario))


def test_a_sweep_axis_adds_a_second_fault_to_the_runs_timeline(tmp_path):
    from cosim.config.errors import SweepError
    from cosim.config.sweep_spec import load_spec, parse_fault_text
    from cosim.studies.sweep.plan import expand, make_case
    spec_file = tmp_path / "two.toml"
    spec_file.write_text('base_case = "case1"\n[fixed]\ncontroller = "ftmpc"\n'
                         '[grid]\nsecond_fault = ["T2_effectiveness=0.5@5", "rudder_stuck=-10+T1_effectiveness=0@3"]\n')
    spec = load_spec(spec_file)
    runs = expand(spec)
    assert len(runs) == 2
    first = make_case(spec.case, runs[0])
    assert [f.time for f in first.faults] == [1.5, 5.0] and first.faults.thruster(2) == (5.0, 0.5)
    assert ("plant", "T2_effectiveness", 5.0) in {(e.model, e.variable, e.time) for e in first.scenario.events}
    second = make_case(spec.case, runs[1]).faults.faults[1]
    assert second == Fault(time=3.0, rudder_stuck_angle=math.radians(-10), T1_effectiveness=0.0)
    for bad in ("T2_effectiveness=0.5", "T3_effectiveness=0.5@1", "rudder_stuck=45@1"):
        with pytest.raises(SweepError, match="second_fault"):
            parse_fault_text(bad)
