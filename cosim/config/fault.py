"""A fault of a case or a sweep: what breaks, when, and how badly.

One :class:`Fault` gives both the plant's fault events (what happens to the vehicle) and the
controller's oracle events (what a controller with ``fault_info = "oracle"`` is told). Its fields are
made from the one fault table, :data:`fmu_common.faults.FAULT_INPUTS`: a field is named as the plant
input it drives, and the controller's oracle input is that name with the prefix ``fault_``; the
field's type, range and meaning are the row's. In a case file (``[fault]``) or made by a sweep from
its axes::

    [fault]
    time = 1.5                                # [s]
    rudder_stuck_angle = 0.2617993877991494   # [rad] = 15 deg, the stuck angle alpha of eq. (6)

At most one fault per actuator at a time (a rudder stuck at a given angle and at its current angle
exclude each other); a rudder fault may come with thruster faults. The angle's range is the
rudder's (eq. 6, ``auv_model.parameters``).
"""
from __future__ import annotations

import math
from typing import Any, ClassVar, Optional

from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator

from fmu_common.faults import (FAULT_INPUTS, FAULT_KINDS, ORACLE_PREFIX, FaultInput, FaultState, fault_state_class,
                               row)

__all__ = ["Fault", "FaultTimeline", "event_key", "faults_in_events", "PLANT", "CONTROLLER", "ORACLE_PREFIX",
           "PLANT_INPUTS", "CASE_FIELDS", "kind_row", "fault_of"]

PLANT = "plant"
CONTROLLER = "controller"
PLANT_INPUTS = tuple(r.name for r in FAULT_INPUTS)
"""The plant inputs a fault drives (:meth:`Fault.plant_values`); the oracle inputs are ``fault_`` + these."""
CASE_FIELDS: tuple[FaultInput, ...] = tuple(r for r in FAULT_INPUTS if r.case_meaning is not None)
"""The rows that are a ``[fault]`` field (the others are set along with one: ``sets``)."""


def _field(r: FaultInput):
    """The ``[fault]`` field of row ``r``: a flag (false: not part of the fault) or an optional number in range."""
    if r.is_flag:
        return (bool, Field(False, description=r.case_meaning))
    low, high = r.bounds()
    return (Optional[float], Field(None, ge=low, le=high, allow_inf_nan=False, description=r.case_meaning))


def _joined(names) -> str:
    names = list(names)
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"


class _FaultBase(BaseModel):
    """One fault (possibly several components at once) starting at ``time``."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    time: float = Field(ge=0.0, allow_inf_nan=False, description="[s] when the fault starts")
    table: ClassVar[tuple[FaultInput, ...]] = FAULT_INPUTS
    """the fault table the fields are made from (:func:`fault_model`)"""
    state_class: ClassVar[type] = FaultState

    @model_validator(mode="before")
    @classmethod
    def _ints_are_numbers(cls, data: Any) -> Any:
        # TOML and JSON write 2 for 2.0; strict mode would refuse an int for a float field
        if isinstance(data, dict):
            return {k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v for k, v in data.items()}
        return data

    @model_validator(mode="after")
    def _one_fault_per_actuator(self) -> "_FaultBase":
        for actuator in dict.fromkeys(r.actuator for r in self.table):
            rows = [r.name for r in self.set_rows() if r.actuator == actuator]
            if len(rows) > 1:
                raise ValueError(f"{' and '.join(rows)} exclude each other (one {actuator})")
        if self.components == ():
            raise ValueError(f"names no fault: give {_joined(r.name for r in self.table if r.case_meaning)}")
        return self

    def set_rows(self) -> list[FaultInput]:
        """The rows of the fields this fault sets, in table order."""
        return [r for r in self.table if r.case_meaning is not None
                and getattr(self, r.name) is not None and getattr(self, r.name) is not False]

    def hits(self, actuator: str) -> bool:
        """Does the fault hit ``actuator`` ("rudder", "T1", "T2")?"""
        return any(r.actuator == actuator for r in self.set_rows())

    @property
    def components(self) -> tuple[str, ...]:
        """The fault's parts, as the sweep's ``fault_type`` names them (``rudder_stuck``, ...)."""
        return tuple(r.kind or r.name for r in self.set_rows())

    def plant_values(self) -> list[tuple[str, Any]]:
        """(plant input, value) pairs that inject the fault, in the order they are applied."""
        values: list[tuple[str, Any]] = []
        for r in self.set_rows():
            values.append((r.name, getattr(self, r.name)))
            if r.sets is not None:
                values.append((r.sets, True))
        return values

    def state(self) -> FaultState:
        """The plant's fault inputs while this fault lasts (the others healthy)."""
        return self.state_class(**dict(self.plant_values()))

    def events(self, plant: str = PLANT, controller: Optional[str] = CONTROLLER) -> list[dict[str, Any]]:
        """The scenario events (OSP scenario format) of the fault: the plant's, then the controller's oracle.

        ``controller`` None: the plant's events only.
        """
        values = self.plant_values()
        events = [{"time": self.time, "model": plant, "variable": v, "action": "override", "value": x}
                  for v, x in values]
        if controller is not None:
            events += [{"time": self.time, "model": controller, "variable": ORACLE_PREFIX + v, "action": "override",
                        "value": x} for v, x in values]
        return events

    def what(self) -> str:
        """What fails, in words (degrees at this edge): the figures' label of the fault."""
        return " and ".join(r.words(getattr(self, r.name)) for r in self.set_rows())

    def describe(self) -> str:
        """One line for tables and scenario descriptions, in degrees at this edge."""
        return f"{self.what()} at {self.time:.6g} s"

    def to_data(self) -> dict[str, Any]:
        """The fault as plain data (summary.json): every field that is set, angles also in degrees."""
        d: dict[str, Any] = {"time_s": self.time, "components": list(self.components)}
        for r in self.set_rows():
            value = getattr(self, r.name)
            if r.unit == "rad":
                d.update({f"{r.name}_rad": value, f"{r.name}_deg": math.degrees(value)})
            else:
                d[r.name] = value
        return d


