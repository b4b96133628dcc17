"""The tube of a mode (eqs. 18-25) as generated Functions, for a native law that builds its modes at run time.

The Python law computes a mode's tube once, when the mode is first selected
(``TubeMPC._make_mode``), with scipy and numpy: :func:`fmu_controller.mpc.tube.make_tube` (the DARE by
``scipy.linalg.solve_discrete_are``, the outer box of S_K(inf) by :func:`~fmu_controller.mpc.tube.mrpi_box`,
the tightened bounds and the terminal set) on the disturbance box of
:meth:`~fmu_controller.mpc.lateral.LateralModel.disturbance_map` (``scipy.linalg.expm``). There is no CasADi
Function to take from the law here, so this module writes the same steps on CasADi symbols; the tests
check them against the Python functions. What differs in method:

* the DARE by the structure-preserving doubling algorithm (Chu et al. 2005; ``DARE_DOUBLINGS`` steps: the
  horizon doubles each step, 2^30 samples), then K as ``lqr_dare`` takes it;
* expm of the 6x6 augmented matrix by its Taylor series (``EXPM_TERMS`` terms; the 1-norm of M T is about
  0.25 at T = 0.01, so the first term left out is about 1e-30 of the sum; a longer sample time is scaled
  and squared, the squarings fixed at build time);
* the S_K box's iteration as a fold of ``mrpi_box``'s step over its ``s_max`` terms, frozen once its
  stopping test holds (the same test, so the same number of terms);
* the largest eigenvalue of the 3x3 symmetric P (the terminal box's radius) in closed form (the
  trigonometric solution of the characteristic cubic).

``tube_<m>``: (A 3x3, B 3xm (columns already scaled by the effectiveness), Q 3x3, R mxm, w_bar 3, lb m, ub m)
-> (K, P, s_bar, lb_t, ub_t, eps, terminal_box, ok); ``ok`` = 1 when ``make_tube`` would have returned a
tube (the box iteration converged, the tightened bounds leave authority), else 0 (the law's status 2).
``disturbance_box``: (u, d_bound 3) -> w_bar = max(|E_d(u)| d_bound, 1e-9) (``TubeMPC._make_mode``).
"""
from __future__ import annotations

import inspect
import math

import casadi as ca
import numpy as np

from auv_model import model
from fmu_controller.mpc.lateral import LateralModel
from fmu_controller.mpc.tube import mrpi_box

__all__ = ["DARE_DOUBLINGS", "EXPM_TERMS", "tube_function", "disturbance_box_function"]

DARE_DOUBLINGS = 30
EXPM_TERMS = 20
_MRPI = {k: v.default for k, v in inspect.signature(mrpi_box).parameters.items() if k in ("s_max", "tol")}
W_BAR_FLOOR = 1e-9
"""``TubeMPC._make_mode`` keeps W full-dimensional with this floor."""


def _doubling() -> ca.Function:
    """One step of the doubling algorithm on (A_k, G_k, H_k), stacked as a 27-vector."""
    x = ca.SX.sym("x", 27)
    Ak, G, H = (ca.reshape(x[9 * i:9 * i + 9], 3, 3) for i in range(3))
    I3 = ca.SX.eye(3)
    W = ca.solve(I3 + ca.mtimes(G, H), I3)
    nxt = [ca.mtimes([Ak, W, Ak]), G + ca.mtimes([Ak, W, G, Ak.T]), H + ca.mtimes([Ak.T, H, W, Ak])]
    return ca.Function("dare_doubling", [x], [ca.vertcat(*(ca.vec(n) for n in nxt))])


def _dare(m: int) -> ca.Function:
    """(A, B, Q, R) -> P of the DARE by ``DARE_DOUBLINGS`` doublings (a loop in the generated C)."""
    A, B, Q, R = ca.SX.sym("A", 3, 3), ca.SX.sym("B", 3, m), ca.SX.sym("Q", 3, 3), ca.SX.sym("R", m, m)
    G = ca.mtimes([B, ca.solve(R, ca.SX.eye(m)), B.T])
    start = ca.Function("dare_start", [A, B, Q, R], [ca.vertcat(ca.vec(A), ca.vec(G), ca.vec(Q))])
    A, B, Q, R = ca.MX.sym("A", 3, 3), ca.MX.sym("B", 3, m), ca.MX.sym("Q", 3, 3), ca.MX.sym("R", m, m)
    end = _doubling().fold(DARE_DOUBLINGS)(start(A, B, Q, R))
    H = ca.reshape(end[18:27], 3, 3)
    return ca.Function("dare", [A, B, Q, R], [0.5 * (H + H.T)])


def _mrpi(A_K, w_bar):
    """(F_s / (1 - alpha), converged) of ``mrpi_box``: the terms sum_i |A_K^i| w_bar until alpha <= tol."""
    state, A_Ks, w = ca.MX.sym("state", 3 + 9 + 2), ca.MX.sym("A_K", 3, 3), ca.MX.sym("w", 3)
    F, Ai, alpha, done = state[0:3], ca.reshape(state[3:12], 3, 3), state[12], state[13]
    F_next = F + ca.mtimes(ca.fabs(Ai), w)
    Ai_next = ca.mtimes(A_Ks, Ai)
    alpha_next = ca.mmax(ca.mtimes(ca.fabs(Ai_next), w) / w)
    keep = done
    nxt = ca.vertcat(ca.if_else(keep, F, F_next), ca.if_else(keep, ca.vec(Ai), ca.vec(Ai_next)),
                     ca.if_else(keep, alpha, alpha_next), ca.logic_or(keep, alpha_next <= _MRPI["tol"]))
    step = ca.Function("mrpi_step", [state, A_Ks, w], [nxt])
    run = step.fold(_MRPI["s_max"])
    start = ca.vertcat(ca.DM.zeros(3), ca.vec(ca.DM.eye(3)), ca.DM(0.0), ca.DM(0.0))
    end = run(start, A_K, w_bar)
    return end[0:3] / (1.0 - end[12]), end[13]


