"""The paper's figures from the master's results (matplotlib, Agg backend), all controllers on one figure.

Files (paper figure numbers per case come from the case's ``[figures]`` table):

* ``trajectory.png``  y vs x with the guidance reference (Fig. 4a / 7a / 10a);
* ``heading.png``     psi [deg] vs time with psi_ref (Fig. 4b / 7b / 10b);
* ``errors.png``      position error [m] and heading error [deg] (Fig. 5 / 8 / 11);
* ``efforts.png``     T1, T2 [N] and the applied rudder angle [deg] (Fig. 6 / 9);
* ``solve_time.png``  stem plot of the controllers' computation time, means of 100-sample blocks (Fig. 12).

The fault is marked by a dashed vertical line (a cross on the trajectories); each controller's
fault-free twin (when run) is drawn faintly, dotted, in its colour in the heading figure. Legends
sit outside the axes (right of them), so they never cover a curve, and the figure title is
wrapped and laid out with the axes so it is never clipped. A figure whose signals the results
lack is not drawn.
"""
from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Mapping, Optional

import numpy as np

__all__ = ["make_figures", "block_means", "BLOCK"]

BLOCK = 100


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def block_means(values: np.ndarray, block: int = BLOCK) -> np.ndarray:
    """Means of consecutive blocks of ``block`` samples (a last partial block included)."""
    values = np.asarray(values, dtype=float)
    return np.array([values[i:i + block].mean() for i in range(0, len(values), block)])


def _fault_line(ax, fault_time):
    if fault_time is not None:
        ax.axvline(fault_time, color="0.3", linestyle="--", linewidth=1.0, label="fault")


