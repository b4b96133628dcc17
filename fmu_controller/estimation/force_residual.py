"""The force/moment residual of the nominal model over one sample: what both estimators read.

Between two samples t_{k-1} and t_k the prediction model (eq. 4 through ``auv_model.model``,
RK4 over T with the actuators held) gives

    nu_pred = F(nu_{k-1}, Theta, d),     F: R^3 x R^4 x R^3 -> R^3,

and the measured nu_k differs from it by what the model does not know. The residual is expressed
as the constant force/moment over the interval that would explain the difference (one
Gauss-Newton step on d, exact up to the O(T^2) nonlinearity of RK4 in d):

    d_inst = d + G^-1 (nu_k - F(nu_{k-1}, Theta, d)),   G = dF/dd  (~ T M^-1, eq. 3).

With ``d = 0`` this is ``M (nu_k - F(nu_{k-1}, Theta, 0)) / T`` to first order in T.

The actuator vector over the interval is Theta = [T1, T2, T3, delta_R]: the thruster commands
that were on their way (``CommandHistory``; the Jacobi loop applies the command computed at
t_{k-2} over [t_{k-1}, t_k]) and the *measured* rudder angle ``delta_R_meas`` at t_k, which is
the angle applied over that interval. Using the measured angle means a stuck rudder's force
(eq. 9) is explained by the model from its first stuck sample on, before the rudder detector
latches, and never shows as a thruster fault or a disturbance.
"""
from __future__ import annotations

from collections import deque

import casadi as ca
import numpy as np

from auv_model import model
from auv_model.compiled import BufferedFunction
from auv_model.integrate import rk4_step
from auv_model.parameters import AUVParameters, TABLE1

__all__ = ["ForceResidual", "CommandHistory"]


class ForceResidual:
    """One-step prediction of nu by eq. (4) and the force/moment that explains its error.

    Parameters
    ----------
    params : AUVParameters
        The *prediction* model's parameters (the controller's belief, possibly off the plant's).
    T : float
        Sample time [s].
    substeps : int
        RK4 sub-steps over T (2, as ``lateral.LateralModel``).
    """

    def __init__(self, params: AUVParameters = TABLE1, T: float = 0.01, substeps: int = 2):
        if not T > 0 or substeps < 1:
            raise ValueError(f"need T > 0 and substeps >= 1, got T = {T}, substeps = {substeps}")
        self.params, self.T = params, T
        nu, Theta, d = ca.SX.sym("nu", 3), ca.SX.sym("Theta", 4), ca.SX.sym("d", 3)

        def f(x):
            return model.nu_dot(x, model.tau_from_Theta(x[0], Theta, params), d, params)

        x, h = nu, T / substeps
        for _ in range(substeps):
            x = rk4_step(lambda _t, x_: f(x_), 0.0, x, h)
        self.F = ca.Function("F_nu", [nu, Theta, d], [x, ca.jacobian(x, d)])
        nu_k = ca.SX.sym("nu_k", 3)
        d_inst = d + ca.solve(ca.jacobian(x, d), nu_k - x)
        # the residual as one CasADi function evaluated in place (no numpy <-> DM conversion per sample)
        self._res = BufferedFunction(ca.Function("d_inst", [nu, nu_k, Theta, d], [ca.densify(d_inst)]))

    def predict(self, nu_prev, Theta, d=np.zeros(3)) -> np.ndarray:
        """nu one sample after ``nu_prev`` with Theta and d held, shape (3,) [m/s, m/s, rad/s]."""
        return np.array(self.F(nu_prev, Theta, d)[0]).ravel()

    def __call__(self, nu_prev, nu, Theta, d=np.zeros(3)) -> np.ndarray:
        """d_inst = d + G^-1 (nu - F(nu_prev, Theta, d)), shape (3,) [N, N, N m].

        Parameters
        ----------
        nu_prev, nu : array_like, shape (3,)
            [u, v, r] measured at t_{k-1} and t_k [m/s, m/s, rad/s].
        Theta : array_like, shape (4,)
            [T1, T2, T3, delta_R] believed applied over [t_{k-1}, t_k] [N, N, N, rad].
        d : array_like, shape (3,)
            Disturbance the prediction already assumes [N, N, N m].
        """
        f = self._res
        f.args[0][:], f.args[1][:], f.args[2][:], f.args[3][:] = nu_prev, nu, Theta, d
        f()
        return f.res[0].copy()


class CommandHistory:
    """The commands a controller published, to know which one acted over the last interval.

    ``delay`` = 2 for the Jacobi master (and the in-process ``cosim.closed_loop``): the command
    computed at t_{k-2} acts over [t_{k-1}, t_k]; ``delay`` = 1 when the plant is stepped after
    the controller within the same communication step. Before ``delay`` commands have been
    published, ``initial`` is assumed to have acted.
    """

    def __init__(self, delay: int = 2, initial=(0.0, 0.0, 0.0, 0.0)):
        if delay < 1:
            raise ValueError(f"command delay must be >= 1 sample, got {delay}")
        self.delay = delay
        self.initial = np.asarray(initial, dtype=float)
        self._queue: deque = deque(maxlen=delay)

    def published(self, Theta_cmd) -> None:
        """Record the command [T1, T2, T3, delta_R_cmd] just published, shape (4,)."""
        self._queue.append([float(x) for x in Theta_cmd])

    def acting(self) -> np.ndarray:
        """The command that acted over the interval ending at this sample, shape (4,)."""
        return np.array(self.acting_list())

    def acting_list(self) -> list[float]:
        """:meth:`acting` as a list of floats (for a caller that works in scalars)."""
        if len(self._queue) < self.delay:
            return self.initial.tolist()
        return list(self._queue[0])

    def to_dict(self) -> dict:
        return {"queue": [list(c) for c in self._queue]}

    def load(self, d: dict) -> None:
        self._queue = deque(d["queue"], maxlen=self.delay)


class ResidualEstimator:
    """What both residual-based estimators share (``disturbance_estimator``, ``effectiveness_estimator``):
    settings ``s`` (with ``sample_time``, ``rk4_substeps``, ``command_delay``), the prediction model's
    parameters ``p``, the one-step :class:`ForceResidual`, the :class:`CommandHistory` of the published
    commands and the previous measurement ``nu_prev``."""

    def __init__(self, settings, params: AUVParameters, Tm: float):
        self.s, self.p = settings, params
        self.residual = ForceResidual(params, settings.sample_time, settings.rk4_substeps)
        self.commands = CommandHistory(settings.command_delay, (0.0, 0.0, Tm, 0.0))
        self.nu_prev: np.ndarray | None = None

    def published(self, Theta_cmd) -> None:
        """Record the command [T1, T2, T3, delta_R_cmd] the controller has just published, shape (4,)."""
        self.commands.published(Theta_cmd)
