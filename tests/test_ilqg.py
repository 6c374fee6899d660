"""iLQG against closed-form references (x64), and its guards.

The linear-system tests run ``ilqg.solve`` on plain :class:`into_jax.problem.Problem`
functions (no MJCF); the point-mass and cartpole tests run it on MJX tasks.
"""

import copy

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit
from linear_models import (
    POINT_MASS_XML,
    analytic_AB,
    condensed_qp,
    linear_problem,
    lqr_plan,
    riccati,
)

from into_jax import derivatives, ilqg, make_task
from into_jax.problem import Problem, as_problem
from into_jax.rollout import rollout, rollout_batch

# A linear system x' = A x + B u with a quadratic cost, as plain functions.
_rng = np.random.default_rng(1)
NX, NU, TL = 3, 2, 12
A_L = np.eye(NX) + 0.1 * _rng.normal(size=(NX, NX))
B_L = 0.2 * _rng.normal(size=(NX, NU))
_M = _rng.normal(size=(NX, NX))
Q_L, R_L, QT_L = 0.1 * _M @ _M.T + 0.1 * np.eye(NX), np.diag([0.3, 0.5]), 10 * np.eye(NX)
X0_L = np.array([1.0, -2.0, 0.5])
# Bounds that the unconstrained optimum from X0_L leaves for part of the horizon.
LOWER_L, UPPER_L = np.array([-np.inf, -1.5]), np.array([1.2, np.inf])


def _exact(**kwargs):
    """Parameters for exact Newton steps (no regularisation) on a plain problem."""
    return ilqg.make_params(mu_init=0.0, mu_min=0.0, derivatives="jacfwd", **kwargs)


@pytest.fixture(scope="module")
def linear_solves():
    """``ilqg.solve`` on the linear problem, compiled ahead of time in x64 (so the x64
    tests' cache clearing keeps them): ``(x0, U0) -> ILQGResult``."""
    with jax.enable_x64(True):
        free = linear_problem(A_L, B_L, Q_L, R_L, QT_L)
        boxed = linear_problem(A_L, B_L, Q_L, R_L, QT_L, LOWER_L, UPPER_L)
        args = (jnp.zeros(NX), jnp.zeros((TL, NU)))

        def compiled(problem, params):
            return fast_jit(lambda x, U: ilqg.solve(problem, x, U, params)).lower(*args).compile()

        converge = dict(iterations=30, tol=1e-12)
        return dict(
            lqr=compiled(free, _exact(iterations=1)),
            central=compiled(free, _exact(iterations=1)._replace(derivatives="central")),
            box=compiled(boxed, _exact(**converge, box_qp_unroll=None)),
            box_unrolled=compiled(boxed, _exact(**converge, box_qp_unroll=8)),
        )


