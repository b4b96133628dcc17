"""FTMPC.fmu: the fault-tolerant tube MPC of the paper (eqs. 16-30) as an FMI 2.0 co-simulation slave.

``fault_tolerant = false`` makes the same FMU the conventional MPC: it plans with the healthy
actuator model over [T1, T2, delta_R] and never reconfigures. With fault_info = "oracle" and a known thruster
fault (fault_T1/T2_effectiveness) FTMPC re-plans with the thruster columns of B_tau scaled (docs/ftmpc.md).
Ports: see
``fmu_controller.controller_slave``; the law: ``fmu_controller.ftmpc``.
"""
try:
    import casadi  # noqa: F401
    import numpy  # noqa: F401
    import scipy  # noqa: F401
except ImportError as exc:
    raise ImportError(f"FTMPC.fmu needs the Python packages numpy, scipy and casadi in the host's Python "
                      f"({exc})") from exc

from pythonfmu import DefaultExperiment

from fmu_controller.controller_slave import ControllerSlave
from fmu_controller.ftmpc import MPCSettings, TubeMPC

_DEFAULTS = MPCSettings()


class FTMPC(ControllerSlave):
    author = "auv-ftmpc-fmu"
    description = "Fault-tolerant tube MPC for AUV heading control (rudder-stuck faults); conventional MPC when fault_tolerant = false"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)

    def declare_law_parameters(self):
        self.declare("q_psi", "parameter", _DEFAULTS.q_psi, "heading-error weight of Q (eq. 24)", "1/rad2")
        self.declare("q_v", "parameter", _DEFAULTS.q_v, "sway-speed weight of Q (eq. 24)", "s2/m2")
        self.declare("q_r", "parameter", _DEFAULTS.q_r, "yaw-rate weight of Q (eq. 24)", "s2/rad2")
        self.declare("r_Y", "parameter", _DEFAULTS.r_Y, "sway-force weight of R (eq. 24)", "1/N2")
        self.declare("r_N", "parameter", _DEFAULTS.r_N, "yaw-moment weight of R (eq. 24)", "1/(N.m)2")
        self.declare("rho_Theta", "parameter", _DEFAULTS.rho_Theta,
                     "scale of the per-actuator Bryson weight (unique thruster/rudder split)")
        self.declare("moves", "parameter", _DEFAULTS.moves, "free input moves over the horizon (move blocking)")
        self.declare("solver", "parameter", _DEFAULTS.solver, "CasADi conic plugin: daqp, qpoases or osqp")
        self.declare("max_iter", "parameter", _DEFAULTS.max_iter, "QP solver iteration limit")
        self.declare("actuators", "parameter", _DEFAULTS.actuators,
                     "what is optimised while the rudder is healthy: 'all' (T1, T2, delta_R), 'rudder' (delta_R "
                     "alone, T1 = T2 = 0: with fault_tolerant = false the paper's conventional MPC) or "
                     "'rudder_first' (all, thrusters weighted by aux_weight: the paper's FTMPC)")
        self.declare("aux_weight", "parameter", _DEFAULTS.aux_weight,
                     "factor on the thrusters' split weight while the rudder is healthy (actuators = rudder_first)")
        self.declare("delay_compensation", "parameter", _DEFAULTS.delay_compensation,
                     "plan from the state predicted one sample ahead with the command on its way "
                     "(true for Jacobi coupling; false when the plant's fresh outputs arrive first)")

    def make_law(self):
        if self.solver not in ("daqp", "qpoases", "osqp"):
            raise ValueError(f"solver = {self.solver!r}; use 'daqp', 'qpoases' or 'osqp'")
        settings = MPCSettings(horizon=int(self.horizon), sample_time=float(self.sample_time), T_m=float(self.Tm),
                               q_psi=self.q_psi, q_v=self.q_v, q_r=self.q_r, r_Y=self.r_Y, r_N=self.r_N,
                               rho_Theta=self.rho_Theta, moves=int(self.moves),
                               d_bar=(self.d_bar_X, self.d_bar_Y, self.d_bar_N),
                               solver=self.solver, max_iter=int(self.max_iter),
                               delay_compensation=bool(self.delay_compensation),
                               actuators=str(self.actuators), aux_weight=float(self.aux_weight))
        law = TubeMPC(settings, self.model_parameters())
        for name, mode in law.modes.items():
            self.info(f"tube ({name}): tightened input bounds {mode.tube.lb.round(3).tolist()} .. "
                      f"{mode.tube.ub.round(3).tolist()}, S_K box {mode.tube.s_bar.tolist()}, eps {mode.tube.eps:.4g}")
        return law
