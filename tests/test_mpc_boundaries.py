"""The FTMPC's pieces at their boundaries, in-process: the tube's tightening (eq. 21), the effectiveness
below which a thruster is dropped, and the saturation alarm's bands and count."""
import itertools
import math

import numpy as np
import pytest

from fmu_controller.mpc.trim import DEAD_EFFECTIVENESS
from fmu_controller.mpc.modes import EFFECTIVENESS_RESOLUTION
from fmu_controller.mpc.tube_mpc import MPCSettings, TubeMPC
from fmu_common.faults import FaultState

ALARM_TIME, T = 0.1, 0.01
ALARM_SAMPLES = round(ALARM_TIME / T)          # samples at the limit that make "longer than sat_alarm_time"


@pytest.fixture(scope="module")
def law():
    return TubeMPC(MPCSettings(horizon=10, Tm=50.0, sample_time=T, sat_alarm_time=ALARM_TIME))


# ------------------------------------------------------------------ eq. (21): U - K S_K(inf)
@pytest.mark.parametrize("mode", ["healthy", "fault"])
def test_tightened_bounds_leave_exactly_room_for_the_ancillary_law_over_the_S_K_box(law, mode):
    """For every error e in the box S_K(inf) (|e| <= s_bar, its worst cases at the vertices) the applied
    input Thb + K e stays inside U for every Thb inside the tightened bounds, and no tighter bound would
    do: each bound is reached by some vertex."""
    m = law.modes[mode]
    tube = m.tube
    vertices = np.array(list(itertools.product((-1.0, 1.0), repeat=3))) * tube.s_bar
    Ke = vertices @ tube.K.T                                    # (8, inputs)
    assert np.all(tube.lb + Ke >= m.lb - 1e-9) and np.all(tube.ub + Ke <= m.ub + 1e-9)
    np.testing.assert_allclose((tube.lb + Ke).min(axis=0), m.lb, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose((tube.ub + Ke).max(axis=0), m.ub, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ a dead thruster is dropped below 0.01
@pytest.mark.parametrize("k", [0, 1])
def test_a_thruster_at_dead_effectiveness_is_kept_one_step_below_it_is_dropped(law, k):
    at = [1.0, 1.0]
    at[k] = DEAD_EFFECTIVENESS
    below = [1.0, 1.0]
    below[k] = DEAD_EFFECTIVENESS - EFFECTIVENESS_RESOLUTION
    inputs, eff = law.select(FaultState.belief(False, 0.0, at))
    assert k in inputs and eff[inputs.index(k)] == pytest.approx(DEAD_EFFECTIVENESS)
    inputs, _ = law.select(FaultState.belief(False, 0.0, below))
    assert k not in inputs and 3 in inputs
    inputs, _ = law.select(FaultState.belief(True, 0.2, below))          # rudder stuck: the other thruster alone
    assert inputs == (1 - k,)


# ------------------------------------------------------------------ the saturation alarm
def _moment_at(law, mode, u, fraction):
    """Optimised inputs whose yaw moment lies ``fraction`` of the moment range below the largest."""
    N_row = law._force_map(u, mode.inputs, mode.eff)[1]
    Theta = np.where(N_row > 0, mode.ub, mode.lb)               # the largest yaw moment
    N_range = float(np.abs(N_row) @ (mode.ub - mode.lb))
    Theta[0] -= math.copysign(fraction * N_range / abs(N_row[0]), N_row[0])
    return Theta


def _alarms(law, mode, u, fraction, errors):
    law.sat_errors.clear()
    return [law._saturation_alarm(mode, _moment_at(law, mode, u, fraction), u, e) for e in errors]


@pytest.fixture(scope="module")
def weak_T1(law):
    return law.mode((0, 1), (0.5, 1.0))           # rudder stuck, T1 at half: a mode the alarm applies to


def test_the_alarm_sounds_after_more_than_sat_alarm_time_at_the_limit_outside_the_band(law, weak_T1):
    band = law.s.sat_band
    flags = _alarms(law, weak_T1, 2.0, 0.005, [2 * band] * (ALARM_SAMPLES + 3))
    assert flags == [False] * ALARM_SAMPLES + [True] * 3


def test_at_the_limit_is_within_1_percent_of_the_moment_range(law, weak_T1):
    band = law.s.sat_band
    assert _alarms(law, weak_T1, 2.0, 0.009, [2 * band] * (ALARM_SAMPLES + 1))[-1]
    assert not any(_alarms(law, weak_T1, 2.0, 0.011, [2 * band] * (ALARM_SAMPLES + 1)))


def test_no_alarm_while_the_heading_error_is_inside_sat_band(law, weak_T1):
    band = law.s.sat_band
    assert not any(_alarms(law, weak_T1, 2.0, 0.0, [band * (1 - 1e-6)] * (ALARM_SAMPLES + 5)))
    assert _alarms(law, weak_T1, 2.0, 0.0, [band * (1 + 1e-6)] * (ALARM_SAMPLES + 1))[-1]


def test_no_alarm_while_the_heading_error_falls_by_more_than_a_tenth_of_the_band(law, weak_T1):
    band = law.s.sat_band
    n = ALARM_SAMPLES + 1
    falling_fast = list(np.linspace(3 * band, 3 * band - 0.11 * band, n))
    falling_slow = list(np.linspace(3 * band, 3 * band - 0.09 * band, n))
    assert not _alarms(law, weak_T1, 2.0, 0.0, falling_fast)[-1]
    assert _alarms(law, weak_T1, 2.0, 0.0, falling_slow)[-1]


def test_a_sample_off_the_limit_starts_the_count_again(law, weak_T1):
    band = law.s.sat_band
    law.sat_errors.clear()
    at, off = _moment_at(law, weak_T1, 2.0, 0.0), _moment_at(law, weak_T1, 2.0, 0.5)
    seq = [at] * ALARM_SAMPLES + [off] + [at] * ALARM_SAMPLES
    assert not any(law._saturation_alarm(weak_T1, th, 2.0, 2 * band) for th in seq)
    assert law._saturation_alarm(weak_T1, at, 2.0, 2 * band)


def test_an_input_without_authority_neither_limits_omega_nor_divides_by_zero():
    """The rudder at u = 0 (Tm = 0) has a zero column in B and so a zero row in K: eps of Omega(eps)
    is then set by the inputs that act, as if the idle one were not there, with no division by zero."""
    import warnings

    from fmu_controller.mpc.tube import make_tube
    A = np.array([[1.0, 0.0, 0.01], [0.0, 0.98, 0.0], [0.0, 0.001, 0.97]])
    B2 = np.array([[0.0, 0.0], [0.002, 0.002], [0.004, -0.004]])
    B3 = np.hstack([B2, np.zeros((3, 1))])
    Q, w = np.diag([10.0, 1.0, 5.0]), np.array([1e-4, 1e-4, 1e-4])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        two = make_tube(A, B2, Q, np.eye(2), w, np.array([-50.0, -50.0]), np.array([50.0, 50.0]))
        three = make_tube(A, B3, Q, np.eye(3), w, np.array([-50.0, -50.0, -0.5]), np.array([50.0, 50.0, 0.5]))
    assert np.all(three.K[2] == 0.0)
    assert np.isfinite(three.eps) and three.eps == pytest.approx(two.eps, rel=1e-9)
