"""Issue 13, FMUs: every bad input or parameter is refused with a status and a reason, never used,
and the FMU steps normally again once the input is valid. Each test runs the built FMUs (FMPy)
just inside and just outside the boundary it is about."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from cosim.hosting.instance import FmuError, FmuInstance
ROOT = Path(__file__).resolve().parent.parent
CMD = ["T1", "T2", "T3", "delta_R_cmd"]
RUDDER_MAX = math.pi / 6


def _init_fails(path, parameters, name="fmu"):
    """(status error text, messages) of an initialisation that must fail."""
    with FmuInstance(path, name) as f:
        with pytest.raises(FmuError, match="exitInitializationMode") as info:
            f.initialize(parameters=parameters)
        messages = [m.message for m in f.messages if m.status in ("ERROR", "FATAL")]
        with pytest.raises(FmuError, match="instance failed earlier"):   # and nothing runs afterwards
            f.do_step(0.0, 0.01)
        return str(info.value), messages


def _init_ok(path, parameters, name="fmu"):
    with FmuInstance(path, name) as f:
        f.initialize(parameters=parameters)
        f.do_step(0.0, 0.01)


# ------------------------------------------------------------------ FTMPC Tm outside its declared range
@pytest.mark.parametrize("Tm", [225.0, -0.5, 150.0 + 1e-9])
def test_ftmpc_refuses_Tm_outside_its_declared_range(fmus, Tm):
    _, messages = _init_fails(fmus["FTMPC"], {"Tm": Tm})
    assert any(f"Tm = {Tm!r} is outside its range [0.0, 150.0] N" in m for m in messages), messages


@pytest.mark.parametrize("Tm", [0.0, 150.0])
def test_ftmpc_accepts_Tm_at_the_ends_of_its_range(fmus, Tm):
    _init_ok(fmus["FTMPC"], {"Tm": Tm})


def test_model_description_declares_the_ranges_a_master_needs(fmus):
    for name in ("FTMPC", "BFTC"):
        md = {v.name: v for v in read_model_description(str(fmus[name])).modelVariables}
        assert (float(md["Tm"].min), float(md["Tm"].max)) == (0.0, 150.0)
        assert int(md["horizon"].min) == 1
    md = {v.name: v for v in read_model_description(str(fmus["FTMPC"])).modelVariables}
    assert float(md["q_psi"].max) == 1e12


@pytest.mark.parametrize("horizon, ok", [(0, False), (1, True)])
def test_ftmpc_horizon_boundary(fmus, horizon, ok):
    if ok:
        _init_ok(fmus["FTMPC"], {"horizon": horizon, "moves": 1})
    else:
        _, messages = _init_fails(fmus["FTMPC"], {"horizon": horizon})
        assert any("horizon = 0 is outside its range [1, 1000]" in m for m in messages), messages


# ------------------------------------------------------------------ initialisation failure: the real reason
@pytest.mark.parametrize("parameters, reason", [
    ({"q_psi": 1e300}, "q_psi = 1e+300 is outside its range"),
    ({"Tm": -75.0}, "Tm = -75.0 is outside its range [0.0, 150.0] N"),
])
def test_ftmpc_initialisation_failure_says_why(fmus, parameters, reason):
    error, messages = _init_fails(fmus["FTMPC"], parameters)
    assert any(reason in m for m in messages), messages
    assert not any("NoneType" in m for m in messages), messages


def test_exit_initialization_mode_returns_a_failure_status(fmus):
    """With FMPy alone: the status of fmi2ExitInitializationMode itself, not OK then Discard."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    path = str(fmus["FTMPC"])
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="FTMPC", instanceName="c")
    fmu.instantiate(loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([vr["Tm"]], [225.0])
    fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as info:
        fmu.exitInitializationMode()
    assert info.value.status > 0     # fmi2Fatal: the only failure status pythonfmu 0.7 lets Python give
    assert fmu.getReal([vr["T3"]]) == [0.0]   # the instance still answers, and Tm = 225 was never used
    fmu.freeInstance()


# ------------------------------------------------------------------ plant: absurd initial speed
def test_plant_refuses_u0_1e300_and_returns_no_nan(plant_fmu):
    with FmuInstance(plant_fmu, "plant") as p:
        with pytest.raises(FmuError, match="exitInitializationMode"):
            p.initialize(parameters={"u0": 1e300})
        assert any("u0 = 1e+300 is beyond its plausibility limit" in m.message for m in p.messages)
        assert all(math.isfinite(v) for v in p.get(["tau_X", "tau_Y", "tau_N", "u"]).values())


def test_plant_accepts_u0_at_its_plausibility_limit(plant_fmu):
    with FmuInstance(plant_fmu, "plant") as p:
        p.initialize(parameters={"u0": 100.0})
        assert all(math.isfinite(v) for v in p.get(["tau_X", "tau_Y", "tau_N"]).values())


# ------------------------------------------------------------------ BFTC recovers after a bad speed
def test_bftc_refuses_a_1e300_speed_then_steps_normally(fmus):
    with FmuInstance(fmus["BFTC"], "bftc") as c, FmuInstance(fmus["BFTC"], "reference") as ref:
        c.initialize(inputs={"u": 2.0}); ref.initialize(inputs={"u": 2.0})
        c.set({"u": 1e300})
        with pytest.raises(FmuError, match="u = 1e\\+300 is beyond its plausibility limit"):
            c.do_step(0.0, 0.01)
        for k in range(5):
            for f in (c, ref):
                f.set({"u": 2.0, "psi": 0.01 * k}); f.do_step(0.01 * k, 0.01)
        assert c.get(CMD) == ref.get(CMD)   # the refused step left no trace


# ------------------------------------------------------------------ plant disturbance inputs
@pytest.mark.parametrize("channel", ["d_X", "d_Y", "d_N"])
def test_plant_refuses_a_1e300_disturbance_then_steps_normally(plant_fmu, channel):
    with FmuInstance(plant_fmu, "plant") as p, FmuInstance(plant_fmu, "reference") as ref:
        p.initialize(); ref.initialize()
        p.set({channel: 1e300})
        with pytest.raises(FmuError, match=f"{channel} = 1e\\+300 is beyond"):
            p.do_step(0.0, 0.01)
        p.set({channel: 1e5})                   # at the limit: accepted
        p.do_step(0.0, 0.01)
        ref.set({channel: 1e5}); ref.do_step(0.0, 0.01)
        for f in (p, ref):
            f.set({channel: 0.0, "T3": 50.0}); f.do_step(0.01, 0.01)
        assert p.get(["x", "u", "r"]) == ref.get(["x", "u", "r"])


# ------------------------------------------------------------------ guidance: absurd positions
@pytest.mark.parametrize("inputs", [{"x": 1e300}, {"y": -1e300}, {"x": 2e6}])
def test_guidance_refuses_absurd_positions_and_never_outputs_them(fmus, inputs):
    with FmuInstance(fmus["Guidance"], "g") as g:
        g.initialize(parameters={"mode": "heading"})
        g.set(inputs)
        with pytest.raises(FmuError, match="beyond its plausibility limit"):
            g.do_step(0.0, 0.01)
        out = g.get(["psi_ref", "x_ref", "y_ref", "position_error"])
        assert all(abs(v) < 1e6 for v in out.values()), out
        g.set({"x": 10.0, "y": 1.0}); g.do_step(0.01, 0.01)
        assert g.get(["position_error"])["position_error"] == pytest.approx(1.0)


def test_guidance_refuses_an_absurd_parameter(fmus):
    _, messages = _init_fails(fmus["Guidance"], {"mode": "heading", "x_switch": 1e300})
    assert any("x_switch = 1e+300" in m for m in messages), messages


# ------------------------------------------------------------------ a measured rudder angle out of range
@pytest.mark.parametrize("controller", ["FTMPC", "BFTC"])
@pytest.mark.parametrize("angle", [1.0, 10.0, 1e6, -1.0])
def test_rudder_measurement_outside_the_range_is_a_sensor_fault_not_a_command(fmus, controller, angle):
    with FmuInstance(fmus[controller], "c") as c:
        c.initialize(inputs={"u": 2.0})
        for k in range(10):                     # persistence 3: the old code declared a stuck rudder here
            c.set({"u": 2.0, "delta_R_meas": angle}); c.do_step(0.01 * k, 0.01)
            out = c.get(CMD + ["rudder_sensor_fault", "fault_detected"])
            assert out["rudder_sensor_fault"] is True
            assert out["fault_detected"] is False
            assert abs(out["delta_R_cmd"]) <= RUDDER_MAX
        assert any("rudder sensor fault" in m.message and m.status == "WARNING" for m in c.messages)
        c.set({"delta_R_meas": 0.0}); c.do_step(0.1, 0.01)
        assert c.get(["rudder_sensor_fault"])["rudder_sensor_fault"] is False


@pytest.mark.parametrize("controller", ["FTMPC", "BFTC"])
def test_rudder_measurement_at_the_rudder_limit_is_valid(fmus, controller):
    with FmuInstance(fmus[controller], "c") as c:
        c.initialize(inputs={"u": 2.0})
        c.set({"u": 2.0, "delta_R_meas": RUDDER_MAX}); c.do_step(0.0, 0.01)
        assert c.get(["rudder_sensor_fault"])["rudder_sensor_fault"] is False


@pytest.mark.parametrize("controller", ["FTMPC", "BFTC"])
def test_a_noisy_rudder_sensor_reads_beyond_the_limit_without_a_sensor_fault(fmus, controller):
    """A rudder held at its limit, read by a sensor with a bias, a resolution and white noise, reads up to
    |bias| + quantum + 6 sigma beyond it: still a valid reading; beyond that band it is a sensor fault."""
    bias, quantum, noise = math.radians(0.2), math.radians(0.05), math.radians(0.1)
    band = bias + quantum + 6.0 * noise
    for excess, fault in ((0.99 * band, False), (1.01 * band, True)):
        with FmuInstance(fmus[controller], "c") as c:
            c.initialize(parameters={"rudder_bias": bias, "rudder_quantum": quantum, "rudder_noise": noise},
                         inputs={"u": 2.0})
            c.set({"u": 2.0, "delta_R_meas": RUDDER_MAX + excess}); c.do_step(0.0, 0.01)
            assert c.get(["rudder_sensor_fault"])["rudder_sensor_fault"] is fault, excess


def test_rudder_measurement_beyond_the_plausibility_limit_is_refused(fmus):
    with FmuInstance(fmus["FTMPC"], "c") as c:
        c.initialize(inputs={"u": 2.0})
        c.set({"delta_R_meas": 1e7})
        with pytest.raises(FmuError, match="delta_R_meas = 10000000.0 is beyond"):
            c.do_step(0.0, 0.01)


# ------------------------------------------------------------------ truthful capability flags
def test_capability_flags_match_what_works(fmus):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    for name, path in fmus.items():
        if name not in ("AUVPlant", "FTMPC", "BFTC", "Guidance"):
            continue
        md = read_model_description(str(path))
        cs = md.coSimulation
        assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate, name
        assert cs.canHandleVariableCommunicationStepSize and not cs.canInterpolateInputs, name
        assert not cs.canBeInstantiatedOnlyOncePerProcess and not cs.providesDirectionalDerivative, name
        outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"
                and v.name != "solve_time"]
        d = extract(str(path))
        a = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=cs.modelIdentifier, instanceName="a")
        a.instantiate(); a.setupExperiment(startTime=0.0); a.enterInitializationMode(); a.exitInitializationMode()
        b = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=cs.modelIdentifier, instanceName="b")
        b.instantiate()                          # a second instance in the same process
        b.setupExperiment(startTime=0.0); b.enterInitializationMode(); b.exitInitializationMode()
        drive = next(v.valueReference for v in md.modelVariables if v.causality == "input" and v.type == "Real"
                     and v.name in ("u", "x", "T3"))   # an input (the plant's u is an output)
        a.setReal([drive], [2.0]); a.doStep(0.0, 0.01)
        a.setReal([drive], [2.0]); a.doStep(0.01, 0.02)          # a different step size
        blob = a.serializeFMUstate(a.getFMUstate())
        a.setReal([drive], [2.5]); a.doStep(0.03, 0.01)
        expected = a.getReal(outs)
        b.setFMUstate(b.deSerializeFMUstate(blob))               # into another instance, by bytes
        b.setReal([drive], [2.5]); b.doStep(0.03, 0.01)
        assert b.getReal(outs) == expected, name
        a.terminate(); a.freeInstance(); b.terminate(); b.fmi2FreeInstance(b.component)


