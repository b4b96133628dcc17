"""Issue 27: a Python FMU never shadows or replaces the host process's own modules.

The README's main job (``python -m cosim.master case2``) leaves ``build/`` with AUVPlant, FTMPC and
Guidance; its test command, run next, failed 290 times with ``No module named
'fmu_controller.fmus.bftc'``: a test had loaded FTMPC.fmu in-process, which imported the project's
packages from the FMU's extracted folder into ``sys.modules`` under their own names; once that folder
was deleted, a later build of BFTC.fmu in the same process could not import its script. The FMUs now
import their bundled code under a private name (``fmu_common/bundle.py``). Each test runs in a fresh
interpreter, as a host would.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from patched_fmus import heavier_plant

ROOT = Path(__file__).resolve().parent.parent

RAW_FMU = r'''
import shutil, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

def load(path, name="x"):
    """An instance of the FMU at ``path`` through FMPy's raw API, initialised; (slave, its folder)."""
    md = read_model_description(path)
    folder = extract(path)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
    slave.instantiate(); slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode(); slave.exitInitializationMode()
    return slave, folder, {v.name: v.valueReference for v in md.modelVariables}

def free(slave, folder):
    slave.terminate(); slave.freeInstance(); shutil.rmtree(folder)

def acceleration(path):
    """du/dt of the plant at rest under T3 = 100 N over one 0.01 s step: (m - X_udot) shows in it."""
    slave, folder, vr = load(path, "p")
    slave.setReal([vr["T3"]], [100.0])
    slave.doStep(0.0, 0.01)
    du = slave.getReal([vr["u"]])[0] / 0.01
    free(slave, folder)
    return du
