"""The Python half of the project's FMI 2.0 binary (``fmu_common/native/fmi2_python.c``).

The C binary takes the GIL, calls one method of :class:`Component` per FMI call, converts the
answer and hands the queued messages to the host's logger. Everything FMI 2.0 asks of a
co-simulation slave is decided here, once for every FMU:

* **the state machine** (instantiated, initialisation mode, stepping, terminated, failed): a call
  that FMI 2.0 does not allow in the current state is refused with ``fmi2Error`` and a logged
  reason, and changes nothing, so the instance stays usable (a ``doStep`` before initialisation
  does not spoil a later proper initialisation);
* **value references and types**: an unknown value reference, a type mismatch (``fmi2GetBoolean``
  on a Real), an output set, a fixed parameter set after initialisation: ``fmi2Error``, nothing is
  set, a getter returns no values;
* **doStep**: a step size that is not finite and > 0 (or a non-finite time) is ``fmi2Error``
  from every FMU; a refused input (the slave raises :class:`fmu_common.status.InputError`) is
  ``fmi2Discard`` with the state kept and ``fmi2Terminated`` false, and the same step asked again
  with the input still refused is ``fmi2Error`` naming the input (a persistent bad input: no host
  retries forever); any other failure is ``fmi2Error`` and the instance is failed until
  ``fmi2Reset`` or ``fmi2SetFMUstate``;
* **a failed initialisation** is ``fmi2Error`` with the reason; the instance can be freed, reset,
  and its values read;
* **messages**: a call that logged a warning answers ``fmi2Warning``; warnings and errors reach
  the host's logger whatever ``loggingOn`` says, OK-level messages only with logging on (and the
  categories of ``fmi2SetDebugLogging``).

It drives any pythonfmu ``Fmi2Slave``; with :class:`fmu_common.slave.SafeSlave` it uses the
slave's raising hooks (``fmi_exit_initialization``, ``fmi_step``), with a plain ``Fmi2Slave`` its
pythonfmu methods (``do_step`` returning False is a refused step).
"""
from __future__ import annotations

import importlib
import math
import re
import threading
import traceback
from pathlib import Path
from typing import Any, Callable, Optional

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Variability

from .fmi2_state import (KINDS, FAILED, INITIALISATION, INSTANTIATED, STEPPING, TERMINATED, FmuStateMixin,
                         host_sets)
from .status import ERROR, OK, WARNING, DISCARD, InputError

_CLASSES: dict[str, type] = {}          # slave module name -> its slave class
_GUIDS: dict[tuple, Optional[str]] = {}   # (modelDescription.xml, mtime, size) -> its guid
_ROOT = __name__[:-len("fmu_common.fmi2")]
"""``_auvfmu_<digest>.``: the private package this copy was loaded into (:mod:`fmu_common.bundle`); "" when imported plainly."""
_GUID = re.compile(rb'<fmiModelDescription[^>]*?\sguid="([^"]*)"', re.S)
STOP_TOLERANCE = 1e-9
"""A step may end past a defined stop time by this much (relative, at least 1e-9 s): the rounding of a time
summed step by step, not a step of its own."""
_CALLS = threading.RLock()
"""Held by every call into an instance of this copy's FMUs: the instances of one build share module-level
caches and buffers (compiled functions, the trim solver), so calls from several threads take turns. The GIL
serialises the Python anyway; the lock makes each FMI call atomic, so results do not depend on the threads."""


def instantiate(messages: list, instance_name: str, resources: str, guid: str, visible: int,
                logging_on: int) -> "Component":
    """fmi2Instantiate: the Component of a new slave of the FMU whose resources folder this is.
    Raises with the reason (the binary logs it and returns NULL)."""
    folder = Path(resources)
    declared = _declared_guid(folder)
    if declared is not None and guid != declared:
        raise ValueError(f"the GUID {guid!r} is not this FMU's ({declared!r} in modelDescription.xml)")
    module_name = (folder / "slavemodule.txt").read_text().strip()
    with _CALLS:
        return Component(messages, _slave_class(module_name), instance_name, str(folder), bool(visible),
                         bool(logging_on), guid)


