"""The design: gains and the Lyapunov matrix P of the error dynamics (the gains themselves: :mod:`clgp_casadi.gains`).

The error e = x_ref - x obeys ``e' = (A - b k) e + b (w~^T phi - d + u_GP + u_rob)``.
Gains k = [k_1..k_n] make ``s^n + k_n s^(n-1) + ... + k_1`` Hurwitz, and P is the
symmetric positive definite solution of

    (A - b k)^T P + P (A - b k) + S = 0,      S = Q + k^T R k,  Q > 0, R > 0.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, SupportsInt

import casadi as ca
import numpy as np

from clgp_casadi.errors import ClgpError
from clgp_casadi.gains import (
    DEFAULT_POLE,
    PAPER_GAINS,
    default_gains,
    gain_row,
    gains_from_lqr,
    gains_from_poles,
    integrator_chain,
    positive_definite,
)
from clgp_casadi.plant import Plant, channel_orders

if TYPE_CHECKING:
    import control as ct

__all__ = ["DEFAULT_POLE", "MAX_P_CONDITION", "PAPER_GAINS", "Design", "default_gains", "design",
           "gains_from_lqr", "gains_from_poles", "integrator_chain", "lyapunov_function_of_gains"]
#: ``design`` refuses a P whose condition number exceeds this: forming s = b^T P e and
#: V = e^T P e would lose more than 10 of the 16 significant digits of a double.
MAX_P_CONDITION = 1e10


@dataclass(frozen=True)
class Design:
    """Gains k, closed-loop matrix A_cl = A - b k, and the Lyapunov pair (P, S).

    For a multi-input plant (``orders`` with several channels, docs/theory.md section 9) the
    same fields hold the block-diagonal assembly of the channels' designs: k the channels'
    gains one after the other (length n), b the n x channels input matrix (the last state of
    each chain), A, A_cl, Q, S and P block-diagonal, R the channels' R_i; ``channel_designs``
    holds the per-channel designs themselves.
    """

    k: np.ndarray
    A: np.ndarray
    b: np.ndarray
    A_cl: np.ndarray
    Q: np.ndarray
    R: float | tuple[float, ...]
    S: np.ndarray
    P: np.ndarray
    channel_designs: tuple[Design, ...] = ()

    def __post_init__(self) -> None:
        # a value: private, read-only copies (a caller's later writes cannot change it)
        for name in ("k", "A", "b", "A_cl", "Q", "S", "P"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        R = self.R
        object.__setattr__(self, "R", float(R) if isinstance(R, (int, float, np.number)) else
                           tuple(float(v) for v in R))

    @classmethod
    def block(cls, channels: Sequence[Design]) -> Design:
        """The block-diagonal design of a multi-input plant from one design per channel.

        ``A_cl = blkdiag(A_cl,i)``, ``P = blkdiag(P_i)`` (so ``A_cl^T P + P A_cl + S = 0``
        holds block by block), ``b = blkdiag(b_i)``, ``k = [k_1, k_2, ..]``.

        Parameters
        ----------
        channels : sequence of Design
            One single-channel design per channel, in channel order.

        Returns
        -------
        Design
            The assembled design (``channel_designs`` = ``channels``).
        """
        cs = tuple(channels)
        blk = _block_diag
        return cls(k=np.concatenate([c.k for c in cs]), A=blk(*[c.A for c in cs]), b=blk(*[c.b for c in cs]),
                   A_cl=blk(*[c.A_cl for c in cs]), Q=blk(*[c.Q for c in cs]),
                   R=tuple(float(c.R) for c in cs),  # type: ignore[arg-type]
                   S=blk(*[c.S for c in cs]), P=blk(*[c.P for c in cs]), channel_designs=cs)

    @property
    def orders(self) -> tuple[int, ...]:
        """The channels' orders (``(n,)`` for one channel)."""
        return tuple(c.n for c in self.channel_designs) or (self.n,)

    @property
    def channels(self) -> int:
        """The number of channels (columns of b)."""
        return int(self.b.shape[1])

    @property
    def K(self) -> np.ndarray:
        """The channels x n gain matrix of ``u_SFB = K e`` (row i: k_i on channel i's block)."""
        if not self.channel_designs:
            return self.k.reshape(1, -1)
        K = np.zeros((self.channels, self.n))
        for c, (d, i0) in enumerate(zip(self.channel_designs, np.cumsum((0,) + self.orders[:-1]))):
            K[c, i0:i0 + d.n] = d.k
        return K

    @classmethod
    def for_plant(cls, plant: Plant | SupportsInt, **options: Any) -> Design:
        """``design(plant, **options)``, for code whose ``design=`` parameter shadows the function.

        Parameters
        ----------
        plant : Plant or int
            The plant or its order n (``plant_or_order`` of :func:`design`).
        **options : Any
            Keyword arguments of :func:`design` (``gains``, ``poles``, ``lqr``, ``Q``, ``R``).

        Returns
        -------
        Design
            See :func:`design`.

        Raises
        ------
        ClgpError
            As :func:`design`.
        """
        return design(plant, **options)

    @property
    def n(self) -> int:
        """The order n (length of k; the state dimension with channels)."""
        return int(self.k.size)

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop eigenvalues of A - b k."""
        return np.linalg.eigvals(self.A_cl)

    @property
    def Pb(self) -> np.ndarray:
        """P b (the last column of P): b^T P e = (P b)^T e; n x channels with channels."""
        Pb = self.P @ self.b
        return Pb.ravel() if Pb.shape[1] == 1 else Pb

    def lyapunov_residual(self) -> float:
        """||A_cl^T P + P A_cl + S||_F."""
        return float(np.linalg.norm(self.A_cl.T @ self.P + self.P @ self.A_cl + self.S))

    def to_statespace(self) -> ct.StateSpace:
        """The error dynamics ``e' = A_cl e + b v``, ``y = e``, as a ``control.StateSpace``.

        The input ``v = w~^T phi(x) - d(x, t) + u_GP + u_rob`` is the acceleration the law
        leaves uncancelled (docs/theory.md section 2); the outputs are the whole error
        e = x_ref - x (C = I), so ``ct.step_response(sys)`` and ``ct.bode_plot(sys[0, 0])``
        show how a residual moves the tracking error e[0].  For gain and phase margins use
        :meth:`loop_transfer` (the loop broken at the plant input).

        Returns
        -------
        control.StateSpace
            Input ``v``, states and outputs ``e[0]..e[n-1]`` (python-control is imported here).
        """
        from clgp_casadi.python_control import error_statespace
        return error_statespace(self)

    def loop_transfer(self) -> ct.StateSpace:
        """The loop gain ``L(s) = k (sI - A)^-1 b`` at the plant input, as a ``control.StateSpace``.

        ``ct.feedback(L-chain, k)`` closes it into :meth:`to_statespace`; ``ct.margin(L)`` gives
        the gain and phase margins of the state-feedback loop.

        Returns
        -------
        control.StateSpace
            Input ``v``, output ``u_sfb`` (= k e), states ``e[0]..e[n-1]``.
        """
        from clgp_casadi.python_control import loop_statespace
        return loop_statespace(self)


def design(
    plant_or_order: Plant | SupportsInt | tuple[int, ...],
    gains: Sequence[float] | Sequence[Sequence[float]] | np.ndarray | None = None,
    *,
    poles: Sequence[complex] | None = None,
    lqr: tuple[np.ndarray | None, float] | None = None,
    Q: np.ndarray | None = None,
    R: float | None = None,
) -> Design:
    """Design gains and P for a plant (or an order n).

    Exactly one of ``gains`` (explicit k), ``poles`` (pole placement) or ``lqr``
    (``(Q_lqr, R_lqr)`` on the chain) may be given; none gives :func:`default_gains`.
    P solves ``A_cl^T P + P A_cl + Q + k^T R k = 0`` (by LU of its Kronecker form, one channel at a time).

    Default Q and R (docs/theory.md section 3, "Defaults that scale with the order"): the
    paper's Q = I, R = 1 for order 2; for other orders Q = I / c, R = 1 / c with c the
    largest eigenvalue of the P that Q = I, R = 1 give, so that ||P||_2 = 1 (P's scale is
    the adaptation gain of the CL tracking term -Gamma phi b^T P e; with Q = I, R = 1 and all
    poles at -3 it grows like 13^n and reaches 3.5e7 at n = 8).  Explicit Q or R are used
    as given (the other one defaults to I or 1).

    A multi-input plant (or a tuple of orders) gets one design per channel, each as above
    for the channel's order, assembled block-diagonally (:meth:`Design.block`): ``gains``,
    ``poles``, ``lqr``, ``Q`` and ``R`` are then one entry per channel (``gains=[[20, 20],
    [12, 7]]``, or the n gains one channel after the other, as ``Design.k`` holds them); None
    designs every channel by default.

    Parameters
    ----------
    plant_or_order : Plant, int or tuple of int
        The plant (its order n is used), n itself, or the channels' orders.
    gains : sequence of float or (1, n) array, optional
        k = [k_1..k_n] of ``u_SFB = k e``; ``s^n + k_n s^(n-1) + ... + k_1`` must be Hurwitz.
        A (1, n) row, as ``ct.place(A, b, poles)`` and ``ct.lqr(A, b, Q, R)[0]`` return it for
        the chain of :func:`integrator_chain`, is accepted; any other 2-D shape is refused.
    poles : sequence of complex, optional
        Closed-loop poles, eig(A - b k) (:func:`gains_from_poles`).
    lqr : (Q_lqr, R_lqr), optional
        k from the continuous LQR of the chain (:func:`gains_from_lqr`).
    Q, R : array, float, optional
        Of S = Q + k^T R k in the Lyapunov equation (defaults above).

    Returns
    -------
    Design
        k, A, b, A_cl = A - b k, Q, R, S and P (read-only arrays).

    Raises
    ------
    ClgpError
        For gains that are not Hurwitz, Q or R not positive definite, or a P that is not
        positive definite or whose condition number exceeds :data:`MAX_P_CONDITION`.
    """
    orders = _orders_of(plant_or_order)
    if len(orders) > 1:
        return _channel_design(orders, gains, poles, lqr, Q, R)
    if isinstance(plant_or_order, Plant):
        n = plant_or_order.n
    elif isinstance(plant_or_order, (int, np.integer)) and not isinstance(plant_or_order, bool):
        n = int(plant_or_order)
    elif isinstance(plant_or_order, (str, bytes)):
        raise ClgpError("plant", f"must be a Plant (load_plant({plant_or_order!r})) or an order, "
                        f"got {plant_or_order!r}")
    elif isinstance(getattr(plant_or_order, "order", None), (int, np.integer)):  # a Plant-like object
        n = int(getattr(plant_or_order, "order"))  # noqa: B009 (a Plant-like object, not a Plant)
    else:
        raise ClgpError("order", f"must be a Plant or an integer order >= 1, got {plant_or_order!r}")
    if n < 1:
        raise ClgpError("order", f"must be >= 1, got {n}")
    chosen = [name for name, v in (("gains", gains), ("poles", poles), ("lqr", lqr)) if v is not None]
    if len(chosen) > 1:
        raise ClgpError("gains", f"give only one of gains, poles, lqr (got {', '.join(chosen)})")
    if gains is not None:
        k = gain_row(gains, n)
    elif poles is not None:
        k = gains_from_poles(n, poles)
    elif lqr is not None:
        k = gains_from_lqr(n, lqr[0], lqr[1])
    else:
        k = default_gains(n)
    A, b = integrator_chain(n)
    A_cl = A - b @ k.reshape(1, n)
    eig = np.linalg.eigvals(A_cl)
    if np.any(eig.real >= 0):
        raise ClgpError(
            "gains", f"k = {k.tolist()} is not Hurwitz: closed-loop eigenvalues {np.round(eig, 4).tolist()}"
        )
    Qm = positive_definite("Q", np.eye(n) if Q is None else Q, n)
    Rv = float(positive_definite("R", 1.0 if R is None else R, 1)[0, 0])
    P = _lyapunov(A_cl, Qm + Rv * np.outer(k, k))
    if Q is None and R is None and n != 2:  # normalize: ||P||_2 = 1 (see the docstring)
        c = float(np.linalg.eigvalsh(P)[-1])
        if np.isfinite(c) and c > 0:
            Qm, Rv, P = Qm / c, Rv / c, P / c
    S = Qm + Rv * np.outer(k, k)
    _check_P(P, A_cl, S, k)
    return Design(k=k, A=A, b=b, A_cl=A_cl, Q=Qm, R=Rv, S=S, P=P)


def _orders_of(plant_or_order: object) -> tuple[int, ...]:
    """The channels' orders of a plant, an order or a tuple of orders ((n,) for one channel)."""
    if isinstance(plant_or_order, Plant):
        return plant_or_order.orders
    if isinstance(plant_or_order, tuple) and len(plant_or_order) > 1:
        return channel_orders(plant_or_order)
    return (0,)  # a single order: checked by design() itself


