"""Changes made for tracing speed keep the results (docs/PERF.md, "What changed and why":
batched loop carries).

* ``dynamics.control_step`` calls ``mjx.step`` directly for one substep and in a
  ``lax.scan`` for several; both equal ``mjx.step`` applied ``n`` times.
* ``run_episodes`` enters its ``vmap`` with a batched carry; it equals
  ``run_episode`` seed by seed.

The point mass of ``linear_models`` keeps the programs small.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit
from linear_models import POINT_MASS_XML, point_mass_goal_task
from mujoco import mjx

import into_jax
from into_jax import dynamics

GOAL = jnp.array([0.5, -0.3, 0.0, 0.0])


@pytest.mark.parametrize("n_substeps", [1, 3])
def test_control_step_equals_repeated_mjx_steps(n_substeps):
    task = into_jax.make_task(
        POINT_MASS_XML,
        running_cost=lambda x, u: jnp.sum(x**2),
        terminal_cost=lambda x: jnp.sum(x**2),
        success=lambda x: jnp.linalg.norm(x) < 1e-2,
        horizon=2,
        episode_steps=2,
        n_substeps=n_substeps,
        x0=jnp.zeros(4),
    )
    x = jnp.array([0.1, -0.2, 0.3, 0.05])
    u = jnp.array([0.4, -0.7])

    @jax.jit
    def by_hand(x, u):
        d = dynamics.state_to_data(task.template, task.layout, x).replace(ctrl=u)
        for _ in range(n_substeps):
            d = mjx.step(task.model, d)
        return dynamics.data_to_state(d, task.layout)

    got = jax.jit(task.step)(x, u)
    want = by_hand(x, u)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6, atol=1e-7)
    # The step moved the state (a check that could not pass with x unchanged).
    assert float(jnp.max(jnp.abs(got - x))) > 1e-3


def test_run_episodes_equals_run_episode_seed_by_seed():
    task = point_mass_goal_task(6, GOAL)
    controller = into_jax.sampling.sampler_controller(
        task, num_samples=6, lambda_=0.1, beta=0.5, k=0.5, noise_sigma=0.3
    )
    x0s, keys = into_jax.seed_inputs(task, jnp.arange(3))
    steps = 4
    batched = fast_jit(lambda a, b: into_jax.run_episodes(task, controller, a, b, steps))(x0s, keys)
    one = fast_jit(lambda a, b: into_jax.run_episode(task, controller, a, b, steps))
    for s in range(3):
        single = one(x0s[s], keys[s])
        for name, want in single._asdict().items():
            got = jax.tree.map(lambda a, s=s: a[s], getattr(batched, name))
            for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
                np.testing.assert_allclose(
                    np.asarray(g), np.asarray(w), rtol=1e-5, atol=1e-6, err_msg=f"{name}, seed {s}"
                )
    assert int(batched.steps[0]) == steps
    assert float(jnp.max(jnp.abs(batched.U))) > 0.0
