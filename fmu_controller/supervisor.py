"""What happens at each controller sample, apart from FMI: fault knowledge, then the law.

Shared by every controller FMU (``controller_slave``) and by in-process closed loops
(``cosim.closed_loop``, used by the benchmark and the tests), so both run the same logic.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from fmu_controller.detection import RudderStuckDetector
from fmu_controller.signals import Command, FaultInfo, Measurement


@dataclass
class Supervisor:
    """Feeds the law with what it may know about the rudder.

    fault_info "oracle": the fault flag and angle come from outside (the paper's assumption);
    "detect": from the residual detector. With ``fault_tolerant`` False the law is always told
    the rudder is healthy (the conventional controller), though detection is still reported.
    """

    law: object
    fault_info: str = "detect"
    fault_tolerant: bool = True
    detector: RudderStuckDetector = field(default_factory=RudderStuckDetector)

    def __post_init__(self):
        if self.fault_info not in ("detect", "oracle"):
            raise ValueError(f"fault_info = {self.fault_info!r}; use 'detect' or 'oracle'")

    def sample(self, meas: Measurement, psi_ref: float, oracle: FaultInfo = FaultInfo()) -> tuple[Command, FaultInfo]:
        detected = self.detector.update(meas.t, meas.delta_R_meas)
        if self.fault_info == "oracle":
            known = oracle
        else:
            known = FaultInfo(detected, self.detector.alpha_est if detected else 0.0)
        cmd = self.law.step(meas, psi_ref, known if self.fault_tolerant else FaultInfo())
        self.detector.published(cmd.delta_R_cmd)
        return cmd, known

    def to_dict(self) -> dict:
        return {"detector": self.detector.to_dict(), "law": self.law.to_dict()}

    def load(self, d: dict) -> None:
        self.detector.load(d["detector"])
        self.law.load(d["law"])
