"""The fixed-step co-simulation master: ``python -m cosim.master case1|case2|case3|case2_los|case1_sea|path/to/case.toml``.

Runs a case (see :mod:`cosim.config.case`) once per compared controller and writes, atomically, into
the output directory (default ``results/<case>/``): ``<controller>.csv`` (``time`` and every
output of every FMU as ``<instance>.<variable>`` at every communication point, t = 0
included), ``summary.json`` (:mod:`cosim.studies.analysis.metrics`) and the paper's figures (:mod:`cosim.studies.figures.plots`).
Each controller's fault-free twin (:mod:`cosim.engine.twin`: the same system, fault events
removed) is run too, into ``twin/<controller>.csv``, for the ``fault_effect`` metrics
(``--no-twin`` skips it).

The loop is :func:`cosim.engine.loop.run_system`; a system is made by
:func:`cosim.engine.system.build_system`; the options are shared with the libcosim runner
(:mod:`cosim.cli.options`); the run and its files: :func:`cosim.cli.results.run_and_write`.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.cli.options import (
    CommandError,
    Console,
    run_parser,
    build_fmus,
    fail,
    command,
    select_run,
)
from cosim.cli.results import run_and_write
from cosim.cli.set_option import check_settings, parse_settings
from cosim.config.case import COUPLINGS
from cosim.config.errors import ConfigError
from cosim.studies.run.case_run import system_runner
from cosim.engine.system import build_systems

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    parser = run_parser(
        "python -m cosim.master",
        "Run a case of the paper's simulation study (section 4) through the FMUs and write CSVs, summary.json "
        "and figures.",
        out_help="output directory (default: results/<case>/ under the current directory); replaced atomically "
                 "when the run succeeds",
        fault_info_help="override the controllers' fault_info parameter: 'oracle' (the controller is told the "
                        "fault through its fault_* inputs) or 'detect' (its own detector)",
        quiet_help="no progress bar, no table, no FMU warnings (FMU errors and the final error are still shown)")
    parser.add_argument("--coupling", choices=COUPLINGS,
                        help="co-simulation coupling (default: the case's, else jacobi): 'jacobi' steps all FMUs "
                             "on the outputs at t; 'gauss-seidel' steps them in the case's order on the "
                             "freshest outputs")
    parser.add_argument("--no-twin", action="store_true",
                        help="do not run each controller's fault-free twin (the same system with the fault "
                             "events removed); summary.json's fault_effect is then null (about halves the time)")
    return parser


@command(_parser)
def main(args) -> int:
    """Command-line entry point (``main(argv=None)``); returns the exit status."""

    # ---- the case (form), the controllers, the options (exit 2), then the FMUs (exit 1)
    try:
        case, chosen, out_dir, overrides = select_run(args, lambda case: Path("results") / case.name)
        build_fmus(case, chosen)
        described: dict[Path, dict] = {}
        check_settings(case, chosen, parse_settings(args.set), described)
    except CommandError as exc:
        return fail(exc.code, str(exc))
    coupling = args.coupling or case.coupling

    # ---- every system checked against its FMUs before anything runs
    try:
        systems = build_systems(case, chosen, overrides, coupling=coupling, described=described,
                                override_origins={"fault_info": "--fault-info sets fault_info"})
    except ConfigError as exc:
        return fail(2, str(exc))

    console = Console(args.quiet)
    return run_and_write(case, chosen, systems, system_runner(on_log=console.log), out_dir, coupling=coupling,
                         fault_info=args.fault_info, plots=not args.no_plots, quiet=args.quiet, twin=not args.no_twin,
                         described=described, console=console)


if __name__ == "__main__":
    sys.exit(main())
