"""A campaign's result: the table of rows (sorted by run id), how it was produced, its summary text."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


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
