"""GuidanceNative.fmu (issue 30): the guidance in C with no Python in it, against Guidance.fmu.

Agreement is asserted bit for bit on every output after initialisation and after every step: in each
case's closed loop (the master with GuidanceNative in the guidance's place), on random positions in
every mode and on each mode's boundaries (the switch of eq. 39 exactly at x_switch, the corner's tie,
a leg's end, the acceptance radius, past the last waypoint); the refusals word for word; the win64 DLL
under Wine in the example C host against the linux64 library.
"""
from __future__ import annotations

import math
import os
import random
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.fmus import native
from cosim.fmus.builder import ensure_built
from cosim.hosting.instance import FmuError, FmuInstance
from cosim.studies.speed.c_host_speed import HOST_SOURCE, host_input
from test_native_plant import _case_with, _wine_or_skip, assert_twin_description

ROOT = Path(__file__).resolve().parent.parent
OUTPUTS = ["psi_ref", "x_ref", "y_ref", "position_error"]
INPUTS = ["x", "y", "psi"]
CASES = {"case1": 10.0, "case2": 25.0, "case2_los": 25.0, "case3": 40.0}
"""each case's closed loop up to past its guidance's switches: eq. (39)'s at about 17.6 s, case 3's corners"""


@pytest.fixture(scope="module")
def native_guidance():
    if native.c_compiler() is None:
        pytest.skip("no C compiler: GuidanceNative.fmu cannot be built")
    return ensure_built(["GuidanceNative"])["GuidanceNative"]


def run(path, parameters: dict, positions) -> np.ndarray:
    """The outputs after initialisation (at the first position) and after a step at each position."""
    with FmuInstance(path, "guidance") as f:
        x, y = positions[0]
        f.initialize(parameters=parameters, inputs={"x": x, "y": y})
        read = f.reader(OUTPUTS)
        out = [read()]
        for k, (x, y) in enumerate(positions):
            f.set({"x": x, "y": y, "psi": 0.1 * k})
            f.do_step(0.01 * k, 0.01)
            out.append(read())
    return np.array(out, dtype=float)


BIT_IDENTICAL = sys.version_info[:2] == (3, 11)
"""guidance.c computes math.hypot as CPython 3.11 does (3.12 changed its rounding steps): bit for bit there, 1e-12
(one ulp of a distance) with another Python"""


