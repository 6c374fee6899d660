"""Samples from C under iLQG's feedback policy (``proposal_feedback=True``, the default).

A sample from ``C`` follows ``u_t = U_t + e_t + k_t + K_t (x_t - X_t)`` with
``e_t ~ N(0, beta Quu_t^-1)`` and rolls out in iLQG's line-search batch; its density
under the sampling scheme is ``prod_t N(v_t; m_t(x_t), beta Quu_t^-1)`` along its own
states (docs/DESIGN.md, "The mixture proposal"). The point mass of ``linear_models``
has linear dynamics and unlimited controls, so nothing is clipped and the target of
the weights is Gaussian in closed form.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit
from linear_models import point_mass_goal_task

from into_jax import ilqg, sampler, weights
from into_jax.controller import PlanState
from into_jax.rollout import rollout
from into_jax.sampling import C_ALPHA, sampler_controller

T = 5
GOAL = jnp.array([0.5, -0.3, 0.0, 0.0])
X0 = jnp.array([0.1, 0.0, 0.2, -0.1])
SETTINGS = dict(lambda_=2.0, beta=0.5, k=0.7, noise_sigma=0.3, proposal_share=0.5)


@pytest.fixture(scope="module")
def task():
    return point_mass_goal_task(T, GOAL)


@pytest.fixture(scope="module")
def small_step(task):
    """One step of 8 samples (2 candidates, 3 from q, 3 from C), merged and not."""
    key = jax.random.PRNGKey(3)
    U0 = 0.2 * jnp.ones((T, 2))

    def both():
        return [
            sampler_controller(
                task, num_samples=8, candidates=True, merge_rollouts=merge, **SETTINGS
            ).explain(PlanState(U0), X0, key)
            for merge in (True, False)
        ]

    return key, fast_jit(both)()


def test_c_samples_follow_the_policy_with_the_drawn_noise(task, small_step):
    key, (s, _) = small_step
    kinds = sampler.sample_kinds(8, candidates=True, ilqg_candidate=True, num_from_c=3)
    c = np.flatnonzero(np.asarray(kinds) == sampler.KIND_C)
    assert c.tolist() == [5, 6, 7] and float(s.share) == pytest.approx(0.5)
    assert bool(s.proposal.valid) and bool(s.info.mixture_used)
    # The residual of each C sample against the policy along its own states is the
    # noise drawn for it: sqrt(beta) L^-T z, z the first draws of fold_in(key, 1).
    policy = s.ilqg.policy
    resid = np.asarray(s.V[c] - ilqg.policy_controls(policy, s.X[c], C_ALPHA))
    L = np.linalg.cholesky(np.asarray(s.hessian_c, np.float64))
    z = np.asarray(jax.random.normal(jax.random.fold_in(key, 1), (8, T, 2)))[:3]
    want = np.sqrt(SETTINGS["beta"]) * np.linalg.solve(
        np.swapaxes(L, -1, -2)[None], z[..., None]
    ).squeeze(-1)
    np.testing.assert_allclose(resid, want, rtol=1e-4, atol=1e-5)
    # Their states are the open-loop rollouts of the controls they applied.
    for i in c:
        np.testing.assert_allclose(s.X[i], rollout(task, X0, s.V[i]).X, rtol=1e-5, atol=1e-6)
    # The weights read C's mean along every sample's own states (candidates and q too).
    np.testing.assert_allclose(
        s.proposal.mean, ilqg.policy_controls(policy, s.X, C_ALPHA), rtol=1e-6, atol=1e-6
    )
    # The feedback matters here: C's mean moves with the state (else the check is empty).
    spread = np.ptp(np.asarray(s.proposal.mean), axis=0)
    assert float(np.max(spread)) > 1e-2


def test_merged_and_separate_rollouts_give_the_same_step(small_step):
    """In the line search's batch (merged) or rolled out after iLQG from its policy
    (``merge_rollouts=False``): the same samples, states and weights."""
    _, (merged, separate) = small_step
    np.testing.assert_allclose(merged.V, separate.V, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(merged.X, separate.X, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(merged.weights, separate.weights, rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(merged.plan, separate.plan, rtol=1e-5, atol=1e-6)


def test_feedback_density_ratio_in_closed_form_x64():
    """Per-sample means ``[K, T, nu]``: log C - log q per sample, as written out."""
    rng = np.random.default_rng(0)
    K, n, nu = 4, 3, 2
    V, means = rng.normal(size=(K, n, nu)), rng.normal(size=(K, n, nu))
    U_m = rng.normal(size=(n, nu))
    H = np.stack([np.array([[3.0, 0.5], [0.5, 2.0]]) + t * np.eye(2) for t in range(n)])
    beta, sig = 0.7, 0.4
    with jax.enable_x64(True):
        prop = sampler.ilqg_proposal(jnp.asarray(means[0]), jnp.asarray(H), beta)
        prop = prop._replace(mean=jnp.asarray(means))
        r = sampler.log_density_ratio(jnp.asarray(V), jnp.asarray(U_m), jnp.eye(nu) / sig, prop)
    ref = np.zeros(K)
    for i in range(K):
        for t in range(n):
            d_c, d_q = V[i, t] - means[i, t], V[i, t] - U_m[t]
            ref[i] += -0.5 * d_c @ (H[t] / beta) @ d_c + 0.5 * np.log(np.linalg.det(H[t] / beta))
            ref[i] += 0.5 * d_q @ d_q / sig - 0.5 * nu * np.log(1 / sig)
    np.testing.assert_allclose(r, ref, rtol=1e-12, atol=1e-12)


def test_weights_estimate_the_gaussian_target_mean_x64(task):
    """The mixture of q and the feedback C, weighted with C's density along each
    sample's own states, estimates the mean of the target ``p^(1-k) c^k
    exp(-S/lambda)`` (Gaussian: S is quadratic in V here); weighted with the open-loop
    density ``N(u_iLQG, beta Quu^-1)`` the same samples are far off."""
    K, k = 100_000, SETTINGS["k"]
    U0 = 0.2 * jnp.ones((T, 2))
    with jax.enable_x64(True):
        ctrl = sampler_controller(task, num_samples=K, **SETTINGS)
        x0, U0 = X0.astype(jnp.float64), U0.astype(jnp.float64)
        s = jax.jit(ctrl.explain)(PlanState(U0), x0, jax.random.PRNGKey(11))

        def S(V):  # the inference cost of one plan [T, nu]
            return rollout(task, x0, V.reshape(T, 2)).inference_cost

        zero = jnp.zeros(T * 2)
        H_S, g_S = jax.hessian(S)(zero), jax.grad(S)(zero)
        open_loop = s.proposal._replace(mean=s.ilqg.U)
        args = (
            s.costs,
            s.V,
            s.U_m,
            s.noise_precision,
            s.lambda_,
            s.k,
            s.ilqg.U,
            s.hessian_c / s.beta,
        )
        w_open = weights.normalize(sampler.log_weights(*args, proposal=open_loop, share=s.share))[0]
        w_q = weights.normalize(sampler.log_weights(*args))[0]  # as if all came from q
    assert bool(s.info.mixture_used) and float(s.k) == k
    V, w = np.asarray(s.V), np.asarray(s.weights)
    # The target's precision and mean over the flattened plan (T * nu).
    P_c = np.asarray(s.hessian_c) / float(s.beta)
    prior = np.zeros((T * 2, T * 2))
    lin = np.zeros(T * 2)
    for t in range(T):
        blk = slice(2 * t, 2 * t + 2)
        prior[blk, blk] = (1 - k) * np.asarray(s.noise_precision) + k * P_c[t]
        lin[blk] = k * P_c[t] @ np.asarray(s.ilqg.U)[t]
    lam = float(s.lambda_)
    mu = np.linalg.solve(np.asarray(H_S) / lam + prior, lin - np.asarray(g_S) / lam).reshape(T, 2)

    def estimate(w):
        m = np.einsum("n,nti->ti", w, V)
        return m, np.sqrt(np.einsum("n,nti->ti", w**2, (V - m) ** 2))

    m, se = estimate(w)
    assert np.all(np.abs(m - mu) < 5 * se), (m, mu, se)
    assert np.all(se < 0.01)  # the check has power
    # Power: weighted as if all came from q, the same samples are far off, and with the
    # open-loop density of C (its mean u_iLQG, not the policy's along each sample's
    # states) they are off too.
    m_q, se_q = estimate(np.asarray(w_q))
    assert np.max(np.abs(m_q - mu) / se_q) > 20
    m_open, se_open = estimate(np.asarray(w_open))
    z2 = float(np.sum(((m - mu) / se) ** 2))
    z2_open = float(np.sum(((m_open - mu) / se_open) ** 2))
    # Ten entries: about 10 for an unbiased estimate (chi-square's 99.9 % point: 29.6).
    assert z2 < 29.6 and z2_open > 60, (z2, z2_open)
