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
    fmu = "AUVPlant"               # a name known to cosim.fmus.builder, or a path to an .fmu (relative to this file)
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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from cosim import COSIM_DIR
from cosim.config.errors import CaseError, ScenarioError
from cosim.config.scenario import Scenario, load_scenario
from cosim.fmus.builder import FMUS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["Connection", "ControllerConfig", "Case", "load_case", "case_path", "resolve_fmu", "parse_connection",
           "CASES_DIR", "COUPLINGS", "CONTROLLER_INSTANCE"]

CASES_DIR = COSIM_DIR / "cases"
COUPLINGS = ("jacobi", "gauss-seidel")
"""Co-simulation schemes of the master (see :mod:`cosim.engine.loop`)."""
CONTROLLER_INSTANCE = "controller"
_TOP_KEYS = {"description", "paper_section", "stop_time", "step", "scenario", "coupling", "connections",
             "fmus", "controllers", "figures"}
_REQUIRED = ("description", "stop_time", "step", "connections", "fmus", "controllers")
_FMU_KEYS = {"fmu", "parameters"}
_CONTROLLER_KEYS = {"fmu", "label", "parameters"}
FIGURE_KEYS = ("trajectory", "heading", "errors", "efforts", "solve_time")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_CONNECTION = re.compile(r"^\s*([A-Za-z_]\w*)\.(\S+)\s*->\s*([A-Za-z_]\w*)\.(\S+)\s*$")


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
class ControllerConfig:
    """One compared controller: the FMU and parameters put into the ``controller`` instance."""

    name: str
    fmu: str
    label: str
    parameters: dict[str, Any] = field(default_factory=dict)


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
    if spec in FMUS:
        return FMUS[spec].path
    path = Path(spec)
    return path if path.is_absolute() else (case_file.parent / path).resolve()


def _check_fmu_spec(spec: Any, case_file: Path, where: str) -> str:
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