def _per_channel(name: str, value: object, nu: int) -> list:
    """One entry per channel of a multi-input design option (None: None for every channel)."""
    if value is None:
        return [None] * nu
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, np.ndarray)) or len(value) != nu:
        raise ClgpError(name, f"needs one entry per channel ({nu}) for a multi-input plant, got {value!r}")
    return list(value)


def _split_flat(gains: object, orders: tuple[int, ...]) -> object:
    """A flat k of every channel (the layout of ``Design.k``, n numbers) as one group per channel;
    anything else as given."""
    try:
        flat = np.asarray(gains, dtype=float)
    except (TypeError, ValueError):
        return gains
    if flat.ndim != 1 or flat.size != sum(orders):
        return gains
    cuts = np.cumsum((0,) + orders)
    return [flat[a:b] for a, b in zip(cuts[:-1], cuts[1:])]


def _channel_design(orders: tuple[int, ...], gains: object, poles: object, lqr: object, Q: object,
                    R: object) -> Design:
    """design() of each channel (its order, its entry of every option), assembled by Design.block."""
    nu = len(orders)
    opts = [_per_channel(nm, v, nu) for nm, v in (("gains", _split_flat(gains, orders)), ("poles", poles),
                                                   ("lqr", lqr), ("Q", Q), ("R", R))]
    out = []
    for i, ni in enumerate(orders):
        g, p, lq, q, r = (o[i] for o in opts)
        try:
            out.append(design(ni, g, poles=p, lqr=lq, Q=q, R=r))
        except ClgpError as exc:
            raise ClgpError(exc.field, f"channel {i + 1}: {exc.problem}") from None
    return Design.block(out)


