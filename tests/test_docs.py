"""Docs that cannot go stale: every run count, package list, name and example output in README and docs
is checked against the code, the case-file reference is the schema's, and the shipped example case runs."""
import importlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.config.case import CASES_DIR, load_case
from cosim.studies.paper.case_reference import case_file_reference

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
SPECS = sorted(p.stem for p in (ROOT / "cosim" / "sweeps").glob("*.toml"))
_NAMES = "|".join(sorted(SPECS, key=len, reverse=True))
_SPEC_REF = re.compile(r"(?:`|cosim\.sweep\s+|cosim/sweeps/)(?:python -m cosim\.sweep\s+)?(?:cosim/sweeps/)?"
                       rf"({_NAMES})(?:\.toml)?(?![\w-])")
_COUNT = re.compile(r"\b(\d+) runs\b")


def stated_counts():
    """(where, spec, count): each 'N runs' that follows a spec's name in the same sentence, and the
    first 'N runs' of each spec file's own comment."""
    found = []
    for doc in DOCS:
        text = doc.read_text()
        refs = list(_SPEC_REF.finditer(text))
        for i, m in enumerate(refs):
            end = refs[i + 1].start() if i + 1 < len(refs) else len(text)
            window = text[m.end():min(end, m.end() + 300)]
            stop = re.search(r"\.\s|\n\n", window)
            n = _COUNT.search(window[:stop.start()] if stop else window)
            if n:
                found.append((f"{doc.name}:{text[:m.start()].count(chr(10)) + 1}", m.group(1), int(n.group(1))))
    for spec in SPECS:
        n = _COUNT.search((ROOT / "cosim" / "sweeps" / f"{spec}.toml").read_text())
        if n:
            found.append((f"{spec}.toml", spec, int(n.group(1))))
    return found


def dry_run_count(spec, tmp_path, capsys):
    from cosim.sweep import main
    assert main([spec, "--dry-run", "--out", str(tmp_path / spec)]) == 0
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert re.fullmatch(r"\d+ runs", last), last
    return int(last.split()[0])


def test_every_run_count_in_the_docs_is_the_sweeps_dry_run(tmp_path, capsys):
    stated = stated_counts()
    assert {spec for _, spec, _ in stated} == set(SPECS)   # every shipped spec has its count stated somewhere
    counts = {spec: dry_run_count(spec, tmp_path, capsys) for spec in SPECS}
    wrong = [(where, spec, n, counts[spec]) for where, spec, n in stated if n != counts[spec]]
    assert wrong == []


def test_the_case_file_reference_is_the_schemas():
    assert (ROOT / "docs" / "case_file.md").read_text() == case_file_reference(), \
        "regenerate: python -m cosim.describe case-file --out docs/case_file.md"


def test_the_case_file_reference_names_every_key_of_every_table():
    from cosim.config.fault import Fault
    from cosim.config.schema import CaseFile, ControllerTable, Figures, FmuTable
    text = case_file_reference()
    for model in (CaseFile, Fault, FmuTable, ControllerTable, Figures):
        for key in model.model_fields:
            assert f"| `{key}` |" in text, (model.__name__, key)
    assert '`"jacobi"` \\| `"gauss-seidel"`' in text and "(+30 deg)" in text


def test_every_module_name_and_path_in_the_docs_exists():
    missing = []
    for doc in DOCS:
        text = doc.read_text()
        for name in set(re.findall(r"`((?:cosim|auv_model|fmu_common|fmu_plant|fmu_controller)(?:\.[A-Za-z_]\w*)+)", text)):
            parts, obj = name.split("."), None
            for i in range(len(parts), 0, -1):
                try:
                    obj = importlib.import_module(".".join(parts[:i]))
                    break
                except ImportError:
                    continue
            for attr in parts[i:]:
                obj = getattr(obj, attr, None)
            if obj is None:
                missing.append((doc.name, name))
        for path in set(re.findall(r"(?<![\w/.])((?:auv_model|fmu_common|fmu_plant|fmu_controller|cosim|tests|docs)"
                                   r"/[\w/.\-]*\w)", text)):
            if "<" not in path and "*" not in path and not (ROOT / path).exists():
                missing.append((doc.name, path))
    assert missing == []


def test_the_ssp_packages_listed_in_hosting_are_those_the_build_writes():
    text = (ROOT / "docs" / "hosting.md").read_text()
    para = text[text.index("one SSP 1.0 package per case and controller"):text.index("and one OSP scenario per case")]
    listed = set(re.findall(r"`([\w]+-[\w]+)`", para))
    expected = {f"{p.stem}-{c}" for p in CASES_DIR.glob("*.toml") for c in load_case(p.stem).controllers}
    assert listed == expected


def test_the_libcosim_example_prints_what_hosting_shows(fmus):
    pytest.importorskip("libcosimpy")
    from cosim.interop.ssp import ensure_ssps
    ensure_ssps(["case1"])
    text = (ROOT / "docs" / "hosting.md").read_text()
    block = re.search(r"```python\n(from libcosimpy.*?)```", text, re.S).group(1)
    shown = [float(x) for x in re.search(r"# \[([-\d., e]+), \.\.\.\]", block).group(1).split(",")]
    done = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    printed = json.loads(done.stdout.strip().splitlines()[-1])
    again = "regenerate: run the libcosimpy block of docs/hosting.md and put its output in the comment and the text"
    assert printed[:len(shown)] == pytest.approx(shown, rel=0, abs=1e-12), again
    assert f"It prints x = {printed[0]!r} m" in text, again


def test_the_example_case_with_a_scenario_file_runs(fmus, tmp_path, capsys):
    from cosim.master import main
    case = ROOT / "cosim" / "cases" / "examples" / "case1_scenario.toml"
    out = tmp_path / "out"
    assert main([str(case), "--controllers", "ftmpc", "--out", str(out), "--no-plots", "--quiet",
                 "--fault-info", "oracle"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["fault_time_s"] == 1.5 and s["scenario_file"]["path"].endswith("bias_and_thruster.json")
    # the yaw-moment bias is no fault: the twin keeps it, so FTMPC's fault effect stays small and recovers
    fe = s["controllers"]["ftmpc"]["fault_effect"]
    assert fe["recovery_time_s"] is not None and fe["max_heading_deviation_deg"] < 2.0
    assert (out / "twin" / "ftmpc.csv").exists()
