"""What happens at each controller sample, apart from FMI: fault knowledge, then the law.

Shared by every controller FMU (``controller_slave``) and by in-process closed loops
(``cosim.closed_loop``, used by the benchmark and the tests), so both run the same logic.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

from fmu_controller.detection import RudderStuckDetector
from fmu_controller.signals import Command, FaultInfo, Measurement


@dataclass
class Supervisor:
    """Feeds the law with what it may know about the actuators.

    fault_info "oracle": the fault flags, the stuck angle and the thruster effectiveness come
    from outside (the paper's assumption). An oracle "rudder stuck at its current angle" is
    latched here at the measured angle (``delta_R_meas``) of the sample at which it first
    arrives. "detect": the rudder fault comes from the residual detector; thruster faults are
    not detected (the law assumes effectiveness 1). With ``fault_tolerant`` False the law is
    always told the actuators are healthy (the conventional controller), though detection is
    still reported.
    """

    law: object
    fault_info: str = "detect"
    fault_tolerant: bool = True
    detector: RudderStuckDetector = field(default_factory=RudderStuckDetector)
    oracle_latched_alpha: float | None = None
    last_valid_rudder: float = 0.0

    def __post_init__(self):
        if self.fault_info not in ("detect", "oracle"):
            raise ValueError(f"fault_info = {self.fault_info!r}; use 'detect' or 'oracle'")

    def sample(self, meas: Measurement, psi_ref: float, oracle: FaultInfo = FaultInfo(),
               rudder_valid: bool = True) -> tuple[Command, FaultInfo]:
        """One sample. ``rudder_valid`` False (a rudder sensor fault): the measured angle is replaced
        by the last valid one and not fed to the detector."""
        if rudder_valid:
            self.last_valid_rudder = float(meas.delta_R_meas)
            detected = self.detector.update(meas.t, meas.delta_R_meas)
        else:
            meas = replace(meas, delta_R_meas=self.last_valid_rudder)
            detected = self.detector.detected
        if self.fault_info == "oracle":
            known = self._oracle(meas, oracle)
        else:
            known = FaultInfo(detected, self.detector.alpha_est if detected else 0.0)
        cmd = self.law.step(meas, psi_ref, known if self.fault_tolerant else FaultInfo())
        self.detector.published(cmd.delta_R_cmd)
        return cmd, known

    def _oracle(self, meas: Measurement, oracle: FaultInfo) -> FaultInfo:
        if oracle.rudder_stuck_at_current:
            if self.oracle_latched_alpha is None:
                self.oracle_latched_alpha = float(meas.delta_R_meas)
        else:
            self.oracle_latched_alpha = None
        if oracle.rudder_stuck or self.oracle_latched_alpha is None:
            return FaultInfo(oracle.rudder_stuck, oracle.alpha, oracle.T1_effectiveness, oracle.T2_effectiveness)
        return FaultInfo(True, self.oracle_latched_alpha, oracle.T1_effectiveness, oracle.T2_effectiveness)

    def to_dict(self) -> dict:
        return {"detector": self.detector.to_dict(), "law": self.law.to_dict(),
                "oracle_latched_alpha": self.oracle_latched_alpha, "last_valid_rudder": self.last_valid_rudder}

    def load(self, d: dict) -> None:
        self.detector.load(d["detector"])
        self.law.load(d["law"])
        self.oracle_latched_alpha = d.get("oracle_latched_alpha")
        self.last_valid_rudder = float(d.get("last_valid_rudder", 0.0))
