"""``clgp simulate``: one case of the method on a plant; the metrics as text and JSON."""
from __future__ import annotations

import argparse
import warnings
from typing import Any

from clgp_casadi.choices import Ablation, AccelMode, GPTarget
from clgp_casadi.cli.args import (
    Default,
    RecordGiven,
    add_design_options,
    add_run_options,
    choices,
    design_from_args,
    float_list,
    given,
    resolve_defaults,
)
from clgp_casadi.cli.common import PLOT_SUFFIXES, check_distinct, check_output_file, shown_warnings, write_json


def settings_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """Plant, design, law, settings and reference from the parsed options.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``simulate`` options; its :class:`~clgp_casadi.cli.args.Default` values are
        resolved in place.

    Returns
    -------
    dict[str, Any]
        ``plant``, ``design``, ``law``, ``settings`` and ``reference``: the keyword arguments
        of :func:`clgp_casadi.simulation.simulate` besides the case.

    Raises
    ------
    ClgpError
        For an invalid plant or option value (including ``--delta`` that is neither a number
        nor ``auto``).
    """
    resolve_defaults(args)
    from clgp_casadi.actuator import ActuatorSettings
    from clgp_casadi.concurrent_learning import StackSettings
    from clgp_casadi.control_law import LawSettings
    from clgp_casadi.gp.schedule import GPSchedule
    from clgp_casadi.loading import load_plant
    from clgp_casadi.robustness import RobustSettings
    from clgp_casadi.sensing import SensorSettings
    from clgp_casadi.simulation import SimulationSettings

    plant = load_plant(args.plant)
    des = design_from_args(plant, args)
    sensors = SensorSettings(meas_noise=tuple(args.meas_noise), seed=args.seed, accel=args.accel)
    sensors.noise_std(plant.n, plant.last_states)  # the count is checked even when every value is 0
    check_delta_mode(args)
    law = LawSettings(gamma=args.gamma, robust=RobustSettings(rho=args.rho, mode=args.robust_mode,
                                                              delta=_delta(args.delta, des, sensors)),
                      cl_step=args.cl_step)
    settings = SimulationSettings(
        T=args.T, dt=args.dt, disturbance_scale=args.disturbance_scale,
        stack=StackSettings(capacity=args.stack_size, eps_rec=args.eps_rec),
        gp=GPSchedule(target=args.gp_target), x0=None if args.x0 is None else tuple(args.x0),
        sensors=sensors,
        actuator=ActuatorSettings(u_max=args.u_max, rate_max=args.rate_max, delay=args.delay),
    )
    return {"plant": plant, "design": des, "law": law, "settings": settings,
            "reference": chosen_reference(args, plant, des, law, settings)}


#: The remedy of a convergence warning that a run with `--reference auto` has already taken.
_DESIGN_REMEDIES = (", or excite the stack more with a designed reference (`design_reference`)",
                    "excite the stack more with a designed reference (`design_reference`: the noise term falls "
                    "with lambda_min) or ")


def _without_design_remedy(w: warnings.WarningMessage) -> warnings.WarningMessage:
    """``w`` without the advice to design a reference (the run used one: `--reference auto`)."""
    text = str(w.message)
    for remedy in _DESIGN_REMEDIES:
        text = text.replace(remedy, "")
    if text == str(w.message):
        return w
    return warnings.WarningMessage(type(w.message)(text), w.category, w.filename, w.lineno)


def check_delta_mode(args: argparse.Namespace) -> None:
    """``--delta`` acts only with ``--robust-mode boundary_layer``: refuse it with ``sign``.

    Parameters
    ----------
    args : argparse.Namespace
        Reads whether ``--delta`` was given (:func:`~clgp_casadi.cli.args.given`) and
        ``robust_mode``.

    Raises
    ------
    ClgpError
        Naming ``delta``, if it was given with ``--robust-mode sign``.
    """
    from clgp_casadi.errors import ClgpError

    if given(args, "delta") and args.robust_mode != "boundary_layer":
        raise ClgpError("delta", f"acts only with --robust-mode boundary_layer, got --robust-mode {args.robust_mode} "
                        "(sgn(b^T P e) has no width)")


