"""Hyperparameters as traced inputs, the zero-noise candidates, and the weight diagnostics.

One cheap point-mass task (linear dynamics, no contacts) and a horizon of 6, so the
few programs compiled here stay small.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit
from linear_models import point_mass_goal_task

import into_jax
from into_jax import sampler, weights
from into_jax.controller import PlanState
from into_jax.into import into
from into_jax.rollout import rollout

T = 6
GOAL = jnp.array([0.5, -0.3, 0.0, 0.0])
BASE = dict(num_samples=8, lambda_=2.0, beta=0.5, k=0.7, noise_sigma=0.3)


@pytest.fixture(scope="module")
def task():
    return point_mass_goal_task(T, GOAL)


X = jnp.array([0.1, 0.0, 0.2, -0.1])
U0 = 0.2 * jnp.ones((T, 2))

# Three settings of the traced hyperparameters (one row each).
SWEEP = dict(
    lambda_=jnp.array([2.0, 0.05, 30.0]),
    k=jnp.array([0.7, 0.0, 1.0]),
    beta=jnp.array([0.5, 2.0, 0.1]),
    noise_sigma=jnp.array([0.3, 0.05, 1.0]),
    sample_around=jnp.array([False, True, True]),
    candidates=jnp.array([False, True, False]),
)


def _row(i):
    return {
        "lambda_": float(SWEEP["lambda_"][i]),
        "k": float(SWEEP["k"][i]),
        "beta": float(SWEEP["beta"][i]),
        "noise_sigma": float(SWEEP["noise_sigma"][i]),
        "sample_around": "ilqg" if bool(SWEEP["sample_around"][i]) else "previous",
        "candidates": bool(SWEEP["candidates"][i]),
    }


TRACES = {"n": 0}


@pytest.fixture(scope="module")
def traced_step(task):
    def step(hp, x, U, key):
        TRACES["n"] += 1  # runs once per trace, not per call
        controller = into(task, num_samples=BASE["num_samples"], **hp)
        return controller.step(PlanState(U), x, key)

    return fast_jit(step)


@pytest.fixture(scope="module")
def swept(traced_step):
    key = jax.random.PRNGKey(3)
    rows = [jax.tree.map(lambda a, i=i: a[i], SWEEP) for i in range(3)]
    out = [traced_step(r, X, U0, key) for r in rows]
    return rows, out


def test_traced_hyperparameters_equal_constant_ones(task, swept):
    _, out = swept
    key = jax.random.PRNGKey(3)
    for i in range(3):
        controller = into(task, num_samples=BASE["num_samples"], **_row(i))
        u, state, info = fast_jit(controller.step)(PlanState(U0), X, key)
        u_t, state_t, info_t = out[i]
        np.testing.assert_allclose(u_t, u, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(state_t.U, state.U, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(info_t.weights, info.weights, rtol=1e-4, atol=1e-7)
        np.testing.assert_allclose(info_t.sample_costs, info.sample_costs, rtol=1e-5)


def test_changing_a_traced_hyperparameter_does_not_retrace(swept, traced_step):
    # Three rows of different values were run through one jitted function: one trace.
    assert TRACES["n"] == 1
    traced_step(jax.tree.map(lambda a: a[0], SWEEP), X, U0, jax.random.PRNGKey(4))
    assert TRACES["n"] == 1


def test_a_sweep_in_one_program_equals_separate_runs(task, swept):
    _, out = swept
    key = jax.random.PRNGKey(3)

    def step(hp):
        controller = into(task, num_samples=BASE["num_samples"], **hp)
        return controller.step(PlanState(U0), X, key)

    u, state, info = fast_jit(jax.vmap(step))(SWEEP)
    for i in range(3):
        np.testing.assert_allclose(u[i], out[i][0], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(state.U[i], out[i][1].U, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(info.ess[i], out[i][2].ess, rtol=1e-4)


def test_concrete_hyperparameters_are_still_checked(task):
    with pytest.raises(ValueError, match="lambda_"):
        into(task, num_samples=4, lambda_=-1.0, beta=1.0)
    with pytest.raises(ValueError, match="k: must be in"):
        into(task, num_samples=4, lambda_=1.0, beta=1.0, k=1.5)
    with pytest.raises(ValueError, match="num_samples: with candidates=True"):
        into(task, num_samples=2, lambda_=1.0, beta=1.0, candidates=True)
    with pytest.raises(TypeError, match="candidates"):
        into(task, num_samples=4, lambda_=1.0, beta=1.0, candidates="yes")
    with pytest.raises(ValueError, match="traced noise_sigma must be a scalar"):
        jax.jit(
            lambda s: into(task, num_samples=4, lambda_=1.0, beta=1.0, noise_sigma=s).step(
                PlanState(U0), X, jax.random.PRNGKey(0)
            )[0]
        )(jnp.ones(2))


def test_candidates_bound_the_plan_cost_under_bad_noise(task):
    """With huge noise and a cold temperature the plan is never worse on S than the
    cheaper of the previous plan and u_iLQG (the candidates), for every seed."""
    controller = into(
        task, num_samples=4, lambda_=1e-4, beta=1.0, k=1.0, noise_sigma=25.0, candidates=True
    )

    def one(key):
        s = controller.explain(PlanState(U0), X, key)
        plan_cost = rollout(task, X, s.plan).inference_cost
        return plan_cost, s.costs, s.V, s.ilqg.U

    keys = jax.random.split(jax.random.PRNGKey(0), 8)
    plan_cost, costs, V, u_ilqg = fast_jit(jax.vmap(one))(keys)
    np.testing.assert_allclose(V[:, 0], np.broadcast_to(U0, V[:, 0].shape), rtol=0, atol=0)
    np.testing.assert_allclose(V[:, 1], u_ilqg, rtol=0, atol=0)
    best_candidate = np.minimum(costs[:, 0], costs[:, 1])
    assert np.all(np.asarray(plan_cost) <= best_candidate * (1 + 1e-5))
    # The noisy samples themselves are far worse: the bound is not trivially met.
    assert np.all(np.asarray(costs[:, 2:]).min(axis=1) > best_candidate)


def test_diagnostics_in_closed_form():
    S = jnp.array([1.0, 3.0, 2.0])
    prior = jnp.array([0.0, 10.0, -1.0])
    lam = jnp.asarray(0.5)
    w, _ = weights.normalize(-S / lam + prior)
    d = sampler.diagnose(S, prior, lam, w)
    # log w = (-2, 4, -5): the prior makes sample 1 win though sample 0 is cheapest.
    assert not bool(d.greedy)
    np.testing.assert_allclose(d.cost_range, (3.0 - 1.0) / 0.5, rtol=1e-6)
    np.testing.assert_allclose(d.prior_range, 11.0, rtol=1e-6)
    np.testing.assert_allclose(d.max_weight, 1 / (1 + np.exp(-6) + np.exp(-9)), rtol=1e-6)
    # A cold temperature makes the cheapest win: greedy.
    w2, _ = weights.normalize(-S / 1e-3 + prior)
    assert bool(sampler.diagnose(S, prior, jnp.asarray(1e-3), w2).greedy)
    # Non-finite samples are left out of the spreads.
    S3 = jnp.array([1.0, jnp.inf, 2.0])
    w3, _ = weights.normalize(-S3 / lam + prior)
    np.testing.assert_allclose(sampler.diagnose(S3, prior, lam, w3).cost_range, 2.0, rtol=1e-6)


def test_episode_records_the_diagnostics(task):
    controller = into(task, **BASE)
    r = fast_jit(lambda key: into_jax.run_episode(task, controller, X, key, num_steps=4))(
        jax.random.PRNGKey(0)
    )
    d = r.diagnostics
    assert d.greedy.shape == (4,) and d.ess.shape == (4,)
    n = int(r.steps)
    assert np.all(np.isfinite(d.ess[:n])) and np.all(d.ess[:n] >= 1.0 - 1e-5)
    assert np.all(np.isfinite(d.cost_range[:n])) and np.all(d.prior_range[:n] >= 0)
    # iLQG reports no weights: NaN rows.
    ilqg = into_jax.make_controller("ilqg", task)
    r2 = fast_jit(lambda key: into_jax.run_episode(task, ilqg, X, key, num_steps=2))(
        jax.random.PRNGKey(0)
    )
    assert np.all(np.isnan(r2.diagnostics.ess)) and not np.any(r2.diagnostics.greedy)
    # iLQG's plan is its own rollout: the second step reuses it as its nominal.
    assert int(r2.nominal_reused_steps) == 1


@pytest.mark.parametrize("candidates", [False, True, "traced"])
def test_merged_rollouts_give_the_same_step(task, candidates):
    """Samples rolled out in iLQG's line-search batch (and the candidates taken from
    iLQG's own trajectories) give the step of separate rollouts, at a fixed key."""
    key = jax.random.PRNGKey(5)

    def both(flag):
        out = []
        for merge in (True, False):
            c = into_jax.sampling.sampler_controller(
                task,
                num_samples=BASE["num_samples"],
                lambda_=BASE["lambda_"],
                beta=BASE["beta"],
                k=BASE["k"],
                noise_sigma=BASE["noise_sigma"],
                candidates=flag,
                merge_rollouts=merge,
            )
            out.append(c.explain(PlanState(U0), X, key))
        return out

    if candidates == "traced":
        merged, separate = fast_jit(lambda f: both(f))(jnp.asarray(True))
    else:
        merged, separate = fast_jit(lambda: both(candidates))()
    # The noisy samples are the same draws, bit for bit; the candidate slots hold
    # u_iLQG, iLQG's output, held to iLQG's tolerance (the last line).
    noisy = 2 if candidates else 0
    np.testing.assert_allclose(merged.V[noisy:], separate.V[noisy:], rtol=0, atol=0)
    np.testing.assert_allclose(merged.V, separate.V, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(merged.X, separate.X, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(merged.costs, separate.costs, rtol=1e-5)
    np.testing.assert_allclose(merged.weights, separate.weights, rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(merged.plan, separate.plan, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(merged.ilqg.U, separate.ilqg.U, rtol=1e-6, atol=1e-6)
