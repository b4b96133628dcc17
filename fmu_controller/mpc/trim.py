"""Trims of the lateral dynamics: the actuator settings and sway speed that hold a heading (r = 0).

With r = 0 and u held, the sway and yaw rows of eq. (4) (eqs. 3-5, 9) must vanish::

    0 = tau_Y + d_Y + (Y_v + Y_|v|v |v|) v          (sway)
    0 = tau_N + d_N - (m22 - m11) u v               (yaw)
    tau = B_tau(u) diag(e) Theta_sel + tau_c        (eq. 5; tau_c: T3 = Tm, stuck rudder, eq. 9)

For given actuators these rows have a one-parameter family of solutions in the sway speed v
(two equations, v and up to three inputs). Every trim in the project is computed here, by one
function with one contract, :func:`steady_state_target`: the member of the family of least
weighted effort ``1/2 (w_v v^2 + sum_i w_i Theta_i^2)`` with the inputs inside given bounds (the
tube's tightened bounds for the offset-free MPC's target), checked against the hardware limits
when none lies inside those bounds, or the closest one (least |residual|) when none exists at
all. The rows are evaluated by a CasADi function built from ``auv_model.model`` (no copied
equations); the problem is solved as one small bounded problem (below).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from auv_model import model
from auv_model.compiled import BufferedFunction
from auv_model.parameters import AUVParameters, TABLE1
from fmu_common.faults import FaultState

__all__ = ["DEAD_EFFECTIVENESS", "INPUT_NAMES", "V_MAX", "Target", "SteadyStateTarget", "steady_state_target",
           "usable_inputs", "default_weights", "trim_functions"]

DEAD_EFFECTIVENESS = 0.01
"""A thruster whose known effectiveness is below this is dead: not optimised, not usable in a trim, commanded 0."""
INPUT_NAMES = {0: "T1", 1: "T2", 3: "delta_R"}
"""The optimisable inputs by their index in Theta = [T1, T2, T3, delta_R] (T3 is held at Tm)."""
V_MAX = 3.0
"""Largest steady sway speed considered [m/s] (a trim needing more is not one)."""
ROW_SCALE = np.array([100.0, 67.0])
"""[N, N m]: the rows' scale in the elastic problem (the thrusters' full sway force and yaw moment)."""
PENALTY = 1e6
"""Weight of the scaled rows' squares in the elastic step (where the linearised rows cannot be met)."""
MAX_ITER = 30
TRUST = 0.5
"""Largest change of v per iteration [m/s]."""


@dataclass(frozen=True)
class Target:
    """The steady-state target the QP tracks (offset-free MPC): y = [z_t (e_psi = 0, v_t, r = 0), Theta_t of
    the optimised inputs (commands)]; ``exists`` False: no trim within the hardware limits (``reason``),
    y the closest; ``robust`` False: the trim needs more than the tube's tightened bounds leave."""

    y: np.ndarray = None
    exists: bool = True
    reason: str = ""
    robust: bool = True


@dataclass(frozen=True)
class SteadyStateTarget:
    """The actuator trim that holds the heading (r = 0) against d_hat.

    Theta is the *command* [T1, T2, T3, delta_R] [N, N, N, rad] (a thruster's command is its
    force divided by its effectiveness; a stuck rudder at alpha, a dead thruster at 0).
    """

    Theta: np.ndarray
    v: float
    """steady sway speed [m/s]"""
    exists: bool
    """a trim with r = 0 exists within the hardware limits |T_i| <= T_max, |delta_R| <= delta_max"""
    reason: str
    """empty when it exists within ``bounds``; else why not"""
    residual: np.ndarray
    """[sway force, yaw moment] left unbalanced by the returned member, shape (2,) [N, N m]"""
    usable: tuple[str, ...]
    """the actuators optimised, e.g. ("T1", "T2", "delta_R")"""
    robust: bool = True
    """the trim lies within the bounds asked for (the tube's tightened bounds); equals ``exists`` without them"""
    inputs: tuple[int, ...] = field(default=())
    """the optimised inputs' indices into Theta"""

    @property
    def sway_drifts(self) -> bool:
        return abs(self.v) > 1e-6


def usable_inputs(fault: FaultState, candidates=(0, 1, 3)) -> list[int]:
    """The inputs a trim may use: T1, T2 unless dead (e < ``DEAD_EFFECTIVENESS``), delta_R unless stuck."""
    e = fault.effectiveness
    return [i for i in candidates if (i == 3 and not fault.rudder_stuck) or (i in (0, 1) and e[i] >= DEAD_EFFECTIVENESS)]