def _delta(text: str, des: Any, sensors: Any) -> float:
    """``--delta``: a width, or ``auto`` = 3 sigma_s from the state noise (sensing.noise_boundary_layer)."""
    from clgp_casadi.errors import ClgpError
    from clgp_casadi.sensing import noise_boundary_layer

    if str(text).strip() == "auto":
        return noise_boundary_layer(des.Pb, sensors)
    try:
        return float(text)
    except ValueError:
        raise ClgpError("delta", f"must be a number or auto, got {text!r}") from None


def chosen_reference(args: argparse.Namespace, plant: Any, des: Any, law: Any, settings: Any) -> Any:
    """r(t) of ``--reference`` (a formula, or ``auto``: designed) or of ``--amplitude/--omega``.

    With ``auto`` the designed reference is printed (with its proxy stack lambda_min).

    Parameters
    ----------
    args : argparse.Namespace
        Reads ``reference``, ``state_limit``, ``amplitude`` and ``omega``.
    plant : Plant
        The plant (for ``auto``).
    des : Design
        The design (for ``auto``).
    law : LawSettings
        The law settings (for ``auto``).
    settings : SimulationSettings
        The simulation settings (for ``auto``).

    Returns
    -------
    Reference
        ``Reference.sinusoid(amplitude, omega)``, ``Reference.parse(formula)`` or the reference
        chosen by :func:`~clgp_casadi.excitation.design_reference`.

    Raises
    ------
    ClgpError
        If ``--state-limit`` is given without ``--reference auto``, the formula is invalid, or
        the reference is not finite somewhere on the run's grid (:func:`checked`).
    """
    from clgp_casadi.reference import Reference, default_reference

    if args.reference is None:
        if args.state_limit is not None:
            from clgp_casadi.errors import ClgpError

            raise ClgpError("state-limit", "applies only with --reference auto")
        # A sin(omega t); with channels one sinusoid per channel, scaled by --amplitude/--omega
        return checked(default_reference(plant.channels, args.amplitude, args.omega), plant, settings)
    if args.reference.strip() != "auto":
        if args.state_limit is not None:
            from clgp_casadi.errors import ClgpError

            raise ClgpError("state-limit", "applies only with --reference auto (a formula reference is used as "
                            "written)")
        return checked(Reference.parse(args.reference), plant, settings)
    from clgp_casadi.excitation import ExcitationSettings, design_reference

    ex = ExcitationSettings() if args.state_limit is None else ExcitationSettings(state_limit=tuple(args.state_limit))
    chosen = design_reference(plant, design=des, law=law, settings=settings, excitation=ex, confirm=False)
    pr = chosen.proxy
    default = default_reference(plant.channels, pr["default_amplitude"]).label
    if chosen.chosen == "default":
        print(f"reference r(t) = {chosen.expression}: the default within the limits excites the stack at least as "
              f"well as the best designed sum (proxy stack lambda_min {pr['default_lambda_min']:.3g}); kept it "
              f"(search {pr['wall_s']:.2f} s)")
    else:
        print(f"designed reference r(t) = {chosen.expression} (proxy stack lambda_min {pr['lambda_min']:.3g}, "
              f"default {default} within the same limits: {pr['default_lambda_min']:.3g}; search "
              f"{pr['wall_s']:.2f} s)")
    return checked(chosen.reference, plant, settings)


def checked(reference: Any, plant: Any, settings: Any) -> Any:
    """``reference`` after :meth:`~clgp_casadi.reference.Reference.check_over` on the run's grid.

    Parameters
    ----------
    reference : Reference
        r(t).
    plant : Plant
        Its order n: r .. r^(n) are checked.
    settings : SimulationSettings
        T and dt of the run.

    Returns
    -------
    Reference
        ``reference`` itself.

    Raises
    ------
    ClgpError
        ``reference``, at the first sample of [0, T] where some r^(j) is not finite, or for a
        reference identically 0 by underflow.
    """
    reference.check_over(settings.T, settings.dt, plant.orders)
    return reference


