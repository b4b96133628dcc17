"""SafeSlave: the pythonfmu ``Fmi2Slave`` base class of every FMU here.

What FMI status a call gets is decided once, by the FMUs' own binary and its Python half
(``fmu_common.fmi2``); a slave only says what happened (``fmu_common.status``):

* ``fmi_step`` raises :class:`InputError` for a refused input (a non-finite value, or one outside its
  declared ``[min, max]`` or plausibility limit): the step is refused and the state kept; anything
  else it raises is a failure of the instance;
* ``fmi_exit_initialization`` raises with the reason when a parameter or initial input is refused
  or the set-up fails;
* a warning logged during a call (``warning``) makes its status ``fmi2Warning``.

It also adds what pythonfmu's ``Real`` cannot express: ``unit``, ``min``, ``max`` on every
variable, the ``<UnitDefinitions>`` element and ``<InitialUnknowns>`` (so fmpy's validation is
clean), and internal state (integrator, latches, warm starts) in the FMU state.
"""
from __future__ import annotations

import math
import traceback
import weakref
from typing import Any, Optional
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from .settings import setting_rows
from .status import InputError
from .units import base_unit_attributes

_CAUSALITY = {
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "parameter": Fmi2Causality.parameter,
    "local": Fmi2Causality.local,
}
_INTERNAL_STATE_KEY = "__internal_state__"


def samples_in_step(h: float, sample_time: float) -> int:
    """How many samples of ``sample_time`` a communication step ``h`` runs: a whole number >= 1, else 0 (a
    sampled slave refuses such a step; the case check refuses it before a run)."""
    n = h / sample_time
    return int(round(n)) if abs(n - round(n)) <= 1e-6 and round(n) >= 1 else 0


