"""Cases as data: a TOML file naming a system of FMUs, its fault scenario and the controllers to compare.

Format (see ``cosim/cases/case1.toml``; a new case starts as a copy of one)::

    description = "..."            # required
    paper_section = "4.1"          # optional
    stop_time = 10.0               # [s], a whole number of steps
    step = 0.01                    # communication step h [s]
    scenario = "../scenarios/case1.json"   # optional; relative to this file
    coupling = "jacobi"            # optional: "jacobi" (default) | "gauss-seidel"
    connections = ["plant.x -> controller.x", ...]   # "from.output -> to.input"

    [fmus.plant]                   # one table per instance, in stepping order (Gauss-Seidel)
    fmu = "AUVPlant"               # a name known to cosim.build, or a path to an .fmu (relative to this file)
    parameters = { x0 = 0.0 }      # parameters only (FMI causality "parameter")

    [fmus.controller]              # the instance the compared controllers fill in; no ``fmu`` needed
    parameters = { Tm = 50.0 }     # shared by every controller

    [controllers.ftmpc]            # one table per compared controller (its name names its CSV)
    fmu = "FTMPC"
    label = "FTMPC"                # optional, for tables and plots
    parameters = { fault_tolerant = true }   # added to (and overriding) fmus.controller.parameters

    [figures]                      # optional: the paper's figure numbers, for plot titles
    trajectory = "4a"

:func:`load_case` checks the form; :func:`validate_system` checks names, types and ranges
against the FMUs' model descriptions (done before any run).
"""
from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Optional

from cosim.scenario import Scenario, ScenarioError, article, coerce_value, load_scenario, validate_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["CaseError", "Connection", "FmuConfig", "ControllerConfig", "System", "Case", "load_case",
           "case_path", "validate_system", "parse_connection", "CASES_DIR", "COUPLINGS", "CONTROLLER_INSTANCE"]

CASES_DIR = Path(__file__).resolve().parent / "cases"
COUPLINGS = ("jacobi", "gauss-seidel")
CONTROLLER_INSTANCE = "controller"
_TOP_KEYS = {"description", "paper_section", "stop_time", "step", "scenario", "coupling", "connections",
             "fmus", "controllers", "figures"}
_REQUIRED = ("description", "stop_time", "step", "connections", "fmus", "controllers")
_FMU_KEYS = {"fmu", "parameters"}
_CONTROLLER_KEYS = {"fmu", "label", "parameters"}
FIGURE_KEYS = ("trajectory", "heading", "errors", "efforts", "solve_time")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_CONNECTION = re.compile(r"^\s*([A-Za-z_]\w*)\.(\S+)\s*->\s*([A-Za-z_]\w*)\.(\S+)\s*$")


class CaseError(ValueError):
    """A case file is malformed or does not fit its FMUs."""


@dataclass(frozen=True)
class Connection:
    """``src.src_var -> dst.dst_var``: each step, the output's value is set on the input."""

    src: str
    src_var: str
    dst: str
    dst_var: str

    def __str__(self) -> str:
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


@dataclass(frozen=True)
class FmuConfig:
    """One FMU instance of a system: its name, the FMU file and its parameter values."""

    name: str
    fmu: Path
    parameters: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ControllerConfig:
    """One compared controller: the FMU and parameters put into the ``controller`` instance."""

    name: str
    fmu: str
    label: str
    parameters: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class System:
    """What the master runs: FMU instances (in stepping order), connections, scenario and time grid."""

    name: str
    fmus: tuple[FmuConfig, ...]
    connections: tuple[Connection, ...]
    stop_time: float
    step: float
    scenario: Optional[Scenario] = None

    @property
    def n_steps(self) -> int:
        return int(round(self.stop_time / self.step))

    def fmu(self, name: str) -> FmuConfig:
        return next(f for f in self.fmus if f.name == name)


