"""Plans over spline knots (``knots=n``): the interpolation, the weights' densities over
the knots and their three reductions (docs/DESIGN.md, "Plans over spline knots"), the
controller with ``knots = T`` against the per-step one, CEM, the checks and the registry.

The weights' checks run on plain arrays in x64; the controller's on the point mass of
``linear_models`` (linear, no contacts, unbounded controls), a few programs in all.
"""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_output import read_records
from fast_compile import fast_jit
from linear_models import point_mass_goal_task
from scipy.interpolate import CubicSpline

import into_jax
from into_jax import sampler, sampling, splines, weights
from into_jax.cem import cem
from into_jax.controller import PlanState
from into_jax.inspection import reweight
from into_jax.rollout import rollout
from into_jax.sampling import sampler_controller
from into_jax_benchmarks import cli

INTERPOLATIONS = splines.INTERPOLATIONS


# -- the interpolation -------------------------------------------------------------------
@pytest.mark.parametrize("T, n", [(75, 4), (75, 8), (7, 4), (10, 3), (30, 2)])
def test_interpolation_matrices_against_scipy_and_numpy(T, n):
    tk, t = splines.knot_times(T, n), np.arange(T)
    assert tk[0] == 0 and tk[-1] == T - 1
    y = np.random.default_rng(n).normal(size=(n, 3))
    ref = {
        "zero": y[np.searchsorted(tk, t, side="right") - 1],  # hydrax's zero-order hold
        "linear": np.stack([np.interp(t, tk, y[:, i]) for i in range(3)], axis=1),
        "cubic": CubicSpline(tk, y, bc_type="natural")(t) if n > 2 else None,
    }
    for interp in INTERPOLATIONS:
        phi = splines.interpolation_matrix(T, n, interp)
        want = ref[interp] if ref[interp] is not None else ref["linear"]  # n = 2: a line
        np.testing.assert_allclose(phi @ y, want, rtol=0, atol=1e-13)
        basis = splines.make_basis(T, n, interp)
        np.testing.assert_allclose(basis.pinv @ basis.phi, np.eye(n), rtol=0, atol=1e-12)


def test_a_knot_at_every_step_is_the_identity_exactly():
    for interp in INTERPOLATIONS:
        basis = splines.make_basis(9, 9, interp)
        np.testing.assert_array_equal(basis.phi, np.eye(9))
        np.testing.assert_array_equal(basis.pinv, np.eye(9))
    assert splines.make_basis(9, None, "cubic") is None