@pytest.mark.parametrize("start", range(3))
def test_linear_problem_one_iteration_is_lqr_from_any_start_x64(linear_solves, start):
    """One Newton step on an LQ problem is exact: from any warm start, the plan is the
    finite-horizon LQR plan (a Riccati recursion in NumPy), the feedback gains are
    LQR's, and the predicted reduction is the actual one."""
    rng = np.random.default_rng(start)
    x0 = X0_L if start == 0 else rng.normal(size=NX)
    U0 = np.zeros((TL, NU)) if start == 0 else 2 * rng.normal(size=(TL, NU))
    gains, _ = riccati(A_L, B_L, Q_L, R_L, QT_L, TL)
    U_star, X_star = lqr_plan(A_L, B_L, gains, x0)
    with jax.enable_x64(True):
        r = linear_solves["lqr"](jnp.asarray(x0), jnp.asarray(U0))
        assert r.U.dtype == jnp.float64
        cost0 = rollout(linear_problem(A_L, B_L, Q_L, R_L, QT_L), x0, jnp.asarray(U0)).smooth_cost
    assert bool(r.accepted) and bool(r.backward_pass_ok) and int(r.iterations) == 1
    np.testing.assert_allclose(np.asarray(r.U), U_star, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(np.asarray(r.X), X_star, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(np.asarray(r.K), gains, rtol=1e-9, atol=1e-11)
    cost_star = sum(x @ Q_L @ x + u @ R_L @ u for x, u in zip(X_star, U_star, strict=False))
    cost_star += X_star[-1] @ QT_L @ X_star[-1]
    np.testing.assert_allclose(float(r.cost), cost_star, rtol=1e-10)
    np.testing.assert_allclose(float(r.expected_reduction), float(cost0 - r.cost), rtol=1e-9)


def test_linear_problem_central_differences_are_exact_on_a_linear_system_x64(linear_solves):
    # Central differences of a linear map are exact up to rounding (no truncation).
    gains, _ = riccati(A_L, B_L, Q_L, R_L, QT_L, TL)
    with jax.enable_x64(True):
        r = linear_solves["central"](jnp.asarray(X0_L), jnp.zeros((TL, NU)))
    np.testing.assert_allclose(
        np.asarray(r.U), lqr_plan(A_L, B_L, gains, X0_L)[0], rtol=1e-9, atol=1e-10
    )


def test_box_limited_linear_problem_reaches_the_qp_optimum_x64(linear_solves):
    """With control limits the problem is a strictly convex QP in the stacked plan
    (``J = 1/2 U'HU + f'U + c``, condensed in NumPy). The reference solves it on the
    active set iLQG ended with and is certified by the KKT conditions (free entries
    strictly inside the box, multipliers of the right sign): then it is the unique
    optimum, however the active set was found."""
    with jax.enable_x64(True):
        r = linear_solves["box"](jnp.asarray(X0_L), jnp.zeros((TL, NU)))
    assert bool(r.converged) and bool(r.accepted) and int(r.iterations) < 30
    U = np.asarray(r.U).reshape(-1)
    lo, hi = np.tile(LOWER_L, TL), np.tile(UPPER_L, TL)
    H, f = condensed_qp(A_L, B_L, Q_L, R_L, QT_L, X0_L, TL)
    at_lo, at_hi = U <= lo, U >= hi
    free = ~(at_lo | at_hi)
    assert free.sum() >= 5 and (~free).sum() >= 5  # the limits matter
    ref = np.where(at_lo, lo, np.where(at_hi, hi, 0.0))
    ref[free] = np.linalg.solve(
        H[np.ix_(free, free)], -(f[free] + H[np.ix_(free, ~free)] @ ref[~free])
    )
    grad = H @ ref + f
    assert np.all((ref[free] > lo[free] + 1e-6) & (ref[free] < hi[free] - 1e-6))
    assert np.all(grad[at_lo] > 1e-6) and np.all(grad[at_hi] < -1e-6)
    np.testing.assert_allclose(U, ref, rtol=1e-10, atol=1e-12)
    # Not the unconstrained LQR plan clipped: the limits change the free controls too.
    gains, _ = riccati(A_L, B_L, Q_L, R_L, QT_L, TL)
    clipped = np.clip(lqr_plan(A_L, B_L, gains, X0_L)[0].reshape(-1), lo, hi)
    assert np.max(np.abs(clipped - ref)) > 1e-2


def test_box_qp_unroll_is_a_parameter_with_the_same_plans_x64(linear_solves):
    """``box_qp_unroll=8`` (BOX_QP_ITERATIONS masked iterations) against ``None`` (the
    while loop): the same result bit for bit, from a program without the loop."""
    with jax.enable_x64(True):
        args = (jnp.asarray(X0_L), jnp.zeros((TL, NU)))
        a, b = linear_solves["box"](*args), linear_solves["box_unrolled"](*args)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    boxed = linear_problem(A_L, B_L, Q_L, R_L, QT_L, LOWER_L, UPPER_L)

    def whiles(unroll):
        params = _exact(box_qp_unroll=unroll)
        with jax.enable_x64(True):
            text = str(jax.make_jaxpr(lambda x, U: ilqg.solve(boxed, x, U, params))(*args))
        return text.count("while[")

    assert whiles(None) == whiles(8) + 1


def test_plain_problem_refuses_implicit_derivatives_and_bad_functions():
    problem = linear_problem(A_L, B_L, Q_L, R_L, QT_L)
    x0, U0 = jnp.zeros(NX), jnp.zeros((TL, NU))
    with pytest.raises(ValueError, match="derivatives: 'implicit' .* needs a Task"):
        ilqg.solve(problem, x0, U0)  # the default parameters
    X = jnp.zeros((TL + 1, NX))
    with pytest.raises(ValueError, match="method: 'implicit' .* needs a Task"):
        derivatives.linearize(problem, X, U0, "implicit")
    with pytest.raises(ValueError, match="x0: expected a state array of shape"):
        ilqg.solve(problem, jnp.zeros((1, NX)), U0, _exact())
    with pytest.raises(TypeError, match="x0: expected a float state array"):
        ilqg.solve(problem, jnp.zeros(NX, jnp.int32), U0, _exact())
    with pytest.raises(ValueError, match=r"U: expected controls of shape \(T, 2\)"):
        ilqg.solve(problem, x0, jnp.zeros((TL, 3)), _exact())
    bad_dynamics = Problem(
        dynamics=lambda x, u: x[:2],
        running_cost=problem.running_cost,
        terminal_cost=problem.terminal_cost,
        u_lower=-np.ones(NU),
        u_upper=np.ones(NU),
    )
    with pytest.raises(ValueError, match=r"dynamics: must return shape \(3,\)"):
        ilqg.solve(bad_dynamics, x0, U0, _exact())
    bad_cost = Problem(
        dynamics=problem.dynamics,
        running_cost=lambda x, u: x,
        terminal_cost=problem.terminal_cost,
        u_lower=-np.ones(NU),
        u_upper=np.ones(NU),
    )
    with pytest.raises(ValueError, match=r"running_cost: must return shape \(\)"):
        ilqg.solve(bad_cost, x0, U0, _exact())
    with pytest.raises(TypeError, match="task: expected an into_jax.Task or"):
        ilqg.solve("cartpole", x0, U0, _exact())


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(dynamics=None), TypeError, "dynamics: expected a callable"),
        (dict(terminal_cost=1.0), TypeError, "terminal_cost: expected a callable"),
        (dict(contact_cost="no"), TypeError, "contact_cost: expected a callable or None"),
        (dict(u_lower=np.zeros((2, 1))), ValueError, r"u_lower: expected shape \(nu,\)"),
        (dict(u_upper=np.ones(3)), ValueError, "u_lower, u_upper: expected the same shape"),
        (dict(u_lower=np.array([0.0, np.nan])), ValueError, "u_lower: must not hold NaN"),
        (dict(u_lower=np.array([2.0, 0.0])), ValueError, "u_lower <= u_upper"),
        (dict(u_upper=["a", "b"]), ValueError, "u_upper: expected"),
    ],
)
def test_problem_validation(kwargs, error, match):
    fields = dict(
        dynamics=lambda x, u: x,
        running_cost=lambda x, u: jnp.sum(x**2),
        terminal_cost=lambda x: jnp.sum(x**2),
        u_lower=-np.ones(2),
        u_upper=np.ones(2),
    )
    with pytest.raises(error, match=match):
        Problem(**{**fields, **kwargs})


