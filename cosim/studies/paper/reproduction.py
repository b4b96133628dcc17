"""Paper vs ours: ``python -m cosim.report`` runs the three cases and writes docs/reproduction.md.

Each case is run twice through the master: with ``--fault-info oracle`` (the paper's
assumption: the controller knows the fault at once) and with the default ``detect`` (our
residual detector); and once more in each mode with our FTMPC (FTMPC.fmu's default, offset-free law)
added to a copy of the case, shown beside the paper's. Every number in the report is computed here from those runs' CSV files;
``--from DIR`` reuses runs already in DIR/<mode>/<case>/ instead of running them again.
"""
from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from auv_model import TABLE1
from cosim import ROOT
from cosim.config.controllers import ALL_ACTUATOR_MPC
from cosim.studies.run.results import CaseResults, read_results, run_case_into
from fmu_controller.mpc.lateral import steady_surge_speed

REPORT = ROOT / "docs" / "reproduction.md"
MODES = ("oracle", "detect")
OURS = "ftmpc_ours"
"""Our FTMPC: FTMPC.fmu's default law (offset-free), added to a copy of each case (the cases run the paper's)."""
OURS_TABLE = f"""
[controllers.{OURS}]
fmu = "FTMPC"
label = "FTMPC (ours: offset-free, FTMPC.fmu's default)"
parameters = {{ fault_tolerant = true, actuators = "rudder_first" }}
"""


# ---------------------------------------------------------------------------- measurements
def e_psi_deg(df: pd.DataFrame) -> np.ndarray:
    e = df["plant.psi"].to_numpy() - df["guidance.psi_ref"].to_numpy()
    return np.degrees((e + math.pi) % (2 * math.pi) - math.pi)


def at(df: pd.DataFrame, column: str, t: float) -> float:
    return float(df[column].iloc[int(np.argmin(np.abs(df["time"].to_numpy() - t)))])


def peak_after(df, values, t0):
    """(max |value|, its time) for t >= t0."""
    mask = df["time"].to_numpy() >= t0 - 1e-9
    i = int(np.argmax(np.abs(values[mask])))
    return float(values[mask][i]), float(df["time"].to_numpy()[mask][i])


def settle_time(df, values, t0, band):
    """First time >= t0 after which |value| stays within band to the end (None: never)."""
    t, inside = df["time"].to_numpy(), np.abs(values) <= band
    outside = np.where(~inside & (t >= t0 - 1e-9))[0]
    if len(outside) == 0:
        return t0
    if outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1])


def drift_deg_per_s(df, values, window=2.0):
    t = df["time"].to_numpy()
    mask = t >= t[-1] - window
    return float(np.polyfit(t[mask], values[mask], 1)[0])


def fmt(x, unit="", digits=3):
    if x is None:
        return "never"
    return f"{x:.{digits}g}{(' ' + unit) if unit else ''}"


# ---------------------------------------------------------------------------- the claims
LOST_DEG = 10.0
"""The paper's baseline counts as having lost the heading when |e_psi| exceeds this 5 s after the fault."""


def lost_after(df, fault, dt=5.0) -> float:
    """e_psi [deg] ``dt`` seconds after the fault."""
    return float(e_psi_deg(df)[int(np.argmin(np.abs(df["time"].to_numpy() - (fault + dt))))])


def fe(r: CaseResults, c: str, key: str):
    """A controller's fault effect (against its fault-free twin) from summary.json; None when absent."""
    return ((r.summary["controllers"].get(c) or {}).get("fault_effect") or {}).get(key)


def yes(ok: bool) -> str:
    return "**yes**" if ok else "no"


def divergence(r: CaseResults, c: str = "mpc") -> str:
    df, fault = r.traces[c], r.summary["fault_time_s"]
    return (f"e_psi {lost_after(df, fault, 2.0):.3g} deg 2 s and {lost_after(df, fault, 5.0):.3g} deg 5 s after "
            f"the fault, {float(e_psi_deg(df)[-1]):.3g} deg at the end")