def same(a, b, tolerance: float = 1e-12) -> bool:
    """Bit for bit (with Python 3.11), else within ``tolerance``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and (np.array_equal(a, b) or (not BIT_IDENTICAL and np.max(np.abs(a - b)) <= tolerance))


def assert_same(native_fmu, python_fmu, parameters, positions) -> np.ndarray:
    a, b = run(native_fmu, parameters, positions), run(python_fmu, parameters, positions)
    assert same(a, b), {n: float(np.max(np.abs(a[:, i] - b[:, i]))) for i, n in enumerate(OUTPUTS)}
    return a


# ------------------------------------------------------------------ the model description
def test_model_description_is_guidances_with_its_own_identifier_and_sources(native_guidance, guidance_fmu):
    a, b = assert_twin_description(native_guidance, guidance_fmu, "GuidanceNative")
    assert len(a.modelVariables) == len(b.modelVariables) and len(a.outputs) == len(b.outputs)   # all of them
    assert {v.name: v.type for v in a.modelVariables if v.type == "String"} == {"mode": "String", "waypoints": "String"}
    assert "guidance.c" in a.buildConfigurations[0].sourceFileSets[0].sourceFiles
    if native.mingw_compiler() is not None:
        assert "binaries/win64/GuidanceNative.dll" in zipfile.ZipFile(native_guidance).namelist()


def test_fmpy_validation_is_clean(native_guidance):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(native_guidance)) == []


# ------------------------------------------------------------------ agreement with Guidance.fmu
@pytest.mark.slow
@pytest.mark.parametrize("case_name", list(CASES))
def test_each_cases_closed_loop_with_the_native_guidance_is_bit_identical(native_guidance, fmus, case_name):
    """FTMPC with oracle fault information: every column of the run (plant, guidance, controller but its
    clocks) equal to the run with Guidance.fmu, every step."""
    a, b = (_case_with(fmu, case_name, CASES[case_name], "guidance") for fmu in ("GuidanceNative", "Guidance"))
    assert sorted(c for c in a.columns if c.startswith("guidance.")) == sorted(f"guidance.{n}" for n in OUTPUTS)
    clocks = [c for c in a.columns if c.endswith(("solve_time", "iteration_time", "step_time"))]
    different = [c for c in a.columns if c not in clocks and not same(a[c].to_numpy(), b[c].to_numpy(), 1e-9)]
    assert not different, different
    psi_ref = a["guidance.psi_ref"].to_numpy()
    if case_name != "case1":
        assert np.ptp(psi_ref) > 1.0                 # the run reached the switch / the corners


def test_a_case_file_can_choose_the_native_guidance(native_guidance, fmus, tmp_path):
    """Validated as the master validates a case (ports, units, the required inputs x and y connected)."""
    from cosim.config.case import load_case
    from cosim.engine.system import build_system
    text = (ROOT / "cosim" / "cases" / "case3.toml").read_text()
    assert text.count('fmu = "Guidance"') == 1
    (tmp_path / "native.toml").write_text(text.replace('fmu = "Guidance"', 'fmu = "GuidanceNative"'))
    system = build_system(load_case(tmp_path / "native.toml"), "bftc")
    assert Path(system.fmu("guidance").fmu).name == "GuidanceNative.fmu"


def _random_positions(seed: int, n: int = 400, box=(-80.0, 120.0, -120.0, 40.0)):
    rng = random.Random(seed)
    return [(rng.uniform(box[0], box[1]), rng.uniform(box[2], box[3])) for _ in range(n)]


def _walk(seed: int, n: int = 1500):
    """A vehicle-like track: 0.5 m steps with a slowly turning course, through every leg of the cases' paths."""
    rng, x, y, course, out = random.Random(seed), 0.0, 0.0, -1.2, []
    for _ in range(n):
        course += rng.gauss(0.0, 0.08)
        x, y = x + 0.5 * math.cos(course), y + 0.5 * math.sin(course)
        out.append((x, y))
    return out


MODES = {
    "heading": {"mode": "heading", "psi_d": 0.7, "x_start": 3.0, "y_start": -2.0},
    "heading_switch": {"mode": "heading_switch", "psi_d1": 0.3, "psi_d2": 2.0, "x_switch": 20.0, "y_start": -4.0},
    "case2": {"mode": "heading_switch"},
    "case2_los": {"mode": "los", "waypoints": "0,0; 55,0; 55,-200", "lookahead": 5.0, "acceptance_radius": 0.1},
    "case3": {"mode": "los", "waypoints": "0,0; 0,-60; 50,0; 50,-60", "lookahead": 5.0, "acceptance_radius": 2.0},
    "los_spaced": {"mode": "los", "waypoints": " 1_0.5 , -3 ;\t40,2e1; -1e1,0.25 ; -10, -40;", "lookahead": 0.5,
                   "acceptance_radius": 0.0},
}


@pytest.mark.parametrize("mode", list(MODES))
def test_random_positions_and_a_vehicle_track_give_bit_identical_outputs(native_guidance, guidance_fmu, mode):
    assert_same(native_guidance, guidance_fmu, MODES[mode], _random_positions(len(mode)) + _walk(len(mode)))