def _legend(ax) -> None:
    """The legend right of the axes, off the curves (the figure is saved with a tight bounding box)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)


def _title(base: str, figures: Mapping[str, str], key: str) -> str:
    return f"{base} (cf. Fig. {figures[key]})" if key in figures else base


def _has(results, *cols) -> bool:
    return any(all(c in df.columns for c in cols) for df in results.values())


def make_figures(results: Mapping[str, "object"], out_dir: Path, fault_time: Optional[float] = None,
                 labels: Optional[Mapping[str, str]] = None, figures: Optional[Mapping[str, str]] = None,
                 title: str = "", twins: Optional[Mapping[str, "object"]] = None) -> list[Path]:
    """Write the figures for ``results`` ({controller: DataFrame}) into ``out_dir``; return their paths.

    ``twins``: {controller: DataFrame of its fault-free twin}, drawn faintly in the heading figure.
    """
    plt = _plt()
    labels = labels or {}
    figures = figures or {}
    out_dir = Path(out_dir)
    written: list[Path] = []
    # the reference is drawn from the fault-tolerant run when there is one (a run that loses the
    # heading drifts back over a position-triggered switch and its reference with it)
    first = results.get("ftmpc", next(iter(results.values())))

    twins = twins or {}

    def save(fig, name):
        if title:
            fig.suptitle("\n".join(textwrap.wrap(title, 70)), fontsize=9)
        path = out_dir / name
        fig.savefig(path, dpi=120, bbox_inches="tight", pad_inches=0.15)
        plt.close(fig)
        written.append(path)

    def t_of(df):
        return df["time"].to_numpy(float)

    if _has(results, "plant.x", "plant.y"):
        fig, ax = plt.subplots(figsize=(6.4, 5.0), layout="constrained")
        if "guidance.x_ref" in first.columns and "guidance.y_ref" in first.columns:
            ax.plot(first["guidance.x_ref"], first["guidance.y_ref"], "k--", linewidth=1.0, label="reference")
        for name, df in results.items():
            if "plant.x" not in df.columns:
                continue
            line, = ax.plot(df["plant.x"], df["plant.y"], label=labels.get(name, name))
            if fault_time is not None:
                i = int(np.argmin(np.abs(t_of(df) - fault_time)))
                ax.plot(df["plant.x"].iloc[i], df["plant.y"].iloc[i], "x", color=line.get_color(), markersize=9)
        if fault_time is not None:
            ax.plot([], [], "kx", label=f"fault (t = {fault_time:g} s)")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        x_span = np.ptp(np.concatenate([df["plant.x"].to_numpy(float) for df in results.values()
                                        if "plant.x" in df.columns]))
        y_span = np.ptp(np.concatenate([df["plant.y"].to_numpy(float) for df in results.values()
                                        if "plant.y" in df.columns]))
        if min(x_span, y_span) > 0.2 * max(x_span, y_span):  # a true-shape path (case 3's Z)
            ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        _legend(ax)
        ax.set_title(_title("Motion trajectory", figures, "trajectory"))
        save(fig, "trajectory.png")

    if _has(results, "plant.psi"):
        fig, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
        if "guidance.psi_ref" in first.columns:
            ax.plot(t_of(first), np.degrees(first["guidance.psi_ref"]), "k--", linewidth=1.0, label="reference")
        for j, (name, df) in enumerate(results.items()):
            if "plant.psi" in df.columns:
                line, = ax.plot(t_of(df), np.degrees(df["plant.psi"]), label=labels.get(name, name))
                twin = twins.get(name)
                if twin is not None and "plant.psi" in twin.columns:
                    ax.plot(t_of(twin), np.degrees(twin["plant.psi"]), ":", color=line.get_color(), alpha=0.45,
                            linewidth=1.0, label=f"{labels.get(name, name)}, fault-free twin")
        _fault_line(ax, fault_time)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("psi [deg]")
        ax.grid(True, alpha=0.3)
        _legend(ax)
        ax.set_title(_title("Heading angle", figures, "heading"))
        save(fig, "heading.png")

    if _has(results, "guidance.position_error") or _has(results, "plant.psi", "guidance.psi_ref"):
        from cosim.studies.metrics import ssa
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True, layout="constrained")
        for name, df in results.items():
            if "guidance.position_error" in df.columns:
                a1.plot(t_of(df), df["guidance.position_error"], label=labels.get(name, name))
            if "plant.psi" in df.columns and "guidance.psi_ref" in df.columns:
                e = ssa(df["plant.psi"].to_numpy(float) - df["guidance.psi_ref"].to_numpy(float))
                a2.plot(t_of(df), np.degrees(e), label=labels.get(name, name))
        for ax, ylabel in ((a1, "position error e [m]"), (a2, "heading error e_psi [deg]")):
            _fault_line(ax, fault_time)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            _legend(ax)
        a2.set_xlabel("t [s]")
        a1.set_title(_title("Position and heading error", figures, "errors"))
        save(fig, "errors.png")

    rudder = "plant.delta_R" if _has(results, "plant.delta_R") else "controller.delta_R_cmd"
    if _has(results, "controller.T1") or _has(results, rudder):
        fig, axes = plt.subplots(3, 1, figsize=(6.4, 7.0), sharex=True, layout="constrained")
        for ax, col, ylabel, scale in ((axes[0], "controller.T1", "T1 [N]", 1.0),
                                       (axes[1], "controller.T2", "T2 [N]", 1.0),
                                       (axes[2], rudder, "delta_R [deg]", 180.0 / np.pi)):
            for name, df in results.items():
                if col in df.columns:
                    ax.plot(t_of(df), df[col].to_numpy(float) * scale, label=labels.get(name, name))
            _fault_line(ax, fault_time)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            _legend(ax)
        axes[-1].set_xlabel("t [s]")
        axes[0].set_title(_title("Control efforts", figures, "efforts"))
        save(fig, "efforts.png")

    if _has(results, "controller.solve_time"):
        fig, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
        names = [n for n, df in results.items() if "controller.solve_time" in df.columns]
        h = float(first["time"].iloc[1] - first["time"].iloc[0]) if len(first) > 1 else 1.0
        for j, name in enumerate(names):
            df = results[name]
            means = block_means(df["controller.solve_time"].to_numpy(float)[1:] * 1e3)
            centres = (np.arange(len(means)) + 0.5) * BLOCK * h
            offset = (j - (len(names) - 1) / 2) * 0.15 * BLOCK * h
            stem = ax.stem(centres + offset, means, linefmt=f"C{j}-", markerfmt=f"C{j}o", basefmt=" ",
                           label=labels.get(name, name))
            stem.markerline.set_markersize(4)
        _fault_line(ax, fault_time)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"computation time [ms] (mean of {BLOCK} samples)")
        ax.grid(True, alpha=0.3)
        _legend(ax)
        ax.set_title(_title("Computation time", figures, "solve_time"))
        save(fig, "solve_time.png")
    return written
