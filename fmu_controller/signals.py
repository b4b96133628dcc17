"""Signals exchanged between the controller FMUs and the algorithms inside them (the fault state a law
is given: :class:`fmu_common.faults.FaultState`)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from auv_model.parameters import AUVParameters
    from fmu_common.faults import FaultState

STATUS_SOLVED = 0
"""``status`` output: the optimal control problem was solved (BFTC: always 0)."""
STATUS_FALLBACK = 1
"""``status`` output: the solver failed; the shifted previous plan plus the ancillary law was applied."""
STATUS_NOT_CONTROLLABLE = 2
"""``status`` output: not controllable: no trim (heading held, r = 0) exists within the actuators' hardware
limits against the estimated disturbance, or no actuator with yaw authority is left (FTMPC); BFTC: its
adaptive law's saturation alarm."""
STATUS_REDUCED_ROBUSTNESS = 3
"""``status`` output: a trim exists, but only between the tube's tightened bounds and the hardware limits: it
is used, and the tube's margin for the disturbance is partly spent on it (FTMPC)."""


@dataclass(frozen=True)
class Measurement:
    """Plant outputs seen by a controller at one sample. SI units, radians."""

    t: float
    x: float
    y: float
    psi: float
    u: float
    v: float
    r: float
    delta_R_meas: float

    @property
    def state(self) -> np.ndarray:
        """[x, y, psi, u, v, r]"""
        return np.array([self.x, self.y, self.psi, self.u, self.v, self.r])


@dataclass(frozen=True)
class Command:
    """A controller's output for the next sample interval."""

    T1: float
    T2: float
    T3: float
    delta_R_cmd: float
    cost: float = 0.0
    status: int = STATUS_SOLVED


class Law(Protocol):
    """What the supervisor needs of a heading law (``TubeMPC``, ``BacksteppingFTC``): its step, its prediction
    model and timing (for the thruster estimator it sets up), and its state for the FMU state."""

    params: "AUVParameters"
    """the prediction model's parameters"""
    Tm: float
    """the main thruster's command [N]"""
    sample_time: float
    """[s]"""
    command_delay: int
    """samples from computing a command to seeing it act in the measurements: 2 with delay compensation, else 1"""

    def step(self, meas: Measurement, psi_ref: float, fault: "FaultState") -> Command: ...

    def to_dict(self) -> dict: ...

    def load(self, d: dict) -> None: ...
