"""Source.fmu (test only): emits its step counter.

outputs  count (Real) = number of doStep calls so far (0 at t = 0), n (Integer) the same,
         odd (Boolean) = count is odd
"""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class Source(Fmi2Slave):
    author = "auv-ftmpc-fmu tests"
    description = "Step counter for the master's tests"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.count = 0.0
        self.n = 0
        self.odd = False
        self.register_variable(Real("count", causality=Fmi2Causality.output))
        self.register_variable(Integer("n", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("odd", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))

    def do_step(self, current_time, step_size):
        self.n += 1
        self.count = float(self.n)
        self.odd = bool(self.n % 2)
        return True
