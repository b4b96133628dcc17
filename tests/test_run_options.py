"""What the case runners record and accept: summary.json says what was run (version, case file, every
FMU's effective parameters), --set changes one parameter like a case file value, progress reaches a
non-terminal stderr, and a bad --out or --set stops before anything runs (exit 2)."""
import hashlib
import json
import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pandas as pd
import pytest
from fmpy import read_model_description

from cosim.output.progress import LineProgress
from cosim.master import main
from tests.test_master import write_case

ROOT = Path(__file__).resolve().parent.parent


def test_set_changes_the_run_and_the_summary_records_what_was_run(tmp_path, test_fmus, capsys):
    case = write_case(tmp_path, test_fmus)
    out = tmp_path / "out"
    # [controllers.good] sets k = 3; --set beats it: the gain's output is 5 x its input
    assert main([str(case), "--controllers", "good", "--out", str(out), "--no-plots", "--quiet",
                 "--set", "controller.k=5", "--set", "controller.tag=\"set here\""]) == 0
    df = pd.read_csv(out / "good.csv")
    # Jacobi: the gain's output at t + h is k x the input it was given at t
    u, y = df["source.count"].to_numpy()[:-1], df["controller.y"].to_numpy()[1:]
    assert (u != 0).any() and (abs(y - 5.0 * u) < 1e-12).all()
    assert set(df["controller.tag_out"]) == {"set here!"}
    s = json.loads((out / "summary.json").read_text())
    assert s["version"]["package"] == version("auv-ftmpc-fmu")
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:
        assert s["version"]["git"].split("-")[0] == head.stdout.strip()
    assert s["case_file"] == {"path": str(case.resolve()), "sha256": hashlib.sha256(case.read_bytes()).hexdigest()}
    declared = {v.name for v in read_model_description(str(test_fmus["Gain"])).modelVariables
                if v.causality == "parameter"}
    good = s["parameters"]["good"]["controller"]
    assert good["fmu"] == "Gain.fmu" and set(good["parameters"]) == declared
    assert good["parameters"]["k"] == 5.0 and good["parameters"]["tag"] == "set here"
    from cosim.config.case import load_case
    assert s["faults"] == load_case(case).faults.to_data() and "fault_info" in s


@pytest.mark.parametrize("setting, fragment", [
    ("nowhere.k=1", "has no instance 'nowhere'"),
    ("controller.nope=1", "Gain.fmu (controller good) has no variable 'nope'"),
    ("controller.y=1", "is an output, not a parameter"),
    ("controller.k=abc", "k is Real; 'abc' is not a finite number"),
    ("controller.k", "not of the form INSTANCE.NAME=VALUE"),
])
def test_a_bad_set_exits_2_naming_it_before_anything_runs(tmp_path, test_fmus, capsys, setting, fragment):
    case = write_case(tmp_path, test_fmus)
    out = tmp_path / "out"
    assert main([str(case), "--controllers", "good", "--out", str(out), "--set", setting]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --set") and fragment in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_set_outside_the_declared_range_is_refused_in_degrees_too(fmus, tmp_path, capsys):
    assert main(["case1", "--controllers", "ftmpc", "--out", str(tmp_path / "o"),
                 "--set", "controller.detect_threshold=4"]) == 2
    err = capsys.readouterr().err
    assert "detect_threshold = 4.0 is outside its declared range" in err and "229.2 deg" in err


def test_progress_reaches_a_pipe_as_lines_every_ten_percent(tmp_path, test_fmus):
    case = write_case(tmp_path, test_fmus)
    done = subprocess.run([sys.executable, "-m", "cosim.master", str(case), "--controllers", "good", "--no-plots",
                           "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    marks = [int(m) for m in re.findall(r"tiny good: +(\d+)% \(\d+/10 steps\)", done.stderr)]
    assert marks == list(range(10, 101, 10))


def test_the_first_eta_leaves_out_the_first_step_that_builds_the_qp():
    now = [0.0]
    lines = []
    bar = LineProgress(100, "run", clock=lambda: now[0])
    bar._say = lines.append
    now[0] = 30.0            # the first step: 30 s (building the QP)
    bar.update(1)
    for _ in range(9):       # then 0.1 s a step
        now[0] += 0.1
        bar.update(1)
    assert len(lines) == 1 and lines[0].startswith("run:  10% (10/100 steps)")
    eta = float(re.search(r"about ([\d.]+) s left", lines[0]).group(1))
    assert eta == pytest.approx(90 * 0.1, rel=0.05)      # not 90 x 3.1 s


def test_an_out_that_cannot_be_written_exits_2_before_running(fmus, capsys):
    assert main(["case1", "--out", "/proc/cannot/be/here"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --out: cannot create /proc/cannot/be/here") and len(err.strip().splitlines()) == 1


def test_version_names_the_package_version():
    done = subprocess.run([sys.executable, "-m", "cosim.master", "--version"], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0 and done.stdout.startswith(f"auv-ftmpc-fmu {version('auv-ftmpc-fmu')}")
