"""The C runtime with several channels (CLGP_NU = 2), against an independent numpy loop.

The plant, the law and every generated Function are built here by hand with CasADi from the
contract of the runtime's Functions (``{p}_step_record`` with u, a, u_GP, u_rob, s, V and the
robust gain per channel, Phi column-major), not by the toolkit's symbolic side: two coupled
double integrators ``y_i'' = Phi_i(x) w + d_i(x) + [G u]_i`` with a known constant 2 x 2 G and
three shared weights (docs/theory.md, "Multi-input plants"). The closed loop through
``runtime_library(...).run`` is compared with a straightforward numpy re-implementation of the
same sampled loop: the feedback-linearizing law, concurrent learning with the matrix-sample
stack of ``tests/oracles/stack.py``, one GP window per channel with numpy Cholesky solves and
RK4. The stack alone is checked against the oracle decision by decision; the windows of a
stepped controller against numpy factorizations; a float build of the same project runs.
"""
from __future__ import annotations

import ctypes
import json
import shutil
import subprocess
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from oracles.stack import HistoryStack

from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.concurrent_learning import StackSettings
from clgp_casadi.gp.kernel import gp_mean_function, se_kernel_function
from clgp_casadi.jit import generate_source
from clgp_casadi.result import LOG_FIELDS
from clgp_casadi.runtime import LIBRARY_SOURCES, RUNTIME_FILES, runtime_source
from clgp_casadi.runtime.binding import RuntimeLibrary, runtime_library, summary_of, summary_size
from clgp_casadi.runtime.config import CONFIG_FIELDS, SimValues, Structure, config_header
from clgp_casadi.runtime.functions import GP_MEAN_BLOCK, kernel_gradient_function
from clgp_casadi.runtime.routines import CStack
from clgp_casadi.runtime.stepper import stepper_library

pytestmark = pytest.mark.skipif(find_compiler("gcc") is None, reason="a C compiler (gcc) is needed")

NX, NU, NW, N, P = 4, 2, 3, 12, 6  # states, channels, weights, GP window, stack capacity (small: replacements)
DT, K = 0.01, 700
G = np.array([[2.0, 0.5], [0.3, 1.5]])
W_TRUE = np.array([1.0, -0.5, 0.8])
GAINS = (np.array([20.0, 9.0]), np.array([16.0, 8.0]))  # u_sfb_i = -k_i^T e_i
PS = (np.array([[1.5, 0.1], [0.1, 0.2]]), np.array([[1.2, 0.05], [0.05, 0.3]]))
GAMMA, ROB_GAIN, ROB_LEAK, ROB_EPS = 2.0, 5.0, 0.5, 0.05


def regressor(x):  # type: ignore[no-untyped-def]
    """Phi(x), NU x NW (numpy or CasADi)."""
    sin = np.sin if isinstance(x, np.ndarray) else ca.sin
    return [[sin(x[0]), x[1], 0.5 * x[2]], [x[0], sin(x[2]), x[3]]]


def disturbance(x):  # type: ignore[no-untyped-def]
    """d(x): the channels' scales differ by 10 (the per-channel GP's reason)."""
    if isinstance(x, np.ndarray):
        return np.array([0.1 * np.sin(3.0 * x[0]), 1.0 * np.tanh(2.0 * x[3])])
    return ca.vertcat(0.1 * ca.sin(3.0 * x[0]), 1.0 * ca.tanh(2.0 * x[3]))


def reference(t):  # type: ignore[no-untyped-def]
    """[r_1, r_1', r_1'', r_2, r_2', r_2''] (channel after channel)."""
    sin, cos = (np.sin, np.cos) if isinstance(t, float) else (ca.sin, ca.cos)
    return [0.5 * sin(t), 0.5 * cos(t), -0.5 * sin(t), 0.3 * sin(1.3 * t), 0.39 * cos(1.3 * t),
            -0.507 * sin(1.3 * t)]


