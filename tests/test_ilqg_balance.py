"""iLQG at its defaults stabilises equilibria it should: an underactuated double
pendulum (``into_jax_benchmarks.probes.ilqg_cold_start``, ours) and the cartpole, near
upright, in short seeded closed loops. ``docs/FIDELITY.md``, "iLQG from a cold start",
has the measurement behind the default (``ILQGParams.cold_iterations``).

Each closed loop is one program of all its starts (as seeds), compiled with XLA's
optimisation off (``tests/fast_compile.py``): a small model, a few hundred steps.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit

import into_jax
from into_jax import ilqg, tasks
from into_jax_benchmarks.probes.ilqg_cold_start import double_pendulum_task


def _episodes(task, ctrl, x0s, steps):
    keys = jax.random.split(jax.random.PRNGKey(0), len(x0s))
    run = fast_jit(lambda x0s, keys: into_jax.run_episodes(task, ctrl, x0s, keys, steps))
    return run(jnp.asarray(x0s, jnp.float32), keys)


def test_the_rule_converges_a_cold_start_where_a_task_has_no_settings():
    # The solver's own default is the authors' one iteration from the first step on.
    params = ilqg.make_params()
    assert (params.iterations, params.cold_iterations) == (1, 1)
    with pytest.raises(ValueError, match="cold_iterations"):
        ilqg.make_params(cold_iterations=0)
    # make_controller on a task without settings of its own: the rule's 20 for every
    # method that runs iLQG (into_jax.rules; tests/test_rules.py has the other rules).
    task = double_pendulum_task()
    for method in into_jax.method_names():
        runs_ilqg = "cold_iterations" in into_jax.methods.valid_keys(method)
        got = into_jax.hyperparameters(method, task).get("cold_iterations")
        assert got == (ilqg.COLD_ITERATIONS if runs_ilqg else None), method
    assert ilqg.COLD_ITERATIONS == 20
    assert into_jax.hyperparameters("ilqg", task)["cold_iterations"] == 20
    assert into_jax.hyperparameters("ilqg", task, cold_iterations=3)["cold_iterations"] == 3
    whole = ilqg.make_params(tol=1e-5)  # a whole ILQGParams is the caller's, rules aside
    assert "cold_iterations" not in into_jax.hyperparameters("into", task, ilqg=whole)
    # A task with its own settings for a method (the paper's rows) keeps them as they are.
    cartpole = tasks.get("cartpole")
    for method in ("into", "naive", "ilqg", "into-adaptive", "ps"):
        assert into_jax.methods.own_settings(cartpole, method) == "table", method
        assert "cold_iterations" not in into_jax.hyperparameters(method, cartpole), method
    own = double_pendulum_task()
    own.defaults = {"ilqg": {"mu_init": 1e-3}}
    assert into_jax.hyperparameters("ilqg", own) == {"mu_init": 1e-3}


def _inverted_pendulum(T=40, dt=0.05):
    """A plain problem (no MuJoCo): an inverted pendulum, ``theta'' = 9.81 sin(theta) +
    u``, semi-implicit Euler, ``|u| <= 4``; upright (0) is unstable."""
    from into_jax.problem import Problem

    def dynamics(x, u):
        omega = x[1] + dt * (9.81 * jnp.sin(x[0]) + u[0])
        return jnp.stack([x[0] + dt * omega, omega])

    return Problem(
        dynamics=dynamics,
        running_cost=lambda x, u: 10 * x[0] ** 2 + 0.1 * x[1] ** 2 + 0.01 * u[0] ** 2,
        terminal_cost=lambda x: 10 * x[0] ** 2 + 0.1 * x[1] ** 2,
        u_lower=jnp.array([-4.0]),
        u_upper=jnp.array([4.0]),
    )


def test_a_zero_plan_is_iterated_to_convergence_and_a_warm_one_once():
    problem, T = _inverted_pendulum(), 40
    x0 = jnp.array([0.3, 0.0])

    def solve(**kw):
        params = ilqg.make_params(derivatives="jacfwd", **kw)
        return fast_jit(lambda x, U: ilqg.solve(problem, x, U, params))

    rule, one = solve(cold_iterations=ilqg.COLD_ITERATIONS), solve()
    cold = rule(x0, jnp.zeros((T, 1)))
    single = one(x0, jnp.zeros((T, 1)))
    assert int(single.iterations) == 1
    assert 1 < int(cold.iterations) <= ilqg.COLD_ITERATIONS
    # One iteration from the zero plan leaves most of the cost on the table.
    assert float(cold.cost) < 0.5 * float(single.cost), (float(cold.cost), float(single.cost))
    # A warm plan (anything but zeros) gets `iterations`, one.
    warm = rule(x0, single.U)
    assert int(warm.iterations) == 1 and float(warm.cost) <= float(single.cost)


DP_STARTS = [(0.05, 0.0, 0.0, 0.0), (0.0, 0.05, 0.0, 0.0), (0.3, 0.0, 0.0, 0.0)]


def test_ilqg_balances_the_double_pendulum_near_upright_at_its_defaults():
    # 0.05 rad off upright in either joint, and 0.3 rad in the shoulder: from the last,
    # one iteration from the zero plan (cold_iterations=1) swings the pendulum through
    # 2.5 rad before it is caught, too late for the budget (the slow test below).
    task = double_pendulum_task(horizon=75, episode_steps=400)
    result = _episodes(task, into_jax.make_controller("ilqg", task), DP_STARTS, 400)
    assert np.all(np.asarray(result.success)), np.asarray(result.success)
    assert int(np.asarray(result.guard_steps).max()) == 0
    assert float(np.abs(np.asarray(result.X)[:, :, :2]).max()) < 1.0


def test_ilqg_balances_the_cartpole_near_upright_at_its_defaults():
    # The cartpole's own settings keep the authors' one iteration from the first step.
    task = tasks.get("cartpole", episode_steps=150)
    starts = [(0.0, 0.1, 0.0, 0.0), (0.3, -0.1, 0.0, 0.0)]
    result = _episodes(task, into_jax.make_controller("ilqg", task), starts, 150)
    assert np.all(np.asarray(result.success)), np.asarray(result.success)
    assert int(np.asarray(result.guard_steps).max()) == 0


@pytest.mark.slow
def test_one_iteration_from_the_zero_plan_loses_what_the_cold_start_keeps():
    """The rule's two sides on the same starts: with ``cold_iterations=1`` the far start
    of the double pendulum is lost (a swing through 2.5 rad) and the cartpole falls from
    (0.3, -0.5); converging the first plan, iLQG and InTO (which runs the same solver)
    balance the pendulum from every start, and the cartpole's pole stays within 0.6 rad
    of upright."""
    dp = double_pendulum_task(horizon=75, episode_steps=400)
    one = _episodes(dp, into_jax.make_controller("ilqg", dp, cold_iterations=1), DP_STARTS, 400)
    assert not bool(one.success[2]) and float(np.abs(np.asarray(one.X)[2, :, 0]).max()) > 2.0
    cold = dict(num_samples=8, lambda_=1.0, beta=0.1, noise_sigma=0.5)
    into = _episodes(dp, into_jax.make_controller("into", dp, **cold), DP_STARTS, 400)
    assert np.all(np.asarray(into.success)), np.asarray(into.success)
    cp = tasks.get("cartpole", episode_steps=300)
    start = [(0.3, -0.5, 0.0, 0.0)]
    angle = {}
    for budget in (1, 20):
        ctrl = into_jax.make_controller("ilqg", cp, cold_iterations=budget)
        angle[budget] = float(np.abs(np.asarray(_episodes(cp, ctrl, start, 300).X)[0, :, 1]).max())
    assert angle[1] > 3.0 and angle[20] < 0.6, angle
