"""Closed-loop inputs of every CasADi Function the Python FTMPC evaluates, recorded for the generated C.

:func:`recorded_calls` runs a supervisor (``cosim.fmus.native_ftmpc.codegen.make_supervisor``) in the
closed loop of ``cosim.studies.run.closed_loop`` with every ``BufferedFunction`` evaluation recorded (its
inputs and the outputs the Python CasADi Function gave), and maps each call to the exported C function
that stands for its Function. Two legs: case 1 (rudder stuck at 15 deg at 1.5 s, eq. 38's disturbance,
the default offset-free law, detected fault information), then a dead T1 with the rudder stuck (oracle),
which takes the law into the one-thruster mode.

``python -m tests.native_ftmpc_runs [DIR [N [MX|SX]]]`` builds the library of horizon N (default 10, condensing
on MX by default) and the C driver into DIR (default a temporary folder) and prints the generated code's size, the compile times, each
function's time per call in the C driver on a recorded input, and the time of each sample's generated calls
replayed in order (docs/native_ftmpc.md, Measured).
"""
from __future__ import annotations

import math
import sys
import tempfile
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

from auv_model.compiled import BufferedFunction
from auv_model.disturbance import EQ38
from cosim.fmus.native_ftmpc.codegen import BuildOptions, collect, generate, make_supervisor
from cosim.config.fault import Fault
from cosim.studies.run.closed_loop import run
from fmu_plant.plant import AUVPlantModel

T_M = 50.0


@contextmanager
def recording():
    """({id(casadi Function): [(inputs, outputs or None when it raised)]}, [(id, inputs)] in the order of
    evaluation) of every buffered evaluation."""
    calls: dict = defaultdict(list)
    order: list = []
    original = BufferedFunction.__call__

    def call(self):
        args = [a.copy() for a in self.args]
        order.append((id(self.f), args))
        try:
            original(self)
        except RuntimeError:
            calls[id(self.f)].append((args, None))
            raise
        calls[id(self.f)].append((args, [r.copy() for r in self.res]))

    BufferedFunction.__call__ = call
    try:
        yield calls, order
    finally:
        BufferedFunction.__call__ = original


def recorded_calls(stop: float = 2.5, options: BuildOptions = BuildOptions(), **settings) -> dict[str, list]:
    """{exported name: [(inputs, Python outputs or None)]} from the two closed-loop legs of the law of these
    build options and (non-structural) settings; prep's and post's inputs end with the law's tube values
    (``Exported.tube``)."""
    by_name: dict[str, list] = defaultdict(list)
    legs = [("detect", Fault(time=1.5, rudder_stuck_angle=math.radians(15.0))),
            ("oracle", Fault(time=0.5, rudder_stuck_angle=math.radians(10.0), T1_effectiveness=0.0))]
    for fault_info, fault in legs:
        supervisor = make_supervisor(options, **settings)
        supervisor.fault_info = fault_info
        exported = {id(src): e for e in collect(supervisor) for src in e.sources}
        with recording() as (calls, _):
            run(supervisor, AUVPlantModel(disturbance=EQ38), stop, settings.get("Tm", T_M), lambda s: 0.0, fault)
        for key, got in calls.items():
            e = exported.get(key)
            if e is not None:
                by_name[e.name] += [(args + e.tube, res) for args, res in got]
    return dict(by_name)


def recorded_sequence(stop: float = 3.0, options: BuildOptions = BuildOptions()) -> list[list[tuple[str, list]]]:
    """Case 1 with detection: per sample (a sample starts at the thruster estimator's RLS step), the exported
    functions the law evaluated, in order, with their inputs (the numpy condensing is not among them)."""
    supervisor = make_supervisor(options)
    exported = {id(src): e for e in collect(supervisor) for src in e.sources}
    with recording() as (_, order):
        run(supervisor, AUVPlantModel(disturbance=EQ38), stop, T_M, lambda s: 0.0, Fault(time=1.5, rudder_stuck_angle=math.radians(15.0)))
    samples: list = [[]]
    for key, args in order:
        e = exported[key]
        if e.name == "eff_rls" and samples[-1]:
            samples.append([])
        samples[-1].append((e.name, args + e.tube))
    return samples