def phi_sx(x: ca.SX) -> ca.SX:
    """Phi(x) as a CasADi NU x NW matrix."""
    return ca.vertcat(*[ca.horzcat(*row) for row in regressor(x)])


def rhs(x, u, ds):  # type: ignore[no-untyped-def]
    """x' of the true plant (numpy or CasADi): y_i'' = Phi_i(x) w* + ds d_i(x) + [G u]_i."""
    if isinstance(x, np.ndarray):
        acc = np.array(regressor(x)) @ W_TRUE + ds * disturbance(x) + G @ u
        return np.array([x[1], acc[0], x[3], acc[1]])
    acc = ca.mtimes(phi_sx(x), ca.DM(W_TRUE)) + ds * disturbance(x) + ca.mtimes(ca.DM(G), u)
    return ca.vertcat(x[1], acc[0], x[3], acc[1])


def rk4(x, u, ds):  # type: ignore[no-untyped-def]
    k1 = rhs(x, u, ds)
    k2 = rhs(x + 0.5 * DT * k1, u, ds)
    k3 = rhs(x + 0.5 * DT * k2, u, ds)
    k4 = rhs(x + DT * k3, u, ds)
    return x + DT / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def law_functions(prefix: str) -> tuple[dict[str, ca.Function], dict[str, ca.Function]]:
    """The runtime's Functions for the two-channel plant, written from the contract."""
    S = ca.SX.sym
    t, x, w, clM, Zty, learn = S("t"), S("x", NX), S("w", NW), S("cl_M", NW, NW), S("Zty", NW), S("learn")
    m_rob, u_gp, a = S("m_rob", NU), S("u_gp", NU), S("a", NU)
    r = reference(t)
    x_ref = ca.vertcat(r[0], r[1], r[3], r[4])
    Phi = phi_sx(x)
    e = x - x_ref
    s, V, u_sfb, u_rob, m_next = [], [], [], [], []
    for i in range(NU):
        ei = e[2 * i:2 * i + 2]
        Pi = ca.DM(PS[i])
        s.append(ca.mtimes(Pi[1, :], ei))
        V.append(ca.mtimes([ei.T, Pi, ei]))
        u_sfb.append(-ca.dot(ca.DM(GAINS[i]), ei))
        u_rob.append(m_rob[i] * ca.tanh(s[i] / ROB_EPS))
        m_next.append(m_rob[i] + DT * (ROB_GAIN * ca.fabs(s[i]) - ROB_LEAK * m_rob[i]))
    s_v, u_sfb_v, u_rob_v = ca.vertcat(*s), ca.vertcat(*u_sfb), ca.vertcat(*u_rob)
    w_phi = ca.mtimes(Phi, w)
    u_fbl, u_ref = -w_phi, ca.vertcat(r[2], r[5])
    u = ca.solve(ca.DM(G), u_fbl + u_sfb_v + u_ref - u_gp - u_rob_v)
    w_next = w + learn * (ca.mtimes(clM, w + DT * GAMMA * (ca.mtimes(Phi.T, s_v) + Zty)) - w)
    ZtZ = S("ZtZ", NW, NW)
    kern = se_kernel_function(NX)
    fns = {
        "step_record": ca.Function(f"{prefix}_step_record", [t, x, w, clM, Zty, learn, m_rob, u_gp, a],
                                   [u, w_next, u_gp, u_rob_v, s_v, ca.vertcat(*V), ca.vertcat(*m_next),
                                    ca.densify(Phi), w_phi, u_fbl, u_sfb_v, u_ref, x_ref]),
        "cl_matrix": ca.Function(f"{prefix}_cl_matrix", [ZtZ], [ca.inv(ca.DM.eye(NW) + DT * GAMMA * ZtZ)]),
        "gp_kernel": ca.Function(f"{prefix}_gp_kernel", kern.sx_in(), kern.call(kern.sx_in())),
        "gp_mean_block": gp_mean_function(NX, GP_MEAN_BLOCK, f"{prefix}_gp_mean_block", transposed=True),
        "gp_kernel_grad": kernel_gradient_function(NX, f"{prefix}_gp_kernel_grad"),
    }
    xm, up, ds = S("x_meas", NX), S("u_prev", NU), S("d_scale")
    acc = ca.mtimes(Phi, ca.DM(W_TRUE)) + ds * disturbance(x)
    sim = {
        "plant_step": ca.Function(f"{prefix}_plant_step", [x, u_gp, t, ds], [rk4(x, u_gp, ds)]),
        "measure": ca.Function(f"{prefix}_measure", [x, xm, up, t, ds], [acc]),  # y'' - G u_prev
        "reference": ca.Function(f"{prefix}_reference", [t], [ca.vertcat(*r)]),
    }
    return fns, sim


