"""The C runtime routine by routine, through the binding, against independent references.

History stack vs the numpy oracle (tests/oracles) and brute-force lambda_min; the GP window's
append/downdate vs numpy's Cholesky of the window's kernel matrix; the LML and its gradient
vs scikit-learn and central finite differences; the refit's LML vs scikit-learn's with
restarts; the fault path of ``clgp_step`` (a NaN never reaches u).
"""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from oracles.stack import HistoryStack

from clgp_casadi import ClgpError, StackSettings, load_plant, simulate
from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.cases import get_case
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.design import Design
from clgp_casadi.errors import SimulationDiverged
from clgp_casadi.gp.kernel_matrix import se_kernel_matrix
from clgp_casadi.reference import as_reference
from clgp_casadi.runtime.binding import runtime_library
from clgp_casadi.runtime.config import Schedule, config_values
from clgp_casadi.runtime.library import structure_of
from clgp_casadi.runtime.routines import CStack, CWindow
from clgp_casadi.simulation import SimulationSettings

pytestmark = pytest.mark.skipif(find_compiler("gcc") is None, reason="gcc not available")


@pytest.fixture(scope="module")
def paper_runtime():  # type: ignore[no-untyped-def]
    plant = load_plant("chowdhary2010")
    cl = ControlLaw(plant, Design.for_plant(plant), as_reference(None), LawSettings())
    return plant, runtime_library(structure_of(cl, SimulationSettings()))


def test_stack_matches_the_numpy_oracle_decision_by_decision() -> None:
    rng = np.random.default_rng(3)
    m, p = 4, 12
    c, o = CStack(m, p), HistoryStack(m, StackSettings(capacity=p, eps_rec=1e-3))
    for _ in range(400):
        phi = rng.standard_normal(m) * rng.uniform(0.1, 3.0)
        y = float(rng.standard_normal())
        assert c.consider(phi, y, 1e-3) == o.consider(phi, y)
    # the same points in the same slots: every decision agreed, so Z and y are bit-copies
    np.testing.assert_array_equal(c.Z, o.Z[: o.size])
    np.testing.assert_array_equal(c.y, o.y[: o.size])
    # Jacobi vs LAPACK's eigvalsh on a 4 x 4 Gram matrix: a few ulp of lambda_max
    lam = np.linalg.eigvalsh(c.Z.T @ c.Z)
    assert abs(c.lambda_min() - lam[0]) < 1e-12 * lam[-1]
    assert abs(c.lambda_max() - lam[-1]) < 1e-12 * lam[-1]


def test_stack_matches_the_oracle_through_rank_deficiency() -> None:
    """A stream confined to a plane of R^4 first (rank 2: every eigenvalue but two is
    round-off), then to a 3-space, then full: the rank-first rule decides every point as
    the oracle does."""
    rng = np.random.default_rng(5)
    m, p = 4, 10
    c, o = CStack(m, p), HistoryStack(m, StackSettings(capacity=p, eps_rec=1e-3))
    basis = np.linalg.qr(rng.standard_normal((m, m)))[0]
    decisions = []
    for dim in (2, 3, 4):
        for _ in range(150):
            phi = basis[:, :dim] @ rng.standard_normal(dim) * rng.uniform(0.1, 3.0)
            y = float(rng.standard_normal())
            got = c.consider(phi, y, 1e-3)
            assert got == o.consider(phi, y)
            decisions.append(got)
    np.testing.assert_array_equal(c.Z, o.Z[: o.size])
    assert np.linalg.matrix_rank(c.Z) == m and sum(decisions) > p  # it filled, then replaced


