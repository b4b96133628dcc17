"""False alarms of a controller's fault detectors: ``false_alarm`` and ``false_alarms_per_hour``.

The alarms are the controller outputs the master records: ``controller.fault_detected`` (the rudder
detector: a rudder-stuck fault is known) and ``controller.T{1,2}_effectiveness_est`` below 1 (the
thruster estimator declared a loss). An alarm is *false* when

* it is raised at or before the time t_f its own fault starts (``t <= t_f``; the rudder detector's
  fault is the stuck rudder, a thruster estimator's that thruster's loss; the fault timeline,
  :class:`cosim.config.fault.FaultTimeline`): the master records at t the outputs of the step
  t - h -> t, computed from the plant at t - h, so nothing at or before t_f can have seen the fault; or
* it names a fault that is not there (the rudder detector in a run without a rudder fault, a
  thruster's estimator for a healthy thruster), at any time; every alarm of a run without fault.

``false_alarm`` (of the run): any false alarm in the run.

``false_alarms_per_hour`` (from the run and its fault-free twin, :func:`cosim.engine.twin.fault_free`:
the same system and seed without the faults, so every alarm in it is false): the onsets (false ->
true, or true at the first sample) of every alarm in the twin, plus the onsets of false alarms in the
run after its first fault, over the twin's duration plus the run's time after its first fault, per
hour. The twin stands for the run before the first fault (they are the same up to it). None without
a twin (a run without fault is its own twin).
"""
from __future__ import annotations

from typing import Any, Optional

import numpy as np

__all__ = ["false_alarms", "alarm_signals", "onsets"]

EPS = 1e-9


def _on_grid(time: Optional[float], step: Optional[float]) -> Optional[float]:
    if time is None or step is None:
        return time
    from cosim.config.scenario import apply_step
    return apply_step(time, step) * step


def alarm_signals(df, faults=None, step: Optional[float] = None) -> dict[str, tuple[np.ndarray, Optional[float]]]:
    """{column: (alarm raised per sample, when the fault it names starts on the grid, None: never)}."""
    out: dict[str, tuple[np.ndarray, Optional[float]]] = {}
    if "controller.fault_detected" in df.columns:
        rudder = faults.rudder_time if faults else None
        out["controller.fault_detected"] = (df["controller.fault_detected"].to_numpy(bool), _on_grid(rudder, step))
    for k in (1, 2):
        col = f"controller.T{k}_effectiveness_est"
        if col in df.columns:
            hit = faults.thruster(k) if faults else None
            out[col] = (df[col].to_numpy(float) < 1.0 - 1e-12, _on_grid(hit[0], step) if hit else None)
    return out


def onsets(alarm: np.ndarray) -> int:
    """How often the alarm goes from false to true (true at the first sample counts as one)."""
    a = np.asarray(alarm, dtype=bool)
    if a.size == 0:
        return 0
    return int(a[0]) + int(np.count_nonzero(a[1:] & ~a[:-1]))


def _false(df, faults, step) -> list[np.ndarray]:
    """The false part of every alarm of ``df``, per sample: before its own fault, or all of it without one."""
    t = df["time"].to_numpy(float)
    return [alarm & (t <= t_f + EPS) if t_f is not None else alarm
            for alarm, t_f in alarm_signals(df, faults, step).values()]


def false_alarms(df, faults=None, step: Optional[float] = None, twin=None) -> dict[str, Any]:
    """``false_alarm`` and ``false_alarms_per_hour`` of a run (see the module doc); {} without alarm signals.

    ``faults``: the run's :class:`cosim.config.fault.FaultTimeline` (empty or None: no fault), each
    detector judged against the time its own fault starts (on the grid of ``step``); ``twin``: the
    fault-free twin's DataFrame (the run itself when it has no fault; None: no rate).
    """
    run_false = _false(df, faults, step)
    if not run_false:
        return {}
    out: dict[str, Any] = {"false_alarm": any(bool(a.any()) for a in run_false)}
    first = _on_grid(faults.first_time, step) if faults else None
    if first is None:
        twin = df if twin is None else twin
    if twin is None:
        out["false_alarms_per_hour"] = None
        return out
    t_twin = twin["time"].to_numpy(float)
    count = sum(onsets(a) for a in _false(twin, None, step))
    exposure = float(t_twin[-1] - t_twin[0]) if t_twin.size else 0.0
    if first is not None:
        t = df["time"].to_numpy(float)
        after = t[1:] > first + EPS      # the twin stands for the run before its first fault
        count += sum(int(np.count_nonzero(a[1:] & ~a[:-1] & after)) for a in run_false)
        exposure += max(0.0, float(t[-1] - first)) if t.size else 0.0
    out["false_alarms_per_hour"] = None if exposure <= 0 else count / exposure * 3600.0
    return out
