"""The fixed-step co-simulation master loop: :func:`run_system` steps a :class:`~cosim.engine.system.System`.

Algorithm, on fmpy's FMU2Slave through :class:`cosim.hosting.instance.FmuInstance`:

1. instantiate every FMU (logging on); check parameters, connections and scenario against
   the model descriptions;
2. FMI 2.0 start-up: setupExperiment for all; parameters (and scenario events due at t = 0 on
   parameters); enterInitializationMode for all; inputs from the connections of the initial
   outputs (with the modifiers due at t = 0); exitInitializationMode for all;
3. for n = 0 .. N-1 with t = n*h (an integer step counter, never t += h): apply the scenario
   events due at n (see :mod:`cosim.config.scenario`), then

   * ``jacobi`` (default, as OSP libcosim's fixed-step algorithm): read every output at t,
     set every input from its connection (plus any override or bias), then step every FMU
     from t to t + h. A signal crosses one connection per step: an FMU sees at t the others'
     outputs at t, so a command computed in the step t -> t + h reaches its consumer at t + h;
   * ``gauss-seidel``: the FMUs are stepped one after another in the case's order (plant
     first), each with its inputs set from the freshest outputs (those of FMUs already
     stepped to t + h, the others' at t). The controller then plans from the plant's state at
     t + h, so :func:`~cosim.engine.system.build_system` sets its ``delay_compensation`` parameter
     to false (when it has one):
     both schemes then apply each command over the same interval and agree up to the
     controller's one-step prediction error;

4. record every output at t + h.

A failed FMU call stops the run with a :class:`RunError` naming the instance, the time and the
FMU's own message; FMU log messages go to ``on_log`` as they arrive; the FMUs are freed and
their extracted folders removed whatever happens.

Ctrl-C: a pythonfmu FMU runs its Python code in our interpreter, so Python's default SIGINT
handler would raise KeyboardInterrupt *inside* an FMU callback, where pythonfmu turns it into a
fatal FMU error (a crash report, exit 1). While it runs in the main thread, :func:`run_system`
therefore replaces the default handler with one that only records the request
(:class:`DeferredInterrupt`); the loop checks it between FMI calls and raises KeyboardInterrupt
from its own code, after the FMUs were left at a step boundary. A second Ctrl-C raises at once
(for an FMU that hangs); a fatal FMU error after a request is reported as the interrupt it is.
The previous handler is restored when the run ends.
"""
from __future__ import annotations

import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

from cosim.config.case import COUPLINGS
from cosim.config.scenario import Event, apply_step
from cosim.engine.system import System, validate_system
from cosim.hosting.instance import FmuError, FmuInstance, LogMessage
from cosim.hosting.variables import start_value

__all__ = ["RunError", "Modifiers", "DeferredInterrupt", "run_system"]


class RunError(RuntimeError):
    """A co-simulation run failed (an FMU call returned an error)."""