def structure(prefix: str = "mimo2", real: str = "double") -> Structure:
    fns, sim = law_functions(prefix)
    return Structure(prefix=prefix, n=NX, m=NW, gp_points=N, stack_capacity=P, dt=DT, accel_estimated=False,
                     icl_samples=0, actuated=False, delay=0, runtime_reference=False, functions=fns,
                     sim_functions=sim, real=real, nu=int(fns["step_record"].numel_out(0)), orders=(2, 2))


def config(fixed: bool) -> dict[str, float | int | list]:
    """CL until sample 450, GP data every 5 samples from 20, refits every 50 from 100."""
    c: dict[str, float | int | list] = {
        "k_learn_end": 450, "k_stack_from": 0, "k_gp_data": 20, "gp_every": 5, "k_gp_comp": 100,
        "gp_refit_every": 50, "refit_maxiter": 200, "robust_on": 1, "gp_on": 1, "fixed_hyper": int(fixed),
        "warm_start": 1, "safe_command": 0, "gp_sign": 1.0, "eps_rec": 0.05,
        "log_ell_lo": float(np.log(1e-2)), "log_ell_hi": float(np.log(1e2)), "log_sf2_lo": float(np.log(1e-6)),
        "log_sf2_hi": float(np.log(1e3)), "log_sn2_lo": float(np.log(1e-8)), "log_sn2_hi": float(np.log(1.0)),
        "gp_jitter": 1e-10, "refit_gtol": 1e-5, "refit_ftol": 2.220446049250313e-09,
        "fixed_ell": [0.5, 0.5, 0.5, 0.5], "fixed_sf2": 0.5, "fixed_sn2": 1e-2,
    }
    assert sorted(c) == sorted(name for name, _ in CONFIG_FIELDS)
    return c


X0, W0 = np.array([0.2, 0.0, -0.1, 0.0]), np.zeros(NW)


@pytest.fixture(scope="module")
def lib() -> RuntimeLibrary:
    return runtime_library(structure())


def se(A: np.ndarray, B: np.ndarray, ell: np.ndarray, sf2: float) -> np.ndarray:
    d = (A[:, None, :] - B[None, :, :]) / ell
    return sf2 * np.exp(-0.5 * np.sum(d * d, axis=2))