def cmd_simulate(args: argparse.Namespace) -> int:
    """``clgp simulate``: run one case, print the metrics and warnings, write JSON / plot.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``simulate`` options.

    Returns
    -------
    int
        0.

    Raises
    ------
    ClgpError
        For an unwritable ``--json`` / ``--plot``, an invalid plant or option value.
    SimulationDiverged
        If the closed loop diverged (``main`` exits 3).
    """
    from clgp_casadi.simulation import simulate

    resolve_defaults(args)
    check_output_file("--json", args.json, inputs=[args.plant])
    check_output_file("--plot", args.plot, PLOT_SUFFIXES, inputs=[args.plant])
    check_distinct({"--json": args.json, "--plot": args.plot})
    inputs = settings_from_args(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = simulate(case=args.case, ablation=args.ablation, **inputs)
    m = res.to_json()
    if args.reference is not None and args.reference.strip() == "auto":  # already a designed reference
        caught = [_without_design_remedy(w) for w in caught]
    m["warnings"] = shown_warnings(caught)  # every warning shown, once, in order, in the CLI's words
    phases = ", ".join(f"{k} s: {v:.3f} %" if v is not None else f"{k} s: -"
                       for k, v in m["phase_tracking_error_pct"].items())
    print(f"{m['plant']} case {m['case']}: average tracking error {m['avg_tracking_error_pct']:.3f} % ({phases})")
    for i, (avg, ph) in enumerate(zip(m.get("avg_tracking_error_pct_by_channel", []),
                                      m.get("phase_tracking_error_pct_by_channel", []))):
        per = ", ".join(f"{k} s: {v:.3f} %" if v is not None else f"{k} s: -" for k, v in ph.items())
        print(f"  channel {i + 1}: {avg:.3f} % ({per})")
    print(f"  w_final = [{', '.join(f'{v:.4f}' for v in m['w_final'])}], w* = {m['w_true']}, "
          f"parameter error at end of learning {m['param_error_pct_end_of_learning']:.3f} %")
    print(f"  per-weight error at end of learning [{', '.join(f'{v:.3g}' for v in m['param_error_per_weight_pct'])}] %")
    st = m["stack"]
    tau = f"{st['time_constant_s']:.3g} s" if st["time_constant_s"] is not None else "inf"
    print(f"  stack size {st['size']}, rank {st['rank']}, lambda_min {st['lambda_min']:.4g}, "
          f"time constant {tau}; reference r(t) = {m['reference']}; wall {m['wall_s']:.2f} s")
    if m["saturated_fraction"] > 0:
        print(f"  actuator limited u in {100 * m['saturated_fraction']:.2f} % of the samples")
    write_json(args.json, m)
    if args.plot:
        from clgp_casadi.plotting import plot_simulation

        plot_simulation(res, args.plot)
    return 0


def add_simulation_options(p: argparse.ArgumentParser, *, seed: bool = True) -> None:
    """The run, design, stack, disturbance, GP-target and plant-interface options of ``simulate``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand parser the options are added to.
    seed : bool, optional
        Add ``--seed`` (the noise seed; default True). False where the subcommand has its own
        ``--seed`` that also seeds the runs' noise (``verify``).
    """
    add_run_options(p)
    add_design_options(p)
    stack = "clgp_casadi.concurrent_learning:StackSettings"
    p.add_argument("--stack-size", type=int, default=Default(stack, "capacity"),
                   help="history-stack capacity (default %(default)s)")
    p.add_argument("--eps-rec", type=float, default=Default(stack, "eps_rec"),
                   help="stack novelty threshold (default %(default)s)")
    p.add_argument("--disturbance-scale", type=float, default=Default("clgp_casadi.simulation:SimulationSettings",
                                                                      "disturbance_scale"),
                   help="multiplies d(x, t) (default %(default)s)")
    p.add_argument("--gp-target", choices=choices(GPTarget), default=Default("clgp_casadi.gp.schedule:GPSchedule",
                                                                             "target"),
                   help="GP training-target sign: corrected or the paper's literal one (default %(default)s)")
    add_interface_options(p, seed=seed)


def add_interface_options(p: argparse.ArgumentParser, *, seed: bool = True) -> None:
    """The real plant interface: --x0, sensors (--meas-noise, --seed, --accel), --delta, actuator.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand parser the options are added to.
    seed : bool, optional
        Add ``--seed`` (default True).
    """
    p.add_argument("--x0", type=float_list("x0"), default=None, help="initial state X1,...,Xn (default 0)")
    sensors = "clgp_casadi.sensing:SensorSettings"
    p.add_argument("--meas-noise", type=float_list("meas-noise"), default=Default(sensors, "meas_noise", list),
                   metavar="S[,S2..]", help="white measurement-noise standard deviation: one for all, one per "
                   "state, or one per state and one for x_n' (default %(default)s)")
    if seed:
        p.add_argument("--seed", type=int, default=Default(sensors, "seed"),
                       help="noise seed (default %(default)s); runs are reproducible")
    p.add_argument("--accel", choices=choices(AccelMode), default=Default(sensors, "accel"),
                   help="measured: x_n' is measured (the paper); estimated: integral concurrent learning "
                   "and an observer's estimate of x_n' (default %(default)s)")
    p.add_argument("--delta", action=RecordGiven, default=Default("clgp_casadi.robustness:RobustSettings", "delta"),
                   metavar="D|auto",
                   help="boundary-layer width of --robust-mode boundary_layer; auto: 3 sigma_s, sigma_s the "
                   "noise of b^T P e from --meas-noise (default %(default)s)")
    add_actuator_options(p)


def add_actuator_options(p: argparse.ArgumentParser) -> None:
    """The actuator: --u-max, --rate-max, --delay (``ActuatorSettings``).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand parser the options are added to.
    """
    p.add_argument("--u-max", type=float, default=None, help="actuator saturation |u| <= U (default none)")
    p.add_argument("--rate-max", type=float, default=None, help="actuator rate limit |u'| <= R (default none)")
    p.add_argument("--delay", type=int, default=Default("clgp_casadi.actuator:ActuatorSettings", "delay"),
                   help="input delay in samples (default %(default)s)")


def add_simulate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``simulate`` to ``subparsers``; sets ``func=cmd_simulate``.

    Parameters
    ----------
    subparsers : Any
        The object returned by ``ArgumentParser.add_subparsers``.

    Returns
    -------
    argparse.ArgumentParser
        The ``simulate`` parser.
    """
    p = subparsers.add_parser("simulate", help="simulate one paper case on a plant",
                       description="Simulate case a-e of the paper on PLANT (bundled name or plant file). "
                       "Example: clgp simulate chowdhary2010 --case b --json b.json --plot b.png")
    p.add_argument("plant", help="bundled model name (see `clgp models`) or path to a plant file")
    from clgp_casadi.cases import CASES

    p.add_argument("--case", required=True, choices=list(CASES),
                   help="the paper's case: " + "; ".join(f"{k}: {c.description}" for k, c in CASES.items()))
    p.add_argument("--ablation", choices=choices(Ablation), default=Default("clgp_casadi.cases:get_case", "ablation"),
                   help="gp-only: GP without robust term; robust-only: robust term without GP (default %(default)s)")
    p.add_argument("--json", help="write the metrics JSON here")
    p.add_argument("--plot", help="write a figure of the run here (.png, .pdf, .svg, ...)")
    add_simulation_options(p)
    p.set_defaults(func=cmd_simulate)
    return p
