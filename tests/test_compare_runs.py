"""``cosim.studies.run.compare``: equal columns are the same, one changed value or row is a difference, the
wall clock and columns only one side has are left out."""
import pandas as pd

from cosim.studies.run.compare import main


def _write(root, name, df):
    (root / "case1" / "twin").mkdir(parents=True, exist_ok=True)
    df.to_csv(root / "case1" / name, index=False)


def test_same_and_differing_runs(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    base = pd.DataFrame({"time": [0.0, 0.01], "plant.psi": [0.0, 1e-17], "controller.solve_time": [1.0, 2.0]})
    _write(a, "ftmpc.csv", base)
    _write(b, "ftmpc.csv", base.assign(**{"controller.solve_time": [3.0, 4.0], "controller.x_est": [0.0, 0.0]}))
    assert main([str(a), str(b)]) == 0
    assert "1 only in B" in capsys.readouterr().out
    _write(b, "ftmpc.csv", base.assign(**{"plant.psi": [0.0, 2e-17]}))
    assert main([str(a), str(b)]) == 1
    assert "differ: plant.psi" in capsys.readouterr().out
    _write(b, "ftmpc.csv", base.iloc[:1])
    assert main([str(a), str(b)]) == 1


def test_a_missing_or_empty_results_folder_is_one_line_and_exit_2(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    (tmp_path / "empty").mkdir()
    (tmp_path / "a" / "ftmpc.csv").write_text("time,x\n0,1\n")
    for args in (["nothere", str(tmp_path / "a")], [str(tmp_path / "a"), "nothere"], [str(tmp_path / "empty"),
                                                                                       str(tmp_path / "a")]):
        assert main(args) == 2
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and "not a results folder" in err and "Traceback" not in err
