"""Fault-tolerance envelope sweeps on Dask: ``python -m cosim.sweep SPEC [options]``.

A *spec* (TOML, see ``cosim/sweeps/*.toml`` and docs/sweeps.md) names a base case and the
parameters to vary. Each point of the sweep is one co-simulation through the FMUs, run by
:func:`cosim.engine.loop.run_system` (the master's own loop) in a Dask worker, and summarised by
:func:`cosim.studies.metrics.controller_metrics`.

Spec format::

    description = "..."
    base_case = "case1"             # a case name (cosim/cases/<name>.toml) or a path relative to the spec
    stop_time = 10.0                # optional: cut or extend the base case's run [s]
    coupling = "jacobi"             # optional: the base case's by default

    [fixed]                         # optional: axis values held for every run
    fault_info = "oracle"

    [grid]                          # optional: axis -> list of values (or {start, stop, num}); Cartesian product
    controller = ["ftmpc", "mpc", "bftc"]
    rudder_stuck_angle_deg = {start = -30, stop = 30, num = 7}

    [random]                        # optional: n draws with a seed, crossed with the grid
    n = 20
    seed = 1
    fault_time = {min = 1.0, max = 5.0}   # uniform on [min, max]
    fault_type = ["T1_effectiveness", "T2_effectiveness"]   # uniform choice

Axes (defaults from the base case where it has them):

    controller         ftmpc | mpc | mpc_all | bftc (``CONTROLLERS``: FTMPC.fmu rudder-first; FTMPC.fmu with
                       fault_tolerant = false and the rudder alone, the paper's MPC; the same over all
                       actuators; BFTC.fmu)
    fault_info         oracle | detect                              (default: the base case's)
    fault_type         none | rudder_stuck | rudder_stuck_at_current | T1_effectiveness | T2_effectiveness,
                       or several joined by "+" (e.g. "T1_effectiveness+rudder_stuck")
    rudder_stuck_angle_deg  the fault's rudder_stuck_angle in degrees, within eq. (6)'s range
                       (rudder_stuck only; default: the base case's [fault])
    fault_time         [s]                                           (default: the base case's)
    effectiveness      in [0, 1] for the T*_effectiveness faults     (default 0: dead)
    disturbance_scale  factor on the plant's dist_*_amp              (default 1; the controllers'
                       d_bar_* stay those of the base case: they are the design bound)
    model_scale        factor on the controller's model coefficients ``MODEL_SCALED`` (hydrodynamic
                       and rudder) against the plant's Table 1 (default 1: no mismatch)
    bias_N, bias_Y     constant unknown yaw moment [N m] and sway force [N] on top of the case's
                       disturbance, the plant's d_N / d_Y inputs set at t = 0 (default 0; kept in the twin)
    disturbance_estimation  true | false: the offset-free MPC (``MPCSettings.disturbance_estimation``)
                       for every FTMPC.fmu controller (ftmpc, mpc, mpc_all alike; BFTC has none);
                       default: the FMU's (false)
    detect_model_uncertainty  the thruster detector's allowance for the model's gain error, in [0, 0.9]
                       (``ControllerSettings.detect_model_uncertainty``), for every controller (default 0)

Each run's fault is a :class:`cosim.config.fault.Fault` made from its axes (so a value the
fault cannot take, such as an angle past the rudder's range, is refused when the spec is
expanded, before anything runs), and gives the plant's and the controller's oracle events.
Axes that do not apply to a run's fault type are dropped from it (set to None), so e.g. a grid
of angle x fault_type does not repeat the thruster runs once per alpha.

Execution: a ``distributed.LocalCluster`` with one single-threaded worker process per core (a
pythonfmu FMU runs its Python code in the host's interpreter, so two FMU runs never share a
process at once), or the cluster at ``--scheduler ADDRESS``. The FMUs are built on the client
(``cosim.fmus.builder.ensure_built``) and uploaded to every worker by a worker plugin
(:class:`FmuFiles`), so workers need the project's Python packages installed but neither the
repository nor a shared filesystem.

Results: ``OUT/runs/<key>.json`` per run (``key`` = a hash of the run's parameters, written by
the client as each run arrives; a rerun skips the runs that finished, and retries failed ones
unless ``--no-retry-failed``), ``OUT/traces/<key>.csv`` with ``--keep-traces``,
``OUT/results.parquet`` (``results.csv`` without pyarrow) with one row per run,
``OUT/sweep.json`` and the figures in ``OUT/figures/``.
"""
from __future__ import annotations

import argparse
import copy
import hashlib
import itertools
import json
import math
import os
import sys
import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Literal, Mapping, Optional, Sequence, Union

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictInt, StrictStr, StrictFloat

from cosim import COSIM_DIR
from cosim.cli.atomic import atomic_write
from cosim.cli.options import CommandError, check_out_dir, command, fail
from auv_model.parameters import TABLE1
from cosim.config.case import CONTROLLER_INSTANCE, COUPLINGS, Case, ControllerConfig, load_case, read_toml
from cosim.config.schema import check, problems_text
from cosim.config.errors import ConfigError, SweepError
from cosim.config.fault import PLANT, Fault
from cosim.config.scenario import parse_scenario
from cosim.engine.system import System, build_system

__all__ = ["SweepError", "ClusterError", "Spec", "load_spec", "expand", "make_system", "run_point", "run_sweep",
           "FmuFiles", "check_workers", "check_worker_fmus", "use_fmu_build", "load_results", "SWEEPS_DIR", "main"]

SWEEPS_DIR = COSIM_DIR / "sweeps"
CONTROLLERS = {
    "ftmpc": ControllerConfig("ftmpc", "FTMPC", "FTMPC", {"fault_tolerant": True, "actuators": "rudder_first"}),
    "mpc": ControllerConfig("mpc", "FTMPC", "MPC", {"fault_tolerant": False, "actuators": "rudder"}),
    "mpc_all": ControllerConfig("mpc_all", "FTMPC", "MPC (all actuators)", {"fault_tolerant": False,
                                                                          "actuators": "all"}),
    "bftc": ControllerConfig("bftc", "BFTC", "BFTC", {"fault_tolerant": True}),
}
FAULT_INFO = ("oracle", "detect")
FAULT_COMPONENTS = ("rudder_stuck", "rudder_stuck_at_current", "T1_effectiveness", "T2_effectiveness")
AXES = ("controller", "fault_info", "fault_type", "rudder_stuck_angle_deg", "fault_time", "effectiveness",
        "disturbance_scale", "model_scale", "bias_N", "bias_Y", "disturbance_estimation", "detect_model_uncertainty")
