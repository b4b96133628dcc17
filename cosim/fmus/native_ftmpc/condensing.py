"""The condensed tube-MPC QP's matrices as one CasADi Function per input count m.

The Python law assembles them with numpy (:func:`fmu_controller.mpc.qp.condense`, at each
re-linearisation) from the lifted maps X, L of the mode's kernel (a CasADi Function, ``kernel.lift``);
a native law needs the assembly as C too. This module writes the same arithmetic as a CasADi MX graph
(matrix products calling the kernel's own lifted-map Function: on SX the products would be unrolled,
ten times the C), and adds the stage weight of ``TubeMPC._condense`` (R_stage =
Bt' R_tau Bt + R_Theta with Bt the [F_Y, N] rows of B_tau(u) from ``auv_model.model``, columns of the
optimised inputs scaled by their effectiveness). The tests check it against ``condense`` to rounding.

``condense_<m>``: (A 3x3, B 3xm, Bt 2xm, R_tau 2x2, R_Theta mxm, Q 3x3, P 3x3) -> (H, G, L_N, J_c, A_g),
each as ``condense`` writes it into the kernel (column-major: the kernel's buffers hold them so).
``force_map``: u -> B_tau(u), 3x4 (eq. 5).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from auv_model import model
from auv_model.parameters import AUVParameters

__all__ = ["condense_function", "force_map_function"]


def force_map_function(p: AUVParameters) -> ca.Function:
    """u -> B_tau(u) (3 x 4, eq. 5): the rows [F_X, F_Y, N] of each actuator's force at surge speed u."""
    u = ca.SX.sym("u")
    return ca.Function("force_map", [u], [ca.densify(ca.SX(model.B_tau(u, p)))], ["u"], ["B_tau"])


def condense_function(lift: ca.Function, N: int, m: int, steps_per_move: np.ndarray, rho_terminal: float,
                      name: str, symbols: str = "MX") -> ca.Function:
    """The QP matrices of ``fmu_controller.mpc.qp.condense`` for w = [moves (n_moves x m), zb_0, sigma].

    ``lift`` is the kernel's (A, B) -> (X', L') Function (transposed outputs: X is 3N x nU + 3, L 3N x 3);
    ``steps_per_move`` how many steps each move is held (the kernel's ``steps_per_move``). ``symbols``: "MX"
    (compact C: each product a loop of CasADi's sparse product) or "SX" (every product unrolled, the lifted
    maps inlined, their structural zeros skipped: 4-5 times faster, twice the C and several times the
    compile time, docs/native_ftmpc.md)."""
    S = {"MX": ca.MX, "SX": ca.SX}[symbols]
    n_moves = len(steps_per_move)
    nU = n_moves * m
    A, B, Bt = S.sym("A", 3, 3), S.sym("B", 3, m), S.sym("Bt", 2, m)
    R_tau, R_Theta, Q, P = S.sym("R_tau", 2, 2), S.sym("R_Theta", m, m), S.sym("Q", 3, 3), S.sym("P", 3, 3)
    R_stage = ca.mtimes([Bt.T, R_tau, Bt]) + R_Theta
    Xt, Lt = lift(A, B)
    X, L = Xt.T, Lt.T
    # whole-matrix products with the (sparse) block-diagonal W = blockdiag(Q, ..., Q, P) and the stacked
    # identities T_z = [I; ...; I]: a few nodes, each a loop in the C
    W = ca.diagcat(*([Q] * (N - 1) + [P]))
    T_z = ca.DM(np.tile(np.eye(3), (N, 1)))
    WX, WL = ca.mtimes(W, X), ca.mtimes(W, L)
    steps = np.asarray(steps_per_move, dtype=float)
    R_moves = ca.kron(ca.DM(np.diag(steps)), R_stage)                   # Tb' blockdiag(R_stage) Tb
    H = ca.diagcat(ca.mtimes(X.T, WX) + ca.diagcat(R_moves, Q), rho_terminal)
    H = 0.5 * (H + H.T)
    G_z = -ca.mtimes(T_z.T, WX).T - ca.vertcat(S(nU, 3), Q)
    G_t = ca.vertcat(-ca.kron(ca.DM(steps.reshape(-1, 1)), R_stage), S(3, m))
    G = ca.vertcat(ca.horzcat(ca.mtimes(WX.T, L), G_z, G_t), S(1, 6 + m))
    J_cz = -ca.mtimes(T_z.T, WL).T
    J = ca.diagcat(ca.blockcat([[ca.mtimes(L.T, WL), J_cz], [J_cz.T, (N - 1) * Q + P + Q]]), N * R_stage)
    X_N = X[3 * N - 3:, :]
    A_g = ca.vertcat(ca.horzcat(X_N, -ca.DM.ones(3, 1)), ca.horzcat(X_N, ca.DM.ones(3, 1)))
    L_N = L[3 * N - 3:, :]
    outs = [H, G, L_N, J, A_g]
    return ca.Function(name, [A, B, Bt, R_tau, R_Theta, Q, P], [ca.densify(o) for o in outs],
                       ["A", "B", "Bt", "R_tau", "R_Theta", "Q", "P"], ["H", "G", "L_N", "J_c", "A_g"])
