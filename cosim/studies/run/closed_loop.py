"""An in-process closed loop of plant and controller with the co-simulation's timing.

The same one-sample delay as the Jacobi master: the command computed from the measurement at
t_k is applied over [t_{k+1}, t_{k+2}]. Used by the benchmark (where FMI overhead would blur
the solver timing) and by fast tests; the FMU tests and the master exercise the FMUs themselves.
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from auv_model.model import ssa
import pandas as pd

from cosim.config.fault import Fault
from fmu_common.faults import HEALTHY
from fmu_controller.signals import Measurement
from fmu_controller.supervisor import Supervisor
from fmu_plant.plant import AUVPlantModel


def run(supervisor: Supervisor, plant: AUVPlantModel, stop_time: float, Tm: float,
        psi_ref: Callable[[np.ndarray], float], fault: Fault | None = None,
        h: float = 0.01) -> pd.DataFrame:
    """Closed loop for ``stop_time`` s; one row per sample with state, commands and diagnostics.

    ``fault``: a case's fault (:class:`cosim.config.fault.Fault`), from its ``time`` on. The oracle
    inputs (read with fault_info = "oracle") carry the fault as the plant has it.
    """
    command = np.array([0.0, 0.0, Tm, 0.0])
    applied_rudder = 0.0
    rows = []
    faulty = HEALTHY if fault is None else fault.state()
    for k in range(int(round(stop_time / h))):
        t = k * h
        now = faulty if fault is not None and t >= fault.time - 1e-9 else HEALTHY
        state = plant.state.copy()
        ref = psi_ref(state)
        meas = Measurement(t, *state, applied_rudder)
        start = time.perf_counter()
        cmd, known = supervisor.sample(meas, ref, now)
        elapsed = time.perf_counter() - start
        plant.latch(now)
        Theta = plant.applied_actuators(command, now)  # the command on its way
        plant.step(t, h, Theta, np.zeros(3))
        applied_rudder = Theta[3]
        command = np.array([cmd.T1, cmd.T2, cmd.T3, cmd.delta_R_cmd])
        rows.append((t, *state, ref, cmd.T1, cmd.T2, cmd.delta_R_cmd, cmd.cost, cmd.status,
                     known.rudder_stuck, known.rudder_stuck_angle, elapsed, *Theta))
    return pd.DataFrame(rows, columns=["time", "x", "y", "psi", "u", "v", "r", "psi_ref", "T1", "T2",
                                       "delta_R_cmd", "cost", "status", "fault_detected", "fault_angle_est",
                                       "solve_time", "T1_applied", "T2_applied", "T3_applied",
                                       "delta_R_applied"])


def heading_error_deg(df: pd.DataFrame) -> np.ndarray:
    """ssa(psi - psi_ref) in degrees."""
    return np.degrees(ssa(df["psi"].to_numpy() - df["psi_ref"].to_numpy()))
