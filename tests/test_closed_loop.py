"""Closed loop: each method swings the cartpole up from hanging down (3 seeds).

InTO runs at its default, the recommended preset (the paper's settings plus the
zero-noise candidates), which swings up at the paper's K, lambda, beta, k and noise
(benchmarks/results/tables/table_cpu_cartpole20: 20/20). iLQG runs at the paper's settings.
The naive combination and MPPI run with less sampling noise (MPPI with more samples):
at the paper's Sigma = 0.25 I with 3 samples they do not swing up reliably (naive
12/20, MPPI 0/20 in the same table); this test checks the machinery, the benchmark
reports the paper's settings as measured. The InTO case is in the default test tier;
the other three are marked slow (``python -m pytest -m slow``).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import into_jax
from into_jax import tasks

SEEDS = (0, 1, 2)
CONFIGS = {
    "ilqg": {},
    "into": {},
    "naive": dict(noise_sigma=0.01),
    "mppi": dict(num_samples=128, noise_sigma=0.04),
}
DEFAULT_TIER = ("into",)


@pytest.fixture(scope="module")
def task():
    return tasks.get("cartpole")


@pytest.mark.parametrize(
    "method",
    [m if m in DEFAULT_TIER else pytest.param(m, marks=pytest.mark.slow) for m in CONFIGS],
)
def test_swing_up_within_budget(task, method):
    controller = into_jax.make_controller(method, task, **CONFIGS[method])
    x0s, keys = into_jax.seed_inputs(task, jnp.asarray(SEEDS))
    episodes = jax.jit(lambda x0s, keys: into_jax.run_episodes(task, controller, x0s, keys))
    r = episodes(x0s, keys)
    print(method, "costs", np.asarray(r.total_cost), "steps", np.asarray(r.steps))
    assert r.X.shape == (3, task.episode_steps + 1, 4) and r.U.shape == (3, task.episode_steps, 1)
    assert bool(jnp.all(r.success)), (method, r.steps)
    assert bool(jnp.all(r.steps < task.episode_steps))
    assert int(jnp.sum(r.guard_steps)) == 0
    assert bool(jnp.all(jnp.isfinite(r.U))) and bool(jnp.all(jnp.abs(r.U) <= 1.0 + 1e-6))
    # The final state is upright: the success criterion, checked independently.
    final = r.X[jnp.arange(3), r.steps]
    angle = np.arctan2(np.sin(final[:, 1]), np.cos(final[:, 1]))
    assert np.all(np.abs(angle) < 0.2)
    # Cost is only counted until completion.
    np.testing.assert_allclose(r.total_cost, jnp.sum(r.costs, axis=1), rtol=1e-5)
    assert float(jnp.abs(r.costs[0, int(r.steps[0]) :]).sum()) == 0.0