def test_problem_defaults_have_no_contact_terms_and_keep_the_bounds():
    lower = np.array([-1.0, -np.inf])
    problem = linear_problem(A_L, B_L, Q_L, R_L, QT_L, lower, np.array([0.3, np.inf]))
    x, u = jnp.ones(NX), jnp.ones(NU)
    x_next, features = problem.step_with_data(x, u)
    np.testing.assert_allclose(
        np.asarray(x_next),
        A_L @ np.ones(NX) + B_L @ np.ones(NU),
        rtol=1e-6,  # float32
    )
    assert features.shape == (0,) and float(problem.contact_cost(x_next, features)) == 0.0
    assert problem.nu == 2 and problem.task is None and as_problem(problem) is problem
    # Bounds are copied (the caller's array stays writeable) and kept in float64.
    assert problem.u_lower.dtype == np.float64 and lower.flags.writeable
    np.testing.assert_array_equal(
        np.asarray(problem.clip_controls(jnp.array([-3.0, -3.0]))), [-1, -3]
    )


# The point mass of linear_models through MJX: the Task path of the same LQ problem.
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


def test_one_iteration_reaches_lqr_optimum_x64():
    """MJX's semi-implicit Euler step of the point mass is exactly linear, so one iLQG
    iteration on the Task (its default, implicit derivatives) is LQR's plan."""
    A, B = analytic_AB()
    U_star = lqr_plan(A, B, riccati(A, B, Q, R, Q_T, T)[0], X0)[0]
    with jax.enable_x64(True):
        task = _lq_task()
        params = ilqg.make_params(iterations=1, mu_init=0.0, mu_min=0.0)
        result = fast_jit(lambda x, U: ilqg.solve(task, x, U, params))(
            jnp.asarray(X0), jnp.zeros((T, 2))
        )
        assert result.U.dtype == jnp.float64
        cost0 = rollout(task, jnp.asarray(X0), jnp.zeros((T, 2))).smooth_cost
    assert bool(result.accepted) and bool(result.backward_pass_ok)
    np.testing.assert_allclose(np.asarray(result.U), U_star, rtol=1e-8, atol=1e-10)
    # The quadratic model is exact for LQ problems: predicted = actual reduction.
    np.testing.assert_allclose(
        float(result.expected_reduction), float(cost0 - result.cost), rtol=1e-8
    )