def test_projections_jitted_x64():
    rng = np.random.default_rng(0)
    T, n, nu = 11, 4, 2
    basis = splines.make_basis(T, n, "cubic")
    theta = rng.normal(size=(3, n, nu))
    U = rng.normal(size=(T, nu))
    H = np.stack(
        [(lambda A: A @ A.T + 0.5 * np.eye(nu))(rng.normal(size=(nu, nu))) for _ in range(T)]
    )
    with jax.enable_x64(True):
        V = jax.jit(splines.interpolate)(basis, jnp.asarray(theta))
        back = jax.jit(splines.project)(basis, V)
        wp = jax.jit(splines.weighted_projection)(basis, jnp.asarray(U), jnp.asarray(H))
        G = jax.jit(splines.knot_precision)(basis, jnp.asarray(H))
        on = jax.jit(splines.weighted_projection)(basis, V[0], jnp.asarray(H))
        bad = splines.weighted_projection(basis, jnp.asarray(U), jnp.zeros((T, nu, nu)))
    np.testing.assert_allclose(back, theta, rtol=0, atol=1e-12)
    # The weighted least squares in numpy: vec(theta) row-major (knot j, control a).
    Phi = basis.phi
    G_ref = sum(np.kron(np.outer(Phi[t], Phi[t]), H[t]) for t in range(T))
    rhs = sum(np.kron(Phi[t], H[t] @ U[t]) for t in range(T))
    np.testing.assert_allclose(G, G_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(wp.theta, np.linalg.solve(G_ref, rhs).reshape(n, nu), atol=1e-11)
    assert bool(wp.valid)
    # The quadratic form over knots is the per-step one at Phi theta, up to a constant.
    d = np.asarray(V) - U
    per_step = np.einsum("kti,tij,ktj->k", d, H, d)
    e = (theta - np.asarray(wp.theta)).reshape(3, -1)
    np.testing.assert_allclose(
        np.ptp(per_step - np.einsum("ki,ij,kj->k", e, G_ref, e)), 0, atol=1e-10
    )
    # A plan of the knots is its own projection; a singular G falls back to Phi^+ U.
    np.testing.assert_allclose(on.theta, theta[0], rtol=0, atol=1e-11)
    assert not bool(bad.valid)
    np.testing.assert_allclose(bad.theta, basis.pinv @ U, atol=1e-12)


@pytest.mark.parametrize(
    "knots, error, text",
    [
        (1, ValueError, r"knots: must be an integer in \[2, 6\] \(the horizon T = 6\)"),
        (7, ValueError, r"knots: must be an integer in \[2, 6\]"),
        (4.0, TypeError, r"knots: expected None or an integer in \[2, 6\]"),
        (True, TypeError, "knots: expected None or an integer"),
        ("4", TypeError, "knots: expected None or an integer"),
    ],
)
def test_knots_checks(knots, error, text):
    with pytest.raises(error, match=text):
        splines.make_basis(6, knots, "cubic")


def test_interpolation_checks():
    with pytest.raises(
        ValueError, match=r"interpolation: must be one of \('zero', 'linear', 'cubic'\)"
    ):
        splines.make_basis(6, 3, "spline")
    with pytest.raises(TypeError, match="interpolation: expected one of"):
        splines.check_interpolation(None)


# -- the weights over knots (x64) --------------------------------------------------------
T7, N4, NU = 7, 4, 2  # knots at the steps 0, 2, 4, 6


def _gaussians(rng):
    A = rng.normal(size=(NU, NU))
    sigma = A @ A.T + 0.5 * np.eye(NU)
    H = np.stack([(lambda B: B @ B.T + np.eye(NU))(rng.normal(size=(NU, NU))) for _ in range(T7)])
    return sigma, H


@pytest.mark.parametrize("interp", INTERPOLATIONS)
def test_k0_over_knots_is_mppis_weight_over_knots_x64(interp):
    """Williams et al. 2017 over the knots: S~ = S + lambda sum_j theta_m,j' Sigma^-1 eps_j."""
    rng = np.random.default_rng(1)
    basis = splines.make_basis(T7, N4, interp)
    sigma, H = _gaussians(rng)
    prec, lam, K = np.linalg.inv(sigma), 0.7, 64
    theta_m = rng.normal(size=(N4, NU))
    eps = rng.normal(size=(K, N4, NU)) @ np.linalg.cholesky(sigma).T
    V, U_m = basis.phi @ (theta_m + eps), basis.phi @ theta_m
    S = rng.uniform(0, 5, K)
    with jax.enable_x64(True):
        lw = jax.jit(lambda *a: sampler.log_weights(*a, knots=basis))(
            S, V, U_m, prec, lam, 0.0, rng.normal(size=(T7, NU)), H
        )
        w = np.asarray(weights.normalize(lw)[0])
        w_step = np.asarray(weights.normalize(sampler.log_weights(S, V, U_m, prec, lam))[0])
    S_tilde = S + lam * np.einsum("ji,ik,njk->n", theta_m, prec, eps)
    ref = np.exp(-(S_tilde - S_tilde.min()) / lam)
    np.testing.assert_allclose(w, ref / ref.sum(), rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(w_step - w)) > 1e-3  # the per-step densities are another weight


@pytest.mark.parametrize("interp", INTERPOLATIONS)
def test_k1_with_c_equal_to_q_over_knots_is_the_cost_softmax_x64(interp):
    """c over the knots is N(theta_c, G^-1), G = Phi' blockdiag(P_c,t) Phi. With P_c,t =
    Sigma^-1 at the knots' steps and 0 between (every interpolation passes through its
    knots) G = I (x) Sigma^-1, and theta_c is u_c at the knots' steps: set it to theta_m,
    and c = q over the knots, whatever u_c is between them."""
    rng = np.random.default_rng(2)
    basis = splines.make_basis(T7, N4, interp)
    sigma, _ = _gaussians(rng)
    prec, lam, K = np.linalg.inv(sigma), 0.3, 64
    at = np.isin(np.arange(T7), splines.knot_times(T7, N4))
    P_c = np.where(at[:, None, None], prec, 0.0)
    theta_m = rng.normal(size=(N4, NU))
    u_c = rng.normal(size=(T7, NU))
    u_c[at] = theta_m
    V = basis.phi @ (theta_m + rng.normal(size=(K, N4, NU)))
    S = rng.uniform(0, 5, K)
    with jax.enable_x64(True):
        lw = sampler.log_weights(S, V, basis.phi @ theta_m, prec, lam, 1.0, u_c, P_c, knots=basis)
        w = np.asarray(weights.normalize(lw)[0])
    ref = np.exp(-(S - S.min()) / lam)
    np.testing.assert_allclose(w, ref / ref.sum(), rtol=1e-12, atol=1e-15)


def _knot_target(basis, d, k):
    """The Gaussian target over vec(theta) of p^(1-k) c^k exp(-S/lambda) with
    S = sum_t (v_t - a_t)' W (v_t - a_t) at V = Phi theta: precision P* = (1-k) I (x)
    Sigma^-1 + k G / beta + 2 (Phi'Phi (x) W) / lambda, mean P*^-1 (k G theta_c / beta +
    2 sum_t Phi_t (x) W a_t / lambda)."""
    Phi, n = basis.phi, basis.num_knots
    G = sum(np.kron(np.outer(Phi[t], Phi[t]), d["H"][t]) for t in range(T7))
    rhs_c = sum(np.kron(Phi[t], d["H"][t] @ d["u_c"][t]) for t in range(T7))
    theta_c = np.linalg.solve(G, rhs_c)
    P = (1 - k) * np.kron(np.eye(n), np.linalg.inv(d["sigma"])) + k * G / d["beta"]
    P = P + 2 * np.kron(Phi.T @ Phi, d["W"]) / d["lam"]
    lin = (
        k * G @ theta_c / d["beta"]
        + 2 * sum(np.kron(Phi[t], d["W"] @ d["a"][t]) for t in range(T7)) / d["lam"]
    )
    return np.linalg.solve(P, lin).reshape(n, NU)


def _estimate(w, X):
    m = np.einsum("n,nji->ji", w, X)
    return m, np.sqrt(np.einsum("n,nji->ji", w**2, (X - m) ** 2))


@pytest.mark.parametrize("k", [0.0, 0.5, 1.0])
def test_weights_over_knots_estimate_the_gaussian_target_x64(k):
    """A linear-Gaussian problem over the knots (S quadratic in V = Phi theta): samples
    from the mixture of q and C over the knots, weighted with the densities over the
    knots, estimate the target's mean (5 SE). Power: weighted as if all came from q they
    are far off at every k; with the per-step densities (p, q and C per step) they are
    far off where the passive p weighs (k = 0: per step p(Phi theta) has the precision
    Phi'Phi (x) Sigma^-1, not I (x) Sigma^-1)."""
    rng = np.random.default_rng(3)
    basis = splines.make_basis(T7, N4, "cubic")
    sigma, H = _gaussians(rng)
    d = dict(sigma=sigma, H=H, beta=0.5, lam=2.0, W=np.array([[0.4, 0.05], [0.05, 0.2]]))
    d["a"], d["u_c"] = rng.normal(size=(T7, NU)), 0.5 * rng.normal(size=(T7, NU)) + 1.0
    theta_m = 0.5 * rng.normal(size=(N4, NU)) - 0.5  # q off the target, as C is not
    mu = _knot_target(basis, d, k)
    n, share = 300_000, 0.3
    num_q, num_c, s = sampler.split_mixture(n, share)
    with jax.enable_x64(True):
        noise = sampler.Noise(*(jnp.asarray(x, jnp.float64) for x in sampler.make_noise(sigma, NU)))
        U_m = jnp.asarray(basis.phi @ theta_m)
        u_c, P_c = jnp.asarray(d["u_c"]), jnp.asarray(H / d["beta"])

        @jax.jit
        def run(key):
            prop = sampler.knot_proposal(basis, u_c, jnp.asarray(H), d["beta"])
            V, used = sampler.sample_mixture(key, U_m, noise, prop, num_q, num_c, knots=basis)
            S = jnp.einsum("nti,ij,ntj->n", V - d["a"], d["W"], V - d["a"], precision="highest")
            args = (S, V, U_m, noise.precision, d["lam"], k, u_c, P_c)
            lw = sampler.log_weights(*args, proposal=prop, share=s, knots=basis)
            lw_q = sampler.log_weights(*args, knots=basis)  # as if all came from q
            lw_step = sampler.log_weights(
                *args, proposal=sampler.ilqg_proposal(u_c, H, d["beta"]), share=s
            )
            return V, used, *(weights.normalize(x)[0] for x in (lw, lw_q, lw_step))

        V, used, w, w_q, w_step = run(jax.random.PRNGKey(0))
        theta = np.asarray(splines.project(basis, V))
    assert bool(used)
    m, se = _estimate(np.asarray(w), theta)
    assert np.all(np.abs(m - mu) < 5 * se), (m, mu, se)
    assert np.all(se < 0.02)  # power: an error of 0.1 would fail
    m_q, se_q = _estimate(np.asarray(w_q), theta)
    assert np.max(np.abs(m_q - mu) / se_q) > 30
    if k == 0.0:
        m_step, se_step = _estimate(np.asarray(w_step), theta)
        assert np.max(np.abs(m_step - mu) / se_step) > 10


def test_knot_proposal_is_c_restricted_to_the_knots_x64():
    """Draws from C over the knots have mean theta_c and covariance beta G^-1 (5 SE): the
    restriction of the per-step C to the knots' plans, not its least-squares image
    Phi^+ C (covariance beta Phi^+ blockdiag(Quu^-1) Phi^+')."""
    rng = np.random.default_rng(4)
    basis = splines.make_basis(T7, N4, "linear")
    _, H = _gaussians(rng)
    u_c, beta, n = rng.normal(size=(T7, NU)), 0.5, 200_000
    with jax.enable_x64(True):
        prop = jax.jit(sampler.knot_proposal)(basis, jnp.asarray(u_c), jnp.asarray(H), beta)
        V = jax.jit(lambda key, p: sampler.sample_ilqg(key, p, n, knots=basis))(
            jax.random.PRNGKey(5), prop
        )
        theta = np.asarray(splines.project(basis, V)).reshape(n, -1)
    assert bool(prop.valid)
    G = sum(np.kron(np.outer(basis.phi[t], basis.phi[t]), H[t]) for t in range(T7))
    cov = beta * np.linalg.inv(G)
    se_mean = np.sqrt(np.diag(cov) / n)
    se_cov = np.sqrt((cov**2 + np.outer(np.diag(cov), np.diag(cov))) / n)
    np.testing.assert_array_less(np.abs(theta.mean(0) - np.ravel(prop.mean)), 5 * se_mean)
    np.testing.assert_array_less(np.abs(np.cov(theta.T) - cov), 5 * se_cov)
    image = np.kron(basis.pinv, np.eye(NU))  # vec(V) -> vec(Phi^+ V)
    blocks = np.zeros((T7 * NU, T7 * NU))
    for t in range(T7):
        blocks[t * NU : (t + 1) * NU, t * NU : (t + 1) * NU] = beta * np.linalg.inv(H[t])
    pushed = image @ blocks @ image.T
    assert np.max(np.abs(np.cov(theta.T) - pushed) / se_cov) > 50


def test_density_ratio_over_knots_in_closed_form_x64():
    rng = np.random.default_rng(6)
    basis = splines.make_basis(T7, N4, "cubic")
    sigma, H = _gaussians(rng)
    u_c, beta, K = rng.normal(size=(T7, NU)), 0.7, 5
    theta, theta_m = rng.normal(size=(K, N4, NU)), rng.normal(size=(N4, NU))
    V, U_m, prec = basis.phi @ theta, basis.phi @ theta_m, np.linalg.inv(sigma)
    s = 0.25
    with jax.enable_x64(True):
        prop = sampler.knot_proposal(basis, jnp.asarray(u_c), jnp.asarray(H), beta)
        r = jax.jit(lambda *a: sampler.log_density_ratio(*a, knots=basis))(V, U_m, prec, prop)
        corr = jax.jit(lambda *a: sampler.mixture_correction(*a, knots=basis))(
            V, U_m, prec, prop, s
        )
    G = sum(np.kron(np.outer(basis.phi[t], basis.phi[t]), H[t]) for t in range(T7))
    theta_c = np.linalg.solve(G, sum(np.kron(basis.phi[t], H[t] @ u_c[t]) for t in range(T7)))
    ref = np.zeros(K)
    for i in range(K):
        dc = theta[i].ravel() - theta_c
        ref[i] = -0.5 * dc @ G @ dc / beta + 0.5 * np.linalg.slogdet(G / beta)[1]
        for j in range(N4):
            dq = theta[i, j] - theta_m[j]
            ref[i] += 0.5 * dq @ prec @ dq - 0.5 * np.linalg.slogdet(prec)[1]
    np.testing.assert_allclose(r, ref, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(corr, -np.log((1 - s) + s * np.exp(ref)), rtol=1e-11, atol=1e-11)
    f32 = [jnp.asarray(x, jnp.float32) for x in (V, U_m, prec, u_c, H)]
    per_step = sampler.ilqg_proposal(f32[3], f32[4], beta)
    with pytest.raises(ValueError, match="proposal: with knots the proposal C must be over"):
        sampler.log_density_ratio(*f32[:3], per_step, knots=basis)
    with pytest.raises(ValueError, match="a KnotProposal is a density over knots"):
        sampler.log_density_ratio(*f32[:3], sampler.knot_proposal(basis, f32[3], f32[4], beta))


def test_ilqg_distance_and_the_ratio_rule_over_knots_x64():
    """q_i over the knots is (theta_i - theta_c)' G (theta_i - theta_c): the per-step
    distance at Phi theta_i less the constant r (what the knots cannot follow of u_c);
    beta_rule="ratio" reads it."""
    rng = np.random.default_rng(7)
    basis = splines.make_basis(T7, N4, "cubic")
    sigma, H = _gaussians(rng)
    K, k, lam, ratio = 16, 0.8, 0.5, 2.0
    u_c, theta = rng.normal(size=(T7, NU)), rng.normal(size=(K, N4, NU))
    V, U_m, S = basis.phi @ theta, basis.phi @ rng.normal(size=(N4, NU)), rng.uniform(0, 3, K)
    with jax.enable_x64(True):
        q = jax.jit(lambda *a: sampler.ilqg_distance(*a, knots=basis))(V, u_c, H)
        noise = sampler.Noise(*(jnp.asarray(x, jnp.float64) for x in sampler.make_noise(sigma, NU)))
        out = jax.jit(
            lambda S, V, U_m, u_c, H: sampler.weigh(
                S, V, U_m, noise, lam, k, u_c, hessian_c=H, beta=1.0, beta_rule="ratio",
                kl_ratio=ratio, knots=basis,
            )
        )(S, V, U_m, u_c, H)  # fmt: skip
        per_step = np.asarray(sampler.ilqg_distance(*(jnp.asarray(a) for a in (V, u_c, H))))
    G = sum(np.kron(np.outer(basis.phi[t], basis.phi[t]), H[t]) for t in range(T7))
    theta_c = np.linalg.solve(G, sum(np.kron(basis.phi[t], H[t] @ u_c[t]) for t in range(T7)))
    e = theta.reshape(K, -1) - theta_c
    np.testing.assert_allclose(q, np.einsum("ki,ij,kj->k", e, G, e), rtol=1e-11)
    r = per_step - np.asarray(q)
    np.testing.assert_allclose(r, r[0], rtol=1e-9)
    assert r[0] > 1e-3  # u_c is off the knots' plans
    want = k * np.ptp(np.asarray(q)) / (2 * ratio * np.ptp(S) / lam)
    np.testing.assert_allclose(out.beta, want, rtol=1e-10)


# -- the controller ----------------------------------------------------------------------
T = 6
GOAL = jnp.array([0.5, -0.3, 0.0, 0.0])
X = jnp.array([0.1, 0.0, 0.2, -0.1])
U0 = 0.2 * jnp.ones((T, 2)) + 0.1 * jnp.arange(T)[:, None] * jnp.array([1.0, -1.0])
INTO = dict(
    num_samples=10, lambda_=20.0, beta=0.5, k=0.7, noise_sigma=0.3, candidates=True,
    proposal_share=0.5, proposal_feedback=False,
)  # fmt: skip
MPPI = dict(num_samples=6, lambda_=20.0, noise_sigma=0.3, use_ilqg=False, k=0.0)
TRACES = {"n": 0}


@pytest.fixture(scope="module")
def task():
    return point_mass_goal_task(T, GOAL)


@pytest.fixture(scope="module")
def steps_fn(task):
    """One program of several steps from the same state and key: InTO (candidates, the
    mixture over the knots) and MPPI, per step and with a knot at every step; InTO and
    naive's sampling around u_iLQG over 3 cubic knots."""

    def steps(U, key):
        TRACES["n"] += 1  # once per trace

        def explain(knots, interpolation="zero", **kw):
            c = sampler_controller(task, knots=knots, interpolation=interpolation, **kw)
            return c.explain(PlanState(U), X, key)

        return dict(
            into=explain(None, **INTO),
            into_T=explain(T, **INTO),
            mppi=explain(None, **MPPI),
            mppi_T=explain(T, **MPPI),
            into_3=explain(3, "cubic", **INTO),
            naive_3=explain(3, "cubic", **{**INTO, "k": 0.0, "sample_around": "ilqg"}),
        )

    return fast_jit(steps)


@pytest.fixture(scope="module")
def steps(steps_fn):
    return steps_fn(U0, jax.random.PRNGKey(3))


def test_a_knot_at_every_step_gives_the_per_step_controller(steps):
    """Phi = I (every interpolation, test above): the same samples, weights and plan to
    rounding, the mixture over the knots included (its draws of z [K, T nu] are the
    per-step draws [K, T, nu] reshaped; G = blockdiag(Quu_t))."""
    for name in ("into", "mppi"):
        a, b = steps[name], steps[name + "_T"]
        assert b.knots is not None and a.knots is None
        np.testing.assert_allclose(b.V, a.V, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(b.costs, a.costs, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(b.log_weights, a.log_weights, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(b.weights, a.weights, rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(b.plan, a.plan, rtol=1e-5, atol=1e-6)
    assert float(steps["into"].share) == 0.5 and bool(steps["into_T"].info.mixture_used)
    for name in ("into", "mppi"):  # the weights blend: the plans compared are weighted means
        assert float(jnp.max(steps[name].weights)) < 0.99, name


def test_samples_candidates_and_mean_are_plans_of_the_knots(steps):
    s = steps["into_3"]
    basis = s.knots
    phi, pinv = np.asarray(basis.phi), np.asarray(basis.pinv)
    V = np.asarray(s.V)
    np.testing.assert_allclose(np.einsum("tj,jk,nku->ntu", phi, pinv, V), V, atol=2e-6)
    np.testing.assert_allclose(s.U_m, phi @ pinv @ np.asarray(U0), atol=1e-6)
    np.testing.assert_allclose(V[0], phi @ pinv @ np.asarray(U0), atol=1e-6)  # the previous plan
    # u_iLQG's candidate: the Quu-weighted projection (c's mean over the knots).
    theta_c = splines.weighted_projection(basis, s.ilqg.U, s.hessian_c).theta
    np.testing.assert_allclose(V[1], phi @ np.asarray(theta_c), atol=1e-5)
    assert np.max(np.abs(V[1] - np.asarray(s.ilqg.U))) > 1e-3  # not u_iLQG itself
    # Samples from C over the knots, weights from the knots' densities.
    kinds = np.asarray(s.info.decision.winner_kind)
    assert kinds in (0, 1, 2, 3) and bool(s.info.mixture_used)
    assert isinstance(s.proposal, sampler.KnotProposal)
    lw = jax.jit(lambda s: sampler.log_weights(
        s.costs, s.V, s.U_m, s.noise_precision, s.lambda_, s.k, s.ilqg.U, s.hessian_c / s.beta,
        proposal=s.proposal, share=s.share, knots=s.knots,
    ))(s)  # fmt: skip
    shift = lambda a: np.asarray(a) - np.max(np.asarray(a))  # noqa: E731
    np.testing.assert_allclose(shift(lw), shift(s.log_weights), rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(jax.jit(reweight)(s).weights, s.weights, rtol=1e-4, atol=1e-6)
    # sample_around="ilqg": the sampling mean is u_iLQG's projection.
    n = steps["naive_3"]
    theta_n = splines.weighted_projection(n.knots, n.ilqg.U, n.hessian_c).theta
    np.testing.assert_allclose(n.U_m, phi @ np.asarray(theta_n), atol=1e-5)


def test_the_knots_program_does_not_retrace(steps, steps_fn):
    assert TRACES["n"] == 1
    steps_fn(U0 + 0.1, jax.random.PRNGKey(4))
    assert TRACES["n"] == 1


def test_cem_over_knots(task):
    def step(knots, interpolation="linear"):
        c = cem(
            task,
            num_samples=8,
            num_elites=3,
            iterations=2,
            knots=knots,
            interpolation=interpolation,
        )
        return c.step(c.init(U0), X, jax.random.PRNGKey(2))

    (u, s, info), (u_T, s_T, info_T), (u_3, s_3, _) = fast_jit(
        lambda: [step(None), step(T), step(3, "cubic")]
    )()
    np.testing.assert_allclose(u_T, u, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(s_T.U, s.U, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(s_T.std, s.std, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(info_T.sample_costs, info.sample_costs, rtol=1e-5)
    # Over 3 knots the mean (before the shift: the applied control, then the state's
    # plan less its appended zero) is a plan of the knots; the per-step mean is not.
    P = (lambda b: b.phi @ b.pinv)(splines.make_basis(T, 3, "cubic"))

    def mean(u, state):
        return np.concatenate([np.asarray(u)[None], np.asarray(state.U)[:-1]])

    np.testing.assert_allclose(mean(u_3, s_3), P @ mean(u_3, s_3), atol=1e-5)
    assert np.max(np.abs(mean(u, s) - P @ mean(u, s))) > 1e-3
    assert bool(jnp.all(jnp.isfinite(s_3.std))) and float(jnp.min(s_3.std)) >= 0.05 - 1e-7


# -- checks, batches, the registry and the CLI --------------------------------------------
def test_settings_are_checked_and_the_feedback_proposal_refused(task):
    with pytest.raises(ValueError, match=r"knots: must be an integer in \[2, 6\]"):
        sampler_controller(task, **MPPI, knots=1)
    with pytest.raises(TypeError, match="knots: expected None or an integer"):
        sampler_controller(task, **MPPI, knots=2.5)
    with pytest.raises(ValueError, match="interpolation: must be one of"):
        sampler_controller(task, **MPPI, knots=3, interpolation="quadratic")
    with pytest.raises(ValueError, match="interpolation: must be one of"):
        cem(task, num_samples=4, num_elites=2, interpolation="quadratic")
    with pytest.raises(ValueError, match=r"knots: must be an integer in \[2, 6\]"):
        cem(task, num_samples=4, num_elites=2, knots=7)
    feedback = {**INTO, "proposal_feedback": True}
    with pytest.raises(
        ValueError, match="proposal_feedback: .*with knots=3 pass proposal_feedback=False"
    ):
        sampler_controller(task, **feedback, knots=3)
    sampler_controller(task, **{**feedback, "proposal_share": 0.0}, knots=3)  # no C: fine


def test_batch_forms_refuse_variants_of_other_knots():
    a = dict(num_samples=8, lambda_=0.1, use_ilqg=False, k=0.0)
    with pytest.raises(
        ValueError, match="knots: the variants differ in 'knots', which sets the shapes"
    ):
        sampling.batch_forms([a, {**a, "knots": 4}])
    with pytest.raises(ValueError, match="interpolation: the variants differ in 'interpolation'"):
        sampling.batch_forms([{**a, "knots": 4}, {**a, "knots": 4, "interpolation": "zero"}])
    static, cols = sampling.batch_forms([{**a, "knots": 4}, {**a, "knots": 4, "lambda_": 0.5}])
    assert static["knots"] == 4 and sorted(cols) == ["lambda_"]


def test_the_registry_takes_knots(task):
    for method in ("into", "mppi", "naive", "ps", "into-adaptive", "cem"):
        assert {"knots", "interpolation"} <= set(into_jax.methods.valid_keys(method)), method
    into_jax.make_controller("mppi", task, num_samples=8, lambda_=1.0, knots=4)
    into_jax.make_controller("into", task, num_samples=8, beta=1.0, lambda_=1.0, knots=4,
                             proposal_feedback=False)  # fmt: skip
    with pytest.raises(TypeError, match="knots: expected int | None, got '4'"):
        into_jax.make_controller("mppi", task, num_samples=8, lambda_=1.0, knots="4")


@pytest.mark.parametrize(
    "method, text",
    [
        ("mppi[knots=1]", r"knots: must be an integer in [2, 75]"),
        ("into[knots=4]", "proposal_feedback: samples from C under iLQG's feedback policy"),
        ("mppi[interpolation=quadratic]", "interpolation: must be one of"),
    ],
)
def test_the_cli_refuses_bad_knots_with_exit_2(method, text, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["run", "--tasks", "cartpole", "--methods", method, "--seeds", "1",
                  "--out", str(tmp_path / "bad")])  # fmt: skip
    assert e.value.code == 2
    assert text in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


@pytest.mark.slow  # a cold compile of the cartpole's episode: about a minute
def test_the_cli_runs_mppi_over_knots(tmp_path, cli_cache_dir):
    out = tmp_path / "run"
    argv = ["run", "--tasks", "cartpole", "--methods", "mppi[knots=4]", "--seeds", "1",
            "--episode-steps", "3", "--step-timing-calls", "0", "--no-progress"]  # fmt: skip
    assert cli.main([*argv, "--out", str(out)]) == 0
    (record,) = read_records(out)
    assert record["label"] == "mppi[knots=4]" and record["steps"] == 3
    pair = json.loads((out / "manifest.json").read_text())["pairs"]["cartpole__mppi[knots=4]"]
    # The interpolation at its default is not recorded (benchmarks/spec.py, ADDED_LATER).
    assert pair["effective_hyperparameters"]["knots"] == 4
    assert "interpolation" not in pair["effective_hyperparameters"]


@pytest.mark.slow  # 100k samples in x64: about 40 s of CPU (the weights' own test is fast)
def test_the_controllers_weights_over_knots_estimate_the_gaussian_target_x64(task):
    """The controller's own step over 3 cubic knots, with half its noisy samples from C
    over the knots: its weights estimate the mean of the target p^(1-k) c^k exp(-S/lambda)
    over the knots (Gaussian: the point mass is linear and its costs quadratic, so S is
    quadratic in theta). Power: the same samples weighted as if all came from q are far
    off."""
    K, k, lam, beta = 100_000, 0.7, 2.0, 0.5
    settings = dict(lambda_=lam, beta=beta, k=k, noise_sigma=0.3, proposal_share=0.5)
    with jax.enable_x64(True):
        x0, U = X.astype(jnp.float64), U0.astype(jnp.float64)
        ctrl = sampler_controller(task, num_samples=K, knots=3, proposal_feedback=False, **settings)
        s = jax.jit(ctrl.explain)(PlanState(U), x0, jax.random.PRNGKey(11))
        basis = s.knots

        def S(theta):  # the inference cost of the knots' plan
            return rollout(task, x0, splines.interpolate(basis, theta.reshape(3, 2))).inference_cost

        zero = jnp.zeros(3 * 2)
        H_S, g_S = jax.hessian(S)(zero), jax.grad(S)(zero)
        G = splines.knot_precision(basis, s.hessian_c)
        theta_c = splines.weighted_projection(basis, s.ilqg.U, s.hessian_c).theta
        w_q = weights.normalize(
            sampler.log_weights(
                s.costs, s.V, s.U_m, s.noise_precision, s.lambda_, s.k, s.ilqg.U,
                s.hessian_c / s.beta, knots=basis,
            )
        )[0]  # fmt: skip
        theta = np.asarray(splines.project(basis, s.V))
    assert bool(s.info.mixture_used) and float(s.share) == pytest.approx(0.5)
    assert isinstance(s.proposal, sampler.KnotProposal) and float(s.k) == k
    prior = (1 - k) * np.kron(np.eye(3), np.asarray(s.noise_precision)) + k * np.asarray(G) / beta
    lin = k * np.asarray(G) @ np.ravel(theta_c) / beta
    mu = np.linalg.solve(np.asarray(H_S) / lam + prior, lin - np.asarray(g_S) / lam).reshape(3, 2)
    m, se = _estimate(np.asarray(s.weights), theta)
    assert np.all(np.abs(m - mu) < 5 * se), (m, mu, se)
    assert np.all(se < 0.01)  # the check has power: an error of 0.05 would fail
    m_q, _ = _estimate(np.asarray(w_q), theta)  # degenerate weights: their SE is no guide
    assert np.max(np.abs(m_q - mu)) > 50 * np.max(se)