def _lyapunov(A_cl: np.ndarray, S: np.ndarray) -> np.ndarray:
    """P of ``A_cl^T P + P A_cl + S = 0``, symmetrized.

    Solved as the n^2 linear system of its column-major vectorization,
    ``(I kron A_cl^T + A_cl^T kron I) vec(P) = -vec(S)``, by LU with partial pivoting.
    The operator's eigenvalues are the sums ``lambda_i + lambda_j`` of A_cl's, so it is
    regular exactly when the Lyapunov equation has a unique solution, and its condition is
    the equation's (a Jordan block, such as every default pole at -3, needs no
    eigenvectors).  A design's A_cl is one channel's n x n chain, so n^2 stays small (the
    cost is O(n^6): 0.3 ms at n = 8); multi-input designs are solved channel by channel
    (:meth:`Design.block`).  The tests check P against scipy's Bartels-Stewart and
    python-control's ``lyap``; :func:`_check_P` checks every P's residual.

    Parameters
    ----------
    A_cl : (n, n) array
        Hurwitz.
    S : (n, n) array
        Symmetric.

    Returns
    -------
    (n, n) numpy.ndarray
        The symmetric P.

    Raises
    ------
    ClgpError
        ``P``: the equation is singular (A_cl has eigenvalues lambda_i = -lambda_j).
    """
    A_cl = np.asarray(A_cl, dtype=float)
    n = A_cl.shape[0]
    eye = np.eye(n)
    op = np.kron(eye, A_cl.T) + np.kron(A_cl.T, eye)
    try:
        vec_p = np.linalg.solve(op, -np.asarray(S, dtype=float).reshape(-1, order="F"))
    except np.linalg.LinAlgError:
        raise ClgpError("P", "the Lyapunov equation is singular (A_cl has eigenvalues of opposite sign)") from None
    P = vec_p.reshape(n, n, order="F")
    return 0.5 * (P + P.T)