class DeferredInterrupt:
    """Context manager: Ctrl-C (SIGINT) is recorded, not raised, until :meth:`check` is called.

    Installed only in the main thread and only over Python's default handler (a caller's own
    handler, or SIGINT ignored, is left alone). A second SIGINT raises KeyboardInterrupt at once.
    On leaving, the previous handler is restored; a request not yet acted on is raised then.
    """

    def __init__(self):
        self.requested = False
        self._previous = None

    def _handler(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def check(self) -> None:
        """Raise KeyboardInterrupt if Ctrl-C was pressed since the context was entered."""
        if self.requested:
            raise KeyboardInterrupt

    def __enter__(self) -> "DeferredInterrupt":
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None
        if exc_type is None and self.requested:
            raise KeyboardInterrupt
        return False


@dataclass(frozen=True)
class RunTiming:
    """Wall-clock figures of one run (``DataFrame.attrs["run"]`` of :func:`run_system`'s result)."""

    startup_s: float                      # instantiation, checks and FMI initialisation
    loop_s: float                         # the stepping loop
    simulated_s: float
    do_step_s: dict[str, list[float]]     # each instance's doStep wall times, one per step

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second of the stepping loop (start-up excluded)."""
        return self.simulated_s / self.loop_s if self.loop_s > 0 else float("inf")

    @property
    def master_s(self) -> float:
        """The loop's time outside the FMUs' doStep: the master's own work plus every get and set."""
        return self.loop_s - sum(sum(v) for v in self.do_step_s.values())


@dataclass
class Modifiers:
    """The overrides and biases in force, keyed by (model, variable)."""

    active: dict[tuple[str, str], tuple[str, Any]] = field(default_factory=dict)

    def apply(self, event: Event) -> None:
        key = (event.model, event.variable)
        if event.action == "reset":
            self.active.pop(key, None)
        else:
            self.active[key] = (event.action, event.value)

    def value(self, model: str, variable: str, base: Any) -> Any:
        """``base`` (connection or set value) as modified by the override or bias in force."""
        modifier = self.active.get((model, variable))
        if modifier is None:
            return base
        action, value = modifier
        return value if action == "override" else base + value


def run_system(system: System, coupling: Optional[str] = None,
               on_log: Optional[Callable[[LogMessage], None]] = None,
               progress: Optional[Callable[[int], None]] = None):
    """Run ``system`` from 0 to ``system.stop_time``; return a pandas DataFrame of every output.

    Parameters
    ----------
    coupling : "jacobi" | "gauss-seidel"; the system's own (``system.coupling``) by default. The
        controllers' delay compensation is set for ``system.coupling`` (:func:`build_system`).
    on_log : called with each log message of each FMU as it arrives.
    progress : called with the number of steps done since the last call.

    Returns
    -------
    DataFrame with columns ``time`` and ``<instance>.<variable>`` (every output), N + 1 rows.

    Ctrl-C during the run raises KeyboardInterrupt from the loop, never from inside an FMU (see the module doc).
    """
    coupling = coupling or system.coupling
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling {coupling!r} is not one of {', '.join(COUPLINGS)}")
    with DeferredInterrupt() as interrupt:
        return _run(system, coupling, on_log, progress, interrupt)


def _run(system: System, coupling: str, on_log, progress, interrupt: DeferredInterrupt):
    import pandas as pd

    begun = time.perf_counter()
    h, n_steps = system.step, system.n_steps
    instances: dict[str, FmuInstance] = {}
    where = {"instance": None, "t": 0.0}
    try:
        for f in system.fmus:
            where["instance"] = f.name
            instances[f.name] = FmuInstance(f.fmu, f.name, on_log=on_log)
            interrupt.check()
        system = validate_system(system, {n: i.variables for n, i in instances.items()})
        order = [f.name for f in system.fmus]
        out_names = {n: instances[n].names("output") for n in order}
        connected = {n: [] for n in order}
        for c in system.connections:
            connected[c.dst].append((c.dst_var, c.src, c.src_var))
        events = sorted(system.scenario.events if system.scenario else (),
                        key=lambda e: (apply_step(e.time, h), e.index))
        # variables a scenario drives that no connection does: set from their base value each step
        base: dict[str, dict[str, Any]] = {n: {} for n in order}
        init_only: dict[str, set[str]] = {n: set() for n in order}
        for e in events:
            if any(e.variable == dst for dst, _, _ in connected[e.model]):
                continue
            var = instances[e.model].variables[e.variable]
            params = system.fmu(e.model).parameters
            base[e.model][e.variable] = params.get(e.variable, start_value(var))
            if var.causality == "parameter" and var.variability != "tunable":
                init_only[e.model].add(e.variable)
        modifiers = Modifiers()
        outputs: dict[str, dict[str, Any]] = {}

        def inputs_of(name: str) -> dict[str, Any]:
            values = {dst: modifiers.value(name, dst, outputs[src][src_var]) for dst, src, src_var in connected[name]}
            for var, value in base[name].items():
                if var not in init_only[name]:
                    values[var] = modifiers.value(name, var, value)
            return values

        def read(name: str) -> None:
            where["instance"] = name
            outputs[name] = instances[name].get(out_names[name])

        columns = ["time"] + [f"{n}.{v}" for n in order for v in out_names[n]]
        rows: list[list[Any]] = []

        def record(t: float) -> None:
            rows.append([t] + [outputs[n][v] for n in order for v in out_names[n]])

        # ---- initialisation (FMI 2.0 order), with the events due at n = 0 already in force
        k = 0
        while k < len(events) and apply_step(events[k].time, h) == 0:
            modifiers.apply(events[k])
            k += 1
        for name in order:
            where["instance"] = name
            instances[name].setup_experiment(0.0, system.stop_time)
            params = dict(system.fmu(name).parameters)
            params.update({v: modifiers.value(name, v, base[name][v]) for v in init_only[name]})
            instances[name].set(params)
        for name in order:
            where["instance"] = name
            instances[name].enter_initialization()
        for name in order:
            read(name)
        for name in order:
            where["instance"] = name
            instances[name].set(inputs_of(name))
        for name in order:
            where["instance"] = name
            instances[name].exit_initialization()
        for name in order:
            read(name)
        record(0.0)

        # ---- stepping, on prepared readers and writers (value references and buffers resolved once)
        started = time.perf_counter()
        position = {n: {v: i for i, v in enumerate(out_names[n])} for n in order}
        values = {n: [outputs[n][v] for v in out_names[n]] for n in order}
        plans = {}
        for name in order:
            sources = [(dst, src, position[src][src_var]) for dst, src, src_var in connected[name]]
            held = [(var, value) for var, value in base[name].items() if var not in init_only[name]]
            names = [d for d, _, _ in sources] + [v for v, _ in held]
            plans[name] = (sources, held, names, instances[name].writer(names), instances[name].reader(out_names[name]))
        active = modifiers.active
        step_time = {name: [] for name in order}
        clock = time.perf_counter

        def set_inputs(name: str) -> None:
            sources, held, names, write, _ = plans[name]
            new = [values[src][i] for _, src, i in sources] + [value for _, value in held]
            if active:
                for j, var in enumerate(names):
                    modifier = active.get((name, var))
                    if modifier is not None:
                        new[j] = modifier[1] if modifier[0] == "override" else new[j] + modifier[1]
            write(new)

        def step(name: str, t: float) -> None:
            where["instance"] = name
            t0 = clock()
            instances[name].do_step(t, h)
            step_time[name].append(clock() - t0)

        for n in range(n_steps):
            interrupt.check()
            t = n * h
            where["t"] = t
            while k < len(events) and apply_step(events[k].time, h) <= n:
                modifiers.apply(events[k])
                k += 1
            if coupling == "jacobi":
                for name in order:
                    where["instance"] = name
                    set_inputs(name)
                for name in order:
                    step(name, t)
                for name in order:
                    where["instance"] = name
                    values[name] = plans[name][4]()
            else:
                for name in order:
                    where["instance"] = name
                    set_inputs(name)
                    step(name, t)
                    values[name] = plans[name][4]()
            rows.append([(n + 1) * h] + [x for name in order for x in values[name]])
            if progress is not None:
                progress(1)
        loop_s = time.perf_counter() - started
        df = pd.DataFrame(rows, columns=columns)
        df.attrs["run"] = RunTiming(startup_s=started - begun, loop_s=loop_s, simulated_s=n_steps * h,
                                    do_step_s={name: step_time[name] for name in order})
        return df
    except FmuError as exc:
        if interrupt.requested:   # a second Ctrl-C inside an FMU callback: an interrupt, not a failure
            raise KeyboardInterrupt from None
        message = str(exc)
        if "at t =" not in message:
            message += f" (at t = {where['t']:.6g} s)"
        raise RunError(message) from None
    finally:
        for inst in instances.values():
            inst.close()


