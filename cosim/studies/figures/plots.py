"""The paper's figures from the master's results (matplotlib, Agg backend), all controllers on one figure.

Files (paper figure numbers per case come from the case's ``[figures]`` table):

* ``trajectory.png``  y vs x with the guidance reference (Fig. 4a / 7a / 10a);
* ``heading.png``     psi [deg] vs time with psi_ref (Fig. 4b / 7b / 10b) and, when the fault-free
  twins were run, a second panel with the fault effect psi - psi_twin per controller (the
  plain difference, so a run that spins shows how far; the ``fault_effect`` of summary.json,
  on the smallest signed angle: its max, steady offset and recovery in the legend; the 0.5 deg
  recovery band shaded);
* ``errors.png``      position error [m] and heading error [deg] (Fig. 5 / 8 / 11);
* ``efforts.png``     T1, T2 [N] and the applied rudder angle [deg] (Fig. 6 / 9);
* ``solve_time.png``  stem plot of the controllers' computation time, means of 100-sample blocks (Fig. 12).

Reading them: every controller keeps one colour, line style and width in every figure, drawn in
an order that puts FTMPC on top and the widest line at the bottom, so two traces that coincide
show as a thin line inside a wider band (:mod:`cosim.studies.figures.style`). Each axis is scaled
to the controllers that stay near the others; one that diverges (the paper's MPC) is clipped,
with a triangle where it leaves the axis and a note of the value it reached. The fault is a
dashed grey line (a black cross on the trajectories), as in the legend; each twin is dotted in
its controller's colour. Legends sit right of the axes, titles are wrapped into balanced lines.
A figure whose signals the results lack is not drawn; each ``*_figure`` function returns the
matplotlib Figure (or None) so tests can read its axes.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional

import numpy as np

from cosim.studies.figures.style import (TWIN_STYLE, balanced_wrap, controller_styles, draw_order, note_off_scale,
                                        robust_limits)

__all__ = ["make_figures", "block_means", "BLOCK", "heading_figure", "trajectory_figure", "errors_figure",
           "efforts_figure", "solve_time_figure", "FAULT_EFFECT_LABEL"]

BLOCK = 100
FAULT_EFFECT_LABEL = "fault effect psi - psi_twin [deg]"
FIG_WIDTH = 7.2
"""[in]: the axes and the legend right of them"""
TITLE_CHARS = 90
"""Characters of a 9 pt suptitle line on a figure of FIG_WIDTH."""


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def block_means(values: np.ndarray, block: int = BLOCK) -> np.ndarray:
    """Means of consecutive blocks of ``block`` samples (a last partial block included)."""
    values = np.asarray(values, dtype=float)
    return np.array([values[i:i + block].mean() for i in range(0, len(values), block)])


FAULT_LINES = ("--", "-.", ":", (0, (5, 2, 1, 2)))
"""One dashed line per fault of the timeline, each its own dash pattern (the first as before)."""


def _fault_marks(fault_time, faults) -> list[tuple[float, str]]:
    """(time, legend text) of each fault ``(time, what failed)`` of the timeline; with no timeline given, of
    the one at ``fault_time``."""
    marks = list(faults) or ([] if fault_time is None else [(fault_time, "")])
    return [(t, f"t = {t:g} s: {what}" if what else f"fault (t = {t:g} s)") for t, what in marks]


def _fault_line(ax, fault_time, label: bool = True, faults=()):
    """A vertical line at each fault of the timeline (:func:`_fault_marks`), each its own dash."""
    for k, (t, text) in enumerate(_fault_marks(fault_time, faults)):
        ax.axvline(t, color="0.3", linestyle=FAULT_LINES[k % len(FAULT_LINES)], linewidth=1.0, zorder=1,
                   label=text if label else None)


def _legend(ax, twin: bool = False) -> None:
    """The legend right of the axes, off the curves (the figure is saved with a tight bounding box)."""
    handles, labels = ax.get_legend_handles_labels()
    if twin:
        from matplotlib.lines import Line2D
        handles.append(Line2D([], [], color="0.4", **TWIN_STYLE))
        labels.append("fault-free twin (dotted,\nin its controller's colour)")
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7.5)


def _title(base: str, figures: Mapping[str, str], key: str) -> str:
    return f"{base} (cf. Fig. {figures[key]})" if key in figures else base


def _has(results, *cols) -> bool:
    return any(all(c in df.columns for c in cols) for df in results.values())


def _t(df) -> np.ndarray:
    return df["time"].to_numpy(float)


def _col(df, col, scale=1.0) -> np.ndarray:
    return df[col].to_numpy(float) * scale


def _scaled(ax, traces, labels, styles, unit, always=(), floor=1.0, fmt="{:+.0f}", wraps=False, diverging=None):
    """Set ``ax``'s y limits by :func:`robust_limits` and note the traces left off scale."""
    limits, off = robust_limits(traces, always=always, floor=floor, diverging=diverging)
    if limits is not None:
        ax.set_ylim(*limits)
        note_off_scale(ax, off, labels, styles, unit, fmt, wraps=wraps)
    return off


