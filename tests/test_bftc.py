"""BFTC: the backstepping adaptive FTC law in closed loop with the plant model, its allocation, and BFTC.fmu."""
import json
import math

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from auv_model import TABLE1, model
from cosim.hosting.instance import FmuError, FmuInstance
from fmu_controller.bftc import BacksteppingFTC, BFTCGains, allocate, region_gradient
from fmu_controller.estimation.rudder_detection import RudderStuckDetector
from fmu_controller.guidance import HeadingSwitchGuidance
from fmu_controller.signals import STATUS_NOT_CONTROLLABLE, Measurement
from fmu_common.faults import FaultState
from auv_model.disturbance import EQ38, EQ40
from fmu_plant.plant import AUVPlantModel
from tests.isolated import run_isolated

H = 0.01
DEG = math.pi / 180
LO, HI = np.array(TABLE1.Theta_min), np.array(TABLE1.Theta_max)


def closed_loop(stop, Tm=50.0, disturbance=EQ38, t_fault=None, alpha=0.0, knowledge="oracle",
                psi_ref=lambda t, state: 0.0, gains=BFTCGains()):
    """Law + plant model at 0.01 s; the command computed from the measurement at t_k is applied over
    [t_{k+1}, t_{k+2}] (one sample of delay, as in Jacobi co-simulation).

    knowledge: "oracle" (FaultState from the fault schedule), "detect" (RudderStuckDetector, wired
    as in ControllerSlave._sample) or "none" (the law is never told).
    """
    plant = AUVPlantModel(disturbance=disturbance)
    law = BacksteppingFTC(Tm=Tm, sample_time=H, d_bar_N=0.5, gains=gains)
    detector = RudderStuckDetector()
    on_its_way = np.array([0.0, 0.0, Tm, 0.0])      # the controller's outputs after initialisation
    delta_meas = 0.0
    log = {k: [] for k in ("t", "state", "cmd", "theta_hat", "D_hat", "chi", "status", "psi_ref", "fault",
                           "alpha", "alpha0", "delta", "applied")}
    for k in range(int(round(stop / H))):
        t = k * H
        stuck = t_fault is not None and t >= t_fault - 1e-12
        detected = detector.update(t, delta_meas)
        if knowledge == "oracle":
            fault = FaultState(stuck, alpha if stuck else 0.0)
        elif knowledge == "detect":
            fault = FaultState(detected, detector.alpha_est if detected else 0.0)
        else:
            fault = FaultState()
        ref = psi_ref(t, plant.state)
        cmd = law.step(Measurement(t, *plant.state, delta_meas), ref, fault)
        detector.published(cmd.delta_R_cmd)
        applied = plant.applied_actuators(on_its_way, FaultState(stuck, alpha))
        plant.step(t, H, applied, np.zeros(3))
        delta_meas = applied[3]
        on_its_way = np.array([cmd.T1, cmd.T2, cmd.T3, cmd.delta_R_cmd])
        for key, value in (("t", t + H), ("state", plant.state.copy()), ("cmd", on_its_way),
                           ("theta_hat", law.theta_hat), ("D_hat", law.D_hat), ("chi", law.chi),
                           ("status", cmd.status), ("psi_ref", ref),
                           ("fault", fault), ("alpha", law.last["alpha"]), ("alpha0", -law.g.k1 * law.last["s"]),
                           ("delta", law.last["delta"]), ("applied", applied)):
            log[key].append(value)
    out = {k: np.array(v) for k, v in log.items() if k != "fault"}
    out["fault"] = log["fault"]
    out["err"] = np.abs(model.ssa(out["state"][:, 2] - out["psi_ref"]))
    out["law"], out["detector"] = law, detector
    return out


def assert_commands_sane(run, Tm):
    cmd = run["cmd"]
    assert np.all(np.isfinite(cmd))
    assert np.all(cmd >= LO - 1e-12) and np.all(cmd <= HI + 1e-12)
    assert np.all(cmd[:, 2] == Tm)
    law = run["law"]
    assert np.all((run["D_hat"] >= 0) & (run["D_hat"] <= law.g.d_max))
    assert np.all(np.abs(run["theta_hat"]) <= law.g.theta_max)
    assert np.all(np.isfinite(run["chi"]))


@pytest.fixture(scope="module")
def no_fault():
    return closed_loop(6.0)


@pytest.fixture(scope="module")
def stuck_oracle():
    return closed_loop(6.0, t_fault=1.5, alpha=15 * DEG, knowledge="oracle")


