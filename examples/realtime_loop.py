"""A fixed-rate Python loop with :meth:`clgp_casadi.Controller.step`: the step-time distribution.

The paper plant (``chowdhary2010``, case e, GP window N = 100) at 1 kHz: every period the loop
reads the state, calls ``ctrl.step`` (``clgp_step`` and ``clgp_learn`` through ctypes, the
learner's refits included), applies u and waits for the next deadline: it sleeps, and with
``spin`` it stops sleeping that long before the deadline and busy-waits the rest (a core that
idled through the period runs the next step 2-4 times slower: main() busy-waits it all). The "sensor" is the
generated RK4 plant step, evaluated outside the timed call. Prints the median, p99 and max of
the step time and the deadlines missed.

    python examples/realtime_loop.py [seconds]        # default 30 s, as the paper's run
"""
from __future__ import annotations

import sys
import time
from typing import Any

import casadi as ca
import numpy as np

from clgp_casadi import Controller, SimulationSettings, load_plant
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.runtime.functions import plant_functions

#: Busy-wait the whole 1 ms period (a core that idles, even for 0.7 ms of it, runs the next
#: step about twice as slow on this machine: its clock and caches drop).
SPIN = 1e-3


def _buffered(f: ca.Function) -> tuple[list[np.ndarray], list[np.ndarray], Any]:
    """``f``'s inputs and outputs as arrays bound to ``f.buffer()``: a call is ``trigger()`` (about 1 us)."""
    buf, trigger = f.buffer()
    args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
    outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    return args, outs, (buf, trigger)


def run(seconds: float = 30.0, *, realtime: bool = True, case: str = "e", learn: str = "step",
        spin: float = 0.0) -> dict[str, Any]:
    """Run the loop for ``seconds`` of plant time; return the step times (s) and the summary.

    With ``realtime=False`` the loop does not sleep (the same steps, back to back). With
    ``spin`` (s) it sleeps until that long before each deadline and busy-waits the rest. With
    ``learn="background"`` the loop calls ``ctrl.learn()`` after applying u, in its own
    thread (the ISR + main-loop split of ``clgp_learner.h``): the step no longer contains the
    stack and window updates, the loop's period still does (and a refit's whole time).
    """
    plant = load_plant("chowdhary2010")
    settings = SimulationSettings(T=max(seconds, 1e-3))
    ctrl = Controller(plant, case, settings=settings, learn=learn)  # type: ignore[arg-type]
    background = learn == "background"
    dt, n = settings.dt, plant.order
    cl = ControlLaw(plant, ctrl.design, ctrl.reference, ctrl.law_settings)
    # the plant the loop drives: one RK4 step over [t, t + dt) and the x_n' sensor at t
    fns = plant_functions(cl, dt)
    t_s, x_s, u_s, ds_s = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("u"), ca.SX.sym("ds")
    sensor = ca.Function("sensor", [t_s, x_s, u_s, ds_s], [plant.rhs(t_s, x_s, u_s, ds_s)[n - 1]])
    (s_t, s_x, s_u, s_ds), (s_a,), s_keep = _buffered(sensor)
    (p_x, p_u, p_t, p_ds), (p_next,), p_keep = _buffered(fns["plant_step"])
    read, advance = s_keep[1], p_keep[1]
    k_dist = int(round(settings.disturbance_start / dt))
    K = int(round(seconds / dt))
    x, u = np.zeros(n), 0.0
    times = np.zeros(K)
    missed = 0
    clock = time.perf_counter
    deadline = clock()
    for k in range(K):
        t = k * dt
        ds = 1.0 if k >= k_dist else 0.0
        s_t[0], s_x[:], s_u[0], s_ds[0] = t, x, u, ds
        read()  # the x_n' sensor at t (u of the last sample acting)
        t0 = clock()
        u = ctrl.step(t, x, s_a[0])
        times[k] = clock() - t0
        p_x[:], p_u[0], p_t[0], p_ds[0] = x, u, t, ds
        advance()  # the device acts over [t, t + dt)
        x = p_next.copy()
        if background:
            ctrl.learn()
        if realtime:
            deadline += dt
            slack = deadline - clock()
            if slack > 0:
                if slack > spin:
                    time.sleep(slack - spin)
                while clock() < deadline:  # the last `spin` seconds: busy (the core stays warm)
                    pass
            else:
                missed += 1
    us = times * 1e6
    return {"times_s": times, "median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max()), "missed": missed, "samples": K, "fits": ctrl.gp["fits"],
            "w": ctrl.w.tolist()}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    seconds = float(argv[0]) if argv else 30.0
    out = {}
    for learn in ("step", "background"):
        r = out[learn] = run(seconds, learn=learn, spin=SPIN)
        print(f"learn={learn}: {r['samples']} steps at 1 kHz (case e, N = 100, {r['fits']} refits): step median "
              f"{r['median_us']:.1f} us, p99 {r['p99_us']:.1f} us, max {r['max_us']:.0f} us; deadlines missed: "
              f"{r['missed']}")
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
