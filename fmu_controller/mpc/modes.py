"""The tube MPC's modes: the optimised input set and the thrusters' effectiveness a law runs with, each
with its own tube and QP kernel (``Mode``, built by ``TubeMPC`` on first use and cached by ``mode_name``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fmu_common.faults import FaultState
from fmu_controller.mpc.lateral import STUCK_RUDDER_INPUTS, HEALTHY_INPUTS
from fmu_controller.mpc.qp import Kernel
from fmu_controller.mpc.trim import INPUT_NAMES
from fmu_controller.mpc.tube import Tube

__all__ = ["Mode", "mode_name", "effectiveness4", "RUDDER_INPUTS", "EFFECTIVENESS_RESOLUTION"]

EFFECTIVENESS_RESOLUTION = 1e-3
"""Known effectiveness is rounded to this before use, so a mode is built once per fault, not per sample."""
RUDDER_INPUTS = (3,)
"""delta_R alone: the paper's conventional MPC (actuators = "rudder")."""



@dataclass
class Mode:
    """Everything that depends on the optimised input set and the thrusters' effectiveness."""

    inputs: tuple[int, ...]
    tube: Tube | None                       # None: no yaw authority with these inputs (status 2)
    lb: np.ndarray      # actuator limits of the selected inputs
    ub: np.ndarray
    R_Theta: np.ndarray
    blocking: np.ndarray                    # maps the free moves to the N-step input sequence
    kernel: Kernel | None = None         # the per-sample computation (None without a tube)
    lin_key: tuple[float, float, float] | None = None   # (u, v, r) of the last linearisation
    plan: np.ndarray | None = None          # previous optimal decision vector
    z_nominal_next: np.ndarray | None = None
    eff: np.ndarray | None = None           # effectiveness of each selected input (1 for the rudder)
    reason: str = ""                        # why the mode has no tube

    def __post_init__(self):
        if self.eff is None:
            self.eff = np.ones(len(self.inputs))


def mode_name(inputs, eff) -> str:
    """"healthy" / "fault" for the rudder-only sets at full effectiveness, else e.g. "T1*0.5+T2+delta_R"."""
    inputs, eff = tuple(inputs), tuple(float(e) for e in eff)
    if all(e == 1.0 for e in eff):
        if inputs == tuple(HEALTHY_INPUTS):
            return "healthy"
        if inputs == tuple(STUCK_RUDDER_INPUTS):
            return "fault"
        if inputs == RUDDER_INPUTS:
            return "rudder"
    if not inputs:
        return "none"
    return "+".join(INPUT_NAMES[i] + ("" if e == 1.0 else f"*{e:g}") for i, e in zip(inputs, eff))


def effectiveness4(fault: FaultState) -> np.ndarray:
    """[e1, e2, 1, 1], rounded to ``EFFECTIVENESS_RESOLUTION`` (the plant's diag(e) of B_tau columns)."""
    e = [min(max(round(float(x) / EFFECTIVENESS_RESOLUTION) * EFFECTIVENESS_RESOLUTION, 0.0), 1.0)
         for x in fault.effectiveness]
    return np.array([e[0], e[1], 1.0, 1.0])
