"""Every fault input once: the table the fault's other shapes are made from.

One row per plant fault input (:data:`FAULT_INPUTS`): its name (the plant's input; the controllers'
oracle input is ``fault_`` + it), type (the healthy value's), unit, range, the actuator it hits and
what it means to the plant, to a controller's oracle and in a case file. From the table come

* the FMU declarations of the plant's fault inputs and the controllers' oracle inputs
  (:func:`declare_fault_inputs`) and the inputs to range-check (:func:`checked_inputs`);
* :class:`FaultState`, the one fault value: what the plant applies (``AUVPlantModel.advance``), what
  a controller is told and what it believes (``Supervisor``), the in-process closed loop's;
* the case file's ``[fault]`` (``cosim.config.fault.Fault``: a field per row with ``case_meaning``),
  the sweep's fault types (:data:`FAULT_KINDS`) and their axes.

The rudder rules (eq. 6) are here once too: a rudder stuck at ``rudder_stuck_angle`` takes precedence
over one stuck at its current angle, which latches the angle the rudder has when the fault starts
(:meth:`FaultState.latch`, :meth:`FaultState.held_rudder`). The native plant's C twin of both is
``fmu_native/plant_step.c``.

A new fault kind: one row here, its model function in ``auv_model.model`` composed into
``fmu_plant.plant.actuator_chain``, and its C twin (docs/model.md, "Faults: one table", works one through).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, make_dataclass
from typing import Any, Callable, Optional

from auv_model.parameters import TABLE1

__all__ = ["FaultInput", "FAULT_INPUTS", "FAULT_KINDS", "ORACLE_PREFIX", "FaultState", "HEALTHY",
           "declare_fault_inputs", "checked_inputs", "row", "fault_state_class"]

ORACLE_PREFIX = "fault_"
"""A controller's oracle input is this + the plant input it mirrors (read with fault_info = "oracle")."""


@dataclass(frozen=True)
class FaultInput:
    """One plant fault input: everything every other shape of the fault needs to know of it."""

    name: str
    """the plant's input; the controllers' oracle input is ``ORACLE_PREFIX + name``"""
    healthy: Any
    """the value without the fault (the FMU start value); its type is the input's (bool: Boolean, float: Real)"""
    unit: Optional[str]
    actuator: str
    """the actuator it hits: "rudder", "T1", "T2" (one fault per actuator at a time in a case's fault)"""
    meaning: str
    """the plant input's description"""
    oracle_meaning: str
    """the oracle input's description"""
    case_meaning: Optional[str] = None
    """the case file's ``[fault]`` field of this name (None: no such field; set along with another)"""
    low: Any = None
    """lower bound: a number, or the name of the AUV parameter that is the bound (the plant declares it so)"""
    high: Any = None
    checked_while: Optional[str] = None
    """range-checked only while this flag input is set (the stuck angle: only while the rudder is stuck)"""
    sets: Optional[str] = None
    """the flag input a case-file value of this row also sets (the stuck angle sets ``rudder_stuck``)"""
    kind: Optional[str] = None
    """the sweep's ``fault_type`` part for this row (default: ``name``)"""
    sweep_axis: Optional[str] = None
    """the sweep axis that gives the value (None: a flag, set true); ``to_value`` converts it"""
    to_value: Callable[[float], float] = float
    """axis or text value (degrees for an angle) -> the input's value"""
    words: Callable[[Any], str] = str
    """the value in words, for tables and scenario descriptions (degrees at this edge)"""

    @property
    def oracle_name(self) -> str:
        return ORACLE_PREFIX + self.name

    @property
    def is_flag(self) -> bool:
        return isinstance(self.healthy, bool)

    def bounds(self) -> tuple[Optional[float], Optional[float]]:
        """(low, high) as numbers (a named bound at the Table 1 / REMUS 100 value)."""
        def number(b):
            return getattr(TABLE1, b) if isinstance(b, str) else b
        return number(self.low), number(self.high)


def _thruster(k: int) -> FaultInput:
    """T``k``'s loss of effectiveness: applied T_k = effectiveness * saturated command."""
    return FaultInput(
        f"T{k}_effectiveness", 1.0, "1", f"T{k}",
        f"effectiveness of thruster T{k}: applied T{k} = effectiveness * saturated command (0 = dead)",
        f"oracle: effectiveness of thruster T{k} in [0, 1], 0 = dead (fault_info = oracle)",
        f"[1] applied T{k} = effectiveness * command (0 = dead)", low=0.0, high=1.0, sweep_axis="effectiveness",
        words=lambda e, k=k: f"T{k} at {e:.6g} effectiveness" if e > 0 else f"T{k} dead")


FAULT_INPUTS: tuple[FaultInput, ...] = (
    FaultInput("rudder_stuck", False, None, "rudder", "rudder-stuck fault active (eq. 6)",
               "oracle: rudder is stuck (fault_info = oracle)"),
    FaultInput("rudder_stuck_angle", 0.0, "rad", "rudder",
               "angle alpha the rudder is stuck at (eq. 6), within the plant's rudder range [delta_R_min, delta_R_max]",
               "oracle: stuck rudder angle alpha (fault_info = oracle)",
               "[rad] the rudder sticks at this angle alpha (eq. 6)", low="delta_R_min", high="delta_R_max",
               checked_while="rudder_stuck", sets="rudder_stuck", kind="rudder_stuck",
               sweep_axis="rudder_stuck_angle_deg", to_value=math.radians,
               words=lambda a: f"rudder stuck at {math.degrees(a):.6g} deg"),
    FaultInput("rudder_stuck_at_current", False, None, "rudder",
               "rudder-stuck fault at the angle the rudder has when this becomes true",
               "oracle: the rudder froze at its measured angle when this became true (fault_info = oracle)",
               "the rudder freezes at the angle it has at ``time``",
               words=lambda _: "rudder stuck at its current angle"),
    _thruster(1),
    _thruster(2),
)
"""The plant's fault inputs in declaration order (the FMUs' value references follow it)."""

