"""The runtime's C structs mirrored in ctypes, once, and checked against the compiled sizes.

``clgp_config``, ``clgp_stack``, ``clgp_window``, ``clgp_refit_work`` and ``clgp_controller``
of ``clgp_learner.h`` / ``clgp_stack.h``, field by field in declaration order (double
build). The binding (``clgp_config``), the routines of the tests (the stack, the window)
and the per-sample stepper (the whole controller) use these types; :func:`check_size`
compares a mirror with the library's ``clgp_sizeof_*``, so a changed header is one clear
error instead of corrupted memory.
"""
from __future__ import annotations

import ctypes

from clgp_casadi.errors import ClgpError
from clgp_casadi.result import LOG_FIELDS
from clgp_casadi.runtime.config import CONFIG_FIELDS, QUEUE, Structure, sense_size

_D, _L, _I, _VP = ctypes.c_double, ctypes.c_long, ctypes.c_int, ctypes.c_void_p
_CTYPES = {"long": _L, "int": _I, "double": _D}


def _struct(name: str, fields: list[tuple[str, type]]) -> type[ctypes.Structure]:
    return type(name, (ctypes.Structure,), {"_fields_": fields})


def _per_channel(nu: int, size: int = 1) -> type:
    """``clgp_real x[size * CLGP_NU]``: a plain double for one channel (the one-channel mirror
    reads as before: ``c.u_prev`` is a float), else an array (same bytes either way)."""
    return _D if nu * size == 1 else _D * (nu * size)


def config_type(n: int) -> type[ctypes.Structure]:
    """``clgp_config`` for n states (:data:`~clgp_casadi.runtime.config.CONFIG_FIELDS`).

    Parameters
    ----------
    n : int
        The state dimension (``fixed_ell`` has n entries).

    Returns
    -------
    type
        A ``ctypes.Structure`` subclass.
    """
    return _struct("clgp_config", [(name, _D * n if ctype == "double[n]" else _CTYPES[ctype])
                                   for name, ctype in CONFIG_FIELDS])


def stack_type(m: int, p: int, nu: int = 1) -> type[ctypes.Structure]:
    """``clgp_stack``: p samples of nu x m regressors, Z^T Z, Z^T y, the spectrum and the counters.

    Parameters
    ----------
    m : int
        Regressor length.
    p : int
        Capacity (samples).
    nu : int, optional
        Rows per sample (channels; default 1).

    Returns
    -------
    type
        A ``ctypes.Structure`` subclass.
    """
    return _struct("clgp_stack", [("Z", _D * (p * nu * m)), ("y", _D * (p * nu)), ("size", _I),
                                  ("ZtZ", _D * (m * m)), ("Zty", _D * m), ("phi_last", _D * (nu * m)),
                                  ("has_last", _I), ("eig", _D * m),
                                  ("lam_min", _D), ("lam_max", _D), ("lam_valid", _I), ("recorded", _L),
                                  ("replaced", _L)])


def window_type(n: int, N: int) -> type[ctypes.Structure]:
    """``clgp_window``: N points of n inputs, the Cholesky factor, alpha and the hyperparameters.

    Parameters
    ----------
    n : int
        Input dimension.
    N : int
        Window size.

    Returns
    -------
    type
        A ``ctypes.Structure`` subclass.
    """
    return _struct("clgp_window", [("X", _D * (N * n)), ("y", _D * N), ("size", _I), ("L", _D * (N * N)),
                                   ("factored", _I), ("ell", _D * n), ("sf2", _D), ("sn2", _D), ("jitter", _D),
                                   ("alpha", _D * N), ("theta", _D * (n + 2)), ("has_theta", _I)])


def work_type(N: int) -> type[ctypes.Structure]:
    """``clgp_refit_work``: the kernel matrix and the inverse of its factor (N x N each).

    Parameters
    ----------
    N : int
        Window size.

    Returns
    -------
    type
        A ``ctypes.Structure`` subclass.
    """
    return _struct("clgp_refit_work", [("K", _D * (N * N)), ("A", _D * (N * N)), ("alpha", _D * N),
                                       ("tmp", _D * N)])


