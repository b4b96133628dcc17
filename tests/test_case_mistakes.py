"""Issue 34: case-file mistakes that used to get past the check are refused before anything runs, each in
one line naming the file, the section and the key (exit 2); a byte-order mark is accepted."""
import pytest

from cosim.config.case import load_case
from cosim.config.errors import CaseError
from test_case_validation import copy_of, exit_and_stderr, problems_of

FAULT = """[fault]                              # stated once: the plant's fault and the controllers' oracle inputs
time = 1.5                           # [s]
rudder_stuck_angle = 0.2617993877991494   # [rad] = 15 deg (alpha of eq. 6)"""


def faults(tmp_path, *tables):
    """case1 with its [fault] replaced by these [[fault]] tables (each a dict)."""
    text = "\n".join("[[fault]]\n" + "\n".join(f"{k} = {str(v).lower() if isinstance(v, bool) else v}"
                                             for k, v in t.items()) for t in tables)
    return copy_of(tmp_path, edits=[(FAULT, text)])


def refusal(path) -> str:
    with pytest.raises(CaseError) as err:
        load_case(path)
    return str(err.value)


def test_the_same_fault_written_twice_is_refused(tmp_path):
    path = faults(tmp_path, {"time": 1.5, "rudder_stuck_angle": 0.2}, {"time": 1.5, "rudder_stuck_angle": 0.2})
    assert "[[fault]] 2 repeats [[fault]] 1" in refusal(path)


def test_two_rudder_faults_at_one_time_are_refused_and_at_two_times_accepted(tmp_path):
    path = faults(tmp_path, {"time": 1.5, "rudder_stuck_angle": 0.2}, {"time": 1.5, "rudder_stuck_at_current": True})
    assert "[[fault]] 2 and [[fault]] 1 both set the rudder at 1.5 s" in refusal(path)
    later = faults(tmp_path, {"time": 1.5, "rudder_stuck_angle": 0.2}, {"time": 4.0, "rudder_stuck_at_current": True})
    assert len(load_case(later).faults) == 2                          # one after the other: a fault history


def test_a_rudder_and_a_thruster_fault_at_one_time_are_two_actuators(tmp_path):
    path = faults(tmp_path, {"time": 1.5, "rudder_stuck_angle": 0.2}, {"time": 1.5, "T1_effectiveness": 0.5})
    assert len(load_case(path).faults) == 2


@pytest.mark.parametrize("time, ok", [(1.5, True), (1.51, True), (1.503, False),
                                      (1.5 + 0.5e-9, True),     # within the engine's event tolerance: acts at 1.5 s
                                      (1.5 + 2e-9, False)])     # beyond it: the engine would apply it at 1.51 s
def test_a_fault_time_off_the_step_grid_is_refused(tmp_path, time, ok):
    path = faults(tmp_path, {"time": time, "rudder_stuck_angle": 0.2})
    if ok:
        assert load_case(path).faults
    else:
        text = refusal(path)
        assert (f"[[fault]] 1 time: {time} s is not on the 0.01 s step grid (the nearest steps are 1.5 and 1.51 s)"
                in text)


def test_a_step_that_is_not_a_whole_number_of_samples_names_step_and_sample_time(fmus, tmp_path, capsys):
    path = copy_of(tmp_path, edits=[("step = 0.01 ", "step = 0.005 "), ("stop_time = 10.0", "stop_time = 10.0")])
    text = problems_of(path)
    assert "step = 0.005 s is not a whole multiple of [fmus.controller.parameters] sample_time = 0.01 s" in text
    code, err = exit_and_stderr(path, tmp_path, capsys)
    assert code == 2 and "Traceback" not in err
    whole = copy_of(tmp_path, edits=[("step = 0.01 ", "step = 0.02 ")])   # two samples per step: fine
    case = load_case(whole)
    assert case.step == 0.02


def test_a_file_that_is_not_an_fmu_is_named_before_anything_runs(tmp_path):
    (tmp_path / "not_an_fmu.fmu").write_text("hello")
    path = copy_of(tmp_path, edits=[('fmu = "Guidance"', 'fmu = "not_an_fmu.fmu"')])
    text = refusal(path)
    assert "[fmus.guidance] fmu:" in text and "not_an_fmu.fmu is not an FMU (not a zip archive" in text


def test_a_case_saved_with_a_byte_order_mark_reads_as_without(tmp_path):
    plain = copy_of(tmp_path)
    marked = tmp_path / "marked.toml"
    marked.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    a, b = load_case(plain), load_case(marked)
    assert (a.stop_time, a.step, a.fmus, a.faults) == (b.stop_time, b.step, b.fmus, b.faults)


def test_the_runners_help_names_every_shipped_case(capsys):
    from cosim.config.case import CASES_DIR
    from cosim.master import main
    assert main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    shipped = sorted(p.stem for p in CASES_DIR.glob("*.toml"))
    assert "case2_los" in shipped and all(name in text for name in shipped)


def test_describe_all_prints_every_table_it_can_print_alone(capsys):
    from cosim.studies.paper.docs_tables import main
    parts = {}
    for what in ("parameters", "bftc", "guidance", "case-file"):
        assert main([what]) == 0
        parts[what] = capsys.readouterr().out.strip()
    assert main(["all"]) == 0
    everything = capsys.readouterr().out
    assert all(text in everything for text in parts.values())
    assert [line for line in everything.splitlines() if line.startswith("## ") and line[3:] in (
        "Model parameters", "FTMPC tube", "BFTC", "Guidance", "Case file reference")] == [
        "## Model parameters", "## FTMPC tube", "## BFTC", "## Guidance", "## Case file reference"]


def test_a_controller_keeps_its_colour_whatever_the_case_lists_and_in_which_order():
    from cosim.studies.figures.style import controller_styles
    shipped = controller_styles(["mpc", "ftmpc", "mpc_all", "bftc"])          # case 3's order
    for names in (["ftmpc"], ["ftmpc", "mpc"], ["bftc", "mpc_all", "ftmpc", "mpc"], ["mine", "ftmpc", "theirs"]):
        styles = controller_styles(names)
        assert all(styles[n]["color"] == shipped[n]["color"] for n in names if n in shipped)
        assert len({s["color"] for s in styles.values()}) == len(names)     # a user's controllers: colours of their own
    assert shipped["ftmpc"]["color"] == "C1"                                # orange, as in the shipped figures


def test_the_case_file_reference_links_every_fmus_port_table():
    import re
    from pathlib import Path
    from cosim.fmus.builder import FMUS
    docs = Path(__file__).resolve().parent.parent / "docs"
    links = re.findall(r"\[(\w+)\]\(hosting\.md#(\w+)\)", (docs / "case_file.md").read_text())
    headings = {re.sub(r"[^a-z0-9]", "", h.lower()) for h in re.findall(r"(?m)^### (.+)$", (docs / "hosting.md").read_text())}
    assert sorted(name for name, _ in links) == sorted(FMUS)
    assert all(anchor in headings for _, anchor in links), [a for _, a in links if a not in headings]