def _block_diag(*blocks: np.ndarray) -> np.ndarray:
    """The block-diagonal matrix of 2-D ``blocks``."""
    mats = [np.atleast_2d(np.asarray(b, dtype=float)) for b in blocks]
    out = np.zeros((sum(m.shape[0] for m in mats), sum(m.shape[1] for m in mats)))
    r = c = 0
    for m in mats:
        out[r:r + m.shape[0], c:c + m.shape[1]] = m
        r, c = r + m.shape[0], c + m.shape[1]
    return out


def _check_P(P: np.ndarray, A_cl: np.ndarray, S: np.ndarray, k: np.ndarray) -> None:
    """Refuse a P that is not a usable Lyapunov matrix (one ClgpError line)."""
    gains = "[" + ", ".join(f"{v:.4g}" for v in k[:4]) + (", ...]" if k.size > 4 else "]")
    if not np.all(np.isfinite(P)):
        raise ClgpError("P", f"the Lyapunov equation gave non-finite entries for k = {gains}")
    lam = np.linalg.eigvalsh(P)
    scale = np.linalg.norm(S) * (1.0 + 2.0 * np.linalg.norm(A_cl) * lam[-1])  # of the residual's terms
    resid = np.linalg.norm(A_cl.T @ P + P @ A_cl + S) / scale
    if lam[0] <= 0 or resid > 1e-6:
        raise ClgpError("P", f"is not positive definite (eigenvalues {lam[0]:.3g} .. {lam[-1]:.3g}, relative "
                        f"residual {resid:.1e}) for k = {gains}: the Lyapunov equation is too ill-conditioned "
                        "in double precision; choose slower or fewer-decade poles (e.g. --poles=-1,-1,...)")
    cond = lam[-1] / lam[0]
    if cond > MAX_P_CONDITION:
        raise ClgpError("P", f"is ill-conditioned: cond(P) = {cond:.2g} > {MAX_P_CONDITION:.0e} for k = {gains} "
                        "(s = b^T P e would lose more than 10 digits); choose slower poles (e.g. --poles=-1,-1,...)")


