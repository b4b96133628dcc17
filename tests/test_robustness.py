"""Property-based robustness of the four FMUs (hypothesis): random sequences of set / step / get /
save / restore with valid, boundary and bad values, on the built FMUs through FMPy.

Invariants: the process never crashes; a step answered OK never leaves a NaN or Inf in an output,
nor an output outside its declared range (and a controller's rudder command inside the rudder
range); a step with a non-finite or absurd input is refused; once every input is valid again the
next step is accepted (no latching on bad input); a restored state steps like the original.

Profiles (``HYPOTHESIS_PROFILE``): ``ci`` (default, well under a minute for all four FMUs) and
``long`` (``HYPOTHESIS_PROFILE=long pytest tests/test_robustness.py``: 20 times more examples).
"""
from __future__ import annotations

import math
import os

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from cosim.hosting.instance import FmuError, FmuInstance  # noqa: E402
settings.register_profile("ci", max_examples=25, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.register_profile("long", max_examples=500, deadline=None,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

RUDDER_MAX = math.pi / 6
# realistic magnitudes by unit: values drawn inside them must be accepted
TYPICAL = {"m": 1e3, "m/s": 5.0, "rad/s": 2.0, "rad": 10.0, "N": 200.0, "N.m": 50.0, "1": 1.0}
BAD = [math.nan, math.inf, -math.inf, 1e300, -1e300]
# inputs a controller reads only in oracle mode (finite-only checks there)
ORACLE = {"fault_rudder_stuck_angle", "fault_T1_effectiveness", "fault_T2_effectiveness"}


class Harness:
    """One instance per FMU for the whole test; every example starts from the saved initial state."""

    def __init__(self, path, name):
        self.f = FmuInstance(path, name)
        self.f.initialize()
        self.initial = self.f.get_state()
        md = self.f.md.modelVariables
        self.inputs = [v for v in md if v.causality == "input" and v.type == "Real"]
        self.outputs = [v for v in md if v.causality == "output" and v.type == "Real"]
        self.name = name

    def valid(self, v, draw):
        lo = float(v.min) if v.min is not None else -TYPICAL.get(v.unit, 1.0)
        hi = float(v.max) if v.max is not None else TYPICAL.get(v.unit, 1.0)
        return draw(st.sampled_from([lo, hi, 0.0]) | st.floats(lo, hi, allow_nan=False))

    def check_outputs(self):
        values = self.f.get([v.name for v in self.outputs])
        for v in self.outputs:
            value = values[v.name]
            assert math.isfinite(value), f"{self.name}: output {v.name} = {value} after an OK step"
            if v.min is not None:
                assert value >= float(v.min), (v.name, value)
            if v.max is not None:
                assert value <= float(v.max), (v.name, value)
        if "delta_R_cmd" in values:
            assert abs(values["delta_R_cmd"]) <= RUDDER_MAX + 1e-12, values
        if "delta_R" in values:
            assert abs(values["delta_R"]) <= RUDDER_MAX + 1e-12, values


@pytest.fixture(scope="module")
def harnesses(fmus):
    made = {name: Harness(fmus[name], name) for name in FMUS if name in fmus}   # the native FMUs need a C compiler
    yield made
    for h in made.values():
        h.f.close()


OPS = st.lists(st.sampled_from(["valid", "boundary", "bad", "step", "step", "save", "restore"]),
               min_size=1, max_size=12)


FMUS = ("AUVPlant", "FTMPC", "BFTC", "Guidance", "AUVPlantNative", "GuidanceNative")


@pytest.mark.parametrize("name", FMUS)
@given(data=st.data(), ops=OPS)
def test_random_sequences_never_crash_never_return_nan_and_recover(harnesses, name, data, ops):
    if name not in harnesses:
        pytest.skip(f"{name}.fmu was not built (no C compiler)")
    h = harnesses[name]
    f = h.f
    f.set_state(h.initial)
    valid = {v.name: 0.0 if v.name not in ("fault_T1_effectiveness", "fault_T2_effectiveness", "T1_effectiveness",
                                           "T2_effectiveness") else 1.0 for v in h.inputs}
    if name in ("FTMPC", "BFTC"):
        valid["u"] = 2.0
    f.set(valid)
    bad: set[str] = set()
    saved = None
    t = 0.0
    for op in ops:
        if op in ("valid", "boundary", "bad"):
            v = data.draw(st.sampled_from(h.inputs))
            if op == "bad" and not (name in ("FTMPC", "BFTC") and v.name in ORACLE):
                value = data.draw(st.sampled_from(BAD))
                bad.add(v.name)
            elif op == "boundary" and v.name != "delta_R_meas":
                lo = float(v.min) if v.min is not None else -TYPICAL.get(v.unit, 1.0)
                hi = float(v.max) if v.max is not None else TYPICAL.get(v.unit, 1.0)
                value = data.draw(st.sampled_from([lo, hi]))
                valid[v.name] = value
                bad.discard(v.name)
            else:
                value = h.valid(v, data.draw)
                valid[v.name] = value
                bad.discard(v.name)
            f.set({v.name: value})
        elif op == "step":
            try:
                f.do_step(t, 0.01)
                ok = True
            except FmuError:
                ok = False
            if bad:
                assert not ok, f"{name}: a step with bad inputs {sorted(bad)} was accepted"
                f.set(valid)                         # the bad input goes away ...
                bad.clear()
                f.do_step(t, 0.01)                   # ... and the FMU steps normally again
            else:
                assert ok, f"{name}: a step with valid inputs {valid} was refused: {f.messages[-1:]}"
            h.check_outputs()
            t += 0.01
        elif op == "save" and not bad:
            if saved is not None:
                f.free_state(saved[0])
            saved = (f.get_state(), t, dict(valid))
        elif op == "restore" and saved is not None:
            f.set_state(saved[0])
            t, valid = saved[1], dict(saved[2])
            f.set(valid)
            bad.clear()
            f.do_step(t, 0.01)
            h.check_outputs()
            t += 0.01
    if saved is not None:
        f.free_state(saved[0])
