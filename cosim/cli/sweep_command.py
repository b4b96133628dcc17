"""``python -m cosim.sweep SPEC [options]``: fault-tolerance envelope sweeps on Dask (docs/sweeps.md).

The spec's form: :mod:`cosim.config.sweep_spec`; its runs: :mod:`cosim.studies.sweep.plan`; running them:
:mod:`cosim.studies.sweep.runner`; the results: :mod:`cosim.studies.sweep.store` and
:mod:`cosim.studies.sweep.analysis`.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.cli.options import CommandError, check_out_dir, command, fail
from cosim.cli.provenance import version_text
from cosim.config.errors import ConfigError
from cosim.config.sweep_spec import load_spec
from cosim.studies.sweep.analysis import summary_text
from cosim.studies.sweep.cluster import ClusterError
from cosim.studies.sweep.plan import expand, run_label
from cosim.studies.sweep.runner import run_sweep
from cosim.studies.sweep.store import load_record

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m cosim.sweep",
                                description="Run a fault-tolerance envelope sweep (many co-simulations) on Dask.",
                                epilog="Exit status: 0 all runs succeeded, 1 some runs failed, 2 a bad spec or "
                                       "arguments, 3 the cluster cannot run it (a worker check failed, no worker, "
                                       "or no run finished in --stall-timeout), 130 interrupted (finished runs "
                                       "are kept; rerun to resume).")
    p.add_argument("spec", help="a sweep spec .toml (or the name of one in cosim/sweeps/)")
    p.add_argument("--out", type=Path, metavar="DIR", help="output directory (default results/sweeps/<spec>/)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the existing Dask cluster at ADDRESS (e.g. tcp://host:8786) instead of a local one")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local cluster: number of single-threaded worker processes (default: one per core)")
    p.add_argument("--keep-traces", action="store_true", help="also store every run's full trace as traces/<key>.csv")
    p.add_argument("--no-plots", action="store_true", help="table only, no figures")
    p.add_argument("--no-retry-failed", action="store_true", help="on resume, keep failed runs as they are")
    p.add_argument("--dry-run", action="store_true", help="list the runs (and which are done) without running")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no table")
    p.add_argument("--worker-timeout", type=float, default=60.0, metavar="S",
                   help="give up when the scheduler, the workers' checks or any worker at all are missing for S "
                        "seconds (default 60)")
    p.add_argument("--version", action="version", version=version_text(),
                   help="print the project's version (package and git revision) and exit")
    p.add_argument("--stall-timeout", type=float, default=1800.0, metavar="S",
                   help="give up when no run finishes for S seconds (default 1800; 0: no limit)")
    return p


@command(_parser, interrupted="interrupted; finished runs are stored, rerun the same command to resume")
def main(args) -> int:
    """Command-line entry point (``main(argv=None)``); returns the exit status."""
    try:
        spec = load_spec(args.spec)
        runs = expand(spec)
        if args.workers is not None and args.workers < 1:
            raise CommandError(2, "--workers must be >= 1")
        if not args.worker_timeout > 0 or not args.stall_timeout >= 0:
            raise CommandError(2, "--worker-timeout must be > 0 s and --stall-timeout >= 0 s (0: no limit)")
        out_dir = args.out if args.out is not None else Path("results") / "sweeps" / spec.name
        check_out_dir(out_dir)
    except ConfigError as exc:
        return fail(2, str(exc))
    except CommandError as exc:
        return fail(exc.code, str(exc))
    if args.dry_run:
        for r in runs:
            rec = load_record(out_dir, r["key"])
            state = "-" if rec is None else ("done" if rec.get("ok") else "failed")
            print(r["key"], state, run_label(r))
        print(f"{len(runs)} runs", file=sys.stderr)
        return 0
    try:
        result = run_sweep(spec, out_dir, scheduler=args.scheduler, n_workers=args.workers,
                           keep_traces=args.keep_traces, plots=not args.no_plots,
                           progress=not args.quiet, retry_failed=not args.no_retry_failed,
                           runs=runs, worker_timeout=args.worker_timeout,
                           stall_timeout=args.stall_timeout or None)
    except ClusterError as exc:
        return fail(3, str(exc))
    if not args.quiet:
        print(summary_text(result))
    return 1 if result.failed else 0
