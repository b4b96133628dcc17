"""The one fault table (fmu_common.faults): every other shape of a fault is made from it, a new fault kind
is one row, and the timeline answers per component for repeated and overlapping faults (issue 28, item 1)."""
import math
from dataclasses import fields, replace

import pytest

from cosim.config.fault import Fault, FaultTimeline, fault_model, fault_of, faults_in_events
from cosim.config.scenario import parse_scenario
from cosim.config.sweep_spec import parse_fault_text
from fmu_common.faults import (FAULT_INPUTS, FAULT_KINDS, HEALTHY, ORACLE_PREFIX, FaultInput, FaultState,
                               declare_fault_inputs, fault_state_class)

KW = dict(instance_name="i", resources="", visible=False)


def _declared(slave, names):
    """{name: (type, value at start, unit, min, max, causality)} of the named variables of a pythonfmu slave."""
    out = {}
    for v in slave.vars.values():
        if v.name in names:
            meta = slave._meta[v.name]     # what SafeSlave.declare writes into modelDescription.xml
            out[v.name] = (type(v).__name__, getattr(slave, v.name), meta["unit"], meta["min"], meta["max"],
                           v.causality.name)
    return out


def test_the_plant_and_the_controllers_declare_each_fault_input_as_the_table_states_it():
    from fmu_controller.bftc_slave import BFTC
    from fmu_plant.auv_plant_slave import AUVPlant

    plant = _declared(AUVPlant(**KW), {r.name for r in FAULT_INPUTS})
    for controller in (BFTC(**KW),):
        oracle = _declared(controller, {r.oracle_name for r in FAULT_INPUTS})
        assert set(oracle) == {ORACLE_PREFIX + r.name for r in FAULT_INPUTS}
    assert list(plant) == [r.name for r in FAULT_INPUTS]        # in table order (the value references follow it)
    for r in FAULT_INPUTS:
        kind, start, unit, low, high, causality = plant[r.name]
        assert (kind, start, causality) == ("Boolean" if r.is_flag else "Real", r.healthy, "input")
        assert (unit, low, high) == ((r.unit, *r.bounds()) if not r.is_flag else (None, None, None))
        assert oracle[r.oracle_name][:2] == plant[r.name][:2]


def test_the_case_field_the_oracle_event_and_the_value_are_the_rows():
    assert [f for f in Fault.model_fields if f != "time"] == [r.name for r in FAULT_INPUTS if r.case_meaning]
    assert [f.name for f in fields(FaultState)] == [r.name for r in FAULT_INPUTS]
    assert FaultState() == HEALTHY and all(getattr(HEALTHY, r.name) == r.healthy for r in FAULT_INPUTS)
    f = Fault(time=2.0, rudder_stuck_angle=0.1, T2_effectiveness=0.0)
    assert f.state() == FaultState(True, 0.1, T2_effectiveness=0.0)
    assert [(e["model"], e["variable"]) for e in f.events()] == [
        ("plant", "rudder_stuck_angle"), ("plant", "rudder_stuck"), ("plant", "T2_effectiveness"),
        ("controller", "fault_rudder_stuck_angle"), ("controller", "fault_rudder_stuck"),
        ("controller", "fault_T2_effectiveness")]
    assert f.describe() == "rudder stuck at 5.72958 deg and T2 dead at 2 s"
    # the sweep's kinds and its text form make the same fault
    assert FAULT_KINDS == ("rudder_stuck", "rudder_stuck_at_current", "T1_effectiveness", "T2_effectiveness")
    assert parse_fault_text("rudder_stuck=-10+T2_effectiveness=0.5@3") == fault_of(
        3.0, {"rudder_stuck": -10.0, "T2_effectiveness": 0.5}) == Fault(
        time=3.0, rudder_stuck_angle=math.radians(-10.0), T2_effectiveness=0.5)


def test_a_new_fault_kind_is_one_row():
    """A main-thruster loss of effectiveness added as one row: the case field (with its range), the
    value, the plant's and the oracle's declarations, the events and the words all follow."""
    t3 = FaultInput("T3_effectiveness", 1.0, "1", "T3", "effectiveness of the main thruster T3",
                    "oracle: effectiveness of T3 (fault_info = oracle)", "[1] applied T3 = effectiveness * command",
                    low=0.0, high=1.0, sweep_axis="effectiveness", words=lambda e: f"T3 at {e:.6g} effectiveness")
    rows = FAULT_INPUTS + (t3,)
    Fault3 = fault_model(rows)
    f = Fault3(time=1.0, T3_effectiveness=0.25)
    assert f.components == ("T3_effectiveness",) and f.describe() == "T3 at 0.25 effectiveness at 1 s"
    assert f.state().T3_effectiveness == 0.25 and f.state().T1_effectiveness == 1.0
    assert ("controller", "fault_T3_effectiveness", 0.25) in {(e["model"], e["variable"], e["value"])
                                                              for e in f.events()}
    with pytest.raises(ValueError, match="less than or equal to 1"):
        Fault3(time=1.0, T3_effectiveness=1.5)
    assert fault_state_class(rows)().T3_effectiveness == 1.0

    class Slave:
        def __init__(self):
            self.declared = []

        def declare(self, name, causality, start, description, unit=None, **limits):
            self.declared.append((name, start, unit, limits))
    plant, controller = Slave(), Slave()
    declare_fault_inputs(plant, rows=rows)
    declare_fault_inputs(controller, oracle=True, rows=rows)
    assert plant.declared[-1] == ("T3_effectiveness", 1.0, "1", {"min": 0.0, "max": 1.0})
    assert controller.declared[-1][0] == "fault_T3_effectiveness"
    # the plant's rudder angle is bounded by its own parameters, the oracle's by Table 1's numbers
    assert plant.declared[1][3]["min_parameter"] == "delta_R_min" and "min_parameter" not in controller.declared[1][3]