# ------------------------------------------------------------------ no growth per instance
GROWTH = r'''
import gc, sys
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path); d = extract(path)
fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="a")
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096
def cycle():
    fmu.instantiate(); fmu.setupExperiment(startTime=0.0); fmu.enterInitializationMode()
    fmu.fmi2FreeInstance(fmu.component)
for _ in range(2000):      # warm-up: RSS rises by a bounded 0.3-0.6 MB (allocator arenas, BFTC most) and levels off
    cycle()
gc.collect(); before = rss(); paths = len(sys.path)
for _ in range(2000):
    cycle()
gc.collect()
print(rss() - before, len(sys.path) - paths)
'''


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/statm")
@pytest.mark.parametrize("name", ["AUVPlant", "FTMPC", "BFTC", "Guidance", "AUVPlantNative", "GuidanceNative"])
def test_instantiate_free_cycles_grow_the_host_by_less_than_a_tenth_of_a_kB_each(fmus, name):
    if name not in fmus:
        pytest.skip(f"{name}.fmu was not built (no C compiler)")
    result = subprocess.run([sys.executable, "-c", GROWTH, str(fmus[name])], capture_output=True, text=True,
                            timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    growth, paths = (int(v) for v in result.stdout.split())
    assert paths == 0                          # the resources folder is on sys.path once
    assert growth < 2000 * 100, f"{name}: {growth / 2000:.0f} B per cycle"    # < 0.1 kB per cycle
