"""Section ``user_loop``: the step-time distribution of :meth:`clgp_casadi.Controller.step` in a
fixed-rate Python loop (examples/realtime_loop.py): the paper plant, case e, N = 100, 1 kHz.

Two placements of the learner: inside each step (``learn="step"``: the stack and window
updates and the refits are in the step's time) and run by the loop after the step in its
own thread (``learn="background"``: the step is ``clgp_step`` alone; the refit blocks the
loop's period instead). Each is measured three times: paced at 1 kHz sleeping between
periods, paced busy-waiting the period (the core never idles, as on a dedicated real-time
core), and back to back. Target: p99 <= 50 us (issue 24). Nothing asserts a time.

    python -m benchmarks --only user_loop [--quick]
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

from benchmarks.common import format_table, header, target

ROOT = Path(__file__).resolve().parent.parent


def _example() -> Any:
    spec = importlib.util.spec_from_file_location("example_realtime_loop", ROOT / "examples" / "realtime_loop.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run(quick: bool = False) -> dict[str, Any]:
    """Median, p99 and max step time (us) per learner placement and pacing.

    Parameters
    ----------
    quick : bool
        10 s of plant time per run instead of the paper's 30 s.

    Returns
    -------
    dict
        ``{"rows": [...], "targets": [...]}``.
    """
    ex = _example()
    seconds = 10.0 if quick else 30.0
    rows = []
    for learn in ("step", "background"):
        for paced, realtime, spin in (("1 kHz, sleep", True, 0.0), ("1 kHz, busy-wait", True, ex.SPIN),
                                      ("no", False, 0.0)):
            r = ex.run(seconds, realtime=realtime, learn=learn, spin=spin)
            rows.append({"learn": learn, "paced": paced, "samples": r["samples"],
                         "median_us": r["median_us"], "p99_us": r["p99_us"], "max_us": r["max_us"],
                         "missed": r["missed"], "fits": r["fits"]})
    print(header("Controller.step in a Python loop (chowdhary2010, case e, N = 100, 1 kHz)"))
    print(format_table(rows, [("learn", "learner", "s"), ("paced", "paced", "s"), ("median_us", "median us", ".1f"),
                              ("p99_us", "p99 us", ".1f"), ("max_us", "max us", ".0f"), ("missed", "missed", "d")]))
    paced = {(r["learn"], r["paced"]): r for r in rows if r["paced"] != "no"}
    targets = [target(f"Controller.step p99 at 1 kHz ({how}), learn={k}", paced[(k, f"1 kHz, {how}")]["p99_us"],
                      50.0, higher_is_better=False, unit="us")
               for k in ("step", "background") for how in ("sleep", "busy-wait")]
    return {"rows": rows, "targets": targets}


def main(argv: list[str] | None = None) -> int:
    run(quick="--quick" in (argv or sys.argv[1:]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
