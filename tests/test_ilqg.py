"""iLQG against closed-form references (x64), and its guards."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit
from linear_models import POINT_MASS_XML, analytic_AB

from into_jax import ilqg, lqr, make_task

T = 20
Q = np.diag([1.0, 2.0, 0.1, 0.1])
Q_T = np.diag([50.0, 50.0, 5.0, 5.0])
R = np.diag([0.3, 0.5])
X0 = np.array([1.0, -0.5, 0.2, 0.3])


def _lq_task():
    Qj, QTj, Rj = jnp.asarray(Q), jnp.asarray(Q_T), jnp.asarray(R)
    return make_task(
        POINT_MASS_XML,
        running_cost=lambda x, u: x @ Qj.astype(x.dtype) @ x + u @ Rj.astype(u.dtype) @ u,
        terminal_cost=lambda x: x @ QTj.astype(x.dtype) @ x,
        success=lambda x: jnp.linalg.norm(x) < 1e-2,
        horizon=T,
        episode_steps=50,
        x0=X0,
    )


def riccati_lqr(A, B, x0):
    """Finite-horizon discrete LQR for sum x'Qx + u'Ru + x_T' Q_T x_T: the plan ``U``."""
    P = Q_T
    gains = []
    for _ in range(T):
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ A + A.T @ P @ B @ K
        gains.append(K)
    gains = gains[::-1]
    x, U = x0, []
    for K in gains:
        u = K @ x
        U.append(u)
        x = A @ x + B @ u
    return np.array(U)


def test_one_iteration_reaches_lqr_optimum_x64():
    A, B = analytic_AB()
    U_star = riccati_lqr(A, B, X0)
    with jax.enable_x64(True):
        task = _lq_task()
        params = ilqg.make_params(iterations=1, mu_init=0.0, mu_min=0.0)
        result = fast_jit(lambda x, U: ilqg.solve(task, x, U, params))(
            jnp.asarray(X0), jnp.zeros((T, 2))
        )
        assert result.U.dtype == jnp.float64
    assert bool(result.accepted) and bool(result.backward_pass_ok)
    np.testing.assert_allclose(np.asarray(result.U), U_star, rtol=1e-8, atol=1e-10)
    # The quadratic model is exact for LQ problems: predicted = actual reduction.
    with jax.enable_x64(True):
        from into_jax.rollout import rollout

        cost0 = rollout(task, jnp.asarray(X0), jnp.zeros((T, 2))).smooth_cost
    np.testing.assert_allclose(
        float(result.expected_reduction), float(cost0 - result.cost), rtol=1e-8
    )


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


@pytest.mark.parametrize("unroll", [8, 2])
def test_unrolled_box_qp_equals_the_while_loop(monkeypatch, unroll):
    """``BOX_QP_UNROLL = n``: n masked iterations give the while loop's iterates wherever
    it stops within n trips (bit for bit), on random QPs with and without active bounds."""
    rng = np.random.default_rng(0)
    cases = []
    for _ in range(40):
        M = rng.normal(size=(3, 3))
        cases.append((M @ M.T + 0.1 * np.eye(3), rng.normal(size=3) * 3))
    H = jnp.asarray(np.stack([c[0] for c in cases]), jnp.float32)
    g = jnp.asarray(np.stack([c[1] for c in cases]), jnp.float32)
    lo, hi = -jnp.ones(3), jnp.ones(3)

    def solve(H, g):
        return lqr._box_qp(H, g, lo, hi, jnp.zeros(3))

    ref = jax.jit(jax.vmap(solve))(H, g)
    monkeypatch.setattr(lqr, "BOX_QP_UNROLL", unroll)
    got = jax.jit(jax.vmap(solve))(H, g)
    within = np.asarray(ref[3]) <= unroll
    assert within.sum() >= 10 and np.any(np.asarray(ref[3])[within] >= 2)  # bounds active
    for a, b in zip(ref[:3], got[:3], strict=True):
        np.testing.assert_array_equal(np.asarray(a)[within], np.asarray(b)[within])
    np.testing.assert_array_equal(np.asarray(got[3])[within], np.asarray(ref[3])[within])


def test_box_qp_unroll_auto_is_the_while_loop_on_the_cpu_and_bad_values_are_named(monkeypatch):
    # "auto": the while loop on the CPU (CI), BOX_QP_ITERATIONS unrolled on accelerators.
    assert jax.default_backend() == "cpu" and lqr.BOX_QP_UNROLL == "auto"
    assert lqr.box_qp_unroll() is None
    monkeypatch.setattr(lqr, "BOX_QP_UNROLL", 3)
    assert lqr.box_qp_unroll() == 3
    for bad in (0, True, "8", 2.0):
        monkeypatch.setattr(lqr, "BOX_QP_UNROLL", bad)
        with pytest.raises(ValueError, match="BOX_QP_UNROLL: must be"):
            lqr.box_qp_unroll()