@pytest.fixture(scope="module")
def stuck_detect():
    return closed_loop(6.0, t_fault=1.5, alpha=15 * DEG, knowledge="detect")


# ------------------------------------------------------------------ pieces of the law
def test_region_function_has_a_continuous_gradient_that_vanishes_inside_the_region():
    b = 0.01
    phi = lambda e: 0.5 * max(abs(e) - b, 0.0) ** 2  # noqa: E731 - Phi of the docstring
    for e in np.linspace(-0.05, 0.05, 101):
        s, H_ = region_gradient(e, b)
        numeric = (phi(e + 1e-7) - phi(e - 1e-7)) / 2e-7
        assert s == pytest.approx(numeric, abs=1e-6)
        assert (s == 0.0 and H_ == 0.0) if abs(e) <= b else (H_ == 1.0 and np.sign(s) == np.sign(e))
    assert region_gradient(b + 1e-12, b)[0] == pytest.approx(0.0, abs=1e-11)  # no jump at the border


@pytest.mark.parametrize("u", [0.0, 1.0, 2.7])
def test_feasible_demand_is_allocated_exactly_to_thrusters_and_rudder(u):
    Theta, Y, N = allocate(u, 3.0, -8.0, FaultState(), 50.0)
    tau = model.tau_from_Theta(u, Theta)
    assert tau[1] == pytest.approx(3.0, abs=1e-3) and tau[2] == pytest.approx(-8.0, abs=1e-3)
    assert (Y, N) == pytest.approx((tau[1], tau[2]))
    assert Theta[2] == 50.0
    if u == 0.0:
        assert Theta[3] == pytest.approx(0.0, abs=1e-9)  # no rudder force at rest: the rudder is not used
    else:
        assert abs(Theta[3]) > 1e-3                       # at speed the rudder takes a share


def test_stuck_rudder_force_is_subtracted_and_only_the_thrusters_are_allocated():
    u, alpha = 2.5, 15 * DEG
    Theta, Y, N = allocate(u, 0.0, 0.0, FaultState(True, alpha), 50.0)
    assert Theta[3] == alpha and Theta[2] == 50.0
    tau = model.tau_from_Theta(u, Theta)          # the stuck rudder's force is part of tau
    assert tau[1] == pytest.approx(0.0, abs=1e-3) and tau[2] == pytest.approx(0.0, abs=1e-3)
    # T1 + T2 cancels the rudder's side force, L (T1 - T2) its moment
    assert Theta[0] + Theta[1] == pytest.approx(-TABLE1.Y_uud * u ** 2 * alpha, abs=1e-2)
    assert TABLE1.L1 * Theta[0] - TABLE1.L2 * Theta[1] == pytest.approx(-TABLE1.N_uud * u ** 2 * alpha, abs=1e-2)


def test_infeasible_moment_demand_saturates_every_actuator_towards_the_largest_moment():
    u = 2.7
    Theta, Y, N = allocate(u, 0.0, 500.0, FaultState(), 50.0)
    assert Theta[0] == TABLE1.T12_max and Theta[1] == TABLE1.T12_min
    assert Theta[3] == TABLE1.delta_R_min          # N_uud < 0: negative rudder gives positive moment
    largest = TABLE1.L1 * 50 + TABLE1.L2 * 50 - TABLE1.N_uud * u ** 2 * math.pi / 6
    assert N == pytest.approx(largest)
    Theta, Y, N = allocate(u, 0.0, -500.0, FaultState(True, -10 * DEG), 50.0)
    assert N == pytest.approx(-(TABLE1.L1 + TABLE1.L2) * 50 + TABLE1.N_uud * u ** 2 * -10 * DEG)


def test_bad_gains_are_rejected_with_their_name():
    with pytest.raises(ValueError, match="k2"):
        BFTCGains(k2=-1.0)
    with pytest.raises(ValueError, match="Tm"):
        BacksteppingFTC(Tm=200.0)


def test_internal_state_round_trips_through_json():
    law = BacksteppingFTC()
    meas = Measurement(0.0, 0.0, 0.0, 0.05, 1.5, 0.01, 0.02, 0.0)
    for _ in range(20):
        law.step(meas, 0.0, FaultState())
    saved = json.loads(json.dumps(law.to_dict()))
    first = [law.step(meas, -0.3, FaultState(True, 0.2)) for _ in range(5)]
    law.load(saved)
    assert [law.step(meas, -0.3, FaultState(True, 0.2)) for _ in range(5)] == first