def test_stack_replacement_is_the_brute_force_best() -> None:
    rng = np.random.default_rng(4)
    m, p = 3, 8
    c = CStack(m, p)
    for _ in range(p):
        c.consider(rng.standard_normal(m), 0.0, 0.0)
    for _ in range(60):
        Z = c.Z.copy()
        phi = rng.standard_normal(m) * 2.0
        tau = np.linalg.eigvalsh(Z.T @ Z)[0]
        gains = [np.linalg.eigvalsh(np.delete(Z, j, 0).T @ np.delete(Z, j, 0) + np.outer(phi, phi))[0]
                 for j in range(p)]
        changed = c.consider(phi, 0.0, 0.0)
        best = int(np.argmax(gains))
        # a replacement happens exactly when one beats tau by more than round-off, and it is
        # the brute-force argmax (margins below 1e-9 relative are ties decided by round-off)
        if max(gains) > tau * (1 + 1e-9) + 1e-12:
            assert changed
            np.testing.assert_array_equal(c.Z[best], phi)
        elif max(gains) < tau * (1 - 1e-9):
            assert not changed
            np.testing.assert_array_equal(c.Z, Z)


def _fixed_hyperparameters(ell: list[float], sf2: float, sn2: float) -> dict:
    """The case-e learner settings with the hyperparameters fixed: a refit is one factorization."""
    cfg = config_values(get_case("e"), SimulationSettings(), 2)
    cfg.update(fixed_hyper=1, fixed_ell=ell, fixed_sf2=sf2, fixed_sn2=sn2)
    return cfg


def test_window_append_and_downdate_match_numpy_cholesky(paper_runtime) -> None:  # type: ignore[no-untyped-def]
    _, lib = paper_runtime
    w = CWindow(lib)
    rng = np.random.default_rng(5)
    cfg = _fixed_hyperparameters([0.9, 1.3], 1.5, 1e-3)
    for _ in range(10):
        x = rng.uniform(-1, 1, 2)
        w.add(x, float(np.sin(x[0]) + x[1]))
    w.refit(cfg)  # factor with fixed hyperparameters, then O(N^2) updates
    worst = 0.0
    for step in range(250):  # fills N = 100, then 150 drop-oldest + append steps
        x = rng.uniform(-1, 1, 2)
        w.add(x, float(np.sin(x[0]) + x[1]))
        if step % 25 == 24:
            ell, sf2, sn2, jitter = w.hyperparameters
            Ky = se_kernel_matrix(w.X, w.X, ell, sf2) + (sn2 + jitter) * np.eye(w.size)
            worst = max(worst, float(np.max(np.abs(w.L - np.linalg.cholesky(Ky)))))
    assert w.size == 100
    # cond(Ky) <= 1 + N sf2 / sn2 = 1.5e5: eps * cond ~ 3e-11 per factor entry (|L| <= 1.3);
    # 1e-9 bounds what 150 stable updates accumulate, an unstable downdate drifts far past it
    assert worst < 1e-9


def test_the_blocked_gp_mean_is_the_posterior_mean_at_every_window_size(paper_runtime) -> None:  # type: ignore[no-untyped-def]
    # clgp_window_mean sums blocks of 8 points (the last one padded with alpha = 0): every size
    # from 2 (a refit needs two) to 20 (no full block, one, one and a part, ...) against numpy's
    # k(x, X) alpha
    _, lib = paper_runtime
    w = CWindow(lib)
    rng = np.random.default_rng(8)
    cfg = _fixed_hyperparameters([0.7, 1.1], 1.4, 1e-2)
    w.add(rng.uniform(-1, 1, 2), 0.3)
    for size in range(2, 21):
        x = rng.uniform(-1, 1, 2)
        w.add(x, float(np.sin(2 * x[0]) + x[1] ** 2 + 0.5))
        w.refit(cfg)
        assert w.size == size
        ell, sf2, _, _ = w.hyperparameters
        for xq in rng.uniform(-1.5, 1.5, (5, 2)):
            k = se_kernel_matrix(xq[None, :], w.X, ell, sf2)[0]
            ref = float(k @ w.alpha)
            assert abs(w.mean(xq) - ref) <= 1e-13 * float(np.abs(k) @ np.abs(w.alpha))