def test_eq39_switches_exactly_past_x_switch_and_the_corners_tie_goes_to_the_first_leg(native_guidance,
                                                                                      guidance_fmu):
    above = math.nextafter(55.0, math.inf)
    positions = [(55.0, 0.0), (above, 0.0), (55.0, -3.0), (above, -3.0), (54.0, -1.0), (50.0, -5.0),
                 (54.9, -0.1), (55.0, -200.0), (-10.0, 3.0), (56.0, 1.0)]
    out = assert_same(native_guidance, guidance_fmu, {"mode": "heading_switch"}, positions)[1:]
    psi_ref = out[:, 0]
    assert psi_ref[0] == 0.0 and psi_ref[1] == -math.pi / 2 and psi_ref[2] == 0.0 and psi_ref[3] == -math.pi / 2
    assert (out[4, 1], out[4, 2]) == (54.0, 0.0)            # equidistant (1 m) from both legs: the first
    assert (out[5, 1], out[5, 2]) == (50.0, 0.0)


def test_los_at_a_legs_end_at_the_acceptance_radius_and_past_the_last_waypoint(native_guidance, guidance_fmu):
    wp = "0,0; 10,0; 10,10; 20,10"
    positions = [(7.0, 4.0), (10.0, -3.0), (10.0, 9.0), (30.0, 30.0), (-50.0, 12.0)]
    out = assert_same(native_guidance, guidance_fmu, {"mode": "los", "waypoints": wp, "acceptance_radius": 5.0},
                      positions)[1:]
    assert out[0, 0] != math.pi / 2                            # 5 m from (10, 0) is not within 5 m: leg 1 still
    radius = math.nextafter(5.0, math.inf)
    out = assert_same(native_guidance, guidance_fmu, {"mode": "los", "waypoints": wp, "acceptance_radius": radius},
                      positions)[1:]
    assert out[0, 1:3] == pytest.approx([10.0, 4.0], abs=1e-12)   # within it: leg 2, along x = 10
    out = assert_same(native_guidance, guidance_fmu, {"mode": "los", "waypoints": wp, "acceptance_radius": 0.0},
                      [(10.0, 0.0), (10.0, 10.0), (25.0, 10.0), (0.0, 0.0)])[1:]
    assert out[0, 0] == pytest.approx(math.pi / 2, abs=1e-15)     # at the leg's end: the next leg
    assert (out[2, 1], out[2, 2], out[2, 3]) == (25.0, 10.0, 0.0)  # past the last waypoint: its extension
    assert (out[3, 1], out[3, 2]) == (0.0, 10.0)                   # no way back to an earlier leg
    jump = assert_same(native_guidance, guidance_fmu, {"mode": "los", "waypoints": wp}, [(20.0, 10.0)])
    assert jump[0, 0] == 0.0                                   # several legs passed in one update


# ------------------------------------------------------------------ the refusals, word for word
def _initialisation_refusal(path, parameters, instance: str = "guidance", outputs=OUTPUTS) -> str:
    """The reason fmi2ExitInitializationMode gives for refusing ``parameters`` (the outputs still finite, the
    instance failed: a step is refused)."""
    with FmuInstance(path, instance) as f:
        with pytest.raises(FmuError, match="exitInitializationMode"):
            f.initialize(parameters=parameters)
        text = [m.message for m in f.messages if m.status in ("ERROR", "FATAL")][0]
        with pytest.raises(FmuError, match="instance failed earlier"):
            f.do_step(0.0, 0.01)
        assert all(math.isfinite(v) for v in f.get(outputs).values())
        return text.split("initialisation failed: ", 1)[1].splitlines()[0]


