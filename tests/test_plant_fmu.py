"""AUVPlant.fmu through fmpy: accuracy, physics, validation, bad input, FMU state."""
import math

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from auv_model import TABLE1, model
from auv_model.disturbance import EQ38
from cosim.hosting.instance import FmuError, FmuInstance
from tests.isolated import run_isolated

STATE = ["x", "y", "psi", "u", "v", "r"]
DIST = EQ38.parameters()


def d_of_t(t):
    """eq. (38) written out independently of the plant (cosine as a cosine): the oracle's disturbance."""
    return np.array([0.5 * math.sin(0.25 * math.pi * t), 0.3 * math.cos(0.2 * math.pi * t),
                     0.5 * math.sin(0.5 * math.pi * t)])

# (start time, T1, T2, T3, delta_R_cmd, stuck, alpha): exceeds limits and includes a stuck rudder
SCHEDULE = [(0.0, 10.0, -5.0, 60.0, 0.1, False, 0.0),
            (2.0, 80.0, -70.0, 200.0, 0.9, False, 0.0),   # every actuator beyond its limit
            (4.0, -20.0, 30.0, 50.0, -0.2, True, 0.25),   # rudder stuck at 0.25 rad
            (7.0, 5.0, 5.0, -10.0, 0.4, True, -0.3)]
STOP = 10.0


