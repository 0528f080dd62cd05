"""The controller in the user's own loop: ``u = ctrl.step(t, x, accel)`` over the compiled runtime.

:class:`Controller` runs the learner of ``simulate`` and of every generated project (the C
runtime, ``clgp_learner.h``) one sample at a time, on a plant the user integrates or drives
(a simulator of their own, gymnasium, MuJoCo, a robot). Per call, with x measured at t_k:

    a_k    = accel_k - g(x_k) u_(k-1)               (accel = the measured x_n'; or the
                                                     runtime's observer, accel="estimated")
    status = clgp_step(c, t_k, x_k, a_k, &u_k)      (law, GP sum, CL step, robust gain)
    clgp_learn(c)                                   (history stack, GP window, refits;
                                                     learn="background": the caller's ctrl.learn())

and ``u_k`` is the command to apply over [t_k, t_k + dt). The schedule of the case
(learning until ``learning_end``, GP data, refits) counts samples: the loop must call
``step`` once every ``settings.dt``. A non-finite x (or accel) is a fault: ``u_k`` is the
safe command (the last finite u), learning stays frozen, and :attr:`Controller.status`
names it. See docs/theory.md section 7 for the cases and docs/tutorials/user-loop.md.
"""
from __future__ import annotations

import ctypes
import enum
import hashlib
import json
import struct
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from clgp_casadi.cases import Case, get_case
from clgp_casadi.choices import LearnMode, check_choice
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.design import Design
from clgp_casadi.errors import ClgpError, check_types, finite_vector
from clgp_casadi.plant import Plant
from clgp_casadi.reference import ReferenceSpec, as_reference
from clgp_casadi.runtime.binding import project_files, summary_of, summary_size
from clgp_casadi.runtime.config import config_values
from clgp_casadi.runtime.library import structure_of
from clgp_casadi.runtime.stepper import StepperLibrary, restore_state, state_bytes, stepper_library
from clgp_casadi.safe_output import atomic_write
from clgp_casadi.settings import SimulationSettings
from clgp_casadi.versions import __version__

__all__ = ["Controller", "StepStatus"]

_MAGIC = b"CLGP-CONTROLLER-STATE 1\n"


class StepStatus(enum.IntFlag):
    """The status bits of ``clgp_step`` (``clgp_learner.h``): 0 is OK."""

    OK = 0
    FAULT_INPUT = 1   # x_k or a_k not finite: u_k is the safe command, learning frozen
    FAULT_OUTPUT = 2  # the generated step failed or gave a non-finite u_k or w_k+1
    DROPPED = 4       # the learner's queue was full: this sample was not queued


@dataclass(frozen=True)
class _Identity:
    """What a saved state was made for: one hash per field a load checks."""

    plant: str
    law: str
    settings: str
    runtime: str


def _sha(*parts: object) -> str:
    return hashlib.sha256("\x1f".join(str(p) for p in parts).encode()).hexdigest()[:32]