BAD = [
    {"mode": "circle"}, {"mode": ""}, {"mode": "it's"}, {"mode": "LOS"}, {"x_switch": 1e300}, {"psi_d": math.nan},
    {"lookahead": -math.inf}, {"mode": "heading_switch", "psi_d1": math.pi / 2},
    {"mode": "heading_switch", "psi_d1": -3.0}, {"mode": "los", "lookahead": 0.0},
    {"mode": "los", "acceptance_radius": -1e-300},
    *({"mode": "los", "waypoints": w} for w in [
        "", "   ", ";", "0,0", "0,0;", "0,0; 1", "0,0; 1,1,1", "0,0; a,1", "0,0; 1,", "0,0; 0x1,1", "0,0; 1__0,1",
        "0,0; _1,1", "0,0; 1_,1", "0,0; 1e,1", "0,0; .,1", "0,0; 1,inf", "0,0; nan,1", "0,0; 1e400,0", "0,0; -Infinity,0",
        "0,0; 0,0", "0,0; 1,1; 1,1", "0,0; 1e-400,0", "0,0;; 1,1", "0 0; 1 1", "0,0\n1,1", 'a"b,0; 1,1', "it's,0; 1,1",
        "x\\y,0; 1,1", "0,0; 1,1\t; 2,\x01"]),
]


@pytest.mark.parametrize("parameters", BAD, ids=lambda p: repr(p)[:60])
def test_a_bad_parameter_fails_initialisation_with_guidances_words(native_guidance, guidance_fmu, parameters):
    ours, theirs = _initialisation_refusal(native_guidance, parameters), _initialisation_refusal(guidance_fmu, parameters)
    assert ours == theirs


def test_waypoints_python_reads_are_read_alike(native_guidance, guidance_fmu):
    """What float() and str.strip() accept: underscores between digits, signs, exponents, inf words in any
    case refused as not finite, a trailing ';', Unicode spaces."""
    for text in ["1_000,0; 2e3,+5", "+.5,-0.; 5.,1E-2", "\u00a00,0;\u20031,1\u3000", ";;0,0; 1,1;;"]:
        assert_same(native_guidance, guidance_fmu, {"mode": "los", "waypoints": text}, [(1.0, 2.0), (900.0, 3.0)])


def _outcomes(path, cases) -> list:
    """Per case (parameters, positions): the reason initialisation failed, or the outputs after it (at the first
    position) and after a step at each position, up to a step that fails (its status and reason). One instance,
    reset between the cases."""
    from test_fmi_conformance import ERROR, Host
    h, out = Host(path), []
    try:
        for parameters, positions in cases:
            assert h.raw["fmi2Reset"](h.c) == 0
            h.log.clear()
            if h.initialise(parameters, {"x": positions[0][0], "y": positions[0][1]}) != 0:
                out.append([m for s, m in h.log if s >= ERROR][0].split("failed: ", 1)[1].splitlines()[0])
                continue
            rows = [h.outputs()]
            for k, (x, y) in enumerate(positions):
                assert h.set_named({"x": x, "y": y}) == 0
                status = h.step(0.01 * k)
                rows.append(h.outputs() if status == 0 else (status, h.log[-1][1].splitlines()[0]))
                if status != 0:
                    break
            out.append(rows)
    finally:
        h.close()
    return out