_NUMERIC = ("rudder_stuck_angle_deg", "fault_time", "effectiveness", "disturbance_scale", "model_scale", "bias_N",
            "bias_Y", "detect_model_uncertainty")
_RANGES = {"rudder_stuck_angle_deg": (round(math.degrees(TABLE1.delta_R_min), 9), round(math.degrees(TABLE1.delta_R_max), 9)),
           "fault_time": (0.0, math.inf), "effectiveness": (0.0, 1.0), "disturbance_scale": (0.0, math.inf),
           "model_scale": (0.1, 10.0), "bias_N": (-100.0, 100.0), "bias_Y": (-100.0, 100.0),
           "detect_model_uncertainty": (0.0, 0.9)}
_NEW_AXES = {"model_scale": 1.0, "bias_N": 0.0, "bias_Y": 0.0, "disturbance_estimation": None,
             "detect_model_uncertainty": 0.0}
"""Axes added with issue 12 and their neutral values: a run at the neutral value leaves the axis out of its
parameters, so the keys (and stored results) of the specs written before stay what they were."""
MODEL_SCALED = ("X_udot", "Y_vdot", "N_rdot", "X_u", "Y_v", "N_r", "X_uu", "Y_vv", "N_rr", "Y_uud", "N_uud")
"""The prediction model's hydrodynamic (added mass, damping) and rudder coefficients that ``model_scale``
multiplies in the controller (the plant keeps Table 1): model mismatch."""
"""Each numeric axis's range: the fault's (cosim.config.fault, eq. 6) or a physical one."""
_TIMING = ("solve_time_mean_ms", "solve_time_median_ms", "solve_time_p99_ms")
"""Metrics that are wall-clock measurements (differ between any two runs)."""
RESULT_COLUMNS = ("key", "ok", "error", *AXES, "recovered", "recovery_time_s", "max_heading_error_deg",
                  "steady_offset_deg", "max_position_deviation_m", "controllable", "not_controllable_samples")
"""``recovered``, ``recovery_time_s``, ``max_heading_error_deg`` (max |psi - psi_twin|), ``steady_offset_deg`` and
``max_position_deviation_m`` are the run's fault effect against its fault-free twin
(:func:`cosim.studies.metrics.fault_effect`); ``controllable`` is None for a controller it does not apply to."""


# ====================================================================== the spec
@dataclass(frozen=True)
class Spec:
    path: Optional[Path]
    description: str
    case: Case
    stop_time: float
    coupling: str
    fixed: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list] = field(default_factory=dict)
    random: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.path.stem if self.path else "sweep"


AxisName = Literal[AXES]
AxisValue = Union[StrictBool, StrictStr, StrictFloat, StrictInt]


class _Range(BaseModel):
    model_config = ConfigDict(extra="forbid")
    start: float = Field(allow_inf_nan=False)
    stop: float = Field(allow_inf_nan=False)
    num: StrictInt = Field(ge=1)


class _Uniform(BaseModel):
    model_config = ConfigDict(extra="forbid")
    min: float = Field(allow_inf_nan=False)
    max: float = Field(allow_inf_nan=False)


class _Random(BaseModel):
    """``[random]``: ``n`` draws with ``seed``; every other key is an axis (``{min, max}`` or a list)."""
    model_config = ConfigDict(extra="allow")
    n: StrictInt = Field(ge=1, description="number of draws")
    seed: StrictInt = 0


class SweepFile(BaseModel):
    """A sweep spec's form (see the module doc)."""
    model_config = ConfigDict(extra="forbid")
    description: StrictStr = ""
    base_case: StrictStr
    stop_time: Optional[float] = Field(None, gt=0, allow_inf_nan=False)
    coupling: Optional[Literal[COUPLINGS]] = None
    fixed: dict[AxisName, AxisValue] = {}
    grid: dict[AxisName, Union[list[AxisValue], _Range]] = {}
    random: Optional[_Random] = None


def _fault_components(fault_type: str) -> list[str]:
    if fault_type == "none":
        return []
    parts = [p.strip() for p in str(fault_type).split("+")]
    bad = [p for p in parts if p not in FAULT_COMPONENTS]
    if bad or not parts:
        raise SweepError(f"fault_type {fault_type!r}: unknown part(s) {bad}; use 'none' or "
                         f"{', '.join(FAULT_COMPONENTS)} joined by '+'")
    return parts


def _check_value(axis: str, value: Any) -> Any:
    """The axis value as the run uses it; SweepError (without location) when it cannot be one."""
    if axis == "controller":
        if value not in CONTROLLERS:
            raise SweepError(f"controller {value!r} is not one of {', '.join(CONTROLLERS)}")
    elif axis == "fault_info":
        if value not in FAULT_INFO:
            raise SweepError(f"fault_info {value!r} is not one of {', '.join(FAULT_INFO)}")
    elif axis == "fault_type":
        if not isinstance(value, str):
            raise SweepError(f"fault_type must be a string, not {value!r}")
        _fault_components(value)
    elif axis == "disturbance_estimation":
        if not isinstance(value, bool):
            raise SweepError(f"disturbance_estimation must be true or false, not {value!r}")
    elif axis in _NUMERIC:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SweepError(f"{axis} = {value!r} must be a finite number")
        value = float(value)
        lo, hi = _RANGES.get(axis, (-math.inf, math.inf))
        if not lo <= value <= hi:
            raise SweepError(f"{axis} = {value!r} is outside [{lo:.6g}, {hi:.6g}]")
    return value


def _values(axis: str, raw: Any, at: str, problems: list[str]) -> list:
    if isinstance(raw, _Range):
        raw = ([raw.start + (raw.stop - raw.start) * i / (raw.num - 1) for i in range(raw.num)]
               if raw.num > 1 else [raw.start])
    if not isinstance(raw, list) or not raw:
        problems.append(f"{at}: must be a non-empty list of values (or a range {{start, stop, num}})")
        return []
    out = []
    for v in raw:
        try:
            out.append(_check_value(axis, v))
        except SweepError as exc:
            problems.append(f"{at}: {exc}")
    return out


