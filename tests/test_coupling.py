"""Jacobi and Gauss-Seidel coupling give the same closed loop (the controllers' loop timing)."""
import re

import numpy as np
import pandas as pd
import pytest

from cosim import master
from cosim.config.case import case_path

pytestmark = pytest.mark.slow


def short_case1(tmp_path, stop=4.0):
    text = case_path("case1").read_text()
    scenario = (case_path("case1").parent / "../scenarios/case1.json").resolve()
    text = re.sub(r"(?m)^stop_time = .*$", f"stop_time = {stop}", text)
    text = re.sub(r'(?m)^scenario = .*$', f'scenario = "{scenario}"', text)
    if "[controllers.bftc]" not in text:
        text = text.replace("[figures]", '[controllers.bftc]\nfmu = "BFTC"\nlabel = "BFTC"\n\n[figures]')
    path = tmp_path / "case1_short.toml"
    path.write_text(text)
    return path


def test_jacobi_and_gauss_seidel_agree(tmp_path):
    case = short_case1(tmp_path)
    runs = {}
    for coupling in ("jacobi", "gauss-seidel"):
        out = tmp_path / coupling
        assert master.main([str(case), "--controllers", "ftmpc,bftc", "--coupling", coupling, "--out", str(out),
                            "--no-plots", "--quiet"]) == 0
        runs[coupling] = {c: pd.read_csv(out / f"{c}.csv") for c in ("ftmpc", "bftc")}
    for c in ("ftmpc", "bftc"):
        a, b = runs["jacobi"][c], runs["gauss-seidel"][c]
        # each command is applied over the same interval in both schemes; what differs is that
        # Jacobi plans from a one-step prediction, Gauss-Seidel from the fresh measurement
        assert np.degrees(np.max(np.abs(a["plant.psi"] - b["plant.psi"]))) < 0.05
        assert np.max(np.abs(a["plant.y"] - b["plant.y"])) < 5e-3
        assert np.max(np.abs(a["plant.x"] - b["plant.x"])) < 1e-4
