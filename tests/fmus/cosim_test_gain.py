"""Gain.fmu (test only): y = k * u, computed in doStep from the input at the step's start and held.

inputs      u (Real, declared range [-500, 500]), flag (Boolean), m (Integer)
parameters  k (Real, fixed, 2.0), offset (Real, tunable, 0.0), fail_at (Real, fixed, -1.0:
            a doStep at t >= fail_at >= 0 is refused with an error message), tag (String, "gain")
outputs     y = k * u + offset, flag_out = flag, m_out = m, tag_out = tag + "!" (after initialisation)
"""
from pythonfmu import (
    Boolean,
    Fmi2Causality,
    Fmi2Slave,
    Fmi2Variability,
    Integer,
    Real,
    String,
)
from pythonfmu.enums import Fmi2Status


class Gain(Fmi2Slave):
    author = "auv-ftmpc-fmu tests"
    description = "Gain with a held output for the master's tests"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.flag = False
        self.m = 0
        self.k = 2.0
        self.offset = 0.0
        self.fail_at = -1.0
        self.y = 0.0
        self.flag_out = False
        self.m_out = 0
        self.tag = "gain"
        self.tag_out = ""
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Boolean("flag", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Integer("m", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("offset", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Boolean("flag_out", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Integer("m_out", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self.register_variable(String("tag", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(String("tag_out", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))

    def exit_initialization_mode(self):
        self.tag_out = self.tag + "!"

    def do_step(self, current_time, step_size):
        if self.fail_at >= 0 and current_time >= self.fail_at - 1e-12:
            self.log(f"deliberate failure at t = {current_time}", Fmi2Status.error)
            return False
        self.y = self.k * self.u + self.offset
        self.flag_out = self.flag
        self.m_out = self.m
        return True

    def to_xml(self, model_options=dict()):  # noqa: B006 - pythonfmu's signature
        root = super().to_xml(model_options)
        for sv in root.find("ModelVariables"):
            if sv.get("name") == "u":
                sv[0].set("min", "-500")
                sv[0].set("max", "500")
        return root
