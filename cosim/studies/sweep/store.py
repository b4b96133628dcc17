"""A sweep's results on disk: ``OUT/runs/<key>.json`` per run (written as each run arrives, so a rerun
resumes), ``OUT/traces/<key>.csv`` with ``--keep-traces``, and the table ``OUT/results.parquet``
(``results.csv`` without pyarrow), one row per run."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

from cosim.output.atomic import atomic_write
from cosim.config.sweep_spec import AXES, NUMERIC_AXES

@dataclass
class SweepResult:
    table: Any                      # pandas DataFrame, one row per run of the spec
    submitted: int                  # runs executed by this call
    skipped: int                    # runs found finished in the output directory
    failed: int                     # failed runs among all rows
    elapsed_s: float                # wall time of the executed runs
    out_dir: Path
    table_path: Optional[Path] = None
    figures: list = field(default_factory=list)

    @property
    def runs_per_minute(self) -> Optional[float]:
        return None if self.submitted == 0 or self.elapsed_s <= 0 else 60.0 * self.submitted / self.elapsed_s


def write_json(path: Path, data: Mapping[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=1, allow_nan=False, default=str) + "\n"
    atomic_write(path, lambda tmp: tmp.write_text(text))


def clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    return value


def store_record(out_dir: Path, record: dict[str, Any]) -> dict[str, Any]:
    record = dict(record)
    trace = record.pop("trace", None)
    if trace is not None:
        (out_dir / "traces").mkdir(parents=True, exist_ok=True)
        atomic_write(out_dir / "traces" / f"{record['key']}.csv", lambda tmp: trace.to_csv(tmp, index=False))
        record["trace"] = f"traces/{record['key']}.csv"
    record = clean(record)
    write_json(out_dir / "runs" / f"{record['key']}.json", record)
    return record


def load_record(out_dir: Path, key: str) -> Optional[dict[str, Any]]:
    path = out_dir / "runs" / f"{key}.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None   # a damaged record is redone


def result_row(record: Mapping[str, Any]) -> dict[str, Any]:
    m = record.get("metrics") or {}
    fe = m.get("fault_effect") or {}
    recovery = fe.get("recovery_time_s")
    row = {k: record.get(k) for k in ("key", "case", "stop_time", "coupling", *AXES, "ok", "error")}
    row.update({
        "recovered": bool(record.get("ok")) and bool(fe) and recovery is not None,
        "recovery_time_s": recovery,
        "max_heading_error_deg": fe.get("max_heading_deviation_deg"),
        "steady_offset_deg": fe.get("steady_offset_deg"),
        "max_position_deviation_m": fe.get("max_position_deviation_m"),
        "controllable": m.get("controllable"),
        "not_controllable_samples": m.get("not_controllable_samples"),
    })
    row.update({f"m.{k}": v for k, v in m.items() if k not in ("label", "fault_effect")})
    row.update({f"m.fault_effect.{k}": v for k, v in fe.items()})
    row["elapsed_s"] = record.get("elapsed_s")
    row["host"] = record.get("host")
    return row


def results_table(records: Iterable[Mapping[str, Any]]):
    import pandas as pd

    df = pd.DataFrame([result_row(r) for r in records])
    for col in ("recovery_time_s", "max_heading_error_deg", "steady_offset_deg", "max_position_deviation_m",
                *NUMERIC_AXES):
        if col in df:
            df[col] = pd.to_numeric(df[col], errors="coerce")
    return df


def write_table(df, out_dir: Path) -> Path:
    """results.parquet (with pyarrow) or results.csv, written atomically."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        path = out_dir / "results.csv"
        atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))
    else:
        path = out_dir / "results.parquet"
        atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False))
    return path


def load_results(out_dir: Path | str):
    """The table a sweep wrote (Parquet or CSV)."""
    import pandas as pd

    out_dir = Path(out_dir)
    if (out_dir / "results.parquet").exists():
        return pd.read_parquet(out_dir / "results.parquet")
    if not (out_dir / "results.csv").exists():
        what = "does not exist" if not out_dir.exists() else "holds no results.csv or results.parquet"
        raise MissingResults(f"{out_dir}: {what}: not a sweep's results folder, or its sweep has not finished "
                             f"(python -m cosim.sweep SPEC --out {out_dir} writes them)")
    return pd.read_csv(out_dir / "results.csv")


class MissingResults(FileNotFoundError):
    """A results folder without a sweep's table (the message names the folder and why)."""