class SafeSlave(Fmi2Slave):
    """Base class of every FMU here. Subclasses implement the ``on_*`` hooks, not the callbacks."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._meta: dict[str, dict[str, Any]] = {}
        self._failure: Optional[str] = None
        self._weak_self = weakref.ref(self)
        self._checked: Optional[tuple[str, ...]] = None
        self._real_outputs: tuple[str, ...] = ()

    # ----------------------------------------------------------------- declaration
    def declare(self, name: str, causality: str, start: Any, description: str, unit: str | None = None,
                min: float | None = None, max: float | None = None, tunable: bool = False,
                limit: float | None = None, choices: tuple[str, ...] | None = None,
                min_parameter: str | None = None, max_parameter: str | None = None,
                required: bool = False) -> None:
        """Register variable ``name`` (stored as the attribute of that name) with its metadata.

        The type follows ``start``: bool -> Boolean, int -> Integer, float -> Real, str -> String.
        Parameters are fixed unless ``tunable``; outputs are calculated (listed in InitialUnknowns).
        ``min``/``max`` go into modelDescription.xml. An input or parameter without them gets the
        plausibility limit ``|value| <= limit`` (default: :data:`PLAUSIBLE` by unit), stated in its
        description. Out-of-range or non-finite values are refused (see :meth:`refusal`).

        What FMI 2.0's attributes cannot say goes into the variable's ``<Annotations>`` (tool
        :data:`ANNOTATION_TOOL`, read back by a master before a run): ``choices`` of a String;
        ``min_parameter``/``max_parameter``, parameters whose values bound a Real (e.g. a stuck
        rudder angle within the plant's own rudder range); ``required``, an input the port contract
        needs fed by a connection.
        """
        if choices is not None:
            description = f"{description} (one of: {', '.join(choices)})"
        if causality in ("input", "parameter") and isinstance(start, float) and min is None and max is None:
            limit = PLAUSIBLE.get(unit, PLAUSIBLE_DEFAULT) if limit is None else limit
            description = f"{description} (refused beyond +-{limit:g}{' ' + unit if unit and unit != '1' else ''})"
        else:
            limit = None
        setattr(self, name, start)
        kw: dict[str, Any] = {"causality": _CAUSALITY[causality], "description": description}
        if causality == "parameter":
            kw["variability"] = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
        if causality == "output":
            kw["initial"] = Fmi2Initial.calculated
        kind = {bool: Boolean, int: Integer, float: Real, str: String}[type(start)]
        if kind is not Real and causality != "parameter":
            kw["variability"] = Fmi2Variability.discrete
        if kind is Real and causality != "output":
            kw["start"] = float(start)
        # getter and setter through a weak reference: with pythonfmu's default closures over self every
        # instance is a reference cycle, freed only by the garbage collector long after fmi2FreeInstance
        me = self._weak_self
        self.register_variable(kind(name, getter=lambda: getattr(me(), name),
                                    setter=lambda value: setattr(me(), name, value), **kw))
        self._meta[name] = {"unit": unit, "min": min, "max": max, "kind": kind.__name__, "limit": limit,
                            "causality": causality,
                            "rule": None if not (choices or min_parameter or max_parameter or required) else
                            (None if choices is None else tuple(choices), min_parameter, max_parameter, required)}

    def declare_settings(self, settings_cls, prefix: str = "", skip: tuple[str, ...] = ()) -> None:
        """Declare one parameter per FMU setting of the dataclass ``settings_cls``
        (:func:`fmu_common.settings.setting`): name, default, doc, unit and range come from the field."""
        for row in setting_rows(settings_cls):
            if row["name"] in skip:
                continue
            default = row["default"]
            self.declare(row["name"], "parameter", default if isinstance(default, (bool, int, str)) else float(default),
                         prefix + row["doc"], row["unit"], min=row["min"], max=row["max"], choices=row["choices"])

    def read_settings(self, settings_cls, **fixed):
        """An instance of ``settings_cls`` made from this FMU's parameters of its FMU settings (each as the
        type of its default), ``fixed`` for its other fields: the one way a law gets its settings."""
        values = {row["field"]: type(row["default"])(getattr(self, row["name"])) for row in setting_rows(settings_cls)}
        return settings_cls(**values, **fixed)

    def on_exit_initialization(self) -> None:
        """Validate parameters and set up; raise ValueError with a message on bad input."""

    def on_step(self, t: float, h: float) -> None:
        """Advance from t to t + h; raise ``InputError`` to refuse a step without latching."""
        raise NotImplementedError

    def on_terminate(self) -> None:
        """Release resources."""

    def internal_state(self) -> dict[str, Any]:
        """JSON-able copy of state that is not a registered variable (saved in the FMU state)."""
        return {}

    def restore_internal_state(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`internal_state`."""

    # ----------------------------------------------------------------- helpers
    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: Optional[str] = None, debug=None):  # noqa: ARG002
        """pythonfmu's ``log`` with every ``%`` doubled.

        FMI 2.0 defines the logger's message as a printf *format*. pythonfmu's own binary (still in an
        FMU built with ``build_script(own_binary=False)``, the speed study's comparison) hands the text
        over as the format, so a ``%s`` in a message (a parameter value, a URL-encoded path) made hosts
        read arguments that were never passed: hence the doubling. Our binary passes the
        text as the argument of ``"%s"``, and ``fmu_common.fmi2`` undoes the doubling first.
        """
        super().log(str(msg).replace("%", "%%"), status, category)

    def error(self, message: str) -> None:
        self.log(f"[{self.instance_name}] {message}", Fmi2Status.error)

    def warning(self, message: str) -> None:
        self.log(f"[{self.instance_name}] {message}", Fmi2Status.warning)

    def info(self, message: str) -> None:
        self.log(f"[{self.instance_name}] {message}", Fmi2Status.ok)

    def first_nonfinite(self, causality: str) -> Optional[str]:
        """Name of the first Real variable of this causality whose value is not finite."""
        for var in self.vars.values():
            if var.causality == _CAUSALITY[causality] and isinstance(var, Real):
                value = getattr(self, var.name)
                if not isinstance(value, (int, float)) or not math.isfinite(value):
                    return var.name
        return None

    def check_range(self, name: str) -> None:
        """Raise InputError if variable ``name`` lies outside its declared [min, max]."""
        reason = self.refusal(name)
        if reason is not None:
            raise InputError(reason)

    def refusal(self, name: str, finite_only: bool = False) -> Optional[str]:
        """Why the value of ``name`` is refused (not finite, outside [min, max] or beyond its
        plausibility limit), or None when it is acceptable."""
        meta, value = self._meta[name], getattr(self, name)
        choices, min_parameter, max_parameter, _ = meta["rule"] or (None, None, None, False)
        if choices is not None and value not in choices:
            return f"{name} = {value!r} is not one of {', '.join(map(repr, choices))}"
        if meta["kind"] not in ("Real", "Integer"):
            return None
        unit = f" {meta['unit']}" if meta["unit"] and meta["unit"] != "1" else ""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"{name} = {value!r} is not finite"
        if finite_only:
            return None
        lo, hi = meta["min"], meta["max"]
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            return f"{name} = {value!r} is outside its range [{lo}, {hi}]{unit}"
        bounds = [getattr(self, p) if p else None for p in (min_parameter, max_parameter)]
        if (bounds[0] is not None and value < bounds[0]) or (bounds[1] is not None and value > bounds[1]):
            return (f"{name} = {value!r} is outside [{min_parameter}, {max_parameter}] = "
                    f"[{bounds[0]!r}, {bounds[1]!r}]{unit}")
        limit = meta["limit"]
        if limit is not None and abs(value) > limit:
            return f"{name} = {value!r} is beyond its plausibility limit +-{limit:g}{unit}"
        return None

    def first_refused(self, causality: str, names: Optional[tuple[str, ...]] = None) -> Optional[str]:
        """The reason of the first refused Real/Integer variable of this causality (None: all acceptable)."""
        for name, meta in self._meta.items():
            if meta["causality"] == causality and (names is None or name in names):
                reason = self.refusal(name)
                if reason is not None:
                    return reason
        return None

    def unchecked_inputs(self) -> tuple[str, ...]:
        """Inputs whose range the subclass checks itself, when they matter (e.g. a fault angle that
        is read only while the fault is on); their finiteness is always checked."""
        return ()

    def _latch(self, where: str, exc: BaseException) -> None:
        self._failure = f"{where} failed: {exc}"
        self.error(f"{self._failure}\n{traceback.format_exc()}")

    # ----------------------------------------------------------------- the hooks fmu_common.fmi2 calls
    def fmi_exit_initialization(self) -> None:
        """Check parameters and inputs, set up, compute the outputs; raise with the reason on failure."""
        reason = self.first_refused("parameter") or self._input_refusal()
        if reason is not None:
            raise ValueError(reason)
        self.on_exit_initialization()
        name = self._first_nonfinite_output()
        if name is not None:
            raise ValueError(f"output {name} = {getattr(self, name)!r} is not finite")

    def fmi_step(self, current_time: float, step_size: float) -> None:
        """One step; raise :class:`InputError` to refuse it (state kept), anything else on a failure."""
        reason = self._input_refusal()
        if reason is not None:
            raise InputError(reason)
        self.on_step(current_time, step_size)
        name = self._first_nonfinite_output()
        if name is not None:
            raise FloatingPointError(f"output {name} = {getattr(self, name)!r} is not finite")

    def fmu_state(self) -> dict[str, Any]:
        """The FMU state: every variable and the internal state (JSON-able)."""
        state = Fmi2Slave._get_fmu_state(self)
        state[_INTERNAL_STATE_KEY] = self.internal_state()
        state["__failure__"] = self._failure
        return state

    def restore_fmu_state(self, state: dict[str, Any]) -> None:
        state = dict(state)
        internal = state.pop(_INTERNAL_STATE_KEY, {})
        self._failure = state.pop("__failure__", None)
        Fmi2Slave._set_fmu_state(self, state)
        self.restore_internal_state(internal)

    def _input_refusal(self) -> Optional[str]:
        if self._checked is None:
            skip = self.unchecked_inputs()
            checked = []
            for n, m in self._meta.items():
                if m["causality"] != "input" or m["kind"] not in ("Real", "Integer"):
                    continue
                lo = -math.inf if m["min"] is None or n in skip else m["min"]
                hi = math.inf if m["max"] is None or n in skip else m["max"]
                if m["limit"] is not None and n not in skip:
                    lo, hi = max(lo, -m["limit"]), min(hi, m["limit"])
                checked.append((n, n in skip, lo, hi))
            self._checked = tuple(checked)
            self._real_outputs = tuple(n for n, m in self._meta.items() if m["causality"] == "output"
                                       and m["kind"] == "Real")
        # every doStep: one comparison per input (NaN fails it too); the reason is worded only on failure
        for name, finite_only, lo, hi in self._checked:
            if not lo <= getattr(self, name) <= hi or (finite_only and not math.isfinite(getattr(self, name))):
                reason = self.refusal(name, finite_only)
                if reason is not None:
                    return f"input {reason}"
        return None

    def _first_nonfinite_output(self) -> Optional[str]:
        for name in self._real_outputs:
            if not math.isfinite(getattr(self, name)):
                return name
        return None

    # ----------------------------------------------------------------- pythonfmu 0.7's callbacks
    # Only pythonfmu's own binary calls these (build_script(own_binary=False); docs/hosting.md): it has
    # no way to answer fmi2Error, so a failure is logged, latched, and every later step refused.
    def _latch(self, where: str, exc: BaseException) -> None:
        self._failure = f"{where} failed: {exc}"
        self.error(f"{self._failure}\n{traceback.format_exc()}")

    def exit_initialization_mode(self):
        try:
            self.fmi_exit_initialization()
        except Exception as exc:  # noqa: BLE001 - must not reach pythonfmu
            self._latch("initialisation", exc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failure is not None:
            self.error(f"step at t = {current_time} refused: instance failed earlier ({self._failure})")
            return False
        try:
            self.fmi_step(current_time, step_size)
            return True
        except InputError as exc:
            self.error(f"step at t = {current_time} refused, state unchanged: {exc}")
        except Exception as exc:  # noqa: BLE001
            self._latch(f"step at t = {current_time}", exc)
        return False

    def terminate(self):
        self.on_terminate()

    def _get_fmu_state(self):
        return self.fmu_state()

    def _set_fmu_state(self, state):
        self.restore_fmu_state(state)

    # ----------------------------------------------------------------- model description
    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 - pythonfmu's signature
        root = super().to_xml(model_options)
        cosim = root.find("CoSimulation")
        locked = _CapabilityElement("CoSimulation", dict(cosim.attrib, **CAPABILITIES))
        locked.extend(list(cosim))
        root[list(root).index(cosim)] = locked
        units = sorted({m["unit"] for m in self._meta.values() if m["unit"]})
        if units:
            unit_defs = Element("UnitDefinitions")
            for unit in units:
                SubElement(SubElement(unit_defs, "Unit", name=unit), "BaseUnit", base_unit_attributes(unit))
            position = list(root).index(root.find("CoSimulation")) + 1
            root.insert(position, unit_defs)
        by_name = {var.name: var for var in self.vars.values()}
        for sv in root.find("ModelVariables"):
            typed = sv[0]
            var = by_name.get(sv.get("name"))
            if typed.tag == "Real" and typed.get("start") is not None and var is not None:
                typed.set("start", repr(float(var.start)))      # the shortest text that reads back exactly
            meta = self._meta.get(sv.get("name"))
            if meta is None:
                continue
            for key in ("unit", "min", "max"):
                if meta[key] is not None:
                    typed.set(key, str(meta[key]))
            if meta["rule"] is not None:
                choices, min_parameter, max_parameter, required = meta["rule"]
                rule = {k: v for k, v in (("choices", " ".join(choices or ())), ("minParameter", min_parameter),
                                          ("maxParameter", max_parameter), ("required", "true" if required else None))
                        if v}
                tool = SubElement(SubElement(sv, "Annotations"), "Tool", name=ANNOTATION_TOOL)
                SubElement(tool, "Port", rule)
        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        if outputs is not None:
            initial = SubElement(structure, "InitialUnknowns")
            for unknown in outputs:
                SubElement(initial, "Unknown", index=unknown.get("index"))
        return root


ANNOTATION_TOOL = "auv-ftmpc-fmu"
"""The tool name of our variable annotations (``<Annotations><Tool name=...><Port .../></Tool>``): a
String's ``choices`` (space-separated), a Real's ``minParameter``/``maxParameter`` and an input's
``required``; FMI 2.0 lets a tool annotate a ScalarVariable so, and other tools ignore it."""

CAPABILITIES = {
    "canGetAndSetFMUstate": "true",          # _get_fmu_state/_set_fmu_state, internal state included
    "canSerializeFMUstate": "true",          # pythonfmu's JSON (de)serialisation of that state; round-trips exactly
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "canRunAsynchronuously": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "true",   # the binary allocates with malloc, not the host's callbacks
    "providesDirectionalDerivative": "false",
}
"""The CoSimulation capability flags, written over whatever the builder was told (tests check each)."""

class _CapabilityElement(Element):
    """The CoSimulation element, whose CAPABILITIES flags cannot be set again.

    pythonfmu's builder writes the ``build_FMU`` options over the element ``to_xml`` returns; the
    flags say what the FMUs do (tests/test_fmu_inputs.py checks each), whatever a build passes."""

    def set(self, key, value):
        if key not in CAPABILITIES:
            super().set(key, value)


PLAUSIBLE = {"m": 1e6, "m/s": 100.0, "rad/s": 100.0, "rad": 1e6, "N": 1e5, "N.m": 1e5, "s": 1e6}
"""Plausibility limits |value| <= limit of inputs and Real parameters that declare no [min, max],
by unit: positions 1000 km, speeds 100 m/s, rates 100 rad/s, angles 1e6 rad (continuous headings),
forces and moments 1e5 N / N.m (500 times the largest actuator force), times 1e6 s."""
PLAUSIBLE_DEFAULT = 1e9
"""Limit for any other unit (weights, gains, masses, coefficients)."""
