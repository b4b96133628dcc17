"""Any signals of a results folder, one panel per signal: ``python -m cosim.plot RESULTS_DIR SIGNAL ...``.

A results folder is what ``python -m cosim.master`` (or ``cosim.libcosim``) writes: ``<controller>.csv``
with ``time`` and ``<instance>.<variable>`` columns, the fault-free twins in ``twin/`` and
``summary.json``. Every controller's trace of a signal is drawn in the same panel in its case
colours and styles (:mod:`cosim.studies.figures.style`), its twin faintly dotted under it. A signal is
named as its column (``plant.psi``) or by the variable alone when one instance has it (``psi``).

Units come from the FMUs' model descriptions (fmpy's ``read_model_description``): the case file
recorded in summary.json names each instance's FMU; radians are drawn in degrees (``rad`` ->
``deg``, ``rad/s`` -> ``deg/s``), the house rule for plots. Without summary.json or its FMUs
the panels have no unit.
"""
from __future__ import annotations

import difflib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

__all__ = ["Results", "read_results_folder", "resolve_signals", "signal_units", "signals_figure", "SignalError"]

DEGREES = {"rad": ("deg", 180.0 / np.pi), "rad/s": ("deg/s", 180.0 / np.pi), "rad/s2": ("deg/s2", 180.0 / np.pi)}


class SignalError(ValueError):
    """A results folder that cannot be read, or a signal it does not have."""


@dataclass
class Results:
    """The traces of a results folder."""

    folder: Path
    runs: dict            # controller -> DataFrame
    twins: dict           # controller -> DataFrame (those that have one)
    summary: dict = field(default_factory=dict)

    @property
    def labels(self) -> dict[str, str]:
        ctrl = self.summary.get("controllers", {})
        return {n: ctrl.get(n, {}).get("label", n) for n in self.runs}

    @property
    def columns(self) -> list[str]:
        return list(dict.fromkeys(c for df in self.runs.values() for c in df.columns if c != "time"))


def read_results_folder(folder: Path) -> Results:
    """Read every ``<controller>.csv`` (in summary.json's order when it has one), ``twin/*.csv`` and summary.json."""
    import pandas as pd

    folder = Path(folder)
    if not folder.is_dir():
        raise SignalError(f"{folder} is not a results folder (no such directory)")
    summary = {}
    if (folder / "summary.json").is_file():
        try:
            summary = json.loads((folder / "summary.json").read_text())
        except (OSError, ValueError) as exc:
            raise SignalError(f"{folder / 'summary.json'}: cannot be read: {exc}") from None
    files = {p.stem: p for p in sorted(folder.glob("*.csv"))}
    order = [n for n in summary.get("controllers", {}) if n in files] + [n for n in files
                                                                         if n not in summary.get("controllers", {})]
    if not order:
        raise SignalError(f"{folder} has no <controller>.csv: not a results folder of python -m cosim.master")
    runs, twins = {}, {}
    for name in order:
        try:
            runs[name] = pd.read_csv(files[name])
        except Exception as exc:  # noqa: BLE001 - pandas raises many kinds; one line
            raise SignalError(f"{files[name]}: cannot be read as CSV ({type(exc).__name__}: {exc})") from None
        if "time" not in runs[name].columns:
            raise SignalError(f"{files[name]} has no 'time' column: not a results CSV of python -m cosim.master")
        twin = folder / "twin" / f"{name}.csv"
        if twin.is_file():
            twins[name] = pd.read_csv(twin)
    return Results(folder, runs, twins, summary)


def resolve_signals(results: Results, names: Sequence[str]) -> list[str]:
    """Column names for ``names`` (a column, or a variable one instance has); SignalError naming the
    unknown ones with the closest columns."""
    columns = results.columns
    out, problems = [], []
    for name in names:
        if name in columns:
            out.append(name)
            continue
        by_variable = [c for c in columns if c.split(".", 1)[-1] == name]
        if len(by_variable) == 1:
            out.append(by_variable[0])
        elif by_variable:
            problems.append(f"{name!r} is ambiguous: {', '.join(by_variable)}")
        else:
            near = difflib.get_close_matches(name, columns, n=4, cutoff=0.5) or \
                difflib.get_close_matches(name, [c.split(".", 1)[-1] for c in columns], n=4, cutoff=0.5)
            problems.append(f"no signal {name!r}" + (f" (did you mean {', '.join(near)}?)" if near else ""))
    if problems:
        raise SignalError(f"{results.folder}: " + "; ".join(problems) +
                          f". Its signals: {', '.join(columns[:12])}{', ...' if len(columns) > 12 else ''}")
    return out


