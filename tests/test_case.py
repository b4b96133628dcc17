"""Case files: the paper's three cases load and fit the plant FMU; malformed cases are refused (exit 2)."""
import math

import pytest

from auv_model.disturbance import EQ38, EQ40
from cosim.config.case import load_case
from cosim.config.errors import CaseError, ScenarioError
from cosim.engine.system import build_system, validate_system
from cosim.hosting.variables import describe
from cosim.master import main

PAPER = {  # section, stop time, Tm, N, psi0, stuck angle [deg], fault time, controllers
    "case1": ("4.1", 10.0, 50.0, 10, 0.0, 15.0, 1.5, ["mpc", "ftmpc", "mpc_all"]),
    "case2": ("4.2", 40.0, 70.0, 20, 0.0, -10.0, 9.5, ["mpc", "ftmpc", "mpc_all"]),
    "case3": ("4.3", 60.0, 90.0, 30, -math.pi / 2, 10.0, 20.0, ["mpc", "ftmpc", "mpc_all", "bftc"]),
}


@pytest.mark.parametrize("name", sorted(PAPER))
def test_paper_cases_carry_the_papers_settings(name):
    section, stop, Tm, N, psi0, alpha_deg, t_fault, controllers = PAPER[name]
    case = load_case(name)
    assert (case.paper_section, case.stop_time, case.step) == (section, stop, 0.01)
    assert list(case.controllers) == controllers
    shared = case.fmus["controller"]["parameters"]
    assert (shared["Tm"], shared["horizon"], shared["sample_time"]) == (Tm, N, 0.01)
    assert case.fmus["plant"]["parameters"]["psi0"] == psi0
    # the paper's conventional MPC: no fault response, rudder only; ours over all actuators kept apart
    # and every MPC the paper's law (disturbance_estimation = false; ours, offset-free, is the FMU's default)
    assert case.controllers["mpc"].parameters == {"fault_tolerant": False, "actuators": "rudder",
                                                  "disturbance_estimation": False}
    assert case.controllers["mpc_all"].parameters == {"fault_tolerant": False, "actuators": "all",
                                                      "disturbance_estimation": False}
    assert case.controllers["ftmpc"].parameters["disturbance_estimation"] is False
    assert case.controllers["ftmpc"].parameters["actuators"] == "rudder_first"
    assert case.controllers["ftmpc"].parameters["disturbance_estimation"] is False
    assert case.controllers["ftmpc"].fmu == "FTMPC" and case.controllers["ftmpc"].parameters["fault_tolerant"]
    plant = case.fmus["plant"]["parameters"]
    for ch in "XYN":  # the controllers' disturbance bounds are the case's amplitudes
        assert shared[f"d_bar_{ch}"] == plant[f"dist_{ch}_amp"]
    events = {(e.model, e.variable): e for e in case.scenario.events}
    assert {e.time for e in case.scenario.events} == {t_fault}
    assert events["plant", "rudder_stuck"].value is True
    assert events["plant", "rudder_stuck_angle"].value == pytest.approx(math.radians(alpha_deg), abs=1e-15)
    assert events["controller", "fault_rudder_stuck_angle"].value == events["plant", "rudder_stuck_angle"].value
    assert events["controller", "fault_rudder_stuck"].value is True
    assert case.scenario.end == stop


def test_disturbances_are_eqs_38_and_40():
    """The shipped case files state the plant's disturbance as eq. (38) (case 1) and eq. (40) (cases 2, 3)."""
    for name, eq in (("case1", EQ38), ("case2", EQ40), ("case2_los", EQ40), ("case3", EQ40)):
        p = load_case(name).fmus["plant"]["parameters"]
        for key, value in eq.parameters().items():
            assert p.get(key, 0.0) == pytest.approx(value, abs=1e-15), (name, key)


@pytest.mark.parametrize("name", sorted(PAPER))
def test_paper_cases_fit_the_real_plant_fmu(name, plant_fmu):
    case = load_case(name)
    plant_vars = describe(plant_fmu)
    for controller in case.controllers:
        system = validate_system(build_system(case, controller, validate=False), {"plant": plant_vars}, partial=True)
        assert system.fmu("plant").parameters == case.fmus["plant"]["parameters"]
        assert len(system.scenario.events) == 4


@pytest.mark.parametrize("name", sorted(PAPER))
def test_paper_cases_fit_all_their_fmus(name):
    from cosim.fmus.builder import ensure_built
    case = load_case(name)
    try:
        ensure_built(case.fmu_names())
    except Exception as exc:  # noqa: BLE001 - the controller FMUs are written elsewhere
        pytest.skip(f"the controller/guidance FMUs cannot be built yet ({type(exc).__name__}: {exc})")
    for controller in case.controllers:
        system = build_system(case, controller, {"fault_info": "oracle"}, validate=False)
        validate_system(system, {f.name: describe(f.fmu) for f in system.fmus})


# ---------------------------------------------------------------- malformed cases
GOOD = """
description = "tiny"
stop_time = 0.1
step = 0.01
connections = ["source.count -> controller.u"]
[fmus.source]
fmu = "{source}"
[fmus.controller]
parameters = {{ k = 2.0 }}
[controllers.g]
fmu = "{gain}"
"""