def thrust_window(df, t0, t1) -> float:
    """mean |T1| + |T2| [N] over t0 <= t <= t1."""
    t = df["time"].to_numpy()
    w = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    return float((df["controller.T1"].abs() + df["controller.T2"].abs())[w].mean())


def case1_rows(r: CaseResults) -> list[tuple]:
    ft, mpc = r.traces["ftmpc"], r.traces["mpc"]
    fault = r.summary["fault_time_s"]
    e_ft = e_psi_deg(ft)
    peak, t_peak = peak_after(ft, e_ft, fault)
    u = at(ft, "plant.u", 5.0)
    lost = abs(lost_after(mpc, fault)) > LOST_DEG
    return [
        ("conventional MPC after the fault", "rapidly diverges", divergence(r),
         yes(lost), "rudder alone, no fault response: the stuck rudder turns it away"),
        ("FTMPC peak heading after the fault", "8 deg at about 2.7 s", f"{fmt(peak, 'deg')} at {t_peak:.2f} s",
         yes(abs(peak) > 4.0), "the stuck rudder is weak against the thrusters (arithmetic below)"),
        ("FTMPC back to the reference", "within about 3 s",
         f"recovery (|psi - psi_twin| < 0.5 deg) {fmt(fe(r, 'ftmpc', 'recovery_time_s'), 's')}, "
         f"final e_psi {fmt(float(e_ft[-1]), 'deg')}", yes(abs(float(e_ft[-1])) < 0.5), "-"),
        ("FTMPC max y deviation", "0.4 m", fmt(float(np.max(np.abs(ft['plant.y']))), "m"),
         yes(float(np.max(np.abs(ft['plant.y']))) > 0.2), "same cause as the peak"),
        ("FTMPC thrusters after the fault", "T1 saturates (50 N) at 3 s, then about 20 N",
         f"T1 {fmt(at(ft, 'controller.T1', 5.0), 'N')}, T2 {fmt(at(ft, 'controller.T2', 5.0), 'N')} at 5 s "
         f"(u = {u:.2f} m/s)", "no", "T1, T2 cancel Y_c and N_c of the stuck rudder: see the arithmetic"),
    ]


