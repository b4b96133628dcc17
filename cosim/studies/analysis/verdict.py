"""The first lines the master prints: per controller, the fault's effect, its recovery and steady
offset against the fault-free twin, and which controller did best.

Ranking (:func:`rank`): the controllers that recovered (back within ``RECOVERY_BAND_DEG`` of their
twin for good) come first, then the smaller max |psi - psi_twin|, then the smaller |steady offset|.
The best is the first; the line says which criterion decided it. Without twins (``--no-twin``) or
without a fault there is no fault effect, and the verdict says so in one line.
"""
from __future__ import annotations

from typing import Any, Mapping, Optional

from cosim.studies.analysis.metrics import RECOVERY_BAND_DEG, STEADY_WINDOW_S

__all__ = ["rank", "verdict_lines"]


def _key(effect: Mapping[str, Any]) -> tuple:
    rec = effect.get("recovery_time_s")
    big = float("inf")
    dev = effect.get("max_heading_deviation_deg")
    off = effect.get("steady_offset_deg")
    return (rec is None, big if dev is None else dev, big if off is None else abs(off))


def rank(controllers: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Names of the controllers that have a ``fault_effect``, best first (see the module doc)."""
    have = [n for n, c in controllers.items() if c.get("fault_effect")]
    return sorted(have, key=lambda n: _key(controllers[n]["fault_effect"]))


def _num(x: Optional[float], signed: bool = False) -> str:
    if x is None:
        return "n/a"
    return f"{x:+.3g}" if signed else f"{x:.3g}"


def _recovery(rec: Optional[float]) -> str:
    if rec is None:
        return "not recovered"
    if rec == 0:
        return "never left the band"
    return f"after {rec:.3g} s"


def _decided_by(effects: list[Mapping[str, Any]]) -> str:
    """Why the first of ``effects`` (ranked) is best: the criterion that separates it from the second."""
    keys = [_key(e) for e in effects]
    recovered = [k for k in keys if not k[0]]
    if not keys[0][0] and len(recovered) == 1:
        return "the only one that recovered"
    if keys[0][1] != keys[1][1]:
        if keys[0][0]:
            return "none recovered; the smallest max deviation"
        return "the smallest max deviation" + (" of those that recovered" if len(recovered) < len(keys) else "")
    return "the smallest steady offset"


def verdict_lines(summary: Mapping[str, Any], fault: Optional[str] = None) -> list[str]:
    """The verdict of a summary.json (:func:`cosim.studies.analysis.metrics.summarize`), one line per controller.

    ``fault``: the fault in words (:meth:`cosim.config.fault.Fault.describe`); by default its time."""
    controllers = summary["controllers"]
    labels = {n: c.get("label", n) for n, c in controllers.items()}
    if fault is None and summary.get("fault_time_s") is not None:
        fault = f"fault at {summary['fault_time_s']:g} s"
    if fault is None:
        return [f"{summary['case']}: no fault in this case, so no fault effect to compare"]
    order = rank(controllers)
    if not order:
        return [f"{summary['case']} ({fault}): no fault-free twin was run (--no-twin), so no fault effect to compare"]
    info = summary.get("fault_info")
    if isinstance(info, Mapping):
        modes = sorted({str(v) for v in info.values() if v is not None})
        info = ", ".join(modes) if modes else None
    head = (f"{summary['case']}, {fault}{' (fault information: ' + info + ')' if info else ''}: "
            f"the fault's effect, each controller against its fault-free twin")
    width = max([len(labels[n]) for n in order] + [len("controller")])
    cols = ("max |psi - psi_twin|", f"recovery ({RECOVERY_BAND_DEG:g} deg band)",
            f"steady offset (last {STEADY_WINDOW_S:g} s)")
    lines = [head, f"  {'controller'.ljust(width)}  {cols[0]:>20}  {cols[1]:<23}  {cols[2]:>24}"]
    for n in order:
        fe = controllers[n]["fault_effect"]
        lines.append(f"  {labels[n].ljust(width)}  {_num(fe.get('max_heading_deviation_deg')) + ' deg':>20}  "
                     f"{_recovery(fe.get('recovery_time_s')):<23}  "
                     f"{_num(fe.get('steady_offset_deg'), signed=True) + ' deg':>24}")
    best = order[0]
    if len(order) == 1:
        lines.append(f"best: {labels[best]} (the only controller run)")
    else:
        why = _decided_by([controllers[n]["fault_effect"] for n in order])
        lines.append(f"best: {labels[best]} ({why})")
    return lines
