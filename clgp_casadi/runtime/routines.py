"""The runtime's routines one by one, through ctypes: the history stack and the GP window.

For tests and benchmarks that check each C routine against an independent reference (the
Python oracles in tests/, numpy, scikit-learn): :class:`CStack` and :class:`CWindow` hold a
``clgp_stack`` / ``clgp_window`` of a loaded :class:`~clgp_casadi.runtime.binding.RuntimeLibrary`
(its sizes: m weights and p stack points, n inputs and N window points) and call
``clgp_stack_consider``, ``clgp_window_add``, ``clgp_window_refit``, ``clgp_gp_lml`` on it.
The structs are the mirrors of :mod:`~clgp_casadi.runtime.layout`, checked against the library's sizes.
"""
from __future__ import annotations

import ctypes
import threading
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from clgp_casadi.c_compiler import compile_sources, default_cache_dir
from clgp_casadi.errors import ClgpError
from clgp_casadi.runtime import runtime_source
from clgp_casadi.runtime.binding import RuntimeLibrary
from clgp_casadi.runtime.layout import check_size, stack_type, window_type, work_type

_P = ctypes.POINTER
_D, _I = ctypes.c_double, ctypes.c_int


_STACK_LIBS: dict[Path, ctypes.CDLL] = {}
_STACK_LOCK = threading.Lock()


def stack_library(m: int, p: int, directory: Path | None = None, nu: int = 1) -> ctypes.CDLL:
    """The history stack alone (``clgp_stack.c``, ``clgp_linalg.c``) for m weights and p samples.

    Plant-independent: only the sizes are compiled in (a config header of three macros), so
    one small library per (m, p, nu) serves every plant; cached by content like the runtime.

    Parameters
    ----------
    m : int
        Regressor length.
    p : int
        Stack capacity (samples).
    directory : Path, optional
        Cache directory (default :func:`clgp_casadi.c_compiler.default_cache_dir`).
    nu : int, optional
        Rows per sample (channels; default 1).

    Returns
    -------
    ctypes.CDLL
        The loaded library.
    """
    config = (f"/* the history stack's sizes */\n#ifndef CLGP_LEARNER_CONFIG_H\n#define CLGP_LEARNER_CONFIG_H\n"
              f"#define CLGP_NW {int(m)}\n#define CLGP_NSTACK {int(p)}\n"
              + (f"#define CLGP_NU {int(nu)}\n" if nu != 1 else "") + "#endif\n")
    files = {"clgp_learner_config.h": config.encode()}
    for name in ("clgp_real.h", "clgp_linalg.h", "clgp_linalg.c", "clgp_stack.h", "clgp_stack.c"):
        files[name] = runtime_source(name).encode()
    path = compile_sources(files, ["clgp_linalg.c", "clgp_stack.c"], f"clgp_stack_{int(m)}_{int(p)}_{int(nu)}",
                           directory or default_cache_dir() / "runtime")
    with _STACK_LOCK:
        if path not in _STACK_LIBS:
            _STACK_LIBS[path] = ctypes.CDLL(str(path))
        return _STACK_LIBS[path]


class CStack:
    """A ``clgp_stack`` (p samples of nu x m regressors) and its routines.

    ``CStack(m, p)`` uses :func:`stack_library`; ``CStack(m, p, lib)`` a loaded runtime
    library of those sizes; ``nu`` rows per sample (channels, default 1).
    """

    def __init__(self, m: int, p: int, lib: ctypes.CDLL | None = None, nu: int = 1) -> None:
        self._T = stack_type(m, p, nu)
        self.lib = lib if lib is not None else stack_library(m, p, nu=nu)
        check_size(self.lib, "stack", self._T)
        self.m, self.p, self.nu = m, p, nu
        self.s = self._T()
        self.lib.clgp_stack_init(ctypes.byref(self.s))
        for f in ("clgp_stack_lambda_min", "clgp_stack_lambda_max", "clgp_stack_novelty"):
            getattr(self.lib, f).restype = _D

    def consider(self, phi: np.ndarray, y: float | np.ndarray, eps_rec: float) -> bool:
        """``clgp_stack_consider``: record (Phi, y) if novel and useful; True if the stack changed.

        Parameters
        ----------
        phi : numpy.ndarray
            The regressor Phi (nu x m; m with one channel).
        y : float or numpy.ndarray
            Its targets (nu).
        eps_rec : float
            The novelty threshold.

        Returns
        -------
        bool
            True if the point was appended or replaced one.
        """
        v = np.ascontiguousarray(np.reshape(phi, (self.nu * self.m,)), dtype=float)
        t = np.ascontiguousarray(np.reshape(y, (self.nu,)), dtype=float)
        return bool(self.lib.clgp_stack_consider(ctypes.byref(self.s), v.ctypes.data_as(_P(_D)),
                                                 t.ctypes.data_as(_P(_D)), _D(eps_rec)))

    @property
    def Z(self) -> np.ndarray:
        """The stored rows, size nu x m (sample-major)."""
        return np.array(self.s.Z).reshape(self.p * self.nu, self.m)[: self.s.size * self.nu]

    @property
    def y(self) -> np.ndarray:
        """The stored targets (size nu)."""
        return np.array(self.s.y)[: self.s.size * self.nu]

    def lambda_min(self) -> float:
        """``clgp_stack_lambda_min``: lambda_min(Z^T Z) (Jacobi), clipped at 0."""
        return float(self.lib.clgp_stack_lambda_min(ctypes.byref(self.s)))

    def lambda_max(self) -> float:
        """``clgp_stack_lambda_max``: lambda_max(Z^T Z) (Jacobi)."""
        return float(self.lib.clgp_stack_lambda_max(ctypes.byref(self.s)))


