"""The method registry: one list of methods (``into_jax.methods.register_method``)."""

import json
from pathlib import Path

import pytest

import tasks
from benchmarks import report
from into_jax import methods
from into_jax.controller import Controller
from into_jax.mppi import mppi
from tasks.settings import paper_settings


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
    assert methods.hyperparameters("ps", task) == paper_settings("cartpole", "ps")


# Recorded (by a one-off script) before the settings moved out of the task configs
# into tasks/settings.py: hyperparameters(method, task, preset) for every task, method
# and preset (None: the method's default preset), as to_jsonable gives them.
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
        assert methods.hyperparameters("ps", task) == {"num_samples": 5}
    finally:
        methods.SETTINGS.clear()
        methods.SETTINGS.update(before)
    assert methods.hyperparameters("ps", task) == paper_settings("cartpole", "ps")
    with pytest.raises(ValueError, match="unknown method 'lqr'"):
        methods.register_settings("cartpole", "lqr", {})
    with pytest.raises(TypeError, match="settings: expected a mapping"):
        methods.register_settings("cartpole", "ps", 5)
