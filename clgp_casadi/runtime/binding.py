"""The binding: the runtime compiled for one law and called from Python through ctypes.

:func:`runtime_library` generates the law's Functions (:mod:`~clgp_casadi.runtime.functions`)
into C, adds the config header (:mod:`~clgp_casadi.runtime.config`) and the runtime files
verbatim, and compiles them with :func:`clgp_casadi.c_compiler.compile_sources` (cached by content:
the same law and structure reuse the library, in this process and across processes).
:meth:`RuntimeLibrary.run` runs one closed loop (``clgp_sim_run``) in one call and returns
the recorded arrays. A compensator given as a Python object is called back from C once per
sample (the slow path).
"""
from __future__ import annotations

import ctypes
import os
import signal
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import NotRequired, TypedDict

import casadi as ca
import numpy as np

from clgp_casadi.c_compiler import compile_sources, default_cache_dir
from clgp_casadi.errors import ClgpError
from clgp_casadi.jit import generate_source
from clgp_casadi.result import LOG_FIELDS  # the columns of CLGP_LOG_* in clgp_learner.h
from clgp_casadi.runtime import LIBRARY_SOURCES, RUNTIME_FILES, runtime_source
from clgp_casadi.runtime.config import CONFIG_FIELDS, Structure, config_header
from clgp_casadi.runtime.layout import config_type

#: ``clgp_run.status`` values.
RUN_OK, RUN_LEARNER, RUN_DIVERGED, RUN_FAULT = 0, 1, 3, 4
#: ``clgp_run.fault_what``: what was not finite.
FAULT_WHAT = {1: "the measured state x", 2: "the measured free acceleration a", 3: "the command u",
              4: "the weights w"}

_P = ctypes.POINTER
#: ``clgp_u_gp_fn``: f(x, ctx, u_gp) writes the nu values u_gp.
_COMPENSATOR = ctypes.CFUNCTYPE(None, _P(ctypes.c_double), ctypes.c_void_p, _P(ctypes.c_double))


class _Run(ctypes.Structure):
    _fields_ = [
        ("K", ctypes.c_long), ("d_scale", ctypes.c_double), ("k_dist", ctypes.c_long), ("bound", ctypes.c_double),
        ("x0", _P(ctypes.c_double)), ("w0", _P(ctypes.c_double)), ("noise", _P(ctypes.c_double)),
        ("X", _P(ctypes.c_double)), ("W", _P(ctypes.c_double)), ("LOG", _P(ctypes.c_double)),
        ("PHI", _P(ctypes.c_double)), ("XREF", _P(ctypes.c_double)), ("ev_k", _P(ctypes.c_long)),
        ("ev_lam", _P(ctypes.c_double)),
        ("ev_capacity", ctypes.c_long), ("ev_count", ctypes.c_long), ("Z_end", _P(ctypes.c_double)),
        ("y_end", _P(ctypes.c_double)), ("stack_end", ctypes.c_long * 3), ("refit_seconds", ctypes.c_double),
        ("update_seconds", ctypes.c_double), ("k_stop", ctypes.c_long), ("status", ctypes.c_int),
        ("fault_what", ctypes.c_int), ("learner_error", ctypes.c_int), ("stop", ctypes.c_int),
    ]


def _ptr(a: np.ndarray | None, ctype: type = ctypes.c_double) -> ctypes._Pointer | None:
    return None if a is None else a.ctypes.data_as(_P(ctype))


@dataclass
class RunArrays:
    """What one closed-loop run recorded (row k is sample k; ``k_stop`` rows are valid).

    ``X`` (K+1 x n) true states, ``W`` (K+1 x m) weights, ``LOG`` (K x len(LOG_FIELDS) nu,
    column-major; column j nu + i is term j of channel i), ``PHI`` (K x nu m) Phi(x_meas)
    (each row the nu x m matrix column-major: entry (i, j) at j nu + i), ``XREF`` (K+1 x n)
    the reference state x_ref(t_k); stack events ``events_k`` (the sample after which the
    stack changed) with ``events_lambda`` (lambda_min, lambda_max of Z^T Z then); the stack
    at the end of learning ``Z_end``/``y_end`` (its rows, sample-major: the first
    ``stack_end[0] * nu``) with ``stack_end = (size, recorded, replaced)``; the learner's
    counters ``summary``. ``nu`` is the number of channels; with one every shape is the
    single-input one (``PHI`` K x m, ``Z_end`` p x m, ``y_end`` p).
    """

    X: np.ndarray
    W: np.ndarray
    LOG: np.ndarray
    PHI: np.ndarray
    XREF: np.ndarray
    events_k: np.ndarray
    events_lambda: np.ndarray
    Z_end: np.ndarray
    y_end: np.ndarray
    stack_end: tuple[int, int, int]
    summary: LearnerSummary
    refit_seconds: float
    update_seconds: float
    status: int
    k_stop: int
    fault: str
    wall_s: float = 0.0
    nu: int = 1


