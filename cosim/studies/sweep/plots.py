"""Figures of a sweep (:mod:`cosim.studies.sweep`): heat maps of recovery time and max heading error over
(fault parameter, fault time) per controller, and per fault type the fraction of recovered runs beside
the continuous deviations they hide.

Both maps measure the fault's effect against the run's fault-free twin (``fault_effect`` of
:mod:`cosim.studies.analysis.metrics`), so reference steps do not enter them.

* ``heatmap_recovery_time_<fault_type>.png`` and ``heatmap_max_heading_error_<fault_type>.png``:
  x = the stuck angle alpha [deg] (rudder-stuck faults) or the thruster effectiveness
  (thruster faults; ``..._vs_effectiveness.png`` for a combined fault that has both), y = the
  fault time [s]; one panel per controller (columns) and fault
  information mode (rows). A cell aggregates the runs that differ only in the other axes
  (e.g. the disturbance scale): the worst (largest) value; a recovery-time cell is grey with
  "x" when any of its runs did not recover (or failed). The colour scale is logarithmic when the
  values span more than ``LOG_SPAN`` (max heading error: 0.03 deg for FTMPC against 29 deg for the
  paper's MPC); when the cells have no spread at all (every recovered run at 0 s: it never left
  the band) there is no colour scale: the cells keep their values and the figure says why.
* ``distribution_<metric>.png`` (Monte Carlo sweeps, N seeds per cell): box plots of a metric over
  the seeds, one box per controller, one panel per cell (the other varied axes); the box is the
  quartiles, the whiskers 1.5 IQR, the points beyond them outliers.
* ``recovered_fraction.png``: per fault type, the fraction of runs (failed runs count as not
  recovered) that recovered, per controller and fault information mode, and beside it every
  run's max |psi - psi_twin| and |steady offset| on a log scale with the 0.5 deg band, so a
  controller that misses the band by 0.1 deg is not read as one that lost the heading.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["make_figures"]


def _mpl():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


LOG_SPAN = 20.0
"""A heat map's colours are logarithmic when its largest positive value is more than this times its smallest."""
NO_SPREAD = 1e-9
"""Cells whose values differ by less than this have no colour scale."""


def _wrap(text: str, width: int) -> str:
    """Each line of ``text`` wrapped into balanced lines of at most ``width`` characters."""
    from cosim.studies.figures.style import balanced_wrap
    return "\n".join(balanced_wrap(line, width) for line in text.splitlines())


def _chars(fig) -> int:
    """Characters of a 9 pt title that fit the figure's width (about 14 per inch), so it is never clipped."""
    return max(40, int(fig.get_figwidth() * 14))


def _heatmap(plt, df, xcol, metric, label, title, path, recovery):
    controllers = sorted(df["controller"].unique())
    infos = sorted(df["fault_info"].astype(str).unique())
    xs = np.sort(df[xcol].dropna().unique())
    ys = np.sort(df["fault_time"].dropna().unique())
    if len(xs) == 0 or len(ys) == 0:
        return None
    fig, axes = plt.subplots(len(infos), len(controllers), squeeze=False, layout="constrained",
                             figsize=(max(4.0, 0.6 * len(xs) + 2.5) * len(controllers), (0.45 * len(ys) + 2.2) * len(infos)))
    grids = {}
    for i, info in enumerate(infos):
        for j, ctrl in enumerate(controllers):
            sub = df[(df["controller"] == ctrl) & (df["fault_info"].astype(str) == info)]
            Z = np.full((len(ys), len(xs)), np.nan)
            bad = np.zeros_like(Z, dtype=bool)
            seen = np.zeros_like(Z, dtype=bool)
            for (x, y), cell in sub.groupby([xcol, "fault_time"]):
                a, b = int(np.searchsorted(ys, y)), int(np.searchsorted(xs, x))
                seen[a, b] = True
                values = cell[metric].to_numpy(dtype=float)
                failed = ~cell["ok"].astype(bool).to_numpy()
                if recovery:
                    failed |= ~cell["recovered"].astype(bool).to_numpy()
                if failed.any() or not np.isfinite(values).all():
                    bad[a, b] = True
                    finite = values[np.isfinite(values) & ~failed]
                    if not recovery and finite.size:
                        Z[a, b] = finite.max()
                else:
                    Z[a, b] = values.max()
            grids[(i, j)] = (Z, bad, seen)
    finite = np.concatenate([g[0][np.isfinite(g[0])] for g in grids.values()] + [np.zeros(0)])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    spread = finite.size > 0 and vmax - vmin > NO_SPREAD
    norm, log = None, False
    if spread:
        from matplotlib.colors import LogNorm, Normalize
        positive = finite[finite > 0]
        log = positive.size > 0 and positive.max() > LOG_SPAN * positive.min()
        norm = LogNorm(positive.min(), positive.max(), clip=True) if log else Normalize(vmin, vmax)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.75")
    image = None
    for (i, j), (Z, bad, seen) in grids.items():
        ax = axes[i][j]
        if spread:
            image = ax.imshow(np.ma.masked_invalid(Z), origin="lower", aspect="auto", cmap=cmap, norm=norm)
        else:   # no colour scale: recovered cells white, the others grey
            ax.imshow(np.where(np.isfinite(Z), 1.0, 0.75), origin="lower", aspect="auto", cmap="gray", vmin=0, vmax=1)
        for a in range(len(ys)):
            for b in range(len(xs)):
                if not seen[a, b]:
                    continue
                z = Z[a, b]
                text = "x" if bad[a, b] and (recovery or not np.isfinite(z)) else f"{z:.3g}"
                dark = spread and np.isfinite(z) and float(norm(z)) < 0.6
                ax.text(b, a, text, ha="center", va="center", fontsize=7, color="w" if dark else "k")
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys], fontsize=7)
        ax.set_xlabel("rudder stuck angle alpha [deg]" if xcol == "rudder_stuck_angle_deg" else "thruster effectiveness")
        ax.set_ylabel("fault time [s]")
        ax.set_title(f"{controllers[j]} ({infos[i]})", fontsize=9)
    if spread:
        fig.colorbar(image, ax=axes.ravel().tolist(), label=label + (" (log scale)" if log else ""))
    else:
        what = (f"every {'recovered ' if recovery else ''}cell is {vmin:.3g}{' s' if recovery else ''}"
                if finite.size else "no cell has a value")
        title += f"\nno colour scale: {what}" + (" (x: not recovered)" if recovery else "")
    fig.suptitle(_wrap(title, _chars(fig)), fontsize=9)
    fig.savefig(path, dpi=110, bbox_inches="tight", pad_inches=0.15)
    plt.close(fig)
    return path


