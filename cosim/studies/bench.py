"""Controller timing benchmark: ``python -m cosim.bench [--horizons 10,20,30] [--stop 5]``.

Runs the case1 setting (Tm = 50 N, psi_d = 0, disturbance eq. 38, rudder stuck at 15 deg at
1.5 s, oracle fault information) in closed loop in-process (``cosim.studies.closed_loop``, the master's
one-sample delay) for each horizon with

* FTMPC: our condensed QP (DAQP through CasADi's ``conic``), and
* IPOPT: the same optimal control problem posed as a nonlinear program (``cosim.studies.ipopt_reference``),

and prints per horizon the median, p99 and max wall time per iteration, the speed-up, and the
largest heading difference between the two closed loops. Also BFTC's time per step.
Timing is wall time on this machine; run it on an idle machine.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys

import numpy as np

from cosim.studies.closed_loop import StuckRudder, run
from cosim.studies.ipopt_reference import IpoptTubeMPC
from fmu_controller.ftmpc import MPCSettings, TubeMPC
from fmu_controller.supervisor import Supervisor
from fmu_plant.plant import AUVPlantModel, SinusoidalDisturbance

EQ38 = SinusoidalDisturbance((0.5, 0.3, 0.5), (0.25 * math.pi, 0.2 * math.pi, 0.5 * math.pi), (0, math.pi / 2, 0))
FAULT = StuckRudder(1.5, math.radians(15.0))
T_M = 50.0


def closed_loop(law, stop: float):
    return run(Supervisor(law, "oracle", True), AUVPlantModel(disturbance=EQ38), stop, T_M, lambda s: 0.0, FAULT)


def stats_ms(seconds) -> tuple[float, float, float]:
    ms = np.asarray(seconds) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 99)), float(np.max(ms))


def bftc_law():
    try:
        from fmu_controller.bftc import BacksteppingFTC
    except ImportError:
        return None
    try:
        return BacksteppingFTC()
    except TypeError:
        return None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--horizons", default="10,20,30", help="comma-separated prediction horizons N")
    parser.add_argument("--stop", type=float, default=5.0, help="closed-loop length in seconds (default 5)")
    parser.add_argument("--solver", default=MPCSettings.solver, choices=["daqp", "qpoases", "osqp"],
                        help="QP solver of the FTMPC (default %(default)s)")
    parser.add_argument("--moves", type=int, default=MPCSettings.moves,
                        help="free input moves over the horizon (default %(default)s; = N for no blocking)")
    parser.add_argument("--relin-tol", type=float, default=None,
                        help="scale of the re-linearisation tolerances (0: re-linearise every sample)")
    args = parser.parse_args(argv)
    try:
        horizons = [int(h) for h in args.horizons.split(",")]
    except ValueError:
        print(f"error: --horizons must be integers like 10,20,30, got {args.horizons!r}", file=sys.stderr)
        return 2
    print(f"FTMPC solver {args.solver}, moves {args.moves}, relin-tol scale "
          f"{1.0 if args.relin_tol is None else args.relin_tol:g}; machine: {platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, "
          f"{args.stop:g} s closed loop at T = 0.01 s ({int(round(args.stop / 0.01))} iterations per run)")
    print(f"{'N':>3} | {'FTMPC median':>12} {'p99':>7} {'max':>7} | {'IPOPT median':>12} {'p99':>7} {'max':>7} |"
          f" {'speed-up':>8} | {'max |dpsi| deg':>14}")
    for N in horizons:
        tol = MPCSettings.relin_tol if args.relin_tol is None else tuple(args.relin_tol * t for t in MPCSettings.relin_tol)
        settings = MPCSettings(horizon=N, T_m=T_M, solver=args.solver, moves=args.moves, relin_tol=tol)
        qp = closed_loop(TubeMPC(settings), args.stop)
        nlp = closed_loop(IpoptTubeMPC(settings), args.stop)
        q, n = stats_ms(qp["solve_time"]), stats_ms(nlp["solve_time"])
        dpsi = float(np.max(np.abs(np.degrees(qp["psi"] - nlp["psi"]))))
        print(f"{N:>3} | {q[0]:>9.3f} ms {q[1]:>7.3f} {q[2]:>7.3f} | {n[0]:>9.3f} ms {n[1]:>7.3f} {n[2]:>7.3f} |"
              f" {n[0] / q[0]:>7.1f}x | {dpsi:>14.2e}")
    law = bftc_law()
    if law is not None:
        b = closed_loop(law, args.stop)
        m = stats_ms(b["solve_time"])
        print(f"BFTC: median {m[0]:.4f} ms, p99 {m[1]:.4f} ms, max {m[2]:.4f} ms per step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
