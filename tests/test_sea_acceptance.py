"""The heading sensor's standard deviation the sea-acceptance bound uses, against the plant's own compass."""
import math

import numpy as np
import pytest

from cosim.studies.paper.sea_acceptance import heading_std
from fmu_plant.sensors import CHANNELS, SensorChannel

HEADING = CHANNELS[0]


@pytest.mark.parametrize("bias_deg", [0.0, 0.5])
def test_heading_std_is_the_rms_error_of_the_simulated_compass(bias_deg):
    noise, quantum, bias = math.radians(0.1), math.radians(0.1), math.radians(bias_deg)
    settings = dict(noise=noise, bias=bias, drift=0.0, quantum=quantum, dropout=0.0, latency=0, period=0.0)
    channel = SensorChannel(HEADING, settings, np.random.default_rng(11))
    rng = np.random.default_rng(12)
    true = rng.uniform(-1.0, 1.0, 40000)           # headings spread over many resolution steps
    err = []
    for n, x in enumerate(true):
        channel.sample(n * 0.01, [x])
        err.append(float(channel.value[0]) - x)
    total, white = heading_std({"heading_noise": noise, "heading_bias": bias, "heading_quantum": quantum})
    assert math.sqrt(np.mean(np.square(err))) == pytest.approx(total, rel=0.02)
    assert np.std(err) == pytest.approx(white, rel=0.02)
    assert total >= white and (total == white) == (bias_deg == 0.0)


def test_campaign_table_aggregates_per_controller_and_current():
    import pandas as pd
    from cosim.studies.paper.sea_acceptance import campaign_table
    rows = [dict(controller="ftmpc", current_speed=0.0, ok=True, recovered=k < 3, **{
        "m.fault_effect.max_heading_deviation_deg": float(k), "m.heading_error_rms_deg": 10.0 + k,
        "m.detection_delay_s": 0.01 * (k + 1), "m.false_alarm": k == 0}) for k in range(4)]
    rows.append(dict(rows[0], ok=False, recovered=False))        # a failed run counts nowhere
    rows.append(dict(rows[0], controller="bftc"))
    t = campaign_table(pd.DataFrame(rows))
    f = t.loc[("ftmpc", 0.0)]
    assert f["runs"] == 4 and f["recovered"] == 0.75 and f["false_alarms"] == 1
    assert f["effect_median"] == 1.5 and f["rms_p95"] == pytest.approx(np.percentile([10, 11, 12, 13], 95))
    assert f["delay_max"] == pytest.approx(0.04)
    assert t.loc[("bftc", 0.0)]["runs"] == 1


def test_base_case_is_found_from_the_spec_wherever_the_sweep_ran(tmp_path, monkeypatch):
    import json
    from cosim.studies.paper.sea_acceptance import base_case
    (tmp_path / "sweep.json").write_text(json.dumps({"spec": "cosim/sweeps/monte_carlo_nobias.toml",
                                                     "base_case": "case1_sea_nobias"}))
    monkeypatch.chdir(tmp_path)                       # the relative spec path does not exist from here
    case = base_case(tmp_path)
    assert case.fmus["plant"]["parameters"]["heading_bias"] == 0.0          # the example case, not case1_sea
    (tmp_path / "sweep.json").write_text(json.dumps({"spec": None, "base_case": "case1_sea"}))
    assert base_case(tmp_path).fmus["plant"]["parameters"]["heading_bias"] > 0.0


def _campaign(folder):
    import pandas as pd
    folder.mkdir()
    rows = [dict(controller=c, current_speed=0.3, ok=True, recovered=True, stop_time=8.0, **{
        "m.fault_effect.max_heading_deviation_deg": 0.5 + k, "m.heading_error_rms_deg": 1.0 + k,
        "m.detection_delay_s": 0.02, "m.false_alarm": False}) for c in ("ftmpc", "bftc") for k in range(3)]
    pd.DataFrame(rows).to_csv(folder / "results.csv", index=False)
    return folder


def test_a_folder_without_a_sweeps_table_is_one_line_and_exit_2(tmp_path):
    import subprocess
    import sys
    (tmp_path / "unfinished").mkdir()                                  # a sweep that has not written its table
    for folder in (tmp_path / "nothere", tmp_path / "unfinished"):
        done = subprocess.run([sys.executable, "-m", "cosim.studies.sea_acceptance", "--noisy", str(folder),
                               "--ideal", str(folder), "--heading-std-deg", "0.5"], capture_output=True, text=True)
        assert done.returncode == 2 and done.stdout == "" and len(done.stderr.splitlines()) == 1, done.stderr
        assert str(folder) in done.stderr and "not a sweep's results folder" in done.stderr


def test_the_report_into_a_closed_pipe_ends_quietly(tmp_path):
    import subprocess
    import sys
    folder = _campaign(tmp_path / "campaign")
    full = subprocess.run([sys.executable, "-m", "cosim.studies.sea_acceptance", "--noisy", str(folder),
                           "--ideal", str(folder), "--heading-std-deg", "0.5"], capture_output=True, text=True)
    assert full.returncode == 0 and len(full.stdout.splitlines()) > 5, full.stderr
    proc = subprocess.Popen([sys.executable, "-m", "cosim.studies.sea_acceptance", "--noisy", str(folder),
                             "--ideal", str(folder), "--heading-std-deg", "0.5"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={"PYTHONUNBUFFERED": "1", **__import__("os").environ})
    proc.stdout.readline()
    proc.stdout.close()                                                # what `| head -1` does
    err = proc.stderr.read()
    assert proc.wait(timeout=60) in (0, 141) and "Traceback" not in err and "BrokenPipe" not in err, err
