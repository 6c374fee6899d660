"""Importance weights of the combined sampler against closed forms (DESIGN.md)."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from into_jax import sampler, weights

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
    return np.asarray(weights.normalize(jnp.asarray(log_w))[0])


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
    w, valid = weights.normalize(jnp.array([-1e3, -1e3 + 1.0, jnp.nan, -jnp.inf]))
    assert bool(valid)
    np.testing.assert_allclose(w, [1 / (1 + np.e), np.e / (1 + np.e), 0, 0], rtol=1e-6)
    w, valid = weights.normalize(jnp.array([jnp.nan, jnp.nan]))
    assert not bool(valid) and bool(jnp.all(jnp.isfinite(w)))
    assert float(weights.effective_sample_size(jnp.full(8, 1 / 8))) == pytest.approx(8.0)
    assert float(weights.effective_sample_size(jnp.eye(8)[0])) == pytest.approx(1.0)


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
        w, valid = weights.normalize(lw)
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


# Conditioning: per-step centring, the normalised temperature, beta tied to the spreads.

KC, TC, NUC = 32, 20, 2


@pytest.fixture(scope="module")
def big_costs():
    """A step at the cost scale of push with the authors' costs: S ~ 1e10 in float32.

    ``"control"``: every sample has the same state cost per step (5e8) and only the
    control costs (order 1) differ, at lambda = 1. ``"state"``: the state costs differ
    by multiples of 32 (exact in float32 at 5e8, whose spacing is 32), at lambda = 64;
    the float32 totals (spacing 1024) round those differences away.
    """
    rng = np.random.default_rng(3)
    V = (0.5 * rng.normal(size=(KC, TC, NUC))).astype(np.float32)
    U_m = (0.3 * rng.normal(size=(TC, NUC))).astype(np.float32)
    u_c = (0.3 * rng.normal(size=(TC, NUC))).astype(np.float32)
    H = np.broadcast_to(np.diag([2.0, 3.0]), (TC, NUC, NUC)).astype(np.float32)
    state = np.full((KC, TC), 5e8, np.float32)
    control = (0.5 * np.sum(V**2, axis=-1)).astype(np.float32)
    terminal = np.zeros((KC, 1), np.float32)
    m = rng.integers(0, 2, size=(KC, TC)).astype(np.float32)
    steps = {
        "control": (np.concatenate([state, control, terminal], axis=1), 1.0),
        "state": (np.concatenate([state + 32.0 * m, terminal], axis=1), 64.0),
    }
    return dict(V=V, U_m=U_m, u_c=u_c, H=H, steps=steps, sigma=0.5, k=0.5, beta=2.0)


def _reference_weights_f64(d, steps, lam):
    """``softmax(-(S - min S)/lambda + g)`` in numpy float64 from the same float32 data."""
    V, U_m, u_c = (np.asarray(d[n], np.float64) for n in ("V", "U_m", "u_c"))
    P = np.eye(NUC) / d["sigma"]
    P_c = np.asarray(d["H"], np.float64) / d["beta"]
    S = np.asarray(steps, np.float64).sum(axis=1)  # exact: integers times 32 plus 5e8
    g = -0.5 * (
        (1 - d["k"]) * np.einsum("kti,ij,ktj->k", V, P, V)
        + d["k"] * np.einsum("kti,tij,ktj->k", V - u_c, P_c, V - u_c)
        - np.einsum("kti,ij,ktj->k", V - U_m, P, V - U_m)
    )
    lw = -(S - S.min()) / lam + g
    w = np.exp(lw - lw.max())
    return w / w.sum(), S - S.min()


@pytest.mark.parametrize("variant", ["control", "state"])
def test_per_step_costs_give_float64_weights_in_float32_at_1e10(big_costs, variant):
    d = big_costs
    steps, lam = d["steps"][variant]
    noise = sampler.make_noise(d["sigma"], NUC)
    args = (jnp.asarray(d["V"]), jnp.asarray(d["U_m"]), noise, lam, d["k"], jnp.asarray(d["u_c"]))
    out = jax.jit(lambda s: sampler.weigh(s, *args, hessian_c=d["H"], beta=d["beta"]))(steps)
    assert out.weights.dtype == jnp.float32
    ref, D_ref = _reference_weights_f64(d, steps, lam)
    # The cost differences themselves: exact for "state", to float32 rounding of O(10).
    np.testing.assert_allclose(weights.cost_differences(jnp.asarray(steps)), D_ref, atol=1e-5)
    np.testing.assert_allclose(out.weights, ref, rtol=2e-5, atol=0)
    assert 5.0 < float(out.ess) < 0.5 * KC  # the weights are neither uniform nor one-hot


def test_old_formula_on_float32_totals_loses_the_gaussian_terms(big_costs):
    """The formula on the float32 totals, ``-S/lambda + g``, gives uniform weights at
    ``S/lambda ~ 1e10`` (the Gaussian terms are below the spacing of 1e10); the
    per-step form does not."""
    d = big_costs
    steps, lam = d["steps"]["control"]
    V, U_m, u_c = (jnp.asarray(d[n]) for n in ("V", "U_m", "u_c"))
    noise = sampler.make_noise(d["sigma"], NUC)
    totals = jnp.asarray(steps).sum(axis=1)
    assert np.unique(np.asarray(totals)).size == 1  # the control costs are rounded away
    prior = sampler.prior_log_weights(V, U_m, noise.precision, d["k"], u_c, d["H"] / d["beta"])
    w_old, _ = weights.normalize(-totals / lam + prior)
    np.testing.assert_array_equal(np.asarray(w_old), np.full(KC, 1.0 / KC, np.float32))
    ref, _ = _reference_weights_f64(d, steps, lam)
    assert np.max(np.abs(np.asarray(w_old) - ref)) > 0.1  # far from the right weights
    new = sampler.log_weights(
        jnp.asarray(steps), V, U_m, noise.precision, lam, d["k"], u_c, d["H"] / d["beta"]
    )
    np.testing.assert_allclose(weights.normalize(new)[0], ref, rtol=2e-5, atol=0)


def test_cost_differences_per_step_and_nonfinite_rows():
    steps = jnp.array([[1.0, 2.0, 0.5], [0.0, 4.0, 0.5], [1.0, jnp.nan, 0.0], [3.0, 0.0, 0.0]])
    D = np.asarray(weights.cost_differences(steps))
    np.testing.assert_allclose(D[[0, 1, 3]], [0.5, 1.5, 0.0], rtol=0, atol=1e-7)
    assert np.isnan(D[2])
    D1 = np.asarray(weights.cost_differences(jnp.array([2.0, jnp.inf, 5.0, -jnp.inf])))
    np.testing.assert_array_equal(D1, [0.0, np.inf, 3.0, -np.inf])
    # per_step_costs stacks the rollout's terms; its row sums are S.
    run, con, term = jnp.ones((3, 4)), 2 * jnp.ones((3, 4)), jnp.arange(3.0)
    stacked = sampler.per_step_costs(run, con, term)
    assert stacked.shape == (3, 9)
    np.testing.assert_allclose(stacked.sum(axis=1), 12.0 + np.arange(3.0))
    with pytest.raises(ValueError, match="per_step_costs"):
        sampler.per_step_costs(run, con[:2], term)
    with pytest.raises(ValueError, match=r"S: expected costs \[K\]"):
        weights.cost_differences(jnp.ones((2, 3, 4)))


def test_normalized_temperature_is_invariant_to_the_cost_scale_x64(draws):
    d = draws
    noise = sampler.make_noise(d["sigma"], NU)
    args = (d["V"], d["U_m"], noise, 0.5, 0.5, d["u_c"], d["P_c"])
    with jax.enable_x64(True):
        w1 = sampler.weigh(d["S"], *args, temperature="normalized").weights
        out = sampler.weigh(1e6 * d["S"] + 3e7, *args, temperature="normalized")
        raw = sampler.weigh(d["S"], *args).weights
    np.testing.assert_allclose(out.weights, w1, rtol=1e-10, atol=1e-14)
    assert np.max(np.abs(np.asarray(raw) - np.asarray(w1))) > 1e-3  # lambda_n is not lambda
    # The cost term spans [-1/lambda_n, 0]: cost_range is 1/lambda_n whatever the scale.
    np.testing.assert_allclose(out.diagnostics.cost_range, 1 / 0.5, rtol=1e-12)
    # The Gaussian terms are unchanged: log w - cost term = g(V).
    g = sampler.prior_log_weights(d["V"], d["U_m"], noise.precision, 0.5, d["u_c"], d["P_c"])
    term = -(d["S"] - d["S"].min()) / (0.5 * (d["S"].max() - d["S"].min()))
    np.testing.assert_allclose(np.asarray(out.log_weights) - term, g, rtol=1e-5, atol=1e-5)


def test_normalized_temperature_equal_costs_and_nonfinite():
    S = jnp.array([0.0, 1.0, jnp.inf, 2.0])
    term, scale = sampler.cost_term(weights.cost_differences(S), 0.25, "normalized")
    np.testing.assert_allclose(np.asarray(term)[[0, 1, 3]], [0.0, -2.0, -4.0], rtol=1e-7)
    assert not np.isfinite(np.asarray(term)[2]) and float(scale) == pytest.approx(0.5)
    term, scale = sampler.cost_term(jnp.zeros(3), 0.25, "normalized")  # all equal: no cost term
    np.testing.assert_array_equal(np.asarray(term), 0.0)
    with pytest.raises(ValueError, match="temperature: must be one of"):
        sampler.cost_term(jnp.zeros(3), 1.0, "scaled")


def _one_step_1d():
    """K = 3 samples of one step of one control: q = (v - u_c)' Quu (v - u_c) = (0, 2, 8)."""
    V = jnp.array([0.0, 1.0, 2.0]).reshape(3, 1, 1)
    return dict(V=V, U_m=jnp.zeros((1, 1)), u_c=jnp.zeros((1, 1)), H=jnp.full((1, 1, 1), 2.0))


