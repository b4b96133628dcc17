"""The AUV plant: actuator saturation and faults, disturbance, RK4 integration of eq. (4)."""
from .plant import AUVPlantModel, SinusoidalDisturbance

__all__ = ["AUVPlantModel", "SinusoidalDisturbance"]
