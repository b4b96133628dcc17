"""The command line the case runners share (``python -m cosim.master``, ``python -m cosim.libcosim``).

Options, the case and controller selection, the FMU build, one-line errors with an exit status,
and FMU log messages printed without breaking a progress bar.
"""
from __future__ import annotations

import argparse
import functools
import os
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

from cosim.cli.errors import CommandError
from cosim.config.case import load_case
from fmu_controller.settings import FAULT_INFO
from cosim.config.errors import ConfigError
from cosim.hosting.instance import LogMessage

__all__ = ["run_parser", "add_run_arguments", "CommandError", "select_run", "check_out_dir", "build_fmus", "Console", "fail",
           "command"]


RUN_EXIT_STATUS = ("Exit status: 0 success, 2 bad arguments or a bad case/scenario file, 1 a failed run, "
                   "130 interrupted (Ctrl-C; the previous results are left as they were).")


def run_parser(prog: str, description: str, out_help: str, fault_info_help: str,
               quiet_help: str) -> argparse.ArgumentParser:
    """The parser of a case runner (``python -m cosim.master``, ``python -m cosim.libcosim``): the
    shared options of :func:`add_run_arguments` and ``--quiet``; the runner adds its own."""
    from cosim.cli.provenance import version_text

    parser = argparse.ArgumentParser(prog=prog, description=description, epilog=RUN_EXIT_STATUS)
    add_run_arguments(parser, out_help=out_help, fault_info_help=fault_info_help)
    parser.add_argument("--quiet", action="store_true", help=quiet_help)
    parser.add_argument("--version", action="version", version=version_text(),
                        help="print the project's version (package and git revision) and exit")
    return parser


def add_run_arguments(parser: argparse.ArgumentParser, out_help: str, fault_info_help: str) -> None:
    """The options every case runner shares (``python -m cosim.master`` and ``python -m cosim.libcosim``); --quiet is added last."""
    from cosim.config.case import CASES_DIR
    shipped = " | ".join(sorted(p.stem for p in CASES_DIR.glob("*.toml")))
    parser.add_argument("case", help=f"a shipped case, {shipped} (cosim/cases/<name>.toml), or a path to a case .toml")
    parser.add_argument("--controllers", metavar="A,B",
                        help="comma-separated subset of the case's controllers to run (default: all of them)")
    parser.add_argument("--out", metavar="DIR", type=Path, help=out_help)
    parser.add_argument("--no-plots", action="store_true", help="write CSVs and summary.json only, no PNG figures")
    parser.add_argument("--fault-info", choices=FAULT_INFO, help=fault_info_help)
    parser.add_argument("--set", action="append", metavar="INSTANCE.NAME=VALUE", dest="set",
                        help="set a parameter of an instance, checked against its FMU like a case file value "
                             "(e.g. --set plant.dist_N_amp=0 --set controller.horizon=15); repeatable; beats "
                             "the case file and --fault-info")
    parser.add_argument("--seed", type=_seed, metavar="N",
                        help="seed of the plant's random processes (ocean current, sensor noise), 0 <= N < 2^31; "
                             "overrides the case's 'seed' (the same seed gives the same run)")


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not 0 <= value < 2**31:
        raise argparse.ArgumentTypeError(f"{value} is outside [0, 2^31)")
    return value


def select_run(args: argparse.Namespace, default_out: Callable[[Any], Path]):
    """(case, chosen controllers, output folder, parameter overrides) from the shared options.

    ``--set`` values (:mod:`cosim.cli.set_option`) are in the case (other instances) and the overrides
    (the controller instance); check them against the FMUs with ``cosim.cli.set_option.check_settings``
    once they are built. Raises CommandError(2, ...) for a bad case or scenario file, unknown
    controllers, a bad --set or a bad --out.
    """
    from cosim.cli.set_option import apply_settings, parse_settings

    try:
        case = load_case(args.case)
    except ConfigError as exc:
        raise CommandError(2, str(exc)) from None
    case, settings = apply_settings(case, parse_settings(getattr(args, "set", None)))
    if args.controllers is not None:   # given, even as '': never "all of them"
        chosen = [c.strip() for c in args.controllers.split(",") if c.strip()]
        if not chosen:
            raise CommandError(2, f"--controllers {args.controllers!r} names no controller; choose from "
                                  f"{', '.join(case.controllers)} (omit the option to run them all)")
        unknown = [c for c in chosen if c not in case.controllers]
        if unknown:
            raise CommandError(2, f"--controllers: unknown controller(s) {unknown} for {case.name}; "
                                  f"choose from {', '.join(case.controllers)}")
    else:
        chosen = list(case.controllers)
    if getattr(args, "seed", None) is not None:
        from dataclasses import replace
        case = replace(case, seed=args.seed)
    out_dir = args.out if args.out is not None else default_out(case)
    check_out_dir(out_dir)
    overrides = {"fault_info": args.fault_info} if args.fault_info else {}
    overrides.update(settings)
    return case, chosen, out_dir, overrides