@dataclass(frozen=True)
class Case:
    """A parsed case file."""

    path: Path
    description: str
    paper_section: str
    stop_time: float
    step: float
    scenario: Optional[Scenario]
    coupling: str
    connections: tuple[Connection, ...]
    fmus: dict[str, dict[str, Any]]          # instance -> {"fmu": str | None, "parameters": {...}}
    controllers: dict[str, ControllerConfig]
    figures: dict[str, str]

    @property
    def name(self) -> str:
        return self.path.stem

    def fmu_names(self, controllers=None) -> list[str]:
        """The FMU specs (build names or paths) the chosen controllers' systems use."""
        names = [spec["fmu"] for spec in self.fmus.values() if spec["fmu"] is not None]
        names += [self.controllers[c].fmu for c in (controllers or self.controllers)]
        return list(dict.fromkeys(names))

    def system(self, controller: str, overrides: Optional[Mapping[str, Any]] = None) -> System:
        """The system with ``controller`` in the controller instance (``overrides``: its extra parameters)."""
        ctrl = self.controllers[controller]
        fmus = []
        for name, spec in self.fmus.items():
            params = dict(spec["parameters"])
            fmu = spec["fmu"]
            if name == CONTROLLER_INSTANCE:
                params.update(ctrl.parameters)
                params.update(overrides or {})
                fmu = ctrl.fmu
            fmus.append(FmuConfig(name, resolve_fmu(fmu, self.path), params))
        return System(controller, tuple(fmus), self.connections, self.stop_time, self.step, self.scenario)


# ------------------------------------------------------------------ loading
def case_path(case: str) -> Path:
    """``case1`` -> ``cosim/cases/case1.toml``; anything else is taken as a path."""
    if _NAME.match(case) and not case.endswith(".toml"):
        path = CASES_DIR / f"{case}.toml"
        if not path.exists():
            known = sorted(p.stem for p in CASES_DIR.glob("*.toml"))
            raise CaseError(f"no case named {case!r}; known cases: {', '.join(known)} (or give a path to a .toml)")
        return path
    path = Path(case)
    if not path.exists():
        raise CaseError(f"case file {path} does not exist")
    return path


def resolve_fmu(spec: str, case_file: Path) -> Path:
    """A build name (``AUVPlant``) -> ``build/AUVPlant.fmu``; a path is taken relative to the case file."""
    from cosim.build import FMUS

    if spec in FMUS:
        return FMUS[spec].path
    path = Path(spec)
    return path if path.is_absolute() else (case_file.parent / path).resolve()


def _check_fmu_spec(spec: Any, case_file: Path, where: str) -> str:
    from cosim.build import FMUS

    if not isinstance(spec, str) or not spec:
        raise CaseError(f"{where}: 'fmu' must be a string")
    if spec in FMUS:
        return spec
    if spec.endswith(".fmu"):
        if not resolve_fmu(spec, case_file).exists():
            raise CaseError(f"{where}: FMU file {resolve_fmu(spec, case_file)} does not exist")
        return spec
    raise CaseError(f"{where}: unknown FMU {spec!r}; use one of {', '.join(FMUS)} or a path to an .fmu file")


def _table(value: Any, where: str) -> dict:
    if not isinstance(value, dict):
        raise CaseError(f"{where} must be a table")
    return value


def _parameters(value: Any, where: str) -> dict[str, Any]:
    params = _table(value, where)
    for key, v in params.items():
        if isinstance(v, (dict, list)) or hasattr(v, "isoformat"):
            raise CaseError(f"{where}.{key}: a parameter value must be a number, boolean or string, not {v!r}")
    return dict(params)


def parse_connection(text: Any, where: str) -> Connection:
    """Parse ``"from.var -> to.var"``."""
    if not isinstance(text, str):
        raise CaseError(f"{where}: {text!r} is not a string \"from.output -> to.input\"")
    m = _CONNECTION.match(text)
    if not m:
        raise CaseError(f"{where}: {text!r} is not of the form \"from.output -> to.input\"")
    return Connection(*m.groups())


