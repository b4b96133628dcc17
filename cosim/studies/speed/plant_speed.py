"""How close AUVPlant.fmu is to pythonfmu's cost floor: ``python -m cosim.studies.speed.plant_speed``.

Builds ``PlantFloor.fmu`` (:mod:`cosim.studies.speed.floor_slave`, a do-nothing slave with the plant's
ports), ``AUVPlant.fmu`` and, with a C compiler, ``AUVPlantNative.fmu`` (the plant in C; through
:func:`cosim.fmus.builder.ensure_built`), loads them into this process through fmpy's ``FMU2Slave`` and times, per communication step, what a master does:
set the 4 actuator commands, ``doStep``, get the 10 outputs. They are stepped in alternating
blocks so that all see the same machine load. Prints median and p99 per step of each, their
ratio and the load average (timings on a loaded machine are noisy: compare ratios of one run).
The plant runs with the built-in disturbance of eq. (38), so its in-step time variation is paid.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from auv_model.disturbance import EQ38 as EQ38_DISTURBANCE
from cosim import ROOT
from cosim.fmus.builder import BUILD_DIR, ensure_built

FLOOR_SCRIPT = Path(__file__).resolve().parent / "floor_slave.py"
FLOOR_FMU = BUILD_DIR / "PlantFloor.fmu"
PYTHONFMU_FLOOR_FMU = BUILD_DIR / "PlantFloorPythonfmu.fmu"
"""the same floor with pythonfmu 0.7's own C++ binary (the one every pythonfmu FMU has)"""
INPUTS = ("T1", "T2", "T3", "delta_R_cmd")
OUTPUTS = ("x", "y", "psi", "u", "v", "r", "delta_R", "tau_X", "tau_Y", "tau_N")
EQ38 = EQ38_DISTURBANCE.parameters()


def commands(t: float) -> list[float]:
    """The actuator commands [T1, T2, T3, delta_R_cmd] every benchmark host sets at time t."""
    return [10.0 * math.sin(0.5 * t), -10.0 * math.sin(0.5 * t), 60.0, 0.2 * math.sin(0.3 * t)]


def build_floor(force: bool = False, own_binary: bool = True) -> Path:
    """Build ``build/PlantFloor.fmu`` (pythonfmu's builder, the FMUs' binary) or, with ``own_binary=False``,
    ``build/PlantFloorPythonfmu.fmu`` (pythonfmu's binary); atomically, when missing or stale."""
    from cosim.fmus.binary import SOURCE
    from cosim.fmus.builder import build_script

    dest = FLOOR_FMU if own_binary else PYTHONFMU_FLOOR_FMU
    newest = max(FLOOR_SCRIPT.stat().st_mtime, (ROOT / "fmu_common" / "faults.py").stat().st_mtime,
                 SOURCE.stat().st_mtime if own_binary else 0.0)
    if not force and dest.exists() and dest.stat().st_mtime > newest:
        return dest
    return build_script(FLOOR_SCRIPT, dest, project_files=[ROOT / "fmu_common"], own_binary=own_binary)


def build_both(force: bool = False, native: bool = True) -> dict[str, Path]:
    """Paths of the floor (the FMUs' binary; ``pythonfmu``: pythonfmu's own), the plant FMU and (``native``,
    when a C compiler is there) AUVPlantNative.fmu, built when missing or stale."""
    paths = {"floor": build_floor(force), "pythonfmu": build_floor(force, own_binary=False),
             "plant": ensure_built(["AUVPlant"], force=force)["AUVPlant"]}
    if native:
        from cosim.fmus.native import c_compiler
        if c_compiler() is not None:
            paths["native"] = ensure_built(["AUVPlantNative"], force=force)["AUVPlantNative"]
    return paths


class _Stepper:
    """One FMU instance stepped as a master would: set 4 inputs, doStep, get 10 outputs."""

    def __init__(self, path: Path, name: str, h: float, parameters: dict[str, float]):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.vr_in, self.vr_out = [vr[n] for n in INPUTS], [vr[n] for n in OUTPUTS]
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        known = {n: vr[n] for n in parameters if n in vr}
        if known:
            self.slave.setReal(list(known.values()), [parameters[n] for n in known])
        self.slave.exitInitializationMode()
        self.h, self.k = h, 0

    def run(self, steps: int) -> np.ndarray:
        """Time ``steps`` steps; return the per-step times [s], shape (steps, 2): the whole
        set/doStep/get cycle and the doStep alone."""
        s, vr_in, vr_out, h = self.slave, self.vr_in, self.vr_out, self.h
        out = np.empty((steps, 2))
        clock = time.perf_counter
        for i in range(steps):
            t = self.k * h
            Theta = commands(t)
            t0 = clock()
            s.setReal(vr_in, Theta)
            t1 = clock()
            s.doStep(t, h)
            t2 = clock()
            s.getReal(vr_out)
            out[i] = clock() - t0, t2 - t1
            self.k += 1
        return out

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


def measure(paths: dict[str, Path], h: float = 0.01, steps: int = 2000, rounds: int = 5,
            warmup: int = 200) -> dict[str, np.ndarray]:
    """Per-step times [s] of each FMU in ``paths``, stepped in ``rounds`` alternating blocks:
    shape (steps * rounds, 2), columns the set/doStep/get cycle and the doStep alone."""
    steppers = {name: _Stepper(path, name, h, EQ38) for name, path in paths.items()}
    try:
        for st in steppers.values():
            st.run(warmup)
        times = {name: [] for name in steppers}
        for _ in range(rounds):
            for name, st in steppers.items():
                times[name].append(st.run(steps))
        return {name: np.concatenate(t) for name, t in times.items()}
    finally:
        for st in steppers.values():
            st.close()


def report(times: dict[str, np.ndarray], h: float) -> str:
    """Median and p99 per step [ms] of each FMU, as multiples of the floor, with the load average."""
    floor = float(np.median(times["floor"][:, 0]))
    lines = [f"per {h * 1e3:g} ms step (set {len(INPUTS)} inputs, doStep, get {len(OUTPUTS)} outputs), "
             f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"]
    for name, t in times.items():
        t = t[:, 0]
        med, p99 = float(np.median(t)), float(np.percentile(t, 99))
        lines.append(f"  {name:6s} median {med * 1e3:8.4f} ms  p99 {p99 * 1e3:8.4f} ms  "
                     f"median / floor {med / floor:6.2f}x  ({t.size} steps)")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.studies.speed.plant_speed", description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=0.01, help="communication step [s] (default 0.01)")
    parser.add_argument("--steps", type=int, default=2000, help="steps per block (default 2000)")
    parser.add_argument("--rounds", type=int, default=5, help="alternating blocks per FMU (default 5)")
    parser.add_argument("--force", action="store_true", help="rebuild the FMUs")
    args = parser.parse_args(argv)
    times = measure(build_both(args.force), h=args.step, steps=args.steps, rounds=args.rounds)
    print(report(times, args.step))
    return 0


if __name__ == "__main__":
    sys.exit(main())