def _declared_guid(folder: Path) -> Optional[str]:
    """The GUID in the modelDescription.xml beside ``folder`` (None if there is none to read)."""
    md = folder.parent / "modelDescription.xml"
    try:
        st = md.stat()
    except OSError:
        return None
    key = (str(md), st.st_mtime_ns, st.st_size)     # a folder extracted again may hold another build
    if key not in _GUIDS:
        try:
            match = _GUID.search(md.read_bytes()[:4096])
        except OSError:
            match = None
        if len(_GUIDS) > 64:
            _GUIDS.clear()
        _GUIDS[key] = match.group(1).decode() if match else None
    return _GUIDS[key]


def _slave_class(module_name: str) -> type:
    """The Fmi2Slave subclass of the slave module with the longest MRO (as pythonfmu's builder picks it)."""
    if module_name not in _CLASSES:
        module = importlib.import_module(_ROOT + module_name)
        found = [v for v in vars(module).values()
                 if isinstance(v, type) and issubclass(v, Fmi2Slave) and v is not Fmi2Slave]
        if not found:
            raise ImportError(f"module {module_name} defines no Fmi2Slave subclass")
        _CLASSES[module_name] = max(found, key=lambda cls: len(cls.__mro__))
    return _CLASSES[module_name]


def _label(enum) -> str:
    return getattr(enum, "name", "continuous")   # pythonfmu leaves an unstated variability as None