def test_lml_and_gradient_match_sklearn_and_finite_differences(paper_runtime) -> None:  # type: ignore[no-untyped-def]
    sk_k = pytest.importorskip("sklearn.gaussian_process.kernels")
    sk_gp = pytest.importorskip("sklearn.gaussian_process")
    _, lib = paper_runtime
    w = CWindow(lib)
    rng = np.random.default_rng(6)
    X = rng.uniform(-1, 1, (40, 2))
    y = np.sin(2 * X[:, 0]) * X[:, 1] + 0.05 * rng.standard_normal(40)
    for xi, yi in zip(X, y):
        w.add(xi, float(yi))
    theta = np.log([0.7, 1.4, 0.8, 2e-3])  # log ell_1, log ell_2, log sf2, log sn2
    lml, grad = w.lml(theta, jitter=0.0)
    kern = sk_k.ConstantKernel(0.8) * sk_k.RBF([0.7, 1.4]) + sk_k.WhiteKernel(2e-3)
    ref = sk_gp.GaussianProcessRegressor(kern, alpha=0.0, optimizer=None).fit(X, y)
    sk_lml = ref.log_marginal_likelihood(ref.kernel_.theta)
    # cond(Ky) ~ 1e4: both LMLs agree to ~1e-12 relative of their ~40-term sums
    assert abs(lml - sk_lml) < 1e-9 * max(1.0, abs(sk_lml))
    fd = np.array([(w.lml(theta + h, 0.0)[0] - w.lml(theta - h, 0.0)[0]) / 2e-6 for h in np.eye(4) * 1e-6])
    # central differences with step 1e-6: truncation ~1e-12 |f'''|, round-off ~1e-16 |f| / 1e-6 ~ 1e-9
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6)


def test_refit_reaches_sklearn_likelihood_with_restarts(paper_runtime) -> None:  # type: ignore[no-untyped-def]
    sk_k = pytest.importorskip("sklearn.gaussian_process.kernels")
    sk_gp = pytest.importorskip("sklearn.gaussian_process")
    plant, lib = paper_runtime
    res = simulate(plant, "e", settings=SimulationSettings(T=20.0))
    sched = Schedule.of(get_case("e"), SimulationSettings(T=20.0))
    ks = [k for k in range(sched.K) if k >= sched.k_gp_data and (k - sched.k_gp_data) % sched.gp_every == 0]
    X, y = res.x[ks], res.terms["gp_target"][ks]  # the first in-loop refit's window (t = 20 s)
    w = CWindow(lib)
    for xi, yi in zip(X, y):
        w.add(xi, float(yi))
    w.refit(config_values(get_case("e"), SimulationSettings(), 2, warm_start=False))
    ell, sf2, sn2, _ = w.hyperparameters
    kern = (sk_k.ConstantKernel(1.0, (1e-5, 1e5)) * sk_k.RBF([1.0, 1.0], (1e-5, 1e5))
            + sk_k.WhiteKernel(1e-5, (1e-14, 1e5)))
    ref = sk_gp.GaussianProcessRegressor(kern, alpha=1e-10, n_restarts_optimizer=5, random_state=0).fit(X, y)
    # The noise-free window has cond(Ky) ~ 1e12: two implementations' LML at one theta differ
    # by ~1e-2 of round-off, more than the optima differ, so each is judged by the objective
    # the optimizer climbs. Ours (clgp_gp_lml, checked against scikit-learn and finite
    # differences on a well-conditioned window above) at our optimum is at least ours at
    # scikit-learn's 5-restart optimum, less 1e-6 relative ...
    th_ours, th_sk = np.log(np.r_[sf2, ell, sn2]), ref.kernel_.theta  # (log sf2, log ell, log sn2)

    def c_lml(th: np.ndarray) -> float:
        return w.lml(np.r_[th[1:3], th[0], th[3]])[0]

    assert c_lml(th_ours) >= c_lml(th_sk) - 1e-6 * abs(c_lml(th_sk))
    # ... and the two LMLs agree within that round-off at both points (1e-4 relative: ~0.1
    # here, where cond(Ky) eps N is ~2e-2), so by scikit-learn's LML too we are within it
    for th in (th_ours, th_sk):
        assert abs(c_lml(th) - ref.log_marginal_likelihood(th)) < 1e-4 * abs(c_lml(th))
    assert ref.log_marginal_likelihood(th_ours) >= ref.log_marginal_likelihood_value_ - 2e-4 * abs(c_lml(th_sk))


