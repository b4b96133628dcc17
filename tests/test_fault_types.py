"""Thruster loss of effectiveness and the rudder stuck at its current angle: plant, controllers, master."""
import math

import numpy as np
import pytest

from auv_model import TABLE1, model
from cosim.config.fault import Fault, FaultTimeline, faults_in_events
from cosim.config.case import load_case
from cosim.config.scenario import parse_scenario
from cosim.engine.loop import run_system
from cosim.hosting.instance import FmuError, FmuInstance
from cosim.hosting.variables import coerce_value, describe
from cosim.studies.analysis import metrics
from cosim.studies.run.closed_loop import heading_error_deg, run
from fmu_controller.mpc.tube_mpc import MPCSettings, TubeMPC
from fmu_controller.signals import STATUS_NOT_CONTROLLABLE, Measurement
from fmu_common.faults import FaultState
from fmu_controller.supervisor import Supervisor
from auv_model.disturbance import EQ38, EQ40
from fmu_plant.plant import AUVPlantModel

H = 0.01


# ---------------------------------------------------------------- the plant FMU
def step(p, t, **inputs):
    p.set(inputs)
    p.do_step(t, H)
    return p.get(["tau_X", "tau_Y", "tau_N", "delta_R", "u"])


@pytest.mark.parametrize("T1_cmd", [-80.0, -20.0, 0.0, 35.0, 80.0])
def test_dead_T1_gives_zero_applied_T1_force_whatever_the_command(plant_fmu, T1_cmd):
    with FmuInstance(plant_fmu, "plant") as p:
        p.initialize(inputs={"T1_effectiveness": 0.0})
        out = step(p, 0.0, T1=T1_cmd, T2=0.0, T3=0.0, delta_R_cmd=0.0)
        assert out["tau_Y"] == 0.0 and out["tau_N"] == 0.0          # T1 alone: nothing at all
        out = step(p, H, T1=T1_cmd, T2=10.0, T3=0.0, delta_R_cmd=0.0)
        assert out["tau_Y"] == pytest.approx(10.0, abs=1e-12)     # only T2's force and moment (eq. 8)
        assert out["tau_N"] == pytest.approx(-TABLE1.L2 * 10.0, abs=1e-12)


@pytest.mark.parametrize("thruster, e, cmd, applied", [
    ("T1", 0.4, 30.0, 12.0),      # e * command
    ("T1", 0.4, 80.0, 20.0),      # e * saturated command (50 N, eq. 13)
    ("T2", 0.75, -40.0, -30.0),
    ("T2", 0.75, -90.0, -37.5),
])
def test_loss_of_effectiveness_scales_the_saturated_thrust(plant_fmu, thruster, e, cmd, applied):
    lever = TABLE1.L1 if thruster == "T1" else -TABLE1.L2
    with FmuInstance(plant_fmu, "plant") as p:
        p.initialize()
        out = step(p, 0.0, **{"T1": 0.0, "T2": 0.0, thruster: cmd, f"{thruster}_effectiveness": e})
        assert out["tau_Y"] == pytest.approx(applied, rel=1e-12)
        assert out["tau_N"] == pytest.approx(lever * applied, rel=1e-12)
        out = step(p, H, **{f"{thruster}_effectiveness": 1.0})      # the fault cleared
        assert out["tau_Y"] == pytest.approx(max(-50.0, min(50.0, cmd)), rel=1e-12)


def test_effectiveness_outside_0_1_is_refused_by_scenario_validation_and_by_the_fmu(plant_fmu):
    var = describe(plant_fmu)["T1_effectiveness"]
    assert coerce_value(var, 0.3, "here") == 0.3
    with pytest.raises(ValueError, match=r"outside its declared range \[0.0, 1.0\]"):
        coerce_value(var, 1.2, "here")
    with FmuInstance(plant_fmu, "plant") as p:
        p.initialize()
        p.set({"T2_effectiveness": -0.1})
        with pytest.raises(FmuError, match="T2_effectiveness"):
            p.do_step(0.0, H)