'''


def run_host(code: str, tmp_path: Path, timeout: float = 600, **env) -> dict:
    """Run ``code`` (after RAW_FMU) in a fresh interpreter; its last stdout line is JSON, returned."""
    script = tmp_path / "host.py"
    script.write_text(RAW_FMU + textwrap.dedent(code))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=timeout,
                          cwd=tmp_path, env={**os.environ, **env})
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_after_an_fmu_was_freed_and_its_folder_deleted_the_host_imports_and_builds_every_fmu(fmus, tmp_path):
    """Done-when 2: load FTMPC.fmu with FMPy, free it, delete its folder, then import fmu_controller.fmus.bftc
    and build every FMU in that process (BFTC's build imports its script)."""
    out = run_host(f'''
        import json
        slave, folder, vr = load({str(fmus["FTMPC"])!r})
        slave.doStep(0.0, 0.01)
        free(slave, folder)
        import fmu_controller.fmus.bftc, auv_model.model, fmu_common.fmi2, fmu_plant.plant
        import cosim.studies.speed.breakdown, cosim.master                     # the project's other layers too
        from cosim.fmus.builder import ensure_built
        built = ensure_built(force=True)
        print(json.dumps({{"bftc": fmu_controller.fmus.bftc.__file__, "built": sorted(built),
                           "private": sorted({{m.split(".")[0] for m in sys.modules if m.startswith("_auvfmu_")}})}}))
    ''', tmp_path, COSIM_BUILD_DIR=str(tmp_path / "build"))
    assert Path(out["bftc"]).is_relative_to(ROOT)                    # the installed package, not an FMU's copy
    assert {"AUVPlant", "FTMPC", "BFTC", "Guidance"} <= set(out["built"])
    assert len(out["private"]) == 1                                  # FTMPC's code, under its private name


def test_the_host_keeps_its_own_modules_and_sys_path_whichever_is_loaded_first(fmus, tmp_path):
    """Modules imported before an FMU stay the same objects; modules imported after come from the installed
    packages; sys.path is as it was."""
    out = run_host(f'''
        import json
        import auv_model.parameters as before
        path_before = list(sys.path)
        paths = {json.dumps({n: str(fmus[n]) for n in ("AUVPlant", "FTMPC", "BFTC", "Guidance")})}
        slaves = [load(path, name) for name, path in paths.items()]
        for slave, folder, vr in slaves:
            slave.doStep(0.0, 0.01)
        import auv_model.parameters as after, fmu_controller.bftc, fmu_common, pythonfmu
        mine = [m.__file__ for m in (after, fmu_controller.bftc, fmu_common)]
        for slave, folder, vr in slaves:
            free(slave, folder)
        print(json.dumps({{"same": before is after, "path": sys.path == path_before, "mine": mine,
                           "pythonfmu": pythonfmu.__file__}}))
    ''', tmp_path)
    assert out["same"] and out["path"]
    assert all(Path(f).is_relative_to(ROOT) for f in out["mine"]), out["mine"]
    assert "resources" not in Path(out["pythonfmu"]).parts              # the host's pythonfmu, not the bundled one


def test_each_fmu_runs_the_code_it_was_built_with_whatever_the_host_imported(fmus, tmp_path):
    """A plant FMU built with twice the mass, loaded after the host imported the installed model and
    after the normal plant FMU was loaded, accelerates as its own Table 1 says; and the other way round."""
    heavy = heavier_plant(fmus["AUVPlant"], tmp_path / "Heavy.fmu")
    out = run_host(f'''
        import json
        import auv_model.parameters as table
        normal = acceleration({str(fmus["AUVPlant"])!r})
        heavier = acceleration({str(heavy)!r})
        normal_again = acceleration({str(fmus["AUVPlant"])!r})
        print(json.dumps({{"normal": normal, "heavier": heavier, "again": normal_again}}))
    ''', tmp_path)
    assert out["normal"] > 0 and out["again"] == out["normal"]
    # m - X_udot: 30.5 + 0.93 kg against 61 + 0.93 kg (Table 1), the same thrust: about 1.95x slower
    assert 1.8 < out["normal"] / out["heavier"] < 2.1, out


def test_a_host_that_loads_an_fmu_first_then_imports_gets_its_installed_model(fmus, tmp_path):
    heavy = heavier_plant(fmus["AUVPlant"], tmp_path / "Heavy.fmu")
    out = run_host(f'''
        import json
        heavier = acceleration({str(heavy)!r})
        import auv_model.parameters as table
        print(json.dumps({{"file": table.__file__, "source": open(table.__file__).read().count('_p(30.5, "kg"')}}))
    ''', tmp_path)
    assert Path(out["file"]).is_relative_to(ROOT) and out["source"] == 1


@pytest.mark.slow
def test_the_readme_main_job_then_the_test_suite_in_one_worker(fmus, tmp_path):
    """The state the README's first command leaves (a build folder with only the main job's FMUs), then what
    one test worker did with it: a test loads FTMPC.fmu in-process before anything imports the project (its
    folder deleted with the test's tmp folder), then the session fixture builds the missing FMUs and a case
    with BFTC runs in that process. On the old binary the build failed: No module named
    'fmu_controller.fmus.bftc'."""
    build = tmp_path / "build"
    build.mkdir()
    for name in ("AUVPlant", "FTMPC", "Guidance"):           # what python -m cosim.master case2 leaves
        shutil.copy2(fmus[name], build / f"{name}.fmu")
    out = run_host(f'''
        import json
        slave, folder, vr = load({str(build / "FTMPC.fmu")!r})
        slave.doStep(0.0, 0.01)
        free(slave, folder)
        from cosim.fmus.builder import ensure_built
        built = ensure_built()
        from cosim.studies.run.case_run import run_case
        run = run_case("case3", ["bftc"], twin=False)
        print(json.dumps({{"built": sorted(built), "rows": len(run.traces["bftc"])}}))
    ''', tmp_path, COSIM_BUILD_DIR=str(build))
    assert "BFTC" in out["built"] and out["rows"] == 6001      # 60 s in 0.01 s steps