def test_a_nan_never_drives_the_actuator() -> None:
    from clgp_casadi.sensing import SensorSettings

    plant = load_plant("chowdhary2010")
    s = replace(SimulationSettings(T=2.0), actuator=replace(SimulationSettings().actuator, u_max=1.0))
    # sqrt(1 - t) is NaN from t = 1 s: refused before the run, naming the first bad time
    with pytest.raises(ClgpError, match="reference"):
        simulate(plant, "b", settings=s, reference="0.5*sin(t) + sqrt(1 - t)")
    # noise of 1e200 makes |x2| x1 overflow in the law: the step faults (never -u_max, as the
    # actuator's fmin/fmax did with a NaN command) and the run stops naming the quantity
    noisy = replace(s, sensors=SensorSettings(meas_noise=(1e200,)))
    with pytest.raises(SimulationDiverged, match="non-finite.*measurement noise"):
        simulate(plant, "b", settings=noisy)


def test_the_casadi_backend_is_refused() -> None:
    with pytest.raises(ClgpError, match="backend"):
        simulate(load_plant("speed_drag"), "a", backend="casadi")  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["cart_pole", "chowdhary2010", "dc_motor_pendulum", "flexible_joint",
                                  "speed_drag", "wing_rock"])
def test_the_stack_rule_is_deterministic_under_round_off(name: str) -> None:
    # w(0) moved by 1e-13 perturbs the trajectory at round-off level; with the stack's floor
    # delta = 64 m eps lambda_max on its eigenvalue comparisons no replacement decision may
    # flip (before the rule, rank-deficient stacks were decided by round-off: dc_motor_pendulum
    # and flexible_joint moved w_final by 1e-3 relative). 1e-9 is the bound; the runs
    # agree to ~1e-13, the amplification of 1e-13 through 10 s of learning.
    plant = load_plant(name)
    s = SimulationSettings(T=10.0)
    a = simulate(plant, "b", settings=s)
    b = simulate(plant, "b", settings=s, w0=np.full(plant.m, 1e-13))
    wa, wb = np.asarray(a.metrics["w_final"]), np.asarray(b.metrics["w_final"])
    assert np.max(np.abs(wa - wb)) <= 1e-9 * np.max(np.abs(wa))


def test_reserved_plant_names_are_refused() -> None:
    import casadi as ca

    from clgp_casadi import Plant

    # {name}_step of a plant named clgp would be the runtime's clgp_step
    for name in ("clgp", "clgp_x", "casadi", "jac"):
        with pytest.raises(ClgpError, match="collides"):
            Plant(name=name, order=1, regressor=lambda x: [ca.sin(x[0])], w_true=[1.0])


@pytest.mark.parametrize("gp_points", [2, 3])
def test_generated_project_is_sanitizer_clean_at_small_windows(tmp_path, gp_points: int) -> None:
    import shutil
    import subprocess

    from clgp_casadi.codegen.controller import generate_controller

    if shutil.which("make") is None:
        pytest.skip("make not available")
    s = SimulationSettings(T=8.0, learning_end=4.0, disturbance_start=4.0)
    s = replace(s, gp=replace(s.gp, data_start=4.0, sample_period=0.05, compensate_start=5.0, window=gp_points,
                              refit_period=0.4))
    res = generate_controller("speed_drag", tmp_path, gp_points=gp_points, settings=s)
    flags = "-O1 -g -fsanitize=undefined,address -fno-sanitize-recover=all"
    subprocess.run(["make", "-s", "-C", str(tmp_path), "all", "sim", f"CFLAGS={flags}",
                    "LDLIBS=-lm -fsanitize=undefined,address"], check=True, capture_output=True)
    proc = subprocess.run([str(res.sim)], capture_output=True, text=True)
    # -Werror build at the smallest windows, then no undefined behaviour or memory error in a
    # run with refits (a sanitizer report aborts with a non-zero status)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout)["gp"]["fits"] > 0