def load_spec(path: str | Path) -> Spec:
    """Read and check a spec; ``path`` is a file or the name of one in ``cosim/sweeps``.

    Raises :class:`SweepError` listing every problem with its section and key.
    """
    path = Path(path)
    if not path.exists() and (SWEEPS_DIR / f"{path}.toml").exists():
        path = SWEEPS_DIR / f"{path}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SWEEPS_DIR.glob("*.toml")))
        raise SweepError(f"sweep spec {path} {'is not a file' if path.exists() else 'does not exist'} "
                         f"(specs in cosim/sweeps: {known})")
    where = path.name
    form = check(SweepFile, read_toml(path, SweepError), where, SweepError)
    base = form.base_case
    rel = path.parent / base
    try:
        case = load_case(rel if base.endswith(".toml") and rel.exists() else base)
    except ConfigError as exc:
        raise SweepError(f"{where}: base_case {base!r}: {exc}") from None
    problems: list[str] = []
    stop = case.stop_time if form.stop_time is None else form.stop_time
    n = round(stop / case.step)
    if abs(n * case.step - stop) > 1e-9 * max(1.0, stop):
        problems.append(f"stop_time {stop} s is not a whole number of the case's steps ({case.step} s)")
    fixed = {}
    for axis, value in form.fixed.items():
        try:
            fixed[axis] = _check_value(axis, value)
        except SweepError as exc:
            problems.append(f"[fixed] {axis}: {exc}")
    grid = {axis: _values(axis, raw, f"[grid] {axis}", problems) for axis, raw in form.grid.items()}
    random: dict[str, Any] = {}
    if form.random is not None:
        axes = {}
        for axis, dist in (form.random.model_extra or {}).items():
            at = f"[random] {axis}"
            if axis not in AXES:
                problems.append(f"{at}: unknown axis; axes: {', '.join(AXES)}")
            elif axis in grid:
                problems.append(f"{at}: the axis is also in [grid]")
            elif isinstance(dist, dict):
                if set(dist) != {"min", "max"} or axis not in _NUMERIC:
                    problems.append(f"{at}: a numeric axis is drawn from {{min = .., max = ..}}; "
                                    f"any axis from a list of choices")
                    continue
                try:
                    lo, hi = (_check_value(axis, dist[k]) for k in ("min", "max"))
                except SweepError as exc:
                    problems.append(f"{at}: {exc}")
                    continue
                if lo > hi:
                    problems.append(f"{at}: min {lo} > max {hi}")
                axes[axis] = ("uniform", lo, hi)
            else:
                axes[axis] = ("choice", _values(axis, dist, at, problems))
        random = {"n": form.random.n, "seed": form.random.seed, "axes": axes}
    overlap = sorted(set(fixed) & (set(grid) | set(random.get("axes", {}))))
    if overlap:
        problems.append(f"axis(es) {overlap} are both fixed and varied")
    if problems:
        raise SweepError(problems_text(where, problems))
    return Spec(path, form.description, case, float(stop), form.coupling or case.coupling, fixed, grid, random)


def _base_defaults(case: Case) -> dict[str, Any]:
    """The axis values the base case itself has (from its ``[fault]``)."""
    ctrl_params = case.fmus.get(CONTROLLER_INSTANCE, {}).get("parameters", {})
    d: dict[str, Any] = {"controller": "ftmpc", "fault_info": ctrl_params.get("fault_info", "detect"),
                         "fault_type": "none", "rudder_stuck_angle_deg": None, "fault_time": None,
                         "effectiveness": 0.0, "disturbance_scale": 1.0, **_NEW_AXES}
    if case.fault is not None:
        d["fault_type"] = "+".join(case.fault.components)
        d["fault_time"] = case.fault.time
        if case.fault.rudder_stuck_angle is not None:
            d["rudder_stuck_angle_deg"] = round(math.degrees(case.fault.rudder_stuck_angle), 9)
        thrusters = [e for e in (case.fault.T1_effectiveness, case.fault.T2_effectiveness) if e is not None]
        if thrusters:
            d["effectiveness"] = thrusters[0]
    return d


def _normalise(spec: Spec, point: Mapping[str, Any]) -> dict[str, Any]:
    """A run's parameters, complete, with the axes its fault type does not use set to None."""
    p = dict(point)
    parts = _fault_components(p["fault_type"])
    if "rudder_stuck" not in parts:
        p["rudder_stuck_angle_deg"] = None
    elif p["rudder_stuck_angle_deg"] is None:
        raise SweepError(f"{spec.name}: fault_type {p['fault_type']!r} needs rudder_stuck_angle_deg "
                         f"(the base case has none)")
    if not any(c.endswith("_effectiveness") for c in parts):
        p["effectiveness"] = None
    if not parts:
        p["fault_time"] = None
    elif p["fault_time"] is None:
        raise SweepError(f"{spec.name}: a fault needs fault_time (the base case has none)")
    for k in _NUMERIC:
        if p[k] is not None:
            p[k] = float(round(float(p[k]), 9))
    run = {"case": spec.case.name, "stop_time": spec.stop_time, "coupling": spec.coupling}
    run.update({k: p[k] for k in AXES if k not in _NEW_AXES or p[k] != _NEW_AXES[k]})
    if parts:
        run_fault(run)  # a run whose fault cannot happen (e.g. an angle beyond the rudder's range) fails here
    return run