def load_case(case: str | Path) -> Case:
    """Read a case (a name in ``cosim/cases`` or a path) and its scenario; check their form."""
    path = case_path(str(case))
    where = path.name
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{where}: not valid TOML: {exc}") from None
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise CaseError(f"{where}: unknown key(s) {unknown}; allowed: {', '.join(sorted(_TOP_KEYS))}")
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise CaseError(f"{where}: missing required key(s) {missing}")
    if not isinstance(data["description"], str):
        raise CaseError(f"{where}: 'description' must be a string")
    section = str(data.get("paper_section", ""))
    times = {}
    for key in ("stop_time", "step"):
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise CaseError(f"{where}: '{key}' = {v!r} must be a number > 0 (seconds)")
        times[key] = float(v)
    n = round(times["stop_time"] / times["step"])
    if abs(n * times["step"] - times["stop_time"]) > 1e-9 * max(1.0, times["stop_time"]):
        raise CaseError(f"{where}: stop_time {times['stop_time']} s is not a whole number of steps of {times['step']} s")
    coupling = data.get("coupling", "jacobi")
    if coupling not in COUPLINGS:
        raise CaseError(f"{where}: coupling {coupling!r} is not one of {', '.join(COUPLINGS)}")

    fmus: dict[str, dict[str, Any]] = {}
    for name, spec in _table(data["fmus"], f"{where}: [fmus]").items():
        at = f"{where}: [fmus.{name}]"
        if not _NAME.match(name):
            raise CaseError(f"{at}: an instance name must be an identifier (letters, digits, _)")
        spec = _table(spec, at)
        unknown = sorted(set(spec) - _FMU_KEYS)
        if unknown:
            raise CaseError(f"{at}: unknown key(s) {unknown}; allowed: {', '.join(sorted(_FMU_KEYS))}")
        if "fmu" not in spec and name != CONTROLLER_INSTANCE:
            raise CaseError(f"{at}: 'fmu' is missing")
        fmu = _check_fmu_spec(spec["fmu"], path, at) if "fmu" in spec else None
        fmus[name] = {"fmu": fmu, "parameters": _parameters(spec.get("parameters", {}), f"{at}.parameters")}
    if not fmus:
        raise CaseError(f"{where}: [fmus] names no FMU")

    controllers: dict[str, ControllerConfig] = {}
    for name, spec in _table(data["controllers"], f"{where}: [controllers]").items():
        at = f"{where}: [controllers.{name}]"
        if not _NAME.match(name):
            raise CaseError(f"{at}: a controller name must be an identifier (letters, digits, _)")
        spec = _table(spec, at)
        unknown = sorted(set(spec) - _CONTROLLER_KEYS)
        if unknown:
            raise CaseError(f"{at}: unknown key(s) {unknown}; allowed: {', '.join(sorted(_CONTROLLER_KEYS))}")
        if "fmu" not in spec:
            raise CaseError(f"{at}: 'fmu' is missing")
        label = spec.get("label", name)
        if not isinstance(label, str):
            raise CaseError(f"{at}: 'label' must be a string")
        controllers[name] = ControllerConfig(name, _check_fmu_spec(spec["fmu"], path, at), label,
                                             _parameters(spec.get("parameters", {}), f"{at}.parameters"))
    if not controllers:
        raise CaseError(f"{where}: [controllers] names no controller")
    if CONTROLLER_INSTANCE not in fmus:
        raise CaseError(f"{where}: [fmus] has no instance '{CONTROLLER_INSTANCE}' for the compared controllers")

    if not isinstance(data["connections"], list):
        raise CaseError(f"{where}: 'connections' must be a list of \"from.output -> to.input\" strings")
    connections = tuple(parse_connection(c, f"{where}: connections[{i}]") for i, c in enumerate(data["connections"]))
    for i, c in enumerate(connections):
        for inst in (c.src, c.dst):
            if inst not in fmus:
                raise CaseError(f"{where}: connections[{i}] {str(c)!r}: unknown instance {inst!r}; "
                                f"instances: {', '.join(fmus)}")

    figures = _table(data.get("figures", {}), f"{where}: [figures]")
    unknown = sorted(set(figures) - set(FIGURE_KEYS))
    if unknown:
        raise CaseError(f"{where}: [figures]: unknown key(s) {unknown}; allowed: {', '.join(FIGURE_KEYS)}")

    scenario = None
    if "scenario" in data:
        if not isinstance(data["scenario"], str):
            raise CaseError(f"{where}: 'scenario' must be a path (string) to a scenario JSON file")
        scenario_file = (path.parent / data["scenario"]).resolve()
        scenario = load_scenario(scenario_file)
        for e in scenario.events:
            if e.model not in fmus:
                raise ScenarioError(f"{scenario.name}: event {e.index}: unknown model {e.model!r}; "
                                    f"the case's instances are: {', '.join(fmus)}")
    return Case(path, data["description"], section, times["stop_time"], times["step"], scenario, coupling,
                connections, fmus, controllers, {k: str(v) for k, v in figures.items()})


