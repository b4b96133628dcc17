"""The heading/sway subsystem the MPCs predict with, built from auv_model (no copied equations).

State z = [e_psi, v, r] with e_psi = psi - psi_ref (constant reference over the horizon).
With T3 = Tm fixed, surge is not actuated by Theta_f, so surge u is held at its measured
value over the horizon (a parameter) and the tube is computed on this subsystem only.

Actuator vector Theta = [T1, T2, T3, delta_R] as in eq. (5). The optimised inputs are
``HEALTHY_INPUTS`` = (T1, T2, delta_R) for the conventional MPC and ``STUCK_RUDDER_INPUTS`` = (T1, T2)
(Theta_f, eq. 11) once the rudder is known to be stuck; the rest of Theta (T3 = Tm and the
stuck rudder) is the known term tau_c of eqs. (7)-(9).

The prediction model is eq. (4) (through ``auv_model.model``) integrated over one sampling
period T by RK4 with held inputs, linearised by CasADi's automatic differentiation at the
current state and inputs: an affine model z+ = A z + B Theta_sel + c that is exact at the
linearisation point.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import expm

from auv_model import model
from auv_model.integrate import rk4_step
from auv_model.parameters import AUVParameters

HEALTHY_INPUTS = (0, 1, 3)
"""Indices into Theta of the inputs the conventional MPC optimises: T1, T2, delta_R."""
STUCK_RUDDER_INPUTS = (0, 1)
"""Indices into Theta of Theta_f = [T1, T2] (eq. 11), optimised under a rudder-stuck fault."""


def steady_surge_speed(Tm: float, p: AUVParameters) -> float:
    """Surge speed where Tm balances damping: Tm = -(X_u + X_|u|u |u|) u (eqs. 3, 9 with v = r = 0)."""
    a, b = -p.X_uu, -p.X_u
    if a == 0:
        return Tm / b
    return float((-b + np.sqrt(b * b + 4 * a * Tm)) / (2 * a))


@dataclass(frozen=True)
class AffineModel:
    """z+ = A z + B Theta_sel + c, the discrete lateral model at one linearisation point."""

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray


class LateralModel:
    """CasADi functions of the lateral subsystem, made once from ``auv_model.model``."""

    RK4_SUBSTEPS = 2

    def __init__(self, params: AUVParameters, T: float):
        self.params, self.T = params, T
        z, Theta, u, d = ca.SX.sym("z", 3), ca.SX.sym("Theta", 4), ca.SX.sym("u"), ca.SX.sym("d", 3)
        nu = ca.vertcat(u, z[1], z[2])
        tau = model.tau_from_Theta(u, Theta, params)
        nu_dot = model.nu_dot(nu, tau, d, params)
        f = ca.vertcat(z[2], nu_dot[1], nu_dot[2])  # e_psi' = r (eq. 1), v', r' (eq. 4)
        self.f_d = ca.Function("f_lat_d", [z, Theta, u, d], [f])
        """f with a held disturbance d = [d_X, d_Y, d_N] (eq. 3): what the offset-free MPC predicts with"""
        self.f = ca.Function("f_lat", [z, Theta, u], [self.f_d(z, Theta, u, ca.DM.zeros(3))])
        self.jac = ca.Function("jac_lat", [z, Theta, u], [self.f(z, Theta, u), ca.jacobian(self.f(z, Theta, u), z),
                                                          ca.jacobian(self.f(z, Theta, u), Theta)])
        self.jac_d = ca.Function("jac_lat_d", [z, Theta, u, d], [f, ca.jacobian(f, z), ca.jacobian(f, Theta)])
        # one sampling period with RK4 (held inputs), and its Jacobians: discretise, then linearise
        zk, h = z, T / self.RK4_SUBSTEPS
        for _ in range(self.RK4_SUBSTEPS):
            zk = rk4_step(lambda _t, x: self.f_d(x, Theta, u, d), 0.0, zk, h)
        self.F_d = ca.Function("F_lat_d", [z, Theta, u, d], [zk])
        """one sample of RK4 with the disturbance d held (the offset-free prediction)"""
        zk = ca.substitute(zk, d, ca.DM.zeros(3))
        self.F = ca.Function("F_lat", [z, Theta, u], [zk])
        self.F_jac = ca.Function("F_lat_jac", [z, Theta, u],
                                 [zk, ca.densify(ca.jacobian(zk, z)), ca.densify(ca.jacobian(zk, Theta))])

    def continuous(self, z0, Theta0, u):
        f0, A, B4 = self.jac(z0, Theta0, u)
        return np.array(f0).ravel(), np.array(A), np.array(B4)

    def discretise(self, z0, Theta0, u, inputs) -> AffineModel:
        """Affine model z+ = A z + B Theta_sel + c of one RK4 period, linearised at (z0, Theta0).

        The inputs not in ``inputs`` stay at their value in Theta0 (they are part of c).
        Returns the model and, exactly, z0+ = F(z0, Theta0) = A z0 + B Theta0_sel + c.
        """
        F0, A, B4 = self.F_jac(z0, Theta0, u)
        F0, A = np.array(F0).ravel(), np.array(A)
        B = np.array(B4)[:, list(inputs)]
        c = F0 - A @ np.asarray(z0, dtype=float) - B @ np.asarray(Theta0, dtype=float)[list(inputs)]
        return AffineModel(A, B, c)

    def disturbance_map(self, u) -> np.ndarray:
        """Discrete map from a held d = [d_X, d_Y, d_N] to z (the w of eq. 16), shape (3, 3)."""
        f0, A, _ = self.continuous(np.zeros(3), np.zeros(4), u)
        Minv = model.M_inv(self.params)
        E = np.zeros((3, 3))
        E[1:, :] = Minv[1:, :]
        n = 3
        big = np.zeros((2 * n, 2 * n))
        big[:n, :n], big[:n, n:] = A, E
        return expm(big * self.T)[:n, n:]