def numpy_loop(cfg: dict, k_dist: int) -> dict[str, np.ndarray]:
    """The sampled loop of clgp_sim.c in numpy (fixed GP hyperparameters)."""
    ell, sf2, noise = np.array(cfg["fixed_ell"]), float(cfg["fixed_sf2"]), float(cfg["fixed_sn2"]) + cfg["gp_jitter"]
    stack = HistoryStack(NW, StackSettings(capacity=P, eps_rec=float(cfg["eps_rec"])), nu=NU)
    x, w, m = X0.copy(), W0.copy(), np.zeros(NU)
    pub = {"cl_M": np.linalg.inv(np.eye(NW)), "Zty": np.zeros(NW), "phi_last": np.zeros((NU, NW)), "n": 0}
    win_X: list[np.ndarray] = []
    win_y: list[np.ndarray] = []
    fits = 0
    X, W, U, S, V, UGP, PHI = [x.copy()], [w.copy()], [], [], [], [], []
    for k in range(K):
        t, xk = k * DT, x.copy()
        ds = 1.0 if 0 <= k_dist <= k else 0.0
        a = np.array(regressor(x)) @ W_TRUE + ds * disturbance(x)
        learn = 1.0 if k < cfg["k_learn_end"] else 0.0
        u_gp = np.zeros(NU)
        if pub["n"]:
            u_gp = pub["alpha"] @ se(pub["X"], x[None, :], ell, sf2)[:, 0]
        r = reference(t)
        e = x - np.array([r[0], r[1], r[3], r[4]])
        Phi = np.array(regressor(x))
        s = np.array([PS[i][1] @ e[2 * i:2 * i + 2] for i in range(NU)])
        v = np.array([e[2 * i:2 * i + 2] @ PS[i] @ e[2 * i:2 * i + 2] for i in range(NU)])
        u_rob = m * np.tanh(s / ROB_EPS)
        m_next = m + DT * (ROB_GAIN * np.abs(s) - ROB_LEAK * m)
        u_sfb = np.array([-GAINS[i] @ e[2 * i:2 * i + 2] for i in range(NU)])
        u = np.linalg.solve(G, -Phi @ w + u_sfb + np.array([r[2], r[5]]) - u_gp - u_rob)
        w_next = w + learn * (pub["cl_M"] @ (w + DT * GAMMA * (Phi.T @ s + pub["Zty"])) - w)
        nrm = np.linalg.norm(Phi)
        novelty = float(np.sum((Phi - pub["phi_last"]) ** 2)) / nrm if nrm > 0 else 0.0
        to_stack = learn and novelty >= cfg["eps_rec"]
        gp_data = k >= cfg["k_gp_data"] and (k - cfg["k_gp_data"]) % cfg["gp_every"] == 0
        refit = k + 1 >= cfg["k_gp_comp"] and (k + 1 - cfg["k_gp_comp"]) % cfg["gp_refit_every"] == 0
        target = a - Phi @ w
        m, w = m_next, w_next
        x = rk4(x, u, ds)
        changed = bool(to_stack and stack.consider(Phi, a))
        if gp_data:
            win_X, win_y = (win_X + [xk])[-N:], (win_y + [target])[-N:]
            changed = changed or fits > 0
        if refit:
            fits += 1
            changed = True
        if changed:
            pub["cl_M"] = np.linalg.inv(np.eye(NW) + DT * GAMMA * stack.ZtZ)
            pub["Zty"] = stack.Zty.copy()
            pub["phi_last"] = stack.phi_last.reshape(NU, NW) if stack.phi_last is not None else np.zeros((NU, NW))
            if fits:
                Xw = np.array(win_X)
                L = np.linalg.cholesky(se(Xw, Xw, ell, sf2) + noise * np.eye(len(Xw)))
                alpha = np.linalg.solve(L.T, np.linalg.solve(L, np.array(win_y)))  # one column per channel
                pub.update(X=Xw, alpha=alpha.T, n=len(Xw))
        X.append(x.copy())
        W.append(w.copy())
        U.append(u)
        S.append(s)
        V.append(v)
        UGP.append(u_gp)
        PHI.append(Phi.T.ravel())  # column-major: entry (i, j) at j NU + i
    return {"X": np.array(X), "W": np.array(W), "u": np.array(U), "s": np.array(S), "V": np.array(V),
            "u_gp": np.array(UGP), "PHI": np.array(PHI), "Z": stack.Z[:stack.size * NU], "size": stack.size,
            "replaced": stack.replaced}


