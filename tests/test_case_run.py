"""The Python API of a run (cosim.studies.run.case_run.run_case): the master's results, no files."""
import json

import pandas as pd
import pytest

from cosim.config.errors import CaseError
from cosim.master import main
from cosim.studies.run.case_run import run_case

pytestmark = pytest.mark.slow


def test_run_case_returns_what_the_master_writes_and_writes_nothing(fmus, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = run_case("case1", ["ftmpc"], fault_info="oracle")
    assert list(tmp_path.iterdir()) == []                       # nothing written
    assert main(["case1", "--controllers", "ftmpc", "--fault-info", "oracle", "--out", str(tmp_path / "m"),
                 "--quiet", "--no-plots"]) == 0
    written = pd.read_csv(tmp_path / "m" / "ftmpc.csv")
    mine = run.traces["ftmpc"]
    cols = [c for c in written.columns if c != "controller.solve_time"]
    pd.testing.assert_frame_equal(mine[cols].reset_index(drop=True), written[cols], check_exact=True)
    twin = pd.read_csv(tmp_path / "m" / "twin" / "ftmpc.csv")
    pd.testing.assert_frame_equal(run.twins["ftmpc"][cols].reset_index(drop=True), twin[cols], check_exact=True)
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert run.summary["controllers"]["ftmpc"]["fault_effect"] == summary["controllers"]["ftmpc"]["fault_effect"]
    assert run.summary["faults"] == summary["faults"] == [
        {"time_s": 1.5, "components": ["rudder_stuck"], "rudder_stuck_angle_rad": 0.2617993877991494,
         "rudder_stuck_angle_deg": pytest.approx(15.0)}]


def test_run_case_refuses_a_bad_override_before_running(fmus):
    with pytest.raises(CaseError, match="horizon"):
        run_case("case1", ["ftmpc"], overrides={"horizon": 0})