def lyapunov_function_of_gains(n: int, Q: np.ndarray | None = None, R: float = 1.0) -> ca.Function:
    """``lyapunov_P(k[n]) -> P[n x n]`` solved symbolically (CasADi MX, differentiable in k).

    The vectorized equation ``(I kron A_cl^T + A_cl^T kron I) vec(P) = -vec(S)`` is
    reduced to the n(n+1)/2 unknowns of the symmetric P and solved with a symbolic
    linear solve, so P, dP/dk, and generated C all come from one expression.

    Parameters
    ----------
    n : int
        The order.
    Q, R : array, float
        Of S = Q + k^T R k.

    Returns
    -------
    casadi.Function
        ``lyapunov_P(k) -> P``, P solving ``A_cl^T P + P A_cl + S = 0`` for A_cl = A - b k.
    """
    Qm = positive_definite("Q", np.eye(n) if Q is None else Q, n)
    Rv = float(positive_definite("R", R, 1)[0, 0])
    k = ca.MX.sym("k", n)
    A, b = integrator_chain(n)
    A_cl = ca.DM(A) - ca.DM(b) @ k.T
    S = ca.DM(Qm) + Rv * (k @ k.T)
    # Map the free entries (i <= j) of symmetric P into vec(P) (column-major).
    idx = [(i, j) for j in range(n) for i in range(j + 1)]
    E = np.zeros((n * n, len(idx)))
    for c, (i, j) in enumerate(idx):
        E[i + j * n, c] = 1.0
        E[j + i * n, c] = 1.0
    I = ca.DM.eye(n)
    L = ca.kron(I, A_cl.T) + ca.kron(A_cl.T, I)
    # Rows of the upper triangle are enough: the residual is symmetric.
    rows = [i + j * n for (i, j) in idx]
    M = (L @ ca.DM(E))[rows, :]
    rhs = -ca.vec(S)[rows]
    p = ca.solve(M, rhs, "qr")
    P = ca.reshape(ca.DM(E) @ p, n, n)
    return ca.Function("lyapunov_P", [k], [P], ["k"], ["P"])