FAULT_KINDS = tuple(r.kind or r.name for r in FAULT_INPUTS if r.case_meaning is not None)
"""The kinds of fault a case or a sweep can name (the sweep's ``fault_type`` parts)."""


def row(name: str) -> FaultInput:
    """The row of fault input ``name`` (KeyError naming the known ones otherwise)."""
    for r in FAULT_INPUTS:
        if r.name == name:
            return r
    raise KeyError(f"{name!r} is no fault input; the fault inputs are {', '.join(r.name for r in FAULT_INPUTS)}")


class _FaultValue:
    """The methods of :class:`FaultState` (its fields are made from :data:`FAULT_INPUTS`)."""

    __slots__ = ()

    @classmethod
    def read(cls, source, prefix: str = "") -> "FaultState":
        """The inputs ``prefix + name`` of every row read from ``source``'s attributes (an FMU's)."""
        return cls(**{r.name: (bool if r.is_flag else float)(getattr(source, prefix + r.name)) for r in FAULT_INPUTS})

    @classmethod
    def belief(cls, rudder_stuck: bool, angle: float, effectiveness=(1.0, 1.0)) -> "FaultState":
        """What a law is given: the rudder stuck at ``angle`` [rad] or free, the thrusters' (e1, e2)."""
        e1, e2 = effectiveness
        return cls(rudder_stuck, angle, T1_effectiveness=e1, T2_effectiveness=e2)

    @property
    def effectiveness(self) -> tuple[float, float]:
        """(e1, e2) of the auxiliary thrusters."""
        return (float(self.T1_effectiveness), float(self.T2_effectiveness))

    @property
    def thrusters_healthy(self) -> bool:
        return self.T1_effectiveness == 1.0 and self.T2_effectiveness == 1.0

    def latch(self, latched: Optional[float], angle_now: float) -> Optional[float]:
        """The stuck-at-current latch after this step: the angle ``angle_now`` on the fault's rising edge,
        the ``latched`` one while it lasts, None once it is cleared."""
        if not self.rudder_stuck_at_current:
            return None
        return float(angle_now) if latched is None else latched

    def held_rudder(self, latched: Optional[float], angle_now: float) -> tuple[bool, float]:
        """(held, angle) of the rudder (eq. 6): at ``rudder_stuck_angle`` while ``rudder_stuck``, else at the
        ``latched`` angle (``angle_now`` before the latch has run) while stuck at its current angle."""
        if self.rudder_stuck:
            return True, self.rudder_stuck_angle
        if self.rudder_stuck_at_current:
            return True, angle_now if latched is None else latched
        return False, 0.0


def fault_state_class(rows: tuple[FaultInput, ...]) -> type:
    """The frozen dataclass of a fault table: one field per row, in row order, at its healthy value; the
    first two (the rudder's flag and angle) may be given by position, ``FaultState(True, alpha)``."""
    cls = make_dataclass("FaultState", [(r.name, bool if r.is_flag else float,
                                         field(default=r.healthy, kw_only=i >= 2)) for i, r in enumerate(rows)],
                         bases=(_FaultValue,), frozen=True)
    cls.__module__ = __name__
    return cls


FaultState = fault_state_class(FAULT_INPUTS)
FaultState.__doc__ = """The actuators' fault state, one field per fault input (:data:`FAULT_INPUTS`), healthy by default.

What the plant applies over a step, what a controller's oracle is told (its ``fault_*`` inputs) and what
the controller believes (then ``rudder_stuck_at_current`` is already resolved into ``rudder_stuck`` at the
latched angle: a law sees a rudder stuck at an angle or a free one). ``FaultState(True, alpha)`` is a
rudder stuck at alpha [rad]; thruster effectiveness e_i in [0, 1] (applied T_i = e_i * command) by name."""
HEALTHY = FaultState()
"""No fault."""


def declare_fault_inputs(slave, oracle: bool = False, rows: tuple[FaultInput, ...] = FAULT_INPUTS) -> None:
    """Declare the fault inputs on ``slave`` (a ``SafeSlave``): the plant's, or with ``oracle`` a controller's
    ``fault_*`` inputs. The plant's named bounds follow its parameters (``min_parameter``); the oracle's are
    the Table 1 values."""
    for r in rows:
        low, high = r.bounds()
        named = {} if oracle else {k: b for k, b in (("min_parameter", r.low), ("max_parameter", r.high))
                                   if isinstance(b, str)}
        ranged = {} if low is None else {"min": low, "max": high}
        slave.declare(r.oracle_name if oracle else r.name, "input", r.healthy,
                      r.oracle_meaning if oracle else r.meaning, r.unit,
                      **ranged, **named)


def checked_inputs(state: Optional[FaultState] = None, prefix: str = "") -> tuple[str, ...]:
    """The ranged fault inputs to check (``prefix + name``): every one with a range that is always
    checked, and, given the ``state`` being read, those whose ``checked_while`` flag is set in it."""
    return tuple(prefix + r.name for r in FAULT_INPUTS if r.low is not None
                 and (r.checked_while is None or (state is not None and getattr(state, r.checked_while))))