def controller_type(st: Structure) -> type[ctypes.Structure]:
    """``clgp_controller`` (``clgp_learner.h``) for the sizes of ``st``.

    The layout follows the header's declarations: ``cfg``, ``par[2]``, ``active``, the
    step's state (``w``, ``m_rob``, ``k``, ``log``, ``phi``, ``x_ref``, ``sense``, ``u_prev``,
    ...), the actuator's (with ``CLGP_ACTUATED``), the queue, ``stack``, ``win``, ``work`` and
    the learner's counters. The per-channel fields (``m_rob``, ``u_prev``, ...) are one
    double with one channel and ``st.nu`` doubles else; ``win`` is one window per channel
    (a plain struct with one).

    Parameters
    ----------
    st : Structure
        Sizes n, m, N, p and the sensing/actuator structure.

    Returns
    -------
    type
        A ``ctypes.Structure`` subclass.
    """
    n, m, N, p, nu = st.n, st.m, st.gp_points, st.stack_capacity, st.nu
    n_sense = sense_size(st)
    ch = _per_channel
    sample = _struct("clgp_sample", [("k", _L), ("flags", _I), ("x", _D * n), ("phi", _D * (nu * m)),
                                     ("a", ch(nu)), ("target", ch(nu))])
    params = _struct("clgp_params", [("cl_M", _D * (m * m)), ("Zty", _D * m), ("phi_last", _D * (nu * m)),
                                     ("X_gp", _D * (N * n)), ("alpha_gp", _D * (nu * N)), ("ell_gp", _D * (nu * n)),
                                     ("sf2_gp", ch(nu)), ("n_gp", _I)])
    fields: list[tuple[str, type]] = [
        ("cfg", config_type(n)), ("par", params * 2), ("active", _I), ("w", _D * m), ("m_rob", ch(nu)), ("k", _L),
        ("log", _D * (len(LOG_FIELDS) * nu)), ("phi", _D * (nu * m)), ("x_ref", _D * n),
        ("sense", _D * max(n_sense, 1)), ("u_prev", ch(nu)), ("u_safe", ch(nu)), ("saturated", _L), ("faults", _L),
        ("frozen", _I), ("fault_what", _I), ("u_gp_fn", _VP), ("u_gp_ctx", _VP),
    ]
    if st.actuated:
        fields.append(("u_sent", ch(nu)))
        if st.delay > 0:
            fields += [("delay_u", _D * (st.delay * nu)), ("delay_sat", _D * (st.delay * nu))]
    win = window_type(n, N)
    fields += [("q", sample * QUEUE), ("head", _I), ("tail", _I), ("dropped", _L), ("stack", stack_type(m, p, nu)),
               ("win", win if nu == 1 else win * nu), ("work", work_type(N)), ("fits", _L), ("updates", _L),
               ("evaluations", _L), ("iterations", _L), ("error", _I)]
    return _struct("clgp_controller", fields)


def check_size(lib: ctypes.CDLL, name: str, struct: type) -> None:
    """Refuse a mirror whose size differs from the library's ``clgp_sizeof_<name>()``.

    Parameters
    ----------
    lib : ctypes.CDLL
        The loaded runtime.
    name : str
        The struct's name without ``clgp_`` (``"stack"``, ``"window"``, ``"controller"``, ...).
    struct : type
        Its ctypes mirror.

    Raises
    ------
    ClgpError
        ``runtime``, naming the struct and the library, if the sizes differ (the header changed).
    """
    f = getattr(lib, f"clgp_sizeof_{name}")
    f.restype = ctypes.c_ulong
    if f() != ctypes.sizeof(struct):
        raise ClgpError("runtime", f"the mirror of clgp_{name} does not match {lib._name} (the C header changed)")