def log_term(run_log: np.ndarray, name: str) -> np.ndarray:
    """Term ``name`` of every channel: K x NU (column j NU + i of the run's LOG)."""
    j = LOG_FIELDS.index(name)
    return run_log[:, j * NU:(j + 1) * NU]


def test_closed_loop_matches_numpy(lib: RuntimeLibrary) -> None:
    cfg = config(fixed=True)
    run = lib.run(cfg, K=K, x0=X0, w0=W0, d_scale=1.0, k_dist=200, bound=50.0)
    ref = numpy_loop(cfg, k_dist=200)
    assert run.status == 0 and run.k_stop == K and run.nu == NU
    assert run.LOG.shape == (K, len(LOG_FIELDS) * NU) and run.PHI.shape == (K, NU * NW)
    assert run.Z_end.shape == (P * NU, NW) and run.y_end.shape == (P * NU,)
    # every part acted: the stack filled and replaced samples, the GP compensated on both channels
    # (refits at k + 1 = 100, 150, ...)
    assert ref["size"] == P and ref["replaced"] > 0 and run.summary["fits"] == 1 + (K - 100) // 50
    assert np.all(np.abs(ref["u_gp"][-1]) > 0)
    # 1e-10: the two loops differ in round-off only (numpy's LAPACK solves and Cholesky vs the
    # generated C and the window's rank-one updates), ~1e-14 per sample over 700 stable samples
    for got, want in ((run.X, ref["X"]), (run.W, ref["W"]), (run.PHI, ref["PHI"]),
                      (log_term(run.LOG, "u"), ref["u"]), (log_term(run.LOG, "s"), ref["s"]),
                      (log_term(run.LOG, "V"), ref["V"]), (log_term(run.LOG, "u_gp"), ref["u_gp"])):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
    # the stack at the end of learning (sample-major rows) is the oracle's, decision for decision
    np.testing.assert_allclose(run.Z_end[:run.stack_end[0] * NU], ref["Z"], rtol=0, atol=1e-10)
    # novelty is one number, written into both channels' slots
    nov = log_term(run.LOG, "novelty")
    assert np.array_equal(nov[:, 0], nov[:, 1])


def test_stack_matrix_samples_match_oracle() -> None:
    """clgp_stack with 2-row samples == the oracle (exact lambda_max Schur test) at every decision."""
    rng = np.random.default_rng(7)
    c = CStack(NW, P, nu=NU)
    o = HistoryStack(NW, StackSettings(capacity=P, eps_rec=1e-3), nu=NU)
    changes = replaced = 0
    for _ in range(300):
        phi = rng.normal(size=(NU, NW)) * rng.uniform(0.2, 2.0)
        y = rng.normal(size=NU)
        got, want = c.consider(phi, y, 1e-3), o.consider(phi, y)
        assert got == want
        changes += got
        np.testing.assert_array_equal(c.Z, o.Z[:o.size * NU])  # copies of the same numbers
        np.testing.assert_array_equal(c.y, o.y[:o.size * NU])
        # Jacobi vs LAPACK eigenvalues of the same Z^T Z: 1e-12 relative to its largest
        assert abs(c.lambda_min() - o.lambda_min()) <= 1e-12 * max(1.0, o.eigen_extremes()[1])
    replaced = o.replaced
    assert changes > P and 0 < replaced < 300  # the rule chose: some replacements, not all