def mode_data(law, mode, e: float):
    """(A, B e, Q, R, lb, ub) with which ``TubeMPC._make_mode`` makes the tube of ``mode``'s inputs at thruster
    effectiveness e (``make_tube``'s arguments but w_bar)."""
    import numpy as np
    eff = np.array([e if i in (0, 1) else 1.0 for i in mode.inputs])
    lin = law.lateral.discretise(np.zeros(3), np.array([0.0, 0.0, law.s.Tm, 0.0]), law.u_op, mode.inputs)
    Bt = law._force_map(law.u_op, mode.inputs, eff)
    return lin.A, lin.B * eff, law.Q, Bt.T @ law.R_tau @ Bt + mode.R_Theta, mode.lb, mode.ub


def bench_inputs(law, name: str, recorded: list | None, fn) -> list:
    """Inputs to time ``name`` on: a recorded call (the middle one) or, for what a sample's loop does not call,
    the law's own data (a mode's tube and condensing at the operating point)."""
    import numpy as np
    if recorded:
        return recorded[len(recorded) // 2][0]
    m = int(name[-1]) if name[-1].isdigit() else 0
    mode = next((md for md in law.modes.values() if len(md.inputs) == m), None)
    if name.startswith("make_tube") and mode is not None:
        A, B, Q, R, lb, ub = mode_data(law, mode, 1.0)
        return [A, B, Q, R, mode.tube.w_bar, lb, ub]
    if name.startswith("condense") and mode is not None:
        A, B, Q, R, _, _ = mode_data(law, mode, 1.0)
        Bt = law._force_map(law.u_op, mode.inputs, mode.eff)
        return [A, B, Bt, law.R_tau, mode.R_Theta, Q, mode.tube.P]
    return [np.full(fn.nnz_in(i), 0.1) for i in range(fn.n_in())]


def main(argv: list[str]) -> None:
    import time
    from cosim.fmus.native import c_compiler, mingw_compiler
    import numpy as np
    from cosim.fmus.native_ftmpc.build import compile_c, compile_driver, driver_source, replay_driver, run_driver

    folder = Path(argv[0]) if argv else Path(tempfile.mkdtemp(prefix="native-ftmpc-"))
    options = BuildOptions(horizon=int(argv[1]) if len(argv) > 1 else BuildOptions().horizon,
                           condense=argv[2] if len(argv) > 2 else BuildOptions().condense)
    start = time.perf_counter()
    exported = generate(folder, options)
    print(f"generated in {time.perf_counter() - start:.1f} s: {(folder / 'ftmpc_numerics.c').stat().st_size} bytes of C, "
          f"{len(exported)} functions")
    (folder / "driver.c").write_text(driver_source(exported))
    so = folder / "libftmpc_numerics.so"
    print(f"gcc -O2 shared library: {compile_c(folder, so, c_compiler()):.1f} s, {so.stat().st_size} bytes")
    exe = folder / "driver"
    compile_driver(folder, exe, c_compiler(), so)
    if mingw_compiler():
        dll = folder / "ftmpc_numerics.dll"
        t = compile_c(folder, dll, mingw_compiler(), windows=True)
        print(f"x86_64-w64-mingw32-gcc -O2 dll: {t:.1f} s, {dll.stat().st_size} bytes")
    calls = recorded_calls(options=options)
    law = make_supervisor(options).law
    print(f"{'function':<18} {'recorded calls':>14} {'ns per call':>12}")
    times = {}
    for e in exported:
        got = calls.get(e.name)
        _, times[e.name], _ = run_driver(exe, e, bench_inputs(law, e.name, got, e.fn), reps=200)
        print(f"{e.name:<18} {len(got) if got else 0:>14} {times[e.name]:>12.0f}")
    samples = recorded_sequence(options=options)
    timed = replay_driver(exe, [r for sample in samples for r in sample])
    per_sample, with_condense, k = [], [], 0
    for sample in samples:
        per_sample.append(sum(ns for _, ns in timed[k:k + len(sample)]) / 1e3)
        # the law condenses with numpy after each lift: add the generated condense's time (on the law's data)
        with_condense.append(per_sample[-1] + sum(times[f"condense_{n[-1]}"] for n, _ in sample
                                                  if n.startswith("lift_")) / 1e3)
        k += len(sample)
    relin = sum(any(n.startswith("lift_") for n, _ in sample) for sample in samples[1:])
    print(f"case 1 (detect), {len(samples) - 1} samples ({relin} re-linearise), the law's generated calls of each "
          "sample replayed in one C process:")
    for label, t in (("without condensing", per_sample), ("with condense_<m>", with_condense)):
        t = np.array(t[1:])                   # the first sample has no RLS step
        print(f"  {label}: median {np.median(t):.1f} us, p99 {np.percentile(t, 99):.1f} us, max {t.max():.1f} us")


if __name__ == "__main__":
    main(sys.argv[1:])
