"""Run (or resume) a sweep on Dask: :func:`run_sweep`.

Results: ``OUT/runs/<key>.json`` per run (``key`` = a hash of the run's parameters, written by
the client as each run arrives; a rerun skips the runs that finished, and retries failed ones
unless ``--no-retry-failed``), ``OUT/traces/<key>.csv`` with ``--keep-traces``,
``OUT/results.parquet`` (``results.csv`` without pyarrow) with one row per run,
``OUT/sweep.json`` and the figures in ``OUT/figures/``.
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Optional

from cosim.config.sweep_spec import CONTROLLERS, Spec, load_spec
from cosim.studies.sweep.cluster import (ClusterError, FmuFiles, LocalSweepCluster, check_worker_fmus, check_workers,
                                         completed, dask_task, fmu_files)
from cosim.studies.sweep.plan import expand, make_system
from cosim.studies.sweep.store import SweepResult, clean, load_record, results_table, store_record, write_json, write_table

def run_sweep(spec: Spec | str | Path, out_dir: Optional[Path | str] = None, *, client=None,
              scheduler: Optional[str] = None, n_workers: Optional[int] = None, keep_traces: bool = False,
              plots: bool = True, progress: bool = True, retry_failed: bool = True,
              runs: Optional[list[dict[str, Any]]] = None, on_message=None,
              worker_timeout: float = 60.0, stall_timeout: Optional[float] = 1800.0) -> SweepResult:
    """Run (or resume) a sweep; return its table. ``client``: an existing ``distributed.Client``
    (else one is made: on ``scheduler`` if given, otherwise on a new LocalCluster of ``n_workers``
    single-threaded worker processes, default one per core). ``runs``: a subset of ``expand(spec)``.

    Before anything is submitted every worker is checked (:func:`check_workers`, then
    :func:`check_worker_fmus` once the FMUs are uploaded). No wait is unbounded: connecting and the
    checks give up after ``worker_timeout`` s, and the sweep stops with :class:`ClusterError` when no
    worker is left for ``worker_timeout`` s or no run finishes for ``stall_timeout`` s (None: no
    limit); the runs that finished are stored, so a rerun resumes.
    """
    from cosim.fmus.builder import FMUS, ensure_built
    say = on_message or (lambda text: print(text, file=sys.stderr))
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    out_dir = Path(out_dir) if out_dir is not None else Path("results") / "sweeps" / spec.name
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = expand(spec) if runs is None else runs

    done: dict[str, dict[str, Any]] = {}
    todo = []
    for run in runs:
        rec = load_record(out_dir, run["key"])
        if rec is not None and (rec.get("ok") or not retry_failed):
            done[run["key"]] = rec
        else:
            todo.append(run)

    elapsed, n_workers_used = 0.0, None
    if todo:
        used = {r["controller"] for r in todo}
        names = [spec_["fmu"] for spec_ in spec.case.fmus.values() if spec_["fmu"] is not None]
        names += [(spec.case.controllers.get(c) or CONTROLLERS[c]).fmu for c in sorted(used)]
        ensure_built([n for n in dict.fromkeys(names) if n in FMUS], quiet=True)
        systems = {r["key"]: make_system(spec.case, r) for r in todo}
        files, upload_names = fmu_files(s for s, _ in systems.values())
        plugin = FmuFiles(files)
        for key, (system, ft) in systems.items():
            fmus = tuple(replace(f, fmu=Path(upload_names[Path(f.fmu)])) for f in system.fmus)
            systems[key] = (replace(system, fmus=fmus), ft)

        own_cluster = own_client = None
        try:
            if client is None:
                from distributed import Client
                if scheduler:
                    try:
                        client = own_client = Client(scheduler, timeout=worker_timeout)
                    except (OSError, TimeoutError) as exc:
                        raise ClusterError(f"cannot reach the Dask scheduler at {scheduler} within "
                                           f"{worker_timeout:g} s ({type(exc).__name__}: {exc})") from None
                else:
                    own_cluster = LocalSweepCluster(n_workers or os.cpu_count() or 1)
                    client = own_cluster.__enter__()
            check_workers(client, timeout=worker_timeout)
            client.register_plugin(plugin)
            check_worker_fmus(client, plugin, timeout=worker_timeout)
            n_workers_used = len(client.scheduler_info().get("workers", {}))
            start = time.perf_counter()
            futures = [client.submit(dask_task, r, *systems[r["key"]], plugin.name, keep_traces,
                                     key=f"sweep-run-{r['key']}-{plugin.digest}", pure=False) for r in todo]
            bar = None
            if progress:   # a bar on a terminal, a line every 10 % elsewhere
                from cosim.output.progress import progress as make_progress
                bar = make_progress(len(runs), f"sweep {spec.name}", unit="runs", initial=len(done))
            try:
                _gather(client, futures, dict(zip((f.key for f in futures), todo)), out_dir, done, bar, say,
                        worker_timeout, stall_timeout)
            finally:
                if bar is not None:
                    bar.close()
                unfinished = [f for f in futures if not f.done()]
                if unfinished and own_client is None and own_cluster is None:   # the caller's client: leave it without our tasks
                    client.cancel(unfinished)
            elapsed = time.perf_counter() - start
        finally:
            if own_client is not None:
                own_client.close()
            if own_cluster is not None:
                own_cluster.__exit__(None, None, None)

    return _write_outputs(spec, runs, len(todo), done, out_dir, elapsed, n_workers_used, plots)


def _gather(client, futures, run_of: dict, out_dir: Path, done: dict, bar, say, worker_timeout: float,
            stall_timeout: Optional[float]) -> None:
    """Store each run's record as its future completes (a task that died is a failed record), into ``done``."""
    for fut in completed(client, futures, worker_timeout, stall_timeout):
        try:
            record = fut.result()
        except Exception as exc:  # noqa: BLE001 - the task itself died (e.g. the worker was lost)
            run = run_of[fut.key]
            record = {**run, "ok": False, "error": f"{type(exc).__name__}: {exc}", "metrics": {}, "elapsed_s": None}
        record = store_record(out_dir, record)
        done[record["key"]] = record
        if not record["ok"]:
            msg = f"run {record['key']} failed: {record['error']}"
            if bar is not None:
                from tqdm import tqdm as _t
                _t.write(msg, file=sys.stderr)
            else:
                say(msg)
        if bar is not None:
            bar.update(1)