def _lines(ax, results, col, labels, styles, scale=1.0, label=True):
    """Plot ``col`` of every run that has it, in draw order; return {name: (t, y)}."""
    traces = {}
    for name in draw_order(list(results)):
        df = results[name]
        if col in df.columns:
            traces[name] = (_t(df), _col(df, col, scale))
            ax.plot(*traces[name], label=labels.get(name, name) if label else None, **styles[name])
    return traces


def _unwrapped_gaps(d_deg: np.ndarray) -> np.ndarray:
    """``d_deg`` (an ssa angle in degrees) with NaN where it wraps at +-180, so no line crosses the axis."""
    d = d_deg.astype(float).copy()
    jump = np.flatnonzero(np.abs(np.diff(d)) > 180.0)
    d[jump + 1] = np.nan
    return d


def trajectory_figure(results, fault_time=None, faults=(), labels=None, figures=None, styles=None, first=None,
                      diverging=None):
    """y vs x per controller with the reference; None when no run has the plant's position."""
    if not _has(results, "plant.x", "plant.y"):
        return None
    plt = _plt()
    labels, figures = labels or {}, figures or {}
    styles = styles or controller_styles(list(results))
    first = first if first is not None else next(iter(results.values()))
    fig, ax = plt.subplots(figsize=(FIG_WIDTH, 5.0), layout="constrained")
    ref = ()
    if "guidance.x_ref" in first.columns and "guidance.y_ref" in first.columns:
        ax.plot(first["guidance.x_ref"], first["guidance.y_ref"], "k--", linewidth=1.0, label="reference", zorder=2)
        ref = (_col(first, "guidance.x_ref"), _col(first, "guidance.y_ref"))
    xs, ys = {}, {}
    for name in draw_order(list(results)):
        df = results[name]
        if "plant.x" not in df.columns:
            continue
        xs[name], ys[name] = (_t(df), _col(df, "plant.x")), (_t(df), _col(df, "plant.y"))
        ax.plot(xs[name][1], ys[name][1], label=labels.get(name, name), **styles[name])
    for k, (t, text) in enumerate(_fault_marks(fault_time, faults)):   # where each vehicle was at each fault
        marker = "x+*D"[k % 4]
        for name in xs:
            i = int(np.argmin(np.abs(xs[name][0] - t)))
            ax.plot(xs[name][1][i], ys[name][1][i], "k" + marker, markersize=9, markeredgewidth=1.8, zorder=20,
                    fillstyle="none")
        ax.plot([], [], "k" + marker, markersize=9, markeredgewidth=1.8, fillstyle="none", label=text)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    (xlim, xoff), (ylim, yoff) = (robust_limits(xs, always=ref[:1], floor=5.0, diverging=diverging),
                                  robust_limits(ys, always=ref[1:], floor=5.0, diverging=diverging))
    gone = {o.name for o in xoff + yoff}
    for name in sorted(gone):   # a diverging run: the axes fit the others; the legend says where it went
        x, y = xs[name][1], ys[name][1]
        far = int(np.argmax(np.hypot(x - x[0], y - y[0])))
        ax.plot([], [], marker="o", linestyle="none", color=styles[name]["color"],
                label=f"{labels.get(name, name)} off scale: to x = {x[far]:.0f} m,\ny = {y[far]:.0f} m "
                      f"(t = {xs[name][0][far]:.3g} s)")
    x_span = np.ptp(np.concatenate([v[1] for n, v in xs.items() if n not in gone] or [np.zeros(1)]))
    y_span = np.ptp(np.concatenate([v[1] for n, v in ys.items() if n not in gone] or [np.zeros(1)]))
    true_shape = min(x_span, y_span) > 0.2 * max(x_span, y_span)   # a true-shape path (case 3's Z)
    if gone:
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
    if true_shape:
        ax.set_aspect("equal", adjustable="box" if gone else "datalim")
    ax.grid(True, alpha=0.3)
    _legend(ax)
    ax.set_title(_title("Motion trajectory", figures, "trajectory"))
    return fig


