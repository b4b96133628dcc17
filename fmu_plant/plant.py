"""The plant's behaviour between FMI calls, free of FMI: what the AUVPlant FMU steps.

Signal flow of one step (commanded and applied actuator values are separate signals)::

    Theta_cmd --saturate (eq. 13, rudder limits of eq. 6)--> --rudder-stuck fault (eq. 6)-->
    Theta_applied --B_tau(u) (eq. 5)--> tau --> eq. (4) with d = d_held + d_sin(t) --> RK4
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from auv_model import model
from auv_model.integrate import integrate
from auv_model.parameters import AUVParameters, TABLE1


@dataclass(frozen=True)
class SinusoidalDisturbance:
    """d_i(t) = amp_i * sin(omega_i * t + phase_i) per channel [X, Y, N], as in eqs. (38), (40).

    A cosine is a sine with phase pi/2: eq. (38)'s d_Y = 0.3 cos(0.2 pi t) is amp 0.3,
    omega 0.2 pi, phase pi/2.
    """

    amp: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega: tuple[float, float, float] = (0.0, 0.0, 0.0)
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __call__(self, t: float) -> np.ndarray:
        return np.asarray(self.amp) * np.sin(np.asarray(self.omega) * t + np.asarray(self.phase))

    def bound(self) -> np.ndarray:
        """Per-channel bound |d_i| <= amp_i."""
        return np.abs(np.asarray(self.amp, dtype=float))


@dataclass
class AUVPlantModel:
    """State, actuators and integration of the AUV plant.

    Attributes:
        state: [x, y, psi, u, v, r], shape (6,), SI units, psi continuous (not wrapped).
    """

    params: AUVParameters = TABLE1
    state: np.ndarray = field(default_factory=lambda: np.zeros(6))
    disturbance: SinusoidalDisturbance = field(default_factory=SinusoidalDisturbance)

    def applied_actuators(self, Theta_cmd, rudder_stuck: bool, stuck_angle: float) -> np.ndarray:
        """Theta actually applied: saturated command, then the stuck rudder (eqs. 6, 13)."""
        if rudder_stuck and not (self.params.delta_R_min <= stuck_angle <= self.params.delta_R_max):
            raise ValueError(f"rudder_stuck_angle = {stuck_angle} rad lies outside the rudder range "
                             f"[{self.params.delta_R_min}, {self.params.delta_R_max}] rad (eq. 6)")
        return model.apply_rudder_stuck(model.saturate(Theta_cmd, self.params), rudder_stuck, stuck_angle)

    def derivative(self, t: float, state: np.ndarray, Theta: np.ndarray, d_held: np.ndarray) -> np.ndarray:
        """eq. (4) with tau = B_tau(u(t)) Theta (eq. 5) and d = d_held + d_sin(t)."""
        tau = model.tau_from_Theta(state[3], Theta, self.params)
        return model.state_derivative(state, tau, d_held + self.disturbance(t), self.params)

    def step(self, t: float, h: float, Theta_applied: np.ndarray, d_held: np.ndarray) -> None:
        """Advance the state from t to t + h with the applied actuators held over the step."""
        Theta_applied = np.asarray(Theta_applied, dtype=float)
        d_held = np.asarray(d_held, dtype=float)
        new_state = integrate(lambda s, x: self.derivative(s, x, Theta_applied, d_held), t, self.state, h)
        if not np.all(np.isfinite(new_state)):
            raise FloatingPointError(f"integration from t = {t} over h = {h} gave a non-finite state")
        self.state = new_state