def test_random_waypoint_strings_are_read_or_refused_alike(native_guidance, guidance_fmu):
    """300 strings of digits, signs, points, exponents, inf/nan words, separators, ASCII and Unicode spaces and
    characters repr() escapes (found: U+00A0 and U+2003 shown as they are, where repr() escapes them)."""
    rng = random.Random(30)
    alphabet = [*"0123456789,;. _-+eEinfaINFty\t", "nan", "inf", "1", ",", ";", " ", "\u00a0", "\u2003", "\x85",
                "\u200b", "\u00ad", "\u00e9", "'", '"', "\\"]
    texts = []
    for _ in range(300):
        if rng.random() < 0.5:
            texts.append("".join(rng.choice(alphabet) for _ in range(rng.randint(0, 14))))
        else:
            pairs = (f"{rng.choice(['', '-', '+'])}{rng.randint(0, 3)}{rng.choice(['', '.5', 'e1', '_0', '.'])},"
                     f"{rng.randint(-2, 2)}" for _ in range(rng.randint(0, 4)))
            texts.append("; ".join(pairs) + rng.choice(["", ";", " ", ";;", "\t"]))
    cases = [({"mode": "los", "waypoints": t}, [(3.0, -2.0)]) for t in texts]
    ours, theirs = _outcomes(native_guidance, cases), _outcomes(guidance_fmu, cases)
    different = [(t, a, b) for t, a, b in zip(texts, ours, theirs) if a != b]
    assert not different, different[:3]
    assert sum(isinstance(a, list) for a in ours) > 50                          # many are valid


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")   # Guidance.fmu's np.hypot of such legs
def test_extreme_parameters_waypoints_and_positions_give_the_same_outputs_or_the_same_failure(native_guidance,
                                                                                             guidance_fmu):
    """200 random set-ups of every mode with values from 5e-324 to 1.7e308 (parameters up to their limits,
    waypoints beyond: legs of infinite length) and positions up to +-1e6 m, and a leg whose reference point
    overflows: the same outputs after every step, or the same failure ("output x_ref = inf is not finite")."""
    rng = random.Random(39)
    magnitudes = [0.0, 5e-324, 1e-300, 1e-10, 1.0, 55.0, 1e5, 1e6, 1e150, 1e300, 1.7e308]

    def number(limit=math.inf):
        value = rng.choice([-1, 1]) * rng.choice(magnitudes) * rng.choice([1.0, 1.5, 0.7])
        return value if abs(value) <= limit else rng.choice([limit, -limit, 3.0])
    cases = []
    for _ in range(200):
        parameters = {"mode": rng.choice(["heading", "heading_switch", "los"])}
        for name in ("psi_d", "x_start", "y_start", "psi_d1", "psi_d2", "x_switch", "lookahead", "acceptance_radius"):
            if rng.random() < 0.3:
                parameters[name] = number(1e6)
        if parameters["mode"] == "los":
            parameters["waypoints"] = "; ".join(f"{number()!r},{number()!r}" for _ in range(rng.randint(2, 5)))
        cases.append((parameters, [(number(1e6), number(1e6)) for _ in range(5)]))
    cases.append(({"mode": "los", "waypoints": "-1.7e308,-1.7e308; 1.7e308,1.7e308"}, [(0.0, 0.0)]))   # overflows
    ours, theirs = _outcomes(native_guidance, cases), _outcomes(guidance_fmu, cases)
    different = [(c, a, b) for c, a, b in zip(cases, ours, theirs) if a != b]
    assert not different, different[:3]
    failed = [a for a in ours if isinstance(a, str)]
    assert ours[-1].startswith("output ") and ours[-1].endswith("is not finite")
    assert any("must be > 0" in a for a in failed) and len(failed) < 60      # mostly outputs, some refusals


@pytest.mark.parametrize("value", [math.nan, 1e6 * (1 + 1e-15), -math.inf])
def test_a_bad_input_refuses_the_step_with_guidances_words_and_nothing_latches(native_guidance, guidance_fmu, value):
    said = []
    for path in (native_guidance, guidance_fmu):
        with FmuInstance(path, "guidance") as f:
            f.initialize(parameters={"mode": "los"})
            before = f.get(OUTPUTS)
            f.set({"x": value})
            with pytest.raises(FmuError):
                f.do_step(0.0, 0.01)
            said.append([m.message for m in f.messages if m.status in ("ERROR", "DISCARD")][-1].splitlines()[0])
            assert f.get(OUTPUTS) == before
            f.set({"x": 1e6})                                  # at the limit: accepted
            f.do_step(0.0, 0.01)
    assert said[0] == said[1] and "input x = " in said[0]


def test_a_string_too_long_for_the_native_fmu_is_refused_when_set(native_guidance):
    with FmuInstance(native_guidance, "guidance") as f:
        f.setup_experiment()
        with pytest.raises(FmuError, match="setString"):
            f.set({"waypoints": "0,0; " * 1000})
        assert any("more than the 4095 this FMU holds" in m.message for m in f.messages)
        f.set({"waypoints": "0,0;1,1;" + " " * 4087, "mode": "los"})   # 4095 bytes: accepted
        f.enter_initialization()
        f.exit_initialization()
        assert f.get(["waypoints"])["waypoints"].startswith("0,0;1,1;")