def heading_figure(results, fault_time=None, faults=(), labels=None, figures=None, twins=None, styles=None, first=None,
                   diverging=None):
    """psi per controller with the reference and the twins; below it the fault effect psi - psi_twin.

    None when no run has plant.psi. The second panel (y label :data:`FAULT_EFFECT_LABEL`) is drawn
    when at least one controller has a twin.
    """
    if not _has(results, "plant.psi"):
        return None
    from cosim.studies.analysis.metrics import RECOVERY_BAND_DEG, fault_effect

    plt = _plt()
    labels, figures, twins = labels or {}, figures or {}, twins or {}
    styles = styles or controller_styles(list(results))
    first = first if first is not None else next(iter(results.values()))
    paired = [n for n in draw_order(list(results))
              if n in twins and "plant.psi" in twins[n].columns and "plant.psi" in results[n].columns]
    rows = 2 if paired else 1
    fig, axes = plt.subplots(rows, 1, figsize=(FIG_WIDTH, 7.0 if paired else 4.0), sharex=True, layout="constrained",
                             squeeze=False)
    ax = axes[0][0]
    ref = []
    if "guidance.psi_ref" in first.columns:
        ref = [np.degrees(_col(first, "guidance.psi_ref"))]
        ax.plot(_t(first), ref[0], "k--", linewidth=1.0, label="reference", zorder=2)
    for name in paired:
        ax.plot(_t(twins[name]), np.degrees(_col(twins[name], "plant.psi")), color=styles[name]["color"],
                zorder=2, **TWIN_STYLE)
    traces = _lines(ax, results, "plant.psi", labels, styles, scale=180.0 / np.pi)
    twin_traces = {f"{n} twin": (_t(twins[n]), np.degrees(_col(twins[n], "plant.psi"))) for n in paired}
    _scaled(ax, traces, labels, styles, "deg", always=ref + [y for _, y in twin_traces.values()], floor=2.0,
            diverging=diverging)
    _fault_line(ax, fault_time, faults=faults)
    ax.set_ylabel("psi [deg]")
    ax.grid(True, alpha=0.3)
    _legend(ax, twin=bool(paired))
    ax.set_title(_title("Heading angle", figures, "heading"))
    if paired:
        ax2 = axes[1][0]
        ax2.axhspan(-RECOVERY_BAND_DEG, RECOVERY_BAND_DEG, color="0.85", zorder=0,
                    label=f"recovered: within +-{RECOVERY_BAND_DEG:g} deg")
        effect = {}
        for name in paired:
            df, twin = results[name], twins[name]
            # the plain difference (psi is not wrapped by the plant): a run that spins shows how far
            effect[name] = (_t(df), np.degrees(_col(df, "plant.psi") - _col(twin, "plant.psi")))
            fe = fault_effect(df, twin, fault_time)
            rec = fe["recovery_time_s"]
            text = (f"{labels.get(name, name)}: max {fe['max_heading_deviation_deg']:.3g}, "
                    f"steady {fe['steady_offset_deg']:+.3g} deg,\n"
                    + ("not recovered" if rec is None else "never left the band" if rec == 0
                       else f"recovered {rec:.3g} s after the fault"))
            ax2.plot(*effect[name], label=text, **styles[name])
        _scaled(ax2, effect, labels, styles, "deg", always=[np.zeros(1)], floor=2 * RECOVERY_BAND_DEG + 0.5,
                diverging=diverging)
        _fault_line(ax2, fault_time, label=False, faults=faults)
        ax2.set_ylabel(FAULT_EFFECT_LABEL)
        ax2.grid(True, alpha=0.3)
        _legend(ax2)
        ax2.set_title("Fault effect: each run against its fault-free twin", fontsize=10)
    axes[-1][0].set_xlabel("t [s]")
    return fig