def _fmu_paths(results: Results) -> dict[tuple[str, str], Path]:
    """{(controller, instance): FMU file} from the case file summary.json names; {} when it cannot be had."""
    from cosim.config.case import CONTROLLER_INSTANCE, load_case, resolve_fmu
    from cosim.config.errors import ConfigError

    case_file = (results.summary.get("case_file") or {}).get("path") or results.summary.get("case")
    if not case_file:
        return {}
    try:
        case = load_case(case_file)
    except (ConfigError, OSError):
        return {}
    out = {}
    for c in results.runs:
        for inst, spec in case.fmus.items():
            fmu = case.controllers[c].fmu if inst == CONTROLLER_INSTANCE and c in case.controllers else spec["fmu"]
            if fmu is not None:
                out[(c, inst)] = Path(resolve_fmu(fmu, case.path))
    return out


def signal_units(results: Results, signals: Sequence[str]) -> dict[str, Optional[str]]:
    """{signal: its unit as the FMU declares it (the variable's, else its declared type's), or None}."""
    from cosim.hosting.variables import describe

    paths = _fmu_paths(results)
    cache: dict[Path, dict] = {}
    units: dict[str, Optional[str]] = {}
    for sig in signals:
        inst, _, var = sig.partition(".")
        unit = None
        for (c, i), path in paths.items():
            if i != inst or not path.is_file():
                continue
            if path not in cache:
                try:
                    cache[path] = describe(path)
                except Exception:  # noqa: BLE001 - an unreadable FMU: no unit, not a failure
                    cache[path] = {}
            v = cache[path].get(var)
            if v is not None:
                unit = getattr(v, "unit", None) or getattr(getattr(v, "declaredType", None), "unit", None)
                break
        units[sig] = unit
    return units


def signals_figure(results: Results, signals: Sequence[str], units: Optional[Mapping[str, Optional[str]]] = None,
                   title: Optional[str] = None):
    """A matplotlib Figure with one panel per signal, every controller in it, twins faint."""
    from cosim.studies.figures.style import TWIN_STYLE, balanced_wrap, controller_styles, draw_order
    import matplotlib
    if not matplotlib.get_backend().lower().startswith(("qt", "tk", "gtk", "wx", "macosx")):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = units or {}
    styles = controller_styles(list(results.runs))
    labels = results.labels
    fig, axes = plt.subplots(len(signals), 1, figsize=(7.2, 1.2 + 2.2 * len(signals)), sharex=True,
                             layout="constrained", squeeze=False)
    fault_t = results.summary.get("fault_time_s")
    for ax, sig in zip(axes[:, 0], signals):
        unit = units.get(sig)
        shown, scale = DEGREES.get(unit, (unit, 1.0)) if unit else (None, 1.0)
        for name in draw_order(list(results.runs)):
            twin = results.twins.get(name)
            if twin is not None and sig in twin.columns:
                ax.plot(twin["time"], twin[sig].to_numpy(float) * scale, color=styles[name]["color"], zorder=2,
                        **TWIN_STYLE)
        for name in draw_order(list(results.runs)):
            df = results.runs[name]
            if sig in df.columns:
                ax.plot(df["time"], df[sig].to_numpy(float) * scale, label=labels.get(name, name), **styles[name])
        if fault_t is not None:
            ax.axvline(fault_t, color="0.3", linestyle="--", linewidth=1.0, zorder=1, label=f"fault (t = {fault_t:g} s)")
        ax.set_ylabel(f"{sig} [{shown}]" if shown else sig)
        ax.grid(True, alpha=0.3)
        if ax is not axes[0, 0]:
            continue   # one legend, on the first panel: the styles are the same in every panel
        handles, names = ax.get_legend_handles_labels()
        if results.twins:
            from matplotlib.lines import Line2D
            handles.append(Line2D([], [], color="0.4", **TWIN_STYLE))
            names.append("fault-free twin")
        ax.legend(handles, names, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7.5)
    axes[-1, 0].set_xlabel("t [s]")
    head = title if title is not None else f"{results.summary.get('case', results.folder.name)}: {', '.join(signals)}"
    fig.suptitle(balanced_wrap(head, 90), fontsize=9)
    return fig
