"""PlantFloor.fmu: a pythonfmu slave with AUVPlant's ports whose doStep does nothing.

It is the cost floor of the technology for the plant: what pythonfmu and the host spend on
setting the inputs, calling doStep and getting the outputs when the model costs nothing.
:mod:`cosim.studies.speed.plant_speed` builds it and times it beside ``AUVPlant.fmu``.

Inputs and outputs have AUVPlant's names, types and start values (parameters are left out:
they are set once, not per step; the fault inputs from the fault table, ``fmu_common.faults``). A
plain ``Fmi2Slave`` on purpose, with only ``fmu_common`` bundled (for that table, read once when the
slave is made), so the per-step floor is pythonfmu's alone.
"""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial

from fmu_common.faults import FAULT_INPUTS

REAL_INPUTS = {"T1": 0.0, "T2": 0.0, "T3": 0.0, "delta_R_cmd": 0.0, "d_X": 0.0, "d_Y": 0.0, "d_N": 0.0,
               **{r.name: r.healthy for r in FAULT_INPUTS if not r.is_flag}}
BOOLEAN_INPUTS = tuple(r.name for r in FAULT_INPUTS if r.is_flag)
OUTPUTS = ("x", "y", "psi", "u", "v", "r", "delta_R", "tau_X", "tau_Y", "tau_N",
           "psi_meas", "r_meas", "u_meas", "v_meas", "x_meas", "y_meas", "delta_R_meas")
BOOLEAN_OUTPUTS = ("heading_valid", "yaw_rate_valid", "dvl_valid", "position_valid", "rudder_valid")


class PlantFloor(Fmi2Slave):
    author = "auv-ftmpc-fmu"
    description = "do-nothing slave with AUVPlant's inputs and outputs: pythonfmu's per-step cost floor"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, start in REAL_INPUTS.items():
            setattr(self, name, start)
            self.register_variable(Real(name, causality=Fmi2Causality.input, start=start))
        for name in BOOLEAN_INPUTS:
            setattr(self, name, False)
            self.register_variable(Boolean(name, causality=Fmi2Causality.input,
                                           variability=Fmi2Variability.discrete))
        for name in OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated))
        for name in BOOLEAN_OUTPUTS:
            setattr(self, name, True)
            self.register_variable(Boolean(name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                                           variability=Fmi2Variability.discrete))

    def do_step(self, current_time, step_size):
        return True
