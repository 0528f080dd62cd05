"""Run settings of a closed-loop simulation (defaults: the paper preset) and its memory budget."""
from __future__ import annotations

from dataclasses import dataclass, field

from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.concurrent_learning import StackSettings
from clgp_casadi.errors import ClgpError, check_types, finite_vector, positive_scalar
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.result import LOG_FIELDS
from clgp_casadi.sensing import SensorSettings

__all__ = ["MAX_STEPS", "MEMORY_FRACTION", "SimulationSettings", "format_bytes", "physical_memory_bytes",
           "run_memory_bytes"]

#: Largest run accepted, in samples T / dt (1e8: ~30 min of the fused step at 20 us).
MAX_STEPS = 1e8
#: Share of the physical memory a run's time series may take.
MEMORY_FRACTION = 0.5


def run_memory_bytes(steps: float, n: int, m: int) -> float:
    """Bytes of the recorded time series of ``steps`` samples, float64.

    x, w (K+1 rows), log and phi (K rows):
    ``8 (K + 1) (n + m) + 8 K (len(LOG_FIELDS) + m)``.

    Parameters
    ----------
    steps : float
        K = T / dt (float: it may be huge).
    n : int
        Plant order.
    m : int
        Number of weights.

    Returns
    -------
    float
        The size in bytes.
    """
    return 8.0 * (steps + 1) * (n + m) + 8.0 * steps * (len(LOG_FIELDS) + m)


def physical_memory_bytes() -> float:
    """Physical memory of this machine (``os.sysconf``); 8 GiB where it is unknown."""
    import os
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8.0 * 2 ** 30


def format_bytes(v: float) -> str:
    """``1.5e10`` -> ``"14 GiB"``.

    Parameters
    ----------
    v : float
        A size in bytes.

    Returns
    -------
    str
        Three significant digits and a binary unit (B to PiB).
    """
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if v < 1024 or unit == "PiB":
            return f"{v:.3g} {unit}"
        v /= 1024
    return f"{v:.3g} PiB"


@dataclass(frozen=True)
class SimulationSettings:
    """Run settings (defaults: the paper preset).

    T, dt : duration and control sample time (s).  substeps : RK4 steps per sample.
    learning_end : CL runs for t < learning_end.  disturbance_start, disturbance_scale :
    d acts as ``scale * d(x, t)`` from that time.  divergence_bound : stop when
    ``max |x_i|`` exceeds it.
    """

    T: float = 30.0
    dt: float = 1e-3
    substeps: int = 1
    x0: tuple[float, ...] | None = None
    learning_end: float = 10.0
    disturbance_start: float = 10.0
    disturbance_scale: float = 1.0
    divergence_bound: float = 1e6
    stack: StackSettings = field(default_factory=StackSettings)
    gp: GPSchedule = field(default_factory=GPSchedule)
    sensors: SensorSettings = field(default_factory=SensorSettings)
    actuator: ActuatorSettings = field(default_factory=ActuatorSettings)

    def __post_init__(self) -> None:
        positive_scalar("T", self.T)
        positive_scalar("dt", self.dt)
        if self.dt > self.T:
            raise ClgpError("dt", f"must be <= T = {self.T}, got {self.dt}")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise ClgpError("substeps", f"must be an integer >= 1, got {self.substeps!r}")
        check_types(stack=(self.stack, StackSettings), gp=(self.gp, GPSchedule), sensors=(self.sensors, SensorSettings),
                    actuator=(self.actuator, ActuatorSettings))
        if self.x0 is not None:  # its length is checked against the plant by simulate
            finite_vector("x0", self.x0)
        positive_scalar("learning_end", self.learning_end, allow_zero=True)
        positive_scalar("disturbance_start", self.disturbance_start, allow_zero=True)
        finite_vector("disturbance_scale", self.disturbance_scale, length=1)
        positive_scalar("divergence_bound", self.divergence_bound)
        if not self.T / self.dt <= MAX_STEPS:  # before steps(): T / dt may overflow to inf
            self.check_size(1, 1)
        if self.actuator.delay >= self.steps():
            raise ClgpError("delay", f"must be shorter than the run ({self.steps()} samples), "
                            f"got {self.actuator.delay}")
        if self.sensors.accel == "estimated" and self.sensors.icl_window < self.dt:
            raise ClgpError("icl_window", f"must be at least one sample (dt = {self.dt:g} s), "
                            f"got {self.sensors.icl_window:g} s")

    def steps(self) -> int:
        """Number of samples K = round(T / dt)."""
        return int(round(self.T / self.dt))

    def check_size(self, n: int, m: int) -> None:
        """Raise a :class:`ClgpError` if the time series of a run would not fit in memory.

        The series are T / dt samples of the state, weights, log and regressor
        (:func:`run_memory_bytes`); the limits are :data:`MAX_STEPS` samples and
        :data:`MEMORY_FRACTION` of the physical memory.

        Parameters
        ----------
        n : int
            Plant order.
        m : int
            Number of weights.

        Raises
        ------
        ClgpError
            ``T`` (or ``dt`` when dt < 1e-6) when a limit is exceeded.
        """
        K = self.T / self.dt
        need = run_memory_bytes(K, n, m)
        have = physical_memory_bytes()
        if K > MAX_STEPS or need > MEMORY_FRACTION * have:
            field_name = "dt" if self.dt < 1e-6 else "T"
            raise ClgpError(field_name, f"T / dt = {K:.3g} samples need {format_bytes(need)} of memory for the "
                            f"time series (limit {MAX_STEPS:.0e} samples and {MEMORY_FRACTION:.0%} of "
                            f"{format_bytes(have)}); use a shorter T or a larger dt")

    def phases(self) -> tuple[tuple[float, float], ...]:
        """The three phases of the tracking metrics, ``(t0, t1)``: bounded by 0,
        ``disturbance_start``, ``gp.compensate_start`` and ``max(T, compensate_start, 30)`` (so
        the paper's "20-30" for T <= 30).

        Returns
        -------
        tuple of (float, float)
            The phases, in order.
        """
        b = [0.0, self.disturbance_start, self.gp.compensate_start, max(self.T, self.gp.compensate_start, 30.0)]
        return tuple(zip(b[:-1], b[1:]))

    def index(self, t: float) -> int:
        """Sample index of time t (rounded to the grid).

        Parameters
        ----------
        t : float
            Time in s.

        Returns
        -------
        int
            ``round(t / dt)``.
        """
        return int(round(t / self.dt))