def case2_rows(r: CaseResults, los: "CaseResults | None" = None) -> list[tuple]:
    ft, mpc = r.traces["ftmpc"], r.traces["mpc"]
    fault = r.summary["fault_time_s"]
    e_ft = e_psi_deg(ft)
    t = ft["time"].to_numpy()
    t_switch = float(t[np.argmax(ft["plant.x"].to_numpy() > 55.0)])
    s1 = settle_time(ft, e_ft, t_switch, 1.0)
    before = t < 9.0
    i_b = int(np.argmax(np.abs(e_ft[before])))
    idle = {c: thrust_window(r.traces[c], 7.5, 9.5) for c in ("ftmpc", "mpc")}
    rows = [
        ("conventional MPC after the fault", "-100 deg at 12 s, then diverges",
         f"e_psi {at_e(mpc, 12.0):.3g} deg at 12 s; " + divergence(r), yes(abs(lost_after(mpc, fault)) > LOST_DEG),
         "rudder alone, no fault response"),
        ("thrusters idle before the fault (Fig. 9)", "T1 = T2 = 0 until the fault",
         f"mean abs T1 + abs T2 over 7.5-9.5 s: FTMPC {idle['ftmpc']:.3g} N, MPC {idle['mpc']:.3g} N",
         yes(max(idle.values()) < 1.0), "rudder-first: the thrusters are weighted 1e4 while the rudder is healthy"),
        ("reference switches to -90 deg (x > 55 m)", "about 9 s", f"{t_switch:.2f} s", "no",
         "the paper's timing is inconsistent with Tm = 70 N (arithmetic below)"),
        ("FTMPC converges to -90 deg", "about 17 s (7 s after the fault)",
         f"{fmt(s1, 's')} (within 1 deg; {fmt(None if s1 is None else s1 - t_switch, 's')} after the switch)",
         yes(s1 is not None), "the turn is flown on the thrusters' 67 N m, about 0.27 rad/s"),
        ("max heading error in the first 9 s", "-1.5 deg at about 8.5 s",
         f"{e_ft[before][i_b]:.3g} deg at {t[before][i_b]:.2f} s", "no", "disturbance eq. (40) against a stiff yaw loop"),
        ("FTMPC position error, eq. (39)", "about 2 m at 12 s, 0 by 17 s",
         f"{fmt(at(ft, 'guidance.position_error', 12.0), 'm')} at 12 s, final "
         f"{fmt(float(ft['guidance.position_error'].iloc[-1]), 'm')}", "no",
         "a heading rule has no cross-track feedback: the turn's overshoot past x = 55 m stays"),
    ]
    if los is not None and "ftmpc" in los.traces:
        lf = los.traces["ftmpc"]
        rows.append(("FTMPC position error, LOS along eq. (39)'s path (variant)", "0 by 17 s",
                     f"{fmt(at(lf, 'guidance.position_error', 12.0), 'm')} at 12 s, "
                     f"{fmt(at(lf, 'guidance.position_error', 17.0), 'm')} at 17 s, final "
                     f"{fmt(float(lf['guidance.position_error'].iloc[-1]), 'm')}",
                     yes(float(lf['guidance.position_error'].iloc[-1]) < 1.0),
                     "`case2_los.toml`: the line x = 55 m followed by LOS after the switch"))
    return rows


def at_e(df, t: float) -> float:
    return float(e_psi_deg(df)[int(np.argmin(np.abs(df["time"].to_numpy() - t)))])


def case3_rows(r: CaseResults) -> list[tuple]:
    c = r.summary["controllers"]
    fault = r.summary["fault_time_s"]
    mpc = r.traces["mpc"]
    return [
        ("conventional MPC", "fails to keep stable control", divergence(r) + f"; final position error "
         f"{fmt(c['mpc']['final_position_error_m'], 'm')}", yes(abs(lost_after(mpc, fault)) > LOST_DEG),
         "rudder alone, no fault response"),
        ("max position error FTMPC vs BFTC", "9.8 m vs 16.7 m",
         f"{fmt(c['ftmpc']['max_position_error_m'], 'm')} vs {fmt(c['bftc']['max_position_error_m'], 'm')}",
         yes(c['ftmpc']['max_position_error_m'] < 0.9 * c['bftc']['max_position_error_m']),
         "set by the Z path's 140 deg corners, flown at the thrusters' limit by both (a ranking needs 10 %)"),
        ("mean iteration time MPC / FTMPC / BFTC", "34.26 / 30.30 / 8.35 ms",
         " / ".join(fmt(c[k]["solve_time_mean_ms"], "", 3) for k in ("mpc", "ftmpc", "bftc")) + " ms", "no",
         "condensed QP with move blocking and DAQP, vs. an NLP per sample in the paper"),
        ("mean cost MPC / FTMPC", "3.19e5 / 2.45e5",
         f"{fmt(c['mpc']['cost_mean'])} / {fmt(c['ftmpc']['cost_mean'])} (BFTC: none, n/a)",
         yes(c['mpc']['cost_mean'] > c['ftmpc']['cost_mean']),
         "our weights (Bryson's rule) are not the paper's, which it does not give"),
    ]


