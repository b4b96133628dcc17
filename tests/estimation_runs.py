"""Closed-loop runs of the real plant and the shipped FTMPC, replayed through the estimators.

A run is simulated once, outside the controller FMUs (plant model
stepped in Python, ``cosim.studies.run.closed_loop`` timing: the command computed at t_k acts over
[t_{k+1}, t_{k+2}]) and then fed sample by sample to an estimator exactly as the controller
would: ``update`` with the measurement at t_k (nu and the rudder angle applied over
[t_{k-1}, t_k]), then ``published`` with the command computed at t_k.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pandas as pd

from auv_model import TABLE1
from cosim.config.fault import Fault
from cosim.studies.run.closed_loop import run
from fmu_controller.mpc.tube_mpc import MPCSettings, TubeMPC
from fmu_controller.supervisor import Supervisor
from auv_model.disturbance import EQ38, EQ40, SinusoidalDisturbance
from fmu_plant.plant import AUVPlantModel

T_M = 50.0
STUCK_AT = 1.5                      # case 1: the rudder sticks at 15 deg at 1.5 s
ALPHA = math.radians(15.0)


@dataclass(frozen=True)
class BiasedDisturbance:
    """eq. (38)-style sines plus a constant unknown [d_X, d_Y, d_N] [N, N, N m]."""

    sine: SinusoidalDisturbance
    bias: tuple[float, float, float]

    def __call__(self, t: float) -> np.ndarray:
        return self.sine(t) + np.asarray(self.bias, dtype=float)


@lru_cache(maxsize=None)
def case1_run(stuck: bool = True, T2_effectiveness: float = 1.0, bias=(0.0, 0.0, 0.0),
              stop: float = 10.0, fault_info: str = "detect") -> pd.DataFrame:
    """Case 1 (psi_ref = 0, eq. 38, Tm = 50 N, N = 10, the paper's law) plus a constant bias; the fault (rudder stuck at
    15 deg and/or T2 at the given effectiveness) from 1.5 s, or from 0 s without the stuck rudder."""
    fault = Fault(time=STUCK_AT if stuck else 0.0, rudder_stuck_angle=ALPHA if stuck else None,
                          T2_effectiveness=T2_effectiveness)
    sup = Supervisor(TubeMPC(MPCSettings(horizon=10, Tm=T_M, disturbance_estimation=False)), fault_info, True)
    return run(sup, AUVPlantModel(disturbance=BiasedDisturbance(EQ38, bias)), stop, T_M, lambda s: 0.0, fault)


@lru_cache(maxsize=None)
def case2_turn_run(stop: float = 22.0) -> pd.DataFrame:
    """Case 2 style: Tm = 70 N, N = 20, eq. (40), a 90 deg turn at x = 55 m; healthy."""
    sup = Supervisor(TubeMPC(MPCSettings(horizon=20, Tm=70.0, disturbance_estimation=False)), "detect", True)
    return run(sup, AUVPlantModel(disturbance=EQ40), stop, 70.0,
               lambda s: 0.0 if s[0] <= 55 else -math.pi / 2, None)


def replay(df: pd.DataFrame, estimator, Tm: float = T_M, rudder_known=True):
    """Feed a run to an estimator as the controller would; yields (row, estimator) per sample."""
    delta_prev = 0.0
    for row in df.itertuples(index=False):
        nu = np.array([row.u, row.v, row.r])
        if hasattr(estimator, "bias"):        # effectiveness estimator
            estimator.update(row.time, nu, delta_prev, bool(row.fault_detected) and rudder_known)
        else:
            estimator.update(nu, delta_prev)
        yield row, estimator
        estimator.published([row.T1, row.T2, Tm, row.delta_R_cmd])
        delta_prev = row.delta_R_applied


def scaled_params(k: float):
    """The prediction model k times off: hydrodynamic (added mass, damping) and rudder coefficients."""
    names = ["X_udot", "Y_vdot", "N_rdot", "X_u", "Y_v", "N_r", "X_uu", "Y_vv", "N_rr", "Y_uud", "N_uud"]
    return TABLE1.with_values(**{n: getattr(TABLE1, n) * k for n in names})
