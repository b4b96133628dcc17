"""python -m cosim.plot: chosen signals of every controller in a results folder, units from the FMUs."""
import json

import numpy as np
import pandas as pd
import pytest

from cosim.plot import main
from cosim.studies.figures.signal_panels import read_results_folder, signal_units


@pytest.fixture
def folder(tmp_path):
    """A results folder as the master writes it (two controllers, one twin), for case1."""
    t = np.arange(0, 101) * 0.01
    for name, gain in (("mpc", 1.0), ("ftmpc", 0.5)):
        pd.DataFrame({"time": t, "plant.psi": gain * 0.01 * t, "controller.T1": gain * np.sin(t),
                      "controller.fault_detected": t > 0.5}).to_csv(tmp_path / f"{name}.csv", index=False)
    (tmp_path / "twin").mkdir()
    pd.DataFrame({"time": t, "plant.psi": 0 * t, "controller.T1": 0 * t}).to_csv(tmp_path / "twin" / "ftmpc.csv",
                                                                                  index=False)
    (tmp_path / "summary.json").write_text(json.dumps(
        {"case": "case1", "fault_time_s": 0.5, "controllers": {"mpc": {"label": "MPC"}, "ftmpc": {"label": "FTMPC"}}}))
    return tmp_path


def test_plot_writes_a_png_with_one_panel_per_signal(folder, capsys):
    out = folder / "sig.png"
    assert main([str(folder), "psi", "controller.T1", "--out", str(out)]) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert capsys.readouterr().out.strip() == str(out)


def test_units_come_from_the_model_description(fmus, folder):
    units = signal_units(read_results_folder(folder), ["plant.psi", "controller.T1"])
    assert units == {"plant.psi": "rad", "controller.T1": "N"}


def test_an_unknown_signal_exits_2_with_the_closest_names(folder, capsys):
    assert main([str(folder), "psii"]) == 2
    err = capsys.readouterr().err
    assert "no signal 'psii'" in err and "psi" in err and not (folder / "signals.png").exists()


def test_a_folder_without_results_exits_2(tmp_path, capsys):
    assert main([str(tmp_path), "psi"]) == 2
    assert "not a results folder" in capsys.readouterr().err