def _recovered(plt, df, path, title):
    """Per fault type: the recovered fraction (bars) and, beside it, every run's max |psi - psi_twin|
    and |steady offset| (log scale, the recovery band drawn), per controller and fault-information mode."""
    from cosim.studies.analysis.metrics import RECOVERY_BAND_DEG

    types = sorted(df["fault_type"].astype(str).unique())
    controllers = sorted(df["controller"].unique())
    infos = sorted(df["fault_info"].astype(str).unique())
    pairs = min(2, len(types))                    # fault types per row, two axes each
    nrows = -(-len(types) // pairs)
    panel = max(3.4, 0.9 * len(controllers) * len(infos))
    fig, axes = plt.subplots(nrows, 2 * pairs, squeeze=False, layout="constrained",
                             figsize=(2 * panel * pairs, 3.3 * nrows))
    for extra in range(len(types), nrows * pairs):
        for k in (0, 1):
            axes[extra // pairs][2 * (extra % pairs) + k].set_visible(False)
    width = 0.8 / max(1, len(infos))
    markers = {"max_heading_error_deg": ("o", "max"), "steady_offset_deg": ("v", "|steady offset|")}
    for k, ftype in enumerate(types):
        ax, ax2 = axes[k // pairs][2 * (k % pairs)], axes[k // pairs][2 * (k % pairs) + 1]
        sub = df[df["fault_type"].astype(str) == ftype]
        floor = None
        for i, info in enumerate(infos):
            fr, ns = [], []
            shift = (i - (len(infos) - 1) / 2) * width
            for c, ctrl in enumerate(controllers):
                cell = sub[(sub["controller"] == ctrl) & (sub["fault_info"].astype(str) == info)]
                ns.append(len(cell))
                fr.append(float(cell["recovered"].astype(bool).mean()) if len(cell) else np.nan)
                ok = cell[cell["ok"].astype(bool)]
                for m, (marker, _) in markers.items():
                    if m not in ok:
                        continue
                    v = np.abs(ok[m].to_numpy(dtype=float))
                    v = v[np.isfinite(v)]
                    if v.size:
                        v = np.maximum(v, 1e-4)   # a log axis has no 0
                        floor = v.min() if floor is None else min(floor, v.min())
                        jitter = np.linspace(-0.25, 0.25, v.size) * width if v.size > 1 else np.zeros(1)
                        ax2.plot(c + shift + jitter, v, marker, color=f"C{i}", markersize=4, alpha=0.7,
                                 linestyle="none", markerfacecolor="none" if marker == "v" else f"C{i}")
            pos = np.arange(len(controllers)) + shift
            bars = ax.bar(pos, fr, width, label=info, color=f"C{i}")
            for bar, f, n in zip(bars, fr, ns):
                if n:
                    ax.text(bar.get_x() + bar.get_width() / 2, (0 if np.isnan(f) else f) + 0.02, f"n={n}",
                            ha="center", fontsize=7)
        ax.set_xticks(range(len(controllers)), controllers, fontsize=8)
        ax.set_ylim(0, 1.15)
        ax.set_ylabel("fraction recovered")
        ax.set_title(f"{ftype}: recovered", fontsize=9)
        ax.legend(title="fault info", fontsize=7, title_fontsize=7, loc="upper right")
        ax2.axhline(RECOVERY_BAND_DEG, color="0.3", linestyle="--", linewidth=1.0)
        ax2.set_yscale("log")
        ax2.set_xticks(range(len(controllers)), controllers, fontsize=8)
        ax2.set_xlim(-0.6, len(controllers) - 0.4)
        ax2.set_ylabel("|psi - psi_twin| [deg]")
        ax2.set_title(f"{ftype}: deviation per run", fontsize=9)
        handles = [plt.Line2D([], [], marker=mk, color="0.3", linestyle="none",
                              markerfacecolor="none" if mk == "v" else "0.3", label=lab)
                   for mk, lab in markers.values()]
        handles.append(plt.Line2D([], [], color="0.3", linestyle="--", label=f"band {RECOVERY_BAND_DEG:g} deg"))
        ax2.legend(handles=handles, fontsize=7, loc="best")
    fig.suptitle(_wrap(title, _chars(fig)), fontsize=9)
    fig.savefig(path, dpi=110, bbox_inches="tight", pad_inches=0.15)
    plt.close(fig)
    return path


DISTRIBUTION_MIN_WIDTH = 6.4
"""[in] the narrowest distribution figure: a campaign with one cell and two controllers made a 3.2 in figure
that squeezed the campaign's title into five lines."""


def _distribution(plt, df, metric, label, path, title):
    from cosim.studies.sweep.monte_carlo import cell_axes

    ok = df[df["ok"].astype(bool)]
    axes = [a for a in cell_axes(ok) if a != "controller" and ok[a].nunique() > 1]
    controllers = sorted(ok["controller"].unique())
    groups = list(ok.groupby(axes, dropna=False)) if axes else [((), ok)]
    if metric not in ok.columns or not groups:
        return None
    ncols = min(4, len(groups))
    nrows = -(-len(groups) // ncols)
    width = max(DISTRIBUTION_MIN_WIDTH, max(3.2, 0.9 * len(controllers) + 1.2) * ncols)   # room for the title
    fig, panels = plt.subplots(nrows, ncols, squeeze=False, layout="constrained", sharey=True,
                               figsize=(width, 3.0 * nrows))
    for extra in range(len(groups), nrows * ncols):
        panels[extra // ncols][extra % ncols].set_visible(False)
    for k, (cell, g) in enumerate(groups):
        ax = panels[k // ncols][k % ncols]
        data = [g[g["controller"] == c][metric].astype(float).dropna().to_numpy() for c in controllers]
        ax.boxplot([d if d.size else [np.nan] for d in data], tick_labels=controllers, widths=0.6)
        for i, d in enumerate(data, start=1):
            ax.text(i, 1.0, f"n={d.size}", transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=7)
        cell = cell if isinstance(cell, tuple) else (cell,)
        ax.set_title(", ".join(f"{a}={v}" for a, v in zip(axes, cell)) or "all runs", fontsize=8, pad=12)
        if k % ncols == 0:
            ax.set_ylabel(label, fontsize=8)
    fig.suptitle(_wrap(title, _chars(fig)), fontsize=9)
    fig.savefig(path, dpi=110, bbox_inches="tight", pad_inches=0.15)
    plt.close(fig)
    return path


def make_figures(df, out_dir: Path, title: str = "") -> list[Path]:
    """Write the sweep's figures into ``out_dir``; return their paths."""
    plt = _mpl()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for ftype, sub in df.groupby(df["fault_type"].astype(str)):
        for xcol in ("rudder_stuck_angle_deg", "effectiveness"):
            if xcol not in sub or sub[xcol].isna().all():
                continue
            sub_x = sub[sub[xcol].notna() & sub["fault_time"].notna()]
            tag = ftype.replace("+", "_")
            if xcol == "effectiveness" and "rudder_stuck_angle_deg" in sub and sub["rudder_stuck_angle_deg"].notna().any():
                tag += "_vs_effectiveness"      # a combined fault: one map over alpha, one over effectiveness
            for metric, label, name, recovery in (
                    ("recovery_time_s", "recovery time [s], |psi - psi_twin| < 0.5 deg (x: not recovered)",
                     "recovery_time", True),
                    ("max_heading_error_deg", "max |psi - psi_twin| after the fault [deg]", "max_heading_error",
                     False)):
                p = _heatmap(plt, sub_x, xcol, metric, label, f"{title}\n{ftype}: {label}",
                             out_dir / f"heatmap_{name}_{tag}.png", recovery)
                if p is not None:
                    paths.append(p)
    paths.append(_recovered(plt, df, out_dir / "recovered_fraction.png", title))
    from cosim.studies.sweep.monte_carlo import METRICS, is_monte_carlo
    if is_monte_carlo(df):
        for metric, label in METRICS.items():
            p = _distribution(plt, df, metric, label, out_dir / f"distribution_{metric.replace('m.', '')}.png",
                              f"{title}\n{label} over the seeds of each cell")
            if p is not None:
                paths.append(p)
    return paths
