"""Reference results in the layout of the FMI Cross-Check repository, so any FMI tool can check our FMUs.

For each FMU, :func:`write_crosscheck` writes, in ``<out>/fmus/2.0/cs/<platform>/<tool>/<version>/<model>/``
(the layout of https://github.com/modelica/fmi-cross-check, ``fmus/`` branch of it)::

    <model>.fmu        the FMU as built
    <model>_in.csv     inputs: "time" and every input the case connects, one row per communication point
    <model>_ref.csv    reference outputs: "time" and every numeric output (wall-clock ones excluded)
    <model>_ref.opt    StartTime, StopTime, StepSize, RelTol
    README.md          what the files are, how they were made, the tolerance

``<tool>/<version>`` is the exporting tool the FMU names (``generationTool``: PythonFMU 0.7.0),
``<platform>`` ``linux64``. Every other input and every parameter keeps its start value (the
cross-check rules give the importer no parameter file).

How the files are made: the inputs are the signals the FMU receives in a closed-loop run of one
of the paper's cases (:data:`SOURCES`; faults off, cut to :data:`STOP_TIME`), sampled at every
communication point; the reference outputs come from a run of the FMU *alone*, with its default
parameters and those inputs, through our host (:class:`cosim.hosting.instance.FmuInstance`):
setupExperiment, enterInitializationMode, the inputs at t = 0, exitInitializationMode, then for
n = 0 .. N-1 the inputs at t_n = n*h and doStep(t_n, h). That is what a fixed-step importer
does with ``StepSize`` = h and the input file (FMPy's ``simulate_fmu`` does exactly this).

Tolerance (:func:`compare`): a tool passes when every sample of every reference signal is within
``RelTol * (1 + max |y_ref|)`` of the reference (``RelTol`` from the options file, 1e-6): the
FMUs are deterministic fixed-step co-simulation slaves, so an importer that applies the inputs
as above reproduces them to rounding. The Cross-Check repository's own, looser criterion (FMPy's
band of 10 % of a signal's range, at most 10 % of samples outside) is checked too.
"""
from __future__ import annotations

import math
import shutil
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from cosim.config.controllers import OURS, REGISTRY

__all__ = ["SOURCES", "STOP_TIME", "REL_TOL", "model_dir", "write_crosscheck", "read_csv", "compare",
           "check_with_fmpy"]

STOP_TIME = 10.0
"""[s] of every reference run (1001 samples at the cases' 0.01 s step: each CSV well below 1 MB)."""
REL_TOL = 1e-6
"""Written as RelTol into every ``_ref.opt``; the tolerance :func:`compare` applies."""
FMI_VERSION, FMI_TYPE, PLATFORM = "2.0", "cs", "linux64"
WALL_CLOCK_OUTPUTS = frozenset({"solve_time"})
"""Outputs that measure the host's clock: no reference exists for them."""
MAX_CSV_BYTES = 1_000_000
"""The Cross-Check rules' limit on every CSV."""


@dataclass(frozen=True)
class Source:
    """Where an FMU's input signals come from: instance ``instance`` of ``case`` run with ``controller``."""

    case: str
    controller: str
    instance: str
    fmu: Optional[str] = None
    """the FMU in ``instance`` instead of the case's (the native plant runs in the plant's place)"""


SOURCES = {
    "AUVPlant": Source("case1", OURS, "plant"),
    **{c.fmu: Source(c.reference_case, c.name, "controller") for c in REGISTRY.values() if c.reference_case},
    "Guidance": Source("case3", "bftc", "guidance"),
    "AUVPlantNative": Source("case1", OURS, "plant", fmu="AUVPlantNative"),   # written when it is built
}
"""FMU -> the shipped run whose trace is its cross-check reference (a controller's: the registry's
``reference_case``)."""


def _tool(md) -> tuple[str, str]:
    """(tool, version) from the FMU's generationTool, e.g. ("PythonFMU", "0.7.0")."""
    text = (md.generationTool or "unknown").strip()
    tool, _, version = text.rpartition(" ")
    return (tool or text).replace(" ", "_"), (version if tool else "unknown")


