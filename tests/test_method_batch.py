"""Several methods as traced variants of one sampler program (``batch_forms``).

On a small linear model (a point mass, horizon 6, 8 control steps, 2 seeds), every
method that is a configuration of :func:`into_jax.sampling.sampler_controller` runs
once in its own compiled episode program and once as a variant of ONE program that
``vmap``s the sampler over the variants' traced settings (sample counts padded). The
batched episodes must be each method's own episodes, to float rounding. The default
tier checks four methods that exercise every traced switch (``use_ilqg``,
``candidates``, ``greedy``, ``plan_from_ilqg``, ``num_active``); the slow tier all of
them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit
from linear_models import point_mass_goal_task

import into_jax
from into_jax import methods, sampling

T = 6
STEPS = 8
SEEDS = [0, 1]
GOAL = jnp.array([0.5, -0.3, 0.0, 0.0])

# (label, method, hyperparameters); sample counts differ on purpose (padding).
VARIANTS = [
    (
        "into[proposal_share=0]",
        "into",
        # The paper's weights, named: on this task (no settings) the rules' are beneath.
        dict(num_samples=6, lambda_=1.0, beta=0.5, candidates=True, proposal_share=0.0)
        | dict(temperature="raw", beta_rule="fixed"),
    ),
    ("mppi", "mppi", dict(num_samples=8, lambda_=1.0)),
    ("ilqg", "ilqg", dict()),
    ("ps[use_ilqg]", "ps", dict(num_samples=5, use_ilqg=True)),
]
MORE = [
    ("into[paper]", "into", dict(preset="paper", num_samples=6, lambda_=1.0, beta=0.5, k=0.7)),
    ("naive", "naive", dict(num_samples=8, lambda_=1.0)),
    ("ps", "ps", dict(num_samples=8)),
    ("mppi[candidates]", "mppi", dict(num_samples=6, lambda_=1.0, candidates=True)),
    ("into[k=0]", "into", dict(num_samples=6, lambda_=1.0, beta=0.5, k=0.0, candidates=True)),
]


@pytest.fixture(scope="module")
def task():
    return point_mass_goal_task(T, GOAL, episode_steps=STEPS)


def _inputs(task):
    x0s, keys = into_jax.mpc.seed_inputs(task, SEEDS)
    # Start away from the goal, each seed elsewhere.
    return x0s + jnp.array([[0.2, 0.1, 0.0, 0.0], [-0.1, 0.3, 0.0, 0.0]]), keys


def _form(task, method, hp):
    """The form of the controller ``make_controller(method, task, **hp)`` builds (its
    default preset included)."""
    params = methods.hyperparameters(method, task, **hp)
    return methods.sampler_form(method, methods.factory_arguments(method, params))


def _own(task, method, hp):
    controller = methods.make_controller(method, task, **hp)
    x0s, keys = _inputs(task)
    return fast_jit(lambda x0s, keys: into_jax.run_episodes(task, controller, x0s, keys))(x0s, keys)


def _batched(task, variants):
    static, columns = sampling.batch_forms([_form(task, m, hp) for _, m, hp in variants])
    traces = []

    def program(cols, x0s, keys):
        traces.append(1)  # runs once per trace, not per call
        return jax.vmap(
            lambda row: into_jax.run_episodes(
                task, sampling.sampler_controller(task, **static, **row), x0s, keys
            )
        )(cols)

    fn = fast_jit(program)
    x0s, keys = _inputs(task)
    cols = {k: jnp.asarray(v) for k, v in columns.items()}
    return fn, cols, (x0s, keys), traces


def _assert_same_episodes(own, batched, label):
    np.testing.assert_allclose(batched.total_cost, own.total_cost, rtol=1e-5, err_msg=label)
    np.testing.assert_array_equal(batched.steps, own.steps, err_msg=label)
    np.testing.assert_array_equal(batched.success, own.success, err_msg=label)
    np.testing.assert_array_equal(batched.guard_steps, own.guard_steps, err_msg=label)
    np.testing.assert_allclose(batched.U, own.U, rtol=1e-4, atol=1e-6, err_msg=label)
    np.testing.assert_allclose(
        batched.diagnostics.ess, own.diagnostics.ess, rtol=1e-4, equal_nan=True, err_msg=label
    )
    np.testing.assert_array_equal(
        batched.nominal_reused_steps, own.nominal_reused_steps, err_msg=label
    )


def _check(task, variants):
    fn, cols, args, traces = _batched(task, variants)
    out = fn(cols, *args)
    for v, (label, method, hp) in enumerate(variants):
        own = _own(task, method, hp)
        _assert_same_episodes(own, jax.tree.map(lambda a, v=v: a[v], out), label)
    # The variants differ (a mix-up of rows would show): at least the samplers without
    # iLQG from those with it (on this linear-quadratic model iLQG's plan is optimal,
    # and InTO and iLQG + best-of-K pick it).
    costs = {
        label: tuple(np.round(np.asarray(out.total_cost[v]), 6))
        for v, (label, _, _) in enumerate(variants)
    }
    if "mppi" in costs:
        assert costs["mppi"] != costs["ilqg"], costs
    else:
        assert len(set(costs.values())) > 1, costs
    return fn, cols, args, traces


def test_four_methods_in_one_program_match_their_own_programs(task):
    fn, cols, args, traces = _check(task, VARIANTS)
    assert traces == [1]
    # Other values of the same settings reuse the program: no new trace.
    cols2 = dict(cols, beta=cols["beta"] * 2.0)
    jax.block_until_ready(fn(cols2, *args))
    assert traces == [1] and fn._cache_size() == 1


# The options beyond the paper that change the weights or the proposal, traced.
BLENDS = [
    (
        "into[proposal_share=0]",
        "into",
        # The paper's weights, named: on this task (no settings) the rules' are beneath.
        dict(num_samples=6, lambda_=1.0, beta=0.5, candidates=True, proposal_share=0.0)
        | dict(temperature="raw", beta_rule="fixed"),
    ),
    (
        "into[normalized,ratio]",
        "into",
        dict(num_samples=6, lambda_=0.5, beta=0.5, temperature="normalized", beta_rule="ratio"),
    ),
    ("into[mixture]", "into", dict(num_samples=8, lambda_=1.0, beta=0.5, proposal_share=0.5)),
    ("into[polish]", "into", dict(num_samples=6, lambda_=1.0, beta=0.5, polish=True)),
]


def test_the_weights_options_in_one_program_match_their_own_programs(task):
    _, cols, _, _ = _check(task, BLENDS)
    assert {"temperature", "beta_rule", "proposal_share", "polish"} <= set(cols)


@pytest.mark.slow  # nine own programs and one batched (minutes on CI)
def test_every_sampler_method_in_one_program_matches_its_own_program(task):
    _check(task, VARIANTS + MORE)


def test_batch_forms_refuses_settings_that_cannot_be_traced(task):
    a = _form(task, "mppi", dict(num_samples=4, lambda_=1.0))
    with pytest.raises(ValueError, match="mixing"):
        sampling.batch_forms([a, dict(a, mixing="agreement")])
    with pytest.raises(ValueError, match="ess_target"):  # None (a fixed lambda) vs a target
        sampling.batch_forms([a, dict(a, ess_target=0.5)])
    with pytest.raises(ValueError, match="noise_sigma"):
        sampling.batch_forms([a, dict(a, noise_sigma=np.array([0.1, 0.2]))])
    with pytest.raises(ValueError, match="forms"):
        sampling.batch_forms([])
    with pytest.raises(TypeError, match="lamda"):
        sampling.complete_form(dict(a, lamda=1.0))


def test_every_sampler_method_has_a_form_and_the_others_none():
    for method in methods.names():
        form = methods.sampler_form(method, methods.factory_arguments(method, _HP[method]))
        assert (form is None) == (method in ("cem", "gradshoot")), method
        if form is not None:
            sampling.complete_form(form)  # every key is one of sampler_controller's


_HP = {
    "into": dict(num_samples=4, lambda_=1.0, beta=1.0),
    "mppi": dict(num_samples=4, lambda_=1.0),
    "naive": dict(num_samples=4, lambda_=1.0),
    "ilqg": dict(),
    "into-adaptive": dict(num_samples=4, beta=1.0),
    "ps": dict(num_samples=4),
    "cem": dict(num_samples=4, num_elites=2),
    "gradshoot": dict(),
}
