"""What a sweep's table says: the cells where FTMPC is worse than a baseline, whether an unrecovered run had a
trim to recover to (a defect if it had), and the printed summary."""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from cosim.config.controllers import BASELINES, OURS
from cosim.config.sweep_spec import AXES
from cosim.studies.sweep.store import SweepResult

LOSS_TOL_DEG = 0.1
"""FTMPC counts as worse than a baseline in max deviation or |steady offset| by more than this [deg] ..."""
LOSS_TOL_REL = 0.1
"""... and more than this fraction of the baseline's value (both must hold)."""
TRIM_WINDOW_S = 2.0
"""The trim check takes the plant's surge speed as its mean over the run's last this many seconds [s]."""


def trim_check(run: Mapping[str, Any], df, fault) -> dict[str, Any]:
    """Does the plant have a trim (heading held, r = 0) against the run's constant bias with its true
    actuators, within the hardware limits? ``{"trim_exists", "trim_v_m_s", "trim_reason"}``.

    The plant's own parameters (Table 1: the sweep scales only the controller's model), the bias
    (``bias_Y``, ``bias_N``; the zero-mean sines have no steady part), the true fault (``fault``, a
    :class:`cosim.config.fault.Fault`: a stuck rudder at the angle the plant applies at the end, the
    thrusters' effectiveness) and the plant's surge speed over the last ``TRIM_WINDOW_S``; every usable
    actuator (a dead thruster and a stuck rudder are not), by ``fmu_controller.mpc.trim.steady_state_target``
    (the least-effort member of the family in v). An unrecovered run whose trim exists is a defect."""
    import numpy as np

    from auv_model.parameters import TABLE1
    from fmu_controller.mpc.trim import steady_state_target
    from fmu_common.faults import FaultState

    t = df["time"].to_numpy()
    late = t >= t[-1] - TRIM_WINDOW_S
    u = float(np.mean(df["plant.u"].to_numpy()[late]))
    stuck = fault is not None and fault.hits("rudder")
    alpha = float(df["plant.delta_R"].to_numpy()[-1]) if stuck else 0.0
    e = [1.0 if fault is None or getattr(fault, f"T{k}_effectiveness") is None
         else float(getattr(fault, f"T{k}_effectiveness")) for k in (1, 2)]
    d = (0.0, float(run.get("bias_Y") or 0.0), float(run.get("bias_N") or 0.0))
    trim = steady_state_target(d, u, 0.0, FaultState.belief(stuck, alpha, e), TABLE1)
    return {"trim_exists": bool(trim.exists), "trim_v_m_s": float(trim.v), "trim_reason": trim.reason}


def unrecovered_with_trim(df):
    """The unrecovered runs whose plant had a trim (``m.trim_exists``), one row each."""
    ok = df[df["ok"].astype(bool)]
    if "m.trim_exists" not in ok.columns:
        return ok.iloc[0:0]
    return ok[~ok["recovered"].astype(bool) & (ok["m.trim_exists"] == True)]  # noqa: E712


def losing_cells(df, ours: str = OURS, baselines: Sequence[str] = BASELINES):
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
        if OURS in set(ok["controller"]) and set(BASELINES) & set(ok["controller"]):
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
        lines.extend(trim_lines(ok))
    from cosim.studies.sweep import monte_carlo
    if len(ok) and monte_carlo.is_monte_carlo(df):
        lines.append(monte_carlo.summary_text(df))
        lines.append(f"per cell: {result.out_dir / 'monte_carlo.csv'}")
    lines.append(f"table: {result.table_path}")
    return "\n".join(lines)


def trim_lines(ok) -> list[str]:
    """The summary's trim check: unrecovered runs, how many had a trim, and FTMPC's as defects."""
    if "m.trim_exists" not in ok.columns:
        return []
    lost = ok[~ok["recovered"].astype(bool)]
    has = unrecovered_with_trim(ok)
    per = {c: int((has["controller"] == c).sum()) for c in sorted(set(lost["controller"]))}
    lines = [f"unrecovered runs: {len(lost)}, with a trim within the actuator limits (checked on the plant): "
             + (", ".join(f"{c} {n}" for c, n in per.items()) if per else "none")]
    defects = has[has["controller"] == OURS]
    if defects.empty:
        lines.append("defects (FTMPC unrecovered although a trim exists): none")
    else:
        cols = [c for c in AXES if c in defects.columns and defects[c].notna().any()]
        cols += ["m.trim_v_m_s", "steady_offset_deg"]
        lines.append(f"DEFECTS (FTMPC unrecovered although a trim exists): {len(defects)}")
        lines.append(defects[cols].to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    return lines