class ChannelHyper(TypedDict):
    """One channel's GP hyperparameters (``clgp_summary``'s tail)."""

    sf2: float
    sn2: float
    ell: list[float]


class LearnerSummary(TypedDict):
    """The learner's counters and hyperparameters after a run (``clgp_summary``).

    ``sf2``, ``sn2``, ``ell`` and ``window_size`` are channel 0's window; with several
    channels ``channels`` lists every channel's hyperparameters (channel 0 first).
    """

    fits: int
    window_updates: int
    likelihood_evaluations: int
    iterations: int
    window_size: int
    sf2: float
    sn2: float
    dropped: int
    saturated: int
    faults: int
    ell: list[float]
    channels: NotRequired[list[ChannelHyper]]


def summary_size(n: int, nu: int = 1) -> int:
    """``CLGP_NSUMMARY``: 11 + n numbers, and n + 2 more per further channel.

    Parameters
    ----------
    n : int
        The state dimension.
    nu : int, optional
        Channels (default 1).

    Returns
    -------
    int
        ``11 + n + (nu - 1) (n + 2)``.
    """
    return 11 + n + (nu - 1) * (n + 2)


def summary_of(values: list[float], n: int, nu: int = 1) -> LearnerSummary:
    """The learner's counters by name from ``clgp_summary``'s array (``CLGP_NSUMMARY`` numbers).

    Parameters
    ----------
    values : list of float
        ``[fits, window updates, LML evaluations, iterations, window size, sf2, sn2, dropped,
        saturated, faults, stack size, ell_1..ell_n]`` (channel 0's window), then ``[sf2, sn2,
        ell_1..ell_n]`` of each channel 1..nu-1.
    n : int
        The state dimension (length of ell).
    nu : int, optional
        Channels (default 1: no ``channels`` key).

    Returns
    -------
    LearnerSummary
        The same by name; with nu > 1 ``channels`` holds every channel's sf2, sn2 and ell.
    """
    s = values
    out: LearnerSummary = {
        "fits": int(s[0]), "window_updates": int(s[1]), "likelihood_evaluations": int(s[2]),
        "iterations": int(s[3]), "window_size": int(s[4]), "sf2": float(s[5]), "sn2": float(s[6]),
        "dropped": int(s[7]), "saturated": int(s[8]), "faults": int(s[9]),
        "ell": [float(v) for v in s[11:11 + n]]}
    if nu > 1:
        tail = [s[11 + n + j * (n + 2):11 + n + (j + 1) * (n + 2)] for j in range(nu - 1)]
        channels: list[ChannelHyper] = [{"sf2": out["sf2"], "sn2": out["sn2"], "ell": list(out["ell"])}]
        channels += [{"sf2": float(t[0]), "sn2": float(t[1]), "ell": [float(v) for v in t[2:]]} for t in tail]
        out["channels"] = channels
    return out