class Component(FmuStateMixin):
    """One FMU instance as FMI 2.0 sees it: its slave, FMI state, logging and last step."""

    def __init__(self, messages: list, cls: type, instance_name: str, resources: str, visible: bool,
                 logging_on: bool, guid: str = ""):
        self.messages = messages
        self.guid = guid
        self._cls = cls
        self._kwargs = {"instance_name": instance_name, "resources": resources, "visible": visible}
        self.name = instance_name
        self.logging_on = logging_on
        self.categories: Optional[set[str]] = None
        self._new_slave()

    def _new_slave(self) -> None:
        self._adopt(self._cls(**self._kwargs))
        self.state = INSTANTIATED
        self.failure: Optional[str] = None       # why the instance is failed (state FAILED)
        self.refused_at: Optional[float] = None  # the time of a Discarded step, until a step succeeds
        self.experiment = (0.0, None, None)      # fmi2SetupExperiment's (start, stop or None, tolerance or None)
        self.last_successful_time = 0.0
        self._trial: Optional[tuple] = None      # (values set, initialised copy): outputs in Initialization Mode

    def _adopt(self, slave) -> None:
        """Make ``slave`` this instance's slave: its variable table and the hot path's getters and setters."""
        self.slave = slave
        self.table: dict[int, tuple] = {}
        for vr, var in self.slave.vars.items():
            self.table[vr] = (var.name, type(var).__name__, var.causality, var.variability, var)
        # the hot path: per type, value reference -> getter / setter where the call is valid
        self._getters = {k: {} for k in KINDS}
        self._setters = {INSTANTIATED: {k: {} for k in KINDS}, STEPPING: {k: {} for k in KINDS}}
        self._setters[INITIALISATION] = self._setters[INSTANTIATED]
        for vr, row in self.table.items():
            _, kind, causality, variability, var = row
            if kind not in KINDS:
                continue
            self._getters[kind][vr] = var.getter
            if host_sets(row):
                self._setters[INSTANTIATED][kind][vr] = var.setter
                if causality == Fmi2Causality.input or variability == Fmi2Variability.tunable:
                    self._setters[STEPPING][kind][vr] = var.setter
        self._safe = hasattr(self.slave, "fmi_step")
        self._collect()

    # ------------------------------------------------------------------ messages and statuses
    def _collect(self, status: int = OK) -> int:
        """Move the slave's queued messages to the host's list; the call's status (a warning
        logged makes an OK call a Warning)."""
        queue = getattr(self.slave, "log_queue", None)
        if queue:
            for m in queue:
                level = int(m.status)
                if level > OK or self._wanted(m.category):
                    self.messages.append((level, m.category or "logAll", str(m.msg).replace("%%", "%")))
                if level == WARNING and status == OK:
                    status = WARNING
            queue.clear()
        return status

    def _wanted(self, category: Optional[str]) -> bool:
        return self.logging_on and (self.categories is None or category in self.categories or "logAll" in self.categories)

    def _say(self, status: int, text: str) -> int:
        category = {WARNING: "logStatusWarning", DISCARD: "logStatusDiscard", ERROR: "logStatusError"}.get(status, "logAll")
        if status > OK or self._wanted(category):
            self.messages.append((status, category, f"[{self.name}] {text}"))
        return status

    def _refuse(self, text: str) -> int:
        """An invalid call: fmi2Error with the reason, nothing changed."""
        self._collect()
        return self._say(ERROR, text)

    def _fail(self, where: str, exc: BaseException) -> int:
        """A failure inside the slave: the instance is failed until reset or setFMUstate."""
        self.failure = f"{where} failed: {exc}"
        self.state = FAILED
        if hasattr(self.slave, "_failure"):
            self.slave._failure = self.failure
        self._collect()
        return self._say(ERROR, f"{self.failure}\n{traceback.format_exc()}")

    def _in(self, what: str, *states: str) -> Optional[int]:
        """None if the state is one of ``states``, else the refusal of ``what``."""
        if self.state in states:
            return None
        if self.state == FAILED:
            return self._refuse(f"{what} refused: instance failed earlier ({self.failure})")
        return self._refuse(f"{what} is not allowed in state '{self.state}'")

    def _run(self, what: str, fn: Callable[[], Any]) -> int:
        """Call a slave hook; any exception fails the instance."""
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - every exception becomes a status
            return self._fail(what, exc)
        return self._collect()

    # ------------------------------------------------------------------ life cycle
    def set_debug_logging(self, on: int, categories: tuple) -> int:
        known = set(getattr(self.slave, "log_categories", {}))
        unknown = [c for c in categories if c not in known]
        if unknown:
            return self._refuse(f"fmi2SetDebugLogging: unknown log categories {unknown}; known: {sorted(known)}")
        self.logging_on = bool(on)
        self.categories = set(categories) if categories else None
        return OK

    def setup_experiment(self, tolerance_defined: int, tolerance: float, start: float, stop_defined: int,
                         stop: float) -> int:
        refused = self._in("fmi2SetupExperiment", INSTANTIATED)
        if refused is not None:
            return refused
        if not math.isfinite(start) or (stop_defined and not (math.isfinite(stop) and stop >= start)):
            return self._refuse(f"fmi2SetupExperiment: start time {start!r} and stop time {stop!r} "
                                "must be finite with stop >= start")
        experiment = (start, stop if stop_defined else None, tolerance if tolerance_defined else None)
        status = self._run("setupExperiment", lambda: self.slave.setup_experiment(*experiment))
        if status <= WARNING:
            self.experiment = experiment
            self.last_successful_time = start
        return status

    def enter_initialization_mode(self) -> int:
        refused = self._in("fmi2EnterInitializationMode", INSTANTIATED)
        if refused is not None:
            return refused
        status = self._run("enterInitializationMode", self.slave.enter_initialization_mode)
        if self.state == INSTANTIATED:
            self.state = INITIALISATION
        return status

    def exit_initialization_mode(self) -> int:
        refused = self._in("fmi2ExitInitializationMode", INITIALISATION)
        if refused is not None:
            return refused
        self._trial = None
        hook = self.slave.fmi_exit_initialization if self._safe else self.slave.exit_initialization_mode
        try:
            hook()
        except Exception as exc:  # noqa: BLE001
            self.failure = f"initialisation failed: {exc}"
            self.state = FAILED
            if hasattr(self.slave, "_failure"):
                self.slave._failure = self.failure
            self._collect()
            return self._say(ERROR, f"{self.failure}\n{traceback.format_exc()}")
        self.state = STEPPING
        return self._collect()

    def do_step(self, t: float, h: float, no_prior: int) -> int:  # noqa: ARG002 - no state is kept anyway
        if self.state != STEPPING or not (0.0 < h < math.inf and -math.inf < t < math.inf):   # NaN fails too
            refused = self._in(f"fmi2DoStep at t = {t!r}", STEPPING)
            return refused if refused is not None else self._refuse(
                f"fmi2DoStep at t = {t!r}: the communication step size {h!r} must be finite and > 0 (and the "
                "time finite); nothing was done")
        stop = self.experiment[1]
        if stop is not None and t + h - stop > STOP_TOLERANCE * max(1.0, abs(stop)):
            return self._refuse(f"fmi2DoStep from t = {t!r} by {h!r} ends past the stop time {stop!r} given to "
                                "fmi2SetupExperiment; nothing was done")
        try:
            if self._safe:
                self.slave.fmi_step(t, h)
            elif not self.slave.do_step(t, h):
                raise InputError("the slave refused the step")
        except InputError as exc:
            first = len(self.messages)
            self._collect()
            if self.refused_at == t:
                return self._say(ERROR, f"step at t = {t!r} refused again, state unchanged: {exc} (the input is still "
                                        f"refused: fix it, or reset or restore the FMU)")
            self.refused_at = t
            if not self._safe and any(m[0] >= WARNING for m in self.messages[first:]):
                return DISCARD       # a plain Fmi2Slave that refused its step has said why itself
            return self._say(DISCARD, f"step at t = {t!r} refused, state unchanged: {exc}")
        except Exception as exc:  # noqa: BLE001
            return self._fail(f"step at t = {t!r}", exc)
        self.refused_at = None
        self.last_successful_time = t + h
        return self._collect() if self.slave.log_queue else OK

    def cancel_step(self) -> int:
        return self._refuse("fmi2CancelStep: no step is pending (doStep never returns fmi2Pending)")

    def terminate(self) -> int:
        refused = self._in("fmi2Terminate", STEPPING, FAILED)
        if refused is not None:
            return refused
        status = self._run("terminate", self.slave.terminate) if self.state == STEPPING else self._collect()
        self.state = TERMINATED if status <= WARNING else self.state
        return status

    def reset(self) -> int:
        try:
            self._new_slave()
        except Exception as exc:  # noqa: BLE001
            return self._fail("reset", exc)
        return OK

    def free(self) -> int:
        self._collect()
        self.slave = None
        self.table, self._getters, self._setters = {}, {}, {}
        return OK

    # ------------------------------------------------------------------ values
    def _variables(self, what: str, kind: str, vrs: tuple) -> list | int:
        out = []
        for vr in vrs:
            row = self.table.get(vr)
            if row is None:
                return self._refuse(f"{what}: unknown value reference {vr}")
            if row[1] != kind:
                return self._refuse(f"{what}: value reference {vr} ({row[0]}) is a {row[1]}, not a {kind}")
            out.append(row)
        return out

    def _settable(self, row: tuple) -> Optional[str]:
        """Why variable ``row`` cannot be set now (None: it can)."""
        name, _, causality, variability, var = row
        if not host_sets(row):
            return f"{name} is {_label(causality)}, {_label(variability)}: never set by the host"
        if self.state in (INSTANTIATED, INITIALISATION):
            return None
        if self.state == STEPPING:
            if causality == Fmi2Causality.input or variability == Fmi2Variability.tunable:
                return None
            return f"{name} is a {variability.name} parameter: it cannot change after initialisation"
        if self.state == FAILED:
            return f"refused: instance failed earlier ({self.failure})"
        return f"nothing can be set in state '{self.state}'"

    def _set(self, kind: str, vrs: tuple, values: tuple) -> int:
        table = self._setters.get(self.state)
        if table is not None and not (kind == "String" and None in values):
            setters = table[kind]
            try:
                fns = [setters[vr] for vr in vrs]
            except KeyError:
                return self._set_refusal(kind, vrs, values)
            try:
                for fn, value in zip(fns, values):
                    fn(value)
            except Exception as exc:  # noqa: BLE001
                return self._refuse(f"fmi2Set{kind} failed: {exc}")
            return OK if not self.slave.log_queue else self._collect()
        return self._set_refusal(kind, vrs, values)

    def _set_refusal(self, kind: str, vrs: tuple, values: tuple) -> int:
        """The reason why a set is refused (the slow path; it sets if nothing is wrong after all)."""
        what = f"fmi2Set{kind}"
        rows = self._variables(what, kind, vrs)
        if isinstance(rows, int):
            return rows
        for row in rows:
            why = self._settable(row)
            if why is not None:
                return self._refuse(f"{what}: {why}; nothing was set")
        if kind == "String" and None in values:
            return self._refuse(f"{what}: a NULL string; nothing was set")
        try:
            for row, value in zip(rows, values):
                row[4].setter(value)
        except Exception as exc:  # noqa: BLE001
            return self._refuse(f"{what} failed: {exc}")
        return OK if not self.slave.log_queue else self._collect()

    def _get(self, kind: str, vrs: tuple) -> list | int:
        if self.state == INITIALISATION:
            return self._get_initial(kind, vrs)
        if self.state != INSTANTIATED:
            getters = self._getters[kind]
            try:
                fns = [getters[vr] for vr in vrs]
            except KeyError:
                return self._get_refusal(kind, vrs)
            convert = KINDS[kind]
            try:
                return [convert(fn()) for fn in fns]
            except Exception as exc:  # noqa: BLE001
                return self._refuse(f"fmi2Get{kind} failed: {exc}")
        return self._get_refusal(kind, vrs)

    def _get_refusal(self, kind: str, vrs: tuple) -> list | int:
        what = f"fmi2Get{kind}"
        if self.state == INSTANTIATED:
            return self._refuse(f"{what} is not allowed before fmi2EnterInitializationMode")
        rows = self._variables(what, kind, vrs)
        if isinstance(rows, int):
            return rows
        convert = KINDS[kind]
        try:
            return [convert(row[4].getter()) for row in rows]
        except Exception as exc:  # noqa: BLE001
            return self._refuse(f"{what} failed: {exc}")

    def set_real(self, vrs, values): return self._set("Real", vrs, values)
    def set_integer(self, vrs, values): return self._set("Integer", vrs, values)
    def set_boolean(self, vrs, values): return self._set("Boolean", vrs, values)
    def set_string(self, vrs, values): return self._set("String", vrs, values)
    def get_real(self, vrs): return self._get("Real", vrs)
    def get_integer(self, vrs): return self._get("Integer", vrs)
    def get_boolean(self, vrs): return self._get("Boolean", vrs)
    def get_string(self, vrs): return self._get("String", vrs)

    # ------------------------------------------------------------------ status inquiry
    def status_value(self, kind: int, type_name: str) -> tuple | int:
        """fmi2Get<Type>Status: (status, value). fmi2LastSuccessfulTime (2) and fmi2Terminated (3)
        are answered; a pending step never exists (fmi2DoStepStatus, fmi2PendingStatus: Discard)."""
        if self.state == INSTANTIATED:
            return self._refuse("fmi2Get*Status is not allowed before initialisation")
        if kind == 2 and type_name == "real":
            return (OK, self.last_successful_time)
        if kind == 3 and type_name == "boolean":
            return (OK, False)         # the FMU never asks to end the simulation
        self._say(DISCARD, f"fmi2Get{type_name.capitalize()}Status: status kind {kind} is not available "
                           "(no asynchronous steps)")
        return DISCARD


def _locked(method: Callable) -> Callable:
    def call(self, *args):
        with _CALLS:
            return method(self, *args)
    call.__name__, call.__doc__ = method.__name__, method.__doc__
    return call


for _name in [n for n in dir(Component) if not n.startswith("_") and callable(getattr(Component, n))]:
    setattr(Component, _name, _locked(getattr(Component, _name)))
