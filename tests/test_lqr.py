"""The backward pass and its box QP (``into_jax.lqr``) against NumPy references."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from linear_models import lqr_plan, riccati

from into_jax import ilqg, lqr
from into_jax.derivatives import CostDerivatives


def test_box_qp_matches_bruteforce_and_unconstrained_newton():
    H = jnp.array([[2.0, 0.5], [0.5, 1.0]])
    g = jnp.array([-3.0, 0.2])
    x, free, _ = jax.jit(lqr.box_qp)(
        H, g, -jnp.inf * jnp.ones(2), jnp.inf * jnp.ones(2), jnp.zeros(2)
    )
    np.testing.assert_allclose(x, -np.linalg.solve(H, g), rtol=1e-6)
    assert bool(jnp.all(free))
    lo, hi = jnp.array([-1.0, -1.0]), jnp.array([1.0, 1.0])
    x, free, _ = jax.jit(lqr.box_qp)(H, g, lo, hi, jnp.zeros(2))
    grid = np.stack(np.meshgrid(np.linspace(-1, 1, 801), np.linspace(-1, 1, 801)), -1).reshape(
        -1, 2
    )
    vals = 0.5 * np.einsum("ni,ij,nj->n", grid, H, grid) + grid @ np.asarray(g)
    best = grid[np.argmin(vals)]
    np.testing.assert_allclose(np.asarray(x), best, atol=3e-3)
    assert bool(free[1]) and not bool(free[0])  # x0 hits its upper bound


def _random_qps(n_cases, n, seed, scale=3.0):
    rng = np.random.default_rng(seed)
    Ms = rng.normal(size=(n_cases, n, n))
    H = Ms @ np.swapaxes(Ms, 1, 2) + 0.1 * np.eye(n)
    return H, rng.normal(size=(n_cases, n)) * scale


BOX = (np.array([-1.0, -0.5, -np.inf]), np.array([1.0, np.inf, 0.3]))


def _kkt_residual(H, g, x, lo, hi):
    """``|x - clip(x - (Hx + g), lo, hi)|`` per QP: zero exactly at the optimum of the
    convex QP (free rows: zero gradient; rows at a bound: the gradient points out)."""
    grad = np.einsum("nij,nj->ni", H, x) + g
    return np.max(np.abs(x - np.clip(x - grad, lo, hi)), axis=-1), grad


@pytest.fixture(scope="module")
def box_qp_x64():
    with jax.enable_x64(True):
        lo, hi = BOX
        solve = jax.jit(jax.vmap(lambda H, g: lqr._box_qp(H, g, lo, hi, jnp.zeros(3))))
        H, g = _random_qps(200, 3, seed=1)
        return solve.lower(jnp.asarray(H), jnp.asarray(g)).compile()


def test_box_qp_satisfies_the_kkt_conditions_where_it_stops_early_x64(box_qp_x64):
    """Where the projected-Newton loop exits before ``BOX_QP_ITERATIONS`` (its exit
    test), the result is the QP's optimum: the KKT residual is zero to rounding. Where
    it runs out of iterations it has stalled (see the xfail below); its point is still
    in the box and no worse than the start ``0``."""
    H, g = _random_qps(200, 3, seed=1)
    lo, hi = BOX
    with jax.enable_x64(True):
        x, free, _, iterations = box_qp_x64(jnp.asarray(H), jnp.asarray(g))
        assert x.dtype == jnp.float64
    x, free, iterations = np.asarray(x), np.asarray(free), np.asarray(iterations)
    residual, grad = _kkt_residual(H, g, x, lo, hi)
    early = iterations < lqr.BOX_QP_ITERATIONS
    assert early.sum() >= 190
    np.testing.assert_allclose(residual[early], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.where(free, grad, 0.0)[early], 0.0, atol=1e-12)
    at_bound = (x <= lo) | (x >= hi)
    assert np.array_equal(~free[early], at_bound[early])
    assert at_bound[early].sum() >= 100 and (~at_bound[early]).sum() >= 100  # both kinds
    assert np.all((x >= lo) & (x <= hi))
    values = 0.5 * np.einsum("ni,nij,nj->n", x, H, x) + np.einsum("ni,ni->n", g, x)
    assert np.all(values <= 0.0)


@pytest.mark.xfail(strict=True, reason="projected Newton stalls on some QPs (nu >= 2)")
def test_box_qp_reaches_the_optimum_on_every_qp_x64(box_qp_x64):
    """A known limitation: from an interior point whose Newton step leaves the box,
    every step of the projected line search can be worse than staying, and the loop
    stalls there, short of the optimum: 2 of these 200 QPs (nos. 30 and 79: objectives
    -1.62 and -0.65 where the optima, by enumerating the active sets, are -2.02 and
    -4.92). Strict: this fails until that is fixed."""
    H, g = _random_qps(200, 3, seed=1)
    with jax.enable_x64(True):
        x = np.asarray(box_qp_x64(jnp.asarray(H), jnp.asarray(g))[0])
    np.testing.assert_allclose(_kkt_residual(H, g, x, *BOX)[0], 0.0, atol=1e-12)


@pytest.mark.parametrize("unroll", [8, 2])
def test_unrolled_box_qp_equals_the_while_loop(unroll):
    """``unroll = n``: n masked iterations give the while loop's iterates wherever it
    stops within n trips (bit for bit), on random QPs with and without active bounds."""
    H, g = _random_qps(40, 3, seed=0)
    H, g = jnp.asarray(H, jnp.float32), jnp.asarray(g, jnp.float32)
    lo, hi = -jnp.ones(3), jnp.ones(3)

    def solve(unroll):
        return jax.jit(jax.vmap(lambda H, g: lqr._box_qp(H, g, lo, hi, jnp.zeros(3), unroll)))(H, g)

    ref, got = solve(None), solve(unroll)
    within = np.asarray(ref[3]) <= unroll
    assert within.sum() >= 10 and np.any(np.asarray(ref[3])[within] >= 2)  # bounds active
    for a, b in zip(ref[:3], got[:3], strict=True):
        np.testing.assert_array_equal(np.asarray(a)[within], np.asarray(b)[within])
    np.testing.assert_array_equal(np.asarray(got[3])[within], np.asarray(ref[3])[within])


def test_box_qp_unroll_resolution_and_bad_values_are_named():
    # "auto": the while loop on the CPU (CI), BOX_QP_ITERATIONS unrolled on accelerators.
    assert jax.default_backend() == "cpu"
    assert lqr.resolve_box_qp_unroll("auto") is None
    assert lqr.resolve_box_qp_unroll(None) is None
    assert lqr.resolve_box_qp_unroll(3) == 3
    assert ilqg.ILQGParams().box_qp_unroll == "auto"
    assert ilqg.make_params(box_qp_unroll=2).box_qp_unroll == 2
    assert ilqg.make_params(box_qp_unroll=None).box_qp_unroll is None
    A, B = jnp.zeros((1, 2, 2)), jnp.zeros((1, 2, 1))
    cost = CostDerivatives(
        jnp.zeros((2, 2)),
        jnp.zeros((1, 1)),
        jnp.zeros((2, 2, 2)),
        jnp.ones((1, 1, 1)),
        jnp.zeros((1, 1, 2)),
        jnp.zeros((), bool),
    )
    for bad in (0, -1, True, "8", "Auto", 2.0):
        with pytest.raises(ValueError, match="box_qp_unroll: must be"):
            lqr.resolve_box_qp_unroll(bad)
        with pytest.raises(ValueError, match="box_qp_unroll: must be"):
            ilqg.make_params(box_qp_unroll=bad)
        with pytest.raises(ValueError, match="box_qp_unroll: must be"):
            lqr.backward_pass(A, B, cost, 0.0, -jnp.ones((1, 1)), jnp.ones((1, 1)), bad)


def test_backward_pass_is_the_riccati_recursion_x64():
    """Unbounded, ``mu = 0``, on ``x' = A x + B u`` with ``J = sum x'Qx + u'Ru +
    x_T'Q_T x_T`` expanded at a nominal ``(X, U)``: the gains are LQR's ``K_t`` and
    ``Quu = 2 (R + B'P B)`` (the cost's Hessians are ``2Q``, ``2R``); the step
    ``u_t = U_t + k_t + K_t (x_t - X_t)`` rolled out is the LQR plan."""
    rng = np.random.default_rng(3)
    nx, nu, T = 3, 2, 9
    A = np.eye(nx) + 0.2 * rng.normal(size=(nx, nx))
    B = rng.normal(size=(nx, nu))
    M = rng.normal(size=(nx, nx))
    Q, R, Q_T = M @ M.T + 0.1 * np.eye(nx), np.diag([0.3, 1.5]), 5 * np.eye(nx)
    x0, U = rng.normal(size=nx), rng.normal(size=(T, nu))
    X = [x0]
    for u in U:
        X.append(A @ X[-1] + B @ u)
    X = np.array(X)
    cost = CostDerivatives(
        lx=2 * np.concatenate([X[:-1] @ Q, X[-1:] @ Q_T]),
        lu=2 * U @ R,
        lxx=np.concatenate([np.broadcast_to(2 * Q, (T, nx, nx)), 2 * Q_T[None]]),
        luu=np.broadcast_to(2 * R, (T, nu, nu)),
        lux=np.zeros((T, nu, nx)),
        nonfinite=np.zeros((), bool),
    )
    gains, curvature = riccati(A, B, Q, R, Q_T, T)
    with jax.enable_x64(True):
        inf = jnp.full((T, nu), jnp.inf)
        bp = jax.jit(lqr.backward_pass)(
            jnp.broadcast_to(A, (T, nx, nx)),
            jnp.broadcast_to(B, (T, nx, nu)),
            jax.tree.map(jnp.asarray, cost),
            jnp.zeros(()),
            -inf,
            inf,
        )
        assert bp.K.dtype == jnp.float64
    assert bool(bp.success) and bool(jnp.all(bp.free))
    np.testing.assert_allclose(np.asarray(bp.K), gains, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.asarray(bp.Quu), 2 * curvature, rtol=1e-10, atol=1e-12)
    k, K = np.asarray(bp.k), np.asarray(bp.K)
    x, U_new = x0, []
    for t in range(T):
        U_new.append(U[t] + k[t] + K[t] @ (x - X[t]))
        x = A @ x + B @ U_new[-1]
    np.testing.assert_allclose(np.array(U_new), lqr_plan(A, B, gains, x0)[0], rtol=1e-9, atol=1e-11)