def run_key(run: Mapping[str, Any]) -> str:
    """16 hex digits of the SHA-256 of the run's parameters (canonical JSON)."""
    text = json.dumps({k: run[k] for k in sorted(run)}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def expand(spec: Spec) -> list[dict[str, Any]]:
    """Every run of the spec (parameters plus ``key``), in a stable order, without duplicates."""
    import numpy as np

    base = _base_defaults(spec.case)
    base.update(spec.fixed)
    grid_axes = list(spec.grid)
    grid_points = [dict(zip(grid_axes, combo)) for combo in itertools.product(*spec.grid.values())] or [{}]
    draws: list[dict[str, Any]] = [{}]
    if spec.random:
        rng = np.random.default_rng(spec.random["seed"])
        draws = []
        for _ in range(spec.random["n"]):
            d = {}
            for axis, dist in spec.random["axes"].items():
                if dist[0] == "uniform":
                    d[axis] = round(float(rng.uniform(dist[1], dist[2])), 6)
                else:
                    d[axis] = dist[1][int(rng.integers(len(dist[1])))]
            draws.append(d)
    runs, seen = [], set()
    for g in grid_points:
        for d in draws:
            run = _normalise(spec, {**base, **g, **d})
            key = run_key(run)
            if key not in seen:
                seen.add(key)
                runs.append({"key": key, **run})
    return runs


# ====================================================================== one run
def run_fault(run: Mapping[str, Any]) -> Optional[Fault]:
    """The run's fault, from its axes (None for ``fault_type = "none"``); SweepError if it cannot happen."""
    parts = _fault_components(run["fault_type"])
    if not parts:
        return None
    fields: dict[str, Any] = {"time": run["fault_time"]}
    for part in parts:
        if part == "rudder_stuck":
            fields["rudder_stuck_angle"] = math.radians(run["rudder_stuck_angle_deg"])
        elif part == "rudder_stuck_at_current":
            fields["rudder_stuck_at_current"] = True
        else:
            fields[part] = run["effectiveness"]
    try:
        return Fault(**fields)
    except ValueError as exc:
        detail = "; ".join(e["msg"] for e in exc.errors(include_url=False)) if hasattr(exc, "errors") else str(exc)
        raise SweepError(f"run {run_label(run)}: the fault cannot happen: {detail}") from None


def run_label(run: Mapping[str, Any]) -> str:
    return " ".join(f"{k}={run[k]}" for k in AXES if run.get(k) is not None)


def make_case(case: Case, run: Mapping[str, Any]) -> Case:
    """The base case with the run's stop time, disturbance scale, fault and controller."""
    fmus = copy.deepcopy(case.fmus)
    k_model = run.get("model_scale") or 1.0
    if k_model != 1.0:
        ctrl = fmus.setdefault(CONTROLLER_INSTANCE, {}).setdefault("parameters", {})
        for n in MODEL_SCALED:
            ctrl[n] = float(ctrl.get(n, getattr(TABLE1, n))) * k_model
    bias_events = [{"time": 0.0, "model": "plant", "variable": f"d_{ch}", "action": "override", "value": float(b)}
                   for ch, b in (("N", run.get("bias_N") or 0.0), ("Y", run.get("bias_Y") or 0.0)) if b]
    scale = run["disturbance_scale"]
    plant = fmus.get("plant", {}).get("parameters", {})
    for ch in ("X", "Y", "N"):
        if f"dist_{ch}_amp" in plant:
            plant[f"dist_{ch}_amp"] = float(plant[f"dist_{ch}_amp"]) * scale
    fault = run_fault(run)
    events = bias_events + (fault.events(PLANT, CONTROLLER_INSTANCE) if fault else [])
    what = fault.describe() if fault else "no fault"
    if bias_events:
        what += f", bias d_N = {run.get('bias_N') or 0.0:g} N m, d_Y = {run.get('bias_Y') or 0.0:g} N"
    scenario = (parse_scenario({"description": f"sweep run: {what}", "events": events, "end": run["stop_time"]}, None)
                if events else None)
    controllers = dict(case.controllers)
    name = run["controller"]
    if name not in controllers:
        controllers[name] = CONTROLLERS[name]
    estimation = run.get("disturbance_estimation")
    if estimation is not None and controllers[name].fmu == "FTMPC":
        controllers[name] = replace(controllers[name], parameters={**controllers[name].parameters,
                                                                   "disturbance_estimation": bool(estimation)})
    if run.get("detect_model_uncertainty"):
        controllers[name] = replace(controllers[name], parameters={
            **controllers[name].parameters, "detect_model_uncertainty": float(run["detect_model_uncertainty"])})
    return replace(case, fmus=fmus, scenario=scenario, fault=fault, stop_time=float(run["stop_time"]),
                   coupling=run["coupling"], controllers=controllers)


def make_system(case: Case, run: Mapping[str, Any]) -> tuple[System, Optional[float]]:
    """The system the master runs for ``run`` and the fault time its metrics use."""
    from cosim.studies import metrics

    c = make_case(case, run)
    system = build_system(c, run["controller"], {"fault_info": run["fault_info"]}, coupling=run["coupling"],
                          validate=False)  # validated on the worker, against its copies of the FMUs
    return system, metrics.fault_time(c)


def _localise(system: System, fmu_dir: Optional[Path]) -> System:
    """FMU paths that are bare file names are taken from ``fmu_dir`` (the worker's uploaded copies)."""
    if fmu_dir is None:
        return system
    fmus = tuple(replace(f, fmu=Path(fmu_dir) / f.fmu) if not Path(f.fmu).is_absolute() else f for f in system.fmus)
    return replace(system, fmus=fmus)


def run_point(run: Mapping[str, Any], system: System, fault_t: Optional[float],
              fmu_dir: Optional[Path] = None, keep_trace: bool = False) -> dict[str, Any]:
    """Run one point through the master's :func:`run_system`; never raises: a failure is recorded.

    Returns the record stored as ``runs/<key>.json`` (plus ``trace``, a DataFrame, with ``keep_trace``).
    """
    import socket

    from cosim.engine.loop import run_system
    from cosim.engine.system import validate_system
    from cosim.hosting.variables import describe
    from cosim.studies import metrics
    from cosim.engine.twin import fault_free
    start = time.perf_counter()
    record: dict[str, Any] = {**run, "ok": False, "error": None, "metrics": {}}
    try:
        system = _localise(system, fmu_dir)
        variables = {f.name: describe(f.fmu) for f in system.fmus}
        system = validate_system(system, variables, where=f"run {run['key']}")
        df = run_system(system)
        m = metrics.mark_not_applicable(metrics.controller_metrics(df, fault_t),
                                        system.fmu(CONTROLLER_INSTANCE).fmu)
        m.update(metrics.thruster_detection(df, fault_t, run_fault(run)))
        m["fault_effect"] = metrics.fault_effect(df, run_system(fault_free(system)), fault_t)
        record.update(ok=True, metrics=m)
        if keep_trace:
            record["trace"] = df
    except Exception as exc:  # noqa: BLE001 - a failed run is a result, not the end of the sweep
        record["error"] = f"{type(exc).__name__}: {exc}"
        record["traceback"] = traceback.format_exc(limit=8)
    record["elapsed_s"] = time.perf_counter() - start
    record["host"] = f"{socket.gethostname()}:{os.getpid()}"
    return record


def _worker_fmu_dir(plugin_name: str) -> Optional[Path]:
    from distributed import get_worker

    plugin = get_worker().plugins.get(plugin_name)
    if plugin is None:
        raise RuntimeError(f"worker plugin {plugin_name!r} (the uploaded FMUs) is not installed on this worker")
    return plugin.directory


_LOADED_BUILD: dict[str, Optional[str]] = {"digest": None}
"""The FMU build (plugin digest) whose Python code this worker process has imported."""


def _bundled_module_names(fmu_dir: Path) -> set[str]:
    """Top-level names of the Python code the FMUs in ``fmu_dir`` bring: the bundled packages and each
    FMU's slave script (``resources/slavemodule.txt``)."""
    import zipfile

    from cosim.fmus.builder import BUNDLED_PACKAGES

    names = set(BUNDLED_PACKAGES)
    for fmu in Path(fmu_dir).glob("*.fmu"):
        try:
            with zipfile.ZipFile(fmu) as zf:
                names.add(zf.read("resources/slavemodule.txt").decode().strip())
        except (OSError, KeyError, zipfile.BadZipFile):
            continue
    return names


def use_fmu_build(digest: str, fmu_dir: Path) -> int:
    """Make the next FMU instance in this process run the code of the build ``digest`` (in ``fmu_dir``).

    A pythonfmu FMU imports its slave script and packages by name from its ``resources/``, and Python
    caches modules by name: a long-lived worker that ran an earlier build (or imported the installed
    ``auv_model``/``fmu_*`` packages) would step the new FMUs with the old code. When the build changes,
    the modules of the bundled names are dropped from ``sys.modules`` so the new FMUs import their own.
    Returns how many modules were dropped. Call only while no FMU instance is alive in the process
    (a sweep worker runs one task at a time).
    """
    if _LOADED_BUILD["digest"] == digest:
        return 0
    names = _bundled_module_names(fmu_dir)
    stale = [m for m in sys.modules if m.split(".")[0] in names]
    for m in stale:
        del sys.modules[m]
    _LOADED_BUILD["digest"] = digest
    return len(stale)


def _dask_task(run, system, fault_t, plugin_name, keep_trace):
    """What each Dask task executes: find the worker's FMU copies, use their code, then :func:`run_point`."""
    try:
        fmu_dir = _worker_fmu_dir(plugin_name)
        use_fmu_build(plugin_name, fmu_dir)
    except Exception as exc:  # noqa: BLE001
        return {**run, "ok": False, "error": f"{type(exc).__name__}: {exc}", "metrics": {}, "elapsed_s": 0.0}
    return run_point(run, system, fault_t, fmu_dir, keep_trace)


# ====================================================================== checking the workers
class ClusterError(RuntimeError):
    """The cluster cannot run the sweep (a worker lacks something, no worker, or no progress in time)."""


WORKER_MODULES = ("cosim.studies.sweep", "fmpy", "numpy", "scipy", "pandas", "casadi")
"""What a worker must import: the task code and what the FMUs' Python code needs."""


def _environment_probe():
    """The function :func:`check_workers` runs on every worker (and on the client, for comparison).

    It is made here, as a local function, so that cloudpickle ships it by value: a worker that cannot
    import ``cosim`` can still run it and say so (a function of this module would fail to unpickle).
    """
    def probe(modules=WORKER_MODULES):
        import hashlib
        import importlib
        import importlib.metadata
        import importlib.util
        import os
        import sys
        from pathlib import Path

        report = {"python": sys.version.split()[0], "missing": [], "version": None, "code": None}
        for name in modules:
            try:
                importlib.import_module(name)
            except BaseException as exc:  # noqa: BLE001 - anything that stops an import is a finding
                report["missing"].append(f"{name} ({type(exc).__name__}: {exc})")
        try:
            report["version"] = importlib.metadata.version("auv-ftmpc-fmu")
        except Exception:  # noqa: BLE001
            pass
        try:
            spec = importlib.util.find_spec("cosim")
            root = Path(spec.origin).parent if spec and spec.origin else None
        except BaseException:  # noqa: BLE001
            root = None
        if root is not None:
            digest = hashlib.sha256()
            for path in sorted(root.rglob("*.py")):
                if "__pycache__" not in path.parts:
                    digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
            report["code"] = digest.hexdigest()[:16]
            report["where"] = str(root)
        report["host"] = f"{os.uname().nodename}:{os.getpid()}"
        return report
    return probe


def _fmu_probe():
    """Run on each worker after the plugin is registered: {file: sha256} of its FMU copies (None: no plugin)."""
    def probe(plugin_name, dask_worker=None):
        import hashlib
        from pathlib import Path

        plugin = dask_worker.plugins.get(plugin_name) if dask_worker is not None else None
        directory = getattr(plugin, "directory", None)
        if directory is None:
            return None
        return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in Path(directory).glob("*.fmu")}
    return probe


