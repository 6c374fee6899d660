"""Adaptive temperature (ESS-targeted lambda): pure JAX, no MJX."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from into_jax import temperature
from into_jax.weights import effective_sample_size, normalize

solve = jax.jit(temperature.solve_temperature, static_argnames=("target", "iterations"))


def _random_costs(K, rng):
    """Normal, log-normal and uniform costs at scales from 1e-3 to 1e6: ``[15, K]``."""
    rows = []
    for _ in range(5):
        rows.append(rng.normal(100.0, 10.0, K))
        rows.append(rng.lognormal(3.0, 1.5, K))
        rows.append(rng.uniform(0.0, 1.0, K) * 10.0 ** rng.uniform(-3, 6))
    return np.stack(rows)


@pytest.mark.parametrize("K", [16, 200])
@pytest.mark.parametrize("target", [0.1, 0.5, 0.9])
def test_ess_hits_target_on_random_costs(K, target):
    S = _random_costs(K, np.random.default_rng(K))
    f = jax.jit(jax.vmap(lambda s: temperature.solve_temperature(s, target)))
    info = f(jnp.asarray(S, jnp.float32))
    # Independent check of the ESS at the chosen lambda, in numpy float64.
    lw = -(S - S.min(axis=1, keepdims=True)) / np.asarray(info.lambda_, np.float64)[:, None]
    w = np.exp(lw - lw.max(axis=1, keepdims=True))
    w /= w.sum(axis=1, keepdims=True)
    ess = 1.0 / np.sum(w**2, axis=1)
    np.testing.assert_allclose(ess, target * K, rtol=2e-2)
    assert bool(jnp.all(info.reached)) and int(jnp.sum(info.num_excluded)) == 0


def test_ess_is_monotone_in_lambda_and_lambda_in_target():
    S = jnp.asarray(np.random.default_rng(1).lognormal(2.0, 1.0, 64), jnp.float32)
    lams = jnp.logspace(-4, 4, 200)
    ess = jax.vmap(lambda lam: temperature.ess_at(S, lam))(lams)
    assert bool(jnp.all(jnp.diff(ess) >= -1e-4))
    assert float(ess[0]) == pytest.approx(1.0, abs=1e-3) and float(ess[-1]) > 63.0
    chosen = [float(solve(S, target=t).lambda_) for t in (0.05, 0.1, 0.3, 0.6, 0.9)]
    assert all(a < b for a, b in zip(chosen[:-1], chosen[1:], strict=True))


def test_jittable_and_vmappable_with_base_term():
    key = jax.random.PRNGKey(0)
    S = 50.0 * jax.random.uniform(key, (8, 32))
    base = 0.1 * jax.random.normal(jax.random.PRNGKey(1), (8, 32))
    f = jax.jit(jax.vmap(lambda s, b: temperature.solve_temperature(s, 0.5, b)))
    info = f(S, base)
    assert info.lambda_.shape == (8,) and bool(jnp.all(info.lambda_ > 0))
    np.testing.assert_allclose(info.ess, 16.0, rtol=2e-2)
    # The returned ESS is the ESS of the full weights (S term and base term).
    w, _ = normalize(temperature.tempered_log_weights(S[0], info.lambda_[0], base[0]))
    assert float(effective_sample_size(w)) == pytest.approx(float(info.ess[0]), rel=1e-4)


def test_all_costs_equal_gives_uniform_finite_weights():
    S = jnp.full((10,), 3.0)
    info = solve(S, target=0.5)
    w, valid = normalize(temperature.tempered_log_weights(S, info.lambda_))
    assert bool(valid) and bool(jnp.isfinite(info.lambda_)) and float(info.lambda_) > 0
    np.testing.assert_allclose(w, 0.1, rtol=1e-6)
    assert float(info.ess) == pytest.approx(10.0)


def test_one_huge_outlier_keeps_weights_finite_and_on_target():
    S = jnp.concatenate([jnp.linspace(0.0, 1.0, 31), jnp.array([1e30])])
    info = solve(S, target=0.5)
    w, valid = normalize(temperature.tempered_log_weights(S, info.lambda_))
    assert bool(valid) and bool(jnp.all(jnp.isfinite(w)))
    assert float(w[-1]) == 0.0
    assert float(info.ess) == pytest.approx(16.0, rel=2e-2) and bool(info.reached)


def test_nan_and_inf_costs_are_excluded_and_reported():
    S = jnp.array([1.0, jnp.nan, 2.0, jnp.inf, 3.0, 4.0, -jnp.inf, 5.0, jnp.nan, 6.0])
    info = solve(S, target=0.5)
    assert int(info.num_excluded) == 4
    assert float(info.target_ess) == pytest.approx(3.0)
    assert float(info.ess) == pytest.approx(3.0, rel=2e-2)
    w, valid = normalize(temperature.tempered_log_weights(S, info.lambda_))
    assert bool(valid) and bool(jnp.all(jnp.isfinite(w)))
    np.testing.assert_array_equal(np.asarray(w)[[1, 3, 6, 8]], 0.0)


def test_all_nan_costs_report_not_reached():
    info = solve(jnp.full((5,), jnp.nan), target=0.5)
    assert int(info.num_excluded) == 5 and not bool(info.reached)
    assert bool(jnp.isfinite(info.lambda_))


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5, float("nan")])
def test_bad_target_raises(bad):
    with pytest.raises(ValueError, match=r"ess_target: must be in \(0, 1\]"):
        temperature.solve_temperature(jnp.ones(4), bad)
    with pytest.raises(TypeError, match="ess_target"):
        temperature.solve_temperature(jnp.ones(4), "half")


# The agreement rule for k and beta (into_jax/adaptive.py), pure JAX too.
def test_agreement_rule_trusts_ilqg_when_it_beats_the_samples():
    from into_jax.mixing import agreement_mixing

    S = jnp.array([10.0, 12.0, 14.0, 20.0, 30.0])  # best 10, median 14: spread 4
    m = agreement_mixing(S, jnp.asarray(9.0))
    assert float(m.k) == 1.0 and float(m.beta_factor) == 1.0 and float(m.advantage) == 0.0
    m = agreement_mixing(S, jnp.asarray(14.0))  # iLQG only as good as the median: a = 1
    assert float(m.advantage) == pytest.approx(1.0)
    assert float(m.k) == pytest.approx(np.exp(-1.0)) and float(m.beta_factor) == pytest.approx(np.e)
    m = agreement_mixing(S, jnp.asarray(1e9), k_min=0.2, beta_max_factor=50.0)
    assert float(m.k) == pytest.approx(0.2) and float(m.beta_factor) == 50.0
    m = agreement_mixing(S, jnp.asarray(14.0), adapt_beta=False)
    assert float(m.beta_factor) == 1.0
    # Scale free: the same decision for costs x 1e4.
    m2 = agreement_mixing(1e4 * S, jnp.asarray(14.0e4))
    assert float(m2.k) == pytest.approx(np.exp(-1.0), rel=1e-5)


def test_agreement_rule_degenerate_costs_stay_finite():
    from into_jax.mixing import agreement_mixing

    f = jax.jit(agreement_mixing)
    for S, S_c in (
        (jnp.full((4,), 3.0), jnp.asarray(3.0)),  # all equal
        (jnp.array([1.0, jnp.nan, 2.0, jnp.inf]), jnp.asarray(1.5)),  # NaN excluded
        (jnp.full((4,), jnp.nan), jnp.asarray(1.0)),  # nothing finite: trust iLQG
        (jnp.array([1.0, 2.0, 3.0]), jnp.asarray(jnp.nan)),  # iLQG's plan diverged
    ):
        m = f(S, S_c)
        assert all(bool(jnp.isfinite(v)) for v in m[:3]), (S, S_c, m)
        assert 0.0 <= float(m.k) <= 1.0 and float(m.beta_factor) >= 1.0
    assert float(f(jnp.full((4,), jnp.nan), jnp.asarray(1.0)).k) == 1.0
    assert float(f(jnp.array([1.0, 2.0, 3.0]), jnp.asarray(jnp.nan)).k) == 0.0


# The ESS-targeted beta of the iLQG term -k q / (2 beta) (temperature.solve_beta).


def _ess_np(lw):
    w = np.exp(lw - lw.max(axis=-1, keepdims=True))
    w /= w.sum(axis=-1, keepdims=True)
    return 1.0 / np.sum(w**2, axis=-1)


@pytest.mark.parametrize("target", [0.2, 0.6])
def test_solve_beta_hits_the_target_with_constant_base(target):
    rng = np.random.default_rng(7)
    q = rng.lognormal(1.0, 1.0, size=(6, 64))
    k = 0.7
    f = jax.jit(jax.vmap(lambda q: temperature.solve_beta(q, target, k)))
    info = f(jnp.asarray(q, jnp.float32))
    beta = np.asarray(info.beta, np.float64)[:, None]
    np.testing.assert_allclose(_ess_np(-k * q / (2 * beta)), target * 64, rtol=2e-2)
    assert bool(jnp.all(info.reached))
    # ESS increases with beta (constant base): monotone, from 1 to K.
    betas = jnp.logspace(-4, 4, 100)
    ess = jax.vmap(lambda b: temperature.ess_at(jnp.asarray(q[0]), 2 * b / k))(betas)
    assert bool(jnp.all(jnp.diff(ess) >= -1e-4)) and float(ess[-1]) > 63.0


def test_solve_beta_unreachable_target_and_k_zero():
    q = jnp.linspace(0.0, 4.0, 16)
    base = -jnp.linspace(0.0, 20.0, 16)  # the costs alone already give ESS < 0.5 K
    ess_base = float(effective_sample_size(normalize(base)[0]))
    assert ess_base < 8.0
    info = temperature.solve_beta(q, 0.5, 1.0, base, bracket=(1e-3, 1e3))
    assert not bool(info.reached) and float(info.beta) == pytest.approx(1e3, rel=1e-5)
    info = temperature.solve_beta(q, 0.5, 0.0, base)  # k = 0: beta changes nothing
    assert not bool(info.reached) and float(info.ess) == pytest.approx(ess_base, rel=1e-5)
    with pytest.raises(ValueError, match="beta_bracket: expected 0 < lo < hi"):
        temperature.solve_beta(q, 0.5, 1.0, bracket=(1.0, 1.0))
    with pytest.raises(TypeError, match="beta_bracket: expected a pair"):
        temperature.solve_beta(q, 0.5, 1.0, bracket=1.0)
    with pytest.raises(ValueError, match=r"ess_target: must be in \(0, 1\]"):
        temperature.solve_beta(q, 0.0, 1.0)