class CWindow:
    """A ``clgp_window`` (N points of n inputs), its refit work space and its routines."""

    def __init__(self, lib: RuntimeLibrary) -> None:
        st = lib.structure
        n, N = st.n, st.gp_points
        self._W, self._K = window_type(n, N), work_type(N)
        check_size(lib.lib, "window", self._W)
        check_size(lib.lib, "work", self._K)
        self.rt, self.lib, self.n, self.N = lib, lib.lib, n, N
        self.g, self.wk = self._W(), self._K()
        self.lib.clgp_window_init(ctypes.byref(self.g))
        self.lib.clgp_gp_lml.restype = _D
        self.evaluations, self.iterations = ctypes.c_long(0), ctypes.c_long(0)

    def add(self, x: np.ndarray, y: float) -> None:
        """``clgp_window_add``: append (x, y), dropping the oldest point when full (O(N^2) once fitted).

        Parameters
        ----------
        x : numpy.ndarray
            The input (n).
        y : float
            The target.
        """
        v = np.ascontiguousarray(x, dtype=float)
        if self.lib.clgp_window_add(ctypes.byref(self.g), ctypes.byref(self.wk), v.ctypes.data_as(_P(_D)), _D(y)):
            raise ClgpError("gp window", "the kernel matrix is not finite")

    def refit(self, config: Mapping[str, float | int | list]) -> None:
        """``clgp_window_refit`` with the ``clgp_config`` fields ``config``, then ``clgp_window_alpha``.

        Parameters
        ----------
        config : mapping
            The fields of :func:`~clgp_casadi.runtime.config.config_values`.
        """
        cfg = self.rt.Config()
        for name, v in config.items():
            if isinstance(v, list):
                getattr(cfg, name)[:] = v
            else:
                setattr(cfg, name, v)
        rc = self.lib.clgp_window_refit(ctypes.byref(self.g), ctypes.byref(self.wk), ctypes.byref(cfg),
                                        ctypes.byref(self.evaluations), ctypes.byref(self.iterations))
        if rc:
            raise ClgpError("gp window", f"the refit failed ({rc})")
        self.lib.clgp_window_alpha(ctypes.byref(self.g))

    def lml(self, theta: np.ndarray, jitter: float = 1e-10) -> tuple[float, np.ndarray]:
        """``clgp_gp_lml``: log p(y | X, theta) and its gradient in theta = [log ell, log sf2, log sn2].

        Parameters
        ----------
        theta : numpy.ndarray
            Log-hyperparameters (n + 2).
        jitter : float, optional
            The initial diagonal jitter (default 1e-10).

        Returns
        -------
        tuple of float and numpy.ndarray
            The LML and its gradient (n + 2).
        """
        th = np.ascontiguousarray(theta, dtype=float)
        grad = np.zeros(self.n + 2)
        v = self.lib.clgp_gp_lml(ctypes.byref(self.g), th.ctypes.data_as(_P(_D)), grad.ctypes.data_as(_P(_D)),
                                 ctypes.byref(self.wk), _D(jitter))
        return float(v), grad

    def mean(self, x: np.ndarray) -> float:
        """``clgp_window_mean``: mu(x) = sf2 sum_j alpha_j exp(sum_i c_i (x_i - X_ji)^2) over the window.

        What ``clgp_step`` evaluates for u_GP (by blocks of the generated ``gp_mean_block``).

        Parameters
        ----------
        x : numpy.ndarray
            The input (n).

        Returns
        -------
        float
            mu(x) with the window's last fit and alpha.
        """
        f = self.lib.clgp_window_mean
        f.restype = _D
        v = np.ascontiguousarray(x, dtype=float)
        return float(f(self.g.X, self.g.alpha, _I(self.size), self.g.ell, _D(self.g.sf2), v.ctypes.data_as(_P(_D))))

    @property
    def size(self) -> int:
        """Points in the window."""
        return int(self.g.size)

    @property
    def X(self) -> np.ndarray:
        """The window's inputs, size x n, oldest first."""
        return np.array(self.g.X).reshape(self.N, self.n)[: self.size]

    @property
    def y(self) -> np.ndarray:
        """The window's targets."""
        return np.array(self.g.y)[: self.size]

    @property
    def L(self) -> np.ndarray:
        """The lower Cholesky factor of K + (sn2 + jitter) I (size x size)."""
        return np.array(self.g.L).reshape(self.N, self.N)[: self.size, : self.size]

    @property
    def alpha(self) -> np.ndarray:
        """(K + (sn2 + jitter) I)^-1 y."""
        return np.array(self.g.alpha)[: self.size]

    @property
    def hyperparameters(self) -> tuple[np.ndarray, float, float, float]:
        """(ell, sf2, sn2, jitter) of the last fit."""
        return np.array(self.g.ell), float(self.g.sf2), float(self.g.sn2), float(self.g.jitter)