# ------------------------------------------------------------------ closed loop, case 1 (eq. 38, Tm = 50 N)
def test_holds_heading_within_one_degree_under_eq38_without_fault(no_fault):
    assert no_fault["err"].max() < 1 * DEG
    assert_commands_sane(no_fault, 50.0)
    # the surge speed is set by Tm alone: it approaches the root of Tm = -(X_u + X_|u|u u) u
    u_ss = (TABLE1.X_u + math.sqrt(TABLE1.X_u ** 2 - 4 * TABLE1.X_uu * 50.0)) / (-2 * TABLE1.X_uu)
    assert no_fault["state"][-1, 3] == pytest.approx(u_ss, rel=0.02)


@pytest.mark.parametrize("run_name", ["stuck_oracle", "stuck_detect"])
def test_recovers_heading_after_rudder_sticks_at_15_deg(run_name, request):
    run = request.getfixturevalue(run_name)
    t, err = run["t"], run["err"]
    after = t > 1.5
    assert err[after].max() < 2 * DEG            # the fault is compensated before it can turn the hull
    assert err[t > 3.0].max() < 1 * DEG          # and the heading is back (and stays) within 1 deg
    assert_commands_sane(run, 50.0)
    # the rudder is reported at the stuck angle and the thrusters take over its moment and side force
    late = t > 4.0
    assert np.all(run["cmd"][late, 3] == pytest.approx(15 * DEG, abs=0.25 * DEG))
    u = run["state"][late, 3]
    T1, T2 = run["cmd"][late, 0], run["cmd"][late, 1]
    rudder_moment = TABLE1.N_uud * u ** 2 * 15 * DEG
    thruster_moment = TABLE1.L1 * T1 - TABLE1.L2 * T2
    assert np.mean(thruster_moment + rudder_moment) == pytest.approx(0.0, abs=0.5)  # |d_N| <= 0.5 N.m
    assert np.mean(T1 + T2 + TABLE1.Y_uud * u ** 2 * 15 * DEG) == pytest.approx(0.0, abs=0.5)


def test_detector_in_front_finds_the_fault_within_a_few_samples(stuck_detect):
    det = stuck_detect["detector"]
    assert det.detected and 1.5 <= det.detection_time <= 1.5 + 6 * H
    assert det.alpha_est == pytest.approx(15 * DEG, abs=0.01 * DEG)


def test_adaptive_estimates_stay_bounded_and_small_when_the_fault_is_known(stuck_oracle, stuck_detect):
    for run in (stuck_oracle, stuck_detect):
        assert np.abs(run["theta_hat"]).max() < 2.0     # N.m: nothing is left for it to explain
        assert run["D_hat"].max() <= 0.5 + 1e-9         # never above the prior bound d_bar_N
        assert np.abs(run["chi"]).max() < 1e-6          # no saturation: the desired trajectory is untouched


def test_without_fault_information_the_adaptive_law_alone_absorbs_the_stuck_rudder():
    run = closed_loop(8.0, t_fault=1.5, alpha=15 * DEG, knowledge="none")
    t, err = run["t"], run["err"]
    assert err[t > 6.0].max() < 1 * DEG
    assert_commands_sane(run, 50.0)
    # theta_hat estimates the moment the rudder takes away: N_uud u^2 (alpha - delta_cmd)
    late = t > 6.0
    lost = TABLE1.N_uud * run["state"][late, 3] ** 2 * (15 * DEG - run["cmd"][late, 3])
    assert np.mean(run["theta_hat"][late]) == pytest.approx(np.mean(lost), rel=0.15)


# ------------------------------------------------------------------ closed loop, case 2 (eq. 39, 40, Tm = 70 N)
def test_heading_change_to_minus_90_deg_with_rudder_stuck_at_minus_10_deg():
    guidance = HeadingSwitchGuidance()  # eq. (39): 0 for x <= 55 m, -90 deg beyond
    run = closed_loop(27.0, Tm=70.0, disturbance=EQ40, t_fault=9.5, alpha=-10 * DEG, knowledge="detect",
                      psi_ref=lambda t, s: guidance.update(s[0], s[1]).psi_ref)
    t, x, psi = run["t"], run["state"][:, 0], run["state"][:, 2]
    switched = x > 55.0
    t_switch = t[np.argmax(switched)]
    assert run["err"][~switched].max() < 1 * DEG              # heading held, through the fault at 9.5 s
    assert psi[switched].min() > -91 * DEG                    # no overshoot of the new heading
    assert run["err"][t > t_switch + 8.0].max() < 1 * DEG     # the turn is completed and held
    assert_commands_sane(run, 70.0)
    # the turn asks for more moment than the actuators have: they saturate, the law says so,
    # and the auxiliary system shrinks the virtual yaw-rate command instead of winding up
    turning = (t > t_switch + 0.5) & (t < t_switch + 3.0)
    assert np.all(np.abs(run["cmd"][turning, 0]) == 50.0) and np.all(np.abs(run["cmd"][turning, 1]) == 50.0)
    assert np.any(run["status"][turning] == STATUS_NOT_CONTROLLABLE)
    assert np.all(run["status"][t > t_switch + 8.0] == 0)
    assert np.all(np.abs(run["alpha"][turning]) < np.abs(run["alpha0"][turning]))
    assert np.abs(run["theta_hat"]).max() < 5.0 and run["D_hat"].max() <= 0.5 + 1e-9