# ---------------------------------------------------------------- repeated and overlapping faults per component
def test_a_thruster_hit_twice_reports_its_first_loss_and_its_last_effectiveness():
    """T2 at 0.5 at 2 s, then dead at 5 s: lost from 2 s, at 0 at the end (in any order of the faults)."""
    first, second = Fault(time=2.0, T2_effectiveness=0.5), Fault(time=5.0, T2_effectiveness=0.0)
    assert FaultTimeline([first, second]).thruster(2) == (2.0, 0.0)
    assert FaultTimeline([second, first]).thruster(2) == (2.0, 0.0)
    assert FaultTimeline([first, second]).thruster(1) is None
    # a hit that leaves it healthy is no loss: the loss starts with the later one
    assert FaultTimeline([Fault(time=1.0, T2_effectiveness=1.0), Fault(time=3.0, T2_effectiveness=0.5)]).thruster(2) \
        == (3.0, 0.5)
    # a worse loss first, a milder one later: the end value is the later one
    assert FaultTimeline([Fault(time=1.0, T1_effectiveness=0.0), Fault(time=4.0, T1_effectiveness=0.7)]).thruster(1) \
        == (1.0, 0.7)


def test_a_thruster_hit_twice_in_a_scenario_file_is_two_faults():
    events = parse_scenario({"defaults": {"model": "plant", "action": "override"}, "events": [
        {"time": 2.0, "variable": "T2_effectiveness", "value": 0.5},
        {"time": 5.0, "variable": "T2_effectiveness", "value": 0.0}]}).events
    faults, rest = faults_in_events(events)
    assert rest == [] and FaultTimeline(faults).thruster(2) == (2.0, 0.0)


def test_overlapping_rudder_faults():
    """Two rudder faults in one [fault] are refused; over time the first one is when the rudder stuck."""
    with pytest.raises(ValueError, match="exclude each other"):
        Fault(time=1.0, rudder_stuck_angle=0.1, rudder_stuck_at_current=True)
    timeline = FaultTimeline([Fault(time=3.0, rudder_stuck_at_current=True), Fault(time=1.0, rudder_stuck_angle=0.1),
                              Fault(time=0.5, T1_effectiveness=0.5)])
    assert timeline.rudder_time == 1.0 and timeline.first_time == 0.5 and timeline.thruster(1) == (0.5, 0.5)


def test_the_rudder_rules_at_one_instant():
    """A given stuck angle takes precedence over the latch; the latch keeps the angle of its rising edge."""
    at_current = FaultState(rudder_stuck_at_current=True)
    latched = at_current.latch(None, 0.2)
    assert latched == 0.2 and at_current.latch(latched, 0.4) == 0.2 and HEALTHY.latch(latched, 0.4) is None
    assert at_current.held_rudder(latched, 0.4) == (True, 0.2)
    assert at_current.held_rudder(None, 0.4) == (True, 0.4)           # before the latch has run: the angle now
    both = replace(at_current, rudder_stuck=True, rudder_stuck_angle=-0.1)
    assert both.held_rudder(latched, 0.4) == (True, -0.1)
    assert HEALTHY.held_rudder(None, 0.4) == (False, 0.0)


def test_a_fault_input_is_spelled_in_the_table_and_the_c_twin_only():
    """Issue 28's measure: the last fault input added is named in at most 5 non-test source files (now: the
    table; the C of the native plant and the native FTMPC, whose value references are generated under the same
    names; the native FTMPC's benchmark, which injects that fault)."""
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    sources = [p for pkg in ("auv_model", "fmu_common", "fmu_plant", "fmu_controller", "fmu_native", "cosim")
               for ext in ("*.py", "*.c", "*.h") for p in (root / pkg).rglob(ext)]
    spelled = sorted(str(p.relative_to(root)) for p in sources if "rudder_stuck_at_current" in p.read_text())
    assert len(spelled) <= 5 and "fmu_common/faults.py" in spelled
    assert set(spelled) <= {"fmu_common/faults.py", "fmu_native/plant_step.c", "fmu_native/ftmpc.c",
                            "cosim/hosting/ftmpc_bench.py"}, spelled