def test_rudder_stuck_at_current_freezes_the_angle_it_had_at_the_fault_time(plant_fmu):
    commands = [0.02 * k for k in range(30)]            # a ramp, 0 .. 0.58 rad (saturates at pi/6)
    k_fault = 12
    with FmuInstance(plant_fmu, "plant") as p:
        p.initialize(parameters={"u0": 2.0})
        angles = []
        for k, c in enumerate(commands):
            out = step(p, k * H, T3=50.0, delta_R_cmd=c, rudder_stuck_at_current=k >= k_fault)
            angles.append(out["delta_R"])
            if k == k_fault + 3:
                saved = p.get_state()
        frozen = commands[k_fault - 1]                  # the angle applied over the step before the fault
        assert angles[:k_fault] == pytest.approx(commands[:k_fault])
        assert angles[k_fault:] == [frozen] * (len(commands) - k_fault)
        u2 = p.get(["u"])["u"] ** 2
        out = p.get(["tau_Y", "tau_N"])
        assert out["tau_N"] == pytest.approx(TABLE1.N_uud * u2 * frozen, rel=1e-12)
        p.set_state(saved)                                # the latch is part of the FMU state
        out = step(p, (k_fault + 4) * H, T3=50.0, delta_R_cmd=-0.3, rudder_stuck_at_current=True)
        assert out["delta_R"] == frozen
        out = step(p, (k_fault + 5) * H, T3=50.0, delta_R_cmd=-0.3, rudder_stuck_at_current=False)
        assert out["delta_R"] == -0.3                      # cleared: the rudder follows again


def test_model_helpers_scale_the_thruster_columns():
    Theta = np.array([30.0, -20.0, 50.0, 0.1])
    u = 2.5
    e = model.effectiveness_vector(0.5, 0.0)
    np.testing.assert_array_equal(model.apply_thruster_effectiveness(Theta, 0.5, 0.0), [15.0, 0.0, 50.0, 0.1])
    np.testing.assert_allclose(model.tau_from_Theta(u, model.apply_thruster_effectiveness(Theta, 0.5, 0.0)),
                               (model.B_tau(u) * e) @ Theta)
    with pytest.raises(ValueError, match="T2_effectiveness"):
        model.effectiveness_vector(1.0, 1.5)


# ---------------------------------------------------------------- FTMPC in process
def _loop(fault, tolerant=True, info="oracle", stop=6.0, Tm=50.0, horizon=10, dist=EQ38, psi_ref=0.0, x0=0.0):
    law = TubeMPC(MPCSettings(horizon=horizon, Tm=Tm))
    plant = AUVPlantModel(disturbance=dist)
    if x0:
        from fmu_controller.mpc.lateral import steady_surge_speed
        plant.state = np.array([x0, 0.0, 0.0, steady_surge_speed(Tm, TABLE1), 0.0, 0.0])
    ref = psi_ref if callable(psi_ref) else (lambda s: psi_ref)
    return run(Supervisor(law, info, tolerant), plant, stop, Tm, ref, fault), law


def test_ftmpc_turns_90_deg_with_a_dead_T1_and_a_healthy_rudder():
    # case 2's turn (eq. 39) flown from x = 45 m at the steady speed; T1 dies at 0.5 s, before the turn
    ref = lambda s: 0.0 if s[0] <= 55 else -math.pi / 2
    df, law = _loop(Fault(time=0.5, T1_effectiveness=0.0), stop=9.0, Tm=70.0, horizon=20, dist=EQ40,
                    psi_ref=ref, x0=45.0)
    t, e = df["time"].to_numpy(), np.abs(heading_error_deg(df))
    assert df["psi_ref"].iloc[-1] == -math.pi / 2 and df["psi_ref"].iloc[0] == 0.0    # the turn happened
    assert np.all(df["T1"][t >= 0.5] == 0.0) and np.all(df["T1_applied"][t >= 0.51] == 0.0)
    assert np.max(e[t >= 7.0]) < 0.5                 # settled on the new heading with T2 and the rudder
    assert np.abs(df["delta_R_applied"][t >= 0.5]).max() > math.radians(5)   # the rudder did the turning
    assert (df["status"] == 0).all()
    assert "T2+delta_R" in law.modes                 # the dead thruster's mode, built on demand


