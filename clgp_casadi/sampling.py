"""The sample count of a duration: the one rounding rule every window, period and phase uses."""
from __future__ import annotations


def samples(duration: float, dt: float) -> int:
    """The number of samples of a duration: ``max(round(duration / dt), 1)``.

    Parameters
    ----------
    duration : float
        A duration [s] (a window, a period).
    dt : float
        Sample time [s].

    Returns
    -------
    int
        At least 1.
    """
    return max(int(round(duration / dt)), 1)