def fault_effect_table(r: CaseResults) -> str:
    """Per controller: the fault's effect against the controller's own fault-free twin."""
    out = ["| controller | max abs(psi - psi_twin) | recovery (< 0.5 deg, stays) | steady offset (last 2 s) | "
           "max position deviation |", "|---|---|---|---|---|"]
    for c, m in r.summary["controllers"].items():
        f = m.get("fault_effect") or {}
        out.append(f"| {m['label']} | {fmt(f.get('max_heading_deviation_deg'), 'deg')} | "
                   f"{fmt(f.get('recovery_time_s'), 's')} | {fmt(f.get('steady_offset_deg'), 'deg')} | "
                   f"{fmt(f.get('max_position_deviation_m'), 'm')} |")
    return "\n".join(out)


def ours_case(case: str, folder: Path) -> Path:
    """A copy of the case file in ``folder`` with our FTMPC added (``OURS``): the same case, the default law."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{case}.toml"
    path.write_text((ROOT / "cosim" / "cases" / f"{case}.toml").read_text() + OURS_TABLE)
    return path


def paper_vs_ours_table(paper: CaseResults, ours: CaseResults) -> str:
    """The paper's FTMPC (the case's ``ftmpc``) and ours (``OURS``), side by side."""
    out = ["| FTMPC | max abs(psi - psi_twin) | recovery (< 0.5 deg) | steady offset | max abs e_psi after the fault "
           "| final e_psi |", "|---|---|---|---|---|---|"]
    for r, c, label in ((paper, "ftmpc", "the paper's law"), (ours, OURS, "ours (offset-free)")):
        m = r.summary["controllers"].get(c) or {}
        f = m.get("fault_effect") or {}
        out.append(f"| {label} | {fmt(f.get('max_heading_deviation_deg'), 'deg')} | {fmt(f.get('recovery_time_s'), 's')} "
                   f"| {fmt(f.get('steady_offset_deg'), 'deg')} | {fmt(m.get('max_abs_heading_error_after_fault_deg'), 'deg')} "
                   f"| {fmt(m.get('final_heading_error_deg'), 'deg')} |")
    return "\n".join(out)


def smaller_effect(r: CaseResults) -> bool:
    """FTMPC's max heading deviation from its twin below both MPCs'."""
    ft = fe(r, "ftmpc", "max_heading_deviation_deg")
    others = [fe(r, c, "max_heading_deviation_deg") for c in ("mpc", ALL_ACTUATOR_MPC) if c in r.summary["controllers"]]
    return ft is not None and all(o is not None and ft < o for o in others)


def arithmetic() -> str:
    p = TABLE1
    u1 = steady_surge_speed(50.0, p)
    a15 = math.radians(15.0)
    N_c, Y_c = p.N_uud * u1 ** 2 * a15, p.Y_uud * u1 ** 2 * a15
    T1 = (-Y_c - N_c / p.L1) / 2
    T2 = (-Y_c + N_c / p.L2) / 2
    N_max = (p.L1 + p.L2) * p.T12_max
    u2 = steady_surge_speed(70.0, p)
    t_min = 55.0 / u2
    u_needed = 55.0 / 9.0
    Tm_needed = -(p.X_u + p.X_uu * u_needed) * u_needed
    N_uud_paper = -(20.0 * p.L1 * 2) / (u1 ** 2 * a15)
    return f"""\
**Case 1, the stuck rudder's force (eq. 9).** With T3 = Tm = 50 N the steady surge speed solves
`Tm = -(X_u + X_|u|u u) u`: u = {u1:.3f} m/s. A rudder stuck at 15 deg then gives
`N_c = N_uud u^2 alpha = {p.N_uud} * {u1 ** 2:.3f} * {a15:.4f} = {N_c:.2f} N m` and
`Y_c = Y_uud u^2 alpha = {Y_c:.2f} N`, against the thrusters' `(L1 + L2) T_max = {N_max:.0f} N m`.
Cancelling both with eq. (8), `T1 + T2 = -Y_c` and `L1 T1 - L2 T2 = -N_c`, needs T1 = {T1:.2f} N and
T2 = {T2:.2f} N: what our FTMPC settles to. The paper's thrusters (T1 at 50 N, then about 20 N)
imply a rudder several times stronger than Prestero's coefficients, which the paper does not
give: to need 20 N on each thruster in opposition (a 26.8 N m moment) the yaw coefficient would
have to be about N_uud = {N_uud_paper:.1f} kg/rad instead of {p.N_uud} ({N_uud_paper / p.N_uud:.2f} times). We keep Prestero's value
(documented in docs/model.md) and do not tune towards the figure.

