"""An in-process closed loop of plant and controller with the co-simulation's timing.

The same one-sample delay as the Jacobi master: the command computed from the measurement at
t_k is applied over [t_{k+1}, t_{k+2}]. Used by the benchmark (where FMI overhead would blur
the solver timing) and by fast tests; the FMU tests and the master exercise the FMUs themselves.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from auv_model.model import ssa
import pandas as pd

from fmu_controller.signals import FaultInfo, Measurement
from fmu_controller.supervisor import Supervisor
from fmu_plant.plant import AUVPlantModel


@dataclass(frozen=True)
class StuckRudder:
    """The rudder sticks at ``alpha`` [rad] from ``time`` [s] on."""

    time: float
    alpha: float


@dataclass(frozen=True)
class ActuatorFault:
    """From ``time`` [s] on: the rudder stuck at ``alpha`` [rad] (None: not stuck at a given angle)
    or at its current angle (``stuck_at_current``), and the thrusters at the given effectiveness."""

    time: float
    alpha: float | None = None
    stuck_at_current: bool = False
    T1_effectiveness: float = 1.0
    T2_effectiveness: float = 1.0


def run(supervisor: Supervisor, plant: AUVPlantModel, stop_time: float, T_m: float,
        psi_ref: Callable[[np.ndarray], float], fault: StuckRudder | ActuatorFault | None = None,
        h: float = 0.01) -> pd.DataFrame:
    """Closed loop for ``stop_time`` s; one row per sample with state, commands and diagnostics.

    The oracle inputs (read with fault_info = "oracle") carry the fault as the plant has it.
    """
    command = np.array([0.0, 0.0, T_m, 0.0])
    applied_rudder = 0.0
    rows = []
    if isinstance(fault, StuckRudder):
        fault = ActuatorFault(fault.time, alpha=fault.alpha)
    for k in range(int(round(stop_time / h))):
        t = k * h
        active = fault is not None and t >= fault.time - 1e-9
        stuck = active and fault.alpha is not None
        alpha = fault.alpha if stuck else 0.0
        at_current = active and fault.stuck_at_current
        eff = (fault.T1_effectiveness, fault.T2_effectiveness) if active else (1.0, 1.0)
        state = plant.state.copy()
        ref = psi_ref(state)
        meas = Measurement(t, *state, applied_rudder)
        start = time.perf_counter()
        cmd, known = supervisor.sample(meas, ref, FaultInfo(stuck, alpha, *eff, at_current))
        elapsed = time.perf_counter() - start
        plant.latch(at_current)
        Theta = plant.applied_actuators(command, stuck, alpha, eff, at_current)  # the command on its way
        plant.step(t, h, Theta, np.zeros(3))
        applied_rudder = Theta[3]
        command = np.array([cmd.T1, cmd.T2, cmd.T3, cmd.delta_R_cmd])
        rows.append((t, *state, ref, cmd.T1, cmd.T2, cmd.delta_R_cmd, cmd.cost, cmd.status,
                     known.rudder_stuck, known.alpha, elapsed, *Theta))
    return pd.DataFrame(rows, columns=["time", "x", "y", "psi", "u", "v", "r", "psi_ref", "T1", "T2",
                                       "delta_R_cmd", "cost", "status", "fault_detected", "fault_angle_est",
                                       "solve_time", "T1_applied", "T2_applied", "T3_applied",
                                       "delta_R_applied"])


def heading_error_deg(df: pd.DataFrame) -> np.ndarray:
    """ssa(psi - psi_ref) in degrees."""
    return np.degrees(ssa(df["psi"].to_numpy() - df["psi_ref"].to_numpy()))
