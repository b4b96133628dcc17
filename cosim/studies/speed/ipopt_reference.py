"""The same tube-MPC optimal control problem posed directly as a nonlinear program for IPOPT.

This is the paper's kind of set-up (a CasADi NLP solved by IPOPT at every sample) and the
reference the benchmark compares our QP formulation against. It reuses everything of
``TubeMPC`` (tube, weights, move blocking, bounds, fallback) and replaces only the solve: the
prediction is the nonlinear RK4 lateral model in multiple-shooting form instead of the
linearised, condensed one.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from auv_model import model
from fmu_controller.mpc.tube_mpc import MPCSettings, TubeMPC
from fmu_controller.signals import (
    STATUS_FALLBACK,
    STATUS_SOLVED,
    Command,
    Measurement,
)
from fmu_common.faults import FaultState


class IpoptTubeMPC(TubeMPC):
    """TubeMPC whose optimal control problem is the full NLP, solved by IPOPT."""

    def __init__(self, settings: MPCSettings = MPCSettings(), **kw):
        super().__init__(settings, **kw)
        self._nlp = {name: self._make_nlp(mode) for name, mode in self.modes.items()}
        self._guess = {name: None for name in self.modes}

    def _make_nlp(self, mode):
        s, N, m = self.s, self.s.horizon, len(mode.inputs)
        n_moves = mode.blocking.shape[1] // m
        moves = ca.SX.sym("moves", n_moves * m)
        zb = ca.SX.sym("zb", 3 * (N + 1))
        sigma = ca.SX.sym("sigma")
        p = ca.SX.sym("p", 4 + 1)                 # Theta on the way (fixed parts), u
        Theta_fixed, u = p[:4], p[4]
        seq = ca.mtimes(ca.DM(mode.blocking), moves)
        Bt = ca.DM(self._force_map(1.0, mode.inputs))  # placeholder, rebuilt with u below
        J, g = 0, []
        Q, P = ca.DM(self.Q), ca.DM(mode.tube.P)
        Bt = model.B_tau(u, self.p)[1:, list(mode.inputs)]
        R_stage = ca.mtimes([Bt.T, ca.DM(self.R_tau), Bt]) + ca.DM(mode.R_Theta)
        for i in range(N):
            Theta_i = ca.vertcat(*[seq[i * m + mode.inputs.index(j)] if j in mode.inputs else Theta_fixed[j]
                                   for j in range(4)])
            z_i, z_next = zb[3 * i:3 * i + 3], zb[3 * i + 3:3 * i + 6]
            g.append(z_next - self.lateral.F(z_i, Theta_i, u))
            th = seq[i * m:(i + 1) * m]
            J += 0.5 * ca.mtimes([z_i.T, Q, z_i]) + 0.5 * ca.mtimes([th.T, R_stage, th])
        zN = zb[-3:]
        J += 0.5 * ca.mtimes([zN.T, P, zN]) + s.rho_terminal * (0.5 * sigma ** 2 + 1e-3 * sigma)
        b = ca.DM(mode.tube.terminal_box)
        g += [zN - sigma - b, zN + sigma + b]
        w = ca.vertcat(moves, zb, sigma)
        solver = ca.nlpsol("ftmpc_ipopt", "ipopt", {"x": w, "p": p, "f": J, "g": ca.vertcat(*g)},
                           {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 200}, "print_time": False,
                            "error_on_fail": False})
        n_g = 3 * N
        lbg = np.concatenate([np.zeros(n_g), np.full(3, -np.inf), np.zeros(3)])
        ubg = np.concatenate([np.zeros(n_g), np.zeros(3), np.full(3, np.inf)])
        return solver, lbg, ubg, n_moves

    def step(self, meas: Measurement, psi_ref: float, fault: FaultState) -> Command:
        s, N = self.s, self.s.horizon
        name = "fault" if fault.rudder_stuck else "healthy"
        mode, (solver, lbg, ubg, n_moves) = self.modes[name], self._nlp[name]
        m, sel = len(mode.inputs), list(mode.inputs)
        u = float(meas.u)
        z = np.array([float(model.ssa(meas.psi - psi_ref)), meas.v, meas.r])
        Theta_on_way = self.last_Theta.copy()
        if fault.rudder_stuck:
            Theta_on_way[3] = fault.rudder_stuck_angle
        z_pred = np.array(self.lateral.F(z, Theta_on_way, u)).ravel()
        lbx = np.concatenate([np.tile(mode.tube.lb, n_moves), z_pred - mode.tube.s_bar,
                              np.full(3 * N, -np.inf), [0.0]])
        ubx = np.concatenate([np.tile(mode.tube.ub, n_moves), z_pred + mode.tube.s_bar,
                              np.full(3 * N, np.inf), [np.inf]])
        x0 = self._guess[name]
        if x0 is None:
            x0 = np.concatenate([np.zeros(n_moves * m), np.tile(z_pred, N + 1), [0.0]])
        sol = solver(x0=x0, p=np.concatenate([Theta_on_way, [u]]), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        w = np.array(sol["x"]).ravel()
        status, cost = STATUS_SOLVED, 0.0
        if solver.stats()["success"] and np.all(np.isfinite(w)):
            self._guess[name] = w
            Thb0, zb0 = w[:m], w[n_moves * m:n_moves * m + 3]
            Theta_sel = Thb0 + mode.tube.K @ (z_pred - zb0)
            sigma = w[-1]
            cost = float(sol["f"]) - s.rho_terminal * (0.5 * sigma ** 2 + 1e-3 * sigma)
        else:
            status = STATUS_FALLBACK
            self.fallbacks += 1
            Theta_sel = mode.tube.K @ z_pred
        Theta = np.array([0.0, 0.0, s.Tm, fault.rudder_stuck_angle if fault.rudder_stuck else 0.0])
        Theta[sel] = np.clip(Theta_sel, mode.lb, mode.ub)
        self.last_Theta = Theta
        return Command(float(Theta[0]), float(Theta[1]), float(Theta[2]), float(Theta[3]), cost, status)