# ------------------------------------------------------------------ the win64 DLL under Wine
def _host_run(command, md, positions, cwd=None, env=None) -> np.ndarray:
    vr = {v.name: v.valueReference for v in md.modelVariables}
    schedule = host_input(vr, INPUTS, (), OUTPUTS, {"lookahead": 5.0, "acceptance_radius": 2.0},
                          ((0.01 * k, 0.01, [x, y, 0.0], ()) for k, (x, y) in enumerate(positions)))
    strings = ["--string", f"{vr['mode']}=los", "--string", f"{vr['waypoints']}=0,0; 0,-60; 50,0; 50,-60"]
    result = subprocess.run(command + strings, input=schedule, capture_output=True, text=True, timeout=300,
                            cwd=cwd, env=env)
    assert result.returncode == 0, result.stderr[-2000:]
    lines = result.stdout.replace("\r", "").strip().splitlines()
    return np.array([[float(x) for x in line.split()[1:]] for line in lines[:-1]])


def test_the_win64_dll_under_wine_and_the_linux64_library_in_a_c_host_agree(native_guidance, guidance_fmu, tmp_path):
    """One C host process each, no Python in either: Wine's win64 DLL (its C library's cos, sin, atan2)
    within 1e-12 of linux64's, which equals Guidance.fmu bit for bit."""
    _wine_or_skip()
    folder = tmp_path / "fmu"
    zipfile.ZipFile(native_guidance).extractall(folder)
    md = read_model_description(str(native_guidance))
    positions = _walk(3, 400)
    host, exe = tmp_path / "host", tmp_path / "host.exe"
    subprocess.run([native.c_compiler(), str(HOST_SOURCE), "-I", str(folder / "sources"), "-o", str(host), "-ldl"],
                   check=True)
    subprocess.run(["x86_64-w64-mingw32-gcc", str(HOST_SOURCE), "-I", str(folder / "sources"), "-o", str(exe),
                    "-static-libgcc"], check=True)
    linux = _host_run([str(host), str(folder / "binaries" / "linux64" / "GuidanceNative.so"), md.guid], md, positions,
                      env={"PATH": "/usr/bin:/bin"})
    env = dict(os.environ, WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    env.pop("PYTHONPATH", None)
    windows = _host_run(["wine", str(exe), str(folder / "binaries" / "win64" / "GuidanceNative.dll"), md.guid], md,
                        positions, env=env)
    assert windows.shape == linux.shape == (len(positions) + 1, len(OUTPUTS))
    assert np.max(np.abs(windows - linux)) <= 1e-12
    python = run(guidance_fmu, {"mode": "los", "waypoints": "0,0; 0,-60; 50,0; 50,-60", "lookahead": 5.0,
                                "acceptance_radius": 2.0}, positions)
    assert same(linux, python)


# ------------------------------------------------------------------ a closed loop of native FMUs in one C process
LOOP_HOST = HOST_SOURCE.parent / "native_loop_host.c"
LOOP = {"lookahead": 5.0, "acceptance_radius": 2.0, "waypoints": "0,0; 30,0; 60,15; 80,40"}


def _loop_run(command, plant_md, guidance_md, env) -> tuple[np.ndarray, str]:
    """docs/examples/native_loop_host.c: AUVPlantNative at T3 = 60 N and a fixed rudder of -0.05 rad, for 30 s
    in steps of 10 ms, GuidanceNative (LOS) fed its position; rows of t, plant x, y, psi, guidance outputs."""
    pv = {v.name: v.valueReference for v in plant_md.modelVariables}
    gv = {v.name: v.valueReference for v in guidance_md.modelVariables}
    lines = [f"P 1 {pv['u0']} 1.0", f"Q 2 {gv['lookahead']} {LOOP['lookahead']!r} {gv['acceptance_radius']} "
             f"{LOOP['acceptance_radius']!r}", f"C 2 {pv['T3']} 60.0 {pv['delta_R_cmd']} -0.05",
             "L 3 " + " ".join(f"{pv[n]} {gv[n]}" for n in INPUTS), "O 3 " + " ".join(str(pv[n]) for n in INPUTS),
             "G 4 " + " ".join(str(gv[n]) for n in OUTPUTS), "N 3000 0.01"]
    strings = ["--string", f"{gv['mode']}=los", "--string", f"{gv['waypoints']}={LOOP['waypoints']}"]
    result = subprocess.run(command + strings, input="\n".join(lines) + "\n", capture_output=True, text=True,
                            timeout=300, env=env)
    assert result.returncode == 0, result.stderr[-2000:]
    rows = result.stdout.replace("\r", "").strip().splitlines()
    return np.array([[float(x) for x in row.split()] for row in rows[:-1]]), rows[-1]


def test_the_native_plant_and_guidance_run_a_loop_in_one_c_process_on_linux_and_under_wine(native_guidance, fmus,
                                                                                            guidance_fmu, tmp_path):
    """Issue 30's loop without a controller: no Python in the process; the guidance's outputs are Guidance.fmu's
    for the same positions (bit for bit), and the win64 DLLs under Wine give the linux64 run within 1e-9."""
    if "AUVPlantNative" not in fmus:
        pytest.skip("AUVPlantNative.fmu was not built (no C compiler)")
    folders, mds = {}, {}
    for name in ("AUVPlantNative", "GuidanceNative"):
        folders[name] = tmp_path / name
        zipfile.ZipFile(fmus[name]).extractall(folders[name])
        mds[name] = read_model_description(str(fmus[name]))
    host = tmp_path / "loop"
    subprocess.run([native.c_compiler(), str(LOOP_HOST), "-I", str(folders["GuidanceNative"] / "sources"), "-o",
                    str(host), "-ldl"], check=True)
    libraries = [str(folders[n] / "binaries" / "linux64" / f"{n}.so") for n in ("AUVPlantNative", "GuidanceNative")]
    linux, python = _loop_run([str(host), libraries[0], mds["AUVPlantNative"].guid, libraries[1],
                               mds["GuidanceNative"].guid], mds["AUVPlantNative"], mds["GuidanceNative"],
                              {"PATH": "/usr/bin:/bin"})
    assert python == "libpython mapped: no" and linux.shape == (3001, 8)
    positions = [tuple(row) for row in linux[:-1, 1:3]]          # the position at t feeds the step from t
    expected = run(guidance_fmu, {"mode": "los", **LOOP}, positions)
    assert same(linux[:, 4:], expected)
    assert np.ptp(linux[:, 4]) > 0.5 and linux[-1, 1] > 60.0      # the vehicle went round the legs
    _wine_or_skip()
    exe = tmp_path / "loop.exe"
    subprocess.run(["x86_64-w64-mingw32-gcc", str(LOOP_HOST), "-I", str(folders["GuidanceNative"] / "sources"), "-o",
                    str(exe), "-static-libgcc"], check=True)
    env = dict(os.environ, WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    env.pop("PYTHONPATH", None)
    dlls = [str(folders[n] / "binaries" / "win64" / f"{n}.dll") for n in ("AUVPlantNative", "GuidanceNative")]
    windows, _ = _loop_run(["wine", str(exe), dlls[0], mds["AUVPlantNative"].guid, dlls[1], mds["GuidanceNative"].guid],
                           mds["AUVPlantNative"], mds["GuidanceNative"], env)
    assert windows.shape == linux.shape
    assert np.max(np.abs(windows - linux)) <= 1e-9
