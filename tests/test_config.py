"""The files a user writes: one fault description, every problem reported at once, one-line file errors."""
import math
import shutil

import pytest

from auv_model.parameters import TABLE1
from cosim.config.case import CASES_DIR, load_case
from cosim.config.errors import CaseError, ScenarioError
from cosim.config.fault import Fault
from cosim.master import main


# ---------------------------------------------------------------- the fault, stated once
def test_a_stuck_rudder_gives_the_plant_and_the_oracle_the_same_angle_under_one_name():
    events = Fault(time=1.5, rudder_stuck_angle=0.2).events()
    assert [(e["model"], e["variable"], e["value"]) for e in events] == [
        ("plant", "rudder_stuck_angle", 0.2), ("plant", "rudder_stuck", True),
        ("controller", "fault_rudder_stuck_angle", 0.2), ("controller", "fault_rudder_stuck", True)]
    assert {e["time"] for e in events} == {1.5} and {e["action"] for e in events} == {"override"}


def test_thruster_and_rudder_faults_combine_and_the_plant_only_events_leave_the_oracle_out():
    fault = Fault(time=2, T2_effectiveness=0.5, rudder_stuck_at_current=True)
    assert fault.components == ("rudder_stuck_at_current", "T2_effectiveness")
    assert [(e["model"], e["variable"]) for e in fault.events(controller=None)] == [
        ("plant", "rudder_stuck_at_current"), ("plant", "T2_effectiveness")]
    assert fault.time == 2.0 and isinstance(fault.time, float)


@pytest.mark.parametrize("angle, ok", [(TABLE1.delta_R_max, True), (TABLE1.delta_R_max + 1e-9, False),
                                       (TABLE1.delta_R_min, True), (TABLE1.delta_R_min - 1e-9, False)])
def test_the_stuck_angle_is_bounded_by_the_rudder_range_of_eq_6(angle, ok):
    if ok:
        assert Fault(time=0, rudder_stuck_angle=angle).rudder_stuck_angle == angle
    else:
        with pytest.raises(ValueError, match="rudder_stuck_angle"):
            Fault(time=0, rudder_stuck_angle=angle)


@pytest.mark.parametrize("fields, fragment", [
    ({"time": 1}, "names no fault"),
    ({"time": 1, "rudder_stuck_angle": 0.1, "rudder_stuck_at_current": True}, "exclude each other"),
    ({"time": -1, "T1_effectiveness": 0.5}, "time"),
    ({"time": 1, "T1_effectiveness": 1.5}, "T1_effectiveness"),
    ({"time": 1, "T1_effectiveness": math.nan}, "T1_effectiveness"),
    ({"time": 1, "alpha": 0.1}, "alpha"),
])
def test_a_fault_that_cannot_happen_is_refused(fields, fragment):
    with pytest.raises(ValueError, match=fragment):
        Fault(**fields)


# ---------------------------------------------------------------- case files
def _case_text(**replace):
    text = (CASES_DIR / "case1.toml").read_text()
    for a, b in replace.items():
        assert a in text
        text = text.replace(a, b)
    return text


def test_every_problem_of_a_case_file_is_reported_at_once_with_its_section_and_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(_case_text(**{"stop_time = 10.0": "stop_time = -1", "[fmus.guidance]\nfmu = \"Guidance\"":
                                  "[fmus.guidance]\nfmu = \"Guidanse\"\ncolour = 1",
                                  "time = 1.5": "time = 1.5\nalpha = 2"}))
    with pytest.raises(CaseError) as err:
        load_case(path)
    text = str(err.value)
    assert text.startswith("bad.toml: 3 problems:")
    assert "stop_time: Input should be greater than 0" in text
    assert "[fmus.guidance] colour: unknown key" in text
    assert "[fault] alpha: unknown key" in text


def test_a_case_copied_to_another_folder_still_runs_its_fault(tmp_path):
    copy = tmp_path / "elsewhere" / "mine.toml"
    copy.parent.mkdir()
    shutil.copy(CASES_DIR / "case2.toml", copy)
    case = load_case(copy)
    assert case.faults == load_case("case2").faults
    assert case.scenario.events == load_case("case2").scenario.events