def fault_model(rows: tuple[FaultInput, ...]) -> type:
    """The ``[fault]`` model of a fault table: ``time`` and a field per row with a ``case_meaning``."""
    model = create_model("Fault", __base__=_FaultBase, __module__=__name__,
                         **{r.name: _field(r) for r in rows if r.case_meaning is not None})
    model.__doc__ = _FaultBase.__doc__
    model.table, model.state_class = tuple(rows), fault_state_class(rows)
    return model


Fault = fault_model(FAULT_INPUTS)
Fault.state_class = FaultState


class FaultTimeline:
    """Every fault of a run, each with its own time, in time order (stable for equal times).

    What the plant is made to suffer and what a controller with ``fault_info = "oracle"`` is told
    come from here (:meth:`events`); so do the fault-free twin (:mod:`cosim.engine.twin`) and every
    metric that needs the truth: when the first fault starts, when and how each thruster was hit,
    when the rudder stuck (:mod:`cosim.studies.analysis.metrics`). ``summary.json`` records it as data.
    """

    __slots__ = ("faults",)

    def __init__(self, faults=()):
        self.faults: tuple[Fault, ...] = tuple(sorted(faults, key=lambda f: f.time))

    def __iter__(self):
        return iter(self.faults)

    def __len__(self) -> int:
        return len(self.faults)

    def __bool__(self) -> bool:
        return bool(self.faults)

    def __eq__(self, other) -> bool:
        return isinstance(other, FaultTimeline) and self.faults == other.faults

    def __hash__(self) -> int:
        return hash(self.faults)

    def __repr__(self) -> str:
        return f"FaultTimeline({list(self.faults)!r})"

    def added(self, *faults: Fault) -> "FaultTimeline":
        return FaultTimeline(self.faults + faults)

    @property
    def first_time(self) -> Optional[float]:
        """When the first fault starts [s] (None: no fault)."""
        return self.faults[0].time if self.faults else None

    @property
    def rudder_time(self) -> Optional[float]:
        """When the rudder first sticks (at an angle or at its current angle) [s]; None if it never does."""
        times = [f.time for f in self.faults if f.hits("rudder")]
        return min(times) if times else None

    def thruster(self, k: int) -> Optional[tuple[float, float]]:
        """(time of the first loss, effectiveness at the end of the run) of thruster ``k``; None if never hit."""
        hits = [(f.time, getattr(f, f"T{k}_effectiveness")) for f in self.faults
                if getattr(f, f"T{k}_effectiveness") is not None]
        losses = [t for t, e in hits if e < 1.0]
        return None if not losses else (min(losses), float(hits[-1][1]))

    def events(self, plant: str = PLANT, controller: Optional[str] = CONTROLLER) -> list[dict[str, Any]]:
        """The scenario events of every fault, in time order (each fault's plant events, then its oracle events)."""
        return [e for f in self.faults for e in f.events(plant, controller)]

    def event_keys(self, plant: str = PLANT, controller: Optional[str] = CONTROLLER) -> frozenset:
        """The :func:`event_key` of every event :meth:`events` makes: what tells a scenario's fault events
        from its other events (the twin drops them; error messages name them ``[fault]``)."""
        return frozenset(event_key(e["time"], e["model"], e["variable"], e["value"])
                         for e in self.events(plant, controller))

    def describe(self) -> str:
        return "; ".join(f.describe() for f in self.faults)

    def to_data(self) -> list[dict[str, Any]]:
        """The faults as plain data (summary.json): every field that is set, angles also in degrees."""
        return [f.to_data() for f in self.faults]


