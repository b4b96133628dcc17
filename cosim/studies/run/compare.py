"""Compare the CSVs of two results folders column by column: are two versions' runs bit-identical?

    python -m cosim.studies.run.compare RESULTS_A RESULTS_B [--ignore controller.solve_time]

Every ``*.csv`` under A (``<case>/<controller>.csv`` and ``twin/``) is matched with the same path under B;
the columns both have (less ``--ignore``, by default the wall-clock ``controller.solve_time``) must be equal
bit for bit and have as many rows. Columns only one side has are counted, not compared. Exit code 0 when
every file matches, 1 otherwise (each difference listed).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

from cosim.output.pipes import closed_pipe

__all__ = ["compare", "main"]


def compare(a: Path, b: Path, ignore: Sequence[str] = ("controller.solve_time",)) -> list[str]:
    """One line per file: its name, rows, compared and new columns, and the columns that differ."""
    import numpy as np
    import pandas as pd

    lines = []
    files = sorted(p.relative_to(a) for p in Path(a).rglob("*.csv"))
    if not files:
        raise FileNotFoundError(f"no CSV under {a}")
    for rel in files:
        other = Path(b) / rel
        if not other.exists():
            lines.append(f"DIFFERS {rel}: missing in {b}")
            continue
        x, y = pd.read_csv(Path(a) / rel), pd.read_csv(other)
        cols = [c for c in x.columns if c in y.columns and c not in ignore]
        diff = [c for c in cols if len(x) != len(y) or not np.array_equal(x[c].to_numpy(), y[c].to_numpy())]
        tag = "DIFFERS" if diff or len(x) != len(y) else "same"
        lines.append(f"{tag} {rel}: rows {len(x)} / {len(y)}, {len(cols)} columns compared, "
                     f"{len([c for c in y.columns if c not in x.columns])} only in B"
                     + (f"; differ: {', '.join(diff)}" if diff else ""))
    return lines


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cosim.studies.run.compare", description=__doc__.split("\n")[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--ignore", action="append", default=None, help="a column not to compare (repeatable)")
    args = ap.parse_args(argv)
    missing = next((f for f in (args.a, args.b) if not f.is_dir()), None)
    if missing is not None:
        print(f"error: {missing} is not a results folder (no such directory)", file=sys.stderr)
        return 2
    try:
        lines = compare(args.a, args.b, tuple(args.ignore) if args.ignore else ("controller.solve_time",))
    except FileNotFoundError as exc:
        print(f"error: {exc}: not a results folder", file=sys.stderr)
        return 2
    try:
        print("\n".join(lines))
        bad = sum(line.startswith("DIFFERS") for line in lines)
        print(f"{len(lines)} files, {bad} differ")
    except BrokenPipeError:
        return closed_pipe()
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
