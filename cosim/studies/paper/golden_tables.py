"""Golden results: a few sampled plant states per case and controller, committed in cosim/golden/.

``python -m cosim.golden``            runs the cases and compares with the committed tables
``python -m cosim.golden --update``   regenerates them on purpose (after a deliberate change)
``--from DIR``                       takes the runs from DIR/<case>/ instead (the case's own fault_info)

CI compares the end-to-end runs against these tables (tests/test_cases_e2e.py), so any change
that alters the trajectories is noticed. Tolerances (``TOLERANCE``) are loose enough for
floating-point differences between machines and BLAS builds, tight enough to catch a change of
behaviour: 1 mm in position, 1e-4 rad in heading, 1e-4 m/s and rad/s in the speeds.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from cosim import COSIM_DIR

GOLDEN_DIR = COSIM_DIR / "golden"
CASES = ("case1", "case2", "case3")
STATES = ("x", "y", "psi", "u", "v", "r")
TOLERANCE = {"x": 1e-3, "y": 1e-3, "psi": 1e-4, "u": 1e-4, "v": 1e-4, "r": 1e-4}
SAMPLES = 9
"""sampled times per run: evenly spaced over the run, t = 0 excluded"""


def sample(traces: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """The golden table of one case: SAMPLES times per controller, the six plant states."""
    rows = []
    for controller, df in sorted(traces.items()):
        t = df["time"].to_numpy()
        wanted = np.linspace(t[-1] / SAMPLES, t[-1], SAMPLES)
        idx = [int(np.argmin(np.abs(t - w))) for w in wanted]
        for i in idx:
            rows.append({"controller": controller, "time": round(float(t[i]), 6),
                         **{s: float(df[f"plant.{s}"].iloc[i]) for s in STATES}})
    return pd.DataFrame(rows)


def golden_path(case: str) -> Path:
    return GOLDEN_DIR / f"{case}.csv"


def compare(case: str, traces: dict[str, pd.DataFrame]) -> list[str]:
    """Differences beyond TOLERANCE between a run and the committed table (empty: agrees)."""
    path = golden_path(case)
    if not path.exists():
        return [f"{path} is missing: run python -m cosim.golden --update"]
    golden = pd.read_csv(path)
    problems = []
    for _, row in golden.iterrows():
        df = traces.get(row["controller"])
        if df is None:
            problems.append(f"{case}: no run of controller {row['controller']}")
            continue
        hit = df[np.isclose(df["time"], row["time"], atol=1e-9)]
        if hit.empty:
            problems.append(f"{case} {row['controller']}: no sample at t = {row['time']}")
            continue
        for s in STATES:
            got = float(hit[f"plant.{s}"].iloc[0])
            if not abs(got - row[s]) <= TOLERANCE[s]:
                problems.append(f"{case} {row['controller']} t = {row['time']:g}: {s} = {got:.9g}, "
                                f"golden {row[s]:.9g} (tolerance {TOLERANCE[s]:g})")
    return problems


def main(argv=None) -> int:
    from cosim.studies.run.case_run import run_case
    parser = argparse.ArgumentParser(prog="python -m cosim.golden", description=__doc__.splitlines()[0],
                                     epilog="Takes minutes: runs every chosen case through the master (about a "
                                            "minute a case on a 2-core machine) unless --from DIR; --update "
                                            "rewrites cosim/golden/<case>.csv in place.")
    parser.add_argument("cases", nargs="*", default=list(CASES), help="cases (default: all)")
    parser.add_argument("--update", action="store_true", help="rewrite the committed tables")
    parser.add_argument("--from", dest="source", type=Path, default=None,
                        help="use the runs already in DIR/<case>/ (a master run with the case's own fault_info, "
                             "e.g. python -m cosim.report --keep K writes them to K/detect/) instead of running")
    args = parser.parse_args(argv)
    failed = 0
    for case in args.cases:
        if args.source is not None:
            from cosim.studies.run.results import read_results
            res = read_results(case, args.source / case)
        else:
            res = run_case(case, twin=False)
        if args.update:
            GOLDEN_DIR.mkdir(exist_ok=True)
            sample(res.traces).to_csv(golden_path(case), index=False, float_format="%.10g")
            print(f"wrote {golden_path(case)}")
        else:
            problems = compare(case, res.traces)
            failed += bool(problems)
            print(f"{case}: " + ("agrees with the golden table" if not problems else "\n  ".join(["DIFFERS"] + problems)))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
