"""The fault-free twin of a system: the same FMUs, parameters, connections and time grid, with
the scenario's fault events removed.

A fault's effect on a controller is what its run does differently from this twin (same
controller, same disturbance, same reference), so reference steps and the disturbance's own
wander cancel and only the fault remains (:func:`cosim.studies.metrics.fault_effect`).

Fault events are those that set a plant fault (an input of
:data:`cosim.config.fault.PLANT_INPUTS`) or tell a controller about one (its oracle inputs,
``fault_`` + that name); every other event (a sensor bias, a parameter set at
t = 0) stays in the twin.
"""
from __future__ import annotations

from dataclasses import replace

from cosim.config.case import CONTROLLER_INSTANCE
from cosim.config.fault import ORACLE_PREFIX, PLANT_INPUTS
from cosim.engine.system import System

__all__ = ["is_fault_event", "fault_free"]


def is_fault_event(event) -> bool:
    """True for an event that injects a plant fault or tells the controller one (``fault_*`` input)."""
    if event.model == CONTROLLER_INSTANCE:
        return event.variable.startswith(ORACLE_PREFIX)
    return event.variable in PLANT_INPUTS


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
