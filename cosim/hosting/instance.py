"""One FMU instance driven through fmpy's FMU2Slave, addressed by variable name.

Resolves value references once (as fmpy's own Recorder does), keeps the FMU's log messages
(pythonfmu drops them unless logging is on, so logging is always on), turns a non-OK status
into an ``FmuError`` that carries those messages, and removes the folder ``fmpy.extract``
made when the instance is closed.

Log messages: FMI loggers are variadic, so they go through FMPy's native proxy, which formats
the message and calls *one* process-wide Python function: the last one registered with
``addLoggerProxy``. Registering a logger per instance therefore sent every instance's messages
to the most recently created instance, and to a freed ctypes thunk once that instance was
garbage-collected (a crash waiting for the next FMU message). Here every instance registers the
same module-level, never-freed dispatcher, and passes its own id as the FMU's
``componentEnvironment``, which the FMU hands back with each message; the dispatcher finds the
instance by that id. Messages of FMUs instantiated by other code (e.g. ``fmpy.simulate_fmu``)
that reach the dispatcher are printed to stderr. Memory callbacks are module-level too.

Unloading: the project's FMUs need nothing from the host at exit or unload (their binary is never
unloaded and never finalizes the host's Python; docs/hosting.md). Status: fmpy raises for any status
above fmi2Warning, which becomes an ``FmuError`` with the FMU's last reason.
"""
from __future__ import annotations

import itertools
import shutil
import sys
import threading
import weakref
from ctypes import byref, c_void_p
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Optional, Sequence

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Integer, fmi2Real, fmi2ValueReference)

_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
_CTYPE = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}


def _status(code: int) -> str:
    return _STATUS[code] if 0 <= code < len(_STATUS) else str(code)

# componentEnvironment id -> FmuInstance, for the one logger FMPy's proxy calls (see the module doc)
_BY_ENV: "weakref.WeakValueDictionary[int, FmuInstance]" = weakref.WeakValueDictionary()
_ENV_IDS = itertools.count(1)
_ENV_LOCK = threading.Lock()


def _dispatch_log(env, instance_name, status, category, message) -> None:
    try:
        target = _BY_ENV.get(int(env)) if env else None
        if target is not None:
            target._log(env, instance_name, status, category, message)
        else:
            label = _status(status)
            name = instance_name.decode("utf-8", "replace") if instance_name else "?"
            text = message.decode("utf-8", "replace") if message else ""
            print(f"[{label}] [{name}] {text}", file=sys.stderr)
    except Exception:  # noqa: BLE001 - an exception must not propagate into the FMU's C code
        pass


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch_log)
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)


class FmuError(RuntimeError):
    """An FMI call returned a non-OK status; the message includes what the FMU logged."""


@dataclass(frozen=True)
class LogMessage:
    instance: str
    status: str
    category: str
    message: str


