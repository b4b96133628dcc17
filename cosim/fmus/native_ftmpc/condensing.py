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
                      name: str) -> ca.Function:
    """The QP matrices of ``fmu_controller.mpc.qp.condense`` for w = [moves (n_moves x m), zb_0, sigma].

    ``lift`` is the kernel's (A, B) -> (X', L') Function (transposed outputs: X is 3N x nU + 3, L 3N x 3);
    ``steps_per_move`` how many steps each move is held (the kernel's ``steps_per_move``)."""
    n_moves = len(steps_per_move)
    nU = n_moves * m
    n_w = nU + 3 + 1
    A, B, Bt = ca.MX.sym("A", 3, 3), ca.MX.sym("B", 3, m), ca.MX.sym("Bt", 2, m)
    R_tau, R_Theta, Q, P = ca.MX.sym("R_tau", 2, 2), ca.MX.sym("R_Theta", m, m), ca.MX.sym("Q", 3, 3), ca.MX.sym("P", 3, 3)
    R_stage = ca.mtimes([Bt.T, R_tau, Bt]) + R_Theta
    Xt, Lt = lift(A, B)
    X, L = Xt.T, Lt.T
    W = [Q] * (N - 1) + [P]
    X_rows = [X[3 * i:3 * i + 3, :] for i in range(N)]
    L_rows = [L[3 * i:3 * i + 3, :] for i in range(N)]
    WX = [ca.mtimes(W[i], X_rows[i]) for i in range(N)]
    WL = [ca.mtimes(W[i], L_rows[i]) for i in range(N)]
    H = ca.MX.zeros(n_w, n_w)
    H[:n_w - 1, :n_w - 1] = sum(ca.mtimes(X_rows[i].T, WX[i]) for i in range(N))
    H[nU:nU + 3, nU:nU + 3] += Q
    for j in range(n_moves):                                 # Tb' blockdiag(R_stage) Tb: s_j R_stage per move
        H[j * m:(j + 1) * m, j * m:(j + 1) * m] += float(steps_per_move[j]) * R_stage
    H[n_w - 1, n_w - 1] += rho_terminal
    H = 0.5 * (H + H.T)
    G = ca.MX.zeros(n_w, 6 + m)
    G[:n_w - 1, 0:3] = sum(ca.mtimes(WX[i].T, L_rows[i]) for i in range(N))
    G[:n_w - 1, 3:6] = -sum(WX[i] for i in range(N)).T
    G[nU:nU + 3, 3:6] -= Q
    G[:nU, 6:] = -ca.vertcat(*[float(steps_per_move[j]) * R_stage for j in range(n_moves)])
    J = ca.MX.zeros(6 + m, 6 + m)
    J[0:3, 0:3] = sum(ca.mtimes(L_rows[i].T, WL[i]) for i in range(N))
    J[0:3, 3:6] = -sum(WL[i] for i in range(N)).T
    J[3:6, 0:3] = J[0:3, 3:6].T
    J[3:6, 3:6] = sum(W) + Q
    J[6:, 6:] = N * R_stage
    A_g = ca.MX.zeros(6, n_w)
    A_g[0:3, :n_w - 1] = X_rows[-1]
    A_g[3:6, :n_w - 1] = X_rows[-1]
    A_g[0:3, n_w - 1] = -1.0
    A_g[3:6, n_w - 1] = 1.0
    outs = [H, G, L_rows[-1], J, A_g]
    return ca.Function(name, [A, B, Bt, R_tau, R_Theta, Q, P], [ca.densify(o) for o in outs],
                       ["A", "B", "Bt", "R_tau", "R_Theta", "Q", "P"], ["H", "G", "L_N", "J_c", "A_g"])
