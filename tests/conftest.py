"""Shared fixtures (every plant-related test runs over all bundled models), the ``slow``
marker and the warnings a test provokes without testing them.

``pytest -m "not slow"`` is the quick subset for development (about a minute on 2 cores);
the README's command and CI run everything.  A test is slow by the lists below (node-id
prefixes), not by a decorator in each file, so the split is in one place and can be
re-balanced from one ``--durations`` run.

Warnings: pyproject.toml turns every toolkit warning (``ClgpWarning``) into an error, so a
test either asserts the warning it provokes (``pytest.warns``) or names it in
:data:`NOT_THE_SUBJECT` with the reason; a full run's summary shows no warnings.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

# the Python oracles of the C runtime (tests/oracles) import as `oracles`
sys.path.insert(0, str(Path(__file__).parent))

from clgp_casadi import bundled_models, load_plant

MODELS = bundled_models()
#: The single-input models (the per-plant tests of the SISO method; tests/test_mimo_* cover the others)
SISO_MODELS = [m for m in MODELS if load_plant(m).channels == 1]

CONVERGENCE = "ignore::clgp_casadi.diagnostics.ConvergenceWarning"
SATURATION = "ignore::clgp_casadi.diagnostics.SaturationWarning"
# scikit-learn's ConvergenceWarning (a UserWarning), matched by its message so the filter needs no
# sklearn import: its L-BFGS stops with ABNORMAL_TERMINATION_IN_LNSRCH on some restarts.
SKLEARN_LBFGS = "ignore:lbfgs failed to converge:UserWarning"
SKLEARN_BOUND = "ignore:The optimal value found for dimension:UserWarning"  # a hyperparameter at its bound

#: Warnings that are not the subject of the test that provokes them: node-id prefix -> filters.
NOT_THE_SUBJECT: dict[str, tuple[str, ...]] = {
    # noise 1e-3 without an x_n' sensor: its predicted error (1.8 %, the noise floor) rightly
    # warns; the test checks the actual errors over seeds and the GP's compensation
    "tests/test_integral_cl.py::test_third_order_noisy_estimated_learns_and_compensates": (CONVERGENCE,),
    # 0.2 s stand-in runs of cases a-e cannot learn; the test is about Ctrl-C while drawing
    "tests/test_cli.py::test_reproduce_interrupted_while_drawing_keeps_table_and_json": (CONVERGENCE,),
    # the first GP window of 20 s runs of every model: the LML reached is compared, not how
    # well the weights were learned nor how scikit-learn's optimizer stopped in its restarts
    "tests/test_gp_windows.py::test_default_fit_reaches_sklearn_default_with_restarts": (CONVERGENCE, SKLEARN_LBFGS),
    # |F| <= 3 N is what lets the pole fall past horizontal; saturation reports are
    # test_real_interface's subject
    "tests/test_input_gain.py::test_a_run_that_leaves_the_gain_region_says_so": (SATURATION,),
    # the vessel's disturbance depends on the heading only: ARD sends the length scales of the other
    # inputs to their upper bound (irrelevant inputs), which is what the bound warning reports
    **{f"tests/test_gp_windows.py::test_default_fit_reaches_sklearn_default_with_restarts[surface_vessel-e-{ch}]":
       ("ignore::clgp_casadi.diagnostics.GPBoundWarning",) for ch in (0, 1)},
    # scikit-learn is the oracle whose LML the runtime's refit must reach; how its own L-BFGS
    # restarts stop, and that its noise level sits at the lower bound, is not under test
    "tests/test_runtime.py::test_refit_reaches_sklearn_likelihood_with_restarts": (SKLEARN_LBFGS, SKLEARN_BOUND),
    # 10 s of case b on every model: the test compares two runs' w_final, not how far they learned
    "tests/test_runtime.py::test_the_stack_rule_is_deterministic_under_round_off": (CONVERGENCE,),
    # u_max at half the peak on purpose: C and Python are compared on saturated_fraction itself
    "tests/test_codegen_sim.py::test_actuator_limits_match_python": (SATURATION,),
    # the example's 10 s of learning leave 1.8 % predicted error; the test checks the dominant
    # weight to 1 % and the tracking error, not the whole parameter vector
    "tests/test_examples.py::test_simulate_user_plant": (CONVERGENCE,),
    # 3 s runs with 2 s of learning: the test compares Controller with simulate, not how far they learned
    "tests/test_user_loop.py::test_driving_the_toolkits_plant_reproduces_simulate": (CONVERGENCE,),
}

#: Files whose tests are all slow (C builds, the paper's 30 s runs, verification, campaigns,
#: examples), except the cheap ones in :data:`QUICK_IN_SLOW_FILES`.
SLOW_FILES = (
    "tests/test_campaign.py", "tests/test_campaign_scheduler.py",  # campaigns (the second on a real Dask cluster)
    "tests/test_codegen.py", "tests/test_codegen_sim.py", "tests/test_codegen_standalone.py",
    "tests/test_examples.py", "tests/test_parallel_reproduce.py", "tests/test_reproduction.py",
    "tests/test_sampled_loop.py", "tests/test_verification.py",
    "tests/test_fmu.py", "tests/test_cmake.py",  # FMU, CMake and make builds
    "tests/test_user_loop.py", "tests/test_user_loop_gym.py",  # runtime builds, 3-30 s loops stepped from Python
    "tests/test_docs.py",  # the pages' commands and blocks (30 s runs, builds) and the figures' regeneration
)
#: Validation, symbolic and pure-function tests of those files (no build, no long run).
QUICK_IN_SLOW_FILES = (
    "tests/test_campaign.py::test_bad_config_names_the_key",
    "tests/test_campaign.py::test_missing_and_invalid_files",
    "tests/test_campaign.py::test_sweep_expansion_counts_and_poles",
    "tests/test_codegen.py::test_lyapunov_dot_is_the_error_dynamics_derivative",
    "tests/test_codegen.py::test_cli_handler_user_errors_propagate",
    "tests/test_codegen_sim.py::test_measurement_noise_is_refused",
    "tests/test_examples.py::test_campaign_config_is_valid",
    "tests/test_parallel_reproduce.py::test_envelope_keeps_every_buckets_extremes",
    "tests/test_sampled_loop.py::test_bound_is_the_definition",
    "tests/test_sampled_loop.py::test_nan_is_never_a_pass",
    "tests/test_sampled_loop.py::test_only_cases_with_the_robust_term_decide",
    "tests/test_sampled_loop.py::test_switching_events_of_the_paper_schedule",
    "tests/test_sampled_loop.py::test_settling_windows_from_the_poles",
    "tests/test_sampled_loop.py::test_settled_bound_is_the_definition_outside_the_windows",
    "tests/test_docs.py::test_the_command_extraction_sees_every_page",
    "tests/test_docs.py::test_every_registered_figure_is_on_its_page",
    "tests/test_docs.py::test_newcomer_lists_the_bundled_plants",
    "tests/test_docs.py::test_clgp_commands_run[README.md: clgp models]",
    "tests/test_docs.py::test_clgp_commands_run[docs/tutorials/newcomer.md: clgp models]",
    "tests/test_verification.py::test_box_validation_names_the_field",
    "tests/test_verification.py::test_same_seed_same_samples",
)
#: Slow tests in the other files: about a second or more each (measured with --durations on
#: the 2-core development machine), or sharing a module fixture that is.
SLOW_TESTS = (
    "tests/test_bad_inputs.py::test_bad_input[scheduler not a url]",
    "tests/test_bad_inputs.py::test_bad_input[poles documented form]",
    "tests/test_bad_inputs.py::test_bad_input[poles documented form order 3]",
    "tests/test_cl_step.py::test_diverging_user_plants_run_case_e_with_the_implicit_step",
    "tests/test_cl_step.py::test_slow_learning_warns_with_remedy_and_reports_it",
    "tests/test_cli.py::test_simulate_json",
    "tests/test_cli_conventions.py::test_warning_is_in_api_words_at_the_users_line_and_in_cli_words_on_the_cli",
    "tests/test_cli_conventions.py::test_readme_example_runs_without_a_warning",
    "tests/test_cli_conventions.py::test_verify_reports_its_stages_and_its_runs_warnings",
    "tests/test_cli.py::test_plant_file_without_make_plant",
    "tests/test_compensator_slot.py::test_three_compensators_run_case_e",
    "tests/test_concurrent_learning.py::test_fill_then_replace_increases_lambda_min",
    "tests/test_concurrent_learning.py::test_replacement_pretest_matches_brute_force",
    "tests/test_defaults.py::test_random_plant_case_b_at_defaults",
    "tests/test_defaults.py::test_bundled_model_case_b_at_defaults[cart_pole]",
    "tests/test_defaults.py::test_bundled_model_case_b_at_defaults[dc_motor_pendulum]",
    "tests/test_defaults.py::test_bundled_model_case_b_at_defaults[flexible_joint]",
    "tests/test_defaults.py::test_bundled_model_case_b_at_defaults[wing_rock]",
    "tests/test_excitation.py::test_auto_reference_makes_every_weight_converge",
    "tests/test_excitation.py::test_cli_reference_formula_and_bad_formula",
    "tests/test_gp.py::test_fitted_lml_at_least_sklearns",
    "tests/test_gp_windows.py::test_default_fit_reaches_sklearn_default_with_restarts",
    "tests/test_input_gain.py::test_learning_with_a_gain_converges",
    "tests/test_input_gain.py::test_law_divides_by_the_gain_in_simulation",
    "tests/test_input_properties.py::test_float_and_complex_lists_parse_or_raise_argparse_error",
    "tests/test_integral_cl.py::test_estimated_accel_without_noise_matches_measured_learning",
    "tests/test_integral_cl.py::test_third_order_noisy_estimated_learns_and_compensates",
    "tests/test_python_control.py::test_continuous_nlsys_loop_matches_an_independent_rhs",
    "tests/test_python_control.py::test_nlsys_disturbance_switch_matches_simulate",
    "tests/test_python_control.py::test_nlsys_loop_matches_simulate_case_a",
    "tests/test_python_control.py::test_tutorial_code_runs_and_prints_what_it_shows",
    "tests/test_real_interface.py::test_u_max_above_the_peak_costs_little_and_below_reports",
    "tests/test_real_interface.py::test_an_actuator_that_cannot_hold_the_loop_says_so",
    "tests/test_real_interface.py::test_real_loop_example_draws_and_tabulates",
    "tests/test_simulation.py::test_case_b_learns_and_beats_a",  # these two share the paper_abc fixture
    "tests/test_simulation.py::test_result_series_are_consistent",
    "tests/test_simulation.py::test_case_a_matches_python_control",
    "tests/test_simulation.py::test_gp_window_too_small_at_first_fit",
    "tests/test_simulation.py::test_user_third_order_plant_converges",
    "tests/test_noise_prediction.py::test_prediction_within_a_factor_3_of_the_actual_error_over_seeds",
    "tests/test_plotting.py",  # its module fixture runs cases b, d, e (3 s each)
    "tests/test_targets.py::test_qemu_prints_the_host_sim_with_two_channels",  # two arm builds, 6 s under qemu each
    "tests/test_runtime.py::test_refit_reaches_sklearn_likelihood_with_restarts",
    "tests/test_runtime.py::test_stack_matches_the_numpy_oracle_decision_by_decision",
    *(f"tests/test_runtime.py::test_the_stack_rule_is_deterministic_under_round_off[{name}]"
      for name in MODELS if name != "chowdhary2010"),  # two 10 s runs each; the paper plant's stays quick
)


def _matches(nodeid: str, prefixes: tuple[str, ...] | list[str]) -> bool:
    """``nodeid`` is a prefix itself, or continues it with a parameter ``[`` or a ``::`` part."""
    return any(nodeid == p or nodeid.startswith((p + "[", p + "::")) for p in prefixes)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark the slow tests and add the filters of :data:`NOT_THE_SUBJECT`."""
    for item in items:
        nodeid = item.nodeid
        if _matches(nodeid, SLOW_TESTS) or (_matches(nodeid, SLOW_FILES) and not _matches(nodeid, QUICK_IN_SLOW_FILES)):
            item.add_marker(pytest.mark.slow)
        for prefix, filters in NOT_THE_SUBJECT.items():
            if _matches(nodeid, [prefix]):
                for f in filters:
                    item.add_marker(pytest.mark.filterwarnings(f))


@pytest.fixture(params=SISO_MODELS)
def plant(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    return load_plant(request.param)


@pytest.fixture(scope="session")
def paper_plant():  # type: ignore[no-untyped-def]
    return load_plant("chowdhary2010")