def reference_trajectory(times):
    """solve_ivp (DOP853, tol 1e-12) of eq. (4), saturation and fault written out here."""
    x, out = np.zeros(6), []
    bounds = list(zip(SCHEDULE, SCHEDULE[1:] + [(STOP,) + SCHEDULE[-1][1:]]))
    for (start, T1, T2, T3, dR, stuck, alpha), (end, *_rest) in bounds:
        applied = [min(max(T1, -50), 50), min(max(T2, -50), 50), min(max(T3, 0), 150),
                   alpha if stuck else min(max(dR, -math.pi / 6), math.pi / 6)]
        sol = solve_ivp(lambda t, s: model.state_derivative(s, model.tau_from_Theta(s[3], applied), d_of_t(t)),
                        (start, end), x, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
        out += [sol.sol(t) for t in times if start < t <= end + 1e-12]
        x = sol.y[:, -1]
    return np.array(out)


def run_plant(fmu, h, stop=STOP, parameters=None, schedule=SCHEDULE):
    times, states = [], []
    with FmuInstance(fmu, "plant") as p:
        p.initialize(parameters=parameters)
        n = int(round(stop / h))
        for k in range(n):
            t = k * h
            row = [s for s in schedule if s[0] <= t + 1e-12][-1]
            p.set(dict(zip(["T1", "T2", "T3", "delta_R_cmd", "rudder_stuck", "rudder_stuck_angle"], row[1:])))
            p.do_step(t, h)
            times.append((k + 1) * h)
            states.append([p.get(STATE)[s] for s in STATE])
    return np.array(times), np.array(states)


@pytest.mark.parametrize("h", [0.01, 0.05, 0.25])
def test_plant_matches_tight_tolerance_reference(plant_fmu, h):
    times, states = run_plant(plant_fmu, h, parameters=DIST)
    ref = reference_trajectory(list(times))
    assert np.max(np.abs(states - ref)) < 1e-6


def test_steady_surge_speed_is_root_of_damping_balance(plant_fmu):
    T3 = 50.0
    # T3 = -(X_u + X_|u|u u) u  ->  -X_|u|u u^2 - X_u u - T3 = 0
    a, b, c = -TABLE1.X_uu, -TABLE1.X_u, -T3
    u_root = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    _, states = run_plant(plant_fmu, 0.1, stop=30.0, schedule=[(0.0, 0.0, 0.0, T3, 0.0, False, 0.0)])
    assert states[-1, 3] == pytest.approx(u_root, rel=1e-6)
    np.testing.assert_allclose(states[-1, [1, 2, 4, 5]], 0.0, atol=1e-12)


def test_zero_input_from_rest_stays_at_rest(plant_fmu):
    _, states = run_plant(plant_fmu, 0.1, stop=5.0, schedule=[(0.0, 0.0, 0.0, 0.0, 0.0, False, 0.0)])
    assert np.all(states == 0.0)


def test_applied_forces_follow_saturation_and_fault(plant_fmu):
    with FmuInstance(plant_fmu, "plant") as p:
        p.initialize()
        p.set({"T1": 20.0, "T2": -20.0, "T3": 0.0, "delta_R_cmd": 0.0})
        p.do_step(0.0, 0.01)
        out = p.get(["tau_X", "tau_Y", "tau_N", "delta_R"])
        assert out["tau_Y"] == 0.0 and out["tau_N"] == pytest.approx(TABLE1.L1 * 20 + TABLE1.L2 * 20)
        p.set({"T1": 80.0, "T2": 0.0, "T3": 400.0, "delta_R_cmd": 0.3, "rudder_stuck": True,
               "rudder_stuck_angle": -0.2})
        p.do_step(0.01, 0.01)
        out = p.get(["tau_X", "tau_Y", "tau_N", "delta_R", "u"])
        u2 = out["u"] ** 2
        assert out["delta_R"] == -0.2
        assert out["tau_X"] == pytest.approx(150.0 + TABLE1.X_uud * u2 * -0.2)
        assert out["tau_Y"] == pytest.approx(50.0 + TABLE1.Y_uud * u2 * -0.2)
        assert out["tau_N"] == pytest.approx(TABLE1.L1 * 50.0 + TABLE1.N_uud * u2 * -0.2)


def test_validation_is_clean_and_units_declared(plant_fmu):
    assert validate_fmu(str(plant_fmu)) == []
    with FmuInstance(plant_fmu, "plant") as p:
        units = {v.name: v.unit for v in p.md.modelVariables}
        descriptions = {v.name: v.description for v in p.md.modelVariables}
        assert float(p.md.defaultExperiment.stepSize) == 0.01
    assert units["T1"] == "N" and units["d_N"] == "N.m" and units["psi"] == "rad"
    assert units["u"] == "m/s" and units["r"] == "rad/s" and units["tau_N"] == "N.m"
    assert all(descriptions.values())


def test_nonfinite_input_refuses_step_and_keeps_state(plant_fmu):
    with FmuInstance(plant_fmu, "plant") as p:
        p.initialize()
        p.set({"T3": 50.0})
        p.do_step(0.0, 0.1)
        before = p.get(STATE)
        p.set({"T1": float("inf")})
        with pytest.raises(FmuError, match="T1"):
            p.do_step(0.1, 0.1)
        assert p.get(STATE) == before
        p.set({"T1": 0.0})
        p.do_step(0.1, 0.1)  # the host fixed its input: stepping goes on
        assert p.get(["x"])["x"] > before["x"]


def test_nonfinite_parameter_fails_initialisation_with_its_name(plant_fmu):
    with FmuInstance(plant_fmu, "plant") as p:
        with pytest.raises(FmuError, match="exitInitializationMode"):
            p.initialize(parameters={"N_r": float("nan")})
        assert any("N_r" in m.message and m.status == "ERROR" for m in p.messages)   # fmi2Error, not Fatal


def test_stuck_angle_beyond_rudder_limit_is_an_error_not_clipped(plant_fmu):
    with FmuInstance(plant_fmu, "plant") as p:
        p.initialize()
        p.set({"rudder_stuck": True, "rudder_stuck_angle": 0.6})
        with pytest.raises(FmuError, match="rudder_stuck_angle"):
            p.do_step(0.0, 0.01)


def test_fmu_state_round_trip_gives_identical_outputs(plant_fmu):
    names = STATE + ["delta_R", "tau_X", "tau_Y", "tau_N"]
    with FmuInstance(plant_fmu, "plant") as p:
        p.initialize(parameters=DIST)
        p.set({"T1": 10.0, "T3": 60.0, "delta_R_cmd": 0.2})
        for k in range(10):
            p.do_step(k * 0.01, 0.01)
        saved = p.get_state()
        for k in range(10, 30):
            p.do_step(k * 0.01, 0.01)
        first = p.get(names)
        p.set_state(saved)
        for k in range(10, 30):
            p.do_step(k * 0.01, 0.01)
        assert p.get(names) == first
        p.free_state(saved)


def test_bundled_plant_runs_where_the_project_is_not_installed(plant_fmu):
    result = run_isolated(f"""
        from fmpy import simulate_fmu
        res = simulate_fmu({str(plant_fmu)!r}, stop_time=1.0, output_interval=0.01,
                           start_values={{"T3": 50.0}}, input=None, output=["u"])
        print("u_end", res["u"][-1])
    """)
    assert result.returncode == 0, result.stderr
    assert "u_end" in result.stdout and float(result.stdout.split()[-1]) > 0.5


def test_missing_numpy_fails_instantiation_naming_the_package(plant_fmu):
    result = run_isolated(f"""
        import fmpy, importlib.abc
        from fmpy import read_model_description, extract
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description({str(plant_fmu)!r})
        unzip = extract({str(plant_fmu)!r})
        for name in [m for m in sys.modules if m == "numpy" or m.startswith("numpy.")]:
            del sys.modules[name]
        class NoNumpy(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == "numpy" or name.startswith("numpy."):
                    raise ImportError("numpy hidden for this test")
        sys.meta_path.insert(0, NoNumpy())
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="AUVPlant", instanceName="p")
        try:
            slave.instantiate(loggingOn=True)
            print("INSTANTIATED")
        except Exception as exc:
            print("FAILED", exc)
    """)
    assert result.returncode == 0, result.stderr
    assert "FAILED" in result.stdout
    assert "numpy" in (result.stdout + result.stderr)


def test_compiled_plant_step_equals_numpy_rk4_under_every_fault():
    """AUVPlantModel.advance (one compiled call) against latch / applied_actuators / numpy RK4 in turn."""
    from fmu_common.faults import FaultState
    from fmu_plant.plant import AUVPlantModel

    dist = EQ38
    fast, slow = AUVPlantModel(disturbance=dist), AUVPlantModel(disturbance=dist, compiled=False)
    rng = np.random.default_rng(3)
    t = 0.0
    for k in range(240):
        cmd = np.append(rng.uniform(-120.0, 220.0, 3), rng.uniform(-1.0, 1.0))  # often beyond the limits
        d_held = rng.normal(0.0, 1.0, 3)
        fault = FaultState(rudder_stuck=(k // 40) % 3 == 1, rudder_stuck_angle=-0.3,
                           rudder_stuck_at_current=(k // 60) % 2 == 1,
                           T1_effectiveness=rng.uniform(0.0, 1.0), T2_effectiveness=0.0 if k > 180 else 1.0)
        h = 0.25 if k % 40 == 39 else (0.01, 0.05, 0.003)[k % 3]  # 0.25 s: 250 sub-steps, in blocks
        Theta_fast = fast.advance(t, h, cmd, d_held, fault)
        Theta_slow = slow.advance(t, h, cmd, d_held, fault)
        assert np.array_equal(Theta_fast, Theta_slow)
        np.testing.assert_allclose(fast.state, slow.state, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast.tau_applied(Theta_fast), slow.tau_applied(Theta_slow), rtol=1e-12, atol=1e-12)
        assert fast.rudder_latched == slow.rudder_latched
        t += h


def test_plant_effectiveness_and_stuck_at_current_match_tight_tolerance_reference(plant_fmu):
    """T1 at half effectiveness, then the rudder frozen at the angle it had: FMU vs DOP853 (tol 1e-12)."""
    h, stop = 0.05, 6.0
    phases = [(0.0, 1.0, False, 0.3), (2.0, 0.5, False, 0.3), (4.0, 0.5, True, -0.4)]  # (start, e1, at_current, cmd)
    states = []
    with FmuInstance(plant_fmu, "plant") as p:
        p.initialize(parameters=DIST)
        for k in range(int(round(stop / h))):
            start, e1, at_current, dR = [ph for ph in phases if ph[0] <= k * h + 1e-12][-1]
            p.set({"T1": 30.0, "T2": -10.0, "T3": 80.0, "delta_R_cmd": dR, "T1_effectiveness": e1,
                   "rudder_stuck_at_current": at_current})
            p.do_step(k * h, h)
            states.append([p.get(STATE)[s] for s in STATE])
    applied = {0.0: [30.0, -10.0, 80.0, 0.3], 2.0: [15.0, -10.0, 80.0, 0.3], 4.0: [15.0, -10.0, 80.0, 0.3]}
    x, ref = np.zeros(6), []
    times = [(k + 1) * h for k in range(len(states))]
    for (start, *_), end in zip(phases, [2.0, 4.0, stop]):
        Theta = applied[start]  # from 4 s the rudder stays at the 0.3 rad it had, whatever the command
        sol = solve_ivp(lambda t, s: model.state_derivative(s, model.tau_from_Theta(s[3], Theta), d_of_t(t)),
                        (start, end), x, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
        ref += [sol.sol(t) for t in times if start < t <= end + 1e-12]
        x = sol.y[:, -1]
    assert np.max(np.abs(np.array(states) - np.array(ref))) < 1e-6


def test_floor_slave_has_the_plants_inputs_and_outputs():
    """The benchmark's do-nothing slave declares AUVPlant's inputs and outputs: names, types, start values."""
    import importlib.util
    from pathlib import Path

    from pythonfmu import Fmi2Causality

    from fmu_plant.auv_plant_slave import AUVPlant

    path = Path(__file__).resolve().parent.parent / "cosim" / "studies" / "speed" / "floor_slave.py"
    spec = importlib.util.spec_from_file_location("floor_slave", path)
    floor_slave = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(floor_slave)

    def ports(slave):
        return sorted((v.name, type(v).__name__, v.causality.name, v.start) for v in slave.vars.values()
                      if v.causality in (Fmi2Causality.input, Fmi2Causality.output))
    kw = dict(instance_name="i", resources="", visible=False)
    assert ports(floor_slave.PlantFloor(**kw)) == ports(AUVPlant(**kw))


def test_a_copied_plant_steps_like_the_original():
    """deepcopy and pickle drop the compiled functions (raw buffers) and rebuild them: same numbers."""
    import copy
    import pickle

    from fmu_plant.plant import AUVPlantModel

    plant = AUVPlantModel()
    plant.advance(0.0, 0.01, [10.0, -5.0, 60.0, 0.1], (0.0, 0.0, 0.0))
    copies = [copy.deepcopy(plant), pickle.loads(pickle.dumps(plant))]
    for k in range(1, 20):
        for p in [plant] + copies:
            p.advance(k * 0.01, 0.01, [10.0, -5.0, 60.0, 0.1], (0.1, 0.0, 0.0))
    for p in copies:
        assert np.array_equal(p.state, plant.state)
