"""A campaign's result: the table of rows, its summary, and the files of a result set.

``results.csv`` (floats at full precision), ``summary.md`` and, with the ``parquet`` extra,
``results.parquet`` are written atomically (:mod:`clgp_casadi.safe_output`); ``clgp campaign``
adds ``results.jsonl`` as the runs finish.  The rows are sorted by run id.
"""
from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from clgp_casadi.errors import ClgpError


@dataclass(frozen=True)
class CampaignResult:
    """The table (rows sorted by run id) and how it was produced."""

    name: str
    rows: tuple[dict[str, Any], ...]
    executor: str
    workers: int
    wall_s: float
    columns: tuple[str, ...] = field(default=())
    #: Runs in the configuration; more than ``len(rows)`` when the campaign was interrupted.
    planned: int = -1

    @property
    def interrupted(self) -> bool:
        """True when the campaign stopped before every planned run finished (e.g. Ctrl-C)."""
        return 0 <= self.planned != len(self.rows)

    @property
    def all_passed(self) -> bool:
        """True when every run finished without error and passed its verification."""
        return all(r.get("status") == "ok" and r.get("passed") for r in self.rows)

    @property
    def runs_per_minute(self) -> float:
        """Throughput, 60 * runs / wall_s (NaN before any wall time was measured)."""
        return 60.0 * len(self.rows) / self.wall_s if self.wall_s > 0 else float("nan")

    def worst_first(self) -> list[dict[str, Any]]:
        """Failed runs first, then most violations, lowest trajectory fraction, largest error."""
        def key(r: dict[str, Any]) -> tuple[Any, ...]:
            frac = r.get("trajectory_decrease_fraction")
            return (r.get("status") == "ok", bool(r.get("passed")), -(r.get("violations") or 0),
                    1.0 if frac is None else frac, -(r.get("avg_tracking_error_pct") or 0.0), r["run_id"])
        return sorted(self.rows, key=key)

    def summary_text(self, top: int = 10) -> str:
        """The summary: a head line (runs, failures, executor, workers, wall time, runs/min)
        and a Markdown table of the worst runs (:meth:`worst_first`).

        Parameters
        ----------
        top : int, optional
            Rows in the table (default 10).

        Returns
        -------
        str
            The text.
        """
        n_fail = sum(1 for r in self.rows if not (r.get("status") == "ok" and r.get("passed")))
        done = f" (interrupted: {len(self.rows)} of {self.planned} runs)" if self.interrupted else ""
        head = (f"campaign {self.name}{done}: {len(self.rows)} runs, {n_fail} failed or unverified; "
                f"{self.executor} executor, {self.workers} workers, {self.wall_s:.1f} s "
                f"({self.runs_per_minute:.1f} runs/min)")
        cols = ["run_id", "plant", "case", "gains", "gamma", "rho", "disturbance_scale", "amplitude", "omega",
                "seed", "status", "violations", "max_vdot_over_e2", "trajectory_decrease_fraction",
                "avg_tracking_error_pct"]
        lines = [head, "", "worst runs first:", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for r in self.worst_first()[:top]:
            lines.append("| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
        return "\n".join(lines)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)


def table_columns(rows: Sequence[dict[str, Any]]) -> tuple[str, ...]:
    """The columns of ``rows``: the first row's keys in order, then every other key sorted.

    Parameters
    ----------
    rows : sequence of dict
        The table.

    Returns
    -------
    tuple of str
        The column names.
    """
    first = list(rows[0]) if rows else []
    rest = sorted({k for r in rows for k in r} - set(first))
    return tuple(first + rest)


#: The files of a campaign's result set in its output directory.
RESULT_FILES = ("results.csv", "summary.md", "summary.json", "results.jsonl", "results.parquet")


def check_parquet() -> None:
    """Raise a :class:`ClgpError` naming ``parquet`` unless pyarrow is importable (checked before any run).

    Raises
    ------
    ClgpError
        pyarrow is not installed.
    """
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        raise ClgpError("parquet", "needs pyarrow: pip install 'clgp-casadi[parquet]'") from None


def write_outputs(result: CampaignResult, out_dir: str | Path, *, parquet: bool = False) -> list[Path]:
    """Write results.csv (all rows, by run id; floats at full precision), summary.md and summary.json, atomically.

    Each file is written to a temporary file and renamed over the old one
    (:func:`~clgp_casadi.safe_output.atomic_write`): a failed write keeps the old file.

    Parameters
    ----------
    result : CampaignResult
    out_dir : str or Path
        Created if missing.
    parquet : bool
        Also write results.parquet (needs the ``parquet`` extra, pyarrow).

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ClgpError
        ``parquet`` requested without pyarrow installed, or a file that cannot be written.
    """
    import io
    import json

    from clgp_casadi.campaign.summary import summary_json, table_cell
    from clgp_casadi.safe_output import atomic_write, atomic_write_text
    from clgp_casadi.versions import plain_json

    if parquet:
        check_parquet()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO(newline="")
    writer = csv.DictWriter(buf, fieldnames=list(result.columns))
    writer.writeheader()
    for r in result.rows:
        writer.writerow({k: ("" if r.get(k) is None else repr(r[k]) if isinstance(r.get(k), float)
                             else table_cell(r[k])) for k in result.columns})
    summary = json.dumps(plain_json(summary_json(result, top=len(result.rows))), indent=2, allow_nan=False) + "\n"
    paths = [atomic_write_text(out / "results.csv", buf.getvalue(), "--out"),
             atomic_write_text(out / "summary.md", result.summary_text(top=len(result.rows)) + "\n", "--out"),
             atomic_write_text(out / "summary.json", summary, "--out")]
    if not parquet:
        return paths
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([{k: table_cell(r.get(k)) for k in result.columns} for r in result.rows])
    return paths + [atomic_write(out / "results.parquet", lambda tmp: pq.write_table(table, tmp), "--out")]