def errors_figure(results, fault_time=None, faults=(), labels=None, figures=None, styles=None, diverging=None):
    """Position error and heading error per controller; None when no run has either."""
    if not (_has(results, "guidance.position_error") or _has(results, "plant.psi", "guidance.psi_ref")):
        return None
    from cosim.studies.analysis.metrics import ssa

    plt = _plt()
    labels, figures = labels or {}, figures or {}
    styles = styles or controller_styles(list(results))
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(FIG_WIDTH, 6.0), sharex=True, layout="constrained")
    pos = _lines(a1, results, "guidance.position_error", labels, styles)
    _scaled(a1, pos, labels, styles, "m", always=[np.zeros(1)], floor=0.2, fmt="{:.3g}", diverging=diverging)
    head = {}
    for name in draw_order(list(results)):
        df = results[name]
        if "plant.psi" in df.columns and "guidance.psi_ref" in df.columns:
            e = _unwrapped_gaps(np.degrees(ssa(_col(df, "plant.psi") - _col(df, "guidance.psi_ref"))))
            head[name] = (_t(df), e)
            a2.plot(*head[name], label=labels.get(name, name), **styles[name])
    _scaled(a2, head, labels, styles, "deg", always=[np.zeros(1)], floor=2.0, wraps=True, diverging=diverging)
    for ax, ylabel in ((a1, "position error e [m]"), (a2, "heading error e_psi [deg]")):
        _fault_line(ax, fault_time, faults=faults)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        _legend(ax)
    a2.set_xlabel("t [s]")
    a1.set_title(_title("Position and heading error", figures, "errors"))
    return fig


def efforts_figure(results, fault_time=None, faults=(), labels=None, figures=None, styles=None):
    """T1, T2 and the applied rudder angle per controller; None when no run has them."""
    rudder = "plant.delta_R" if _has(results, "plant.delta_R") else "controller.delta_R_cmd"
    if not (_has(results, "controller.T1") or _has(results, rudder)):
        return None
    plt = _plt()
    labels, figures = labels or {}, figures or {}
    styles = styles or controller_styles(list(results))
    fig, axes = plt.subplots(3, 1, figsize=(FIG_WIDTH, 7.0), sharex=True, layout="constrained")
    for ax, col, ylabel, scale in ((axes[0], "controller.T1", "T1 [N]", 1.0),
                                   (axes[1], "controller.T2", "T2 [N]", 1.0),
                                   (axes[2], rudder, "delta_R [deg]", 180.0 / np.pi)):
        _lines(ax, results, col, labels, styles, scale=scale)
        _fault_line(ax, fault_time, faults=faults)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(_title("Control efforts", figures, "efforts"))
    return fig


