"""The Dask side of a sweep: the task each worker runs, the check that every worker can run it, the FMU
files shipped to the workers (a worker plugin) and a wait on the futures that is never unbounded.

Execution: a ``distributed.LocalCluster`` with one single-threaded worker process per core (a
pythonfmu FMU runs its Python code in the host's interpreter, so two FMU runs never share a
process at once), or the cluster at ``--scheduler ADDRESS``. The FMUs are built on the client
(``cosim.fmus.builder.ensure_built``) and uploaded to every worker by a worker plugin
(:class:`FmuFiles`), so workers need the project's Python packages installed but neither the
repository nor a shared filesystem.
"""
from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

from cosim.engine.system import System
from cosim.studies.sweep.point import run_point

def _worker_fmu_dir(plugin_name: str) -> Optional[Path]:
    from distributed import get_worker

    plugin = get_worker().plugins.get(plugin_name)
    if plugin is None:
        raise RuntimeError(f"worker plugin {plugin_name!r} (the uploaded FMUs) is not installed on this worker")
    return plugin.directory


def dask_task(run, system, fault_t, plugin_name, keep_trace):
    """What each Dask task executes: find the worker's FMU copies, then :func:`run_point`. Each FMU runs the
    code it bundles under a private name (fmu_common/bundle.py), so a long-lived worker that ran another
    build, or imported the project's packages itself, needs nothing dropped."""
    try:
        fmu_dir = _worker_fmu_dir(plugin_name)
    except Exception as exc:  # noqa: BLE001
        return {**run, "ok": False, "error": f"{type(exc).__name__}: {exc}", "metrics": {}, "elapsed_s": 0.0}
    return run_point(run, system, fault_t, fmu_dir, keep_trace)

# ====================================================================== a local cluster
QUIET_LOGGERS = {"distributed.nanny": "ERROR", "distributed.scheduler": "ERROR", "distributed.core": "ERROR"}
"""distributed's loggers held at ERROR while our own local cluster runs: its INFO/WARNING lines
("Worker process still alive after 4.0 seconds, killing" when a worker process takes longer than
the nanny's 4 s to exit on a loaded machine, after every result is stored) say nothing about the
sweep; errors still show."""


class LocalSweepCluster:
    """Context manager: a ``distributed.LocalCluster`` of ``n_workers`` single-threaded worker
    processes and a client on it, quiet on a clean run.

    The scheduler's HTTP server binds a free loopback port (``127.0.0.1:0``) with the dashboard off:
    distributed otherwise listens on 8787 even with ``dashboard_address=None`` and warns "Port 8787
    is already in use" whenever another cluster holds it. The loggers of ``QUIET_LOGGERS`` are
    held at ERROR until the cluster is closed (with a 30 s timeout for the workers to exit).
    """

    def __init__(self, n_workers: int):
        self.n_workers = n_workers
        self.cluster = self.client = None
        self._levels: dict[str, int] = {}

    def __enter__(self):
        import logging

        from distributed import Client, LocalCluster

        for name, level in QUIET_LOGGERS.items():
            logger = logging.getLogger(name)
            self._levels[name] = logger.level
            logger.setLevel(level)
        try:
            self.cluster = LocalCluster(n_workers=self.n_workers, threads_per_worker=1, processes=True,
                                        dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False})
            self.client = Client(self.cluster)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self.client

    def __exit__(self, exc_type, exc, tb) -> bool:
        import logging

        try:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close(timeout=30)
        finally:
            for name, level in self._levels.items():
                logging.getLogger(name).setLevel(level)
        return False


# ====================================================================== checking the workers
class ClusterError(RuntimeError):
    """The cluster cannot run the sweep (a worker lacks something, no worker, or no progress in time)."""


WORKER_MODULES = ("cosim.studies.sweep.cluster", "fmpy", "numpy", "scipy", "pandas", "casadi")
"""What a worker must import: the task code and what the FMUs' Python code needs."""


