"""Each law at its boundary, in-process and fast: the states where a sign, a threshold or a count decides.

These close the gaps a hand-made mutation run found (a sign flipped, a threshold moved, a count off by
one that only the end-to-end golden tables noticed or nothing did); docs/testing.md has the table.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from auv_model import TABLE1, model
from fmu_controller.bftc import BacksteppingFTC, BFTCGains
from fmu_controller.estimation.rudder_detection import RudderStuckDetector
from fmu_controller.guidance import HeadingSwitchGuidance, LOSGuidance
from fmu_controller.signals import Command, Measurement
from fmu_common.faults import FaultState
from fmu_controller.supervisor import Supervisor

DEG = math.pi / 180


# ------------------------------------------------------------------ BFTC: the robust term D_hat tanh(z2/eps)
def _bftc_step(D_hat: float, r: float, u: float = 1.5, psi: float = 0.0, psi_ref: float = 0.0):
    """One BFTC sample from a fresh law with the given D_hat, no delay compensation (the state is the
    measurement), chi = theta_hat = 0; returns (law, command's yaw moment by the model's B_tau)."""
    law = BacksteppingFTC(Tm=50.0, sample_time=0.01, d_bar_N=0.5, gains=BFTCGains(delay_compensation=False))
    law.D_hat = D_hat
    cmd = law.step(Measurement(0.0, 0.0, 0.0, psi, u, 0.0, r, 0.0), psi_ref, FaultState())
    Theta = np.array([cmd.T1, cmd.T2, cmd.T3, cmd.delta_R_cmd])
    return law, float(model.tau_from_Theta(u, Theta, TABLE1)[2])


@pytest.mark.parametrize("r", [0.02, -0.02, 0.2])
def test_bftc_robust_term_opposes_the_yaw_rate_error(r):
    """Heading on its reference (inside the region: alpha = 0), so z2 = r. The robust term adds
    -D_hat tanh(z2/eps) to the demanded yaw moment: against the yaw-rate error, of that size."""
    eps = BFTCGains().eps
    D = 2.0
    with_term, N_with = _bftc_step(D, r)
    without, N_without = _bftc_step(0.0, r)
    assert with_term.last["z2"] == pytest.approx(r, abs=1e-15)
    expected = -D * math.tanh(r / eps)
    assert with_term.last["N_d"] - without.last["N_d"] == pytest.approx(expected, rel=1e-9)
    # the demand is feasible, so the commanded actuators deliver it (checked through the model's B_tau)
    assert N_with - N_without == pytest.approx(expected, rel=1e-3)
    assert math.copysign(1.0, N_with - N_without) == -math.copysign(1.0, r)


def test_bftc_yaw_moment_demand_is_eq_step2_at_a_state_off_the_region():
    """N_d = m33 (alpha0' - s - k2 z2) - f(nu) - theta_hat - D_hat tanh(z2/eps) with chi = 0, f from
    the model's C and D (eq. 3), written out here at a heading error outside the region."""
    g = BFTCGains()
    u, r, e = 1.5, 0.03, 2 * DEG
    law, _ = _bftc_step(1.0, r, u=u, psi=e)
    m33 = float(model.M(TABLE1)[2, 2])
    nu = np.array([u, 0.0, r])
    f = -float((model.C(nu, TABLE1) @ nu)[2]) - float((model.D(nu, TABLE1) @ nu)[2])
    s = e - g.region                      # s(e) = sign(e) (|e| - b), e > b
    alpha0 = -g.k1 * s
    z2 = r - alpha0
    N_d = m33 * (-g.k1 * r - s - g.k2 * z2) - f - 1.0 * math.tanh(z2 / g.eps)
    assert law.last["z2"] == pytest.approx(z2, rel=1e-12)
    assert law.last["N_d"] == pytest.approx(N_d, rel=1e-9)


def test_bftc_adaptation_moves_the_estimates_by_their_laws_outside_saturation():
    """theta_hat' = gamma_f (z2 - sigma_f theta_hat), D_hat' = gamma_d (z2 tanh(z2/eps) - sigma_d D_hat):
    one explicit-Euler step of each; D_hat grows with any yaw-rate error."""
    g, T, r, D0 = BFTCGains(), 0.01, 0.02, 0.5
    law, _ = _bftc_step(D0, r)
    assert abs(law.last["delta"]) <= g.sat_tol          # not saturated: the estimates move
    z2 = r
    assert law.theta_hat == pytest.approx(T * g.gamma_f * z2, rel=1e-12)
    assert law.D_hat == pytest.approx(D0 + T * g.gamma_d * (z2 * math.tanh(z2 / g.eps) - g.sigma_d * D0), rel=1e-12)
    assert law.D_hat > D0


# ------------------------------------------------------------------ the rudder detector: 0.25 deg, 3 samples
THRESHOLD = math.radians(0.25)


def _detector_fed(residuals, command=0.0):
    """A detector that published ``command`` before every sample and measured command + residual."""
    d = RudderStuckDetector()
    flags = []
    for k, res in enumerate(residuals):
        d.published(command)
        flags.append(d.update(0.01 * k, command + res))
    return d, flags


def test_rudder_detector_threshold_is_0p25_deg():
    assert RudderStuckDetector().threshold == pytest.approx(THRESHOLD, rel=1e-15)
    assert RudderStuckDetector().persistence == 3


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rudder_residual_just_above_0p25_deg_for_3_samples_is_a_stuck_rudder(sign):
    res = sign * THRESHOLD * (1 + 1e-6)
    d, flags = _detector_fed([res] * 3, command=0.1)
    assert flags == [False, False, True]
    assert d.detection_time == pytest.approx(0.02)
    assert d.alpha_est == pytest.approx(0.1 + res, rel=1e-12)    # the mean measured angle of the window


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rudder_residual_just_below_0p25_deg_is_never_a_fault(sign):
    d, flags = _detector_fed([sign * THRESHOLD * (1 - 1e-6)] * 200, command=-0.2)
    assert not any(flags) and not d.detected and math.isnan(d.detection_time)


def test_rudder_residual_above_for_2_samples_then_healthy_starts_the_count_again():
    above, below = THRESHOLD * 1.01, THRESHOLD * 0.99
    d, flags = _detector_fed([above, above, below, above, above])
    assert not any(flags)
    d, flags = _detector_fed([above, above, below, above, above, above])
    assert flags == [False] * 5 + [True] and d.detection_time == pytest.approx(0.05)


def test_rudder_residual_is_to_either_of_the_last_two_commands_saturated():
    """Jacobi (the measured angle is the command one step back) and Gauss-Seidel alike give no residual;
    a command beyond the rudder's range is compared saturated (the plant applies it saturated, eq. 13)."""
    d = RudderStuckDetector()
    for k, c in enumerate(np.linspace(-0.4, 0.4, 40)):
        d.published(float(c))
        d.published(float(c) + 0.05)
        assert not d.update(0.01 * k, float(c))                 # one command back
    d = RudderStuckDetector()
    for k in range(10):
        d.published(2.0)                                        # far beyond delta_R_max
        assert not d.update(0.01 * k, TABLE1.delta_R_max)
        assert d.residual(TABLE1.delta_R_max) == 0.0
    assert d.residual(TABLE1.delta_R_max - 1.0) == pytest.approx(1.0)


# ------------------------------------------------------------------ guidance: the switches
def test_eq39_holds_psi_d1_up_to_and_at_x_switch_and_psi_d2_just_past_it():
    g = HeadingSwitchGuidance(psi_d1=0.0, psi_d2=-math.pi / 2, x_switch=20.0)
    assert g.update(math.nextafter(20.0, 0.0), 1.0).psi_ref == 0.0
    assert g.update(20.0, 1.0).psi_ref == 0.0
    assert g.update(math.nextafter(20.0, 30.0), 1.0).psi_ref == -math.pi / 2


@pytest.mark.parametrize("along, switched", [(10.0, True), (math.nextafter(10.0, 0.0), False)])
def test_los_leg_ends_when_the_along_track_distance_reaches_the_leg_length(along, switched):
    """3 m beside the end of a 10 m leg, outside the 1 m acceptance radius: the next leg becomes active
    once s >= leg length (not only past it)."""
    g = LOSGuidance("0,0; 10,0; 10,10", lookahead=5.0, acceptance_radius=1.0)
    g.update(along, -3.0)
    assert g.leg == (1 if switched else 0)


@pytest.mark.parametrize("dist, switched", [(0.999, True), (1.0, False)])
def test_los_leg_ends_inside_the_acceptance_radius(dist, switched):
    g = LOSGuidance("0,0; 10,0; 10,10", lookahead=5.0, acceptance_radius=1.0)
    g.update(10.0 - dist, 0.0)
    assert g.leg == (1 if switched else 0)


# ------------------------------------------------------------------ BFTC: the saturation alarm's timer
def test_bftc_reports_status_2_only_after_saturating_longer_than_sat_alarm_time_and_restarts_the_count():
    """A 90 deg heading error asks for far more yaw moment than the actuators give (saturated every
    sample); status 2 once that lasted longer than sat_alarm_time (0.055 s: from the 6th sample of
    0.01 s), and one sample that is not saturated (on the reference, at rest in yaw) restarts the count."""
    law = BacksteppingFTC(Tm=50.0, sample_time=0.01, gains=BFTCGains(delay_compensation=False, sat_alarm_time=0.055))
    far = Measurement(0.0, 0.0, 0.0, math.pi / 2, 1.5, 0.0, 0.0, 0.0)
    on = Measurement(0.0, 0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0)

    def statuses(n):
        out = []
        for _ in range(n):
            out.append(law.step(far, 0.0, FaultState()).status)
            assert abs(law.last["delta"]) > law.g.sat_tol
        return out

    assert statuses(8) == [0] * 5 + [2] * 3
    law.chi = 0.0
    law.step(on, 0.0, FaultState())
    assert abs(law.last["delta"]) <= law.g.sat_tol
    assert statuses(6) == [0] * 5 + [2]


# ------------------------------------------------------------------ the supervisor: which thruster is which
class _RecordingLaw:
    """A law that records the fault knowledge it is given and commands nothing."""

    def __init__(self):
        self.told = []

    def step(self, meas, psi_ref, fault):
        self.told.append(fault)
        return Command(0.0, 0.0, 50.0, 0.0)


class _Thrusters:
    """A thruster estimator that has found T2 at half effectiveness and T1 healthy."""

    reported = np.array([1.0, 0.5])

    def update(self, t, nu, delta_R_meas, rudder_known_stuck):
        return self.reported.copy()

    def published(self, Theta):
        pass


@pytest.mark.parametrize("fault_info", ["detect", "oracle"])
def test_the_supervisor_tells_the_law_each_thruster_under_its_own_name(fault_info):
    law = _RecordingLaw()
    sup = Supervisor(law, fault_info, True, thrusters=_Thrusters())
    meas = Measurement(0.0, 0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0)
    sup.sample(meas, 0.0, FaultState.belief(False, 0.0, (1.0, 0.5)))
    told = law.told[-1]
    assert (told.T1_effectiveness, told.T2_effectiveness) == (1.0, 0.5)
    assert sup.effectiveness_estimate == (1.0, 0.5)


# ------------------------------------------------------------------ eq. (9) with every rudder coefficient non-zero
def test_stuck_rudder_force_eq9_is_the_rudder_column_of_eq5_for_any_coefficients():
    """tau_c = [Tm + X_uud u^2 alpha, Y_uud u^2 alpha, N_uud u^2 alpha]: Table 1's X_uud is 0, so a
    rudder surge term dropped from eq. (9) would pass with it; here every coefficient is non-zero."""
    p = replace(TABLE1, X_uud=-3.0)
    u, Tm, alpha = 2.1, 60.0, -0.3
    expected = [Tm - 3.0 * u ** 2 * alpha, TABLE1.Y_uud * u ** 2 * alpha, TABLE1.N_uud * u ** 2 * alpha]
    np.testing.assert_allclose(np.ravel(model.tau_c(u, Tm, alpha, p)), expected, rtol=1e-14)
    np.testing.assert_allclose(np.ravel(model.tau_c(u, Tm, alpha, p)),
                               model.tau_from_Theta(u, np.array([0.0, 0.0, Tm, alpha]), p), rtol=1e-14)