def _latin1(folder):
    path = folder / "latin1.toml"
    path.write_bytes('description = "café"\n'.encode("latin-1"))
    return path


@pytest.mark.parametrize("make, fragment", [(lambda d: d, "is not a file"), (_latin1, "latin1.toml: not UTF-8 text")])
def test_unreadable_case_files_get_one_line_and_exit_2(tmp_path, capsys, make, fragment):
    path = make(tmp_path)
    with pytest.raises(CaseError, match=fragment):
        load_case(path)
    assert main([str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1 and "Traceback" not in err


def test_a_stop_time_past_the_scenario_file_end_is_refused(tmp_path):
    (tmp_path / "more.json").write_text('{"events": [], "end": 5.0}')
    path = tmp_path / "c.toml"
    path.write_text(_case_text(**{"coupling = \"jacobi\"": "coupling = \"jacobi\"\nscenario = \"more.json\""}))
    with pytest.raises(ScenarioError, match=r"stop_time 10.0 s is past the end of its scenario more.json \(5.0 s\)"):
        load_case(path)
    (tmp_path / "more.json").write_text('{"events": [], "end": 10.0}')
    assert load_case(path).scenario.end == 10.0


# ---------------------------------------------------------------- settings declared once
@pytest.mark.parametrize("fmu, classes", [("AUVPlant", ("fmu_plant.settings.PlantSettings",)),
                                          ("FTMPC", ("fmu_controller.settings.ControllerSettings",
                                                     "fmu_controller.settings.MPCSettings")),
                                          ("BFTC", ("fmu_controller.settings.ControllerSettings",
                                                    "fmu_controller.bftc.BFTCGains")),
                                          ("Guidance", ("fmu_controller.guidance.GuidanceSettings",))])
def test_fmu_parameters_are_generated_from_the_settings_fields(fmu, classes):
    """Every FMU setting field is a parameter with the field's unit, range and doc, so the master can
    refuse a value (horizon = 0, Tm = 225) from the model description before a run."""
    import importlib

    from cosim.fmus.builder import ensure_built
    from cosim.hosting.variables import describe
    from fmu_common.settings import setting_rows

    variables = describe(ensure_built([fmu])[fmu])
    rows = []
    for dotted in classes:
        module, name = dotted.rsplit(".", 1)
        rows += setting_rows(getattr(importlib.import_module(module), name))
    assert rows
    for row in rows:
        var = variables[row["name"]]
        assert var.causality == "parameter" and row["doc"] in var.description
        assert (var.unit or None) == (row["unit"] if row["unit"] not in (None, "1") else var.unit or None)
        for bound in ("min", "max"):
            declared = getattr(var, bound)
            assert (None if declared is None else float(declared)) == row[bound], (row["name"], bound)


def test_the_master_refuses_an_out_of_range_setting_before_running(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text(_case_text(**{"horizon = 10 ": "horizon = 0 "}))
    assert main([str(path), "--controllers", "ftmpc", "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "horizon = 0 is outside its declared range [1, 1000]" in err and not (tmp_path / "o").exists()


def test_the_detectors_tuning_is_one_group_of_the_controller_settings():
    """DetectorSettings is the detect_* settings of ControllerSettings, no more, no less, at their defaults; the
    supervisor and the controller FMUs take the group, not loose values (issue 28)."""
    from dataclasses import fields as dc_fields

    from fmu_controller.settings import DETECT_PREFIX, ControllerSettings, DetectorSettings
    from fmu_controller.supervisor import Supervisor

    group = [DETECT_PREFIX + f.name for f in dc_fields(DetectorSettings)]
    assert group == [f.name for f in dc_fields(ControllerSettings) if f.name.startswith(DETECT_PREFIX)]
    tuned = ControllerSettings(detect_false_alarm_rate=0.5, detect_persistence=7)
    assert DetectorSettings.of(tuned).false_alarm_rate == 0.5 and DetectorSettings.of(tuned).persistence == 7
    assert Supervisor(law=None).detection == DetectorSettings.of(ControllerSettings())