# ------------------------------------------------------------------ validation against the FMUs
def describe(fmu: Path) -> dict[str, Any]:
    """{variable name: fmpy ModelVariable} of an FMU file, without instantiating it."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    return {v.name: v for v in md.modelVariables}


def validate_system(system: System, variables: Mapping[str, Mapping[str, Any]],
                    where: str = "", partial: bool = False) -> System:
    """Check parameters, connections and scenario against the FMUs' variables.

    Parameters
    ----------
    variables : {instance: {variable name: fmpy ModelVariable}}
    partial : instances missing from ``variables`` are skipped (their FMUs are not at hand).

    Returns the system with parameter values converted to the variables' types and a validated scenario.
    Raises :class:`CaseError` (or :class:`ScenarioError` for the scenario) saying what is wrong.
    """
    where = where or system.name
    missing = [f.name for f in system.fmus if f.name not in variables]
    if missing and not partial:
        raise CaseError(f"{where}: no variables known for instance(s) {missing}")
    fmus = []
    for f in system.fmus:
        if f.name not in variables:
            fmus.append(f)
            continue
        model_vars = variables[f.name]
        params = {}
        for key, value in f.parameters.items():
            at = f"{where}: {f.name} ({f.fmu.name}) parameter {key}"
            if key not in model_vars:
                known = sorted(n for n, v in model_vars.items() if v.causality == "parameter")
                raise CaseError(f"{at}: no such variable; its parameters are: {', '.join(known)}")
            var = model_vars[key]
            if var.causality != "parameter":
                raise CaseError(f"{at}: is {article(var.causality)}, not a parameter (connect an input, or set it "
                                f"in the scenario)")
            try:
                params[key] = coerce_value(var, value, at)
            except ScenarioError as exc:
                raise CaseError(str(exc)) from None
        fmus.append(replace(f, parameters=params))
    seen: dict[tuple[str, str], Connection] = {}
    for c in system.connections:
        at = f"{where}: connection {str(c)!r}"
        ends = {}
        for inst, var, causality in ((c.src, c.src_var, "output"), (c.dst, c.dst_var, "input")):
            if inst not in variables:
                if partial:
                    continue
                raise CaseError(f"{at}: unknown instance {inst!r}")
            model_vars = variables[inst]
            if var not in model_vars:
                known = sorted(n for n, v in model_vars.items() if v.causality == causality)
                raise CaseError(f"{at}: {inst} has no variable {var!r}; its {causality}s are: {', '.join(known)}")
            if model_vars[var].causality != causality:
                raise CaseError(f"{at}: {inst}.{var} is {article(model_vars[var].causality)}, "
                                f"not {article(causality)}")
            ends[causality] = model_vars[var]
        if len(ends) == 2 and ends["output"].type != ends["input"].type:
            raise CaseError(f"{at}: types differ ({ends['output'].type} -> {ends['input'].type})")
        key = (c.dst, c.dst_var)
        if key in seen:
            raise CaseError(f"{at}: {c.dst}.{c.dst_var} is already connected by {str(seen[key])!r}")
        seen[key] = c
    scenario = system.scenario
    if scenario is not None:
        skip = tuple(f.name for f in system.fmus if f.name not in variables)
        scenario = validate_scenario(scenario, variables, system.stop_time, system.step, skip_models=skip)
    return replace(system, fmus=tuple(fmus), scenario=scenario)