def test_windows_per_channel_match_numpy() -> None:
    """A stepped controller: each channel's window is the last N points with that channel's
    target; its factor is the Cholesky factor of its own K + (sn2 + jitter) I, and its fitted
    hyperparameters are its own (the channels' disturbances differ by 10 in scale)."""
    st = structure()
    sl = stepper_library(st)
    c = sl.Controller()
    cfg = sl.Config()
    for name, v in config(fixed=False).items():
        if isinstance(v, list):
            getattr(cfg, name)[:] = v
        else:
            setattr(cfg, name, v)
    D = ctypes.c_double
    w0, x0 = (D * NW)(), (D * NX)(*X0)
    sl.lib.clgp_init_config(ctypes.addressof(c), ctypes.addressof(cfg), w0, x0)
    fns, sim = law_functions("mimo2")
    x, u = X0.copy(), (D * NU)()
    K_STEP = 400
    for k in range(K_STEP):
        a = np.array(sim["measure"](x, x, np.zeros(NU), k * DT, 1.0)).ravel()
        assert sl.lib.clgp_step(ctypes.addressof(c), k * DT, (D * NX)(*x), (D * NU)(*a), u) == 0
        assert sl.lib.clgp_learn(ctypes.addressof(c)) == 0
        x = rk4(x, np.array(u[:]), 1.0)
    # refitted at k + 1 = 100, 150, ..., and the windows have dropped old points
    assert c.fits == 1 + (K_STEP - 100) // 50 and c.updates > N
    hyper = []
    for i in range(NU):
        g = c.win[i]
        size = int(g.size)
        Xw = np.array(g.X).reshape(N, NX)[:size]
        ell, sf2, sn2, jit = np.array(g.ell), float(g.sf2), float(g.sn2), float(g.jitter)
        Lc = np.array(g.L).reshape(N, N)[:size, :size]
        Kn = se(Xw, Xw, ell, sf2) + (sn2 + jit) * np.eye(size)
        # the window's rank-one appends and downdates vs numpy's factor of the same matrix: 1e-9
        # relative to its diagonal (round-off of ~60 updates on a matrix of condition <= 1e6)
        np.testing.assert_allclose(Lc, np.linalg.cholesky(Kn), rtol=0, atol=1e-9 * np.sqrt(Kn.diagonal().max()))
        hyper.append((ell, sf2, sn2, np.array(g.y)[:size]))
        if i:
            np.testing.assert_array_equal(Xw, np.array(c.win[0].X).reshape(N, NX)[:size])  # shared inputs
    # per-channel hyperparameters: each channel's refit maximized its own marginal likelihood
    # (numpy's, on the window it was fitted to: the last refit came after the last data point),
    # so its own fit beats the other channel's on its data; the two fits differ
    Xw = np.array(c.win[0].X).reshape(N, NX)[:int(c.win[0].size)]

    def lml(y: np.ndarray, ell: np.ndarray, sf2: float, sn2: float) -> float:
        L = np.linalg.cholesky(se(Xw, Xw, ell, sf2) + (sn2 + 1e-10) * np.eye(len(y)))
        v = np.linalg.solve(L, y)
        return float(-0.5 * v @ v - np.sum(np.log(np.diag(L))) - 0.5 * len(y) * np.log(2 * np.pi))

    for i, j in ((0, 1), (1, 0)):
        y = hyper[i][3]
        assert lml(y, *hyper[i][:3]) > lml(y, *hyper[j][:3])
    assert abs(np.log(hyper[1][1] / hyper[0][1])) > 0.1  # sf2 differs by more than 10 %
    out = (D * summary_size(NX, NU))()
    sl.lib.clgp_summary(ctypes.addressof(c), out)
    s = summary_of(list(out), NX, NU)
    assert [ch["sf2"] for ch in s["channels"]] == [h[1] for h in hyper]
    assert s["channels"][1]["ell"] == list(hyper[1][0])


def _npy(path: Path) -> np.ndarray:
    return np.load(path).astype(float)