def test_gp_points_1_is_refused_for_a_gp_case(tmp_path) -> None:
    from clgp_casadi.codegen.controller import generate_controller

    with pytest.raises(ClgpError, match="gp_points"):
        generate_controller("speed_drag", tmp_path, gp_points=1, case="e")
    generate_controller("speed_drag", tmp_path / "b", gp_points=1, case="b")  # no GP: 1 is fine


@pytest.mark.parametrize("safe", [0, 1])
def test_clgp_step_fault_path(paper_runtime, safe: int) -> None:  # type: ignore[no-untyped-def]
    import ctypes

    plant, rt = paper_runtime
    lib = rt.lib
    D = ctypes.c_double
    lib.clgp_step.argtypes = [ctypes.c_void_p, D, ctypes.POINTER(D), ctypes.POINTER(D), ctypes.POINTER(D)]
    cfg = rt.Config()
    for name, v in config_values(get_case("e"), SimulationSettings(), 2, safe_command=safe).items():
        if isinstance(v, list):
            getattr(cfg, name)[:] = v
        else:
            setattr(cfg, name, v)
    ctrl = (D * rt._controller_doubles)()
    zeros = (D * 3)()
    lib.clgp_init_config(ctrl, ctypes.byref(cfg), zeros, zeros)
    u = D()

    def step(t: float, x: tuple[float, float], a: float) -> int:
        return int(lib.clgp_step(ctrl, t, (D * 2)(*x), ctypes.byref(D(a)), ctypes.byref(u)))  # a: one channel

    assert step(0.0, (0.01, 0.02), 0.1) == 0
    good = u.value
    assert np.isfinite(good)
    summary = (D * 13)()
    # a NaN state, an infinite acceleration (inputs), and finite inputs whose command overflows
    # (1e308: the law's terms are inf; an output fault): each is a fault with the safe command
    for t, x, a, status in ((0.001, (np.nan, 0.0), 0.0, 1), (0.002, (0.0, 0.0), np.inf, 1),
                            (0.003, (1e308, 1e308), 0.0, 2)):
        assert step(t, x, a) == status
        assert u.value == (good if safe == 0 else 0.0)  # held or zero: never NaN/inf
    lib.clgp_summary(ctrl, summary)
    assert summary[9] == 3  # faults counted
    assert step(0.004, (0.01, 0.02), 0.1) == 0  # the loop goes on ...
    assert np.isfinite(u.value)
    lib.clgp_summary(ctrl, summary)
    assert summary[1] == 0 and summary[0] == 0  # ... with learning frozen (nothing queued)


def test_make_refuses_hand_edited_generated_files(tmp_path) -> None:
    import shutil
    import subprocess

    from clgp_casadi.codegen.controller import generate_controller

    if shutil.which("make") is None or shutil.which("sha256sum") is None:
        pytest.skip("make and sha256sum needed")
    generate_controller("speed_drag", tmp_path, settings=replace(SimulationSettings(), gp=replace(
        SimulationSettings().gp, window=5)))
    with (tmp_path / "clgp_learner.c").open("a") as f:
        f.write("/* an edit */\n")
    proc = subprocess.run(["make", "-s", "-C", str(tmp_path), "sim"], capture_output=True, text=True)
    assert proc.returncode != 0 and "edited since clgp codegen" in proc.stdout + proc.stderr
    # an explicit override builds anyway
    subprocess.run(["make", "-s", "-C", str(tmp_path), "sim", "CHECK="], check=True, capture_output=True)


