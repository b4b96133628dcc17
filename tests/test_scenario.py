"""Scenario files (OSP libcosim format): form, timing rule, and refusal of schedules that do not fit the system."""
import json

import pytest

from cosim.config.errors import ScenarioError
from cosim.config.scenario import (
    Event,
    apply_step,
    load_scenario,
    parse_scenario,
    validate_scenario,
)
from cosim.engine.loop import Modifiers
from cosim.hosting.instance import FmuInstance


@pytest.fixture(scope="module")
def variables(test_fmus):
    """{instance: variables} of a source + gain system, read from the loaded FMU instances."""
    with FmuInstance(test_fmus["Source"], "source") as s, FmuInstance(test_fmus["Gain"], "gain") as g:
        return {"source": s.variables, "gain": g.variables}


def write(tmp_path, data, name="s.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_defaults_fill_in_model_variable_and_action(tmp_path):
    path = write(tmp_path, {"description": "d", "defaults": {"model": "gain", "variable": "u", "action": "override"},
                            "events": [{"time": 1, "value": 3.0}, {"time": 2, "action": "reset"},
                                       {"time": 3, "model": "gain", "variable": "m", "action": "bias", "value": 2}],
                            "end": 5})
    sc = load_scenario(path)
    assert sc.events == (Event(0, 1.0, "gain", "u", "override", 3.0), Event(1, 2.0, "gain", "u", "reset", None),
                         Event(2, 3.0, "gain", "m", "bias", 2))
    assert sc.end == 5.0 and sc.description == "d"


@pytest.mark.parametrize("data, fragment", [
    ({"events": [], "stop": 1}, "stop: unknown key"),
    ({"events": [{"time": 1, "model": "gain", "variable": "u", "value": 1}]},
     "events[0]: 'action' given neither in the event nor in 'defaults'"),
    ({"events": [{"time": 1, "model": "gain", "variable": "u", "action": "scale", "value": 1}]},
     "events[0]: action: Input should be 'override', 'bias' or 'reset' (got 'scale')"),
    ({"events": [{"time": 1, "model": "gain", "variable": "u", "action": "override"}]},
     "events[0]: action 'override' needs a 'value'"),
    ({"events": [{"time": 1, "model": "gain", "variable": "u", "action": "reset", "value": 0}]},
     "events[0]: a 'reset' takes no 'value'"),
    ({"events": [{"time": -1, "model": "gain", "variable": "u", "action": "reset"}]},
     "events[0]: time: Input should be greater than or equal to 0 (got -1)"),
    ({"defaults": {"action": "override"}, "events": [{"time": 1, "model": "gain", "variable": "u", "value": 1},
                                                     {"time": 6, "model": "gain", "variable": "u", "value": 1}],
      "end": 5}, "events[1]: time 6.0 s is after the scenario's end 5.0 s"),
    ({"events": [{"time": 1, "model": "gain", "variable": "u", "action": "reset", "when": 2}]},
     "events[0]: when: unknown key"),
])
def test_malformed_scenarios_are_refused_with_what_is_wrong(tmp_path, data, fragment):
    path = write(tmp_path, data, "bad.json")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value).startswith("bad.json: ")
    assert fragment in str(err.value)


def test_invalid_json_names_the_file(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text("{ events: [")
    with pytest.raises(ScenarioError, match="broken.json: not valid JSON"):
        load_scenario(path)


def _one(variable, value, action="override", model="gain", time=0.5):
    return parse_scenario({"events": [{"time": time, "model": model, "variable": variable, "action": action,
                                       "value": value} if action != "reset" else
                                      {"time": time, "model": model, "variable": variable, "action": action}]})


@pytest.mark.parametrize("scenario, fragment", [
    (_one("u", 1.0, model="gian"), "unknown model 'gian'; the system's models are: source, gain"),
    (_one("v", 1.0), "gain has no variable 'v'; its inputs and parameters are: fail_at, flag, k, m, offset, tag, u"),
    (_one("u", 600.0), "u = 600.0 is outside its declared range [-500, 500]"),
    (_one("u", -501), "is outside its declared range [-500, 500]"),
    (_one("u", "fast"), "u is Real; 'fast' is not a finite number"),
    (_one("u", True), "u is Real; True is not a finite number"),
    (_one("flag", 1), "flag is Boolean; 1 is not true or false"),
    (_one("m", 1.5), "m is Integer; 1.5 is not an integer"),
    (_one("y", 1.0), "gain.y is an output; a scenario may set only inputs and parameters"),
    (_one("count", 1.0, model="source"), "source.count is an output"),
    (_one("flag", True, action="bias"), "'bias' applies to Real and Integer variables; gain.flag is Boolean"),
    (_one("k", 3.0), "gain.k is a fixed parameter; it can be changed only at t = 0"),
    (_one("u", 1.0, time=2.5), "the event is after the run's stop time 2.0 s"),
])
def test_schedules_that_do_not_fit_the_system_are_refused(variables, scenario, fragment):
    with pytest.raises(ScenarioError) as err:
        validate_scenario(scenario, variables, stop_time=2.0, step=0.1)
    assert "event 0" in str(err.value)
    assert fragment in str(err.value)


def test_valid_values_are_converted_to_the_variables_types(variables):
    sc = parse_scenario({"events": [{"time": 0, "model": "gain", "variable": "u", "action": "override", "value": 3},
                                    {"time": 0, "model": "gain", "variable": "flag", "action": "override",
                                     "value": "true"},
                                    {"time": 0, "model": "gain", "variable": "k", "action": "override", "value": 4},
                                    {"time": 1, "model": "gain", "variable": "offset", "action": "bias", "value": 1}]})
    checked = validate_scenario(sc, variables, stop_time=2.0, step=0.1)
    assert [e.value for e in checked.events] == [3.0, True, 4.0, 1]
    assert isinstance(checked.events[0].value, float)


@pytest.mark.parametrize("time, h, n", [
    (0.0, 0.01, 0), (1.5, 0.01, 150), (0.07, 0.01, 7), (0.03, 0.01, 3), (0.03 - 5e-10, 0.01, 3),
    (0.03 + 1e-6, 0.01, 4), (9.5, 0.01, 950), (20.0, 0.01, 2000), (0.25, 0.1, 3), (1e-10, 0.01, 0),
])
def test_an_event_applies_at_the_first_point_not_before_it(time, h, n):
    assert apply_step(time, h) == n
    assert n * h >= time - 1e-9 and (n == 0 or (n - 1) * h < time - 1e-9)


def test_modifiers_override_bias_and_reset():
    mods = Modifiers()
    assert mods.value("g", "u", 2.0) == 2.0
    mods.apply(Event(0, 0, "g", "u", "override", 7.0))
    assert mods.value("g", "u", 2.0) == 7.0
    mods.apply(Event(1, 0, "g", "u", "bias", 0.5))   # a later modifier replaces the earlier one
    assert mods.value("g", "u", 2.0) == 2.5
    mods.apply(Event(2, 0, "g", "u", "reset"))
    assert mods.value("g", "u", 2.0) == 2.0
