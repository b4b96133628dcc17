"""Fault-tolerant tube MPC (FTMPC), eqs. (16)-(30), and the conventional MPC as its special case.

Per sample (T = sample_time):

1. Delay compensation (loop timing): the command computed now reaches the plant one sample
   later, so the state is first predicted one step ahead with the command already on its way.
2. Linearise the lateral model (``lateral.LateralModel``, from ``auv_model``) at that state and
   discretise it (ZOH) -> z+ = A z + B Theta_sel + c. With a known rudder-stuck fault the
   stuck rudder's force tau_c (eq. 9) sits in c and only Theta_f = [T1, T2] is optimised
   (eqs. 10-12, 28); otherwise the healthy set [T1, T2, delta_R] is (conventional MPC, and FTMPC
   before a fault).
3. Solve the nominal tube MPC as a dense condensed QP (CasADi ``conic``, qpOASES by default):

       min  sum_i 1/2 zb_i' Q zb_i + 1/2 taub_i' R taub_i + 1/2 Thb_i' R_Theta Thb_i
            + 1/2 zb_N' P zb_N + rho/2 sigma^2 + rho_1 sigma                       (eqs. 24, 27)
       s.t. zb_{i+1} = A zb_i + B Thb_i + c                                           (eq. 17)
            z - zb_0 in S_K(inf)   (box; Mayne, Seron & Rakovic 2005: zb_0 is optimised)
            Thb_i in U - K S_K(inf)   (tightened box, eq. 21 / 28)
            |zb_N| <= b_Omega + sigma, sigma >= 0   (a box inside Omega(eps), eq. 25, softened)

   taub = B_tau,sel Thb is the lateral force of the optimised actuators (R_tau = B' R B, eq. 27).
   R_Theta is a small Bryson-scaled weight on each actuator (our addition) that makes the split
   between thrusters and rudder unique; sigma softens the terminal set because a 0.1-0.3 s
   horizon cannot reach Omega(eps) during a 90 deg heading change.
4. Apply Theta = Thb_0 + K (z - zb_0) (eq. 18), clipped to the actuator limits.

On a solver failure the shifted previous plan plus the ancillary law is applied and
``status`` = 1; with no previous plan the ancillary LQR law alone.

Thruster faults (loss of effectiveness e_i in [0, 1], known through ``FaultInfo``): the
prediction model and the force map use B_tau diag(e), i.e. the columns of the thrusters scaled
by their effectiveness; a thruster with e_i < ``DEAD_EFFECTIVENESS`` is dropped from the
optimised set (commanded 0). A *mode* (tube, K, P, tightened bounds, QP solver, plan) is kept
per optimised input set and effectiveness, built when first needed and cached: "healthy"
(T1, T2, delta_R, e = 1) and "fault" (T1, T2, e = 1) at start-up as before, any other
combination (e.g. "T2+delta_R" for a dead T1, "T1*0.5+T2" for a halved T1 and a stuck rudder)
lazily. ``status`` = 2 (not controllable) when no optimised input is left that makes a yaw
moment (both thrusters dead and the rudder stuck), when the tube cannot be built for the
combination, with a known thruster fault when a single optimised input left cannot hold a
steady heading (its trim lies beyond its limits), or, with a known thruster fault, when the
optimised inputs' yaw moment has been
at its limit for longer than ``sat_alarm_time`` while the heading error is outside ``sat_band``
and has not decreased (by more than a tenth of the band). With the rudder-only modes the law,
its outputs and its status are those of the rudder-only FTMPC exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from collections import deque

from auv_model import model
from auv_model.parameters import AUVParameters, TABLE1
from fmu_controller.lateral import FAULT_INPUTS, HEALTHY_INPUTS, LateralModel, steady_surge_speed
from fmu_controller.signals import (STATUS_FALLBACK, STATUS_NOT_CONTROLLABLE, STATUS_SOLVED, Command, FaultInfo,
                                    Measurement)
from fmu_controller.settings import MPCSettings
from fmu_controller.tube import Tube, make_tube

DEAD_EFFECTIVENESS = 0.01
"""A thruster whose known effectiveness is below this is treated as dead (not optimised, commanded 0)."""
EFFECTIVENESS_RESOLUTION = 1e-3
"""Known effectiveness is rounded to this before use, so a mode is built once per fault, not per sample."""
_INPUT_NAMES = {0: "T1", 1: "T2", 3: "delta_R"}


@dataclass
class _Mode:
    """Everything that depends on the optimised input set and the thrusters' effectiveness."""

    inputs: tuple[int, ...]
    tube: Tube | None                       # None: no yaw authority with these inputs (status 2)
    lb: np.ndarray      # actuator limits of the selected inputs
    ub: np.ndarray
    R_Theta: np.ndarray
    solver: ca.Function
    blocking: np.ndarray                    # maps the free moves to the N-step input sequence
    move_lengths: np.ndarray                # diag(steps each move is held)
    state_weights: np.ndarray               # blockdiag(Q, ..., Q, P) over zb_0..zb_N
    condensed: "_Condensed | None" = None   # QP matrices at the last linearisation
    plan: np.ndarray | None = None          # previous optimal decision vector
    z_nominal_next: np.ndarray | None = None
    eff: np.ndarray | None = None           # effectiveness of each selected input (1 for the rudder)
    reason: str = ""                        # why the mode has no tube

    def __post_init__(self):
        if self.eff is None:
            self.eff = np.ones(len(self.inputs))


