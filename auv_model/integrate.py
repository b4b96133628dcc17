"""Fixed-step RK4 with sub-steps: the plant's integrator (the model itself never steps)."""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

MAX_SUBSTEP = 1e-3
"""Largest RK4 sub-step [s]; any communication step is split into equal sub-steps of at most this."""


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step of x' = f(t, x) from t to t + h."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, x + 0.5 * h * k1)
    k3 = f(t + 0.5 * h, x + 0.5 * h * k2)
    k4 = f(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def integrate(f: Callable[[float, np.ndarray], np.ndarray], t0: float, x0: np.ndarray, h: float,
              max_substep: float = MAX_SUBSTEP) -> np.ndarray:
    """Integrate x' = f(t, x) over [t0, t0 + h] with ceil(h / max_substep) equal RK4 sub-steps."""
    if h < 0 or not math.isfinite(h):
        raise ValueError(f"step size must be finite and >= 0, got {h}")
    if h == 0:
        return np.array(x0, dtype=float)
    n = max(1, math.ceil(h / max_substep - 1e-9))
    dt = h / n
    x = np.array(x0, dtype=float)
    for i in range(n):
        x = rk4_step(f, t0 + i * dt, x, dt)
    return x
