"""The method registry: one list of methods (``into_jax.methods.register_method``)."""

import inspect
import json
from pathlib import Path

import numpy as np
import pytest

from into_jax import methods, tasks
from into_jax.controller import Controller
from into_jax.ilqg import ILQGParams, make_params
from into_jax.mppi import mppi
from into_jax.rules import rule_settings
from into_jax.tasks.settings import paper_settings
from into_jax_benchmarks import report


@pytest.fixture
def registered():
    """Registers ``my-mppi`` (MPPI under another name) and removes it afterwards."""
    methods.register_method("my-mppi", mppi)
    yield "my-mppi"
    del methods.METHODS["my-mppi"]


def test_a_registered_method_is_built_and_listed(registered):
    task = tasks.get("cartpole")
    assert registered in methods.names() and registered not in methods.paper_methods()
    assert methods.presets(registered) == ("paper",)
    ctrl = methods.make_controller(registered, task, num_samples=4, lambda_=0.3)
    assert isinstance(ctrl, Controller)
    assert "num_samples" in methods.valid_keys(registered)
    with pytest.raises(TypeError, match="my-mppi: unexpected hyperparameter 'lamda_'"):
        methods.make_controller(registered, task, lamda_=0.3)


@pytest.mark.parametrize(
    "name, factory, kw, error, match",
    [
        ("into", mppi, {}, ValueError, "already registered"),
        ("", mppi, {}, ValueError, "name: expected a non-empty string"),
        ("a[b]", mppi, {}, ValueError, "without"),
        ("ok-name", 3, {}, TypeError, "factory: expected a callable"),
        ("ok-name", mppi, {"recommended": {"k": 1.0}}, ValueError, "give both"),
        (
            "ok-name",
            mppi,
            {"recommended": {"k": 1.0}, "paper_values": {"beta": 1.0}},
            ValueError,
            "same keys",
        ),
    ],
)
def test_register_method_refuses_bad_input(name, factory, kw, error, match):
    before = dict(methods.METHODS)
    with pytest.raises(error, match=match):
        methods.register_method(name, factory, **kw)
    assert methods.METHODS == before


def test_the_paper_order_is_the_registry_s_and_tasks_know_no_method_names():
    # report.py keeps its own copy (it must not import JAX); it must equal the registry.
    assert report.METHOD_ORDER == methods.paper_methods() == ("into", "mppi", "naive", "ilqg")
    assert report.METHOD_ORDER + report.EXTRA_METHOD_ORDER == tuple(methods.names())
    task = tasks.get("cartpole")
    assert task.defaults == {}  # the bundled tasks' settings are the table's rows
    assert {m for (_, m) in methods.SETTINGS} <= set(methods.names())
    assert methods.hyperparameters("ps", task, preset="paper") == paper_settings("cartpole", "ps")


# Recorded (by a one-off script) before the settings moved out of the task configs
# into tasks/settings.py: hyperparameters(method, task, preset) for every task, method
# and preset (None: the method's default preset), as to_jsonable gives them; the methods
# beyond the paper's default (recommended) preset since then: the rules' (into_jax.rules).
PINNED = json.loads((Path(__file__).parent / "data" / "hyperparameters.json").read_text())


@pytest.fixture(scope="module")
def bundled_tasks():
    return {name: tasks.get(name) for name in tasks.names()}


def test_hyperparameters_are_the_pinned_ones_for_every_task_method_and_preset(bundled_tasks):
    got = {
        f"{t}/{m}/{p}": methods.hyperparameters(m, task, preset=p)
        for t, task in bundled_tasks.items()
        for m in methods.names()
        for p in (None, *methods.presets(m))
    }
    assert got.keys() == PINNED.keys()
    for key, value in got.items():  # as JSON text: 1 and 1.0 differ
        assert json.dumps(value, sort_keys=True) == json.dumps(PINNED[key], sort_keys=True), key


def test_a_task_s_own_defaults_replace_the_table_row_of_the_methods_they_name():
    task = tasks.get("cartpole", defaults={"mppi": {"num_samples": 7}})
    assert methods.hyperparameters("mppi", task) == {"num_samples": 7}
    assert methods.hyperparameters("naive", task) == paper_settings("cartpole", "naive")


