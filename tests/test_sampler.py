"""Importance weights of the combined sampler against closed forms (DESIGN.md)."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from into_jax import sampler

K, T, NU = 64, 5, 2


@pytest.fixture(scope="module")
def draws():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(NU, NU))
    sigma = A @ A.T + 0.5 * np.eye(NU)
    U_m = rng.normal(size=(T, NU))
    V = U_m + rng.normal(size=(K, T, NU)) @ np.linalg.cholesky(sigma).T
    S = rng.uniform(0, 5, size=K)
    P_c = np.stack([(lambda B: B @ B.T + np.eye(NU))(rng.normal(size=(NU, NU))) for _ in range(T)])
    u_c = rng.normal(size=(T, NU))
    return dict(sigma=sigma, U_m=U_m, V=V, S=S, P_c=P_c, u_c=u_c)


def _weights(log_w):
    return np.asarray(sampler.normalize(jnp.asarray(log_w))[0])


def test_k0_equals_williams_mppi_weights_x64(draws):
    d, lam = draws, 0.7
    with jax.enable_x64(True):
        lw = jax.jit(sampler.log_weights, static_argnums=())(
            d["S"], d["V"], d["U_m"], np.linalg.inv(d["sigma"]), lam, 0.0, d["u_c"], d["P_c"]
        )
        w = _weights(lw)
    # Williams et al. 2017: S~ = S + lambda sum_t U_t' Sigma^-1 eps_t, w = softmax(-S~/lambda).
    eps = d["V"] - d["U_m"]
    S_tilde = d["S"] + lam * np.einsum("ti,ij,ktj->k", d["U_m"], np.linalg.inv(d["sigma"]), eps)
    ref = np.exp(-(S_tilde - S_tilde.min()) / lam)
    np.testing.assert_allclose(w, ref / ref.sum(), rtol=1e-12, atol=1e-15)


def test_k1_with_matching_c_reduces_to_cost_softmax_x64(draws):
    d, lam = draws, 0.3
    prec = np.linalg.inv(d["sigma"])
    with jax.enable_x64(True):
        lw = sampler.log_weights(
            d["S"], d["V"], d["U_m"], prec, lam, 1.0, d["U_m"], np.broadcast_to(prec, (T, NU, NU))
        )
        w = _weights(lw)
    ref = np.exp(-(d["S"] - d["S"].min()) / lam)
    np.testing.assert_allclose(w, ref / ref.sum(), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("k", [0.0, 0.5, 1.0])
def test_constant_added_to_cost_changes_nothing(draws, k):
    d = draws
    prec = np.linalg.inv(d["sigma"])
    with jax.enable_x64(True):
        args = (d["V"], d["U_m"], prec, 0.2, k, d["u_c"], d["P_c"])
        w0 = _weights(sampler.log_weights(d["S"], *args))
        w1 = _weights(sampler.log_weights(d["S"] + 1e4, *args))
    np.testing.assert_allclose(w0, w1, rtol=1e-9, atol=1e-15)


def test_normalize_is_stable_and_excludes_nonfinite():
    w, valid = sampler.normalize(jnp.array([-1e3, -1e3 + 1.0, jnp.nan, -jnp.inf]))
    assert bool(valid)
    np.testing.assert_allclose(w, [1 / (1 + np.e), np.e / (1 + np.e), 0, 0], rtol=1e-6)
    w, valid = sampler.normalize(jnp.array([jnp.nan, jnp.nan]))
    assert not bool(valid) and bool(jnp.all(jnp.isfinite(w)))
    assert float(sampler.effective_sample_size(jnp.full(8, 1 / 8))) == pytest.approx(8.0)
    assert float(sampler.effective_sample_size(jnp.eye(8)[0])) == pytest.approx(1.0)


def test_weigh_shapes():
    """``weigh`` takes ``S [K]``, ``V [K, T, nu]``, ``U_m [T, nu]`` (chex-checked)."""
    K, T, nu = 5, 3, 2
    V = jax.random.normal(jax.random.PRNGKey(0), (K, T, nu))
    S, U_m, noise = (
        jnp.arange(K, dtype=jnp.float32),
        jnp.zeros((T, nu)),
        sampler.make_noise(0.5, nu),
    )
    out = sampler.weigh(S, V, U_m, noise, 1.0)
    chex.assert_shape(out.U, (T, nu))
    chex.assert_shape([out.weights, out.log_weights, out.costs], (K,))
    chex.assert_type([out.U, out.weights], jnp.float32)
    with pytest.raises(AssertionError):
        sampler.weigh(S[:-1], V, U_m, noise, 1.0)  # one cost short
    with pytest.raises(AssertionError):
        sampler.weigh(S, V, U_m[:-1], noise, 1.0)  # the mean of another horizon


@pytest.mark.parametrize("k", [0.0, 0.5, 1.0])
def test_weighted_mean_converges_to_gaussian_target_x64(k):
    """Quadratic S: the target p^(1-k) c^k exp(-S/lambda) is Gaussian per step with
    precision P* = (1-k) Sigma^-1 + k P_c + 2W/lambda and
    mean mu* = P*^-1 (k P_c u_c + 2 W a / lambda)."""
    rng = np.random.default_rng(1)
    n, t, nu, lam = 400_000, 3, 2, 2.0
    sigma = np.array([[0.5, 0.1], [0.1, 0.3]])
    prec = np.linalg.inv(sigma)
    W = np.array([[0.4, 0.05], [0.05, 0.2]])
    a = rng.normal(size=(t, nu))
    u_c = rng.normal(size=(t, nu)) * 0.5
    P_c = np.stack([np.diag([2.0, 3.0]) + 0.2 * i * np.eye(nu) for i in range(t)])
    U_m = 0.5 * (a + u_c)  # a proposal near the target, as in practice
    V = U_m + rng.normal(size=(n, t, nu)) @ np.linalg.cholesky(sigma).T
    S = np.einsum("nti,ij,ntj->n", V - a, W, V - a)
    with jax.enable_x64(True):
        lw = jax.jit(sampler.log_weights)(S, V, U_m, prec, lam, k, u_c, P_c)
        w, valid = sampler.normalize(lw)
        w = np.asarray(w)
    assert bool(valid)
    mean = np.einsum("n,nti->ti", w, V)
    for s in range(t):
        P_star = (1 - k) * prec + k * P_c[s] + 2 * W / lam
        mu_star = np.linalg.solve(P_star, k * P_c[s] @ u_c[s] + 2 * W @ a[s] / lam)
        # Standard error of a self-normalised IS mean: sqrt(sum w^2 (v - mean)^2).
        se = np.sqrt(np.sum(w[:, None] ** 2 * (V[:, s] - mean[s]) ** 2, axis=0))
        assert np.all(np.abs(mean[s] - mu_star) < 4 * se + 1e-12), (s, mean[s], mu_star, se)
        assert np.all(se < 0.02)  # the check has power: errors of 0.08 would fail it


@pytest.mark.parametrize(
    "value, match",
    [
        (-0.1, "positive definite"),
        ([[1.0, 2.0], [2.0, 1.0]], "positive definite"),
        ([[1.0, 0.5], [0.0, 1.0]], "symmetric"),
        ([1.0, 2.0, 3.0], "expected a scalar"),
    ],
)
def test_noise_sigma_validation(value, match):
    with pytest.raises(ValueError, match=match):
        sampler.make_noise(value, 2)
