"""Controller factories: input validation and shapes; the plan shift. (The MPC step's
NaN guard and retracing: ``tests/test_mpc.py``.)"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import into_jax
from into_jax import tasks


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


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(use_ilqg=False, k=0.5), r"use_ilqg: k > 0 needs iLQG"),
        (dict(use_ilqg=False, k=0.0, polish=True), r"use_ilqg: polish needs iLQG"),
        (dict(use_ilqg=False, k=0.0, proposal_share=0.5), r"use_ilqg: proposal_share > 0"),
        (dict(num_samples=2, candidates=True), r"num_samples: .* must be >= 3, got 2"),
        (dict(num_samples=4, num_active=2, candidates=True), r"num_active: .* >= 3, got 2"),
        (dict(num_samples=4, num_active=5), r"num_active: must be <= num_samples = 4"),
        (dict(beta_rule="ess"), r"beta_ess_target: beta_rule='ess' needs a target"),
        (dict(beta_rule="ratio", ess_target=0.5), r"beta_rule: 'ratio' needs a fixed lambda_"),
        (dict(temperature="hot"), r"temperature"),
        (dict(mixing="agreement", k=0.3, k_min=0.5), r"k_min: must be <= k \(k_max\) = 0.3"),
    ],
)
def test_sampler_settings_that_do_not_fit_together(short_task, kwargs, match):
    kw = {"num_samples": 6, "lambda_": 1.0, "beta": 0.5, **kwargs}
    with pytest.raises(ValueError, match=match):
        into_jax.sampling.sampler_controller(short_task, **kw)


def test_greedy_sampling_may_keep_only_its_candidates(short_task):
    # Predictive sampling needs no noisy sample beside the two candidates.
    into_jax.sampling.sampler_controller(
        short_task, num_samples=2, lambda_=1.0, candidates=True, greedy=True
    )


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


def test_shift_plan():
    U = jnp.arange(6.0).reshape(3, 2)
    np.testing.assert_array_equal(into_jax.shift_plan(U), [[2, 3], [4, 5], [0, 0]])