def test_task_problem_is_the_task_functions_cached_per_task():
    task = _lq_task()
    problem = task.problem()
    assert task.problem() is problem and as_problem(task) is problem
    assert problem.task is task and problem.nu == task.nu
    assert problem.dynamics == task.step and problem.step_with_data == task.step_with_data
    assert problem.running_cost is task.running_cost
    assert problem.contact_cost is task.contact_cost
    assert problem.u_lower is task.u_lower and problem.u_upper is task.u_upper
    twin = copy.copy(task)  # a copy (e.g. gradshoot's) adapts to a problem of its own
    assert twin.problem().task is twin and twin.problem() is not problem


@pytest.fixture(scope="module")
def cartpole_solve():
    from into_jax import tasks

    task = tasks.get("cartpole", horizon=30)
    params = ilqg.make_params(iterations=5)
    return task, fast_jit(lambda x, U: ilqg.solve(task, x, U, params))


def test_ilqg_respects_control_limits_and_improves_cartpole(cartpole_solve):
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
        (dict(box_qp_unroll=0), "box_qp_unroll"),
    ],
)
def test_ilqg_params_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ilqg.make_params(**kwargs)


def _huber_problem():
    """The point mass (its exact linear step) with a pseudo-Huber cost: its Hessian
    underestimates the curvature far from the goal, so the full Gauss-Newton step
    overshoots (ratio about 0.82)."""
    A, B = analytic_AB()
    return Problem(
        dynamics=lambda x, u: jnp.asarray(A, x.dtype) @ x + jnp.asarray(B, x.dtype) @ u,
        running_cost=lambda x, u: (
            3.0 * jnp.sum(jnp.sqrt(1 + x[:2] ** 2)) + 0.01 * jnp.sum(x**2) + 0.01 * jnp.sum(u**2)
        ),
        terminal_cost=lambda x: 3.0 * jnp.sum(jnp.sqrt(1 + x[:2] ** 2)),
        u_lower=np.full(2, -np.inf),
        u_upper=np.full(2, np.inf),
    )


def test_backtracking_takes_the_first_accepted_step_x64():
    def solve(alphas, z_min, line_search, extra=None):
        p = _exact(alphas=alphas, z_min=z_min, line_search=line_search)
        return fast_jit(lambda x, U, V: ilqg.solve(problem, x, U, p, extra=V))(x0, U0, extra)

    with jax.enable_x64(True):
        problem = _huber_problem()
        x0, U0 = jnp.array([3.0, -2.0, 0.0, 0.0]), jnp.zeros((10, 2))
        V = 0.3 * jax.random.normal(jax.random.key(0), (2, 10, 2), jnp.float64)
        # The reference: the step alpha = 0.5 alone (the rules agree on one step).
        half = solve((0.5,), 0.9, "parallel")
        # alpha = 1 fails z_min = 0.9, alpha = 0.5 passes: backtracking stops there,
        # and the sampler's plans ride along in its first rollout batch.
        bt = solve((1.0, 0.5, 0.25), 0.9, "backtracking", V)
        open_loop = rollout_batch(problem, x0, V)
        # Steps out of order: at z_min = 0.5 both pass, and the parallel rule takes the
        # cheaper, alpha = 1.0, where backtracking would stop at the first, 0.5.
        cheapest = solve((0.5, 1.0), 0.5, "parallel")
        full = solve((1.0,), 0.9, "parallel")
    assert bool(half.accepted) and bool(bt.accepted)
    assert not bool(full.accepted)  # the full step alone fails z_min = 0.9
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


@pytest.mark.parametrize("key", ["mu_init", "mu_min", "mu_max", "mu_factor", "tol", "z_min"])
def test_make_params_checks_numbers_without_converting_strings(key):
    with pytest.raises(TypeError, match=key):
        ilqg.make_params(**{key: "2.0"})
    with pytest.raises(ValueError, match="z_min"):
        ilqg.make_params(z_min=float("nan"))
    with pytest.raises(TypeError, match="alphas"):
        ilqg.make_params(alphas=["1.0"])