@pytest.mark.skipif(shutil.which("make") is None, reason="make needed (the float build's flags)")
def test_float_build_runs(tmp_path: Path, lib: RuntimeLibrary) -> None:
    """clgp_sim_main.c with CLGP_NU = 2 in float: compiles, runs and tracks like the double run."""
    cfg = config(fixed=True)
    double = lib.run(cfg, K=K, x0=X0, w0=W0, d_scale=1.0, k_dist=200, bound=50.0)
    st = structure(real="float")
    fns = [*st.functions.values(), *st.sim_functions.values()]
    generate_source(fns, "clgp_functions", tmp_path, real="float")
    sim = SimValues(K=K, x0=tuple(X0), w0=tuple(W0), d_scale=1.0, k_dist=200, bound=50.0,
                    phases=((0.0, 2.0), (2.0, 4.5), (4.5, 7.0)), plant="mimo2", case="e")
    (tmp_path / "clgp_learner_config.h").write_text(config_header(st, cfg, ["clgp_functions.h"], sim))
    for name in RUNTIME_FILES:
        (tmp_path / name).write_text(runtime_source(name))
    # the math header of --real float: CasADi's sin(x) of a float is sinf (package data beside the runtime)
    math_h = resources.files("clgp_casadi.runtime").joinpath("clgp_float_math.h").read_text(encoding="utf-8")
    (tmp_path / "clgp_float_math.h").write_text(math_h)
    sources = ["clgp_functions.c", *LIBRARY_SOURCES, "clgp_sim_main.c"]
    exe = tmp_path / "sim"
    subprocess.run(["gcc", "-O2", "-std=c99", "-include", "clgp_float_math.h", "-o", str(exe), *sources, "-lm"],
                   cwd=tmp_path, check=True, capture_output=True, timeout=600)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    proc = subprocess.run([str(exe), "--run", str(run_dir)], capture_output=True, text=True, timeout=600, check=True)
    out = json.loads(proc.stdout)
    assert np.load(run_dir / "X.npy").dtype == np.float32
    LOG, Z = _npy(run_dir / "LOG.npy"), _npy(run_dir / "Z.npy")
    assert LOG.shape == (K, len(LOG_FIELDS) * NU) and Z.shape == (P * NU, NW)
    assert _npy(run_dir / "PHI.npy").shape == (K, NU * NW) and _npy(run_dir / "Y.npy").shape == (P * NU, 1)
    # float vs double: the loop is stable and its terms are O(1), so single precision (eps
    # 1.2e-7) stays within 1e-3 of the double run's states over these 700 samples
    np.testing.assert_allclose(_npy(run_dir / "X.npy"), double.X, rtol=0, atol=1e-3)
    # the tracking error is the mean over the two channels of each one's 100 |r_i - y_i| / max |r_i|
    X, R = double.X, double.XREF
    pct = [100 * np.mean(np.abs(R[:, j] - X[:, j])) / np.max(np.abs(R[:, j])) for j in (0, 2)]
    assert out["avg_tracking_error_pct"] == pytest.approx(np.mean(pct), rel=1e-2)  # float: 1 %
    assert json.loads((run_dir / "run.json").read_text())["summary"].__len__() == summary_size(NX, NU)


def test_compensator_writes_every_channel(lib: RuntimeLibrary) -> None:
    """A Python compensator in the u_GP slot gives NU values: each channel's u_GP from k_gp_comp on."""
    cfg = config(fixed=True)
    seen: list[np.ndarray] = []

    def comp(x: np.ndarray) -> np.ndarray:
        seen.append(x)
        return np.array([0.01 * x[0], -0.02 * x[2]])

    run = lib.run(cfg, K=300, x0=X0, w0=W0, d_scale=1.0, k_dist=-1, bound=50.0, compensator=comp)
    u_gp = log_term(run.LOG, "u_gp")
    k0 = int(cfg["k_gp_comp"])
    assert np.all(u_gp[:k0] == 0.0)
    # the C loop feeds x_meas = x_k (exact sensors): the values written are comp(x_k), per channel
    np.testing.assert_array_equal(u_gp[k0:, 0], 0.01 * run.X[k0:300, 0])
    np.testing.assert_array_equal(u_gp[k0:, 1], -0.02 * run.X[k0:300, 2])
    assert len(seen) == 300 - k0 and run.summary["fits"] == 0  # the windows are replaced

