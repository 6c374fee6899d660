"""Controller factories: input validation, shapes, NaN guards and no retracing."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import into_jax
from into_jax import tasks
from into_jax.cem import CEMInfo
from into_jax.gradshoot import GradShootInfo
from into_jax.ilqg import ILQGInfo
from into_jax.sampling import SamplerInfo


@pytest.fixture(scope="module")
def short_task():
    return tasks.get("cartpole", horizon=8)


@pytest.mark.parametrize(
    "method, kwargs, match",
    [
        ("into", dict(k=1.5), r"k: must be in \[0, 1\]"),
        ("into", dict(k=-0.1), r"k: must be in \[0, 1\]"),
        ("into", dict(lambda_=0.0), "lambda_"),
        ("into", dict(lambda_=-1.0), "lambda_"),
        ("into", dict(beta=0.0), "beta"),
        ("into", dict(beta=-2.0), "beta"),
        ("into", dict(num_samples=0), "num_samples"),
        ("mppi", dict(num_samples=0), "num_samples"),
        ("mppi", dict(lambda_=0.0), "lambda_"),
        ("naive", dict(noise_sigma=-1.0), "noise_sigma"),
        ("into", dict(noise_sigma=[[0.0]]), "noise_sigma"),
        ("into", dict(sample_around="best"), "sample_around"),
        ("into", dict(covariance="full"), "covariance"),
        ("ilqg", dict(iterations=0), "iterations"),
    ],
)
def test_bad_hyperparameters_raise_value_error_naming_them(short_task, method, kwargs, match):
    with pytest.raises(ValueError, match=match):
        into_jax.make_controller(method, short_task, **kwargs)


def test_bad_types_raise_type_error(short_task):
    with pytest.raises(TypeError, match="num_samples"):
        into_jax.make_controller("mppi", short_task, num_samples=2.5)
    with pytest.raises(TypeError, match="lambda_"):
        into_jax.make_controller("mppi", short_task, lambda_="hot")


def test_unknown_method_and_task():
    with pytest.raises(ValueError, match="known: into, mppi, naive, ilqg"):
        into_jax.make_controller("ppo", tasks.get("cartpole"))
    with pytest.raises(ValueError, match="known tasks: .*cartpole"):
        tasks.get("acrobot")


@pytest.mark.parametrize("method", ["into", "mppi", "naive", "ilqg"])
def test_wrong_state_and_plan_shapes(short_task, method):
    ctrl = into_jax.make_controller(method, short_task)
    state = ctrl.init()
    with pytest.raises(ValueError, match=r"x: expected a state of shape \(4,\)"):
        ctrl.step(state, jnp.zeros(3), jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match=r"U0: expected controls of shape \(horizon, nu\)"):
        ctrl.init(jnp.zeros((5, 1)))
    with pytest.raises(ValueError, match="x0"):
        into_jax.run_episode(short_task, ctrl, jnp.zeros(5), jax.random.PRNGKey(0), 3)


@pytest.fixture(scope="module")
def mppi_step(short_task):
    ctrl = into_jax.make_controller("mppi", short_task, num_samples=4)
    return ctrl, into_jax.make_mpc_step(short_task, ctrl)


def test_jitted_mpc_step_does_not_retrace(short_task, mppi_step):
    ctrl, step = mppi_step
    state, x = ctrl.init(), short_task.x0
    for i in range(4):
        u, state, info, x = step(state, x, jax.random.PRNGKey(i))
    jax.block_until_ready(x)
    assert step._cache_size() == 1
    chex.assert_shape(u, (1,))
    chex.assert_shape([info.weights, info.sample_costs], (4,))
    assert 1.0 <= float(info.ess) <= 4.0
    np.testing.assert_allclose(float(jnp.sum(info.weights)), 1.0, rtol=1e-5)


def test_sampler_never_returns_nan_control(short_task, mppi_step):
    ctrl, step = mppi_step
    # A NaN state makes every sample cost NaN: the guard falls back to the previous plan.
    U0 = jnp.full((8, 1), 0.25)
    u, state, info, _ = step(ctrl.init(U0), short_task.x0.at[1].set(jnp.nan), jax.random.PRNGKey(0))
    assert bool(info.fallback) and bool(info.guard) and bool(into_jax.mpc.guard_fired(info))
    assert bool(jnp.all(jnp.isfinite(u))) and float(u[0]) == pytest.approx(0.25)
    assert bool(jnp.all(jnp.isfinite(state.U)))


def _info(cls, **flags):
    """An info NamedTuple of ``cls`` with every field False (``ilqg``: None) but ``flags``."""
    fields = {name: jnp.zeros((), bool) for name in cls._fields}
    if "ilqg" in fields:
        fields["ilqg"] = None
    return cls(**fields | flags)


def test_guard_fired_reads_each_info_s_guard():
    """Each controller's info has a typed ``guard``; guard_fired reads it, no guessing."""
    yes = jnp.ones((), bool)
    cases = [
        (ILQGInfo, "nonfinite"),
        (GradShootInfo, "nonfinite"),
        (CEMInfo, "fallback"),
        (SamplerInfo, "fallback"),
    ]
    for cls, flag in cases:
        assert not bool(into_jax.mpc.guard_fired(_info(cls))), cls.__name__
        assert bool(into_jax.mpc.guard_fired(_info(cls, **{flag: yes}))), cls.__name__
    # InTO: iLQG's non-finite derivatives count too; MPPI has no iLQG (None).
    assert bool(_info(SamplerInfo, ilqg=_info(ILQGInfo, nonfinite=yes)).guard)
    assert not bool(_info(SamplerInfo, ilqg=_info(ILQGInfo)).guard)
    assert not bool(_info(SamplerInfo, ilqg=None).guard)
    with pytest.raises(TypeError, match="must have a boolean `guard`"):
        into_jax.mpc.guard_fired(None)


def test_shift_plan():
    U = jnp.arange(6.0).reshape(3, 2)
    np.testing.assert_array_equal(into_jax.shift_plan(U), [[2, 3], [4, 5], [0, 0]])