def test_ftmpc_holds_heading_with_a_dead_T1_and_the_rudder_stuck():
    fault = Fault(time=1.5, rudder_stuck_angle=math.radians(15), T1_effectiveness=0.0)
    ft, _ = _loop(fault, stop=5.0)
    mpc, _ = _loop(fault, tolerant=False, stop=5.0)
    after = ft["time"].to_numpy() >= 3.0
    e_ft, e_mpc = np.abs(heading_error_deg(ft))[after], np.abs(heading_error_deg(mpc))[after]
    assert np.max(e_ft) < 0.2 and np.mean(e_mpc) > 3 * np.mean(e_ft)
    # T2 alone cancels the stuck rudder's moment and the yaw moment of the sway it causes (C(nu) nu):
    # in steady state N = -L2 T2 + N_uud u^2 alpha - (m22 - m11) u v = 0 (eqs. 3, 8, 9)
    u, v = ft["u"].to_numpy()[after], ft["v"].to_numpy()[after]
    m11, m22 = TABLE1.m - TABLE1.X_udot, TABLE1.m - TABLE1.Y_vdot
    N = -TABLE1.L2 * ft["T2_applied"].to_numpy()[after] + TABLE1.N_uud * u ** 2 * fault.rudder_stuck_angle - (m22 - m11) * u * v
    assert abs(np.mean(N)) < 0.05 * abs(np.mean(TABLE1.N_uud * u ** 2 * fault.rudder_stuck_angle))
    assert (ft["status"] == 0).all()


def test_a_lone_T1_against_a_rudder_stuck_at_25_deg_is_reported_not_controllable():
    # at the steady 2.72 m/s a lone T1 would need 80 N to hold a heading (its side force's sway
    # turns a third of its moment back through C(nu)): status 2 from the fault on, not a silent drift
    fault = Fault(time=0.5, rudder_stuck_angle=math.radians(25), T2_effectiveness=0.0)
    df, _ = _loop(fault, stop=1.5, x0=1.0)
    t = df["time"].to_numpy()
    assert (df["status"][t < 0.5] == 0).all()
    assert (df["status"][t >= 0.52] == STATUS_NOT_CONTROLLABLE).all()


def test_nothing_left_reports_status_2_and_commands_nothing():
    fault = Fault(time=1.0, rudder_stuck_angle=math.radians(15), T1_effectiveness=0.0, T2_effectiveness=0.0)
    df, law = _loop(fault, stop=2.0)
    t = df["time"].to_numpy()
    assert (df["status"][t >= 1.0] == STATUS_NOT_CONTROLLABLE).all() and (df["status"][t < 1.0] == 0).all()
    assert (df["T1"][t >= 1.0] == 0).all() and (df["T2"][t >= 1.0] == 0).all()
    assert (df["delta_R_cmd"][t >= 1.0] == fault.rudder_stuck_angle).all()
    assert law.modes["none"].tube is None


def test_known_weak_thruster_scales_its_B_tau_column():
    law = TubeMPC(MPCSettings(horizon=10, Tm=50.0))
    inputs, eff = law.select(FaultState(T1_effectiveness=0.5))
    assert inputs == (0, 1, 3) and eff == (0.5, 1.0, 1.0)
    mode = law.mode(inputs, eff)
    healthy = law.modes["healthy"]
    lin = law.lateral.discretise(np.zeros(3), np.array([0, 0, 50.0, 0]), law.u_op, inputs)
    # the mode's ancillary gain is the DARE gain of B diag(e): the halved thruster asks for more thrust
    B = lin.B * np.array(eff)
    R = law._force_map(law.u_op, inputs, eff)
    R = R.T @ law.R_tau @ R + mode.R_Theta
    K = -np.linalg.solve(B.T @ mode.tube.P @ B + R, B.T @ mode.tube.P @ lin.A)
    np.testing.assert_allclose(mode.tube.K, K, rtol=1e-8)
    assert abs(mode.tube.K[0, 0]) > abs(healthy.tube.K[0, 0])
    assert law.select(FaultState.belief(True, 0.1, (0.0, 1.0))) == ((1,), (1.0,))           # dead T1, stuck rudder
    assert law.select(FaultState.belief(True, 0.1, (0.0, 0.0))) == ((), ())                  # nothing left


def test_oracle_stuck_at_current_latches_the_measured_angle():
    sup = Supervisor(TubeMPC(MPCSettings(horizon=10)), "oracle", True)
    meas = Measurement(0.0, 0, 0, 0.0, 2.5, 0.0, 0.0, 0.123)
    _, known = sup.sample(meas, 0.0, FaultState(rudder_stuck_at_current=True))
    assert known.rudder_stuck and known.rudder_stuck_angle == 0.123
    later = Measurement(0.01, 0, 0, 0.0, 2.5, 0.0, 0.0, 0.2)
    _, known = sup.sample(later, 0.0, FaultState(rudder_stuck_at_current=True))
    assert known.rudder_stuck_angle == 0.123                                      # latched, not re-read