def test_register_settings_fills_the_table_for_a_task_name():
    task = tasks.get("cartpole")
    before = dict(methods.SETTINGS)
    try:
        methods.register_settings("cartpole", "ps", {"num_samples": 5})
        assert methods.hyperparameters("ps", task, preset="paper") == {"num_samples": 5}
    finally:
        methods.SETTINGS.clear()
        methods.SETTINGS.update(before)
    assert methods.hyperparameters("ps", task, preset="paper") == paper_settings("cartpole", "ps")
    with pytest.raises(ValueError, match="unknown method 'lqr'"):
        methods.register_settings("cartpole", "lqr", {})
    with pytest.raises(TypeError, match="settings: expected a mapping"):
        methods.register_settings("cartpole", "ps", 5)


def test_flat_ilqg_keys_become_the_factory_s_ilqg_sub_config():
    seen = {}

    def spy(task, *, num_samples: int, ilqg: ILQGParams | None = None):
        seen.update(num_samples=num_samples, ilqg=ilqg)
        return mppi(task, num_samples=num_samples, lambda_=0.1)

    methods.register_method("spy", spy)
    try:
        assert methods.valid_keys("spy") == ("num_samples", *ILQGParams._fields)
        task = tasks.get("cartpole")
        # The cartpole has no row for "spy": the rules' iLQG settings come beneath.
        ruled = rule_settings(task, "spy")
        assert set(ruled) == {"iterations", "cold_iterations", "mu_init", "mu_min", "mu_max"}
        methods.make_controller("spy", task, num_samples=4, mu_init=1e-3, iterations=2)
        want = make_params(**{**ruled, "mu_init": 1e-3, "iterations": 2})
        assert seen == {"num_samples": 4, "ilqg": want}
        methods.make_controller("spy", task, num_samples=4, cold_iterations=1)
        assert seen["ilqg"] == make_params(**{**ruled, "cold_iterations": 1})
        # ilqg= itself, with flat keys replacing its fields; checked by make_params.
        # (A whole ILQGParams is the caller's: the rules add nothing to it.)
        methods.make_controller("spy", task, num_samples=4, ilqg=ILQGParams(tol=0.5), z_min=0.1)
        assert seen["ilqg"] == make_params(tol=0.5, z_min=0.1)
        with pytest.raises(ValueError, match="mu_factor: must be > 1"):
            methods.make_controller("spy", task, num_samples=4, ilqg=ILQGParams(mu_factor=0.5))
        with pytest.raises(TypeError, match="ilqg: expected an into_jax.ilqg.ILQGParams"):
            methods.make_controller("spy", task, num_samples=4, ilqg={"tol": 0.5})
        with pytest.raises(TypeError, match="spy: unexpected hyperparameter 'mu_int'; valid: num"):
            methods.make_controller("spy", task, num_samples=4, mu_int=1e-3)
    finally:
        del methods.METHODS["spy"]


@pytest.mark.parametrize("method", ["into", "naive", "into-adaptive"])
def test_the_ilqg_methods_take_a_typed_ilqg_config(method):
    factory = methods.METHODS[method]
    assert inspect.signature(factory).parameters["ilqg"].default is None
    args = methods.factory_arguments(method, {"num_samples": 4, "mu_init": 1e-3})
    assert args == {"num_samples": 4, "ilqg": make_params(mu_init=1e-3)}
    assert methods.factory_arguments(method, {"num_samples": 4}) == {"num_samples": 4}
    with pytest.raises(TypeError, match="mu_init"):  # flat keys are the registry's, only
        factory(None, mu_init=1e-3)
    with pytest.raises(TypeError, match=f"{method}: unexpected hyperparameter 'mu_int'"):
        methods.factory_arguments(method, {"mu_int": 1e-3})


# -- values are checked, never converted (issue 27) -----------------------------------------
@pytest.fixture(scope="module")
def short_cartpole():
    return tasks.get("cartpole", horizon=4)


