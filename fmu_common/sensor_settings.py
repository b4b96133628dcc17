"""The sensor channels' settings, declared once for the plant (which simulates them,
``fmu_plant.sensors``) and the controllers (whose state filter is tuned from them,
``fmu_controller.estimation.state_filter``): the same names, units and ranges in both FMUs.

Five channels, each measuring one or two signals::

    heading   psi      [rad]    compass / AHRS
    yaw_rate  r        [rad/s]  gyro
    dvl       u, v     [m/s]    Doppler velocity log, over ground (bottom lock)
    position  x, y     [m]      position fix (USBL), at its own rate
    rudder    delta_R  [rad]    rudder angle sensor

Each channel has ``<name>_noise``, ``_bias``, ``_drift``, ``_quantum``, ``_dropout``, ``_latency`` and
``_period`` (what they mean: ``fmu_plant.sensors``); all zero, the default, is an ideal channel.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, make_dataclass
from typing import Any

from fmu_common.settings import check_ranges, setting

__all__ = ["CHANNELS", "ChannelSpec", "SensorSettings", "setting_names", "is_ideal"]


@dataclass(frozen=True)
class ChannelSpec:
    name: str
    signals: tuple[str, ...]   # the plant outputs it measures (each gives an output <signal>_meas)
    unit: str
    text: str


CHANNELS = (
    ChannelSpec("heading", ("psi",), "rad", "heading (compass / AHRS)"),
    ChannelSpec("yaw_rate", ("r",), "rad/s", "yaw rate (gyro)"),
    ChannelSpec("dvl", ("u", "v"), "m/s", "surge and sway velocity over ground (DVL)"),
    ChannelSpec("position", ("x", "y"), "m", "position fix (USBL)"),
    ChannelSpec("rudder", ("delta_R",), "rad", "rudder angle"),
)


def _fields(c: ChannelSpec) -> list[tuple[str, type, Any]]:
    u = c.unit
    return [
        (f"{c.name}_noise", float, setting(0.0, f"{c.text}: standard deviation of the white noise per sample", u,
                                           min=0.0, max=1e3)),
        (f"{c.name}_bias", float, setting(0.0, f"{c.text}: constant bias", u, min=-1e3, max=1e3)),
        (f"{c.name}_drift", float, setting(0.0, f"{c.text}: random walk of the bias, std of its change over 1 s "
                                                f"(after T s: drift * sqrt(T))", u, min=0.0, max=1e3)),
        (f"{c.name}_quantum", float, setting(0.0, f"{c.text}: resolution (0: none)", u, min=0.0, max=1e3)),
        (f"{c.name}_dropout", float, setting(0.0, f"{c.text}: probability that a sample is lost (the output "
                                                  f"holds, the valid flag is false)", "1", min=0.0, max=0.99)),
        (f"{c.name}_latency", int, setting(0, f"{c.text}: latency in whole communication steps", None,
                                           min=0, max=10000)),
        (f"{c.name}_period", float, setting(0.0, f"{c.text}: sample period (0: every communication step)", "s",
                                            min=0.0, max=3600.0)),
    ]


SensorSettings = make_dataclass(
    "SensorSettings", [f for c in CHANNELS for f in _fields(c)], frozen=True,
    namespace={"__doc__": "Per-channel sensor settings (see :mod:`fmu_plant.sensors`); all zero: ideal sensors.",
               "__post_init__": lambda self: check_ranges(self),
               "channel": lambda self, name: {k: getattr(self, f"{name}_{k}") for k in
                                             ("noise", "bias", "drift", "quantum", "dropout", "latency", "period")}})
SensorSettings.__module__ = __name__




def setting_names() -> list[str]:
    return [f.name for f in fields(SensorSettings)]


def is_ideal(settings) -> bool:
    """Every setting of every channel zero: the measured outputs are the true signals."""
    return not any(getattr(settings, name) for name in setting_names())