def _worker_label(client, address: str) -> str:
    info = client.scheduler_info().get("workers", {}).get(address, {})
    name = info.get("name")
    return f"worker {name} ({address})" if name not in (None, address) else f"worker {address}"


def check_workers(client, timeout: float = 60.0) -> dict[str, dict[str, Any]]:
    """Check that every worker can run sweep tasks like the client would: it imports ``cosim`` and what the
    FMUs need, and has the client's package version and ``cosim`` code. Returns the reports by address.

    Raises :class:`ClusterError` naming each worker and what it lacks (one line), or when no worker
    answers within ``timeout`` seconds.
    """
    probe = _environment_probe()
    here = probe()
    try:
        client.wait_for_workers(1, timeout=timeout)
        reports = client.run(probe, on_error="return", callback_timeout=timeout)
    except (TimeoutError, OSError) as exc:
        raise ClusterError(f"no Dask worker answered within {timeout:g} s ({type(exc).__name__}: {exc})") from None
    problems = []
    for address, report in sorted(reports.items()):
        who = _worker_label(client, address)
        if isinstance(report, BaseException):
            problems.append(f"{who}: the check itself failed ({type(report).__name__}: {report})")
            continue
        if report["missing"]:
            problems.append(f"{who} cannot import {', '.join(report['missing'])}")
        elif report["version"] != here["version"]:
            problems.append(f"{who} has auv-ftmpc-fmu {report['version']}, the client {here['version']}")
        elif report["code"] != here["code"]:
            problems.append(f"{who} runs other cosim code ({report.get('where')}, fingerprint {report['code']}; "
                            f"the client's is {here['code']})")
    if problems:
        raise ClusterError("; ".join(problems) + ": install the same version of the project on every worker "
                           "(pip install -e '.[test]' or the same wheel)")
    return reports


def check_worker_fmus(client, plugin: "FmuFiles", timeout: float = 60.0) -> None:
    """After ``client.register_plugin(plugin)``: every worker holds the FMU files the client ships, byte for
    byte. Raises :class:`ClusterError` naming the worker and the missing or different files."""
    import hashlib

    expected = {name: hashlib.sha256(data).hexdigest() for name, data in plugin.files.items()}
    try:
        reports = client.run(_fmu_probe(), plugin.name, on_error="return", callback_timeout=timeout)
    except (TimeoutError, OSError) as exc:
        raise ClusterError(f"the workers did not report their FMU copies within {timeout:g} s "
                           f"({type(exc).__name__}: {exc})") from None
    problems = []
    for address, got in sorted(reports.items()):
        who = _worker_label(client, address)
        if isinstance(got, BaseException):
            problems.append(f"{who}: could not list its FMU copies ({type(got).__name__}: {got})")
        elif got is None:
            problems.append(f"{who} has no FMU plugin {plugin.name!r} installed")
        else:
            bad = sorted(n for n, h in expected.items() if got.get(n) != h)
            if bad:
                problems.append(f"{who} lacks or has different copies of {', '.join(bad)}")
    if problems:
        raise ClusterError("; ".join(problems))