@pytest.mark.parametrize("kl_ratio, expected", [(1.0, 4.0 / 3.0), (2.0, 2.0 / 3.0)])
def test_ratio_beta_closed_form(kl_ratio, expected):
    """S = (0, 3, 1), lambda = 1: spread(cost term) = 3, spread(q) = 8, k = 1:
    beta = k spread(q) / (2 r spread(cost term)) = 8 / (6 r)."""
    d = _one_step_1d()
    S = jnp.array([0.0, 3.0, 1.0])
    noise = sampler.make_noise(1.0, 1)
    out = sampler.weigh(
        S, d["V"], d["U_m"], noise, 1.0, 1.0, d["u_c"],
        hessian_c=d["H"], beta=1.0, beta_rule="ratio", kl_ratio=kl_ratio,
    )  # fmt: skip
    assert float(out.beta) == pytest.approx(expected, rel=1e-6) and bool(out.beta_reached)
    # The iLQG term's spread is then kl_ratio times the cost term's (3).
    h = -np.array([0.0, 2.0, 8.0]) / (2 * float(out.beta))
    assert np.ptp(h) == pytest.approx(kl_ratio * 3.0, rel=1e-6)
    np.testing.assert_allclose(out.decision.ilqg_share, kl_ratio / (1 + kl_ratio), rtol=1e-6)
    # The same beta from the pure function.
    term = -S
    beta, ok = sampler.ratio_beta(term, jnp.array([0.0, 2.0, 8.0]), 1.0, kl_ratio=kl_ratio)
    assert float(beta) == pytest.approx(expected, rel=1e-6) and bool(ok)


