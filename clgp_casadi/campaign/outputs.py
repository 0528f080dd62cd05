"""A campaign's result: the table of rows, its summary, and the files of a result set.

``results.csv`` (floats at full precision), ``summary.md`` and, with the ``parquet`` extra,
``results.parquet`` are written atomically (:mod:`clgp_casadi.safe_output`); ``clgp campaign``
adds ``results.jsonl`` as the runs finish.  The rows are sorted by run id.
"""
from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from clgp_casadi.campaign.result import CampaignResult
from clgp_casadi.errors import ClgpError

__all__ = ["RESULT_FILES", "CampaignResult", "check_parquet", "table_columns", "write_outputs"]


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
