"""The one command entry (issue 28 item 4): ``python -m cosim COMMAND`` and the ``cosim`` console script run
every command, and every command the README and docs name still runs from its documented module path."""
import importlib
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli.commands import COMMANDS, main

ROOT = Path(__file__).resolve().parent.parent
DOCUMENTED = sorted({m for f in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
                     for m in re.findall(r"python -m (cosim(?:\.[a-z_]+)+)", f.read_text())})


def test_the_docs_name_commands():
    assert "cosim.master" in DOCUMENTED and "cosim.sweep" in DOCUMENTED


@pytest.mark.parametrize("module", DOCUMENTED)
def test_every_documented_command_module_exists_and_has_a_main(module):
    assert importlib.util.find_spec(module) is not None, module
    assert callable(importlib.import_module(module).main)


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_sub_command_is_a_module_with_a_main_and_answers_help(name, capsys):
    assert callable(importlib.import_module(COMMANDS[name][0]).main)
    try:
        code = main([name, "--help"])
    except SystemExit as exc:     # a plain argparse main exits, as it does under python -m
        code = exc.code
    assert code == 0 and "usage" in capsys.readouterr().out.lower()


def test_no_command_unknown_command_and_the_list(capsys):
    assert main([]) == 2 and "commands:" in capsys.readouterr().err
    assert main(["mastr"]) == 2 and "did you mean 'master'" in capsys.readouterr().err
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in COMMANDS)


def test_the_old_module_paths_forward_to_the_same_main():
    for old in ("sea_acceptance", "detector_roc", "plant_speed", "c_host_speed", "compare_runs"):
        forwarder = importlib.import_module(f"cosim.studies.{old}")
        assert forwarder.main in [importlib.import_module(m).main for m, _ in COMMANDS.values()], old


def test_python_m_cosim_runs_a_command_in_a_fresh_process():
    r = subprocess.run([sys.executable, "-m", "cosim", "golden", "--help"], capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    assert r.returncode == 0 and "golden" in r.stdout


def test_the_console_script_is_the_same_entry():
    import tomllib
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {"cosim": "cosim.cli.commands:main"}