def _max_eig_sym3(P):
    """Largest eigenvalue of a symmetric 3x3 matrix (trigonometric solution of its characteristic cubic)."""
    p1 = P[0, 1] ** 2 + P[0, 2] ** 2 + P[1, 2] ** 2
    q = (P[0, 0] + P[1, 1] + P[2, 2]) / 3.0
    p2 = (P[0, 0] - q) ** 2 + (P[1, 1] - q) ** 2 + (P[2, 2] - q) ** 2 + 2.0 * p1
    p = ca.sqrt(p2 / 6.0)
    Bm = (P - q * ca.SX.eye(3)) / ca.if_else(p > 0, p, 1.0)
    r = ca.fmin(ca.fmax(ca.det(Bm) / 2.0, -1.0), 1.0)
    phi = ca.acos(r) / 3.0
    return ca.if_else(p > 0, q + 2.0 * p * ca.cos(phi), P[0, 0])


def tube_function(m: int, name: str) -> ca.Function:
    """``make_tube`` for m optimised inputs (see the module doc)."""
    A, B, R, P = ca.SX.sym("A", 3, 3), ca.SX.sym("B", 3, m), ca.SX.sym("R", m, m), ca.SX.sym("P", 3, 3)
    K = -ca.solve(ca.mtimes([B.T, P, B]) + R, ca.mtimes([B.T, P, A]))
    gain = ca.sqrt(2.0 * ca.sum2(ca.mtimes(K, ca.inv(P)) * K))    # max |k_i z| over z'Pz <= 2, per input
    gains = ca.Function("tube_gains", [A, B, R, P], [K, A + ca.mtimes(B, K), gain, _max_eig_sym3(P)])
    A, B, Q, R = ca.MX.sym("A", 3, 3), ca.MX.sym("B", 3, m), ca.MX.sym("Q", 3, 3), ca.MX.sym("R", m, m)
    w_bar, lb, ub = ca.MX.sym("w_bar", 3), ca.MX.sym("lb", m), ca.MX.sym("ub", m)
    P = _dare(m)(A, B, Q, R)
    K, A_K, gain, lam_max = gains(A, B, R, P)
    s_bar, converged = _mrpi(A_K, w_bar)
    margin = ca.mtimes(ca.fabs(K), s_bar)
    lb_t, ub_t = lb + margin, ub - margin
    authority = ca.mmin(ub_t - lb_t) > 0
    room = ca.fmin(-lb_t, ub_t)
    acting = gain > 0.0
    ratio = ca.if_else(acting, room / ca.if_else(acting, gain, 1.0), ca.inf)
    eps = ca.if_else(ca.logic_or(ca.mmin(room) <= 0, ca.mmax(acting) == 0), 0.0, ca.mmin(ratio))
    radius = ca.sqrt(2.0 * eps ** 2 / lam_max)
    box = ca.repmat(radius / math.sqrt(3.0), 3, 1)
    ok = ca.logic_and(converged, authority)
    return ca.Function(name, [A, B, Q, R, w_bar, lb, ub], [K, P, s_bar, lb_t, ub_t, eps, box, ok],
                       ["A", "B", "Q", "R", "w_bar", "lb", "ub"],
                       ["K", "P", "s_bar", "lb_t", "ub_t", "eps", "terminal_box", "ok"])


def disturbance_box_function(lateral: LateralModel) -> ca.Function:
    """(u, d_bound) -> the box bound of w = E d over one sample (``LateralModel.disturbance_map``), floored."""
    u, d_bound = ca.SX.sym("u"), ca.SX.sym("d_bound", 3)
    _, A, _ = lateral.jac(ca.DM.zeros(3), ca.DM.zeros(4), u)
    E = ca.DM(np.vstack([np.zeros((1, 3)), model.M_inv(lateral.params)[1:, :]]))
    # scaling and squaring, the number of squarings fixed here from the 1-norm at rest and at 5 m/s (none at
    # T = 0.01 s: the norm is about 0.25)
    big = [np.block([[lateral.continuous(np.zeros(3), np.zeros(4), u_)[1], np.array(E)], [np.zeros((3, 6))]])
           for u_ in (0.0, 5.0)]
    norm = max(np.linalg.norm(b * lateral.T, 1) for b in big)
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0 else 0
    Mt = ca.vertcat(ca.horzcat(A, E), ca.SX.zeros(3, 6)) * (lateral.T / 2 ** squarings)
    term, total = ca.SX.eye(6), ca.SX.eye(6)
    for k in range(1, EXPM_TERMS):
        term = ca.mtimes(term, Mt) / k
        total = total + term
    for _ in range(squarings):
        total = ca.mtimes(total, total)
    w_bar = ca.fmax(ca.mtimes(ca.fabs(total[0:3, 3:6]), d_bound), W_BAR_FLOOR)
    return ca.Function("disturbance_box", [u, d_bound], [ca.densify(w_bar)], ["u", "d_bound"], ["w_bar"])
