"""Print the model parameters and the FTMPC tube of each case as Markdown: ``python -m cosim.describe``.

``python -m cosim.describe case-file --out docs/case_file.md`` writes the case-file reference
(:mod:`cosim.studies.paper.case_reference`).

The tables in docs/model.md and docs/ftmpc.md, and docs/bftc.md and docs/guidance.md (the
modules' docstrings, ``describe bftc`` / ``describe guidance``), are this command's output, so
they cannot drift from the code.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from auv_model.parameters import AUVParameters
from fmu_controller.mpc.tube_mpc import MPCSettings, TubeMPC

CASES = {  # (Tm [N], N, disturbance bound d_bar) of the paper's sections 4.1-4.3
    "case1": (50.0, 10, (0.5, 0.3, 0.5)),
    "case2": (70.0, 20, (0.3, 0.3, 0.2)),
    "case3": (90.0, 30, (0.3, 0.3, 0.2)),
}


def parameter_table() -> str:
    rows = ["| symbol | value | unit | source | meaning |", "|---|---|---|---|---|"]
    for p in AUVParameters.describe():
        rows.append(f"| `{p['name']}` | {p['value']:.6g} | {p['unit']} | {p['source']} | {p['description']} |")
    return "\n".join(rows)


def tube_table() -> str:
    rows = ["| case | Tm [N] | N | u_op [m/s] | inputs | rho(A+BK) | S_K box (e_psi [deg], v [m/s], r [deg/s]) "
            "| tightened bounds | eps |", "|---|---|---|---|---|---|---|---|---|"]
    for case, (Tm, N, d_bar) in CASES.items():
        law = TubeMPC(MPCSettings(horizon=N, Tm=Tm, d_bar_X=d_bar[0], d_bar_Y=d_bar[1], d_bar_N=d_bar[2], disturbance_estimation=False))   # the cases: the paper's law
        for name, mode in law.modes.items():
            t = mode.tube
            labels = ["T1", "T2", "delta_R"][:len(mode.inputs)]
            bounds = ", ".join(f"{lab} in [{lo:.3f}, {hi:.3f}]" for lab, lo, hi in zip(labels, t.lb, t.ub))
            box = (math.degrees(t.s_bar[0]), t.s_bar[1], math.degrees(t.s_bar[2]))
            rho = max(abs(np.linalg.eigvals(t.A_K)))
            rows.append(f"| {case} | {Tm:g} | {N} | {law.u_op:.3f} | {name}: {', '.join(labels)} | {rho:.4f} | "
                        f"{box[0]:.2e}, {box[1]:.2e}, {box[2]:.2e} | {bounds} | {t.eps:.3g} |")
    return "\n".join(rows)


def _tables():
    """(name, title, text()) of every table ``all`` prints, in order."""
    import importlib

    from cosim.studies.paper.case_reference import case_file_reference
    doc = lambda name: lambda: importlib.import_module(f"fmu_controller.{name}").__doc__   # noqa: E731
    return [("parameters", "Model parameters", parameter_table), ("tube", "FTMPC tube", tube_table),
            ("bftc", "BFTC", doc("bftc")), ("guidance", "Guidance", doc("guidance")),
            ("case-file", "Case file reference", case_file_reference)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.describe", description=__doc__.splitlines()[0],
                                     epilog="case-file: the case-file reference, docs/case_file.md (from the "
                                            "pydantic schema); --out writes it instead of printing.")
    parser.add_argument("what", nargs="?", choices=["parameters", "tube", "bftc", "guidance", "case-file", "all"],
                        default="all")
    parser.add_argument("--out", type=Path, metavar="FILE", help="write the Markdown into FILE (case-file only)")
    args = parser.parse_args(argv)
    if args.what == "case-file":
        from cosim.studies.paper.case_reference import case_file_reference
        text = case_file_reference()
        if args.out is None:
            print(text, end="")
        else:
            args.out.write_text(text)
            print(f"wrote {args.out}")
        return 0
    if args.out is not None:
        parser.error("--out is for case-file only")
    for what, title, text in _tables():
        if args.what in (what, "all"):
            print(f"## {title}\n\n{text()}\n" if args.what == "all" else text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