def model_dir(out: Path, fmu: Path) -> Path:
    """``<out>/fmus/2.0/cs/linux64/<tool>/<version>/<model>`` for ``fmu``."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    tool, version = _tool(md)
    return Path(out) / "fmus" / FMI_VERSION / FMI_TYPE / PLATFORM / tool / version / Path(fmu).stem


def _format(value: Any) -> str:
    if isinstance(value, (bool,)) or type(value).__name__ == "bool_":
        return "1" if value else "0"
    if isinstance(value, int):
        return str(value)
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"non-finite value {value!r}: not allowed in a cross-check CSV")
    return repr(value)


def _write_csv(path: Path, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    lines = [",".join(f'"{c}"' for c in columns)]
    lines += [",".join(_format(v) for v in row) for row in rows]
    text = "\n".join(lines) + "\n"
    if len(text.encode()) > MAX_CSV_BYTES:
        raise ValueError(f"{path.name} would be {len(text.encode())} bytes, above the Cross-Check rules' 1 MB")
    path.write_text(text)


def read_csv(path: Path | str):
    """A cross-check CSV as a NumPy structured array (as FMPy and the Cross-Check tooling read it)."""
    import numpy as np

    return np.genfromtxt(str(path), delimiter=",", names=True, deletechars="")


def _closed_loop(source: Source, stop_time: float):
    """The system of ``source`` (faults off, cut to ``stop_time``) and its DataFrame from our master."""
    from cosim.config.case import load_case
    from cosim.engine.loop import run_system
    from cosim.engine.system import build_system

    case = replace(load_case(source.case), scenario=None, stop_time=stop_time)
    if source.fmu is not None:
        case = replace(case, fmus={**case.fmus, source.instance: {**case.fmus[source.instance], "fmu": source.fmu}})
    system = build_system(case, source.controller)
    return system, run_system(system)


def _reference_run(fmu: Path, inputs: Mapping[str, Sequence[float]], outputs: Sequence[str], step: float,
                   n_steps: int) -> list[list[Any]]:
    """Rows (time, outputs...) of ``fmu`` alone, default parameters, driven by ``inputs`` (see the module doc)."""
    from cosim.hosting.instance import FmuInstance

    names = list(inputs)
    rows = []
    with FmuInstance(fmu, Path(fmu).stem) as inst:
        inst.setup_experiment(0.0, n_steps * step)
        inst.enter_initialization()
        inst.set({k: inputs[k][0] for k in names})
        inst.exit_initialization()
        values = inst.get(outputs)
        rows.append([0.0] + [values[o] for o in outputs])
        for n in range(n_steps):
            inst.set({k: inputs[k][n] for k in names})
            inst.do_step(n * step, step)
            values = inst.get(outputs)
            rows.append([(n + 1) * step] + [values[o] for o in outputs])
    return rows


def _readme(model: str, fmu: Path, source: Source, inputs: Sequence[str], outputs: Sequence[str],
            unset: Sequence[str], step: float, stop_time: float, tool: tuple[str, str]) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        ours = version("auv-ftmpc-fmu")
    except PackageNotFoundError:
        ours = "unknown"
    return f"""# {model}

{model}.fmu from auv-ftmpc-fmu {ours} (FMI {FMI_VERSION} co-simulation, exported with {tool[0]} {tool[1]},
{PLATFORM}). It runs Python code in the importer's process: the host needs CPython with numpy, scipy
and casadi (see docs/hosting.md of the project).

## Experiment

StartTime 0 s, StopTime {stop_time:g} s, fixed communication step {step:g} s ({model}_ref.opt). All
parameters keep their start values.

## Inputs ({model}_in.csv)

{', '.join(inputs)}, sampled at every communication point: the signals {model} receives in the
closed-loop run of the project's `{source.case}` with controller `{source.controller}` (faults off), cut
to {stop_time:g} s. Apply the value at t_n before the step from t_n (and the value at 0 during
initialisation); no interpolation is needed. Inputs not in the file keep their start values:
{', '.join(unset) or 'none'}.

## Reference ({model}_ref.csv)

{', '.join(outputs)} at every communication point, t = 0 included, from a run of {model}.fmu alone
with the inputs above (setupExperiment, enterInitializationMode, inputs at 0,
exitInitializationMode, then inputs at t_n and doStep(t_n, {step:g}) for every n). Omitted:
{', '.join(sorted(WALL_CLOCK_OUTPUTS & set(_all_outputs(fmu)))) or 'none'} (wall-clock time of the host).

## Tolerance