# ====================================================================== FMUs to the workers
try:
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPlugin
except ImportError:  # pragma: no cover - dask is a dependency; keeps the spec tools importable
    _WorkerPlugin = object


class FmuFiles(_WorkerPlugin):
    """A worker plugin carrying the FMU files: ``setup`` writes them into the worker's local directory.

    Registered once per sweep (``client.register_plugin``); workers that join later get it too.
    Keyed by the files' content hash, so a rebuilt FMU gets a fresh directory.
    """

    def __init__(self, files: Mapping[str, bytes]):
        self.files = dict(files)
        digest = hashlib.sha256()
        for name in sorted(self.files):
            digest.update(name.encode() + b"\0" + hashlib.sha256(self.files[name]).digest())
        self.digest = digest.hexdigest()[:16]
        self.name = f"auv-ftmpc-fmus-{self.digest}"
        self.directory: Optional[Path] = None

    def setup(self, worker):
        directory = Path(worker.local_directory) / "fmus" / self.digest
        directory.mkdir(parents=True, exist_ok=True)
        for name, data in self.files.items():
            target = directory / name
            if not target.exists() or target.stat().st_size != len(data):
                tmp = directory / f".{name}.{os.getpid()}.tmp"
                tmp.write_bytes(data)
                os.replace(tmp, target)
        self.directory = directory


# ====================================================================== the sweep
@dataclass
class SweepResult:
    table: Any                      # pandas DataFrame, one row per run of the spec
    submitted: int                  # runs executed by this call
    skipped: int                    # runs found finished in the output directory
    failed: int                     # failed runs among all rows
    elapsed_s: float                # wall time of the executed runs
    out_dir: Path
    table_path: Optional[Path] = None
    figures: list = field(default_factory=list)

    @property
    def runs_per_minute(self) -> Optional[float]:
        return None if self.submitted == 0 or self.elapsed_s <= 0 else 60.0 * self.submitted / self.elapsed_s


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=1, allow_nan=False, default=str) + "\n"
    atomic_write(path, lambda tmp: tmp.write_text(text))


def _clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value


def _store(out_dir: Path, record: dict[str, Any]) -> dict[str, Any]:
    record = dict(record)
    trace = record.pop("trace", None)
    if trace is not None:
        (out_dir / "traces").mkdir(parents=True, exist_ok=True)
        atomic_write(out_dir / "traces" / f"{record['key']}.csv", lambda tmp: trace.to_csv(tmp, index=False))
        record["trace"] = f"traces/{record['key']}.csv"
    record = _clean(record)
    _write_json(out_dir / "runs" / f"{record['key']}.json", record)
    return record


def _load_record(out_dir: Path, key: str) -> Optional[dict[str, Any]]:
    path = out_dir / "runs" / f"{key}.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None   # a damaged record is redone


def _row(record: Mapping[str, Any]) -> dict[str, Any]:
    m = record.get("metrics") or {}
    fe = m.get("fault_effect") or {}
    recovery = fe.get("recovery_time_s")
    row = {k: record.get(k) for k in ("key", "case", "stop_time", "coupling", *AXES, "ok", "error")}
    row.update({
        "recovered": bool(record.get("ok")) and bool(fe) and recovery is not None,
        "recovery_time_s": recovery,
        "max_heading_error_deg": fe.get("max_heading_deviation_deg"),
        "steady_offset_deg": fe.get("steady_offset_deg"),
        "max_position_deviation_m": fe.get("max_position_deviation_m"),
        "controllable": m.get("controllable"),
        "not_controllable_samples": m.get("not_controllable_samples"),
    })
    row.update({f"m.{k}": v for k, v in m.items() if k not in ("label", "fault_effect")})
    row.update({f"m.fault_effect.{k}": v for k, v in fe.items()})
    row["elapsed_s"] = record.get("elapsed_s")
    row["host"] = record.get("host")
    return row


def _table(records: Iterable[Mapping[str, Any]]):
    import pandas as pd

    df = pd.DataFrame([_row(r) for r in records])
    for col in ("recovery_time_s", "max_heading_error_deg", "steady_offset_deg", "max_position_deviation_m",
                *_NUMERIC):
        if col in df:
            df[col] = pd.to_numeric(df[col], errors="coerce")
    return df