def solve_time_figure(results, fault_time=None, faults=(), labels=None, figures=None, styles=None):
    """Stem plot of the block means of the controllers' computation time; None when no run has it."""
    if not _has(results, "controller.solve_time"):
        return None
    plt = _plt()
    labels, figures = labels or {}, figures or {}
    styles = styles or controller_styles(list(results))
    fig, ax = plt.subplots(figsize=(FIG_WIDTH, 4.0), layout="constrained")
    names = [n for n, df in results.items() if "controller.solve_time" in df.columns]
    first = results[names[0]]
    h = float(first["time"].iloc[1] - first["time"].iloc[0]) if len(first) > 1 else 1.0
    for j, name in enumerate(names):
        means = block_means(results[name]["controller.solve_time"].to_numpy(float)[1:] * 1e3)
        centres = (np.arange(len(means)) + 0.5) * BLOCK * h
        offset = (j - (len(names) - 1) / 2) * 0.15 * BLOCK * h
        color = styles[name]["color"]
        stem = ax.stem(centres + offset, means, linefmt="-", markerfmt="o", basefmt=" ", label=labels.get(name, name))
        stem.markerline.set_color(color)
        stem.stemlines.set_color(color)
        stem.markerline.set_markersize(4)
    _fault_line(ax, fault_time, faults=faults)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"computation time [ms] (mean of {BLOCK} samples)")
    ax.grid(True, alpha=0.3)
    _legend(ax)
    ax.set_title(_title("Computation time", figures, "solve_time"))
    return fig


def diverging(results, twins, fault_time) -> Optional[list[str]]:
    """The controllers whose heading did not recover from the fault (``fault_effect.recovery_time_s``
    None against their twin), or None when there are no twins to tell."""
    from cosim.studies.analysis.metrics import fault_effect

    twins = twins or {}
    if not any(n in twins for n in results):
        return None
    return [n for n in results if n in twins and "plant.psi" in results[n].columns
            and fault_effect(results[n], twins[n], fault_time)["recovery_time_s"] is None]


def make_figures(results: Mapping[str, "object"], out_dir: Path, fault_time: Optional[float] = None,
                 labels: Optional[Mapping[str, str]] = None, figures: Optional[Mapping[str, str]] = None,
                 title: str = "", twins: Optional[Mapping[str, "object"]] = None, faults=()) -> list[Path]:
    """Write the figures for ``results`` ({controller: DataFrame}) into ``out_dir``; return their paths.

    ``twins``: {controller: DataFrame of its fault-free twin}, drawn faintly in the heading figure,
    whose second panel is the fault effect against them. ``faults``: every fault of the timeline as
    ``(time it acts, what failed)``, each marked and labelled (``fault_time``, the first, is what the fault
    effect is measured from).
    """
    plt = _plt()
    labels = labels or {}
    out_dir = Path(out_dir)
    styles = controller_styles(list(results))
    # the reference is drawn from the fault-tolerant run when there is one (a run that loses the
    # heading drifts back over a position-triggered switch and its reference with it)
    first = results.get("ftmpc", next(iter(results.values())))
    common = {"fault_time": fault_time, "faults": tuple(faults), "labels": labels, "figures": figures,
              "styles": styles}
    scaled = {**common, "diverging": diverging(results, twins, fault_time)}
    made = {"trajectory.png": trajectory_figure(results, first=first, **scaled),
            "heading.png": heading_figure(results, twins=twins, first=first, **scaled),
            "errors.png": errors_figure(results, **scaled),
            "efforts.png": efforts_figure(results, **common),
            "solve_time.png": solve_time_figure(results, **common)}
    written: list[Path] = []
    for name, fig in made.items():
        if fig is None:
            continue
        if title:
            fig.suptitle(balanced_wrap(title, TITLE_CHARS), fontsize=9)
        path = out_dir / name
        fig.savefig(path, dpi=120, bbox_inches="tight", pad_inches=0.15)
        plt.close(fig)
        written.append(path)
    return written