# ------------------------------------------------------------------ BFTC.fmu
PLANT_TO_CTRL = {"x": "x", "y": "y", "psi": "psi", "u": "u", "v": "v", "r": "r", "delta_R": "delta_R_meas"}
CTRL_TO_PLANT = {"T1": "T1", "T2": "T2", "T3": "T3", "delta_R_cmd": "delta_R_cmd"}
DIST38 = EQ38.parameters()


def test_bftc_fmu_validates_and_declares_its_gains(fmus):
    assert validate_fmu(str(fmus["BFTC"])) == []
    with FmuInstance(fmus["BFTC"], "bftc") as c:
        variables = c.variables
    for name in ("k1", "k2", "region", "gamma_f", "gamma_d", "sigma_f", "sigma_d", "k_aux"):
        assert variables[name].causality == "parameter" and variables[name].description
    assert variables["k1"].unit == "1/s" and variables["region"].unit == "rad"


def test_bftc_fmu_holds_heading_with_the_plant_fmu_through_a_stuck_rudder(fmus):
    """Jacobi coupling: read all outputs, set all inputs, step both; rudder stuck at 15 deg at 1.5 s."""
    with FmuInstance(fmus["AUVPlant"], "plant") as plant, FmuInstance(fmus["BFTC"], "bftc") as ctrl:
        plant.initialize(parameters=DIST38)
        ctrl.initialize(parameters={"Tm": 50.0})
        worst, worst_late, detected = 0.0, 0.0, False
        for k in range(300):
            t = k * H
            p_out = plant.get(list(PLANT_TO_CTRL))
            c_out = ctrl.get(list(CTRL_TO_PLANT) + ["fault_detected", "status"])
            plant.set({dst: c_out[src] for src, dst in CTRL_TO_PLANT.items()}
                      | {"rudder_stuck": t >= 1.5, "rudder_stuck_angle": 15 * DEG})
            ctrl.set({dst: p_out[src] for src, dst in PLANT_TO_CTRL.items()} | {"psi_ref": 0.0})
            plant.do_step(t, H)
            ctrl.do_step(t, H)
            assert all(math.isfinite(c_out[n]) for n in CTRL_TO_PLANT)
            assert abs(c_out["T1"]) <= 50 and abs(c_out["T2"]) <= 50 and c_out["T3"] == 50.0
            err = abs(float(model.ssa(p_out["psi"])))
            worst = max(worst, err)
            if t > 2.5:
                worst_late = max(worst_late, err)
            detected = detected or c_out["fault_detected"]
        assert detected
        assert worst < 2 * DEG and worst_late < 1 * DEG
        assert ctrl.get(["delta_R_cmd"])["delta_R_cmd"] == pytest.approx(15 * DEG, abs=0.25 * DEG)


def test_bftc_fmu_bad_gain_fails_initialisation_naming_it(fmus):
    with FmuInstance(fmus["BFTC"], "bftc") as ctrl:
        with pytest.raises(FmuError, match="exitInitializationMode"):
            ctrl.initialize(parameters={"k2": -3.0})
        assert any("k2" in m.message and m.status == "ERROR" for m in ctrl.messages)   # fmi2Error, not Fatal


def test_bundled_bftc_runs_where_the_project_is_not_installed(fmus):
    result = run_isolated(f"""
        from fmpy import simulate_fmu
        res = simulate_fmu({str(fmus["BFTC"])!r}, stop_time=0.1, output_interval=0.01,
                           start_values={{"psi": 0.1, "u": 2.0}}, output=["T1", "T2", "T3"])
        print("moment", 0.67 * (res["T1"][-1] - res["T2"][-1]), "T3", res["T3"][-1])
    """)
    assert result.returncode == 0, result.stderr
    words = result.stdout.split()
    assert float(words[words.index("moment") + 1]) < 0      # heading right of the reference: turn left
    assert float(words[words.index("T3") + 1]) == 50.0
