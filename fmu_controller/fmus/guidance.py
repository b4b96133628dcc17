"""Guidance.fmu: reference heading and position-error reference point (``fmu_controller.guidance``).

Ports (SI units, radians):
    inputs      x, y [m], psi [rad] (psi is not used by the present modes; it is part of the
                contract so that a course-based guidance can be swapped in)
    parameters  mode ("heading" | "heading_switch" | "los"); psi_d, x_start, y_start;
                psi_d1, psi_d2, x_switch; waypoints ("x,y; x,y; ..."), lookahead, acceptance_radius
    outputs     psi_ref [rad] in [-pi, pi), x_ref, y_ref [m], position_error [m]

Timing: the outputs are computed at the end of every doStep(t, h) from the inputs set for that
step (the inputs at t), and at exitInitializationMode from the initial inputs, so the first
reading is already valid. The guidance has no dynamics, so h itself does not matter. A bad
parameter (unknown mode, unreadable waypoints, ...) fails initialisation with a logged message
naming it, and every later step is refused.
"""

try:
    import numpy  # noqa: F401 - imported only to fail early with a clear message
except ImportError as exc:  # named so the host's log says what to install
    raise ImportError("Guidance.fmu needs the Python package 'numpy' in the host's Python") from exc

from dataclasses import fields

from pythonfmu import DefaultExperiment

from fmu_common.slave import SafeSlave
from fmu_controller.guidance import GuidanceSettings, make_guidance

class Guidance(SafeSlave):
    author = "auv-ftmpc-fmu"
    description = "Heading guidance: constant heading, eq. (39) heading switch, or LOS waypoint following"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare("x", "input", 0.0, "north position of the vehicle", "m", required=True)
        self.declare("y", "input", 0.0, "east position of the vehicle", "m", required=True)
        self.declare("psi", "input", 0.0, "heading of the vehicle (not used by the present modes)", "rad")
        self.declare_settings(GuidanceSettings)
        self.declare("psi_ref", "output", 0.0, "reference heading, wrapped to [-pi, pi)", "rad")
        self.declare("x_ref", "output", 0.0, "x of the reference point (closest point of the reference path)", "m")
        self.declare("y_ref", "output", 0.0, "y of the reference point (closest point of the reference path)", "m")
        self.declare("position_error", "output", 0.0,
                     "Euclidean distance from (x, y) to the reference point (x_ref, y_ref)", "m")
        self._guidance = None

    def on_exit_initialization(self):
        settings = self.read_settings(GuidanceSettings)
        self._guidance = make_guidance(settings.mode, **{f.name: getattr(settings, f.name)
                                                         for f in fields(GuidanceSettings) if f.name != "mode"})
        self._publish()

    def on_step(self, t, h):
        """doStep(t -> t + h): the guidance law's outputs from the position inputs x, y [m] at t: psi_ref
        [rad], the reference point x_ref, y_ref [m] and position_error [m] (``fmu_controller.guidance``)."""
        self._publish()

    def _publish(self):
        out = self._guidance.update(float(self.x), float(self.y))
        self.psi_ref, self.x_ref, self.y_ref = out.psi_ref, out.x_ref, out.y_ref
        self.position_error = out.position_error

    def internal_state(self):
        return {} if self._guidance is None else {"guidance": self._guidance.to_dict()}

    def restore_internal_state(self, state):
        if self._guidance is not None and "guidance" in state:
            self._guidance.load(state["guidance"])
