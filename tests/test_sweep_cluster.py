"""Sweeps on a cluster fail fast: workers are checked before anything is submitted, no wait is unbounded,
and a long-lived worker runs the FMU build the client ships (loopback clusters, bounded in time)."""
import json
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from cosim import COSIM_DIR
from cosim.studies.sweep import cluster as sweep_cluster, runner
from patched_fmus import heavier_plant

pytestmark = pytest.mark.xdist_group("sweep")   # one local cluster at a time on a 2-core machine

ROOT = Path(__file__).resolve().parent.parent

BLOCK_COSIM = '''
"""Dask preload: this worker's Python cannot import cosim (as on a machine without the project)."""
import sys


class _NoCosim:
    def find_spec(self, name, path=None, target=None):
        if name == "cosim" or name.startswith("cosim."):
            raise ImportError("No module named 'cosim' (blocked by the test)")
        return None


sys.meta_path.insert(0, _NoCosim())
'''


def spec_file(tmp_path: Path, base_case: str, name: str = "tiny") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(textwrap.dedent(f"""
        description = "one 2-s run"
        base_case = "{base_case}"
        stop_time = 2.0
        [fixed]
        controller = "ftmpc"
        fault_info = "oracle"
        fault_type = "rudder_stuck"
        fault_time = 1.0
        rudder_stuck_angle_deg = 20.0
    """))
    return path


def bounded(fn, timeout_s: float):
    """Call ``fn()`` in a daemon thread; (finished, result or exception) after at most ``timeout_s``."""
    box = {}

    def target():
        try:
            box["result"] = fn()
        except BaseException as exc:  # noqa: BLE001
            box["result"] = exc
    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(timeout_s)
    return not thread.is_alive(), box.get("result")


@pytest.fixture
def cluster():
    from distributed import Client, LocalCluster
    c = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                     scheduler_kwargs={"dashboard": False})   # as cosim.sweep: no warning when 8787 is taken
    client = Client(c)
    yield c, client
    client.close()
    c.close()


def test_a_worker_that_cannot_import_cosim_is_named_and_nothing_is_submitted(fmus, cluster, tmp_path):
    c, client = cluster
    preload = tmp_path / "no_cosim.py"
    preload.write_text(BLOCK_COSIM)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", c.scheduler_address,
                               "--nthreads", "1", "--name", "no-cosim", "--no-dashboard", "--preload", str(preload)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        client.wait_for_workers(2, timeout=60)
        out = tmp_path / "out"
        start = time.monotonic()
        proc = subprocess.run([sys.executable, "-m", "cosim.sweep", str(spec_file(tmp_path, "case1")), "--quiet",
                               "--no-plots", "--scheduler", c.scheduler_address, "--worker-timeout", "30",
                               "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=180)
        elapsed = time.monotonic() - start
    finally:
        worker.terminate()
        worker.wait(timeout=30)
    assert proc.returncode == 3, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: worker no-cosim (tcp://"), proc.stderr
    assert "cannot import cosim.studies.sweep" in lines[0]
    assert not (out / "runs").exists()                                  # nothing was submitted
    assert elapsed < 120


def test_a_scheduler_without_workers_is_reported_within_the_timeout(tmp_path):
    from distributed import LocalCluster
    empty = LocalCluster(n_workers=0, processes=True, dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False})
    try:
        finished, result = bounded(lambda: runner.run_sweep(spec_file(tmp_path, "case1"), tmp_path / "out",
                                                           scheduler=empty.scheduler_address, progress=False,
                                                           plots=False, worker_timeout=3), 90)
    finally:
        empty.close()
    assert finished, "run_sweep waited more than 90 s for a worker that never came"
    assert isinstance(result, sweep_cluster.ClusterError) and "no Dask worker answered within 3 s" in str(result)


def test_the_check_passes_on_a_local_cluster_and_reports_each_worker(cluster):
    c, client = cluster
    reports = sweep_cluster.check_workers(client, timeout=30)
    assert len(reports) == 1
    (report,) = reports.values()
    assert report["missing"] == [] and report["code"]


def test_a_long_lived_worker_runs_the_build_it_is_shipped_not_the_one_it_loaded_first(fmus, cluster, tmp_path):
    c, client = cluster
    case_text = (COSIM_DIR / "cases" / "case1.toml").read_text()
    heavy = heavier_plant(fmus["AUVPlant"], tmp_path / "AUVPlant-heavy.fmu")
    heavy_case = tmp_path / "heavy-case1.toml"
    assert case_text.count('fmu = "AUVPlant"') == 1
    heavy_case.write_text(case_text.replace('fmu = "AUVPlant"', f'fmu = "{heavy}"'))

    def metrics(result):
        (key,) = result.table["key"]
        record = json.loads((result.out_dir / "runs" / f"{key}.json").read_text())
        assert record["ok"], record.get("error")
        return {k: v for k, v in record["metrics"].items() if not k.startswith("solve_time")}

    def run(base, name):
        finished, result = bounded(lambda: runner.run_sweep(spec_file(tmp_path, base, name), tmp_path / name,
                                                           client=client, progress=False, plots=False,
                                                           worker_timeout=30, stall_timeout=300), 400)
        assert finished and not isinstance(result, BaseException), result
        return result

    first = metrics(run("case1", "original"))       # the worker imports the shipped AUVPlant's code
    heavy_on_same_worker = metrics(run(str(heavy_case), "heavy"))
    assert heavy_on_same_worker != first             # before: the old code ran the new FMU
    assert heavy_on_same_worker["max_abs_heading_error_after_fault_deg"] != first[
        "max_abs_heading_error_after_fault_deg"]
    again = metrics(run("case1", "original-again"))  # and back: the original code again, same figures
    assert again == first
