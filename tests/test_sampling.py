"""The sampler core (``into_jax.sampling``): hyperparameters as traced inputs, the
zero-noise candidates, the merged rollouts and the traced ``covariance``.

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


@pytest.mark.slow  # three compiles, about a minute: keeps CI's default tier under 15 min
def test_traced_covariance_equals_the_static_one():
    task = point_mass_goal_task(T, GOAL)
    key = jax.random.PRNGKey(7)

    def explain(covariance):
        c = into(task, num_samples=8, lambda_=2.0, beta=0.5, k=0.7, covariance=covariance)
        return c.explain(PlanState(U0), X, key)

    static = fast_jit(lambda: [explain(c) for c in ("quu", "schur")])()
    traced = fast_jit(jax.vmap(explain))(jnp.asarray([False, True]))
    # The two forms differ here (else the test would not tell them apart).
    assert not np.allclose(static[0].hessian_c, static[1].hessian_c, rtol=1e-3)
    for i in range(2):
        s, t = static[i], jax.tree.map(lambda a, i=i: a[i], traced)
        np.testing.assert_allclose(t.hessian_c, s.hessian_c, rtol=1e-6, atol=1e-7)
        assert bool(t.ilqg_valid) == bool(s.ilqg_valid)
        np.testing.assert_allclose(t.weights, s.weights, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(t.plan, s.plan, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="covariance"):
        into(task, num_samples=8, lambda_=2.0, beta=0.5, covariance="bogus")