class FmuInstance:
    """An instantiated co-simulation FMU. Use as a context manager, or call :meth:`close`."""

    def __init__(self, fmu_path: Path | str, instance_name: str,
                 on_log: Optional[Callable[[LogMessage], None]] = None):
        self.path = Path(fmu_path)
        self.name = instance_name
        self.md = read_model_description(str(self.path), validate=False)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[LogMessage] = []
        self._on_log = on_log
        self._unzipdir = extract(str(self.path))
        with _ENV_LOCK:
            self._env = next(_ENV_IDS)
            _BY_ENV[self._env] = self
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _LOGGER
        self._callbacks.allocateMemory = _ALLOCATE
        self._callbacks.freeMemory = _FREE
        self._callbacks.componentEnvironment = c_void_p(self._env)
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(byref(self._callbacks))   # (re)points FMPy's one proxy target at _LOGGER
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self._unzipdir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=instance_name)
        self._instantiated = False
        self._initialised = False      # fmi2ExitInitializationMode was called (FMI allows fmi2Terminate from then on)
        try:
            self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)
            self._instantiated = True
        except Exception as exc:
            self.close()
            raise FmuError(f"{instance_name}: could not instantiate {self.path.name}: {exc}"
                           f"{self._recent_errors()}") from None

    # ------------------------------------------------------------------ logging
    def _log(self, component, instance_name, status, category, message):
        msg = LogMessage(instance_name.decode("utf-8", "replace") if instance_name else self.name,
                         _status(status),
                         category.decode("utf-8", "replace") if category else "",
                         message.decode("utf-8", "replace") if message else "")
        self.messages.append(msg)
        if self._on_log is not None:
            self._on_log(msg)

    def _recent_errors(self) -> str:
        """The FMU's own reason for the last failure: the first line of its last error message that is
        not pythonfmu's generic wrapper (``Fatal py exception encountered: ...``)."""
        errors = [m.message for m in self.messages if m.status in ("ERROR", "FATAL", "DISCARD")]
        for message in reversed(errors):
            lines = [ln.strip() for ln in message.strip().splitlines() if ln.strip()]
            reasons = [ln for ln in lines if not ln.startswith("Fatal py exception encountered")]
            if reasons:
                return "; FMU said: " + reasons[0]
        return ("; FMU said: " + errors[-1].strip().splitlines()[0]) if errors else ""

    def _call(self, what: str, fn: Callable, *args):
        try:
            return fn(*args)
        except FMICallException as exc:
            raise FmuError(f"{self.name}: {what} failed ({exc}){self._recent_errors()}") from None

    # ------------------------------------------------------------------ variables
    def variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise KeyError(f"{self.name} ({self.path.name}) has no variable {name!r}; "
                           f"it has: {', '.join(sorted(self.variables))}") from None

    def names(self, causality: str) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == causality]

    def set(self, values: dict[str, Any]) -> None:
        by_type: dict[str, tuple[list, list]] = {}
        for name, value in values.items():
            v = self.variable(name)
            refs, vals = by_type.setdefault(v.type, ([], []))
            refs.append(v.valueReference)
            vals.append(value)
        for kind, (refs, vals) in by_type.items():
            if kind == "Real":
                self._call("setReal", self.slave.setReal, refs, [float(x) for x in vals])
            elif kind in ("Integer", "Enumeration"):
                self._call("setInteger", self.slave.setInteger, refs, [int(x) for x in vals])
            elif kind == "Boolean":
                self._call("setBoolean", self.slave.setBoolean, refs, [bool(x) for x in vals])
            elif kind == "String":
                self._call("setString", self.slave.setString, refs, [str(x) for x in vals])  # fmpy encodes

    def get(self, names: Iterable[str]) -> dict[str, Any]:
        names = list(names)
        out: dict[str, Any] = {}
        by_type: dict[str, list[str]] = {}
        for name in names:
            by_type.setdefault(self.variable(name).type, []).append(name)
        for kind, group in by_type.items():
            refs = [self.variables[n].valueReference for n in group]
            if kind == "Real":
                vals = self._call("getReal", self.slave.getReal, refs)
            elif kind in ("Integer", "Enumeration"):
                vals = self._call("getInteger", self.slave.getInteger, refs)
            elif kind == "Boolean":
                vals = [bool(x) for x in self._call("getBoolean", self.slave.getBoolean, refs)]
            else:
                vals = [x.decode() if isinstance(x, bytes) else x
                        for x in self._call("getString", self.slave.getString, refs)]
            out.update(zip(group, vals))
        return {n: out[n] for n in names}

    # ------------------------------------------------------------------ prepared access (the master's hot path)
    def reader(self, names: Sequence[str]) -> Callable[[], list]:
        """A function that returns the current values of ``names``, in that order.

        Value references are resolved and the ctypes buffers allocated once; each call is one raw
        ``fmi2Get<Type>`` per type (Strings through fmpy's ``getString``) (fmpy's ``getReal`` builds both arrays on every call, which
        was most of the master's own time per step).
        """
        calls = self._prepared(names, "Get")
        out: list = [None] * len(names)
        component = self.slave.component

        def read() -> list:
            for kind, fn, vr, n, buf, slots in calls:
                if fn is None:
                    strings = self._call("getString", self.slave.getString, vr)
                    for slot, x in zip(slots, strings):
                        out[slot] = x.decode() if isinstance(x, bytes) else x
                    continue
                status = fn(component, vr, n, buf)
                if status > 1:
                    raise FmuError(f"{self.name}: fmi2Get{kind} failed (status {_status(status)})"
                                   f"{self._recent_errors()}")
                if kind == "Boolean":
                    for i, slot in enumerate(slots):
                        out[slot] = bool(buf[i])
                else:
                    for i, slot in enumerate(slots):
                        out[slot] = buf[i]
            return list(out)

        return read

    def writer(self, names: Sequence[str]) -> Callable[[Sequence[Any]], None]:
        """A function that sets ``names`` to the values it is given (same order), prepared like :meth:`reader`.

        Strings are set through fmpy's ``setString`` (they are not on the master's hot path).
        """
        calls = self._prepared(names, "Set")
        component = self.slave.component

        def write(values: Sequence[Any]) -> None:
            for kind, fn, vr, n, buf, slots in calls:
                if fn is None:
                    self._call("setString", self.slave.setString, vr, [str(values[i]) for i in slots])
                    continue
                for i, slot in enumerate(slots):
                    buf[i] = values[slot]
                status = fn(component, vr, n, buf)
                if status > 1:
                    raise FmuError(f"{self.name}: fmi2Set{kind} failed (status {_status(status)})"
                                   f"{self._recent_errors()}")

        return write

    def _prepared(self, names: Sequence[str], direction: str) -> list[tuple]:
        """Per FMI type of ``names``: (type, raw fmi2<direction><Type> function, value reference array,
        count, value buffer, positions in ``names``); Strings with no function (fmpy's path), their
        value references as a list."""
        groups: dict[str, tuple[list[int], list[int]]] = {}
        for slot, name in enumerate(names):
            v = self.variable(name)
            refs, slots = groups.setdefault("Integer" if v.type == "Enumeration" else v.type, ([], []))
            refs.append(v.valueReference)
            slots.append(slot)
        calls = []
        for kind, (refs, slots) in groups.items():
            if kind == "String":
                calls.append((kind, None, refs, 0, None, slots))
            else:
                calls.append((kind, self.slave._functions[f"fmi2{direction}{kind}"],
                              (fmi2ValueReference * len(refs))(*refs), len(refs), (_CTYPE[kind] * len(refs))(), slots))
        return calls

    # ------------------------------------------------------------------ life cycle
    def initialize(self, start_time: float = 0.0, stop_time: Optional[float] = None,
                   parameters: Optional[dict[str, Any]] = None, inputs: Optional[dict[str, Any]] = None) -> None:
        """FMI 2.0 start-up order: setupExperiment, start values, enter init, inputs, exit init."""
        self.setup_experiment(start_time, stop_time)
        if parameters:
            self.set(parameters)
        self.enter_initialization()
        if inputs:
            self.set(inputs)
        self.exit_initialization()

    # The three steps of :meth:`initialize`, for a master that initialises several FMUs in lockstep.
    def setup_experiment(self, start_time: float = 0.0, stop_time: Optional[float] = None) -> None:
        self._call("setupExperiment", self.slave.setupExperiment, None, start_time, stop_time)

    def enter_initialization(self) -> None:
        self._call("enterInitializationMode", self.slave.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._initialised = True
        self._call("exitInitializationMode", self.slave.exitInitializationMode)

    def do_step(self, t: float, h: float) -> None:
        self._call(f"doStep at t = {t:.6g}", self.slave.doStep, t, h)

    def get_state(self):
        return self._call("getFMUstate", self.slave.getFMUstate)

    def set_state(self, state) -> None:
        self._call("setFMUstate", self.slave.setFMUstate, state)

    def free_state(self, state) -> None:
        self._call("freeFMUstate", self.slave.freeFMUstate, state)

    def close(self) -> None:
        """Terminate and free the instance, then delete the extracted folder. Safe to call twice."""
        if getattr(self, "_instantiated", False):
            self._instantiated = False
            if self._initialised:
                try:
                    self.slave.terminate()
                except Exception:  # noqa: BLE001 - freeing matters more than a terminate status
                    pass
            try:
                self.slave.fmi2FreeInstance(self.slave.component)
            except Exception:  # noqa: BLE001
                pass
            try:
                self.slave.freeLibrary()
            except Exception:  # noqa: BLE001
                pass
        if getattr(self, "_unzipdir", None):
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            self._unzipdir = None

    def __enter__(self) -> "FmuInstance":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
