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
    alpha_deg = {start = -30, stop = 30, num = 7}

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
    alpha_deg          stuck angle [deg] for rudder_stuck            (default: the base case's)
    fault_time         [s]                                           (default: the base case's)
    effectiveness      in [0, 1] for the T*_effectiveness faults     (default 0: dead)
    disturbance_scale  factor on the plant's dist_*_amp              (default 1; the controllers'
                       d_bar_* stay those of the base case: they are the design bound)

Axes that do not apply to a run's fault type are dropped from it (set to None), so e.g. a grid
of alpha x fault_type does not repeat the thruster runs once per alpha.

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
from typing import Any, Iterable, Mapping, Optional, Sequence

from cosim import COSIM_DIR
from cosim.config.case import CONTROLLER_INSTANCE, Case, ControllerConfig, load_case
from cosim.config.errors import CaseError, ScenarioError
from cosim.config.scenario import parse_scenario
from cosim.engine.system import System, build_system

__all__ = ["SweepError", "Spec", "load_spec", "expand", "make_system", "run_point", "run_sweep", "FmuFiles",
           "load_results", "SWEEPS_DIR", "main"]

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
AXES = ("controller", "fault_info", "fault_type", "alpha_deg", "fault_time", "effectiveness", "disturbance_scale")
_NUMERIC = ("alpha_deg", "fault_time", "effectiveness", "disturbance_scale")
_TOP_KEYS = {"description", "base_case", "stop_time", "coupling", "fixed", "grid", "random"}
_TIMING = ("solve_time_mean_ms", "solve_time_median_ms", "solve_time_p99_ms")
"""Metrics that are wall-clock measurements (differ between any two runs)."""
RESULT_COLUMNS = ("key", "ok", "error", *AXES, "recovered", "recovery_time_s", "max_heading_error_deg",
                  "steady_offset_deg", "max_position_deviation_m", "controllable", "not_controllable_samples")
"""``recovered``, ``recovery_time_s``, ``max_heading_error_deg`` (max |psi - psi_twin|), ``steady_offset_deg`` and
``max_position_deviation_m`` are the run's fault effect against its fault-free twin
(:func:`cosim.studies.metrics.fault_effect`); ``controllable`` is None for a controller it does not apply to."""


class SweepError(ValueError):
    """A sweep spec is malformed."""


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


def _fault_components(fault_type: str) -> list[str]:
    if fault_type == "none":
        return []
    parts = [p.strip() for p in str(fault_type).split("+")]
    bad = [p for p in parts if p not in FAULT_COMPONENTS]
    if bad or not parts:
        raise SweepError(f"fault_type {fault_type!r}: unknown part(s) {bad}; use 'none' or "
                         f"{', '.join(FAULT_COMPONENTS)} joined by '+'")
    return parts


def _check_value(axis: str, value: Any, where: str) -> Any:
    if axis == "controller":
        if value not in CONTROLLERS:
            raise SweepError(f"{where}: controller {value!r} is not one of {', '.join(CONTROLLERS)}")
    elif axis == "fault_info":
        if value not in FAULT_INFO:
            raise SweepError(f"{where}: fault_info {value!r} is not one of {', '.join(FAULT_INFO)}")
    elif axis == "fault_type":
        if not isinstance(value, str):
            raise SweepError(f"{where}: fault_type must be a string, not {value!r}")
        _fault_components(value)
    elif axis in _NUMERIC:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SweepError(f"{where}: {axis} = {value!r} must be a finite number")
        if axis in ("fault_time", "disturbance_scale") and value < 0:
            raise SweepError(f"{where}: {axis} = {value!r} must be >= 0")
        value = float(value)
    return value


def _axis_values(axis: str, raw: Any, where: str) -> list:
    if isinstance(raw, dict):
        if set(raw) != {"start", "stop", "num"}:
            raise SweepError(f"{where}: a range is {{start = .., stop = .., num = ..}}, got keys {sorted(raw)}")
        num = raw["num"]
        if not isinstance(num, int) or isinstance(num, bool) or num < 1:
            raise SweepError(f"{where}: num = {num!r} must be an integer >= 1")
        a, b = float(raw["start"]), float(raw["stop"])
        raw = [a + (b - a) * i / (num - 1) for i in range(num)] if num > 1 else [a]
    if not isinstance(raw, list) or not raw:
        raise SweepError(f"{where}: must be a non-empty list of values (or a range {{start, stop, num}})")
    return [_check_value(axis, v, where) for v in raw]


def load_spec(path: str | Path) -> Spec:
    """Read and check a spec; ``path`` is a file or the name of one in ``cosim/sweeps``."""
    import tomllib

    path = Path(path)
    if not path.exists() and (SWEEPS_DIR / f"{path}.toml").exists():
        path = SWEEPS_DIR / f"{path}.toml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in SWEEPS_DIR.glob("*.toml")))
        raise SweepError(f"sweep spec {path} does not exist (specs in cosim/sweeps: {known})")
    where = path.name
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{where}: not valid TOML: {exc}") from None
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise SweepError(f"{where}: unknown key(s) {unknown}; allowed: {', '.join(sorted(_TOP_KEYS))}")
    if "base_case" not in data or not isinstance(data["base_case"], str):
        raise SweepError(f"{where}: 'base_case' (a case name or a path to a case .toml) is required")
    base = data["base_case"]
    rel = (path.parent / base)
    try:
        case = load_case(rel if base.endswith(".toml") and rel.exists() else base)
    except (CaseError, ScenarioError) as exc:
        raise SweepError(f"{where}: base_case {base!r}: {exc}") from None
    stop = data.get("stop_time", case.stop_time)
    if isinstance(stop, bool) or not isinstance(stop, (int, float)) or not stop > 0:
        raise SweepError(f"{where}: stop_time = {stop!r} must be a number > 0")
    n = round(stop / case.step)
    if abs(n * case.step - stop) > 1e-9 * max(1.0, stop):
        raise SweepError(f"{where}: stop_time {stop} s is not a whole number of the case's steps ({case.step} s)")
    coupling = data.get("coupling", case.coupling)
    from cosim.config.case import COUPLINGS
    if coupling not in COUPLINGS:
        raise SweepError(f"{where}: coupling {coupling!r} is not one of {', '.join(COUPLINGS)}")

    def table(key):
        value = data.get(key, {})
        if not isinstance(value, dict):
            raise SweepError(f"{where}: [{key}] must be a table")
        return value

    fixed = {}
    for axis, value in table("fixed").items():
        if axis not in AXES:
            raise SweepError(f"{where}: [fixed]: unknown axis {axis!r}; axes: {', '.join(AXES)}")
        fixed[axis] = _check_value(axis, value, f"{where}: [fixed] {axis}")
    grid = {}
    for axis, values in table("grid").items():
        if axis not in AXES:
            raise SweepError(f"{where}: [grid]: unknown axis {axis!r}; axes: {', '.join(AXES)}")
        grid[axis] = _axis_values(axis, values, f"{where}: [grid] {axis}")
    rnd = dict(table("random"))
    random = {}
    if rnd:
        n_draws, seed = rnd.pop("n", None), rnd.pop("seed", 0)
        if not isinstance(n_draws, int) or isinstance(n_draws, bool) or n_draws < 1:
            raise SweepError(f"{where}: [random] needs n = <number of draws >= 1>")
        if not isinstance(seed, int) or isinstance(seed, bool):
            raise SweepError(f"{where}: [random] seed = {seed!r} must be an integer")
        axes = {}
        for axis, dist in rnd.items():
            at = f"{where}: [random] {axis}"
            if axis not in AXES:
                raise SweepError(f"{at}: unknown axis; axes: {', '.join(AXES)}")
            if axis in grid:
                raise SweepError(f"{at}: the axis is also in [grid]")
            if isinstance(dist, dict):
                if set(dist) != {"min", "max"} or axis not in _NUMERIC:
                    raise SweepError(f"{at}: a numeric axis is drawn from {{min = .., max = ..}}; "
                                     f"any axis from a list of choices")
                lo, hi = (_check_value(axis, dist[k], at) for k in ("min", "max"))
                if lo > hi:
                    raise SweepError(f"{at}: min {lo} > max {hi}")
                axes[axis] = ("uniform", lo, hi)
            else:
                axes[axis] = ("choice", _axis_values(axis, dist, at))
        random = {"n": n_draws, "seed": seed, "axes": axes}
    overlap = sorted(set(fixed) & (set(grid) | set(random.get("axes", {}))))
    if overlap:
        raise SweepError(f"{where}: axis(es) {overlap} are both fixed and varied")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SweepError(f"{where}: 'description' must be a string")
    return Spec(path, description, case, float(stop), coupling, fixed, grid, random)


def _base_defaults(case: Case) -> dict[str, Any]:
    """The axis values the base case itself has."""
    from cosim.studies import metrics
    ctrl_params = case.fmus.get(CONTROLLER_INSTANCE, {}).get("parameters", {})
    d: dict[str, Any] = {"controller": "ftmpc", "fault_info": ctrl_params.get("fault_info", "detect"),
                         "fault_type": "none", "alpha_deg": None, "fault_time": metrics.fault_time(case),
                         "effectiveness": 0.0, "disturbance_scale": 1.0}
    if case.scenario is not None:
        angles = [e.value for e in case.scenario.events if e.model == "plant"
                  and e.variable == "rudder_stuck_angle" and e.action == "override"]
        if case.scenario.first_time("plant", "rudder_stuck", True) is not None:
            d["fault_type"] = "rudder_stuck"
        if angles:
            d["alpha_deg"] = round(math.degrees(float(angles[0])), 9)
    return d


def _normalise(spec: Spec, point: Mapping[str, Any]) -> dict[str, Any]:
    """A run's parameters, complete, with the axes its fault type does not use set to None."""
    p = dict(point)
    parts = _fault_components(p["fault_type"])
    if "rudder_stuck" not in parts:
        p["alpha_deg"] = None
    elif p["alpha_deg"] is None:
        raise SweepError(f"{spec.name}: fault_type {p['fault_type']!r} needs alpha_deg (the base case has none)")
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
    run.update({k: p[k] for k in AXES})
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
def _scenario_events(run: Mapping[str, Any]) -> list[dict[str, Any]]:
    t = run["fault_time"]
    events = []
    for part in _fault_components(run["fault_type"]):
        if part == "rudder_stuck":
            a = math.radians(run["alpha_deg"])
            events += [{"time": t, "model": "plant", "variable": "rudder_stuck_angle", "value": a},
                       {"time": t, "model": "plant", "variable": "rudder_stuck", "value": True},
                       {"time": t, "model": CONTROLLER_INSTANCE, "variable": "fault_rudder_angle", "value": a},
                       {"time": t, "model": CONTROLLER_INSTANCE, "variable": "fault_rudder_stuck", "value": True}]
        elif part == "rudder_stuck_at_current":
            events += [{"time": t, "model": "plant", "variable": "rudder_stuck_at_current", "value": True},
                       {"time": t, "model": CONTROLLER_INSTANCE, "variable": "fault_rudder_stuck_at_current",
                        "value": True}]
        else:
            e = run["effectiveness"]
            events += [{"time": t, "model": "plant", "variable": part, "value": e},
                       {"time": t, "model": CONTROLLER_INSTANCE, "variable": f"fault_{part}", "value": e}]
    return events


def make_case(case: Case, run: Mapping[str, Any]) -> Case:
    """The base case with the run's stop time, disturbance scale, fault scenario and controller."""
    fmus = copy.deepcopy(case.fmus)
    scale = run["disturbance_scale"]
    plant = fmus.get("plant", {}).get("parameters", {})
    for ch in ("X", "Y", "N"):
        if f"dist_{ch}_amp" in plant:
            plant[f"dist_{ch}_amp"] = float(plant[f"dist_{ch}_amp"]) * scale
    events = _scenario_events(run)
    description = f"sweep run: {run['fault_type']} at {run['fault_time']} s"
    scenario = (parse_scenario({"description": description, "defaults": {"action": "override"}, "events": events,
                                "end": run["stop_time"]}, None) if events else None)
    controllers = dict(case.controllers)
    name = run["controller"]
    if name not in controllers:
        controllers[name] = CONTROLLERS[name]
    return replace(case, fmus=fmus, scenario=scenario, stop_time=float(run["stop_time"]),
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


def _dask_task(run, system, fault_t, plugin_name, keep_trace):
    """What each Dask task executes: find the worker's FMU copies, then :func:`run_point`."""
    try:
        fmu_dir = _worker_fmu_dir(plugin_name)
    except Exception as exc:  # noqa: BLE001
        return {**run, "ok": False, "error": f"{type(exc).__name__}: {exc}", "metrics": {}, "elapsed_s": 0.0}
    return run_point(run, system, fault_t, fmu_dir, keep_trace)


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
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, allow_nan=False, default=str) + "\n")
    os.replace(tmp, path)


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
        tmp = out_dir / "traces" / f".{record['key']}.csv.tmp"
        trace.to_csv(tmp, index=False)
        os.replace(tmp, out_dir / "traces" / f"{record['key']}.csv")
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
        path = out_dir / "results.parquet"
        tmp = out_dir / ".results.parquet.tmp"
        df.to_parquet(tmp, index=False)
    except ImportError:
        path = out_dir / "results.csv"
        tmp = out_dir / ".results.csv.tmp"
        df.to_csv(tmp, index=False)
    os.replace(tmp, path)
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