@pytest.fixture(scope="module")
def cartpole_solve():
    import tasks

    task = tasks.get("cartpole", horizon=30)
    params = ilqg.make_params(iterations=5)
    return task, fast_jit(lambda x, U: ilqg.solve(task, x, U, params))


def test_ilqg_respects_control_limits_and_improves_cartpole(cartpole_solve):
    from into_jax.rollout import rollout

    task, solve = cartpole_solve
    r = solve(task.x0, jnp.zeros((30, 1)))
    cost0 = float(rollout(task, task.x0, jnp.zeros((30, 1))).smooth_cost)
    assert float(r.cost) < cost0
    assert bool(jnp.all(jnp.abs(r.U) <= 1.0 + 1e-6))
    assert bool(jnp.any(jnp.abs(r.U) > 0.999))  # the swing-up saturates: limits are active
    assert r.K.shape == (30, 1, 4) and r.k.shape == (30, 1) and r.Quu.shape == (30, 1, 1)
    assert bool(jnp.all(r.Quu[:, 0, 0] > 0))
    assert 1 <= int(r.iterations) <= 5
    assert bool(r.backward_pass_ok)


def test_ilqg_guards_nan_warm_start_and_state(cartpole_solve):
    task, solve = cartpole_solve
    U_bad = jnp.zeros((30, 1)).at[3].set(jnp.nan)
    r = solve(task.x0, U_bad)
    assert bool(jnp.all(jnp.isfinite(r.U)))
    r = solve(task.x0.at[1].set(jnp.nan), jnp.zeros((30, 1)))
    assert bool(jnp.all(jnp.isfinite(r.U)))
    assert bool(r.nonfinite) and not bool(r.accepted)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(iterations=0), "iterations"),
        (dict(mu_init=-1.0), "mu_init"),
        (dict(mu_factor=1.0), "mu_factor"),
        (dict(alphas=(1.0, 2.0)), "alphas"),
    ],
)
def test_ilqg_params_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ilqg.make_params(**kwargs)


def _huber_task():
    """The point mass with a pseudo-Huber cost: its Hessian underestimates the curvature
    far from the goal, so the full Gauss-Newton step overshoots (ratio about 0.82)."""
    return make_task(
        POINT_MASS_XML,
        running_cost=lambda x, u: (
            3.0 * jnp.sum(jnp.sqrt(1 + x[:2] ** 2)) + 0.01 * jnp.sum(x**2) + 0.01 * jnp.sum(u**2)
        ),
        terminal_cost=lambda x: 3.0 * jnp.sum(jnp.sqrt(1 + x[:2] ** 2)),
        success=lambda x: jnp.linalg.norm(x) < 1e-2,
        horizon=10,
        episode_steps=10,
        x0=np.array([3.0, -2.0, 0.0, 0.0]),
    )


def test_backtracking_takes_the_first_accepted_step_x64():
    from into_jax.rollout import rollout_batch

    def solve(alphas, z_min, line_search, extra=None):
        p = ilqg.make_params(
            alphas=alphas, mu_init=0.0, mu_min=0.0, z_min=z_min, line_search=line_search
        )
        return fast_jit(lambda x, U, V: ilqg.solve(task, x, U, p, extra=V))(x0, U0, extra)

    with jax.enable_x64(True):
        task = _huber_task()
        x0, U0 = jnp.asarray(task.x0, jnp.float64), jnp.zeros((10, 2))
        V = 0.3 * jax.random.normal(jax.random.key(0), (2, 10, 2), jnp.float64)
        # The reference: the step alpha = 0.5 alone (the rules agree on one step).
        half = solve((0.5,), 0.9, "parallel")
        # alpha = 1 fails z_min = 0.9, alpha = 0.5 passes: backtracking stops there,
        # and the sampler's plans ride along in its first rollout batch.
        bt = solve((1.0, 0.5, 0.25), 0.9, "backtracking", V)
        open_loop = rollout_batch(task, x0, V)
        # Steps out of order: at z_min = 0.5 both pass, and the parallel rule takes the
        # cheaper, alpha = 1.0, where backtracking would stop at the first, 0.5.
        cheapest = solve((0.5, 1.0), 0.5, "parallel")
    assert bool(half.accepted) and bool(bt.accepted)
    # Equal to the half step, so the full step (cheaper where accepted) was rejected.
    for field in ("U", "X", "cost", "expected_reduction", "mu", "K", "k"):
        np.testing.assert_allclose(
            np.asarray(getattr(bt, field)), np.asarray(getattr(half, field)), rtol=1e-12, atol=0
        )
    np.testing.assert_allclose(np.asarray(bt.extra.X), np.asarray(open_loop.X), rtol=1e-12)
    assert bool(cheapest.accepted) and float(cheapest.cost) < float(half.cost)


def test_line_search_and_derivatives_validation():
    with pytest.raises(ValueError, match="line_search"):
        ilqg.make_params(line_search="armijo")
    with pytest.raises(ValueError, match="derivatives"):
        ilqg.make_params(derivatives="fd")
    with pytest.raises(ValueError, match="fd_eps"):
        ilqg.make_params(derivatives="central", fd_eps=0.0)