class RuntimeLibrary:
    """The compiled runtime of one law and structure (:class:`~clgp_casadi.runtime.config.Structure`)."""

    def __init__(self, path: Path, st: Structure) -> None:
        self.path, self.structure = path, st
        self.lib = ctypes.CDLL(str(path))
        self.lib.clgp_sim_run.restype = ctypes.c_int
        for f in ("clgp_sizeof_controller", "clgp_sizeof_config", "clgp_sizeof_run"):
            getattr(self.lib, f).restype = ctypes.c_ulong
        self.Config = config_type(st.n)
        if (self.lib.clgp_sizeof_config() != ctypes.sizeof(self.Config)
                or self.lib.clgp_sizeof_run() != ctypes.sizeof(_Run)):
            raise ClgpError("runtime", f"the binding's structs do not match {path.name} (rebuild the cache)")
        self._controller_doubles = int(self.lib.clgp_sizeof_controller()) // 8 + 1
        self._lock = threading.Lock()  # the generated functions' work arrays are static

    def run(self, config: Mapping[str, float | int | list], *, K: int, x0: np.ndarray, w0: np.ndarray,
            d_scale: float, k_dist: int, bound: float, noise: np.ndarray | None = None,
            compensator: Callable[[np.ndarray], float] | None = None) -> RunArrays:
        """Run the closed loop (``clgp_sim_run``) for K samples; see :class:`RunArrays`.

        Parameters
        ----------
        config : mapping
            The ``clgp_config`` fields (:func:`~clgp_casadi.runtime.config.config_values`).
        K : int
            Samples.
        x0, w0 : numpy.ndarray
            Initial true state (n) and weights (m).
        d_scale : float
            The disturbance acts as ``d_scale d(x, t)`` from sample ``k_dist`` (-1: never).
        k_dist : int
            First disturbed sample, or -1.
        bound : float
            Divergence bound on max |x_i|.
        noise : numpy.ndarray, optional
            K x (n + nu) measurement noise (states, then each channel's a), or None.
        compensator : callable, optional
            ``x_meas -> u_gp`` (a number, or nu numbers) called from C at every sample from
            the schedule's compensation start (replaces the online windows).

        Returns
        -------
        RunArrays
            The recorded run.
        """
        st = self.structure
        n, m, p, nu = st.n, st.m, st.stack_capacity, st.nu
        cfg = self.Config()
        for name, _ in CONFIG_FIELDS:
            v = config[name]
            if isinstance(v, list):
                getattr(cfg, name)[:] = v
            else:
                setattr(cfg, name, v)
        X, W = np.zeros((K + 1, n)), np.zeros((K + 1, m))
        # LOG column-major, as clgp_sim_run writes it: each term is a contiguous column
        LOG, PHI, XREF = np.zeros((K, len(LOG_FIELDS) * nu), order="F"), np.zeros((K, nu * m)), np.zeros((K + 1, n))
        cap = max(int(config["k_learn_end"]), 1)  # type: ignore[arg-type]
        ev_k, ev_lam = np.zeros(cap, dtype=np.int_), np.zeros((cap, 2))
        Z_end, y_end = np.zeros((p * nu, m)), np.zeros(p * nu)
        x0 = np.ascontiguousarray(x0, dtype=float)
        w0 = np.ascontiguousarray(w0, dtype=float)
        noise_c = None if noise is None else np.ascontiguousarray(noise, dtype=float)
        run = _Run(K=K, d_scale=d_scale, k_dist=k_dist, bound=bound, x0=_ptr(x0), w0=_ptr(w0), noise=_ptr(noise_c),
                   X=_ptr(X), W=_ptr(W), LOG=_ptr(LOG), PHI=_ptr(PHI), XREF=_ptr(XREF), ev_k=_ptr(ev_k, ctypes.c_long),
                   ev_lam=_ptr(ev_lam), ev_capacity=cap, Z_end=_ptr(Z_end), y_end=_ptr(y_end))
        ctrl = (ctypes.c_double * self._controller_doubles)()
        raised: list[BaseException] = []
        callback = None
        if compensator is not None:
            def _call(x: ctypes._Pointer, _ctx: int, u_gp: ctypes._Pointer) -> None:
                try:
                    v = compensator(np.ctypeslib.as_array(x, shape=(n,)).copy())
                    for i, e in enumerate(np.broadcast_to(np.asarray(v, dtype=float).ravel(), (nu,))):
                        u_gp[i] = float(e)
                except BaseException as exc:  # re-raised below: C cannot unwind Python
                    raised.append(exc)
                    for i in range(nu):
                        u_gp[i] = float("nan")
            callback = _COMPENSATOR(_call)
            self.lib.clgp_set_compensator(ctrl, callback, None)
        with self._lock:
            status = self._run_interruptibly(ctrl, cfg, run)
        if raised:
            raise raised[0]
        out = (ctypes.c_double * summary_size(n, nu))()
        self.lib.clgp_summary(ctrl, out)
        summary = summary_of(list(out), n, nu)
        n_ev = min(int(run.ev_count), cap)
        return RunArrays(X=X, W=W, LOG=LOG, PHI=PHI, XREF=XREF, events_k=ev_k[:n_ev].astype(int),
                         events_lambda=ev_lam[:n_ev],
                         Z_end=Z_end, y_end=y_end, stack_end=(int(run.stack_end[0]), int(run.stack_end[1]),
                                                              int(run.stack_end[2])),
                         summary=summary, refit_seconds=float(run.refit_seconds),
                         update_seconds=float(run.update_seconds), status=int(status), k_stop=int(run.k_stop),
                         fault=FAULT_WHAT.get(int(run.fault_what), ""), nu=nu)


    def _run_interruptibly(self, ctrl: ctypes.Array, cfg: ctypes.Structure, run: _Run) -> int:
        """``clgp_sim_run`` in a worker thread (ctypes releases the GIL), so that Ctrl-C reaches
        this one: it sets ``run.stop``, the loop ends within 1024 samples, and the interrupt is
        raised here once the loop is done (a long run is never uninterruptible).

        The wait is on an Event the worker sets when it returns, not on ``Thread.join``: in
        Python 3.11 a join interrupted by Ctrl-C marks a running thread as stopped, and leaving
        while the loop still writes into this call's arrays would crash the process.
        """
        result: list[int] = []
        done = threading.Event()

        def target() -> None:
            try:
                result.append(self.lib.clgp_sim_run(ctrl, ctypes.byref(cfg), ctypes.byref(run)))
            finally:
                done.set()

        worker = threading.Thread(target=target, daemon=True)
        # SIGINT is held while the thread starts and delivered right after, into the wait
        # below; the loop's thread inherits the mask, so only this thread takes the signal
        held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            worker.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
        try:
            while not done.is_set():  # wake every 0.1 s: a Ctrl-C is taken within that
                done.wait(0.1)
        except KeyboardInterrupt:
            run.stop = 1
            while not done.is_set():  # the loop writes into this call's arrays: never leave before it ends
                try:
                    done.wait()
                except KeyboardInterrupt:
                    continue
            raise
        return result[0]