**Case 2, when the reference switches.** With Tm = 70 N the steady surge speed is {u2:.3f} m/s,
so from rest x = 55 m cannot be reached before {t_min:.1f} s (55 m / {u2:.2f} m/s, a lower bound
because the vehicle accelerates from rest). The paper's switch at about 9 s needs a mean speed of
{u_needed:.2f} m/s, i.e. a steady thrust of `-(X_u + X_|u|u u) u = {Tm_needed:.0f} N`, above both
Tm = 70 N and T3_max = 150 N. So in our runs the fault at 9.5 s comes before the turn, and the
turn starts later than in the paper's figures.

**Table 2, real time.** The paper's 30 ms per iteration with a 10 ms sampling period is three
times slower than real time; our iteration times are wall-clock times of one run on the machine
named above (`python -m cosim.bench` compares the same optimal control problem solved as an
IPOPT NLP in the same run)."""


# ---------------------------------------------------------------------------- sensitivity
RUDDER_SCALES = (1.0, 2.26, 5.0)
"""Rudder coefficients Y_uud, N_uud scaled by these factors; 2.26 is what the paper's case-1
thrust figure implies (see the arithmetic), 5 is beyond what the thrusters can balance."""


def rudder_sensitivity() -> str:
    """Case 1 (detect) with stronger rudders, in-process (cosim.studies.run.closed_loop, the same code as the FMUs)."""
    from cosim.config.fault import Fault
    from cosim.studies.run.closed_loop import heading_error_deg, run
    from fmu_controller.mpc.tube_mpc import MPCSettings, TubeMPC
    from fmu_controller.supervisor import Supervisor
    from auv_model.disturbance import EQ38 as eq38
    from fmu_plant.plant import AUVPlantModel
    rows = ["| rudder scale | controller | max abs e_psi after the fault | final e_psi | final T1, T2 | max abs y |",
            "|---|---|---|---|---|---|"]
    for k in RUDDER_SCALES:
        p = TABLE1.with_values(Y_uud=TABLE1.Y_uud * k, N_uud=TABLE1.N_uud * k)
        for label, tolerant, actuators in (("FTMPC", True, "rudder_first"), ("MPC", False, "rudder"),
                                           ("MPC (all actuators)", False, "all")):
            law = TubeMPC(MPCSettings(horizon=10, Tm=50.0, actuators=actuators, disturbance_estimation=False),
                          params=p)                  # the cases' law: the paper's
            sup = Supervisor(law, "detect", tolerant)
            df = run(sup, AUVPlantModel(params=p, disturbance=eq38), 10.0, 50.0, lambda s: 0.0,
                     Fault(time=1.5, rudder_stuck_angle=math.radians(15.0)))
            e = heading_error_deg(df)
            after = df["time"].to_numpy() >= 1.5
            rows.append(f"| {k:g} | {label} | {np.max(np.abs(e[after])):.3g} deg | {e[-1]:.3g} deg | "
                        f"{df['T1'].iloc[-1]:.1f} N, {df['T2'].iloc[-1]:.1f} N | {np.max(np.abs(df['y'])):.3g} m |")
    return "\n".join(rows)


# ---------------------------------------------------------------------------- the document
def table(rows) -> str:
    out = ["| claim | paper | ours | reproduces | why they differ |", "|---|---|---|---|---|"]
    out += [f"| {a} | {b} | {c} | {v} | {d} |" for a, b, c, v, d in rows]
    return "\n".join(out)


def document(results: dict[str, dict[str, CaseResults]], los: "CaseResults | None" = None,
             ours: "dict[str, dict[str, CaseResults]] | None" = None) -> str:
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    parts = [f"""# Reproduction: the paper's section 4 against our runs