class Controller:
    """The learning controller of one plant, stepped by the user's loop (module docstring).

    Parameters
    ----------
    plant : Plant
        The model the law is built from; ``w_true`` may be None (a control-only plant).
    case : str or Case
        ``"a"``..``"e"`` or a :class:`~clgp_casadi.cases.Case` (default ``"e"``).
    design : Design, optional
        Gains and P (default ``Design.for_plant(plant)``).
    law, settings : LawSettings, SimulationSettings
        The law and the run settings (dt, schedule, stack, GP window, sensors, actuator;
        ``T``, ``x0`` and the disturbance settings do not apply: the user's plant runs).
    reference : Reference or callable, optional
        r(t) (default 0.5 sin t).
    learn : {"step", "background"}
        ``"step"`` (default): ``clgp_learn`` runs inside :meth:`step`; ``"background"``: the
        caller runs :meth:`learn` (between steps, in the loop's own thread: the library is
        built without the two-core fences of ``clgp_learner.h``).
    w0 : array, optional
        Initial weights (default: zeros for a learning case; the case's fixed weights from
        ``w_true`` otherwise, so a control-only plant with a fixed-weight case needs it).
    runtime_reference : bool
        If True, :meth:`step` takes the reference at each sample, ``r=[r, r', ..., r^(n)]``
        (an outer loop's output), instead of evaluating ``reference`` at t.

    Notes
    -----
    The same library as ``simulate`` for the same law and settings (cached by content);
    one controller of a law per process may step at a time, and not while ``simulate``
    runs the same law in another thread (the generated functions' work arrays are static).
    """

    def __init__(self, plant: Plant, case: str | Case = "e", *, design: Design | None = None,
                 law: LawSettings = LawSettings(), settings: SimulationSettings = SimulationSettings(),
                 reference: ReferenceSpec = None, learn: LearnMode = "step", w0: Any = None,
                 runtime_reference: bool = False) -> None:
        check_types(plant=(plant, Plant), case=(case, (str, Case)), design=(design, (Design, type(None))),
                    law=(law, LawSettings), settings=(settings, SimulationSettings))
        self.learn_mode: LearnMode = check_choice("learn", learn, LearnMode)
        self.plant, self.law_settings, self.settings = plant, law, settings
        self.case = case if isinstance(case, Case) else get_case(case)
        self.design = design if design is not None else Design.for_plant(plant)
        self.reference = as_reference(reference, plant.channels)
        n, m = plant.n, plant.m
        if w0 is not None:
            self._w0 = finite_vector("w0", w0, length=m)
        elif self.case.learning:
            self._w0 = np.zeros(m)
        elif plant.control_only:
            raise ClgpError("w0", f"case {self.case.name} keeps fixed weights; a control-only plant "
                            "(w_true=None) needs them given as w0")
        else:
            self._w0 = self.case.initial_weights(plant.w_star)
        cl = ControlLaw(plant, self.design, self.reference, law)
        self.runtime_reference = bool(runtime_reference)
        st = structure_of(cl, settings, runtime_reference=self.runtime_reference, with_plant=not plant.control_only)
        self._rt: StepperLibrary = stepper_library(st)
        self._config = config_values(self.case, settings, n)
        self._c = self._rt.Controller()
        self._cp = ctypes.addressof(self._c)
        nu = self._nu = plant.channels
        self._x = (ctypes.c_double * n)()
        self._r = (ctypes.c_double * (n + nu))()
        self._rv = np.ctypeslib.as_array(self._r)
        self._xv = np.ctypeslib.as_array(self._x)
        if nu == 1:  # clgp_step's a and u: one channel, plain doubles (the 1 kHz loop's fast path)
            self._u = ctypes.c_double(0.0)
            self._a = ctypes.c_double(0.0)
            self._ubyref: Any = ctypes.byref(self._u)
            self._abyref: Any = ctypes.byref(self._a)
        else:  # one per channel
            self._ua, self._aa = (ctypes.c_double * nu)(), (ctypes.c_double * nu)()
            self._ubyref, self._abyref = self._ua, self._aa
            self._av = np.ctypeslib.as_array(self._aa)
            self._accel = np.zeros(nu)
        self._measured = settings.sensors.accel == "measured"
        gain = plant.input_gain_function()
        self._gain = None if not plant.has_input_gain else gain
        self._started = False
        self._status = 0  # the last clgp_step's bits (an int in the loop, StepStatus outside)
        self._learn_in_step = self.learn_mode == "step"
        self._learn_error = 0
        functions_c = project_files(replace(st, sim_functions={}))["clgp_functions.c"]  # the law, not the plant
        self.identity = _Identity(
            plant=_sha(plant.name, n, plant.phi, gain.call([plant.x])[0]),
            law=hashlib.sha256(functions_c).hexdigest()[:32],
            settings=_sha(self.case, settings, sorted(self._config.items())),
            runtime=self._rt.digest[:32])

    # ---------------------------------------------------------------- the loop
    def _start(self) -> None:
        cfg = self._rt.Config()
        for name, value in self._config.items():
            if isinstance(value, list):
                getattr(cfg, name)[:] = value
            else:
                setattr(cfg, name, value)
        w0 = (ctypes.c_double * self.plant.m)(*self._w0)
        self._rt.lib.clgp_init_config(self._cp, ctypes.addressof(cfg), w0, self._x)
        self._started = True

    def step(self, t: float, x: Any, accel: Any = None, *, r: Any = None) -> Any:
        """One sample of the learning controller: the command u_k to apply over [t_k, t_k + dt).

        ``a_k = accel - g(x_k) u_(k-1)`` (measured x_n'; with ``settings.sensors.accel =
        "estimated"`` the runtime's observer estimates a_k and ``accel`` must be None), then
        ``u_k = -w_k^T phi(x_k) + k e_k + r^(n)(t_k) - u_GP,k - u_rob,k`` and the CL update
        ``w_k+1 = w_k + (cl_step(w_k) - w_k)`` in ``clgp_step`` and, with ``learn="step"``,
        ``clgp_learn``. The first call initializes the learner with x (the observer's start).

        Parameters
        ----------
        t : float
            The time of the sample (the reference r(t) is evaluated there).
        x : array of n floats
            The measured state.
        accel : float or array, optional
            The measured x_n' at t (before u_k acts), required with measured acceleration;
            for a multi-input plant each channel's y_i^(n_i) (then ``a_k = accel - G(x_k) u_(k-1)``).
        r : array of n + 1 floats, optional
            ``[r, r', ..., r^(n)]`` at t, required with ``runtime_reference`` (else refused);
            with channels each channel's ``[r_i, .., r_i^(n_i)]`` in turn (n + channels numbers).

        Returns
        -------
        float or numpy.ndarray
            u_k (one per channel for a multi-input plant); on a fault (non-finite x or accel)
            the safe command (the last finite u).

        Raises
        ------
        ClgpError
            ``accel`` given in estimated mode or missing in measured mode; ``x`` or ``r`` of
            the wrong length, or ``r`` given without (or missing with) ``runtime_reference``.
        """
        if not _fill(self._xv, x):
            raise ClgpError("x", f"must be {self.plant.n} numbers, got {x!r}")
        if self.runtime_reference:
            if r is None or not _fill(self._rv, r):
                raise ClgpError("r", f"must be the {self.plant.n + self._nu} numbers [r, r', ...] (runtime_reference), "
                                f"got {r!r}")
        elif r is not None:
            raise ClgpError("r", "is only taken with runtime_reference=True (the reference is r(t) here)")
        if not self._started:
            self._start()
        c = self._c
        if self._measured:
            if accel is None:
                raise ClgpError("accel", "is required: settings.sensors.accel is 'measured' (pass x_n' at t)")
        elif accel is not None:
            raise ClgpError("accel", "must be None: settings.sensors.accel is 'estimated' (the observer)")
        lib = self._rt.lib
        if self._nu > 1:
            return self._step_channels(t, accel)
        if self._measured:
            g = 1.0 if self._gain is None else float(self._gain(self._xv))
            self._a.value = float(accel) - g * c.u_prev
        else:
            self._a.value = 0.0
        self._status = lib.clgp_step(self._cp, self._r if self.runtime_reference else t, self._x, self._abyref,
                                     self._ubyref)
        if self._learn_in_step:
            self._learn_error = lib.clgp_learn(self._cp) or self._learn_error
        return self._u.value

    def _step_channels(self, t: float, accel: Any) -> np.ndarray:
        """:meth:`step` of a multi-input plant: a_k = accel - G(x_k) u_(k-1), u_k one per channel."""
        if not self._measured:
            self._av[:] = 0.0  # the runtime's observers estimate a
        elif not _fill(self._accel, accel):
            raise ClgpError("accel", f"must be {self._nu} numbers (y_i^(n_i) of each channel), got {accel!r}")
        else:
            u_prev = np.array(self._c.u_prev[:])
            G = np.eye(self._nu) if self._gain is None else np.asarray(self._gain(self._xv), dtype=float)
            self._av[:] = self._accel - G @ u_prev
        lib = self._rt.lib
        self._status = lib.clgp_step(self._cp, self._r if self.runtime_reference else t, self._x, self._abyref,
                                     self._ubyref)
        if self._learn_in_step:
            self._learn_error = lib.clgp_learn(self._cp) or self._learn_error
        return np.array(self._ua[:])

    def learn(self) -> int:
        """Run ``clgp_learn`` once: consume the queued samples (stack, GP window, due refits).

        Returns
        -------
        int
            ``clgp_learn``'s code: 0, or non-zero when a refit failed (also in :attr:`gp`).
        """
        if not self._started:
            return 0
        code = int(self._rt.lib.clgp_learn(self._cp))
        self._learn_error = code or self._learn_error
        return code

    # ---------------------------------------------------------------- what it learned
    @property
    def w(self) -> np.ndarray:
        """The weights w_k (a copy)."""
        return np.array(self._c.w[:]) if self._started else self._w0.copy()

    @property
    def k(self) -> int:
        """Samples stepped so far."""
        return int(self._c.k) if self._started else 0

    @property
    def status(self) -> StepStatus:
        """The last step's status bits (:class:`StepStatus`)."""
        return StepStatus(self._status)

    @property
    def frozen(self) -> bool:
        """True after a fault: learning is frozen for good (``c.frozen``)."""
        return bool(self._c.frozen)

    @property
    def stack(self) -> dict[str, Any]:
        """The history stack: size, capacity, recorded, replaced, lambda_min/max of Z^T Z, Z, y
        (with channels ``size`` counts samples and Z, y hold their rows, channels per sample)."""
        s = self._c.stack
        size, m = int(s.size), self.plant.m
        rows = size * self._nu
        lam = (self._rt.lib.clgp_stack_lambda_min(ctypes.addressof(s)),
               self._rt.lib.clgp_stack_lambda_max(ctypes.addressof(s))) if size else (0.0, 0.0)
        return {"size": size, "capacity": self.settings.stack.capacity, "recorded": int(s.recorded),
                "replaced": int(s.replaced), "lambda_min": float(lam[0]), "lambda_max": float(lam[1]),
                "Z": np.array(s.Z[:rows * m]).reshape(rows, m), "y": np.array(s.y[:rows])}

    @property
    def gp(self) -> dict[str, Any]:
        """The GP window: size, capacity N, hyperparameters (ell, sf2, sn2), fits, published size (with
        channels, channel 1's hyperparameters and ``channels``: each window's)."""
        n = self.plant.n
        out = (ctypes.c_double * summary_size(n, self._nu))()
        self._rt.lib.clgp_summary(self._cp, out)
        s = summary_of(list(out), n, self._nu)
        par = self._c.par[int(self._c.active)]
        return {"size": s["window_size"], "capacity": self.settings.gp.window, "ell": s["ell"], "sf2": s["sf2"],
                "sn2": s["sn2"], "fits": s["fits"], "window_updates": s["window_updates"],
                "published": int(par.n_gp), "dropped": s["dropped"], "faults": s["faults"],
                "error": self._learn_error, **({"channels": s["channels"]} if self._nu > 1 else {})}

    # ---------------------------------------------------------------- keeping it
    def _header(self) -> dict[str, Any]:
        return {"clgp_casadi": __version__, "plant_name": self.plant.name, "case": self.case.name,
                "bytes": ctypes.sizeof(self._c), "started": self._started,
                "last_status": int(self._status), "learn_error": self._learn_error, **vars(self.identity)}

    def save(self, path: str | Path) -> Path:
        """Write the learner's whole state (weights, stack, GP window, hyperparameters, queue).

        The file is a header (package version and hashes of the plant, of the generated law,
        of the settings and of the runtime) and the bytes of ``clgp_controller`` with its
        pointer fields cleared, written atomically (a crash leaves the old file).

        Parameters
        ----------
        path : str or Path
            The state file.

        Returns
        -------
        Path
            ``path``.
        """
        header = json.dumps(self._header(), sort_keys=True).encode()
        payload = state_bytes(self._c)
        digest = hashlib.sha256(payload).digest()

        def write(tmp: Path) -> None:
            tmp.write_bytes(_MAGIC + struct.pack("<Q", len(header)) + header + digest + payload)
        return atomic_write(path, write, field="path")

    @classmethod
    def load(cls, path: str | Path, plant: Plant, case: str | Case = "e", **options: Any) -> Controller:
        """A controller built from the same arguments as the saved one, continuing its state exactly.

        Parameters
        ----------
        path : str or Path
            A file of :meth:`save`.
        plant, case, **options
            As for :class:`Controller` (design, law, settings, reference, learn, w0).

        Returns
        -------
        Controller
            Its next :meth:`step` gives what the saved one's would have, bit for bit.

        Raises
        ------
        ClgpError
            ``path`` if the file is not a controller state (or damaged); ``plant``, ``law``,
            ``settings``, ``runtime`` or ``clgp_casadi`` if it was made for another plant,
            law (design, reference, law settings), settings, runtime or package version.
        """
        try:
            raw = Path(path).read_bytes()
        except OSError as exc:
            raise ClgpError("path", f"cannot read {path}: {exc.strerror or exc}") from None
        if not raw.startswith(_MAGIC) or len(raw) < len(_MAGIC) + 8:
            raise ClgpError("path", f"{path} is not a Controller state file (Controller.save)")
        at = len(_MAGIC)
        (size,) = struct.unpack("<Q", raw[at:at + 8])
        try:
            header = json.loads(raw[at + 8:at + 8 + size])
        except ValueError:
            raise ClgpError("path", f"{path}: the state header is damaged") from None
        digest, payload = raw[at + 8 + size:at + 40 + size], raw[at + 40 + size:]
        ctrl = cls(plant, case, **options)
        mine = ctrl._header()
        for key, what in (("clgp_casadi", "package version"), ("runtime", "runtime library"),
                          ("plant", "plant"), ("law", "law (design, reference, law settings)"),
                          ("settings", "settings (case, schedule, stack, GP, sensors, actuator)")):
            if header.get(key) != mine[key]:
                raise ClgpError(key, f"{path} was saved for another {what} ({header.get('plant_name')!r}, "
                                f"case {header.get('case')!r}); build the Controller as it was saved")
        if hashlib.sha256(payload).digest() != digest or len(payload) != ctypes.sizeof(ctrl._c):
            raise ClgpError("path", f"{path}: the saved state is damaged (its checksum or size differs)")
        restore_state(ctrl._c, payload)
        ctrl._started = bool(header["started"])
        ctrl._status = int(header["last_status"])
        ctrl._learn_error = int(header["learn_error"])
        return ctrl


def _fill(buf: np.ndarray, value: Any) -> bool:
    """Copy ``value`` into ``buf`` if it has exactly ``buf``'s length (no broadcasting of a
    shorter sequence); False if it does not, or is not numbers."""
    try:
        v = np.asarray(value, dtype=float)
    except (ValueError, TypeError):
        return False
    if v.shape != buf.shape:
        return False
    buf[:] = v
    return True