def test_no_c_compiler_is_one_line(tmp_path, monkeypatch) -> None:
    import subprocess
    import sys

    # an empty cache and a compiler that does not exist: simulate cannot build its runtime
    env = {"PATH": "/usr/bin:/bin", "CC": "no-such-cc", "CLGP_CACHE_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-m", "clgp_casadi.cli", "simulate", "speed_drag", "--case", "a",
                           "--T", "0.5"], capture_output=True, text=True, env=env)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()]  # one line, no traceback
    assert "C compiler 'no-such-cc' not found" in proc.stderr


def test_an_unwritable_cache_is_one_line(tmp_path) -> None:
    import subprocess
    import sys

    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    env = {"PATH": "/usr/bin:/bin", "CLGP_CACHE_DIR": str(blocker / "cache")}
    proc = subprocess.run([sys.executable, "-m", "clgp_casadi.cli", "simulate", "speed_drag", "--case", "a",
                           "--T", "0.5"], capture_output=True, text=True, env=env)
    assert proc.returncode == 1 and "CLGP_CACHE_DIR" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1  # no traceback


def test_an_interrupt_stops_the_compiled_loop(paper_runtime) -> None:  # type: ignore[no-untyped-def]
    import signal
    import threading
    import time

    # the loop runs in a worker thread: a SIGINT here sets its stop flag, the C loop ends
    # within 1024 samples and the KeyboardInterrupt is raised in the caller (before, the
    # signal waited until the whole run was done)
    plant, rt = paper_runtime
    sched = Schedule.of(get_case("a"), SimulationSettings(T=2000.0))  # ~1-3 s of compiled loop
    timer = threading.Timer(0.3, signal.raise_signal, (signal.SIGINT,))
    timer.start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        rt.run(config_values(get_case("a"), SimulationSettings(), 2), K=sched.K, x0=np.zeros(2),
               w0=np.zeros(3), d_scale=0.0, k_dist=-1, bound=1e6)
    timer.join()
    assert time.monotonic() - t0 >= 0.3  # it was running when the signal came


def test_ctrl_c_during_a_long_simulate_is_exit_130() -> None:
    import signal
    import subprocess
    import sys
    import time

    # wherever the signal lands (the compiled loop, or CasADi building the result, whose
    # bindings turn it into a RuntimeError), the CLI ends with "interrupted" and 130
    simulate(load_plant("speed_drag"), "a", settings=SimulationSettings(T=0.1))  # the library, cached
    proc = subprocess.Popen([sys.executable, "-m", "clgp_casadi.cli", "simulate", "speed_drag", "--case", "a",
                             "--T", "3000"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal (a fast machine): nothing to interrupt")
    assert proc.returncode == 130 and err.strip() == "clgp: interrupted", err[-2000:]


@pytest.mark.parametrize("spec", [None, "0.3*sin(2*t) + 0.1*cos(t)"])
def test_the_recorded_reference_is_casadis(spec: str | None) -> None:
    """x_ref(t_k) recorded by the compiled loop = the reference Function evaluated by CasADi's
    VM at every t_k (the same expression, generated vs interpreted: within 4 ulp of max |r|)."""
    plant = load_plant("chowdhary2010")
    settings = SimulationSettings(T=2.0)
    res = simulate(plant, "a", reference=spec, settings=settings)
    ref = as_reference(spec).function(plant.order).map(len(res.t))
    expected = np.asarray(ref(res.t.reshape(1, -1))[0]).T
    scale = float(np.max(np.abs(expected)))
    np.testing.assert_allclose(res.x_ref, expected, rtol=0, atol=4 * np.finfo(float).eps * scale)
    assert res.x_ref.shape == (len(res.t), plant.order)