# ---------------------------------------------------------------- through the FMUs and the master
def _case_run(events, controller="ftmpc", stop=3.0, fault_info="oracle"):
    from dataclasses import replace
    case = load_case("case1")
    scenario = parse_scenario({"defaults": {"action": "override"}, "events": events, "end": stop})
    faults, _ = faults_in_events(scenario.events)   # the scenario's faults are the case's fault timeline
    case = replace(case, scenario=scenario, stop_time=stop, faults=FaultTimeline(faults))
    from cosim.engine.system import build_system
    from cosim.fmus.builder import ensure_built
    ensure_built(["AUVPlant", "FTMPC", "Guidance"])
    df = run_system(build_system(case, controller, {"fault_info": fault_info}))
    return df, metrics.controller_metrics(df, metrics.fault_time(case))


def test_master_drives_a_dead_T1_through_the_scenario_and_ftmpc_stops_commanding_it():
    events = [{"time": 1.0, "model": "plant", "variable": "T1_effectiveness", "value": 0.0},
              {"time": 1.0, "model": "controller", "variable": "fault_T1_effectiveness", "value": 0.0}]
    df, m = _case_run(events)
    t = df["time"].to_numpy()
    assert np.all(df["controller.T1"][t >= 1.02] == 0.0)
    # applied forces: tau_N is T2's and the rudder's moment only (eqs. 8, 9)
    u2 = df["plant.u"].to_numpy() ** 2
    N_expected = -TABLE1.L2 * df["controller.T2"].shift(1) + TABLE1.N_uud * u2 * df["plant.delta_R"]
    late = t >= 1.05
    np.testing.assert_allclose(df["plant.tau_N"][late], N_expected[late], atol=1e-9)
    assert m["max_abs_heading_error_after_fault_deg"] < 0.5 and m["controllable"] is True
    assert metrics.fault_time(replace_case_scenario(events)) == 1.0


def replace_case_scenario(events):
    """case 1 with these events for its scenario; the plant faults among them are its fault timeline."""
    from dataclasses import replace
    scenario = parse_scenario({"defaults": {"action": "override"}, "events": events})
    return replace(load_case("case1"), scenario=scenario, faults=FaultTimeline(faults_in_events(scenario.events)[0]))


def test_master_summary_says_not_controllable_when_nothing_is_left():
    events = [{"time": 1.0, "model": "plant", "variable": v, "value": val}
              for v, val in (("rudder_stuck_at_current", True), ("T1_effectiveness", 0.0), ("T2_effectiveness", 0.0))]
    events += [{"time": 1.0, "model": "controller", "variable": v, "value": val}
               for v, val in (("fault_rudder_stuck_at_current", True), ("fault_T1_effectiveness", 0.0),
                              ("fault_T2_effectiveness", 0.0))]
    df, m = _case_run(events, stop=2.0)
    assert m["controllable"] is False
    assert m["not_controllable_samples"] == int(round((2.0 - 1.0) / H))   # every sample after the fault
    assert df["plant.delta_R"].iloc[-1] == df["plant.delta_R"][df["time"] >= 1.0].iloc[0]   # frozen


def test_ftmpc_fmu_state_round_trip_keeps_a_lazily_built_mode():
    from cosim.fmus.builder import ensure_built
    path = ensure_built(["FTMPC"])["FTMPC"]
    cmd = ["T1", "T2", "T3", "delta_R_cmd", "cost", "status"]
    with FmuInstance(path, "controller") as ctrl:
        ctrl.initialize(parameters={"fault_info": "oracle"})
        inputs = [{"u": 2.0, "psi": 0.01 * k, "v": 0.01, "r": 0.001 * k,
                   "fault_T1_effectiveness": 0.0 if k >= 5 else 1.0} for k in range(30)]
        for k in range(10):
            ctrl.set(inputs[k]); ctrl.do_step(k * H, H)
        saved = ctrl.get_state()
        outs = []
        for k in range(10, 30):
            ctrl.set(inputs[k]); ctrl.do_step(k * H, H); outs.append(ctrl.get(cmd))
        ctrl.set_state(saved)
        again = []
        for k in range(10, 30):
            ctrl.set(inputs[k]); ctrl.do_step(k * H, H); again.append(ctrl.get(cmd))
    assert again == outs and all(o["T1"] == 0.0 for o in outs)