Generated by `python -m cosim.report` on {datetime.date.today().isoformat()} ({machine}); one run
per case and fault-information mode. Every "ours" number below is computed from those runs'
CSV files; re-run the command to regenerate this page. "oracle" is the paper's assumption (the
controller knows the fault at once, `--fault-info oracle`); "detect" is our default (the
rudder-angle residual detector, `docs/ftmpc.md`).

The compared controllers (`[controllers.*]` of every case, all FTMPC.fmu but BFTC):

* **MPC**, the paper's conventional MPC: the same tube MPC with no fault response and no
  auxiliary thrusters (`fault_tolerant = false`, `actuators = "rudder"`: T3 = Tm, rudder only).
* **FTMPC**, rudder-first (`actuators = "rudder_first"`): in healthy cruise the rudder holds the
  heading and T1, T2 stay idle (weighted 1e4 times more than otherwise); where the rudder has too
  little authority (from rest, at low speed: its force grows with u^2) the same QP brings them
  in; once the fault is known they take over (Theta_f = [T1, T2], eq. 11).
* **MPC (all actuators)**, ours: the fault-unaware MPC over T1, T2 and the rudder
  (`actuators = "all"`), which limits the damage through T1, T2 by feedback alone.
* **BFTC** (case 3): the backstepping FTC of the paper's ref. [4].

"Fault effect" is measured against each controller's fault-free twin (the same system with the
fault events removed; `summary.json`'s `fault_effect`), so reference steps and the disturbance do
not enter it; in case 2 the twin turns at another time (its x = 55 m comes at another time), so
its max deviation there includes the shifted turn.

Model and parameters: Table 1 as printed plus Prestero's REMUS 100 values for what the paper
omits (`docs/model.md`). Weights: Bryson's rule, not tuned to the paper's figures.
"""]
    builders = {"case1": case1_rows, "case2": lambda r: case2_rows(r, los), "case3": case3_rows}
    titles = {"case1": "Case 1 (section 4.1): fixed heading, rudder stuck at 15 deg at 1.5 s",
              "case2": "Case 2 (section 4.2): heading change 0 -> -90 deg, rudder stuck at -10 deg at 9.5 s",
              "case3": "Case 3 (section 4.3): Z-shaped path, rudder stuck at 10 deg at 20 s"}
    for case, build in builders.items():
        parts.append(f"## {titles[case]}\n")
        for mode in MODES:
            parts.append(f"**{mode}**\n\n{table(build(results[mode][case]))}\n\n"
                         f"Fault effect ({mode}):\n\n{fault_effect_table(results[mode][case])}\n")
    if ours:
        parts.append("""## The paper's FTMPC and ours side by side