Every sample within RelTol * (1 + max |y_ref|) of the reference, RelTol = {REL_TOL:g}: the FMU is
deterministic, so a fixed-step importer reproduces it to rounding. The Cross-Check's band criterion
(FMPy's `validate_result`) is far looser and passes too.
"""


def _all_outputs(fmu: Path) -> list[str]:
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    return [v.name for v in md.modelVariables if v.causality == "output"]


def write_crosscheck(out: Path | str, names: Optional[Sequence[str]] = None, *, stop_time: float = STOP_TIME,
                     say=None) -> dict[str, Path]:
    """Write the cross-check files of the named FMUs (all of :data:`SOURCES` by default) under ``out``;
    return {model: its folder}. The FMUs must be built (``cosim.fmus.builder.ensure_built``)."""
    from fmpy import read_model_description


    if names is None:   # every FMU that is built (the native plant needs a C compiler)
        from cosim.fmus.builder import FMUS
        names = [n for n in SOURCES if n not in FMUS or FMUS[n].path.exists()]
    names = list(names)
    unknown = [n for n in names if n not in SOURCES]
    if unknown:
        raise ValueError(f"no cross-check source for {unknown}; known: {', '.join(SOURCES)}")
    say = say or (lambda text: None)
    runs: dict[tuple, Any] = {}
    written = {}
    for name in names:
        source = SOURCES[name]
        key = (source.case, source.controller, source.fmu)
        if key not in runs:
            say(f"closed loop {source.case} [{source.controller}] for the input signals ({stop_time:g} s)")
            runs[key] = _closed_loop(source, stop_time)
        system, df = runs[key]
        fmu = Path(system.fmu(source.instance).fmu)
        assert fmu.stem == name, (fmu, name)
        md = read_model_description(str(fmu), validate=False)
        connected = {c.dst_var: f"{c.src}.{c.src_var}" for c in system.connections if c.dst == source.instance}
        inputs = [v.name for v in md.modelVariables if v.causality == "input" and v.name in connected
                  and v.type == "Real"]
        unset = [v.name for v in md.modelVariables if v.causality == "input" and v.name not in inputs]
        outputs = [v.name for v in md.modelVariables if v.causality == "output"
                   and v.type in ("Real", "Integer", "Boolean") and v.name not in WALL_CLOCK_OUTPUTS]
        step, n_steps = system.step, system.n_steps
        signals = {k: [float(x) for x in df[connected[k]]] for k in inputs}
        say(f"reference run of {name} alone")
        rows = _reference_run(fmu, signals, outputs, step, n_steps)
        folder = model_dir(Path(out), fmu)
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(fmu, folder / f"{name}.fmu")
        _write_csv(folder / f"{name}_in.csv", ["time", *inputs],
                   [[n * step] + [signals[k][n] for k in inputs] for n in range(n_steps + 1)])
        _write_csv(folder / f"{name}_ref.csv", ["time", *outputs], rows)
        (folder / f"{name}_ref.opt").write_text(
            f"StartTime, 0.0\nStopTime, {n_steps * step!r}\nStepSize, {step!r}\nRelTol, {REL_TOL!r}\n")
        (folder / "README.md").write_text(_readme(name, fmu, source, inputs, outputs, unset, step,
                                                  n_steps * step, _tool(md)))
        written[name] = folder
    return written


def compare(result, reference, rel_tol: float = REL_TOL) -> list[str]:
    """Problems of ``result`` against ``reference`` (structured arrays, "time" first): an empty list passes.

    Same time grid; every reference signal present; every sample within ``rel_tol * (1 + max |y_ref|)``.
    """
    import numpy as np

    problems = []
    t, t_ref = np.asarray(result["time"], float), np.asarray(reference["time"], float)
    if t.shape != t_ref.shape or np.max(np.abs(t - t_ref)) > 1e-9 * max(1.0, float(t_ref[-1])):
        return [f"time grid differs: {t.size} samples to {t[-1]:g} s, reference {t_ref.size} to {t_ref[-1]:g} s"]
    for name in reference.dtype.names[1:]:
        if name not in result.dtype.names:
            problems.append(f"{name}: missing from the result")
            continue
        y, y_ref = np.asarray(result[name], float), np.asarray(reference[name], float)
        tol = rel_tol * (1.0 + float(np.max(np.abs(y_ref))))
        err = np.abs(y - y_ref)
        if not np.all(err <= tol):
            i = int(np.argmax(err))
            problems.append(f"{name}: {int(np.sum(err > tol))} sample(s) off by more than {tol:.3g}, "
                            f"worst {err[i]:.3g} at t = {t_ref[i]:g} s")
    return problems


def check_with_fmpy(folder: Path | str) -> tuple[list[str], Optional[str]]:
    """Simulate ``<model>.fmu`` in ``folder`` with ``fmpy.simulate_fmu`` from its input and options files, as
    a tool vendor would; return (problems by :func:`compare`, problem by the Cross-Check's band rule or None)."""
    import numpy as np
    from fmpy import simulate_fmu
    from fmpy.util import read_ref_opt_file

    folder = Path(folder)
    model = folder.name
    opts = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    reference = read_csv(folder / f"{model}_ref.csv")
    inputs = read_csv(folder / f"{model}_in.csv")
    result = simulate_fmu(str(folder / f"{model}.fmu"), start_time=opts["StartTime"], stop_time=opts["StopTime"],
                          step_size=opts["StepSize"], output_interval=opts["StepSize"], input=inputs,
                          output=list(reference.dtype.names[1:]))
    result = np.asarray(result)
    problems = compare(result, reference, rel_tol=opts["RelTol"])
    return problems, _band_rule(result, reference, opts["StartTime"], opts["StopTime"])


def _band_rule(result, reference, t_start: float, t_stop: float) -> Optional[str]:
    """The Cross-Check's criterion (as FMPy's ``cross_check.validate_result``): at most 10 % of the samples of
    any signal outside a band of 10 % of the reference's range around it (FMPy's ``validate_signal``)."""
    import numpy as np
    from fmpy.util import validate_signal

    t = np.asarray(result["time"], float)
    for name in reference.dtype.names[1:]:
        y = np.asarray(result[name], float)
        _, _, _, outliers = validate_signal(t=t, y=y, t_ref=np.array(reference["time"], float),
                                            y_ref=np.asarray(reference[name], float))
        if np.sum(outliers) / float(len(outliers)) > 0.1:
            return f"more than 10 % of the samples of {name} outside the band"
    return None

