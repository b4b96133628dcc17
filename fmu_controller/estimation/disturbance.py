"""Estimate of the persistent disturbance d = [d_X, d_Y, d_N] (eq. 3) and the steady-state target.

Offset-free MPC in the manner of Pannocchia & Rawlings (2003) and Maeder, Borrelli & Morari
(2009): the prediction model is augmented with a constant disturbance,

    nu+ = F(nu, Theta, d),   d+ = d,                                    (eq. 4 over T, RK4)

and an observer estimates d. The whole of nu = [u, v, r] is measured, so the observer is
deadbeat on nu and low-pass on d: each sample the force that explains the one-step
prediction error (``force_residual.ForceResidual``; ~ M (nu_k - F(nu_{k-1}, Theta, d_hat)) / T)
is passed through a first-order filter with time constant ``time_constant``,

    d_hat_k = beta d_hat_{k-1} + (1 - beta) d_inst_k,   beta = exp(-T / time_constant).

This is the Luenberger observer of the augmented model with gains L_nu = I, L_d = (1 - beta) G^-1
(G = dF/dd ~ T M^-1); its d-poles are at beta, its nu-poles at 0. Three disturbances for three
measured outputs and G invertible satisfy the offset-free conditions of Pannocchia & Rawlings
(rank [I - A, -G; I, 0] = 6), so at any steady state the nominal model plus d_hat reproduces
the plant: a prediction model that is off (e.g. 30 % on the hydrodynamic coefficients) is
absorbed into d_hat at the trim, which is what makes the MPC offset-free.

The zero-mean sines of eqs. (38), (40) are attenuated, not removed: a sine of amplitude a at
omega leaks into d_hat with amplitude a |LP(e^{j omega T})| ~ a / sqrt(1 + (omega tau)^2).

Error bound (what the tube must add to its disturbance set): with e = d_c - d_hat for the
persistent part d_c (|d_c(0) - d_hat(0)| <= ``d_persistent_bar``, |d_c'| <= ``d_rate_bar``),

    |e_k| <= beta^k d_persistent_bar + T d_rate_bar (1 - beta^k) / (1 - beta)   (per channel),

and the disturbance the tube sees, w = d - d_hat = HP(d_sin) + e, is bounded by
``hp_gain`` d_bar_sin + |e| with hp_gain = ||1 - LP||_1 = 2 for any bounded d_sin
(<= 1 for a sine after the filter's start-up transient). See docs/estimation.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auv_model import model
from auv_model.parameters import AUVParameters, TABLE1
from fmu_controller.estimation.force_residual import ResidualEstimator
from fmu_common.faults import FaultState

__all__ = ["DisturbanceEstimatorSettings", "DisturbanceEstimator", "believed_applied"]

@dataclass(frozen=True)
class DisturbanceEstimatorSettings:
    """Tuning of the disturbance observer. SI units."""

    sample_time: float = 0.01
    """sampling period T [s]"""
    time_constant: float = 2.0
    """first-order filter time constant tau [s]: 95 % of a step in 3 tau; eq. (38)'s sines leak with
    gain 1/sqrt(1 + (omega tau)^2) = 0.54 (d_X), 0.62 (d_Y), 0.30 (d_N)"""
    command_delay: int = 2
    """samples between publishing a command and the end of the interval it acts over (2: Jacobi)"""
    d_persistent_bar: tuple[float, float, float] = (10.0, 10.0, 10.0)
    """a priori bound on |d_c - d_hat| at start-up or after ``reset`` [N, N, N m]"""
    d_rate_bar: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """bound on the rate of change of the persistent disturbance [N/s, N/s, N m/s] (0: constant)"""
    d_inst_clip: tuple[float, float, float] = (200.0, 200.0, 100.0)
    """the instantaneous residual is clipped to +- this before filtering (outliers, start-up) [N, N, N m]"""
    rk4_substeps: int = 2
    """RK4 sub-steps of the one-step prediction"""

    def __post_init__(self):
        if not self.sample_time > 0 or not self.time_constant > 0:
            raise ValueError(f"sample_time and time_constant must be > 0, got {self.sample_time}, "
                             f"{self.time_constant}")
        if self.command_delay < 1:
            raise ValueError(f"command_delay must be >= 1, got {self.command_delay}")
        for name in ("d_persistent_bar", "d_rate_bar", "d_inst_clip"):
            v = getattr(self, name)
            if len(v) != 3 or any(not (x >= 0) for x in v):
                raise ValueError(f"{name} must be three values >= 0, got {v}")

    @property
    def beta(self) -> float:
        """Filter pole exp(-T / tau)."""
        return math.exp(-self.sample_time / self.time_constant)


def believed_applied(Theta_cmd, delta_R_meas: float, fault: FaultState = FaultState(),
                     p: AUVParameters = TABLE1) -> np.ndarray:
    """Theta the controller believes acted: saturated command (eq. 13), known effectiveness, measured rudder.

    Parameters
    ----------
    Theta_cmd : array_like, shape (4,)
        [T1, T2, T3, delta_R_cmd] that acted over the interval [N, N, N, rad].
    delta_R_meas : float
        Measured rudder angle over that interval [rad] (eq. 6; a stuck rudder's alpha).
    fault : FaultState
        Known thruster effectiveness e1, e2 (the rudder is taken from the measurement).
    """
    Theta = model.apply_thruster_effectiveness(model.saturate(Theta_cmd, p), *fault.effectiveness)
    Theta[3] = delta_R_meas
    return Theta


class DisturbanceEstimator(ResidualEstimator):
    """Observer of the persistent disturbance d_hat, shape (3,) [N, N, N m], and its error bound.

    Per sample, in this order::

        d_hat = est.update(nu, delta_R_meas, fault)   # nu = [u, v, r] measured now
        ...                                           # the MPC predicts with + d_hat
        est.published(Theta_cmd)                      # the command it publishes, shape (4,)
    """

    def __init__(self, settings: DisturbanceEstimatorSettings = DisturbanceEstimatorSettings(),
                 params: AUVParameters = TABLE1, Tm: float = 0.0):
        super().__init__(settings, params, Tm)
        self.d_hat = np.zeros(3)
        self.d_inst = np.zeros(3)
        self.error_bound = np.array(settings.d_persistent_bar, dtype=float)
        self.samples = 0
        self._lo, self._hi = np.array(params.Theta_min, dtype=float), np.array(params.Theta_max, dtype=float)
        self._clip, self._beta = np.asarray(settings.d_inst_clip, dtype=float), settings.beta
        self._rate_step = settings.sample_time * np.asarray(settings.d_rate_bar, dtype=float)

    def update(self, nu, delta_R_meas: float, fault: FaultState = FaultState()) -> np.ndarray:
        """Feed the measurement at t_k; returns d_hat, shape (3,) [N, N, N m].

        Parameters
        ----------
        nu : array_like, shape (3,)
            [u, v, r] measured at t_k [m/s, m/s, rad/s].
        delta_R_meas : float
            Rudder angle measured at t_k (applied over [t_{k-1}, t_k]) [rad].
        fault : FaultState
            What the controller knows of the thrusters' effectiveness (the same as the MPC uses).
        """
        nu = np.asarray(nu, dtype=float)
        if nu.shape != (3,) or not math.isfinite(nu[0] + nu[1] + nu[2] + delta_R_meas):
            raise ValueError(f"nu must be 3 finite values and delta_R_meas finite, got {nu}, {delta_R_meas}")
        if self.nu_prev is not None:
            # believed_applied, inlined (this runs every sample): saturated command, known effectiveness,
            # measured rudder
            Theta = np.minimum(np.maximum(self.commands.acting(), self._lo), self._hi)
            Theta[0] *= fault.T1_effectiveness
            Theta[1] *= fault.T2_effectiveness
            Theta[3] = delta_R_meas
            self.d_inst = np.minimum(np.maximum(self.residual(self.nu_prev, nu, Theta, self.d_hat), -self._clip), self._clip)
            beta = self._beta
            self.d_hat = beta * self.d_hat + (1.0 - beta) * self.d_inst
            self.error_bound = beta * self.error_bound + self._rate_step
            self.samples += 1
        self.nu_prev = nu
        return self.d_hat.copy()

    def reset(self, d_hat=None) -> None:
        """Restart the error bound at ``d_persistent_bar`` (e.g. when what is known of the actuators
        changes and the model error absorbed so far no longer applies); optionally set d_hat."""
        if d_hat is not None:
            self.d_hat = np.asarray(d_hat, dtype=float).reshape(3).copy()
        self.error_bound = np.array(self.s.d_persistent_bar, dtype=float)

    def disturbance_bound(self, d_bar_sin, hp_gain: float = 2.0) -> np.ndarray:
        """Per-channel bound of w = d - d_hat that the tube must cover, shape (3,) [N, N, N m].

        ``hp_gain`` d_bar_sin + error_bound: the zero-mean part of d passes the observer's
        high-pass 1 - LP (L1 gain 2 for any bounded signal; a pure sine after start-up: below 1).
        """
        return hp_gain * np.abs(np.asarray(d_bar_sin, dtype=float)) + self.error_bound

    def to_dict(self) -> dict:
        return {"d_hat": self.d_hat.tolist(), "d_inst": self.d_inst.tolist(),
                "error_bound": self.error_bound.tolist(), "samples": self.samples,
                "nu_prev": None if self.nu_prev is None else self.nu_prev.tolist(),
                "commands": self.commands.to_dict()}

    def load(self, d: dict) -> None:
        self.d_hat, self.d_inst = np.array(d["d_hat"], dtype=float), np.array(d["d_inst"], dtype=float)
        self.error_bound = np.array(d["error_bound"], dtype=float)
        self.samples = int(d["samples"])
        self.nu_prev = None if d["nu_prev"] is None else np.array(d["nu_prev"], dtype=float)
        self.commands.load(d["commands"])
