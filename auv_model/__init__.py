"""The 3-DOF horizontal-plane AUV model of the paper, once, for the plant and every controller.

Modules:
    parameters -- Table 1 of the paper plus the REMUS 100 values it omits (Prestero 2001).
    model      -- equations (1)-(13): kinematics, dynamics, actuator map, saturation, fault.
    integrate  -- fixed-step RK4 with sub-steps, used by the plant FMU.
    compiled   -- the same sub-stepped RK4 as one compiled CasADi function, called with low overhead.
"""
from .parameters import AUVParameters, TABLE1
from . import model

__all__ = ["AUVParameters", "TABLE1", "model"]