def check_out_dir(out_dir: Path, option: str = "--out") -> None:
    """CommandError(2, ...) unless ``out_dir`` is, or can be made as, a directory we may write.

    Refused: an existing file; a path below a file (``results.csv/case1``); a nearest existing
    parent that is not writable.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise CommandError(2, f"{option}: {out_dir} exists and is not a directory")
    for parent in out_dir.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise CommandError(2, f"{option}: {out_dir} is below {parent}, which is a file, not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise CommandError(2, f"{option}: cannot create {out_dir}: {parent} is not writable")
            try:   # os.access says yes to root everywhere: try it (read-only mounts, /proc, quotas)
                tempfile.TemporaryDirectory(dir=parent, prefix=".cosim-out-check-").cleanup()
            except OSError as exc:
                raise CommandError(2, f"{option}: cannot create {out_dir}: cannot write in {parent} ("
                                      f"{exc.strerror or type(exc).__name__})") from None
            break


def build_fmus(case, chosen: Sequence[str]) -> None:
    """Build the project's FMUs the chosen systems use, when missing or stale; CommandError(1, ...) on failure."""
    from cosim.fmus.builder import FMUS, ensure_built

    names = [n for n in case.fmu_names(chosen) if n in FMUS]
    try:
        ensure_built(names, quiet=True)
    except Exception as exc:  # noqa: BLE001 - any build failure ends the run
        raise CommandError(1, f"could not build the FMUs {names}: {type(exc).__name__}: {exc}") from None


class Console:
    """Prints to stderr without breaking a tqdm bar."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.bar = None

    def write(self, text: str) -> None:
        if self.bar is not None:
            from tqdm import tqdm
            tqdm.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr)

    def log(self, msg: LogMessage) -> None:
        if msg.status in ("ERROR", "FATAL", "DISCARD") or (msg.status == "WARNING" and not self.quiet):
            self.write(f"[{msg.instance}] FMU {msg.status}: {msg.message.rstrip()}")


def fail(code: int, message: str) -> int:
    """Print ``error: message`` (a file's several problems stay one per line) and return ``code``."""
    lines = [" ".join(line.split()) for line in str(message).splitlines() if line.strip()] or [""]
    print("error: " + "\n  ".join(lines), file=sys.stderr)
    return code


def command(make_parser: Callable[[], argparse.ArgumentParser],
            interrupted: str = "interrupted; no results written") -> Callable:
    """Make ``main(argv=None) -> exit status`` from ``body(args) -> exit status``.

    The arguments are parsed with ``make_parser()`` (``--help`` returns 0 and a usage error 2
    instead of raising SystemExit), and Ctrl-C anywhere in the body returns 130 with the one line
    ``interrupted`` (the case runners' body, :func:`cosim.cli.results.run_and_write`, reports an
    interrupted run itself; this catches the interrupts before and after it).
    """
    def decorate(body: Callable[[argparse.Namespace], int]) -> Callable[..., int]:
        @functools.wraps(body)
        def main(argv: Optional[Sequence[str]] = None) -> int:
            try:
                args = make_parser().parse_args(argv)
            except SystemExit as exc:   # argparse: --help (0) or a usage error (2)
                return int(exc.code or 0)
            try:
                return body(args)
            except KeyboardInterrupt:
                return fail(130, interrupted)
            except BrokenPipeError:
                from cosim.output.pipes import closed_pipe
                return closed_pipe()
        return main
    return decorate
