"""The sinusoidal disturbances of the paper's simulation study (section 4): eqs. (38) and (40).

``EQ38`` is case 1's (and case 3's in the paper's wording of Fig. 10), ``EQ40`` case 2's; every
test, benchmark and report takes them from here. The case files state the same numbers as the
plant's ``dist_*`` parameters (``SinusoidalDisturbance.parameters`` gives that form).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["SinusoidalDisturbance", "EQ38", "EQ40"]


@dataclass(frozen=True)
class SinusoidalDisturbance:
    """d_i(t) = amp_i * sin(omega_i * t + phase_i) per channel [X, Y, N], as in eqs. (38), (40).

    A cosine is a sine with phase pi/2: eq. (38)'s d_Y = 0.3 cos(0.2 pi t) is amp 0.3,
    omega 0.2 pi, phase pi/2.
    """

    amp: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega: tuple[float, float, float] = (0.0, 0.0, 0.0)
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __call__(self, t):
        """d_sin(t), shape (3,); for a CasADi symbol t, the 3x1 expression of the same sums."""
        if _symbolic(t, *self.amp, *self.omega, *self.phase):
            import casadi as ca
            return ca.vertcat(*self.amp) * ca.sin(self.angle(t))
        return np.asarray(self.amp) * np.sin(self.angle(t))

    def angle(self, t):
        """omega_i t + phase_i, the argument of each channel's sine, shape (3,) (3x1 for CasADi symbols)."""
        if _symbolic(t, *self.amp, *self.omega, *self.phase):
            import casadi as ca
            return ca.vertcat(*(w * t + ph for w, ph in zip(self.omega, self.phase)))
        return np.asarray(self.omega) * t + np.asarray(self.phase)

    def bound(self) -> np.ndarray:
        """Per-channel bound |d_i| <= amp_i."""
        return np.abs(np.asarray(self.amp, dtype=float))

    def parameters(self) -> dict[str, float]:
        """The plant FMU's ``dist_{X,Y,N}_{amp,omega,phase}`` parameters of this disturbance."""
        return {f"dist_{ch}_{what}": float(v) for what, values in (("amp", self.amp), ("omega", self.omega),
                                                                  ("phase", self.phase))
                for ch, v in zip("XYN", values)}


def _symbolic(*values) -> bool:
    return any(type(v).__module__.startswith("casadi") for v in values)


EQ38 = SinusoidalDisturbance((0.5, 0.3, 0.5), (0.25 * math.pi, 0.2 * math.pi, 0.5 * math.pi), (0.0, math.pi / 2, 0.0))
"""eq. (38): d_X = 0.5 sin(0.25 pi t) N, d_Y = 0.3 cos(0.2 pi t) N, d_N = 0.5 sin(0.5 pi t) N m."""
EQ40 = SinusoidalDisturbance((0.3, 0.3, 0.2), (0.3 * math.pi,) * 3, (0.0, math.pi / 2, 0.0))
"""eq. (40): d_X = 0.3 sin(0.3 pi t) N, d_Y = 0.3 cos(0.3 pi t) N, d_N = 0.2 sin(0.3 pi t) N m."""