def _environment_probe():
    """The function :func:`check_workers` runs on every worker (and on the client, for comparison).

    It is made here, as a local function, so that cloudpickle ships it by value: a worker that cannot
    import ``cosim`` can still run it and say so (a function of this module would fail to unpickle).
    """
    def probe(modules=WORKER_MODULES):
        import hashlib
        import importlib
        import importlib.metadata
        import importlib.util
        import os
        import sys
        from pathlib import Path

        report = {"python": sys.version.split()[0], "missing": [], "version": None, "code": None}
        for name in modules:
            try:
                importlib.import_module(name)
            except BaseException as exc:  # noqa: BLE001 - anything that stops an import is a finding
                report["missing"].append(f"{name} ({type(exc).__name__}: {exc})")
        try:
            report["version"] = importlib.metadata.version("auv-ftmpc-fmu")
        except Exception:  # noqa: BLE001
            pass
        try:
            spec = importlib.util.find_spec("cosim")
            root = Path(spec.origin).parent if spec and spec.origin else None
        except BaseException:  # noqa: BLE001
            root = None
        if root is not None:
            digest = hashlib.sha256()
            for path in sorted(root.rglob("*.py")):
                if "__pycache__" not in path.parts:
                    digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
            report["code"] = digest.hexdigest()[:16]
            report["where"] = str(root)
        report["host"] = f"{os.uname().nodename}:{os.getpid()}"
        return report
    return probe


def _fmu_probe():
    """Run on each worker after the plugin is registered: {file: sha256} of its FMU copies (None: no plugin)."""
    def probe(plugin_name, dask_worker=None):
        import hashlib
        from pathlib import Path

        plugin = dask_worker.plugins.get(plugin_name) if dask_worker is not None else None
        directory = getattr(plugin, "directory", None)
        if directory is None:
            return None
        return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in Path(directory).glob("*.fmu")}
    return probe


def _worker_label(client, address: str) -> str:
    info = client.scheduler_info().get("workers", {}).get(address, {})
    name = info.get("name")
    return f"worker {name} ({address})" if name not in (None, address) else f"worker {address}"


def check_workers(client, timeout: float = 60.0) -> dict[str, dict[str, Any]]:
    """Check that every worker can run sweep tasks like the client would: it imports ``cosim`` and what the
    FMUs need, and has the client's package version and ``cosim`` code. Returns the reports by address.

    Raises :class:`ClusterError` naming each worker and what it lacks (one line), or when no worker
    answers within ``timeout`` seconds.
    """
    probe = _environment_probe()
    here = probe()
    try:
        client.wait_for_workers(1, timeout=timeout)
        reports = client.run(probe, on_error="return", callback_timeout=timeout)
    except (TimeoutError, OSError) as exc:
        raise ClusterError(f"no Dask worker answered within {timeout:g} s ({type(exc).__name__}: {exc})") from None
    problems = []
    for address, report in sorted(reports.items()):
        who = _worker_label(client, address)
        if isinstance(report, BaseException):
            problems.append(f"{who}: the check itself failed ({type(report).__name__}: {report})")
            continue
        if report["missing"]:
            problems.append(f"{who} cannot import {', '.join(report['missing'])}")
        elif report["version"] != here["version"]:
            problems.append(f"{who} has auv-ftmpc-fmu {report['version']}, the client {here['version']}")
        elif report["code"] != here["code"]:
            problems.append(f"{who} runs other cosim code ({report.get('where')}, fingerprint {report['code']}; "
                            f"the client's is {here['code']})")
    if problems:
        raise ClusterError("; ".join(problems) + ": install the same version of the project on every worker "
                           "(pip install -e '.[test]' or the same wheel)")
    return reports


