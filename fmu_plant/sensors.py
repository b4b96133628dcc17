"""The plant's sensors: what a controller measures of the true state (not in the paper).

Five channels, each with its own settings and its own random generator
(:func:`generators`: one ``numpy.random.Generator`` per channel from one ``SeedSequence``)::

    heading   psi      [rad]    compass / AHRS (continuous like plant.psi: the unwrapping is assumed)
    yaw_rate  r        [rad/s]  gyro
    dvl       u, v     [m/s]    Doppler velocity log, over ground (bottom lock)
    position  x, y     [m]      position fix (USBL), at its own rate
    rudder    delta_R  [rad]    rudder angle sensor (of the angle actually applied)

A channel samples at the end of every communication step, or every ``period`` seconds (then its
output holds between samples). A sample taken at step n is made from the true value at step
n - ``latency`` (whole communication steps; the value at t = 0 before that):

    y = quantise(true + bias + b_rw + noise),   noise ~ N(0, noise^2) per component and sample,
    b_rw += drift * sqrt(dt / 1 s) * N(0, 1)    (a random walk: its std after T seconds is drift * sqrt(T)),
    quantise(y) = quantum * round(y / quantum)  (no quantisation for quantum = 0),

and with probability ``dropout`` the sample is lost: the output holds the last valid value and the
channel's ``valid`` flag is false until a sample arrives again. The components of a channel share
bias, drift intensity, quantum, dropouts and latency; each has its own noise and random walk.

A channel whose settings are all zero (the default) passes the true value through unchanged and
draws no random numbers, so a run without sensor settings is bit-identical to one without sensors.
Every sample of a non-ideal channel uses the same count of numbers (noise and walk per component,
one uniform for the dropout) whatever its settings, drawn in blocks of :data:`BLOCK` samples, so runs
with the same seed are reproducible.
"""
from __future__ import annotations

import math
from collections import deque
from typing import Any, Sequence

import numpy as np

from fmu_common.sensor_settings import CHANNELS, ChannelSpec, SensorSettings, setting_names

__all__ = ["CHANNELS", "ChannelSpec", "SensorSettings", "SensorChannel", "Sensors", "generators", "PERIOD_TOLERANCE",
           "setting_names"]


PERIOD_TOLERANCE = 1e-9
"""A sample is due when the step's end is within this of its sample time [s]."""
BLOCK = 256
"""A channel draws its random numbers for this many samples at once (a numpy call per sample costs more
than the sample's arithmetic); the stream depends on the seed alone, so runs still reproduce."""


def generators(seed: int, n: int) -> list[np.random.Generator]:
    """``n`` independent generators from one seed (``SeedSequence(seed).spawn(n)``), in a fixed order."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(n)]


class SensorChannel:
    """One channel's state: the bias walk, the latency buffer, the last valid value, the sample clock."""

    def __init__(self, spec: ChannelSpec, settings: dict[str, Any], rng: np.random.Generator):
        self.spec, self.rng = spec, rng
        self.noise, self.bias, self.drift = settings["noise"], settings["bias"], settings["drift"]
        self.quantum, self.dropout = settings["quantum"], settings["dropout"]
        self.latency, self.period = int(settings["latency"]), settings["period"]
        self.ideal = not any(settings[k] for k in ("noise", "bias", "drift", "quantum", "dropout", "latency", "period"))
        n = len(spec.signals)
        self.walk = [0.0] * n
        self.history: deque = deque(maxlen=self.latency + 1)
        self.value = [0.0] * n
        self.valid = True
        self.next_time = 0.0
        self.last_time = 0.0
        self.started = False
        self._normals: list = []
        self._uniforms: list = []
        self._k = 0

    def _measure(self, true: Sequence[float], dt: float) -> None:
        # plain floats: a channel has one or two components, for which numpy's per-call cost dominates
        n = len(true)
        if self._k >= len(self._normals):                     # draw the next BLOCK samples' numbers at once
            self._normals = self.rng.standard_normal((BLOCK, 2 * n)).tolist()
            self._uniforms = self.rng.random(BLOCK).tolist()
            self._k = 0
        draws, lost = self._normals[self._k], self._uniforms[self._k] < self.dropout   # noise, then walk
        self._k += 1
        step = self.drift * math.sqrt(max(dt, 0.0))
        self.walk = [w + step * draws[n + i] for i, w in enumerate(self.walk)]
        y = [x + self.bias + w + self.noise * draws[i] for i, (x, w) in enumerate(zip(true, self.walk))]
        if self.quantum > 0:
            q = self.quantum
            y = [q * round(v / q) for v in y]                  # round half to even, as numpy's round
        if lost and self.started:
            self.valid = False
        else:
            self.value, self.valid = y, True

    def sample(self, t: float, true: Sequence[float]) -> None:
        """The true value at communication time t (every step, in order, t = 0 first)."""
        if self.ideal:
            self.value, self.valid = list(true), True
            return
        self.history.append(tuple(true))
        if self.started and t + PERIOD_TOLERANCE < self.next_time:
            return
        self._measure(self.history[0], t - self.last_time)
        self.started, self.last_time = True, t
        if self.period > 0:
            while self.next_time <= t + PERIOD_TOLERANCE:
                self.next_time += self.period

    def state(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state, "walk": list(self.walk),
                "history": [list(h) for h in self.history], "value": list(self.value),
                "valid": self.valid, "next_time": self.next_time, "last_time": self.last_time,
                "started": self.started, "normals": self._normals[self._k:], "uniforms": self._uniforms[self._k:]}

    def restore(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        self.walk = [float(w) for w in state["walk"]]
        self.history = deque((tuple(float(x) for x in h) for h in state["history"]), maxlen=self.latency + 1)
        self.value = [float(v) for v in state["value"]]
        self.valid, self.started = bool(state["valid"]), bool(state["started"])
        self.next_time, self.last_time = float(state["next_time"]), float(state["last_time"])
        self._normals, self._uniforms = list(state["normals"]), list(state["uniforms"])
        self._k = 0


class Sensors:
    """Every channel of :data:`CHANNELS`, with the generators given in that order."""

    def __init__(self, settings, rngs: Sequence[np.random.Generator]):
        if len(rngs) != len(CHANNELS):
            raise ValueError(f"{len(CHANNELS)} generators needed, got {len(rngs)}")
        self.channels = [SensorChannel(c, settings.channel(c.name), g) for c, g in zip(CHANNELS, rngs)]
        self.ideal = all(ch.ideal for ch in self.channels)
        """every channel ideal: each measured output is its true signal (the FMU then copies them)"""
        self._names = [([f"{s}_meas" for s in ch.spec.signals], f"{ch.spec.name}_valid") for ch in self.channels]

    def sample(self, t: float, true: dict[str, float]) -> None:
        """``true``: every signal of every channel at communication time t."""
        for ch in self.channels:
            ch.sample(t, [true[s] for s in ch.spec.signals])

    def measured(self) -> dict[str, Any]:
        """``<signal>_meas`` of every signal and ``<channel>_valid`` of every channel."""
        out: dict[str, Any] = {}
        for ch, (names, valid) in zip(self.channels, self._names):
            for name, v in zip(names, ch.value):
                out[name] = v
            out[valid] = ch.valid
        return out

    def state(self) -> list[dict[str, Any]]:
        return [ch.state() for ch in self.channels]

    def restore(self, state: list[dict[str, Any]]) -> None:
        for ch, s in zip(self.channels, state):
            ch.restore(s)
