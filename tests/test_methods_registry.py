"""The method registry: one list of methods (``into_jax.methods.register_method``)."""

import pytest

import tasks
from benchmarks import report
from into_jax import methods
from into_jax.controller import Controller
from into_jax.mppi import mppi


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
    assert set(task.defaults) <= set(methods.names())
    assert methods.hyperparameters("ps", task) == task.defaults.get("ps", {})