def check_worker_fmus(client, plugin: "FmuFiles", timeout: float = 60.0) -> None:
    """After ``client.register_plugin(plugin)``: every worker holds the FMU files the client ships, byte for
    byte. Raises :class:`ClusterError` naming the worker and the missing or different files."""
    import hashlib

    expected = {name: hashlib.sha256(data).hexdigest() for name, data in plugin.files.items()}
    try:
        reports = client.run(_fmu_probe(), plugin.name, on_error="return", callback_timeout=timeout)
    except (TimeoutError, OSError) as exc:
        raise ClusterError(f"the workers did not report their FMU copies within {timeout:g} s "
                           f"({type(exc).__name__}: {exc})") from None
    problems = []
    for address, got in sorted(reports.items()):
        who = _worker_label(client, address)
        if isinstance(got, BaseException):
            problems.append(f"{who}: could not list its FMU copies ({type(got).__name__}: {got})")
        elif got is None:
            problems.append(f"{who} has no FMU plugin {plugin.name!r} installed")
        else:
            bad = sorted(n for n, h in expected.items() if got.get(n) != h)
            if bad:
                problems.append(f"{who} lacks or has different copies of {', '.join(bad)}")
    if problems:
        raise ClusterError("; ".join(problems))


# ====================================================================== FMUs to the workers
try:
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPlugin
except ImportError:  # pragma: no cover - dask is a dependency; keeps the spec tools importable
    _WorkerPlugin = object


class FmuFiles(_WorkerPlugin):
    """A worker plugin carrying the FMU files: ``setup`` writes them into the worker's local directory.

    Registered once per sweep (``client.register_plugin``); workers that join later get it too.
    Keyed by the files' content hash, so a rebuilt FMU gets a fresh directory.
    """

    def __init__(self, files: Mapping[str, bytes]):
        self.files = dict(files)
        digest = hashlib.sha256()
        for name in sorted(self.files):
            digest.update(name.encode() + b"\0" + hashlib.sha256(self.files[name]).digest())
        self.digest = digest.hexdigest()[:16]
        self.name = f"auv-ftmpc-fmus-{self.digest}"
        self.directory: Optional[Path] = None

    def setup(self, worker):
        directory = Path(worker.local_directory) / "fmus" / self.digest
        directory.mkdir(parents=True, exist_ok=True)
        for name, data in self.files.items():
            target = directory / name
            if not target.exists() or target.stat().st_size != len(data):
                tmp = directory / f".{name}.{os.getpid()}.tmp"
                tmp.write_bytes(data)
                os.replace(tmp, target)
        self.directory = directory

def fmu_files(systems: Iterable[System]) -> tuple[dict[str, bytes], dict[Path, str]]:
    """The FMU files the systems use, by upload name (content hash + file name), and the path -> name map."""
    files, names = {}, {}
    for system in systems:
        for f in system.fmus:
            path = Path(f.fmu)
            if path not in names:
                data = path.read_bytes()
                name = f"{hashlib.sha256(data).hexdigest()[:12]}-{path.name}"
                files[name], names[path] = data, name
    return files, names


def completed(client, futures: list, worker_timeout: float, stall_timeout: Optional[float]):
    """Yield the futures as they finish, like ``distributed.as_completed``, but never wait unbounded:
    :class:`ClusterError` when the cluster has had no worker for ``worker_timeout`` s, or when no future
    has finished for ``stall_timeout`` s."""
    from distributed import wait

    pending = set(futures)
    last_progress = last_worker = time.monotonic()
    while pending:
        try:
            finished, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
        except TimeoutError:
            finished = set()
        now = time.monotonic()
        if finished:
            last_progress = now
            yield from list(finished)
            continue
        if client.scheduler_info().get("workers"):
            last_worker = now
        elif now - last_worker > worker_timeout:
            raise ClusterError(f"the cluster has had no worker for {worker_timeout:g} s; {len(pending)} run(s) "
                               f"not done (finished runs are stored: rerun to resume)")
        if stall_timeout is not None and now - last_progress > stall_timeout:
            raise ClusterError(f"no run finished in {stall_timeout:g} s; {len(pending)} run(s) not done "
                               f"(a stuck worker? finished runs are stored: rerun to resume)")
