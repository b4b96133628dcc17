"""The one controller registry (cosim.config.controllers): every table that lists controllers reads it, the
shipped cases agree with it, and a new law is one row (issue 28, item 2)."""
import pytest

from cosim.config import controllers as registry
from cosim.config.case import load_case
from cosim.config.controllers import BASELINES, CONTROLLERS, NOT_APPLICABLE, OURS, REGISTRY, Controller
from cosim.fmus.builder import FMUS


def test_every_controller_runs_in_a_known_fmu_and_the_derived_tables_follow_the_rows():
    assert all(c.fmu in FMUS for c in REGISTRY.values())
    assert OURS in REGISTRY and OURS not in BASELINES and set(BASELINES) < set(REGISTRY)
    assert {name: (c.fmu, c.label, c.parameters) for name, c in CONTROLLERS.items()} == {
        name: (c.fmu, c.label, c.parameters) for name, c in REGISTRY.items()}
    assert NOT_APPLICABLE == {"BFTC": ("cost_mean", "controllable", "not_controllable_samples")}


@pytest.mark.parametrize("case", ["case1", "case2", "case3", "case2_los"])
def test_the_shipped_cases_compare_the_registry_s_controllers_as_it_states_them(case):
    """A case may add parameters (the paper's cases switch the offset-free estimate off), not change them."""
    for name, c in load_case(case).controllers.items():
        entry = REGISTRY[name]
        assert (c.fmu, c.label) == (entry.fmu, entry.label)
        assert {k: c.parameters[k] for k in entry.parameters} == entry.parameters


def test_the_figures_the_sweep_analysis_the_bench_and_the_crosscheck_read_the_registry():
    from cosim.interop import crosscheck
    from cosim.studies.speed import breakdown as bench
    from cosim.studies.figures import style as figure_style
    from cosim.studies.sweep import analysis

    styles = figure_style.controller_styles(list(REGISTRY))
    assert all(styles[n]["linestyle"] == c.linestyle for n, c in REGISTRY.items())
    assert figure_style.draw_order(list(REGISTRY))[-1] == OURS           # on top
    assert analysis.BASELINES == BASELINES and bench.CO_SIM_CONTROLLERS == tuple(REGISTRY)
    assert {(s.controller, s.case) for m, s in crosscheck.SOURCES.items() if s.instance == "controller"} == {
        (c.name, c.reference_case) for c in REGISTRY.values() if c.reference_case}


def test_a_new_law_is_one_row(monkeypatch):
    """A registered law is a value of the sweep's controller axis without another edit."""
    from cosim.config.sweep_spec import check_value

    new = Controller("mpc_slow", "FTMPC", "MPC (slow)", {"fault_tolerant": False, "horizon": 5}, ":", baseline=True)
    monkeypatch.setitem(REGISTRY, new.name, new)
    monkeypatch.setitem(CONTROLLERS, new.name, new.config())
    assert check_value("controller", "mpc_slow") == "mpc_slow"
    assert registry.controller("mpc_slow").config() == new.config()
    with pytest.raises(ValueError, match="is not one of"):
        registry.controller("nope")


def test_a_controller_is_named_in_the_registry_only():
    """Issue 28's measure: "mpc_all" in at most 2 non-test Python files (now: the registry alone)."""
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    spelled = sorted(str(p.relative_to(root)) for pkg in ("auv_model", "fmu_common", "fmu_plant", "fmu_controller",
                                                          "cosim") for p in (root / pkg).rglob("*.py")
                     if '"mpc_all"' in p.read_text() or "'mpc_all'" in p.read_text())
    assert spelled == ["cosim/config/controllers.py"]