@dataclass(frozen=True)
class _Condensed:
    key: np.ndarray     # (u, v, r) of the linearisation
    A: np.ndarray
    B: np.ndarray
    powers: np.ndarray  # A^0 .. A^N
    Phi: np.ndarray
    Gam: np.ndarray
    WS: np.ndarray      # state weights times S
    H: np.ndarray
    A_g: np.ndarray


class TubeMPC:
    """The FTMPC law. ``fault_tolerant=False`` gives the conventional MPC (never reconfigures)."""

    def __init__(self, settings: MPCSettings = MPCSettings(), params: AUVParameters = TABLE1):
        self.s, self.p = settings, params
        self.lateral = LateralModel(params, settings.sample_time)
        self.u_op = steady_surge_speed(settings.T_m, params)
        self.Q = np.diag([settings.q_psi, settings.q_v, settings.q_r])
        self.R_tau = np.diag([settings.r_Y, settings.r_N])
        full_lb = np.array(params.Theta_min)
        full_ub = np.array(params.Theta_max)
        self._full_lb, self._full_ub = full_lb, full_ub
        self.modes = {
            "healthy": self._make_mode(HEALTHY_INPUTS, 0.0, full_lb, full_ub),
            "fault": self._make_mode(FAULT_INPUTS, 0.0, full_lb, full_ub),
        }
        self.last_Theta = np.array([0.0, 0.0, settings.T_m, 0.0])
        self.fallbacks = 0
        self.sat_errors: deque = deque(maxlen=self._alarm_steps() + 1)   # |e_psi| while saturated
        self.last_mode = "healthy"

    def _alarm_steps(self) -> int:
        return max(1, int(math.ceil(self.s.sat_alarm_time / self.s.sample_time - 1e-9)))

    # ------------------------------------------------------------------ set-up
    def _force_map(self, u: float, inputs, eff=None) -> np.ndarray:
        """[F_Y, N] rows of B_tau(u) for the selected inputs (eq. 5), columns scaled by their effectiveness."""
        Bt = model.B_tau(u, self.p)[1:, list(inputs)]
        return Bt if eff is None else Bt * np.asarray(eff, dtype=float)

    @staticmethod
    def mode_name(inputs, eff) -> str:
        """"healthy" / "fault" for the rudder-only sets at full effectiveness, else e.g. "T1*0.5+T2+delta_R"."""
        inputs, eff = tuple(inputs), tuple(float(e) for e in eff)
        if all(e == 1.0 for e in eff):
            if inputs == tuple(HEALTHY_INPUTS):
                return "healthy"
            if inputs == tuple(FAULT_INPUTS):
                return "fault"
        if not inputs:
            return "none"
        return "+".join(_INPUT_NAMES[i] + ("" if e == 1.0 else f"*{e:g}") for i, e in zip(inputs, eff))

    def select(self, fault: FaultInfo) -> tuple[tuple[int, ...], tuple[float, ...]]:
        """The optimised inputs and their effectiveness for what is known about the actuators."""
        e = self.effectiveness4(fault)
        candidates = (0, 1) if fault.rudder_stuck else (0, 1, 3)
        inputs = tuple(i for i in candidates if e[i] >= DEAD_EFFECTIVENESS)
        return inputs, tuple(float(e[i]) for i in inputs)

    @staticmethod
    def effectiveness4(fault: FaultInfo) -> np.ndarray:
        """[e1, e2, 1, 1], rounded to ``EFFECTIVENESS_RESOLUTION`` (the plant's diag(e) of B_tau columns)."""
        e = [min(max(round(float(x) / EFFECTIVENESS_RESOLUTION) * EFFECTIVENESS_RESOLUTION, 0.0), 1.0)
             for x in fault.effectiveness]
        return np.array([e[0], e[1], 1.0, 1.0])

    def mode(self, inputs, eff) -> _Mode:
        """The mode of this input set and effectiveness, built on first use and cached."""
        name = self.mode_name(inputs, eff)
        if name not in self.modes:
            self.modes[name] = self._make_mode(tuple(inputs), 0.0, self._full_lb, self._full_ub, eff)
        return self.modes[name]

    def _make_mode(self, inputs, delta0, full_lb, full_ub, eff=None) -> _Mode:
        s = self.s
        eff = np.ones(len(inputs)) if eff is None else np.asarray(eff, dtype=float)
        lb, ub = full_lb[list(inputs)], full_ub[list(inputs)]
        blocking = self._blocking(max(1, len(inputs)))
        if not inputs:
            return _Mode(tuple(inputs), None, lb, ub, np.zeros((0, 0)), None, blocking, np.zeros((0, 0)),
                         np.zeros((0, 0)), eff=eff, reason="no optimised input left (thrusters dead, rudder stuck)")
        Theta0 = np.array([0.0, 0.0, s.T_m, delta0])
        lin = self.lateral.discretise(np.zeros(3), Theta0, self.u_op, inputs)
        Bt = self._force_map(self.u_op, inputs, eff)
        ranges = np.maximum(np.abs(full_lb), np.abs(full_ub))[list(inputs)]
        R_Theta = s.rho_Theta * np.diag(1.0 / ranges ** 2)
        R = Bt.T @ self.R_tau @ Bt + R_Theta
        w_bar = np.abs(self.lateral.disturbance_map(self.u_op)) @ np.asarray(s.d_bar)
        w_bar = np.maximum(w_bar, 1e-9)  # keep W full-dimensional when a bound is zero
        try:
            tube = make_tube(lin.A, lin.B * eff, self.Q, R, w_bar, lb, ub)
        except (ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
            return _Mode(tuple(inputs), None, lb, ub, R_Theta, None, blocking, np.zeros((0, 0)),
                         np.zeros((0, 0)), eff=eff, reason=f"no tube for inputs {inputs}: {exc}")
        blocking = self._blocking(len(inputs))
        n_w = blocking.shape[1] + 3 + 1
        qp = {"h": ca.Sparsity.dense(n_w, n_w), "a": ca.Sparsity.dense(6, n_w)}
        opts = {"error_on_fail": False}
        if s.solver == "qpoases":
            opts.update({"printLevel": "none", "nWSR": s.max_iter, "sparse": False})
        elif s.solver == "daqp":
            opts.update({"daqp": {"iter_limit": s.max_iter}})
        elif s.solver == "osqp":
            opts.update({"osqp": {"verbose": False, "max_iter": s.max_iter}})
        solver = ca.conic(f"mpc_{len(inputs)}", s.solver, qp, opts)
        state_weights = np.kron(np.eye(s.horizon + 1), self.Q)
        state_weights[-3:, -3:] = tube.P
        steps_per_move = blocking[::len(inputs), ::len(inputs)].sum(axis=0)
        return _Mode(tuple(inputs), tube, lb, ub, R_Theta, solver, blocking, np.diag(steps_per_move),
                     state_weights, eff=eff)

    def _blocking(self, m: int) -> np.ndarray:
        """(N m, n_moves m) 0/1 matrix holding each free move for ceil(N / moves) steps."""
        N = self.s.horizon
        n_moves = min(N, max(1, self.s.moves))
        length = math.ceil(N / n_moves)
        n_moves = math.ceil(N / length)
        Tb = np.zeros((N, n_moves))
        Tb[np.arange(N), np.arange(N) // length] = 1.0
        return np.kron(Tb, np.eye(m))

    # ------------------------------------------------------------------ per sample
    def step(self, meas: Measurement, psi_ref: float, fault: FaultInfo) -> Command:
        s = self.s
        inputs, eff = self.select(fault)
        mode = self.mode(inputs, eff)
        self.last_mode = self.mode_name(inputs, eff)
        u = float(meas.u)
        z = np.array([float(model.ssa(meas.psi - psi_ref)), meas.v, meas.r])
        Theta_on_way = self.last_Theta.copy()
        if fault.rudder_stuck:
            Theta_on_way[3] = fault.alpha
        if mode.tube is None:
            return self._not_controllable(fault)
        sel = list(inputs)
        Theta_eff = Theta_on_way * self.effectiveness4(fault)   # what the plant applies (exact when e = 1)
        if s.delay_compensation:
            z_pred = np.array(self.lateral.F(z, Theta_eff, u)).ravel()   # command on its way
        else:
            z_pred = z
        cond = self._condensed(mode, z_pred, Theta_on_way, u)
        F_next = np.array(self.lateral.F(z_pred, Theta_eff, u)).ravel()
        c = F_next - cond.A @ z_pred - cond.B @ Theta_on_way[sel]        # exact at z_pred
        g, lba, uba, lbx, ubx, Lam, J_const = self._qp_vectors(cond, c, z_pred, mode)
        status, cost = STATUS_SOLVED, 0.0
        sol = None
        if np.all(np.isfinite(g)) and np.all(np.isfinite(lbx)) and np.all(np.isfinite(cond.H)):
            sol = mode.solver(h=cond.H, g=g, a=cond.A_g, lba=lba, uba=uba, lbx=lbx, ubx=ubx,
                              x0=self._warm_start(mode, len(g)))
        ok = sol is not None and mode.solver.stats()["success"] and np.all(np.isfinite(np.array(sol["x"])))
        m = len(inputs)
        if ok:
            w = np.array(sol["x"]).ravel()
            mode.plan = w
            nU = mode.blocking.shape[1]
            Thb0, zb0 = w[:m], w[nU:nU + 3]
            mode.z_nominal_next = cond.Phi[0:3] @ zb0 + cond.Gam[0:3] @ w[:nU] + Lam[0:3]
            Theta_sel = Thb0 + mode.tube.K @ (z_pred - zb0)
            sigma = w[-1]
            # J of eq. (27) (eq. 24 when healthy): the QP objective plus its constant, minus the slack penalty
            cost = float(sol["cost"]) + J_const - self.s.rho_terminal * (0.5 * sigma ** 2 + 1e-3 * sigma)
        else:
            status = STATUS_FALLBACK
            self.fallbacks += 1
            Theta_sel = self._fallback(mode, z_pred)
        Theta_sel = np.clip(Theta_sel, mode.lb, mode.ub)
        Theta = np.array([0.0, 0.0, s.T_m, fault.alpha if fault.rudder_stuck else 0.0])
        Theta[list(inputs)] = Theta_sel
        if not np.all(np.isfinite(Theta)):  # last line of defence: never publish NaN
            Theta, status = np.array([0.0, 0.0, s.T_m, Theta_on_way[3]]), STATUS_FALLBACK
        elif self.last_mode not in ("healthy", "fault") and (
                self._saturation_alarm(mode, Theta[list(inputs)], u, abs(z[0]))
                or self._no_trim(mode, Theta * self.effectiveness4(fault), u, float(z[1]))):
            status = STATUS_NOT_CONTROLLABLE
        self.last_Theta = Theta
        return Command(float(Theta[0]), float(Theta[1]), float(Theta[2]), float(Theta[3]), cost, status)

    def _not_controllable(self, fault: FaultInfo) -> Command:
        """No yaw authority: thrusters off, the rudder where it is stuck (or centred), status 2."""
        Theta = np.array([0.0, 0.0, self.s.T_m, fault.alpha if fault.rudder_stuck else 0.0])
        self.last_Theta = Theta
        self.sat_errors.clear()
        return Command(float(Theta[0]), float(Theta[1]), float(Theta[2]), float(Theta[3]), 0.0,
                       STATUS_NOT_CONTROLLABLE)

    def _no_trim(self, mode: _Mode, Theta_applied: np.ndarray, u: float, v: float) -> bool:
        """One optimised input left: True when holding a heading (r = 0) needs more than it can give.

        The trim solves the sway and yaw rows of eq. (4) (``lateral.f``, nonlinear, u held, no
        disturbance) for (v, Theta_i) by Newton's method from the current sway speed; e_psi does not
        enter the dynamics and with one input the trim is unique. The stuck rudder's force and the
        sway it and the thruster cause (with the yaw moment of C(nu)) are all in it: e.g. a lone T1
        against a rudder stuck at +15 deg at 2.7 m/s needs 51 N of its 50 N.
        """
        if len(mode.inputs) != 1:
            return False
        i, e = mode.inputs[0], float(mode.eff[0])
        Theta = np.array(Theta_applied, dtype=float)
        x = np.array([v, Theta[i]])
        for _ in range(20):
            Theta[i] = x[1]
            f, Jz, JT = self.lateral.jac(np.array([0.0, x[0], 0.0]), Theta, u)
            f, Jz, JT = np.array(f).ravel(), np.array(Jz), np.array(JT)
            J = np.array([[Jz[1, 1], JT[1, i]], [Jz[2, 1], JT[2, i]]])
            if not np.all(np.isfinite(J)) or abs(np.linalg.det(J)) < 1e-12:
                return True
            dx = np.linalg.solve(J, -f[1:3])
            x += dx
            if np.all(np.abs(dx) < 1e-9 * (1.0 + np.abs(x))):
                break
        else:
            return True
        return not (e * mode.lb[0] - 1e-9 <= x[1] <= e * mode.ub[0] + 1e-9)

    def _saturation_alarm(self, mode: _Mode, Theta_sel: np.ndarray, u: float, abs_e: float) -> bool:
        """True when the optimised inputs' yaw moment has sat at its limit (within 1 % of its range)
        for longer than ``sat_alarm_time`` while |e_psi| stayed above ``sat_band`` and did not
        decrease by more than a tenth of it over that time."""
        N_row = self._force_map(u, mode.inputs, mode.eff)[1]
        lo, hi = N_row * mode.lb, N_row * mode.ub
        N_min, N_max = float(np.minimum(lo, hi).sum()), float(np.maximum(lo, hi).sum())
        N_cmd = float(N_row @ Theta_sel)
        tol = 0.01 * (N_max - N_min) + 1e-9
        if not (N_cmd >= N_max - tol or N_cmd <= N_min + tol):
            self.sat_errors.clear()
            return False
        self.sat_errors.append(abs_e)
        if len(self.sat_errors) < self.sat_errors.maxlen:
            return False
        return abs_e > self.s.sat_band and abs_e > self.sat_errors[0] - 0.1 * self.s.sat_band

    def _condensed(self, mode: _Mode, z: np.ndarray, Theta: np.ndarray, u: float) -> "_Condensed":
        """The condensed QP matrices, re-linearised only when (u, v, r) moved by more than the
        tolerances since the last linearisation (``relin_tol``); between re-linearisations the
        affine term c is still computed exactly at every sample, so the first predicted step is
        exact and only the Jacobians A, B are reused."""
        key = np.array([u, z[1], z[2]])
        cached = mode.condensed
        if cached is not None and np.all(np.abs(key - cached.key) <= np.asarray(self.s.relin_tol)):
            return cached
        mode.condensed = self._linearise(mode, key)
        return mode.condensed

    def _linearise(self, mode: _Mode, key: np.ndarray) -> "_Condensed":
        """Condensed matrices at (u, v, r) = key (A and B depend on nothing else)."""
        u, v, r = (float(k) for k in key)
        lin = self.lateral.discretise(np.array([0.0, v, r]), np.array([0.0, 0.0, self.s.T_m, 0.0]), u, mode.inputs)
        return self._condense(lin.A, lin.B * mode.eff, u, mode, np.asarray(key, dtype=float))

    def _condense(self, A, B, u, mode: _Mode, key) -> "_Condensed":
        """Prediction matrices for w = [moves (n_moves x m), zb_0, sigma] and the QP's H and A.

        Move blocking: the N-step input sequence is Tb @ moves, each move held for
        ceil(N / n_moves) steps (at most ``moves`` free moves), which keeps the QP small.
        """
        s, N, m = self.s, self.s.horizon, len(mode.inputs)
        Tb = mode.blocking                       # (N * m, n_moves * m)
        nU = Tb.shape[1]
        n_w = nU + 4
        powers = np.empty((N + 1, 3, 3))
        powers[0] = np.eye(3)
        for k in range(N):
            powers[k + 1] = A @ powers[k]
        AkB = powers[:N] @ B                      # A^k B, shape (N, 3, m)
        lag = np.subtract.outer(np.arange(N), np.arange(N))
        blocks = np.where((lag >= 0)[:, :, None, None], AkB[np.clip(lag, 0, None)], 0.0)
        Gam = blocks.transpose(0, 2, 1, 3).reshape(3 * N, N * m) @ Tb   # zb_{i+1} from the moves
        Phi = powers[1:].reshape(3 * N, 3)                                # zb_{i+1} from zb_0
        # all predicted states zb_0..zb_N as S w + s0
        S = np.zeros((3 * (N + 1), n_w))
        S[0:3, nU:nU + 3] = np.eye(3)
        S[3:, :nU], S[3:, nU:nU + 3] = Gam, Phi
        WS = mode.state_weights @ S
        H = S.T @ WS
        Bt = self._force_map(u, mode.inputs, mode.eff)
        R_stage = Bt.T @ self.R_tau @ Bt + mode.R_Theta
        H[:nU, :nU] += np.kron(mode.move_lengths, R_stage)   # = Tb' blockdiag(R_stage) Tb
        H[-1, -1] += s.rho_terminal
        H = 0.5 * (H + H.T)
        # terminal set rows: zb_N - sigma <= b and zb_N + sigma >= -b
        SN = S[-3:]
        A_g = np.vstack([SN, SN])
        A_g[:3, -1] -= 1.0
        A_g[3:, -1] += 1.0
        return _Condensed(key, A, B, powers, Phi, Gam, WS, H, A_g)

    def _qp_vectors(self, cond: "_Condensed", c: np.ndarray, z_pred: np.ndarray, mode: _Mode):
        """The per-sample parts of the QP: g, the constraint and variable bounds, and J's constant."""
        N, m = self.s.horizon, len(mode.inputs)
        nU = mode.blocking.shape[1]
        Lam = np.cumsum(cond.powers[:N] @ c, axis=0).reshape(3 * N)   # zb_{i+1} from c
        s0 = np.concatenate([np.zeros(3), Lam])
        g = cond.WS.T @ s0
        g[-1] += self.s.rho_terminal * 1e-3
        sN, b, inf = s0[-3:], mode.tube.terminal_box, np.inf
        n_moves = nU // m
        lba = np.concatenate([np.full(3, -inf), -b - sN])
        uba = np.concatenate([b - sN, np.full(3, inf)])
        lbx = np.concatenate([np.tile(mode.tube.lb, n_moves), z_pred - mode.tube.s_bar, [0.0]])
        ubx = np.concatenate([np.tile(mode.tube.ub, n_moves), z_pred + mode.tube.s_bar, [inf]])
        J_const = 0.5 * s0 @ (mode.state_weights @ s0)
        return g, lba, uba, lbx, ubx, Lam, J_const

    def _warm_start(self, mode: _Mode, n_w: int) -> np.ndarray:
        if mode.plan is None or len(mode.plan) != n_w:
            return np.zeros(n_w)
        return mode.plan.copy()

    def _fallback(self, mode: _Mode, z_pred: np.ndarray) -> np.ndarray:
        """Shifted previous plan plus the ancillary law; the ancillary LQR law with no plan."""
        m = len(mode.inputs)
        if mode.plan is None or mode.z_nominal_next is None:
            return mode.tube.K @ z_pred
        nU = mode.blocking.shape[1]
        sequence = mode.blocking @ mode.plan[:nU]
        Thb = sequence[m:2 * m] if self.s.horizon > 1 else sequence[:m]
        Theta = Thb + mode.tube.K @ (z_pred - mode.z_nominal_next)
        mode.plan = None  # the shift is used once; the next success re-seeds it
        return Theta

    # ------------------------------------------------------------------ FMU state
    def to_dict(self) -> dict:
        return {"last_Theta": self.last_Theta.tolist(), "fallbacks": self.fallbacks,
                "mode_specs": {k: {"inputs": list(v.inputs), "eff": [float(e) for e in v.eff]}
                               for k, v in self.modes.items()},
                "sat_errors": list(self.sat_errors), "last_mode": self.last_mode,
                "linearised_at": {k: (None if v.condensed is None else v.condensed.key.tolist())
                                  for k, v in self.modes.items()},
                "plans": {k: (None if v.plan is None else v.plan.tolist()) for k, v in self.modes.items()},
                "znext": {k: (None if v.z_nominal_next is None else v.z_nominal_next.tolist())
                          for k, v in self.modes.items()}}

    def load(self, d: dict) -> None:
        self.last_Theta = np.array(d["last_Theta"])
        self.fallbacks = d["fallbacks"]
        for spec in d.get("mode_specs", {}).values():
            self.mode(tuple(spec["inputs"]), tuple(spec["eff"]))
        self.sat_errors.clear()
        self.sat_errors.extend(d.get("sat_errors", []))
        self.last_mode = d.get("last_mode", "healthy")
        for k, v in self.modes.items():
            if k not in d["plans"]:
                continue
            v.plan = None if d["plans"][k] is None else np.array(d["plans"][k])
            v.z_nominal_next = None if d["znext"][k] is None else np.array(d["znext"][k])
            key = d["linearised_at"][k]
            v.condensed = None if key is None else self._linearise(v, np.array(key))
