"""What a run was, recorded in its summary.json so that two runs can be told apart: the project's
version, the case file (and scenario file) with the SHA-256 of its content, each controller's
fault-information mode, and every FMU instance's effective parameters (each declared parameter's
value: the one the run set, else the FMU's declared start value).

Keys (:func:`run_record`)::

    "version":        {"package": "0.1.0", "git": "3241888-dirty" | null, "text": "auv-ftmpc-fmu 0.1.0 (git ...)"}
    "case_file":      {"path": ".../case1.toml", "sha256": "..."}
    "scenario_file":  {"path": ..., "sha256": ...} | null
    "fault_info":     {controller: "oracle" | "detect" | null}
    "parameters":     {controller: {instance: {"fmu": "FTMPC.fmu", "parameters": {name: value}}}}

(the run's faults are summary.json's ``faults``, the fault timeline as data, written by
:func:`cosim.studies.analysis.metrics.summarize` for every run, the Python API's included)

The git revision is ``git rev-parse --short HEAD`` of the repository the running ``cosim`` package
lies in (``-dirty`` when tracked files differ from it), None for an installed copy outside git.
"""
from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path
from typing import Any, Mapping, Optional

from cosim import ROOT

__all__ = ["project_version", "version_text", "file_record", "effective_parameters", "run_record",
           "PACKAGE"]

PACKAGE = "auv-ftmpc-fmu"


def _git(*args: str) -> Optional[str]:
    try:
        done = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def project_version() -> dict[str, Optional[str]]:
    """{"package": the installed distribution's version, "git": short revision (+ "-dirty") or None, "text"}."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        package = version(PACKAGE)
    except PackageNotFoundError:
        package = None
    revision = None
    top = _git("rev-parse", "--show-toplevel")
    if top is not None and Path(top).resolve() == ROOT.resolve():
        revision = _git("rev-parse", "--short", "HEAD")
        if revision is not None and _git("status", "--porcelain", "--untracked-files=no"):
            revision += "-dirty"
    text = f"{PACKAGE} {package or '(not installed)'}" + (f" (git {revision})" if revision else "")
    return {"package": package, "git": revision, "text": text}


def version_text() -> str:
    """``auv-ftmpc-fmu 0.1.0 (git 3241888-dirty)``: what ``--version`` prints."""
    return project_version()["text"]


def file_record(path: Optional[Path]) -> Optional[dict[str, str]]:
    """{"path": the absolute path, "sha256": of the file's bytes}; None for None."""
    if path is None:
        return None
    path = Path(path).resolve()
    return {"path": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}


def effective_parameters(system, described: Optional[dict] = None) -> dict[str, dict[str, Any]]:
    """{instance: {"fmu": file name, "parameters": {name: value}}} of a system: every parameter the
    FMU declares, at the value the run set or else its declared start value.

    ``described``: the cache {FMU path: {name: fmpy ModelVariable}} of :func:`cosim.engine.system.build_system`.
    """
    from cosim.hosting.variables import describe, start_value

    described = {} if described is None else described
    out = {}
    for f in system.fmus:
        path = Path(f.fmu)
        if path not in described:
            described[path] = describe(path)
        declared = {n: start_value(v) for n, v in described[path].items() if v.causality == "parameter"}
        declared.update(f.parameters)
        out[f.name] = {"fmu": path.name, "parameters": dict(sorted(declared.items()))}
    return out


def run_record(case, systems: Mapping[str, Any], described: Optional[dict] = None,
               controller_instance: str = "controller") -> dict[str, Any]:
    """The keys of the module doc for ``case`` run as ``systems`` ({controller: System})."""
    parameters = {c: effective_parameters(s, described) for c, s in systems.items()}
    fault_info = {c: p.get(controller_instance, {}).get("parameters", {}).get("fault_info")
                  for c, p in parameters.items()}
    scenario = getattr(case, "scenario", None)
    scenario_path = getattr(scenario, "path", None) if scenario is not None else None
    return {
        "version": project_version(),
        "case_file": file_record(case.path),
        "scenario_file": file_record(scenario_path) if scenario_path and Path(scenario_path).is_file() else None,
        "fault_info": fault_info,
        "parameters": parameters,
    }