def kind_row(kind: str) -> FaultInput:
    """The ``[fault]`` field's row of a fault kind (a sweep's ``fault_type`` part: ``rudder_stuck``, ...)."""
    for r in CASE_FIELDS:
        if (r.kind or r.name) == kind:
            return r
    raise ValueError(f"{kind!r} is no fault kind; the kinds are {', '.join(FAULT_KINDS)}")


def fault_of(time: float, values: dict[str, Any]) -> Fault:
    """The fault at ``time`` of the kinds in ``values``: {kind: its value in a sweep's units (a stuck angle
    in degrees), or anything for a flag, which is set}; ValueError when it cannot happen."""
    fields: dict[str, Any] = {"time": time}
    for kind, value in values.items():
        r = kind_row(kind)
        fields[r.name] = True if r.is_flag else r.to_value(value)
    return Fault(**fields)


def event_key(time, model: str, variable: str, value) -> tuple:
    """An override event as a comparable key: time to 1e-9 s, a number as a float (TOML's 0 is 0.0)."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    return (round(float(time), 9), model, variable, float(value) if number else value)


def faults_in_events(events, plant: str = PLANT) -> tuple[list[Fault], list]:
    """Split scenario events into the faults they inject into ``plant`` and the other events.

    A plant override of a fault input (``PLANT_INPUTS``) that injects a fault becomes a :class:`Fault`
    (those at one time become one fault: ``rudder_stuck = true`` with ``rudder_stuck_angle``, an
    effectiveness below 1; a flag set false or a value back at its healthy one is no fault); the oracle event a controller would get for it is regenerated from the
    fault, so such controller events are dropped. Raises ValueError naming the event when a fault
    input is set in a way no fault describes (``rudder_stuck = true`` without an angle, a bias).
    """
    by_time: dict[float, dict[str, Any]] = {}
    fault_keys: set = set()
    rest = []
    flags = {r.sets: r for r in FAULT_INPUTS if r.sets}      # a flag input a field sets: rudder_stuck <- its angle
    for e in events:
        if e.model == plant and e.variable in PLANT_INPUTS:
            if e.action != "override":
                raise ValueError(f"event {e.index}: {e.action} of the fault input {plant}.{e.variable} describes no "
                                 f"fault; use override (a fault) or put the fault in the case's [fault]")
            r, value = row(e.variable), e.value
            if r.is_flag and value is False:
                rest.append(e)     # a flag cleared: not a fault
                continue
            if r.name in flags:
                by_time.setdefault(e.time, {}).setdefault("_" + r.name, e)
                continue
            if not r.is_flag and r.sets is None and isinstance(value, (int, float)) and value >= r.healthy:
                rest.append(e)     # back to healthy: not a fault
                continue
            by_time.setdefault(e.time, {})[e.variable] = value
            fault_keys.add((e.time, e.variable))
        else:
            rest.append(e)
    faults = []
    for t, fields in sorted(by_time.items()):
        for flag, r in flags.items():
            set_flag = fields.pop("_" + flag, None)
            if set_flag is not None and r.name not in fields:
                others = [o.name for o in CASE_FIELDS if o.actuator == r.actuator and o is not r]
                raise ValueError(f"event {set_flag.index}: {flag} = true at {t} s without a {r.name} event at "
                                 f"the same time" + (f" (or use {_joined(others)})" if others else ""))
            if set_flag is None and r.name in fields:
                rest.extend(e for e in events if e.model == plant and e.variable == r.name and e.time == t)
                fields.pop(r.name)   # e.g. an angle set while the rudder is free: no fault yet
                fault_keys.discard((t, r.name))
        if fields:
            faults.append(Fault(time=float(t), **fields))
    oracle = {(t, ORACLE_PREFIX + v) for t, v in fault_keys} | {(t, ORACLE_PREFIX + flag) for t in by_time for flag in flags}
    rest = [e for e in rest if not (e.model != plant and (e.time, e.variable) in oracle)]
    return faults, rest
