"""``python -m cosim.plot RESULTS_DIR SIGNAL [SIGNAL ...] [--out FILE] [--show]``: any signals of every
controller in a results folder, one panel per signal, twins faint, units from the FMUs' model
descriptions (the work is in :mod:`cosim.studies.figures.signal_panels`)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.cli.options import command, fail
from cosim.cli.provenance import version_text

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m cosim.plot",
        description="Plot signals of every controller in a results folder of python -m cosim.master "
                    "(<controller>.csv, twin/, summary.json): one panel per signal, the fault-free twins "
                    "dotted, units from the FMUs' model descriptions (radians drawn in degrees).",
        epilog="Exit status: 0 written (or shown), 2 a folder that is not a results folder or a signal it does "
               "not have (the message lists the closest ones).")
    p.add_argument("results", type=Path, metavar="RESULTS_DIR", help="a folder written by python -m cosim.master")
    p.add_argument("signals", nargs="+", metavar="SIGNAL",
                   help="a column such as plant.psi or controller.T1, or a variable one instance has (psi, T1)")
    p.add_argument("--out", type=Path, metavar="FILE",
                   help="the figure file (PNG, SVG or PDF by its suffix; default RESULTS_DIR/signals.png)")
    p.add_argument("--show", action="store_true", help="also open the figure in a window (needs a display)")
    p.add_argument("--version", action="version", version=version_text())
    return p


@command(_parser)
def main(args) -> int:
    """Command-line entry point (``main(argv=None)``); returns the exit status."""
    from cosim.studies.figures.signal_panels import SignalError, read_results_folder, resolve_signals, signal_units, signals_figure

    try:
        results = read_results_folder(args.results)
        signals = resolve_signals(results, args.signals)
    except SignalError as exc:
        return fail(2, str(exc))
    out = args.out if args.out is not None else args.results / "signals.png"
    if out.suffix.lower() not in (".png", ".svg", ".pdf"):
        return fail(2, f"--out {out}: give a .png, .svg or .pdf file")
    if not out.parent.is_dir():
        return fail(2, f"--out {out}: the folder {out.parent} does not exist")
    if args.show:
        import matplotlib
        try:
            matplotlib.use("TkAgg")
        except Exception:  # noqa: BLE001 - no display toolkit: say so, still write the file
            print("cannot open a window here (no display toolkit); writing the file only", file=sys.stderr)
    fig = signals_figure(results, signals, signal_units(results, signals))
    try:
        fig.savefig(out, dpi=120, bbox_inches="tight", pad_inches=0.15)
    except OSError as exc:
        return fail(2, f"--out {out}: cannot be written: {exc.strerror or exc}")
    print(out)
    if args.show:
        import matplotlib.pyplot as plt
        plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