def write_table(df, out_dir: Path) -> Path:
    """results.parquet (with pyarrow) or results.csv, written atomically."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        path = out_dir / "results.csv"
        atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))
    else:
        path = out_dir / "results.parquet"
        atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False))
    return path


def load_results(out_dir: Path | str):
    """The table a sweep wrote (Parquet or CSV)."""
    import pandas as pd

    out_dir = Path(out_dir)
    if (out_dir / "results.parquet").exists():
        return pd.read_parquet(out_dir / "results.parquet")
    return pd.read_csv(out_dir / "results.csv")


def _fmu_files(systems: Iterable[System]) -> tuple[dict[str, bytes], dict[Path, str]]:
    """The FMU files the systems use, by upload name (content hash + file name), and the path -> name map."""
    files, names = {}, {}
    for system in systems:
        for f in system.fmus:
            path = Path(f.fmu)
            if path not in names:
                data = path.read_bytes()
                name = f"{hashlib.sha256(data).hexdigest()[:12]}-{path.name}"
                files[name], names[path] = data, name
    return files, names


def _completed(client, futures: list, worker_timeout: float, stall_timeout: Optional[float]):
    """Yield the futures as they finish, like ``distributed.as_completed``, but never wait unbounded:
    :class:`ClusterError` when the cluster has had no worker for ``worker_timeout`` s, or when no future
    has finished for ``stall_timeout`` s."""
    from distributed import wait

    pending = set(futures)
    last_progress = last_worker = time.monotonic()
    while pending:
        try:
            finished, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
        except TimeoutError:
            finished = set()
        now = time.monotonic()
        if finished:
            last_progress = now
            yield from list(finished)
            continue
        if client.scheduler_info().get("workers"):
            last_worker = now
        elif now - last_worker > worker_timeout:
            raise ClusterError(f"the cluster has had no worker for {worker_timeout:g} s; {len(pending)} run(s) "
                               f"not done (finished runs are stored: rerun to resume)")
        if stall_timeout is not None and now - last_progress > stall_timeout:
            raise ClusterError(f"no run finished in {stall_timeout:g} s; {len(pending)} run(s) not done "
                               f"(a stuck worker? finished runs are stored: rerun to resume)")


def run_sweep(spec: Spec | str | Path, out_dir: Optional[Path | str] = None, *, client=None,
              scheduler: Optional[str] = None, n_workers: Optional[int] = None, keep_traces: bool = False,
              plots: bool = True, progress: bool = True, retry_failed: bool = True,
              runs: Optional[list[dict[str, Any]]] = None, on_message=None,
              worker_timeout: float = 60.0, stall_timeout: Optional[float] = 1800.0) -> SweepResult:
    """Run (or resume) a sweep; return its table. ``client``: an existing ``distributed.Client``
    (else one is made: on ``scheduler`` if given, otherwise on a new LocalCluster of ``n_workers``
    single-threaded worker processes, default one per core). ``runs``: a subset of ``expand(spec)``.

    Before anything is submitted every worker is checked (:func:`check_workers`, then
    :func:`check_worker_fmus` once the FMUs are uploaded). No wait is unbounded: connecting and the
    checks give up after ``worker_timeout`` s, and the sweep stops with :class:`ClusterError` when no
    worker is left for ``worker_timeout`` s or no run finishes for ``stall_timeout`` s (None: no
    limit); the runs that finished are stored, so a rerun resumes.
    """
    from cosim.fmus.builder import FMUS, ensure_built
    say = on_message or (lambda text: print(text, file=sys.stderr))
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    out_dir = Path(out_dir) if out_dir is not None else Path("results") / "sweeps" / spec.name
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = expand(spec) if runs is None else runs

    done: dict[str, dict[str, Any]] = {}
    todo = []
    for run in runs:
        rec = _load_record(out_dir, run["key"])
        if rec is not None and (rec.get("ok") or not retry_failed):
            done[run["key"]] = rec
        else:
            todo.append(run)

    elapsed, n_workers_used = 0.0, None
    if todo:
        used = {r["controller"] for r in todo}
        names = [spec_["fmu"] for spec_ in spec.case.fmus.values() if spec_["fmu"] is not None]
        names += [(spec.case.controllers.get(c) or CONTROLLERS[c]).fmu for c in sorted(used)]
        ensure_built([n for n in dict.fromkeys(names) if n in FMUS], quiet=True)
        systems = {r["key"]: make_system(spec.case, r) for r in todo}
        files, upload_names = _fmu_files(s for s, _ in systems.values())
        plugin = FmuFiles(files)
        for key, (system, ft) in systems.items():
            fmus = tuple(replace(f, fmu=Path(upload_names[Path(f.fmu)])) for f in system.fmus)
            systems[key] = (replace(system, fmus=fmus), ft)

        own_cluster = own_client = None
        try:
            if client is None:
                from distributed import Client, LocalCluster
                if scheduler:
                    try:
                        client = own_client = Client(scheduler, timeout=worker_timeout)
                    except (OSError, TimeoutError) as exc:
                        raise ClusterError(f"cannot reach the Dask scheduler at {scheduler} within "
                                           f"{worker_timeout:g} s ({type(exc).__name__}: {exc})") from None
                else:
                    own_cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1,
                                               processes=True, dashboard_address=None)
                    client = own_client = Client(own_cluster)
            check_workers(client, timeout=worker_timeout)
            client.register_plugin(plugin)
            check_worker_fmus(client, plugin, timeout=worker_timeout)
            n_workers_used = len(client.scheduler_info().get("workers", {}))
            start = time.perf_counter()
            futures = [client.submit(_dask_task, r, *systems[r["key"]], plugin.name, keep_traces,
                                     key=f"sweep-run-{r['key']}-{plugin.digest}", pure=False) for r in todo]
            run_of = {fut.key: r for fut, r in zip(futures, todo)}
            bar = None
            if progress:
                from tqdm import tqdm
                bar = tqdm(total=len(runs), initial=len(done), desc=f"sweep {spec.name}", unit="run", file=sys.stderr)
            try:
                for fut in _completed(client, futures, worker_timeout, stall_timeout):
                    try:
                        record = fut.result()
                    except Exception as exc:  # noqa: BLE001 - the task itself died (e.g. the worker was lost)
                        run = run_of[fut.key]
                        record = {**run, "ok": False, "error": f"{type(exc).__name__}: {exc}", "metrics": {},
                                  "elapsed_s": None}
                    record = _store(out_dir, record)
                    done[record["key"]] = record
                    if not record["ok"]:
                        msg = f"run {record['key']} failed: {record['error']}"
                        if bar is not None:
                            from tqdm import tqdm as _t
                            _t.write(msg, file=sys.stderr)
                        else:
                            say(msg)
                    if bar is not None:
                        bar.update(1)
            finally:
                if bar is not None:
                    bar.close()
                unfinished = [f for f in futures if not f.done()]
                if unfinished and own_client is None:   # the caller's client: leave it without our tasks
                    client.cancel(unfinished)
            elapsed = time.perf_counter() - start
        finally:
            if own_client is not None:
                own_client.close()
            if own_cluster is not None:
                own_cluster.close()

    records = [done[r["key"]] for r in runs if r["key"] in done]
    df = _table(records)
    table_path = write_table(df, out_dir)
    result = SweepResult(df, len(todo), len(runs) - len(todo), int((~df["ok"].astype(bool)).sum()) if len(df) else 0,
                         elapsed, out_dir, table_path)
    _write_json(out_dir / "sweep.json", _clean({
        "spec": str(spec.path) if spec.path else None, "description": spec.description, "base_case": spec.case.name,
        "stop_time": spec.stop_time, "coupling": spec.coupling, "runs": len(runs), "executed": result.submitted,
        "skipped": result.skipped, "failed": result.failed, "elapsed_s": elapsed,
        "runs_per_minute": result.runs_per_minute,
        "workers": n_workers_used,
        "table": table_path.name}))
    if plots and len(df):
        from cosim.studies import sweep_plots
        result.figures = sweep_plots.make_figures(df, out_dir / "figures", title=f"{spec.name}: {spec.description}")
    return result


# ====================================================================== command line
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m cosim.sweep",
                                description="Run a fault-tolerance envelope sweep (many co-simulations) on Dask.",
                                epilog="Exit status: 0 all runs succeeded, 1 some runs failed, 2 a bad spec or "
                                       "arguments, 3 the cluster cannot run it (a worker check failed, no worker, "
                                       "or no run finished in --stall-timeout), 130 interrupted (finished runs "
                                       "are kept; rerun to resume).")
    p.add_argument("spec", help="a sweep spec .toml (or the name of one in cosim/sweeps/)")
    p.add_argument("--out", type=Path, metavar="DIR", help="output directory (default results/sweeps/<spec>/)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the existing Dask cluster at ADDRESS (e.g. tcp://host:8786) instead of a local one")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local cluster: number of single-threaded worker processes (default: one per core)")
    p.add_argument("--keep-traces", action="store_true", help="also store every run's full trace as traces/<key>.csv")
    p.add_argument("--no-plots", action="store_true", help="table only, no figures")
    p.add_argument("--no-retry-failed", action="store_true", help="on resume, keep failed runs as they are")
    p.add_argument("--dry-run", action="store_true", help="list the runs (and which are done) without running")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no table")
    p.add_argument("--worker-timeout", type=float, default=60.0, metavar="S",
                   help="give up when the scheduler, the workers' checks or any worker at all are missing for S "
                        "seconds (default 60)")
    p.add_argument("--stall-timeout", type=float, default=1800.0, metavar="S",
                   help="give up when no run finishes for S seconds (default 1800; 0: no limit)")
    return p


@command(_parser, interrupted="interrupted; finished runs are stored, rerun the same command to resume")
def main(args) -> int:
    """Command-line entry point (``main(argv=None)``); returns the exit status."""
    try:
        spec = load_spec(args.spec)
        runs = expand(spec)
        if args.workers is not None and args.workers < 1:
            raise CommandError(2, "--workers must be >= 1")
        if not args.worker_timeout > 0 or not args.stall_timeout >= 0:
            raise CommandError(2, "--worker-timeout must be > 0 s and --stall-timeout >= 0 s (0: no limit)")
        out_dir = args.out if args.out is not None else Path("results") / "sweeps" / spec.name
        check_out_dir(out_dir)
    except ConfigError as exc:
        return fail(2, str(exc))
    except CommandError as exc:
        return fail(exc.code, str(exc))
    if args.dry_run:
        for r in runs:
            rec = _load_record(out_dir, r["key"])
            state = "-" if rec is None else ("done" if rec.get("ok") else "failed")
            print(r["key"], state, run_label(r))
        print(f"{len(runs)} runs", file=sys.stderr)
        return 0
    try:
        result = run_sweep(spec, out_dir, scheduler=args.scheduler, n_workers=args.workers,
                           keep_traces=args.keep_traces, plots=not args.no_plots,
                           progress=not args.quiet and sys.stderr.isatty(), retry_failed=not args.no_retry_failed,
                           runs=runs, worker_timeout=args.worker_timeout,
                           stall_timeout=args.stall_timeout or None)
    except ClusterError as exc:
        return fail(3, str(exc))
    if not args.quiet:
        print(summary_text(result))
    return 1 if result.failed else 0


LOSS_TOL_DEG = 0.1
"""FTMPC counts as worse than a baseline in max deviation or |steady offset| by more than this [deg] ..."""
LOSS_TOL_REL = 0.1
"""... and more than this fraction of the baseline's value (both must hold)."""
BASELINES = ("mpc", "mpc_all", "bftc")


