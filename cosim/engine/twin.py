"""The fault-free twin of a system: the same FMUs, parameters, connections and time grid, with
the scenario's fault events removed.

A fault's effect on a controller is what its run does differently from this twin (same
controller, same disturbance, same reference), so reference steps and the disturbance's own
wander cancel and only the fault remains (:func:`cosim.studies.metrics.fault_effect`).

Fault events are those that set a plant fault (``FAULT_VARIABLES``) or tell a controller about
one (its oracle inputs, named ``fault_*``); every other event (a sensor bias, a parameter set at
t = 0) stays in the twin.
"""
from __future__ import annotations

from dataclasses import replace

from cosim.config.case import CONTROLLER_INSTANCE
from cosim.engine.system import System

__all__ = ["FAULT_VARIABLES", "is_fault_event", "fault_free"]

FAULT_VARIABLES = ("rudder_stuck", "rudder_stuck_angle", "rudder_stuck_at_current",
                   "T1_effectiveness", "T2_effectiveness")
"""Plant variables whose events inject a fault."""


def is_fault_event(event) -> bool:
    """True for an event that injects a plant fault or tells the controller one (``fault_*`` input)."""
    if event.model == CONTROLLER_INSTANCE:
        return event.variable.startswith("fault_")
    return event.variable in FAULT_VARIABLES


def fault_free(system: System) -> System:
    """``system`` with its fault events removed (no scenario left when only faults were in it)."""
    scenario = system.scenario
    if scenario is None:
        return system
    events = tuple(e for e in scenario.events if not is_fault_event(e))
    if len(events) == len(scenario.events):
        return system
    return replace(system, name=f"{system.name} (fault-free twin)",
                   scenario=replace(scenario, events=events) if events else None)