def test_ratio_beta_clamps_and_falls_back():
    q = jnp.array([0.0, 2.0, 8.0])
    term = -jnp.array([0.0, 3.0, 1.0])
    beta, ok = sampler.ratio_beta(term, q, 1.0, kl_ratio=2.0, bracket=(1.0, 10.0))
    assert float(beta) == 1.0 and bool(ok)  # 2/3 clamped to the bracket's lower end
    beta, ok = sampler.ratio_beta(jnp.zeros(3), q, 1.0, bracket=(1.0, 10.0))
    assert float(beta) == 10.0 and bool(ok)  # equal costs: the weakest iLQG term allowed
    beta, ok = sampler.ratio_beta(term, q, 0.0, beta=0.7)  # k = 0: nothing depends on beta
    assert float(beta) == pytest.approx(0.7) and not bool(ok)
    beta, ok = sampler.ratio_beta(term, jnp.full(3, 5.0), 1.0, beta=0.7)  # q all equal
    assert float(beta) == pytest.approx(0.7) and not bool(ok)
    with pytest.raises(ValueError, match="kl_ratio"):
        sampler.ratio_beta(term, q, 1.0, kl_ratio=0.0)
    with pytest.raises(ValueError, match="beta_bracket"):
        sampler.ratio_beta(term, q, 1.0, bracket=(2.0, 1.0))


def test_ess_beta_closed_form_x64():
    """Two samples with equal costs and q = (0, 2), k = 1: log w = (0, -1/beta), so the
    ESS 1 / (w0^2 + w1^2) = e is met at w0 = (1 + sqrt(2/e - 1)) / 2 and
    beta = 1 / logit(w0)."""
    V = jnp.array([0.0, 1.0]).reshape(2, 1, 1)
    frac = 0.8  # ESS = 1.6 of 2
    w0 = (1 + np.sqrt(2 / (2 * frac) - 1)) / 2
    expected = 1 / np.log(w0 / (1 - w0))
    with jax.enable_x64(True):
        out = sampler.weigh(
            jnp.zeros(2), V, jnp.zeros((1, 1)), sampler.make_noise(1e12, 1), 1.0, 1.0,
            jnp.zeros((1, 1)), hessian_c=jnp.full((1, 1, 1), 2.0), beta=1.0,
            beta_rule="ess", beta_ess_target=frac,
        )  # fmt: skip
    # Sigma = 1e12 I: the passive and proposal terms are ~1e-12, below the tolerance.
    assert float(out.beta) == pytest.approx(expected, rel=1e-8) and bool(out.beta_reached)
    assert float(out.ess) == pytest.approx(2 * frac, rel=1e-9)


