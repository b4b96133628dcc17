"""Sequential tests on normalised residuals, with their thresholds set from a stated false-alarm rate.

Two tests, each for a residual z_k already divided by its predicted standard deviation (so z_k ~ N(0, 1)
while the component is healthy):

**CUSUM** (Page 1954), two-sided, for a shift of the mean by at least ``shift`` (in units of the std)::

    g+_k = max(0, g+_{k-1} + z_k - k_a),    g-_k = max(0, g-_{k-1} - z_k - k_a),    k_a = shift / 2,
    alarm when g+_k > h or g-_k > h.

Threshold from the false-alarm rate (Siegmund 1985, the corrected diffusion approximation of the
average run length; Basseville & Nikiforov 1993, eq. 5.2.44): for increments z - k_a with z ~ N(mu, 1),
``Delta = mu - k_a`` and ``b = h + 1.166``::

    ARL(Delta) = (exp(-2 Delta b) + 2 Delta b - 1) / (2 Delta^2)        (samples; b^2 for Delta = 0)

In control mu = 0, so one side alarms on average every ARL0 = ARL(-k_a) samples. A false-alarm rate of
``rate`` per hour over both sides at sample time T [s] is one side's ``rate / 2``, i.e.

    ARL(-k_a) = 2 * 3600 / (rate * T),                 (:func:`cusum_threshold` solves it for h)

and the mean detection delay of a shift of mu std is ARL(mu - k_a) samples (:func:`siegmund_arl`).

**Windowed GLR** for a parameter estimated over an exponential window (the recursive least squares of
``estimation.effectiveness``): theta_hat with standard deviation s_theta, H0 theta = theta_0. The GLR statistic
of H0 against an unknown theta over the window is ((theta_hat - theta_0) / s_theta)^2; for a one-sided loss
the test is z = (theta_hat - theta_0) / s_theta < -c. A window of memory T_w = T / (1 - lambda) seconds gives
about 3600 / T_w independent looks an hour, so a rate of ``rate`` per hour is met by

    Phi(-c) = rate * T_w / 3600,      c = -Phi^-1(rate * T_w / 3600)      (:func:`glr_threshold`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

__all__ = ["SIEGMUND_CORRECTION", "siegmund_arl", "cusum_threshold", "cusum_false_alarm_rate", "glr_threshold",
           "glr_false_alarm_rate", "Cusum"]

SIEGMUND_CORRECTION = 1.166
"""b = h + 1.166: Siegmund's correction for the overshoot of a Gaussian random walk over the threshold."""


def siegmund_arl(delta: float, h: float) -> float:
    """Average run length [samples] of a one-sided CUSUM with threshold ``h`` whose increments have mean
    ``delta`` and unit variance (Siegmund's approximation; module doc)."""
    if h < 0:
        raise ValueError(f"threshold h must be >= 0, got {h}")
    b = h + SIEGMUND_CORRECTION
    if abs(delta) < 1e-9:
        return b * b
    x = 2.0 * delta * b
    if -x > 700:                 # exp overflow: the in-control run length is astronomically long
        return math.inf
    return (math.exp(-x) + x - 1.0) / (2.0 * delta * delta)


def cusum_false_alarm_rate(h: float, shift: float, sample_time: float) -> float:
    """False alarms per hour of the two-sided CUSUM (both sides, in control) with threshold ``h``."""
    arl0 = siegmund_arl(-shift / 2.0, h)
    return 0.0 if math.isinf(arl0) else 2.0 * 3600.0 / (arl0 * sample_time)


def cusum_threshold(rate: float, shift: float, sample_time: float) -> float:
    """The h at which the two-sided CUSUM for a ``shift`` [std] false-alarms ``rate`` times an hour
    (module doc), by bisection on the monotone ARL."""
    if not (rate > 0 and shift > 0 and sample_time > 0):
        raise ValueError(f"need rate > 0 [1/h], shift > 0 [std] and sample_time > 0 [s], got {rate}, {shift}, "
                         f"{sample_time}")
    lo, hi = 0.0, 1.0
    while cusum_false_alarm_rate(hi, shift, sample_time) > rate:
        hi *= 2.0
        if hi > 1e6:
            raise ValueError(f"no CUSUM threshold reaches {rate} false alarms per hour")
    if cusum_false_alarm_rate(lo, shift, sample_time) <= rate:
        return 0.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if cusum_false_alarm_rate(mid, shift, sample_time) > rate:
            lo = mid
        else:
            hi = mid
    return hi


def glr_threshold(rate: float, memory: float) -> float:
    """c of the one-sided windowed GLR test z < -c for ``rate`` false alarms per hour with a window of
    ``memory`` seconds (module doc)."""
    p = rate * memory / 3600.0
    if not (0.0 < p < 0.5):
        raise ValueError(f"rate {rate} per hour with a {memory} s window gives a per-window probability {p}, "
                         f"outside (0, 0.5)")
    return -NormalDist().inv_cdf(p)


def glr_false_alarm_rate(c: float, memory: float) -> float:
    """False alarms per hour of the windowed GLR test z < -c (the inverse of :func:`glr_threshold`)."""
    return NormalDist().cdf(-c) * 3600.0 / memory


@dataclass
class Cusum:
    """The two-sided CUSUM of the module doc on a normalised residual; the alarm latches."""

    h: float
    shift: float
    g_pos: float = 0.0
    g_neg: float = 0.0
    alarm: bool = False
    run: int = 0
    """consecutive samples since the larger statistic was last zero"""

    def __post_init__(self):
        if not (self.h >= 0 and self.shift > 0 and math.isfinite(self.h)):
            raise ValueError(f"need a finite h >= 0 and shift > 0, got {self.h}, {self.shift}")

    def update(self, z: float, band: float = 0.0) -> bool:
        """Feed one normalised residual; ``band`` [std] >= 0 is an allowed offset either way (a bounded bias:
        the increments are z - band - k_a and -z - band - k_a). The statistics go on after the first alarm
        (for the ROC), the alarm latches. Returns the alarm."""
        if not (math.isfinite(z) and band >= 0):
            raise ValueError(f"normalised residual must be finite and band >= 0, got {z}, {band}")
        k = 0.5 * self.shift
        self.g_pos = max(0.0, self.g_pos + z - band - k)
        self.g_neg = max(0.0, self.g_neg - z - band - k)
        self.run = self.run + 1 if max(self.g_pos, self.g_neg) > 0 else 0
        self.alarm = self.alarm or self.g_pos > self.h or self.g_neg > self.h
        return self.alarm

    @property
    def statistic(self) -> float:
        return max(self.g_pos, self.g_neg)

    def to_dict(self) -> dict:
        return {"g_pos": self.g_pos, "g_neg": self.g_neg, "alarm": self.alarm, "run": self.run}

    def load(self, d: dict) -> None:
        self.g_pos, self.g_neg = float(d["g_pos"]), float(d["g_neg"])
        self.alarm, self.run = bool(d["alarm"]), int(d["run"])
