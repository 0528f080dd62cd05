"""Excitation by design: a reference r(t) that makes the history stack well conditioned.

The CL weights converge as ``||w~(T)|| <= exp(-Gamma int_0^T lambda_min(Z^T Z) dt) ||w~(0)||``
(docs/theory.md, "Parameter convergence and its prediction"), so a reference is good for
learning when the stack it records has a large lambda_min early.  :func:`design_reference`
searches sums of a few sines

    r(t) = sum_i a_i sin(omega_i t),   omega_min <= omega_i <= omega_max,
    sum_i a_i omega_i^j <= L_j  for every limited state x_(j+1) = r^(j)   (so |x_ref,j| <= L_j)

for the largest ``int lambda_min dt`` over the learning window, by a cheap proxy: phi is
evaluated on x_ref(t) along the window (one CasADi Function of t and the sine parameters,
vectorized with ``Function.map``).  Random candidates (distinct frequencies, at least a
factor ``min_ratio`` apart) are ranked by lambda_min of the Gram matrix ``sum_k phi_k phi_k^T``
(one matrix product each); the best ``finalists`` are then recorded by the same stack rule as
the simulation and the one with the largest ``int lambda_min dt`` wins.
The winner is rounded to four significant digits; a sine whose amplitude is below
``min_amplitude`` times the largest is dropped (it adds nothing the proxy can see: e.g. a
6.9e-05 sin(1.609 t) next to 0.7 sin(2.2 t)).  The winner is then compared, by the same
stack-rule score, with the default reference ``a0 sin(t)`` held to the same limits
(``a0 = min(0.5, L_0, L_1, ...)``, the paper's 0.5 sin t where the limits allow it); the
better of the two is kept and ``chosen`` says which.  The result is written as a formula in t
and (``confirm``) checked by one simulation of case b over the learning window.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from clgp_casadi.blas_threads import single_threaded_blas
from clgp_casadi.control_law import LawSettings
from clgp_casadi.design import Design
from clgp_casadi.diagnostics import predicted_error_pct
from clgp_casadi.errors import ClgpError, finite_vector, positive_scalar
from clgp_casadi.plant import Plant
from clgp_casadi.reference import Reference


@dataclass(frozen=True)
class ExcitationSettings:
    """Bounds and effort of the reference search (documented defaults).

    sines : number of sines q (default 3).
    omega_min, omega_max : frequency bounds in rad/s (default 0.3 and 3).
    state_limit : L_j, bounds on |r^(j)| = |x_ref,(j+1)| for j = 0, 1, ... (default (1.0,):
        |r| <= 1, derivatives unbounded except through omega_max); fewer entries than the
        order leave the higher states free.
    candidates : random candidates ranked by the Gram proxy (default 64).
    finalists : candidates recorded by the stack rule (default 4).
    min_ratio : distinct frequencies differ by at least this factor (default 1.15).
    proxy_dt : grid of the proxy in s (default 0.02).
    min_amplitude : a sine below this fraction of the largest amplitude is dropped (default 0.01).
    seed : random seed (the search is deterministic).
    """

    sines: int = 3
    omega_min: float = 0.3
    omega_max: float = 3.0
    state_limit: tuple[float, ...] = (1.0,)
    candidates: int = 64
    finalists: int = 4
    min_ratio: float = 1.15
    proxy_dt: float = 0.02
    min_amplitude: float = 0.01
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.sines, bool) or not isinstance(self.sines, int) or not 1 <= self.sines <= 8:
            raise ClgpError("sines", f"must be an integer in 1..8, got {self.sines!r}")
        lo = positive_scalar("omega_min", self.omega_min)
        if positive_scalar("omega_max", self.omega_max) <= lo:
            raise ClgpError("omega_max", f"must exceed omega_min = {lo}, got {self.omega_max}")
        limits = finite_vector("state_limit", self.state_limit)
        if limits.size == 0 or np.any(limits <= 0):
            raise ClgpError("state_limit", f"must be positive numbers, got {list(self.state_limit)}")
        object.__setattr__(self, "state_limit", tuple(float(v) for v in limits))
        for name in ("candidates", "finalists"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ClgpError(name, f"must be an integer >= 1, got {v!r}")
        if positive_scalar("min_ratio", self.min_ratio) < 1.0:
            raise ClgpError("min_ratio", f"must be >= 1, got {self.min_ratio}")
        if (self.omega_max / self.omega_min) < self.min_ratio ** (self.sines - 1):
            raise ClgpError("omega_max", f"[omega_min, omega_max] cannot hold {self.sines} frequencies "
                            f"a factor {self.min_ratio} apart")
        positive_scalar("proxy_dt", self.proxy_dt)
        if not (isinstance(self.min_amplitude, (int, float)) and 0.0 <= self.min_amplitude < 1.0):
            raise ClgpError("min_amplitude", f"must be a fraction in [0, 1), got {self.min_amplitude!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ClgpError("seed", f"must be an integer >= 0, got {self.seed!r}")


@dataclass(frozen=True)
class ExcitationDesign:
    """The chosen reference and what the search measured.

    ``expression``: r(t) as a formula in t (what the simulate JSON reports); ``amplitudes``,
    ``omegas``: its sines (one tuple per channel for a multi-input plant); ``proxy``: lambda_min,
    int lambda_min dt and the predicted error
    of the proxy stack for the chosen and for the default reference; ``chosen``:
    ``"designed"`` (the search won) or ``"default"`` (the default reference within the limits
    scored at least as well and is kept); ``confirmed``: the per-weight errors of the
    confirming simulation (None with ``confirm=False``).
    """

    reference: Reference
    expression: str
    amplitudes: tuple[float, ...] | tuple[tuple[float, ...], ...]  # per channel with channels
    omegas: tuple[float, ...] | tuple[tuple[float, ...], ...]
    proxy: dict[str, float]
    confirmed: dict[str, Any] | None = field(default=None)
    chosen: str = "designed"


class _Proxy:
    """phi(x_ref(t; a, omega)) on the learning-window grid, and the stack it records."""

    def __init__(self, plant: Plant, q: int, t_end: float, dt: float, gamma: float, stack_settings: Any) -> None:
        n = plant.n
        t, a, om = ca.SX.sym("t"), ca.SX.sym("a", q), ca.SX.sym("om", q)
        r = ca.dot(a, ca.sin(om * t))
        ders = [r]
        for _ in range(n - 1):
            ders.append(ca.jacobian(ders[-1], t))
        phi = plant.regressor_function()(ca.vertcat(*ders))
        self.grid = np.arange(0.0, t_end, dt)
        self.f = ca.Function("phi_ref", [t, a, om], [phi]).map(self.grid.size, "serial")
        self.dt, self.t_end, self.gamma, self.m, self.nu = dt, t_end, gamma, plant.m, 1
        self.stack_settings = stack_settings

    def regressors(self, a: np.ndarray, om: np.ndarray) -> np.ndarray:
        """Phi(x_ref(t_k)) on the grid, K x channels x m (one channel: the rows phi_k^T)."""
        return np.asarray(self.f(self.grid.reshape(1, -1), a, om), dtype=float).T[:, None, :]

    def gram(self, a: np.ndarray, om: np.ndarray) -> float:
        """lambda_min(sum_k Phi_k^T Phi_k) dt: the ranking proxy (-inf if not finite)."""
        rows = self.regressors(a, om).reshape(-1, self.m)
        if not np.all(np.isfinite(rows)):
            return -math.inf
        return float(np.linalg.eigvalsh(rows.T @ rows)[0]) * self.dt

    def score(self, a: np.ndarray, om: np.ndarray) -> dict[str, float]:
        """int lambda_min dt, the final lambda_min and the predicted error of one candidate."""
        PHI = self.regressors(a, om)
        if not np.all(np.isfinite(PHI)):
            return {"integral": -math.inf, "lambda_min": 0.0, "predicted_pct": 100.0}
        from clgp_casadi.runtime.routines import CStack  # the runtime's stack (compiled once per m, p, channels)

        stack = CStack(self.m, self.stack_settings.capacity, nu=self.nu)
        eps, zero = float(self.stack_settings.eps_rec), np.zeros(self.nu)
        integral, lam, t_last = 0.0, 0.0, 0.0
        for k, phi in enumerate(PHI):
            if stack.consider(phi, zero, eps):
                tk = k * self.dt
                integral += lam * (tk - t_last)
                t_last, lam = tk, stack.lambda_min()
        integral += lam * (self.t_end - t_last)
        return {"integral": integral, "lambda_min": lam, "predicted_pct": predicted_error_pct(self.gamma, integral)}


def _amplitudes(shares: np.ndarray, om: np.ndarray, limits: tuple[float, ...], n: int) -> np.ndarray:
    """Scale the shares so that sum_i a_i omega_i^j <= L_j for every limited j < n."""
    c = min(L / float(shares @ om**j) for j, L in enumerate(limits[:n]))
    return c * shares


def _round(v: float) -> float:
    return float(f"{v:.4g}")


def _round_down(v: float) -> float:
    """v > 0 rounded down to four significant digits (keeps the amplitude bounds exact)."""
    scale = 10.0 ** (math.floor(math.log10(v)) - 3)
    return math.floor(v / scale * (1 + 1e-12)) * scale if v > 0 else 0.0


def sine_sum_expression(amplitudes: np.ndarray, omegas: np.ndarray) -> str:
    """``"a1*sin(w1*t) + a2*sin(w2*t) + ..."`` with four significant digits.

    Parameters
    ----------
    amplitudes : numpy.ndarray
        a_i of r(t) = sum_i a_i sin(omega_i t).
    omegas : numpy.ndarray
        omega_i in rad/s, same length.

    Returns
    -------
    str
        The formula in t (readable by :meth:`Reference.parse`).
    """
    return " + ".join(f"{_round(a):g}*sin({_round(w):g}*t)" for a, w in zip(amplitudes, omegas) if a != 0)


def design_reference(plant: Plant, *, design: Design | None = None, law: LawSettings = LawSettings(),
                     settings: Any = None, excitation: ExcitationSettings = ExcitationSettings(),
                     confirm: bool = True) -> ExcitationDesign:
    """Choose a sum of sines maximizing the stack's int lambda_min dt over the learning window.

    The search (module docstring) uses the stack settings, learning window and gamma of
    ``settings`` / ``law``; the designed sum is kept only if its ``int lambda_min dt`` beats
    the default ``a0 sin(t)``, ``a0 = min(0.5, L_j)``, otherwise the default is returned;
    ``confirm=True`` runs case b once over the learning window with
    the chosen reference and reports its per-weight errors in ``confirmed``.  The candidate
    r(t) = sum_i a_i sin(omega_i t) keeps sum_i a_i omega_i^j <= L_j for every limited
    derivative j < n.

    Parameters
    ----------
    plant : Plant
        The plant.
    design : Design or None, optional
        Gains and P for the confirming run (``None``: the default design).
    law : LawSettings, optional
        Its ``gamma`` enters the proxy stack.
    settings : SimulationSettings or None, optional
        Learning window (``learning_end``), dt and stack settings (``None``: the defaults).
    excitation : ExcitationSettings, optional
        Number of sines, frequency band, state limits L_j, candidates, finalists, the
        smallest kept amplitude and seed.
    confirm : bool, optional
        Run case b over the learning window with the chosen reference (default True).

    Returns
    -------
    ExcitationDesign
        The reference, its formula, amplitudes, frequencies, the proxy's measurements and
        (with ``confirm``) the confirming run's errors.

    Raises
    ------
    ClgpError
        ``learning_end`` when the learning window is empty; ``state_limit`` with more values
        than the plant order; as
        :func:`~clgp_casadi.simulation.simulate` for the confirming run.
    """
    with single_threaded_blas():  # small matrices: threads only cost (see blas_threads)
        return _design_reference(plant, design=design, law=law, settings=settings, excitation=excitation,
                                 confirm=confirm)


def _confirmed(plant: Plant, design: Design | None, reference: Reference, law: LawSettings,
               sim: Any) -> dict[str, Any]:
    """Case b over the learning window with ``reference``: its per-weight errors and stack."""
    from dataclasses import replace

    from clgp_casadi.simulation import simulate

    m = simulate(plant, "b", design=design, reference=reference, law=law,
                 settings=replace(sim, T=sim.learning_end)).metrics
    return {"param_error_per_weight_pct": m["param_error_per_weight_pct"],
            "param_error_pct_end_of_learning": m["param_error_pct_end_of_learning"],
            "stack": m["stack"], "wall_s": m["wall_s"]}


def _design_reference(plant: Plant, *, design: Design | None, law: LawSettings, settings: Any,
                      excitation: ExcitationSettings, confirm: bool) -> ExcitationDesign:
    from clgp_casadi.simulation import SimulationSettings

    wall0 = time.perf_counter()
    sim = settings if settings is not None else SimulationSettings()
    t_end = sim.learning_end
    if t_end <= 0:
        raise ClgpError("learning_end", "must be > 0 to design an exciting reference")
    ex = excitation
    q, n = ex.sines, plant.n
    if plant.channels > 1:
        return _design_channels(plant, design=design, law=law, sim=sim, ex=ex, confirm=confirm, wall0=wall0)
    if len(ex.state_limit) > n:
        raise ClgpError("state_limit", f"has {len(ex.state_limit)} values but plant {plant.name} has order {n}: "
                        f"at most {n} (bounds on |r|{', ' if n > 1 else ''}"
                        f"{', '.join(f'|r^({j})|' for j in range(1, n))})")
    proxy = _Proxy(plant, q, t_end, max(ex.proxy_dt, sim.dt), law.gamma, sim.stack)
    rng = np.random.default_rng(ex.seed)
    lo, hi = math.log(ex.omega_min), math.log(ex.omega_max)

    def candidate() -> tuple[np.ndarray, np.ndarray]:
        while True:  # distinct frequencies, a factor min_ratio apart (rejection sampling)
            om = np.sort(np.exp(rng.uniform(lo, hi, q)))
            if q == 1 or np.min(om[1:] / om[:-1]) >= ex.min_ratio:
                break
        om = np.clip([_round(v) for v in om], ex.omega_min, ex.omega_max)
        a = np.array([_round_down(v) for v in _amplitudes(rng.dirichlet(np.ones(q)), om, ex.state_limit, n)])
        return np.where(a >= ex.min_amplitude * a.max(), a, 0.0), om

    pool = [candidate() for _ in range(ex.candidates)]
    ranked = sorted(pool, key=lambda c: proxy.gram(*c), reverse=True)[: ex.finalists]
    scored = [(proxy.score(a, om), a, om) for a, om in ranked]
    score, a, om = max(scored, key=lambda c: c[0]["integral"])
    a_default = np.zeros(q)
    a_default[0] = min(0.5, *ex.state_limit[:n])  # |r^(j)| = a0 for omega = 1
    om_default = np.ones(q)
    default = proxy.score(a_default, om_default)
    chosen = "designed"
    if default["integral"] >= score["integral"]:
        score, a, om, chosen = default, a_default, om_default, "default"
    expression = sine_sum_expression(a, om)
    reference = Reference.parse(expression)
    info = {"lambda_min": score["lambda_min"], "lambda_min_integral": score["integral"],
            "predicted_param_error_pct": score["predicted_pct"],
            "default_lambda_min": default["lambda_min"], "default_predicted_param_error_pct": default["predicted_pct"],
            "default_lambda_min_integral": default["integral"],
            "default_amplitude": float(a_default[0]), "wall_s": time.perf_counter() - wall0}
    confirmed = _confirmed(plant, design, reference, law, sim) if confirm else None
    keep = a != 0
    return ExcitationDesign(reference=reference, expression=expression, amplitudes=tuple(a[keep].tolist()),
                            omegas=tuple(om[keep].tolist()), proxy=info, confirmed=confirmed, chosen=chosen)


class _ChannelProxy(_Proxy):
    """:class:`_Proxy` of a multi-input plant: q sines per channel, Phi (channels x m) per sample."""

    def __init__(self, plant: Plant, q: int, t_end: float, dt: float, gamma: float, stack_settings: Any) -> None:
        nu = plant.channels
        t, a, om = ca.SX.sym("t"), ca.SX.sym("a", q, nu), ca.SX.sym("om", q, nu)
        xs: list[ca.SX] = []
        for i, ni in enumerate(plant.orders):
            ders = [ca.dot(a[:, i], ca.sin(om[:, i] * t))]
            for _ in range(ni - 1):
                ders.append(ca.jacobian(ders[-1], t))
            xs += ders
        Phi = plant.regressor_function()(ca.vertcat(*xs))  # channels x m
        self.grid = np.arange(0.0, t_end, dt)
        self.f = ca.Function("phi_ref", [t, a, om], [ca.vec(Phi.T)]).map(self.grid.size, "serial")
        self.dt, self.t_end, self.gamma, self.m, self.nu = dt, t_end, gamma, plant.m, nu
        self.stack_settings = stack_settings

    def regressors(self, a: np.ndarray, om: np.ndarray) -> np.ndarray:
        """Phi(x_ref(t_k)) on the grid, K x channels x m."""
        out = np.asarray(self.f(self.grid.reshape(1, -1), a, om), dtype=float)
        return out.T.reshape(self.grid.size, self.nu, self.m)


def _design_channels(plant: Plant, *, design: Design | None, law: LawSettings, sim: Any, ex: ExcitationSettings,
                     confirm: bool, wall0: float) -> ExcitationDesign:
    """:func:`design_reference` of a multi-input plant: the channels' sums of sines designed jointly.

    A candidate gives every channel ``q`` sines; the ``channels * q`` frequencies are distinct
    (a factor ``min_ratio`` apart) and dealt to the channels at random, each channel's
    amplitudes held to the state limits of its own chain. The default it must beat is
    :func:`~clgp_casadi.reference.default_reference`, 0.5 sin(omega_i t), within the same limits.
    """
    from clgp_casadi.reference import CHANNEL_OMEGAS

    q, nu, orders = ex.sines, plant.channels, plant.orders
    if len(ex.state_limit) > min(orders):
        raise ClgpError("state_limit", f"has {len(ex.state_limit)} values but the lowest channel order of "
                        f"{plant.name} is {min(orders)}: the limits apply to each channel's r_i, r_i', ..")
    proxy = _ChannelProxy(plant, q, sim.learning_end, max(ex.proxy_dt, sim.dt), law.gamma, sim.stack)
    rng = np.random.default_rng(ex.seed)
    lo, hi = math.log(ex.omega_min), math.log(ex.omega_max)

    def candidate() -> tuple[np.ndarray, np.ndarray]:
        while True:
            w = np.sort(np.exp(rng.uniform(lo, hi, q * nu)))
            if np.min(w[1:] / w[:-1]) >= ex.min_ratio:
                break
        om = np.clip([_round(v) for v in rng.permutation(w)], ex.omega_min, ex.omega_max).reshape(q, nu)
        a = np.zeros((q, nu))
        for i, ni in enumerate(orders):
            a[:, i] = [_round_down(v) for v in _amplitudes(rng.dirichlet(np.ones(q)), om[:, i], ex.state_limit, ni)]
            a[:, i] = np.where(a[:, i] >= ex.min_amplitude * a[:, i].max(), a[:, i], 0.0)
        return a, om

    pool = [candidate() for _ in range(ex.candidates)]
    ranked = sorted(pool, key=lambda c: proxy.gram(*c), reverse=True)[: ex.finalists]
    score, a, om = max(((proxy.score(a, om), a, om) for a, om in ranked), key=lambda c: c[0]["integral"])
    a_def, om_def = np.zeros((q, nu)), np.ones((q, nu))
    for i, ni in enumerate(orders):  # 0.5 sin(omega_i t), scaled down to the limits of its chain
        om_def[0, i] = CHANNEL_OMEGAS[i]
        a_def[0, i] = min(0.5, *(L / CHANNEL_OMEGAS[i] ** j for j, L in enumerate(ex.state_limit[:ni])))
    default = proxy.score(a_def, om_def)
    chosen = "designed"
    if default["integral"] >= score["integral"]:
        score, a, om, chosen = default, a_def, om_def, "default"
    expression = "; ".join(sine_sum_expression(a[:, i], om[:, i]) for i in range(nu))
    reference = Reference.parse(expression)
    info = {"lambda_min": score["lambda_min"], "lambda_min_integral": score["integral"],
            "predicted_param_error_pct": score["predicted_pct"],
            "default_lambda_min": default["lambda_min"], "default_predicted_param_error_pct": default["predicted_pct"],
            "default_lambda_min_integral": default["integral"],
            "default_amplitude": float(a_def[0, 0]), "wall_s": time.perf_counter() - wall0}
    confirmed = _confirmed(plant, design, reference, law, sim) if confirm else None
    keep = [a[:, i] != 0 for i in range(nu)]
    return ExcitationDesign(reference=reference, expression=expression,
                            amplitudes=tuple(tuple(a[k, i].tolist()) for i, k in enumerate(keep)),
                            omegas=tuple(tuple(om[k, i].tolist()) for i, k in enumerate(keep)),
                            proxy=info, confirmed=confirmed, chosen=chosen)