def default_weights(inputs, p: AUVParameters = TABLE1, q_v: float = 4.0, rho: float = 0.01) -> np.ndarray:
    """[w_v, w_i...]: the MPC's default sway weight q_v and split weights rho / range_i^2 (MPCSettings)."""
    ranges = np.maximum(np.abs(np.array(p.Theta_min)), np.abs(np.array(p.Theta_max)))[list(inputs)]
    return np.concatenate([[q_v], rho / ranges ** 2])


class _Solver:
    """The rows of eq. (4) and their Jacobians as a buffered CasADi function of one parameter set, and a
    DAQP QP per number of optimised inputs (built once, reused)."""

    def __init__(self, p: AUVParameters):
        v, Th, e, u, d = ca.SX.sym("v"), ca.SX.sym("Theta", 4), ca.SX.sym("e", 4), ca.SX.sym("u"), ca.SX.sym("d", 3)
        nu = ca.vertcat(u, v, 0.0)
        tau = model.tau_from_Theta(u, Th * e, p)
        rows = ca.mtimes(ca.DM(model.M(p)), model.nu_dot(nu, tau, d, p))[1:]     # [F_Y, N] left over
        self.rows = BufferedFunction(ca.Function("trim_rows", [v, Th, e, u, d], [
            ca.densify(rows), ca.densify(ca.jacobian(rows, v)), ca.densify(ca.jacobian(rows, Th))]))
        self.qps: dict[tuple[int, int], BufferedFunction] = {}
        self._setups: dict = {}
        for n in (2, 3, 4):                  # v and one to three inputs, the trim and its elastic form: built
            for rows_ in (2, 0):             # once here (a conic takes milliseconds to make), not mid-run
                self.qp(n, rows_)

    def qp(self, n: int, rows: int) -> BufferedFunction:
        """DAQP on n variables with ``rows`` equality rows (2: the trim, 0: its elastic form), cached."""
        if (n, rows) not in self.qps:
            self.qps[n, rows] = BufferedFunction(ca.conic(f"trim_{n}_{rows}", "daqp", {
                "h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(rows, n)}, {"error_on_fail": False}))
        return self.qps[n, rows]

    def eval(self, v: float, Theta: np.ndarray, e4: np.ndarray, u: float, d: np.ndarray):
        f = self.rows
        f.args[0][0] = v
        f.args[1][:], f.args[2][:], f.args[3][0], f.args[4][:] = Theta, e4, u, d
        f()
        return f.res[0].copy(), f.res[1].copy(), f.res[2].reshape(2, 4, order="F").copy()

    def _setup(self, inputs, w, lo, hi) -> tuple:
        """What an iteration needs of (inputs, weights, bounds), kept for the last few (a controller asks
        for the same ones at every recomputation of its target): the input indices, the scale [1, range_i],
        W, the scaled bounds, J's scaling (rows by 1/ROW_SCALE, x by scale) and where dT's rows are."""
        key = (tuple(inputs), w.tobytes(), lo.tobytes(), hi.tobytes())
        got = self._setups.get(key)
        if got is None:
            idx = np.asarray(inputs)
            scale = np.empty(1 + len(inputs))
            scale[0] = 1.0
            scale[1:] = np.maximum(np.abs(lo), np.abs(hi))
            rs = (1.0 / ROW_SCALE)[:, None] * scale
            dT_rows = (2 * idx, 2 * idx + 1)      # dT is (2, 4) column-major: row i of input k at 2 k + i
            got = (idx, scale, np.diag(w * scale * scale), lo / scale[1:], hi / scale[1:], rs, dT_rows)
            if len(self._setups) > 64:
                self._setups.clear()
            self._setups[key] = got
        return got

    def solve(self, Theta: np.ndarray, inputs: list[int], e4, u, d, w, lo, hi, v0: float = 0.0,
              step_tol: float = 1e-9):
        """Least-effort member of the family within [lo, hi], or the closest one.

        Over x = [v, Theta_sel] (scaled by [1, range_i])::

            min 1/2 x' W x  s.t.  rows(x) = 0,  |v| <= V_MAX,  lo <= Theta_sel <= hi

        The rows are affine in Theta and nonlinear in v only (the |v| v damping, C^1), so each
        iteration linearises them in v (rows(x) ~ r + J (x' - x)) and solves the QP (DAQP) with a
        trust region on v; its fixed point is a KKT point of the problem (the constraint gradients
        are exact there). Where the linearised rows cannot be met within the bounds the iteration
        takes the elastic step instead, ``min 1/2 x' W x + PENALTY/2 |(J x - b) / ROW_SCALE|^2`` within
        the bounds (no equality), so a problem without a trim ends at the closest member (least
        scaled residual). The iteration stops at a step (scaled) below ``step_tol``. Returns
        ``(x, residual [N, N m], converged)``."""
        n = 1 + len(inputs)
        idx, scale, W, lo_s, hi_s, rs, dT_rows = self._setup(inputs, w, lo, hi)
        Theta = Theta.copy()
        hard, elastic = self.qp(n, 2), self.qp(n, 0)
        ha, hr = hard.args, hard.res[0]
        ha[0][:] = W.ravel(order="F")
        lb_s, ub_s = ha[5], ha[6]                 # scaled bounds, written in place
        lb_s[1:], ub_s[1:] = lo_s, hi_s
        f = self.rows
        f.args[2][:], f.args[3][0], f.args[4][:] = e4, u, d
        J = np.empty((2, n))
        b = ha[3]
        xs = np.empty(n)                          # x / scale
        xs[0] = v0
        xs[1:] = np.clip(Theta[idx], lo, hi) / scale[1:]
        sol_scale = scale[1:]
        converged = False
        for _ in range(MAX_ITER):
            v = xs[0]
            Theta[idx] = xs[1:] * sol_scale
            f.args[0][0] = v
            f.args[1][:] = Theta
            f()
            r, dT = f.res[0], f.res[2]
            J[:, 0] = f.res[1]
            J[0, 1:] = dT[dT_rows[0]]
            J[1, 1:] = dT[dT_rows[1]]
            J *= rs
            np.subtract(J @ xs, r / ROW_SCALE, out=b)
            ha[2][:] = J.ravel(order="F")
            ha[4][:] = b
            lb_s[0], ub_s[0] = max(-V_MAX, v - TRUST), min(V_MAX, v + TRUST)
            ha[7][:] = xs
            hard()
            sol = hr
            # infeasible (DAQP's answer then violates the rows or the bounds): the elastic step
            # (plain floats: these vectors have at most 4 entries; a NaN fails every comparison)
            sl, lo_l, hi_l = sol.tolist(), lb_s.tolist(), ub_s.tolist()
            if not (all(abs(e) <= 1e-9 for e in (J @ sol - b).tolist())
                    and all(c - 1e-9 <= a <= e + 1e-9 for a, c, e in zip(sl, lo_l, hi_l))):
                ea = elastic.args
                ea[0][:] = (W + PENALTY * J.T @ J).ravel(order="F")
                ea[1][:] = -PENALTY * J.T @ b
                ea[5][:], ea[6][:] = lb_s, ub_s
                ea[7][:] = xs
                elastic()
                sol = elastic.res[0]
                sl = sol.tolist()
            if not all(math.isfinite(a) for a in sl):
                break
            step = max(abs(a - c) for a, c in zip(sl, xs.tolist()))
            xs[:] = sol
            if step < step_tol:
                converged = True
                break
        x = xs * scale
        Theta[inputs] = x[1:]
        r = self.eval(x[0], Theta, e4, u, d)[0]
        return x, r, converged


_SOLVERS: dict = {}


_LAST: list = [None, None]       # (parameters, solver) of the last call: a controller asks with the same object


def _solver(p: AUVParameters) -> _Solver:
    if p is _LAST[0]:
        return _LAST[1]
    key = tuple(sorted(vars(p).items()))
    if key not in _SOLVERS:
        if len(_SOLVERS) > 16:
            _SOLVERS.clear()
        _SOLVERS[key] = _Solver(p)
    _LAST[:] = [p, _SOLVERS[key]]
    return _SOLVERS[key]


def trim_functions(p: AUVParameters = TABLE1) -> dict[str, ca.Function]:
    """The CasADi Functions a trim evaluates with parameters ``p`` (the very objects ``steady_state_target``
    calls): ``"rows"`` and the DAQP QPs ``(n, rows)`` of ``_Solver.qp``, for code generation."""
    solver = _solver(p)
    return {"rows": solver.rows.f, **{key: qp.f for key, qp in solver.qps.items()}}


def steady_state_target(d_hat, u: float, Tm: float, fault: FaultState = FaultState(), p: AUVParameters = TABLE1,
                        inputs=None, weights=None, bounds=None, tol: float = 1e-3,
                        v0: float = 0.0, step_tol: float = 1e-9) -> SteadyStateTarget:
    """The least-effort trim of the lateral dynamics (sway and yaw rows of eq. 4 at r = 0, u held) with
    d = d_hat, over the whole family in v, within ``bounds``; the hardware limits decide whether a trim
    exists at all.

    1. Solve the bounded problem of ``_Solver.solve`` within ``bounds`` (e.g. the tube's tightened
       bounds); a member with |residual| <= ``tol`` there is the trim (``robust``, ``exists``).
    2. Else solve it within the hardware limits: a member there is a trim that uses the tube's margin
       (``exists``, not ``robust``: reduced robustness); none: ``exists`` False, the closest member
       (least L1 residual, rows scaled by ``ROW_SCALE``) with the reason.

    Parameters
    ----------
    d_hat : array_like, shape (3,)
        Persistent disturbance [N, N, N m] (+d in eq. 3: the rows are tau + d - C nu - D nu).
    u : float
        Surge speed held over the trim [m/s].
    Tm : float
        Main-thruster force T3 [N].
    fault : FaultState
        Known actuator state: rudder stuck at alpha, effectiveness e1, e2.
    inputs : sequence of int, optional
        The optimised inputs (indices into Theta); default ``usable_inputs(fault)``. Inputs that are
        dead (e < 0.01) or the stuck rudder are dropped.
    weights : array_like, shape (1 + len(inputs),), optional
        [w_v, w_i...] of the effort ``1/2 (w_v v^2 + sum w_i Theta_i^2)``; default ``default_weights``.
    bounds : (lo, hi) arrays of len(inputs), optional
        Command bounds of the first stage (default: the hardware limits).
    tol : float
        Row residual [N, N m] above which a member is not a trim.
    v0 : float
        Sway speed the iteration starts from [m/s] (e.g. the last trim's).
    step_tol : float
        The first stage's iteration stops at a step below this (x scaled by [1, range_i]); the iteration
        converges linearly (a step about 2e-3 of the last one in the MPC's cells), so its error is a small
        fraction of it.
    """
    d_hat = np.asarray(d_hat, dtype=float)
    if d_hat.shape != (3,) or not all(math.isfinite(x) for x in (*d_hat.tolist(), u, Tm)):
        raise ValueError(f"d_hat must be 3 finite values and u, Tm finite, got {d_hat}, {u}, {Tm}")
    e4 = model.effectiveness_vector(*fault.effectiveness)
    usable = usable_inputs(fault)
    chosen = list(usable if inputs is None else [i for i in inputs if i in usable])
    keep = [k for k, i in enumerate(inputs) if i in usable] if inputs is not None else list(range(len(chosen)))
    names = tuple(INPUT_NAMES[i] for i in chosen)
    Theta = np.array([0.0, 0.0, Tm, fault.rudder_stuck_angle if fault.rudder_stuck else 0.0])
    hw_lo, hw_hi = np.array(p.Theta_min)[chosen], np.array(p.Theta_max)[chosen]
    if not chosen:
        r = _solver(p).eval(0.0, Theta, e4, u, d_hat)[0]
        return SteadyStateTarget(Theta, 0.0, False, "no usable actuator: both thrusters dead and the rudder stuck",
                                 r, names, False, ())
    if weights is None:
        w = default_weights(chosen, p)
    else:
        w = np.asarray(weights, dtype=float)
        w = np.concatenate([w[:1], w[1:][keep]])
    if bounds is None:
        lo, hi = hw_lo, hw_hi
    else:
        lo = np.maximum(np.asarray(bounds[0], dtype=float)[keep], hw_lo)
        hi = np.minimum(np.asarray(bounds[1], dtype=float)[keep], hw_hi)
    solver = _solver(p)
    x, r, _ = solver.solve(Theta, chosen, e4, u, d_hat, w, lo, hi, v0, step_tol)
    robust = all(abs(ri) <= tol for ri in r.tolist())
    exists = robust
    if not robust and bounds is not None:
        x, r, _ = solver.solve(Theta, chosen, e4, u, d_hat, w, hw_lo, hw_hi, x[0])
        exists = all(abs(ri) <= tol for ri in r.tolist())
    Theta[chosen] = x[1:]
    reason = ""
    if not exists:
        at = [nm for nm, xi, a, b in zip(names, x[1:], hw_lo, hw_hi) if min(xi - a, b - xi) <= 1e-6 * (b - a)]
        reason = (f"no trim within the limits: {', '.join(at) if at else 'the actuators'} at the limit, "
                  f"{r[1]:+.3g} N m of yaw moment and {r[0]:+.3g} N of sway force left unbalanced "
                  f"(usable: {', '.join(names)})")
    elif not robust:
        reason = "the trim needs more than the tube's tightened bounds leave (reduced robustness)"
    return SteadyStateTarget(Theta, float(x[0]), exists, reason, r, names, robust, tuple(chosen))