def test_beta_rule_argument_checks(draws):
    d = {n: jnp.asarray(v, jnp.float32) for n, v in draws.items()}
    noise = sampler.make_noise(draws["sigma"], NU)
    H = d["P_c"]
    base = (d["S"], d["V"], d["U_m"], noise, 1.0, 1.0, d["u_c"])
    with pytest.raises(ValueError, match="beta_rule: must be one of"):
        sampler.weigh(*base, hessian_c=H, beta=1.0, beta_rule="auto")
    with pytest.raises(ValueError, match="needs u_c and hessian_c"):
        sampler.weigh(*base, H, beta_rule="ratio")
    with pytest.raises(ValueError, match="precision_c: pass precision_c"):
        sampler.weigh(*base, H, hessian_c=H, beta=1.0)
    with pytest.raises(ValueError, match="beta: hessian_c needs beta"):
        sampler.weigh(*base, hessian_c=H)
    with pytest.raises(ValueError, match="needs a fixed lambda_"):
        sampler.weigh(*base, None, 0.5, hessian_c=H, beta=1.0, beta_rule="ess")
    with pytest.raises(ValueError, match="beta_ess_target"):
        sampler.weigh(*base, hessian_c=H, beta=1.0, beta_rule="ess")
    with pytest.raises(ValueError, match=r"ess_target: must be in \(0, 1\]"):
        sampler.weigh(*base, hessian_c=H, beta=1.0, beta_rule="ess", beta_ess_target=2.0)
    # hessian_c with beta is precision_c = hessian_c / beta.
    a = sampler.weigh(*base, H / 2.0).weights
    b = sampler.weigh(*base, hessian_c=H, beta=2.0).weights
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)


def test_weigh_with_the_options_is_jittable_and_vmappable(draws):
    d = draws
    noise = sampler.make_noise(d["sigma"], NU)
    S = jnp.asarray(np.stack([d["S"], 2 * d["S"], d["S"] ** 2]), jnp.float32)
    lam = jnp.array([0.5, 1.0, 2.0])

    def one(s, lam):
        return sampler.weigh(
            s, jnp.asarray(d["V"], jnp.float32), jnp.asarray(d["U_m"], jnp.float32), noise,
            lam, 0.5, jnp.asarray(d["u_c"], jnp.float32), temperature="normalized",
            hessian_c=jnp.asarray(d["P_c"], jnp.float32), beta=1.0, beta_rule="ratio",
        )  # fmt: skip

    out = jax.jit(jax.vmap(one))(S, lam)
    assert out.weights.shape == (3, K) and out.beta.shape == (3,)
    for i in range(3):
        ref = one(S[i], lam[i])
        np.testing.assert_allclose(out.weights[i], ref.weights, rtol=1e-5, atol=1e-7)
        assert int(out.decision.winner[i]) == int(ref.decision.winner)


# Who decided: the winner's kind, ESS, the KL share of the spread, the pick against argmin S.


def _decision_step(beta, k=1.0, S=(1.0, 1.0, 0.0, 3.0)):
    """Slots: previous plan (v = U_m = 0), u_iLQG (v = u_c = 0.5), two noisy samples
    (2.0, cheapest; -1.0). Sigma = 1, lambda = 1, Quu = 1."""
    V = jnp.array([0.0, 0.5, 2.0, -1.0]).reshape(4, 1, 1)
    kinds = sampler.sample_kinds(4, candidates=True, ilqg_candidate=True)
    return sampler.weigh(
        jnp.asarray(S), V, jnp.zeros((1, 1)), sampler.make_noise(1.0, 1), 1.0, k,
        jnp.full((1, 1), 0.5), hessian_c=jnp.ones((1, 1, 1)), beta=beta, kinds=kinds,
    )  # fmt: skip