def write(tmp_path, test_fmus, text):
    path = tmp_path / "c.toml"
    path.write_text(text.format(source=test_fmus["Source"], gain=test_fmus["Gain"]))
    return path


def test_the_good_case_loads(tmp_path, test_fmus):
    case = load_case(write(tmp_path, test_fmus, GOOD))
    assert list(case.fmus) == ["source", "controller"] and case.coupling == "jacobi"


@pytest.mark.parametrize("edit, fragment", [
    (lambda t: 'colour = "red"\n' + t, "c.toml: colour: unknown key"),
    (lambda t: t.replace('description = "tiny"\n', ""), "c.toml: description: missing (required)"),
    (lambda t: t.replace("stop_time = 0.1", "stop_time = 0.105"), "stop_time 0.105 s is not a whole number of steps"),
    (lambda t: t.replace("step = 0.01", "step = -1"), "step: Input should be greater than 0 (got -1)"),
    (lambda t: t.replace('"source.count -> controller.u"', '"source.count => controller.u"'),
     "connections[0]: 'source.count => controller.u' is not of the form \"from.output -> to.input\""),
    (lambda t: t.replace('"source.count -> controller.u"', '"sauce.count -> controller.u"'),
     "unknown instance 'sauce'; instances: source, controller"),
    (lambda t: t.replace('fmu = "{gain}"', 'fmu = "FTMCP"'),
     "[controllers.g] fmu: unknown FMU 'FTMCP'; use one of AUVPlant, FTMPC, BFTC, Guidance, AUVPlantNative, GuidanceNative, FTMPCNative or a path"),
    (lambda t: t.replace('fmu = "{source}"', 'fmu = "missing.fmu"'), "missing.fmu does not exist"),
    (lambda t: t.replace("[fmus.controller]", "[fmus.controller]\ngain = 1"), "[fmus.controller] gain: unknown key"),
    (lambda t: t.replace("[controllers.g]", "[controllers.g]\nkind = 'x'"), "[controllers.g] kind: unknown key"),
    (lambda t: 'coupling = "euler"\n' + t, "coupling: Input should be 'jacobi' or 'gauss-seidel' (got 'euler')"),
    (lambda t: t + "[figures]\nfig = '1'\n", "[figures] fig: unknown key"),
    (lambda t: t.replace("[fmus.controller]", '[fmus.ctrl]\nfmu = "{gain}"'), "[fmus] has no instance 'controller'"),
])
def test_malformed_case_is_refused_on_load(tmp_path, test_fmus, edit, fragment, capsys):
    path = write(tmp_path, test_fmus, edit(GOOD))
    with pytest.raises(CaseError) as err:
        load_case(path)
    assert fragment in str(err.value)
    assert main([str(path), "--out", str(tmp_path / "o")]) == 2
    assert fragment in capsys.readouterr().err


@pytest.mark.parametrize("edit, fragment", [
    (lambda t: t.replace("k = 2.0", "gain = 2.0"),
     "[fmus.controller.parameters] gain (Gain.fmu): no such parameter; its parameters are: fail_at, k, offset, tag"),
    (lambda t: t.replace("k = 2.0", 'k = "two"'), "k is Real; 'two' is not a finite number"),
    (lambda t: t.replace("k = 2.0", "u = 2.0"), "[fmus.controller.parameters] u (Gain.fmu): is an input, not a parameter"),
    (lambda t: t.replace('"source.count -> controller.u"', '"source.count -> controller.y"'),
     "controller.y is an output, not an input"),
    (lambda t: t.replace('"source.count -> controller.u"', '"source.cnt -> controller.u"'),
     "source has no variable 'cnt'; its outputs are: count, n, odd"),
    (lambda t: t.replace('"source.count -> controller.u"', '"source.n -> controller.u"'),
     "types differ (Integer -> Real)"),
    (lambda t: t.replace('"source.count -> controller.u"', '"source.count -> controller.u", "source.count -> controller.u"'),
     "controller.u is already connected by 'source.count -> controller.u'"),
])
def test_case_that_does_not_fit_its_fmus_is_refused_before_running(tmp_path, test_fmus, edit, fragment, capsys):
    path = write(tmp_path, test_fmus, edit(GOOD))
    case = load_case(path)
    system = build_system(case, "g", validate=False)
    with pytest.raises(CaseError) as err:
        validate_system(system, {f.name: describe(f.fmu) for f in system.fmus})
    assert fragment in str(err.value)
    assert main([str(path), "--out", str(tmp_path / "o")]) == 2
    assert fragment in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_scenario_naming_an_unknown_instance_is_refused_on_load(tmp_path, test_fmus):
    (tmp_path / "s.json").write_text('{"events": [{"time": 0.05, "model": "plant", "variable": "u", '
                                     '"action": "override", "value": 1}]}')
    path = write(tmp_path, test_fmus, GOOD.replace('description = "tiny"', 'description = "tiny"\nscenario = "s.json"'))
    with pytest.raises(ScenarioError, match="s.json: event 0: unknown model 'plant'; the case's instances are: "
                                            "source, controller"):
        load_case(path)