def run_sweep(spec: Spec | str | Path, out_dir: Optional[Path | str] = None, *, client=None,
              scheduler: Optional[str] = None, n_workers: Optional[int] = None, keep_traces: bool = False,
              plots: bool = True, progress: bool = True, retry_failed: bool = True,
              runs: Optional[list[dict[str, Any]]] = None, on_message=None) -> SweepResult:
    """Run (or resume) a sweep; return its table. ``client``: an existing ``distributed.Client``
    (else one is made: on ``scheduler`` if given, otherwise on a new LocalCluster of ``n_workers``
    single-threaded worker processes, default one per core). ``runs``: a subset of ``expand(spec)``."""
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
                    client = own_client = Client(scheduler)
                else:
                    own_cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1,
                                               processes=True, dashboard_address=None)
                    client = own_client = Client(own_cluster)
            client.register_plugin(plugin)
            n_workers_used = len(client.scheduler_info().get("workers", {}))
            start = time.perf_counter()
            futures = [client.submit(_dask_task, r, *systems[r["key"]], plugin.name, keep_traces,
                                     key=f"sweep-run-{r['key']}-{plugin.digest}", pure=False) for r in todo]
            from distributed import as_completed
            bar = None
            if progress:
                from tqdm import tqdm
                bar = tqdm(total=len(runs), initial=len(done), desc=f"sweep {spec.name}", unit="run", file=sys.stderr)
            try:
                for fut in as_completed(futures):
                    try:
                        record = fut.result()
                    except Exception as exc:  # noqa: BLE001 - the task itself died (e.g. the worker was lost)
                        run = todo[futures.index(fut)]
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
                                       "arguments, 130 interrupted (finished runs are kept; rerun to resume).")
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
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        spec = load_spec(args.spec)
        runs = expand(spec)
    except (SweepError, CaseError, ScenarioError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print("error: --workers must be >= 1", file=sys.stderr)
        return 2
    out_dir = args.out if args.out is not None else Path("results") / "sweeps" / spec.name
    if args.dry_run:
        for r in runs:
            rec = _load_record(out_dir, r["key"])
            state = "-" if rec is None else ("done" if rec.get("ok") else "failed")
            print(r["key"], state, " ".join(f"{k}={r[k]}" for k in AXES if r[k] is not None))
        print(f"{len(runs)} runs", file=sys.stderr)
        return 0
    try:
        result = run_sweep(spec, out_dir, scheduler=args.scheduler, n_workers=args.workers,
                           keep_traces=args.keep_traces, plots=not args.no_plots,
                           progress=not args.quiet and sys.stderr.isatty(), retry_failed=not args.no_retry_failed,
                           runs=runs)
    except KeyboardInterrupt:
        print("interrupted; finished runs are stored, rerun the same command to resume", file=sys.stderr)
        return 130
    if not args.quiet:
        print(summary_text(result))
    return 1 if result.failed else 0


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
    lines.append(f"table: {result.table_path}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