_LOADED: dict[Path, RuntimeLibrary] = {}
_LOADED_LOCK = threading.Lock()


def project_files(st: Structure, functions_name: str = "clgp_functions") -> dict[str, bytes]:
    """The runtime project of ``st``: generated functions, config header and the runtime files.

    Parameters
    ----------
    st : Structure
        Sizes, structure and the generated Functions (with the closed loop's).
    functions_name : str, optional
        Base name of the generated C file and header.

    Returns
    -------
    dict of str to bytes
        File name to contents.
    """
    import tempfile


    fns: list[ca.Function] = [*st.functions.values(), *st.sim_functions.values()]
    with tempfile.TemporaryDirectory(prefix="clgp-rt-") as d:
        c_path = generate_source(fns, functions_name, Path(d))
        files = {c_path.name: c_path.read_bytes(), c_path.with_suffix(".h").name: c_path.with_suffix(".h").read_bytes()}
    zero = {name: ([0.0] * st.n if ctype == "double[n]" else 0) for name, ctype in CONFIG_FIELDS}
    files["clgp_learner_config.h"] = config_header(st, zero, [f"{functions_name}.h"]).encode()
    for name in RUNTIME_FILES:
        files[name] = runtime_source(name).encode()
    return files


def runtime_library(st: Structure, directory: Path | None = None) -> RuntimeLibrary:
    """The compiled runtime of ``st``, from the cache when its project is unchanged.

    Parameters
    ----------
    st : Structure
        Sizes, structure and Functions (``sim_functions`` must be set).
    directory : Path, optional
        Cache directory (default :func:`clgp_casadi.c_compiler.default_cache_dir`).

    Returns
    -------
    RuntimeLibrary
        Loaded once per process and library file.

    Raises
    ------
    CompileError
        If there is no C compiler or the project does not compile.
    """
    files = project_files(st)
    path = compile_sources(files, ["clgp_functions.c", *LIBRARY_SOURCES], f"clgp_rt_{st.prefix}",
                           directory or default_cache_dir() / "runtime", compiler=os.environ.get("CC") or "gcc")
    with _LOADED_LOCK:
        if path not in _LOADED:
            _LOADED[path] = RuntimeLibrary(path, st)
        return _LOADED[path]
