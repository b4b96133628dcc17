"""Every compared controller once: its FMU, parameters, label, line style, role and the metrics that do
not apply to it.

The sweeps' ``controller`` axis (:data:`CONTROLLERS`), the sweep analysis's baselines
(:data:`BASELINES`), the figures' line styles and drawing order, the metrics left out for a law
(:data:`NOT_APPLICABLE`), the benchmark's co-simulation runs and the FMI Cross-Check references read
this table. A case file's ``[controllers.<name>]`` tables state the controllers a case compares (they
may differ from these: a case is data); a sweep or the bench adds one from here when the case has
none of that name.

A new law is one :class:`Controller` row (and its FMU in ``cosim.fmus.builder.FMUS``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

from cosim.config.case import ControllerConfig

__all__ = ["Controller", "REGISTRY", "CONTROLLERS", "OURS", "PAPER_MPC", "ALL_ACTUATOR_MPC", "BASELINES",
           "NOT_APPLICABLE", "controller"]


@dataclass(frozen=True)
class Controller(ControllerConfig):
    """One compared controller: what a case's ``[controllers.<name>]`` table gives (``name``; ``fmu``, a name
    in ``cosim.fmus.builder.FMUS``; ``label``, its name in tables and legends; ``parameters``, the FMU
    parameters that make this law of the FMU), and how the studies treat it."""

    linestyle: Any = None
    """matplotlib line style (None: the next of the figures' spare styles)"""
    on_top: bool = False
    """drawn last in every figure, so it is never hidden"""
    baseline: bool = False
    """a baseline the sweep analysis compares ours (:data:`OURS`) against"""
    not_applicable: tuple[str, ...] = ()
    """metrics that say nothing about this law (reported as None)"""
    reference_case: Optional[str] = None
    """the shipped case whose run is its FMU's FMI Cross-Check reference (one controller per FMU)"""
    color: Optional[str] = None
    """its colour in every figure of every run (matplotlib colour; None: the figures' next spare one)"""

    def config(self) -> ControllerConfig:
        """The case's form of it (what a ``[controllers.<name>]`` table gives)."""
        return ControllerConfig(self.name, self.fmu, self.label, dict(self.parameters))


OURS = "ftmpc"
"""The rudder-first fault-tolerant MPC, the project's law (the paper's FTMPC)."""
PAPER_MPC = "mpc"
"""The paper's conventional MPC: the rudder alone, no fault response."""
ALL_ACTUATOR_MPC = "mpc_all"
"""A fault-unaware MPC over all actuators (not in the paper; docs/ftmpc.md)."""

REGISTRY: dict[str, Controller] = {c.name: c for c in (
    Controller(OURS, "FTMPC", "FTMPC", {"fault_tolerant": True, "actuators": "rudder_first"}, "-", on_top=True,
               reference_case="case1", color="C1"),
    Controller(PAPER_MPC, "FTMPC", "MPC", {"fault_tolerant": False, "actuators": "rudder"}, "--", baseline=True,
               color="C0"),
    Controller(ALL_ACTUATOR_MPC, "FTMPC", "MPC (all actuators)", {"fault_tolerant": False, "actuators": "all"}, "-",
               baseline=True, color="C2"),
    # BFTC has no optimisation cost, and its status 2 is its adaptive law's saturation alarm, not a loss of yaw
    # authority: cost_mean and controllable say nothing about it
    Controller("bftc", "BFTC", "BFTC", {"fault_tolerant": True}, (0, (6, 2)), baseline=True,
               not_applicable=("cost_mean", "controllable", "not_controllable_samples"), reference_case="case3",
               color="C3"),
)}
"""Every compared controller by name, in the order tables and the bench list them."""

CONTROLLERS: dict[str, ControllerConfig] = {name: c.config() for name, c in REGISTRY.items()}
"""The registry in a case's form: what a sweep's ``controller`` axis or the bench puts into a case."""
BASELINES = tuple(name for name, c in REGISTRY.items() if c.baseline)
NOT_APPLICABLE: dict[str, tuple[str, ...]] = {c.fmu: c.not_applicable for c in REGISTRY.values() if c.not_applicable}
"""Controller FMU -> the metrics that say nothing about it (reported as None)."""


def controller(name: str) -> Controller:
    """The registry's controller ``name``; ValueError naming the known ones otherwise."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"controller {name!r} is not one of {', '.join(REGISTRY)}") from None
