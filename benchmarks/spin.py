"""``python -m benchmarks.spin K N``: a CPU-bound pure-Python loop of N iterations in each of K
child processes at once (``python -m benchmarks.spin --loop N``: the loop itself, in this
process).  :func:`benchmarks.processes.spin_commands` times it with K = 1 and K = W."""
from __future__ import annotations

import subprocess
import sys


def loop(iterations: int) -> int:
    """The work: a sum of squares, in the interpreter."""
    x = 0
    for i in range(iterations):
        x += i * i
    return x


if __name__ == "__main__":
    if sys.argv[1] == "--loop":
        loop(int(sys.argv[2]))
    else:
        procs = [subprocess.Popen([sys.executable, "-m", "benchmarks.spin", "--loop", sys.argv[2]])
                 for _ in range(int(sys.argv[1]))]
        sys.exit(max(p.wait() for p in procs))