def _write_outputs(spec: Spec, runs: list, submitted: int, done: dict, out_dir: Path, elapsed: float,
                   n_workers_used: Optional[int], plots: bool) -> SweepResult:
    """The sweep's table (and Monte Carlo aggregate), ``sweep.json`` and figures from every stored record."""
    records = [done[r["key"]] for r in runs if r["key"] in done]
    df = results_table(records)
    table_path = write_table(df, out_dir)
    from cosim.studies.sweep import monte_carlo
    if len(df) and monte_carlo.is_monte_carlo(df):   # N seeds per cell: the per-cell aggregate beside the table
        from cosim.output.atomic import atomic_write
        agg = monte_carlo.aggregate(df)
        atomic_write(out_dir / "monte_carlo.csv", lambda tmp: agg.to_csv(tmp, index=False))
    result = SweepResult(df, submitted, len(runs) - submitted, int((~df["ok"].astype(bool)).sum()) if len(df) else 0,
                         elapsed, out_dir, table_path)
    write_json(out_dir / "sweep.json", clean({
        "spec": str(spec.path) if spec.path else None, "description": spec.description, "base_case": spec.case.name,
        "stop_time": spec.stop_time, "coupling": spec.coupling, "runs": len(runs), "executed": result.submitted,
        "skipped": result.skipped, "failed": result.failed, "elapsed_s": elapsed,
        "runs_per_minute": result.runs_per_minute,
        "workers": n_workers_used,
        "table": table_path.name}))
    if plots and len(df):
        from cosim.studies.sweep import plots as sweep_plots
        result.figures = sweep_plots.make_figures(df, out_dir / "figures", title=f"{spec.name}: {spec.description}")
    return result