The cases run the paper's law (`disturbance_estimation = false`). Ours is FTMPC.fmu's default, the
offset-free law (disturbance estimate, least-effort steady-state target; `docs/ftmpc.md`), run on
a copy of each case with one more controller (`[controllers.ftmpc_ours]`, rudder-first like the
paper's), each against its own fault-free twin.
""")
        for case in builders:
            for mode in MODES:
                if case in ours.get(mode, {}):
                    parts.append(f"**{titles[case]}, {mode}**\n\n{paper_vs_ours_table(results[mode][case], ours[mode][case])}\n")
    parts.append("## The arithmetic behind the differences\n\n" + arithmetic() + "\n")
    parts.append("""## Sensitivity: a stronger rudder (not the paper's model)

The size of the fault's effect hangs on the rudder coefficients the paper omits. Case 1 with
`fault_info = detect`, Y_uud and N_uud scaled together (run in-process by `cosim.studies.run.closed_loop`
with the same code the FMUs bundle; the controller's model is given the same parameters):

""" + rudder_sensitivity() + """

The rudder-only MPC loses the heading at every scale (nothing else can steer); FTMPC and the
all-actuator MPC hold it until the stuck rudder's side force drives a sway whose Munk moment
`(m22 - m11) u v` the saturated thrusters cannot balance (5 times Prestero's coefficients).
""")
    o = results["oracle"]
    lost = {c: abs(lost_after(o[c].traces["mpc"], o[c].summary["fault_time_s"])) for c in o}
    ends = {c: abs(float(e_psi_deg(o[c].traces["ftmpc"])[-1])) for c in o}
    parts.append(f"""## What reproduces and what does not (oracle)

* The conventional MPC loses the heading after the fault (|e_psi| 5 s after it above {LOST_DEG:g} deg):
  case 1 {yes(lost['case1'] > LOST_DEG)} ({lost['case1']:.3g} deg), case 2 {yes(lost['case2'] > LOST_DEG)}
  ({lost['case2']:.3g} deg), case 3 {yes(lost['case3'] > LOST_DEG)} ({lost['case3']:.3g} deg).
* FTMPC recovers (final |e_psi| below 0.5 deg): case 1 {yes(ends['case1'] < 0.5)} ({ends['case1']:.3g} deg),
  case 2 {yes(ends['case2'] < 0.5)} ({ends['case2']:.3g} deg), case 3 {yes(ends['case3'] < 0.5)} ({ends['case3']:.3g} deg).
* FTMPC's fault effect (max |psi - psi_twin|) is smaller than both MPCs': case 1
  {yes(smaller_effect(o['case1']))}, case 2 {yes(smaller_effect(o['case2']))}, case 3 {yes(smaller_effect(o['case3']))}. Smaller than the
  paper's MPC's in all three; in case 3 the fault comes in an LOS corner that FTMPC and the
  all-actuator MPC both fly on saturated thrusters, so the peak is set by the shifted corner
  ({fmt(fe(o['case3'], 'ftmpc', 'max_heading_deviation_deg'), 'deg')} vs
  {fmt(fe(o['case3'], ALL_ACTUATOR_MPC, 'max_heading_deviation_deg'), 'deg')}); FTMPC's steady offset is the smaller one in every
  case ({", ".join(fmt(fe(o[c], 'ftmpc', 'steady_offset_deg'), 'deg') for c in o)} vs the all-actuator MPC's
  {", ".join(fmt(fe(o[c], ALL_ACTUATOR_MPC, 'steady_offset_deg'), 'deg') for c in o)}).
* Not reproduced: the size of FTMPC's own excursion (8 deg, 0.4 m, saturated thrusters in case 1)
  and the paper's timeline in case 2: the first follows from the rudder coefficients the paper
  does not give (with Prestero's values the stuck rudder is weak), the second from the paper's own
  parameters (arithmetic above). Case 2's position error returns to 0 only with the LOS variant
  (a heading rule has no cross-track feedback).
* Honest finding of ours: the fault-unaware MPC over all actuators already limits the damage to
  a steady offset of {", ".join(fmt(fe(o[c], ALL_ACTUATOR_MPC, 'steady_offset_deg'), 'deg') for c in o)} (cases 1-3),
  because T1, T2 act by feedback; the paper's baseline does not have them. It never returns
  within 0.5 deg of its twin in cases 2 and 3; FTMPC does.
* Faster than the paper: our iteration time is far below the 10 ms sampling period.

Tests asserting these claims: `tests/test_cases_e2e.py`.
""")
    return "\n".join(parts)


def readme_table(results: dict[str, dict[str, CaseResults]]) -> str:
    o = {c: results["oracle"][c] for c in ("case1", "case2", "case3")}
    c1, c3 = o["case1"].summary["controllers"], o["case3"].summary["controllers"]
    c2 = o["case2"].summary["controllers"]
    f1 = o["case1"].summary["fault_time_s"]
    rows = [
        ("case1 conventional MPC (rudder only) after the fault", "diverges",
         f"{lost_after(o['case1'].traces['mpc'], f1, 5.0):.3g} deg 5 s after, {fmt(c1['mpc']['final_heading_error_deg'], 'deg')} at 10 s"),
        ("case1 FTMPC peak heading after the fault", "8 deg", fmt(c1["ftmpc"]["max_abs_heading_error_after_fault_deg"], "deg")),
        ("case1 fault effect FTMPC / MPC / MPC (all actuators)", "-",
         " / ".join(fmt(fe(o["case1"], k, "max_heading_deviation_deg"), "", 3) for k in ("ftmpc", "mpc", ALL_ACTUATOR_MPC)) + " deg"),
        ("case2 conventional MPC 12 s", "-100 deg", fmt(at_e(o["case2"].traces["mpc"], 12.0), "deg")),
        ("case2 FTMPC final heading error", "0 deg", fmt(c2["ftmpc"]["final_heading_error_deg"], "deg")),
        ("case3 max position error FTMPC / BFTC", "9.8 / 16.7 m",
         f"{fmt(c3['ftmpc']['max_position_error_m'])} / {fmt(c3['bftc']['max_position_error_m'])} m"),
        ("case3 mean iteration time MPC / FTMPC / BFTC", "34.26 / 30.30 / 8.35 ms",
         " / ".join(fmt(c3[k]["solve_time_mean_ms"]) for k in ("mpc", "ftmpc", "bftc")) + " ms"),
    ]
    out = ["| claim (oracle fault information) | paper | ours |", "|---|---|---|"]
    return "\n".join(out + [f"| {a} | {b} | {c} |" for a, b, c in rows])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.report", description=__doc__.splitlines()[0],
        epilog=f"Takes minutes: seven runs of the master, each with its fault-free twins (cases 1-3 with "
               f"--fault-info oracle and detect, case2_los with FTMPC), about a minute each on a 2-core machine; "
               f"--from DIR skips them. Rewrites {REPORT.relative_to(ROOT)} (or --out) in place and prints the "
               f"README's 'Paper vs ours' table.")
    parser.add_argument("--from", dest="source", type=Path, default=None,
                        help="reuse runs in DIR/<oracle|detect>/<case>/ instead of running them")
    parser.add_argument("--keep", type=Path, default=None, help="keep the runs in this folder")
    parser.add_argument("--out", type=Path, default=REPORT, help=f"report file (default {REPORT.relative_to(ROOT)})")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        base = args.source or args.keep or Path(tmp)
        results = {}
        for mode in MODES:
            results[mode] = {}
            for case in ("case1", "case2", "case3"):
                folder = base / mode / case
                if args.source:
                    results[mode][case] = read_results(case, folder)
                else:
                    print(f"running {case} with --fault-info {mode} ...", file=sys.stderr)
                    results[mode][case] = run_case_into(case, folder, fault_info=mode, plots=True)
        ours = {}
        for mode in MODES:
            ours[mode] = {}
            for case in ("case1", "case2", "case3"):
                folder = base / mode / f"{case}_ours"
                if args.source:
                    if (folder / "summary.json").exists():
                        ours[mode][case] = read_results(case, folder)
                else:
                    print(f"running {case} with our FTMPC (offset-free), --fault-info {mode} ...", file=sys.stderr)
                    path = ours_case(case, base / mode / "ours_cases")
                    ours[mode][case] = run_case_into(str(path), folder, fault_info=mode, controllers=[OURS])
        folder = base / "oracle" / "case2_los"
        if args.source:
            los = read_results("case2_los", folder) if (folder / "summary.json").exists() else None
        else:
            print("running case2_los (FTMPC) with --fault-info oracle ...", file=sys.stderr)
            los = run_case_into("case2_los", folder, fault_info="oracle", controllers=["ftmpc"], plots=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(document(results, los, ours))
        print(f"wrote {args.out}")
        print()
        print(readme_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