@pytest.mark.parametrize(
    "method, kwargs, match",
    [
        ("mppi", dict(lambda_="0.1"), r"^lambda_: expected float \| None, got '0.1' \(a string"),
        ("into", dict(beta="1"), "^beta: expected float, got '1'"),
        ("mppi", dict(lambda_=True), r"^lambda_: expected float \| None, got True \(a bool\)"),
        ("mppi", dict(noise_sigma="0.25"), "^noise_sigma: expected numbers, got '0.25'"),
        ("mppi", dict(noise_sigma=[0.1, "0.2"]), "^noise_sigma: .*which holds '0.2'"),
        ("mppi", dict(candidates="true"), "^candidates: expected bool, got 'true'"),
        ("into", dict(mu_init="1e-3"), "^mu_init: expected float, got '1e-3'"),
        ("into", dict(alphas=[1.0, "0.5"]), r"^alphas: expected tuple\[float, ...\]"),
        ("cem", dict(alpha="0.1"), "^alpha: expected float"),
        ("ps", dict(num_samples="8"), "^num_samples: expected int, got '8'"),
        ("gradshoot", dict(optimizer="adam"), "^optimizer: expected optax"),
    ],
)
def test_a_string_or_bool_for_a_number_is_a_type_error_naming_the_key(
    short_cartpole, method, kwargs, match
):
    with pytest.raises(TypeError, match=match):
        methods.make_controller(method, short_cartpole, **kwargs)


def test_settings_that_take_strings_and_numbers_still_pass(short_cartpole):
    ctrl = methods.make_controller(
        "into", short_cartpole, covariance="schur", line_search="backtracking", k=np.float32(0.5)
    )
    assert isinstance(ctrl, Controller)
    assert isinstance(methods.make_controller("mppi", short_cartpole, lambda_=1), Controller)


def test_the_factories_own_checks_refuse_strings_and_bools(short_cartpole):
    from into_jax import checks

    with pytest.raises(TypeError, match="^lambda_: expected a positive number, got the string"):
        mppi(short_cartpole, num_samples=4, lambda_="0.1")
    assert checks.check_number("x", np.float32(0.5)) == 0.5
    assert checks.check_number("x", np.asarray(2)) == 2.0
    for bad in ("0.1", b"1", True, np.bool_(False), [0.1], np.ones(2), None, {"a": 1}):
        with pytest.raises(TypeError, match="^x: expected a number, got"):
            checks.check_number("x", bad)
    with pytest.raises(TypeError, match="^k: expected a number in"):
        checks.check_unit("k", "0.5")
    with pytest.raises(TypeError, match="^ess_target: expected a number in"):
        checks.check_ess_target(True)


@pytest.mark.parametrize("task", [None, "cartpole", {"defaults": {}}])
def test_a_task_that_is_not_a_task_is_a_type_error_naming_task(task, short_cartpole):
    with pytest.raises(TypeError, match="^task: expected an into_jax.Task"):
        methods.make_controller("into", task)
    with pytest.raises(TypeError, match="^task: expected an into_jax.Task"):
        methods.hyperparameters("mppi", task)
    with pytest.raises(TypeError, match="^method: expected a method name"):
        methods.make_controller(["into"], short_cartpole)


def test_into_paper_preset_is_the_papers_settings_exactly():
    from into_jax import methods, tasks

    paper = {
        "cartpole": dict(num_samples=3, lambda_=0.1, beta=1e-3, k=1.0, noise_sigma=0.25),
        "finger_spinner": dict(num_samples=10, lambda_=0.5, beta=0.25, k=1.0, noise_sigma=0.25),
        "push_object": dict(num_samples=50, lambda_=0.25, beta=1.0, k=1.0, noise_sigma=0.25),
        "obstacle_avoidance": dict(num_samples=50, lambda_=0.1, beta=20.0, k=1.0, noise_sigma=0.25),
    }
    for name, expected in paper.items():
        task = tasks.get(name)
        # The paper's values, with the paper's (off) value of what the recommendation adds.
        assert methods.hyperparameters("into", task, preset="paper") == {
            **expected,
            "candidates": False,
            "proposal_share": 0.0,
        }
        # Overrides win over the preset; the recommended preset adds only its overlay.
        assert methods.hyperparameters("into", task, preset="paper", k=0.5)["k"] == 0.5
        assert methods.hyperparameters("into", task, preset="recommended") == {
            **expected,
            **methods.RECOMMENDED["into"],
        }
        # Either preset's settings, passed back as overrides, give the same settings.
        for preset in methods.presets("into"):
            params = methods.hyperparameters("into", task, preset=preset)
            assert methods.hyperparameters("into", task, **params) == params
    with pytest.raises(ValueError, match="preset"):
        methods.hyperparameters("mppi", tasks.get("cartpole"), preset="recommended")
    with pytest.raises(TypeError, match="into: unexpected hyperparameter 'lamda_'; valid: "):
        methods.make_controller("into", tasks.get("cartpole"), lamda_=0.1)
