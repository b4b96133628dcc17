"""What :class:`fmu_common.fmi2.Component` does with instances made from values: the FMU state (save,
check, restore, also into another instance with other parameters) and the outputs asked for in
Initialization Mode (from an initialised copy). See docs/hosting.md, "What each call answers"."""
from __future__ import annotations

import json
from typing import Any, Optional

from pythonfmu.enums import Fmi2Causality, Fmi2Variability

INSTANTIATED = "instantiated"
INITIALISATION = "initialization mode"
STEPPING = "step mode"
TERMINATED = "terminated"
FAILED = "failed"
_STATE_KEY = "__fmi2__"
KINDS = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
"""The FMI 2.0 value types and the Python type each value is converted to."""


def host_sets(row: tuple) -> bool:
    """True for a variable the host may set (before initialisation): an input or a parameter, not constant,
    with a setter. ``row``: a Component table row (name, type, causality, variability, variable)."""
    _, _, causality, variability, var = row
    return causality in (Fmi2Causality.input, Fmi2Causality.parameter) and variability != Fmi2Variability.constant \
        and var.setter is not None


class FmuStateMixin:
    """The FMU state and the Initialization Mode outputs of a Component (its ``slave``, ``table``, ``state``)."""

    def _get_initial(self, kind: str, vrs: tuple) -> list | int:
        """fmi2Get<kind> in Initialization Mode: inputs and parameters as set; an output (an InitialUnknown,
        which depends on everything set so far) from an initialised copy of this instance with those values,
        made again only when one of them changed."""
        what = f"fmi2Get{kind}"
        rows = self._variables(what, kind, vrs)
        if isinstance(rows, int):
            return rows
        source = {vr: row[4] for vr, row in zip(vrs, rows)}
        if any(row[2] == Fmi2Causality.output for row in rows):
            try:
                copy = self._initialised_copy()
            except Exception as exc:  # noqa: BLE001 - the reason goes to the host
                return self._refuse(f"{what} in Initialization Mode: the outputs cannot be computed from the "
                                    f"values set so far: {exc}")
            source.update({vr: copy.vars[vr] for vr, row in zip(vrs, rows) if row[2] == Fmi2Causality.output})
        convert = KINDS[kind]
        try:
            return [convert(source[vr].getter()) for vr in vrs]
        except Exception as exc:  # noqa: BLE001
            return self._refuse(f"{what} failed: {exc}")

    def _values_set(self) -> tuple:
        """The experiment and (name, value) of every input and parameter as set now: what the outputs of
        an initialised instance depend on."""
        return (self.experiment,) + tuple((row[0], row[4].getter()) for _, row in sorted(self.table.items())
                                          if host_sets(row))

    def _initialised_copy(self):
        values = self._values_set()
        if self._trial is None or self._trial[0] != values:
            self._trial = (values, self._initialised(dict(values[1:]), self.experiment))
        return self._trial[1]

    def _initialised(self, values: dict, experiment: tuple, initialise: bool = True):
        """A new slave of this FMU: set up with ``experiment``, ``values`` (by variable name) set and, with
        ``initialise``, out of Initialization Mode (its law built). Its log messages are dropped: the same
        are said when this instance itself is initialised."""
        slave = self._cls(**self._kwargs)
        slave.setup_experiment(*experiment)
        slave.enter_initialization_mode()
        by_name = {var.name: var for var in slave.vars.values()}
        for name, value in values.items():
            by_name[name].setter(value)
        if initialise:
            (slave.fmi_exit_initialization if self._safe else slave.exit_initialization_mode)()
        getattr(slave, "log_queue", []).clear()
        return slave

    # ------------------------------------------------------------------ FMU state
    def get_fmu_state(self) -> dict | int:
        try:
            state = self.slave.fmu_state() if self._safe else self.slave._get_fmu_state()
        except Exception as exc:  # noqa: BLE001
            return self._refuse(f"fmi2GetFMUstate failed: {exc}")
        state[_STATE_KEY] = {"guid": self.guid, "state": self.state, "failure": self.failure,
                             "refused_at": self.refused_at, "last_successful_time": self.last_successful_time,
                             "experiment": list(self.experiment)}
        return state

    def _not_mine(self, state: Any) -> Optional[str]:
        """Why ``state`` is not a state of this FMU (None: it is): another FMU's or build's (GUID), or one
        with a variable missing or of the wrong type."""
        fmi = state.get(_STATE_KEY) if isinstance(state, dict) else None
        if not isinstance(fmi, dict) or fmi.get("state") not in (INSTANTIATED, INITIALISATION, STEPPING,
                                                                  TERMINATED, FAILED):
            return "not a state of this FMU"
        if fmi.get("guid") != self.guid:
            return f"a state of another FMU or build (GUID {fmi.get('guid')!r}; this FMU's is {self.guid!r})"
        for name, kind, *_ in self.table.values():
            value = state.get(name)
            ok = {"Real": isinstance(value, (int, float)), "Integer": isinstance(value, int),
                  "Boolean": isinstance(value, (bool, int)), "String": isinstance(value, str)}.get(kind, True)
            if name not in state or not ok or (kind != "Boolean" and isinstance(value, bool)):
                return f"not a state of this FMU (variable {name!r}: {value!r})"
        return None

    def set_fmu_state(self, state: Any) -> int:
        """Restore a state of this FMU, in this instance or another of it, whatever it was set to: when the
        state's parameters or experiment differ from the instance's (or the instance is not initialised as the
        state was), a new slave is made from the state's values, initialised, and restored. A state that is not
        this FMU's, or whose restore fails, is refused and nothing changes."""
        why = self._not_mine(state)
        if why is not None:
            return self._refuse(f"fmi2SetFMUstate: {why}; nothing changed")
        state = dict(state)
        fmi = state.pop(_STATE_KEY)
        experiment = tuple(fmi["experiment"])
        restore = (lambda slave, st: slave.restore_fmu_state(st)) if self._safe else \
            (lambda slave, st: slave._set_fmu_state(st))
        try:
            if self._rebuild_for(state, fmi["state"], experiment):
                settable = sorted(row[0] for row in self.table.values() if host_sets(row))
                slave = self._initialised({k: state[k] for k in settable}, experiment,
                                          initialise=fmi["state"] in (STEPPING, TERMINATED))
                restore(slave, state)
                self._adopt(slave)
            else:
                backup = self.get_fmu_state()
                backup.pop(_STATE_KEY)
                try:
                    restore(self.slave, state)
                except Exception:
                    restore(self.slave, backup)
                    raise
        except Exception as exc:  # noqa: BLE001 - the reason goes to the host; the instance is as it was
            return self._refuse(f"fmi2SetFMUstate failed, nothing changed: {exc}")
        self.state, self.failure, self.refused_at = fmi["state"], fmi["failure"], fmi["refused_at"]
        self.last_successful_time = fmi["last_successful_time"]
        self.experiment = experiment
        self._trial = None
        return self._collect()

    def _rebuild_for(self, state: dict, fmi_state: str, experiment: tuple) -> bool:
        """True when restoring ``state`` needs a new slave: the parameters or the experiment it was made with
        differ from this instance's, this instance failed, or it is not initialised as the state's was."""
        initialised = (STEPPING, TERMINATED)
        return self.state == FAILED or (fmi_state in initialised) != (self.state in initialised) or \
            experiment != self.experiment or any(state[row[0]] != row[4].getter() for row in self.table.values()
                                                 if row[2] == Fmi2Causality.parameter)

    def serialize_fmu_state(self, state: Any) -> bytes | int:
        if not isinstance(state, dict) or _STATE_KEY not in state:
            return self._refuse("fmi2SerializeFMUstate: not a state of this FMU")
        try:
            return json.dumps(state).encode("utf-8")
        except (TypeError, ValueError) as exc:
            return self._refuse(f"fmi2SerializeFMUstate failed: {exc}")

    def deserialize_fmu_state(self, data: bytes) -> dict | int:
        try:
            state = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            return self._refuse(f"fmi2DeSerializeFMUstate: not a serialised state of this FMU: another FMU's or "
                                f"build's, or a corrupt one ({exc}); nothing changed")
        why = self._not_mine(state)
        if why is not None:
            return self._refuse(f"fmi2DeSerializeFMUstate: {why}")
        return state
