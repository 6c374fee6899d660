"""iLQG's nominal trajectory taken from the previous step's prediction (``reuse_nominal``).

The point mass of ``linear_models`` at a horizon of 6 keeps the programs small. The
reuse is a speed switch: closed loops with and without it must agree, and the
prediction must be refused wherever it is not the warm start's rollout.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit
from linear_models import point_mass_goal_task

import into_jax
from into_jax import ilqg as ilqg_lib
from into_jax.controller import PlanState, Prediction, shift_plan
from into_jax.mpc import nominal_reused
from into_jax.mppi import mppi
from into_jax.rollout import rollout, shift_rollout

T = 6
GOAL = jnp.array([0.5, -0.3, 0.0, 0.0])
X0 = jnp.array([0.1, 0.0, 0.2, -0.1])
STEPS = 6


@pytest.fixture(scope="module")
def task():
    return point_mass_goal_task(T, GOAL)


_LOOPS = {}


def _loop(task, controller_of, reuse, plant_offset=0.0):
    """``STEPS`` closed-loop steps: states, controls and iLQG's ``nominal_reused``.
    One compiled program per controller; ``plant_offset`` is an input of it."""
    key = (controller_of, reuse)
    if key not in _LOOPS:
        _LOOPS[key] = fast_jit(_episode(task, controller_of(task, reuse)))
    return _LOOPS[key](jax.random.PRNGKey(3), jnp.float32(plant_offset))


def _episode(task, controller):
    def run(key, plant_offset):
        def body(carry, i):
            state, x = carry
            u, state, info = controller.step(state, x, jax.random.fold_in(key, i))
            x_next = task.step(x, u) + plant_offset  # a plant the model does not match
            return (state, x_next), (x, u, nominal_reused(info))

        init = (controller.init(), X0)
        return jax.lax.scan(body, init, jnp.arange(STEPS))[1]

    return run


def _ilqg(task, reuse):
    return ilqg_lib.ilqg(task, reuse_nominal=reuse)


def _into(task, reuse):
    # One-hot weights (tiny lambda) with the zero-noise candidates: the plan is a
    # rolled-out member bit for bit, so a valid prediction exists after every step.
    return into_jax.sampling.sampler_controller(
        task,
        num_samples=6,
        lambda_=1e-4,
        beta=0.5,
        k=0.5,
        noise_sigma=0.3,
        candidates=True,
        reuse_nominal=reuse,
    )


# The iLQG controller's path is the sampler's (nominal_trajectory, predict) with the
# plan iLQG's own; its loop is in the slow tier (two more compiles).
@pytest.mark.parametrize("method", ["into", pytest.param("ilqg", marks=pytest.mark.slow)])
def test_reuse_gives_the_closed_loop_of_full_rollouts(task, method):
    make = _into if method == "into" else _ilqg
    X_on, U_on, reused_on = _loop(task, make, True)
    X_off, U_off, reused_off = _loop(task, make, False)
    # The first step has no prediction; every later one reuses it.
    assert not reused_on[0] and np.all(reused_on[1:]), reused_on
    assert not np.any(reused_off)
    np.testing.assert_allclose(X_on, X_off, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(U_on, U_off, rtol=1e-5, atol=1e-6)


def test_a_mismatched_plant_is_never_reused(task):
    """A plant 1e-3 off the model: the check on the measured state refuses every
    prediction, so the loop equals the one without reuse."""
    X_on, U_on, reused = _loop(task, _into, True, plant_offset=1e-3)
    X_off, U_off, _ = _loop(task, _into, False, plant_offset=1e-3)
    assert not np.any(reused), reused
    np.testing.assert_allclose(X_on, X_off, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(U_on, U_off, rtol=1e-5, atol=1e-6)


def test_shift_rollout_equals_the_rollout_and_refusals(task):
    plan = 0.3 * jnp.sin(jnp.arange(T * 2.0)).reshape(T, 2)
    prev = rollout(task, X0, plan)
    x1, U = prev.X[1], shift_plan(plan)
    pred = Prediction(trajectory=prev, valid=jnp.ones((), bool))

    @fast_jit
    def nominal(x, U, valid):
        return ilqg_lib.nominal_trajectory(task, x, U, pred._replace(valid=valid))

    full = rollout(task, x1, U)
    traj, reused = nominal(x1, U, True)
    assert bool(reused)
    for name in ("X", "U", "running_costs", "terminal_cost", "contact_costs"):
        np.testing.assert_allclose(
            getattr(traj, name), getattr(full, name), rtol=1e-6, atol=1e-6, err_msg=name
        )
    # Refused: invalid, off the predicted state, or another plan. Then the rollout.
    for x, U_try, valid in (
        (x1, U, False),
        (x1 + 1e-3, U, True),
        (x1, U.at[0, 0].add(1e-3), True),
    ):
        traj, reused = nominal(x, U_try, valid)
        assert not bool(reused)
        np.testing.assert_allclose(traj.X, rollout(task, x, U_try).X, rtol=1e-6, atol=1e-6)
    # reuse=False is a plain rollout even with a garbage prediction.
    garbage = jax.tree.map(lambda a: jnp.full_like(a, 7.0), prev)
    traj = fast_jit(lambda: shift_rollout(task, x1, U, garbage, False))()
    np.testing.assert_allclose(traj.X, full.X, rtol=1e-6, atol=1e-6)


def test_a_state_without_prediction_stays_without(task):
    """``PlanState(U)`` (no prediction) gives a next state without one: the state's
    structure never changes along a loop; ``init()`` carries an empty one."""
    c = _into(task, True)
    assert c.init().prediction is not None and not bool(c.init().prediction.valid)
    _, state, info = fast_jit(c.step)(PlanState(jnp.zeros((T, 2))), X0, jax.random.PRNGKey(0))
    assert state.prediction is None and not bool(info.ilqg.nominal_reused)
    assert _into(task, False).init().prediction is None
    assert mppi(task, num_samples=4, lambda_=1.0).init().prediction is None
    with pytest.raises(TypeError, match="reuse_nominal"):
        ilqg_lib.ilqg(task, reuse_nominal="yes")
