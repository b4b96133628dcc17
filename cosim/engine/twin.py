"""The fault-free twin of a system: the same FMUs, parameters, connections and time grid, without its faults.

A fault's effect on a controller is what its run does differently from this twin (same
controller, same disturbance, same reference), so reference steps and the disturbance's own
wander cancel and only the fault remains (:func:`cosim.studies.analysis.metrics.fault_effect`).

The twin drops exactly the events of the system's fault timeline (``System.faults``: the plant's
fault events and the controllers' oracle events it generates); every other event (a sensor bias, a
parameter set at t = 0) stays in the twin.
"""
from __future__ import annotations

from dataclasses import replace

from cosim.config.case import CONTROLLER_INSTANCE
from cosim.config.fault import PLANT, FaultTimeline, event_key
from cosim.engine.system import System

__all__ = ["fault_free"]


def fault_free(system: System) -> System:
    """``system`` without its faults (no scenario left when only faults were in it); ``system`` itself
    when it has none."""
    scenario = system.scenario
    if scenario is None or not system.faults:
        return system
    generated = system.faults.event_keys(PLANT, CONTROLLER_INSTANCE)
    events = tuple(e for e in scenario.events
                   if e.action != "override" or event_key(e.time, e.model, e.variable, e.value) not in generated)
    return replace(system, name=f"{system.name} (fault-free twin)", faults=FaultTimeline(),
                   scenario=replace(scenario, events=events) if events else None)