def losing_cells(df, ours: str = "ftmpc", baselines: Sequence[str] = BASELINES):
    """The cells (every axis but the controller; fault_info included) where ``ours`` is worse than a
    baseline run in the same cell: not recovered where the baseline recovered, or a max heading
    deviation or |steady offset| (against the fault-free twin) larger by more than ``LOSS_TOL_DEG``
    and ``LOSS_TOL_REL``. One row per (cell, baseline, criterion) with both values."""
    import pandas as pd

    ok = df[df["ok"].astype(bool)].copy()
    cell_axes = [a for a in AXES if a != "controller" and a in ok.columns]
    for a in cell_axes:
        ok[a] = ok[a].astype(object).where(ok[a].notna(), "-")
    rows = []
    for cell, g in ok.groupby(cell_axes, dropna=False):
        mine = g[g["controller"] == ours]
        if mine.empty:
            continue
        me = mine.iloc[0]
        for _, b in g[g["controller"].isin(baselines)].iterrows():
            checks = [("recovered", bool(b["recovered"]) and not bool(me["recovered"]), me["recovered"], b["recovered"])]
            for col, f in (("max_heading_error_deg", abs), ("steady_offset_deg", abs)):
                x, y = me[col], b[col]
                if x is None or y is None or not (math.isfinite(x) and math.isfinite(y)):
                    continue
                worse = f(x) > f(y) + LOSS_TOL_DEG and f(x) > f(y) * (1 + LOSS_TOL_REL)
                checks.append((col, worse, x, y))
            for crit, worse, x, y in checks:
                if worse:
                    rows.append({**dict(zip(cell_axes, cell if isinstance(cell, tuple) else (cell,))),
                                 "baseline": b["controller"], "criterion": crit, ours: x, "baseline_value": y,
                                 "controllable": me.get("controllable")})
    return pd.DataFrame(rows)


def summary_text(result: SweepResult) -> str:
    df = result.table
    lines = [f"{len(df)} runs ({result.submitted} executed, {result.skipped} already done, {result.failed} failed)"]
    if result.runs_per_minute:
        lines[0] += f", {result.runs_per_minute:.1f} runs/min"
    ok = df[df["ok"].astype(bool)]
    if len(ok):
        g = ok.groupby(["controller", "fault_info"], dropna=False)
        agg = g.agg(runs=("key", "size"), recovered=("recovered", "mean"),
                    recovery_time_s=("recovery_time_s", "median"),
                    max_heading_error_deg=("max_heading_error_deg", "median"),
                    not_controllable=("controllable", lambda s: int((s == False).sum())))  # noqa: E712
        agg = agg.rename(columns={"recovered": "recovered_fraction", "recovery_time_s": "median_recovery_s",
                                  "max_heading_error_deg": "median_max_dev_deg"})
        lines.append("fault effect against the fault-free twin: recovered = |psi - psi_twin| < 0.5 deg to the end")
        lines.append(agg.to_string(float_format=lambda x: f"{x:.3g}"))
        if "ftmpc" in set(ok["controller"]) and set(BASELINES) & set(ok["controller"]):
            lost = losing_cells(df)
            if lost.empty:
                lines.append("cells where FTMPC is worse than a baseline: none")
            else:
                varied = [c for c in lost.columns if c in AXES and lost[c].nunique() > 1] or \
                    [c for c in lost.columns if c in AXES]
                cols = varied + ["baseline", "criterion", "ftmpc", "baseline_value", "controllable"]
                lines.append(f"cells where FTMPC is worse than a baseline ({len(lost)}; by > {LOSS_TOL_DEG} deg "
                             f"and > {LOSS_TOL_REL:.0%}, or not recovered where the baseline recovered):")
                lines.append(lost[cols].to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    lines.append(f"table: {result.table_path}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
