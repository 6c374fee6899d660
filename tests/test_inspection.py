"""``inspect_step`` reproduces ``controller.step``; ``reweight`` is ``log_weights``."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit
from linear_models import point_mass_goal_task

import into_jax
from into_jax import sampler

T = 6
# The raw temperature named: reweight recomputes with it, and on this task (no settings)
# the rules' normalised temperature would lie beneath.
SETTINGS = {
    "into": dict(num_samples=16, lambda_=2.0, beta=0.5, k=0.7, noise_sigma=0.3, temperature="raw"),
    "mppi": dict(num_samples=16, lambda_=2.0, noise_sigma=0.3, temperature="raw"),
}


@pytest.fixture(scope="module")
def task():
    return point_mass_goal_task(T, [0.5, -0.3, 0.0, 0.0])


@pytest.fixture(scope="module", params=list(SETTINGS))
def step_pair(request, task):
    method = request.param
    kw = SETTINGS[method]
    ctrl = into_jax.make_controller(method, task, **kw)
    U = 0.2 * jnp.ones((T, 2))
    x = jnp.array([0.1, 0.0, 0.2, -0.1])
    key = jax.random.PRNGKey(3)
    u, state, info = fast_jit(ctrl.step)(into_jax.PlanState(U), x, key)
    s = fast_jit(lambda x, U, key: into_jax.inspect_step(task, x, key, U, method, **kw))(x, U, key)
    return method, (u, state, info), s


def test_inspect_step_reproduces_controller_step(step_pair):
    method, (u, state, info), s = step_pair
    np.testing.assert_allclose(s.weights, info.weights, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(s.costs, info.sample_costs, rtol=1e-5)
    np.testing.assert_allclose(s.ess, info.ess, rtol=1e-5)
    np.testing.assert_allclose(s.u, u, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(s.next_U, state.U, rtol=1e-5, atol=1e-6)
    assert s.V.shape == (16, T, 2) and s.X.shape == (16, T + 1, 4)
    np.testing.assert_allclose(s.U, jnp.einsum("k,ktu->tu", s.weights, s.V), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(jnp.sum(s.weights)), 1.0, rtol=1e-5)
    if method == "into":
        assert s.ilqg is not None and bool(s.ilqg_valid) and bool(info.ilqg_used)
        assert float(s.k) == pytest.approx(0.7) and float(s.beta) == pytest.approx(0.5)
        np.testing.assert_allclose(s.U_m, s.U_prev)  # sample_around="previous"
    else:
        assert s.ilqg is None and float(s.k) == 0.0


def test_reweight_defaults_give_the_steps_weights(step_pair):
    _, _, s = step_pair
    r = into_jax.reweight(s)
    np.testing.assert_allclose(r.weights, s.weights, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(r.U, s.U, rtol=1e-5, atol=1e-6)


def test_reweight_is_log_weights_of_the_same_samples(step_pair):
    method, _, s = step_pair
    lam = 50.0
    if method == "into":
        r = into_jax.reweight(s, lambda_=lam, k=0.3, beta=2.0)
        # The recommended InTO draws half its noisy samples from C: the same
        # mixture correction, at the beta the samples were drawn with.
        assert s.proposal is not None and float(s.share) > 0
        ref = sampler.log_weights(
            s.costs,
            s.V,
            s.U_m,
            s.noise_precision,
            lam,
            0.3,
            s.ilqg.U,
            s.hessian_c / 2.0,
            proposal=s.proposal,
            share=s.share,
        )
    else:
        r = into_jax.reweight(s, lambda_=lam)
        ref = sampler.log_weights(s.costs, s.V, s.U_m, s.noise_precision, lam)
        with pytest.raises(ValueError, match="needs iLQG"):
            into_jax.reweight(s, k=0.5)
    w_ref = np.exp(ref - ref.max())
    np.testing.assert_allclose(r.weights, w_ref / w_ref.sum(), rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(r.ess, 1.0 / np.sum(np.asarray(r.weights) ** 2), rtol=1e-5)
    # At a temperature far above the cost spread only the Gaussian terms are left:
    # the weights of the same samples with equal costs.
    hot = into_jax.reweight(s, lambda_=1e9)
    flat = into_jax.reweight(s._replace(costs=jnp.zeros_like(s.costs)), lambda_=lam)
    np.testing.assert_allclose(hot.weights, flat.weights, rtol=1e-4, atol=1e-7)
    assert not np.allclose(hot.weights, r.weights, atol=1e-3)  # the costs mattered at lam


def test_inspect_step_rejects_methods_without_samples(task):
    with pytest.raises(ValueError, match="samples nothing"):
        into_jax.inspect_step(task, task.x0, jax.random.PRNGKey(0), None, "ilqg")
    with pytest.raises(TypeError, match="naive: unexpected hyperparameter 'k'"):
        into_jax.inspect_step(
            task, task.x0, jax.random.PRNGKey(0), None, "naive", num_samples=4, lambda_=1.0, k=0.5
        )
    with pytest.raises(ValueError, match="lambda_"):
        into_jax.inspect_step(
            task, task.x0, jax.random.PRNGKey(0), None, "mppi", num_samples=4, lambda_=-1.0
        )