def test_cheapest_candidate_without_kl_penalty_wins():
    # u_iLQG is cheapest and has no iLQG penalty (v = u_c): it wins, pick unchanged.
    d = _decision_step(1.0, S=(1.0, 0.0, 2.0, 3.0)).decision
    assert int(d.winner_kind) == sampler.KIND_ILQG and int(d.winner) == 1
    assert not bool(d.pick_changed) and int(d.cheapest) == 1
    # k = 0 around U_m = 0: g = 0 for every sample, the cheapest (the previous plan) wins
    # and the KL terms carry none of the spread.
    d = _decision_step(1.0, k=0.0, S=(0.0, 1.0, 2.0, 3.0)).decision
    assert int(d.winner_kind) == sampler.KIND_PREVIOUS and not bool(d.pick_changed)
    assert float(d.kl_share) == 0.0 and float(d.ilqg_share) == 0.0


def test_cheapest_noisy_sample_far_from_ilqg_loses_at_small_beta():
    # log w = -S + 1/2 v^2 - (v - 0.5)^2 / (2 beta). beta = 0.01: the noisy sample at
    # v = 2 (cost 0) pays 112.5 and u_iLQG (cost 1, log w = -0.875) wins.
    step = _decision_step(0.01)
    np.testing.assert_allclose(step.log_weights, [-13.5, -0.875, -110.5, -115.0], rtol=1e-6)
    d = step.decision
    assert int(d.winner_kind) == sampler.KIND_ILQG and int(d.cheapest) == 2
    assert bool(d.pick_changed) and float(d.kl_share) > 0.9
    # beta = 1e3: the iLQG term is negligible and the cheapest noisy sample wins.
    d = _decision_step(1e3).decision
    assert int(d.winner_kind) == sampler.KIND_Q and int(d.winner) == 2
    assert not bool(d.pick_changed) and float(d.ilqg_share) < 1e-3


def test_decide_in_closed_form_and_vmapped():
    cost = jnp.array([0.0, -2.0, -1.0, -jnp.inf])
    prior = jnp.array([0.0, 3.0, 1.0, 0.0])
    h = jnp.array([0.0, -1.0, 0.0, 0.0])
    w, _ = weights.normalize(cost + prior)
    kinds = jnp.array([sampler.KIND_PREVIOUS, sampler.KIND_Q, sampler.KIND_C, sampler.KIND_Q])
    d = sampler.decide(w, -cost, cost, prior, h, kinds)
    # log w = (0, 1, 0, -inf): sample 1 (from q) wins over the cheapest, sample 0.
    assert int(d.winner) == 1 and int(d.winner_kind) == sampler.KIND_Q
    assert int(d.cheapest) == 0 and bool(d.pick_changed)
    np.testing.assert_allclose(d.kl_share, 3.0 / (2.0 + 3.0), rtol=1e-6)
    np.testing.assert_allclose(d.ilqg_share, 1.0 / (2.0 + 1.0), rtol=1e-6)
    np.testing.assert_allclose(d.ess, 1 / np.sum(np.asarray(w) ** 2), rtol=1e-6)
    # A tie in S is not a changed pick; a C sample can win.
    d = sampler.decide(jnp.array([0.0, 0.0, 1.0]), jnp.array([1.0, 0.0, 0.0]),
                       jnp.array([-1.0, 0.0, 0.0]), jnp.zeros(3),
                       kinds=jnp.array([2, 2, 3]))  # fmt: skip
    assert int(d.winner_kind) == sampler.KIND_C and not bool(d.pick_changed)
    # Along an episode: vmap over steps.
    ds = jax.vmap(sampler.decide)(
        jnp.stack([w, w]), jnp.stack([-cost, -cost]), jnp.stack([cost, cost]),
        jnp.stack([prior, 0 * prior]),
    )  # fmt: skip
    np.testing.assert_allclose(ds.kl_share, [0.6, 0.0], rtol=1e-6)


def test_sample_kinds_traced_and_checked():
    kinds = jax.jit(
        lambda c: sampler.sample_kinds(5, candidates=c, ilqg_candidate=True, num_from_c=1)
    )
    assert kinds(True).tolist() == [0, 1, 2, 2, 3]
    assert kinds(False).tolist() == [2, 2, 2, 2, 3]
    assert sampler.sample_kinds(3).tolist() == [2, 2, 2]
    with pytest.raises(ValueError, match="num_from_c: at most 2 of 5"):
        sampler.sample_kinds(5, candidates=True, ilqg_candidate=True, num_from_c=3)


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


def test_make_noise_refuses_strings():
    with pytest.raises(TypeError, match="noise_sigma"):
        sampler.make_noise("0.1", 2)
    with pytest.raises(TypeError, match="noise_sigma"):
        sampler.make_noise(["0.1", "0.2"], 2)
