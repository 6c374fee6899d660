"""The mixture proposal: samples from iLQG's C = N(u_c, beta Quu^-1) beside q = N(U_m, Sigma),
weighted against q_mix = (1-s) q + s C (defensive importance sampling; DESIGN.md)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from into_jax import sampler, weights


def _spd(rng, n, lo=1.0, hi=6.0):
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return Q @ np.diag(rng.uniform(lo, hi, n)) @ Q.T


@pytest.mark.parametrize("nu", [3, 5])  # 3: unrolled back substitution; 5: the library
def test_samples_from_c_have_covariance_beta_quu_inverse(nu):
    n, T, beta = 100_000, 3, 0.5
    rng = np.random.default_rng(nu)
    H = np.stack([_spd(rng, nu) for _ in range(T)])
    u_c = rng.normal(size=(T, nu))
    prop = sampler.ilqg_proposal(jnp.asarray(u_c, jnp.float32), jnp.asarray(H, jnp.float32), beta)
    assert bool(prop.valid)
    V = np.asarray(jax.jit(sampler.sample_ilqg, static_argnums=2)(jax.random.PRNGKey(0), prop, n))
    assert V.shape == (n, T, nu)
    for t in range(T):
        cov = beta * np.linalg.inv(H[t])
        x = V[:, t].astype(np.float64)
        # Standard errors of a Gaussian sample's mean and covariance entries.
        se_mean = np.sqrt(np.diag(cov) / n)
        se_cov = np.sqrt((cov**2 + np.outer(np.diag(cov), np.diag(cov))) / n)
        assert np.all(np.abs(x.mean(axis=0) - u_c[t]) < 5 * se_mean), t
        assert np.all(np.abs(np.cov(x.T) - cov) < 5 * se_cov), (t, np.cov(x.T), cov)
    # Power: the covariance is not Sigma-like (identity), nor Quu itself.
    assert np.max(np.abs(np.cov(V[:, 0].T.astype(np.float64)) - beta * np.eye(nu))) > 0.02


def _mixture_problem():
    """A linear-Gaussian target per step: S = (v - a)' W (v - a), so
    exp(-S/lambda) p^(1-k) c^k is Gaussian with precision
    P* = (1-k) Sigma^-1 + k Quu/beta + 2W/lambda and mean
    mu* = P*^-1 (k (Quu/beta) u_c + 2 W a / lambda)."""
    T, nu = 2, 2
    rng = np.random.default_rng(1)
    sigma = np.array([[0.5, 0.1], [0.1, 0.3]])
    W = np.array([[0.4, 0.05], [0.05, 0.2]])
    a = rng.normal(size=(T, nu))
    u_c = 0.5 * rng.normal(size=(T, nu)) + 1.0
    H = np.stack([np.array([[4.0, 1.0], [1.0, 3.0]]) + t * np.eye(nu) for t in range(T)])
    U_m = 0.5 * (a + u_c) - 0.5  # a proposal q off the target, as C is not
    return dict(T=T, nu=nu, sigma=sigma, W=W, a=a, u_c=u_c, H=H, U_m=U_m, beta=0.5, lam=2.0)


def _target_mean(d, k):
    prec, P_c = np.linalg.inv(d["sigma"]), d["H"] / d["beta"]
    return np.stack(
        [
            np.linalg.solve(
                (1 - k) * prec + k * P_c[t] + 2 * d["W"] / d["lam"],
                k * P_c[t] @ d["u_c"][t] + 2 * d["W"] @ d["a"][t] / d["lam"],
            )
            for t in range(d["T"])
        ]
    )


def _estimate(w, V):
    """Self-normalised mean and its standard error sqrt(sum w^2 (v - mean)^2)."""
    mean = np.einsum("n,nti->ti", w, V)
    return mean, np.sqrt(np.einsum("n,nti->ti", w**2, (V - mean) ** 2))


def _mixture_and_plain_weights(d, k, n, share):
    """Weights of ``n`` mixture samples (corrected, and as if all came from q) and of ``n``
    plain samples from q, in one jitted x64 program."""
    noise = sampler.make_noise(d["sigma"], d["nu"])
    noise = sampler.Noise(*(jnp.asarray(x, jnp.float64) for x in noise))
    num_q, num_c, s = sampler.split_mixture(n, share)
    P_c = jnp.asarray(d["H"] / d["beta"])
    a, W, U_m, u_c = (jnp.asarray(d[x]) for x in ("a", "W", "U_m", "u_c"))

    def cost(V):
        return jnp.einsum("nti,ij,ntj->n", V - a, W, V - a)

    @jax.jit
    def run(key_mix, key_q):
        prop = sampler.ilqg_proposal(u_c, jnp.asarray(d["H"]), d["beta"])
        V, used = sampler.sample_mixture(key_mix, U_m, noise, prop, num_q, num_c)
        args = (cost(V), V, U_m, noise.precision, d["lam"], k, u_c, P_c)
        w_mix = weights.normalize(sampler.log_weights(*args, proposal=prop, share=s))[0]
        w_bad = weights.normalize(sampler.log_weights(*args))[0]  # q's weights
        Vq = U_m + jax.random.normal(key_q, V.shape, V.dtype) @ noise.chol.T
        lw_q = sampler.log_weights(cost(Vq), Vq, U_m, noise.precision, d["lam"], k, u_c, P_c)
        return V, used, w_mix, w_bad, Vq, weights.normalize(lw_q)[0]

    out = run(jax.random.PRNGKey(0), jax.random.PRNGKey(1))
    return (num_q, num_c, s), [np.asarray(x) for x in out]


@pytest.mark.parametrize("k", [0.5, 1.0])
def test_mixture_weights_estimate_the_gaussian_target_mean_x64(k):
    d = _mixture_problem()
    with jax.enable_x64(True):
        split, (V, used, w_mix, w_bad, Vq, w_q) = _mixture_and_plain_weights(d, k, 300_000, 0.3)
    assert bool(used) and split == (210_000, 90_000, 0.3)
    mu = _target_mean(d, k)
    m_mix, se_mix = _estimate(w_mix, V)
    m_q, se_q = _estimate(w_q, Vq)
    assert np.all(np.abs(m_mix - mu) < 5 * se_mix), (m_mix, mu, se_mix)
    assert np.all(np.abs(m_q - mu) < 5 * se_q), (m_q, mu, se_q)
    assert np.all(np.abs(m_mix - m_q) < 5 * np.hypot(se_mix, se_q))
    assert np.all(se_mix < 0.01)  # the check has power: an error of 0.05 would fail it
    # Power: the same samples weighted as if all came from q are far off (>> 5 SE) ...
    m_bad, se_bad = _estimate(w_bad, V)
    assert np.max(np.abs(m_bad - mu) / se_bad) > 50
    # ... and drawing from C where the target is narrows the estimate (defensive IS).
    assert np.all(se_mix < se_q)


@pytest.fixture(scope="module")
def step():
    rng = np.random.default_rng(5)
    K, T, nu = 16, 4, 2
    U_m = jnp.asarray(rng.normal(size=(T, nu)), jnp.float32)
    u_c = jnp.asarray(rng.normal(size=(T, nu)), jnp.float32)
    H = jnp.asarray(np.stack([_spd(rng, nu) for _ in range(T)]), jnp.float32)
    noise = sampler.make_noise(0.3, nu)
    return dict(
        K=K, T=T, nu=nu, U_m=U_m, u_c=u_c, H=H, noise=noise, S=jnp.asarray(rng.uniform(0, 5, K))
    )


@jax.jit
def _weigh_jit(S, V, U_m, noise, u_c, H, proposal, share, kinds):
    return sampler.weigh(
        S, V, U_m, noise, 0.7, 0.8, u_c, hessian_c=H, beta=2.0, proposal=proposal, share=share,
        kinds=kinds,
    )  # fmt: skip


def _weigh(st, V, proposal=None, share=0.0, kinds=None):
    """``weigh`` with the step's settings; ``proposal=None``: today's weights (q alone)."""
    return _weigh_jit(
        st["S"], V, st["U_m"], st["noise"], st["u_c"], st["H"], proposal, share, kinds
    )


def test_share_zero_gives_todays_weights_bit_for_bit(step):
    st = step
    prop = sampler.ilqg_proposal(st["u_c"], st["H"], 2.0)
    V, used = sampler.sample_mixture(
        jax.random.PRNGKey(3), st["U_m"], st["noise"], prop, st["K"], 0
    )
    assert not bool(used)
    # With no C draws the samples are sample_controls' (same key, same arithmetic).
    z = jax.random.normal(jax.random.PRNGKey(3), V.shape)
    np.testing.assert_array_equal(V, st["U_m"] + z @ st["noise"].chol.T)
    today = _weigh(st, V)
    for share in (0.0, jnp.asarray(0.0)):
        mixed = _weigh(st, V, proposal=prop, share=share)
        np.testing.assert_array_equal(mixed.log_weights, today.log_weights)
        np.testing.assert_array_equal(mixed.weights, today.weights)
        assert not bool(mixed.mixture_used)
    lw_today = sampler.log_weights(st["S"], V, st["U_m"], st["noise"].precision, 0.7)
    lw_mixed = sampler.log_weights(
        st["S"], V, st["U_m"], st["noise"].precision, 0.7, proposal=prop, share=0.0
    )
    np.testing.assert_array_equal(lw_mixed, lw_today)


def test_mixture_correction_in_closed_form_x64():
    """One step of one control: q = N(0, 1), C = N(1, beta/h) with h = 4, beta = 2,
    so log C - log q = -h (v - 1)^2 / (2 beta) + log(h/beta)/2 + v^2/2."""
    v = np.array([-1.0, 0.0, 0.5, 1.0, 3.0])
    s = 0.25
    with jax.enable_x64(True):
        prop = sampler.ilqg_proposal(jnp.ones((1, 1)), jnp.full((1, 1, 1), 4.0), 2.0)
        V = jnp.asarray(v).reshape(-1, 1, 1)
        r = sampler.log_density_ratio(V, jnp.zeros((1, 1)), jnp.eye(1), prop)
        corr = sampler.mixture_correction(V, jnp.zeros((1, 1)), jnp.eye(1), prop, s)
    r_ref = -4.0 * (v - 1) ** 2 / 4.0 + 0.5 * np.log(2.0) + 0.5 * v**2
    np.testing.assert_allclose(r, r_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(corr, -np.log((1 - s) + s * np.exp(r_ref)), rtol=1e-12, atol=1e-12)
    # q_mix >= (1-s) q: the correction never exceeds -log(1-s).
    assert np.all(np.asarray(corr) <= -np.log(1 - s) + 1e-12)


def test_non_pd_quu_falls_back_to_share_zero_with_a_flag(step):
    st = step
    H_bad = st["H"].at[2].set(jnp.array([[1.0, 2.0], [2.0, 1.0]]))  # indefinite at t = 2
    prop = sampler.ilqg_proposal(st["u_c"], H_bad, 2.0)
    assert not bool(prop.valid) and bool(jnp.all(jnp.isfinite(prop.chol)))
    num_q, num_c, s = sampler.split_mixture(st["K"], 0.5)
    V, used = sampler.sample_mixture(
        jax.random.PRNGKey(4), st["U_m"], st["noise"], prop, num_q, num_c
    )
    assert not bool(used) and bool(jnp.all(jnp.isfinite(V)))
    fallback = _weigh(st, V, proposal=prop, share=s)
    np.testing.assert_array_equal(fallback.weights, _weigh(st, V).weights)
    assert not bool(fallback.mixture_used) and bool(fallback.valid)
    # The C slots were drawn from q: their mean is U_m, not u_c (many draws, 5 SE).
    many, _ = sampler.sample_mixture(jax.random.PRNGKey(4), st["U_m"], st["noise"], prop, 1, 4000)
    se = np.sqrt(0.3 / 4000)
    np.testing.assert_array_less(np.abs(np.asarray(many[1:]).mean(axis=0) - st["U_m"]), 5 * se)
    # A valid proposal is used, and its C draws sit at u_c.
    good = sampler.ilqg_proposal(st["u_c"], st["H"], 2.0)
    V, used = sampler.sample_mixture(
        jax.random.PRNGKey(4), st["U_m"], st["noise"], good, num_q, num_c
    )
    out = _weigh(
        st, V, proposal=good, share=s, kinds=sampler.sample_kinds(st["K"], num_from_c=num_c)
    )
    assert bool(used) and bool(out.mixture_used)
    assert np.max(np.abs(np.asarray(out.weights) - np.asarray(_weigh(st, V).weights))) > 1e-3


def test_share_checks(step):
    st = step
    for bad in (-0.1, 1.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match=r"share: must be in \[0, 1\)"):
            sampler.check_share(bad)
        with pytest.raises(ValueError, match=r"share: must be in \[0, 1\)"):
            sampler.split_mixture(10, bad)
    with pytest.raises(TypeError, match="share: expected a number"):
        sampler.check_share("half")
    V = jnp.zeros((st["K"], st["T"], st["nu"]))
    with pytest.raises(ValueError, match="needs the proposal C"):
        sampler.weigh(st["S"], V, st["U_m"], st["noise"], 1.0, share=0.2)
    with pytest.raises(ValueError, match="needs the proposal C"):
        sampler.log_weights(st["S"], V, st["U_m"], st["noise"].precision, 1.0, share=0.2)
    assert sampler.split_mixture(10, 0.0) == (10, 0, 0.0)
    assert sampler.split_mixture(3, 0.99) == (1, 2, 2 / 3)  # one q sample always remains


def test_mixture_weights_jit_and_vmap_over_steps(step):
    st = step
    prop = sampler.ilqg_proposal(st["u_c"], st["H"], 2.0)
    num_q, num_c, s = sampler.split_mixture(st["K"], 0.25)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)

    def one(key, share):
        V, _ = sampler.sample_mixture(key, st["U_m"], st["noise"], prop, num_q, num_c)
        return _weigh(st, V, proposal=prop, share=share).weights

    w = jax.jit(jax.vmap(one, in_axes=(0, None)))(keys, s)
    assert w.shape == (3, st["K"]) and bool(jnp.all(jnp.isfinite(w)))
    np.testing.assert_allclose(w[1], one(keys[1], s), rtol=1e-5, atol=1e-7)
