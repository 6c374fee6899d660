"""The episode driver (``into_jax.mpc``): one jitted MPC step that does not retrace, the
NaN guard and ``guard_fired``, ``run_episode``'s input checks, and the diagnostics an
episode records."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit
from linear_models import point_mass_goal_task
from slider_models import slider_kwargs, slider_xml

import into_jax
from into_jax import mpc, tasks
from into_jax.cem import CEMInfo
from into_jax.gradshoot import GradShootInfo
from into_jax.ilqg import ILQGInfo
from into_jax.into import into
from into_jax.sampling import SamplerInfo


@pytest.fixture(scope="module")
def short_task():
    return tasks.get("cartpole", horizon=8)


@pytest.fixture(scope="module")
def mppi_step(short_task):
    ctrl = into_jax.make_controller("mppi", short_task, num_samples=4)
    return ctrl, into_jax.make_mpc_step(short_task, ctrl)


def test_jitted_mpc_step_does_not_retrace(short_task, mppi_step):
    ctrl, step = mppi_step
    state, x = ctrl.init(), short_task.x0
    for i in range(4):
        u, state, info, x = step(state, x, jax.random.PRNGKey(i))
    jax.block_until_ready(x)
    assert step._cache_size() == 1
    chex.assert_shape(u, (1,))
    chex.assert_shape([info.weights, info.sample_costs], (4,))
    assert 1.0 <= float(info.ess) <= 4.0
    np.testing.assert_allclose(float(jnp.sum(info.weights)), 1.0, rtol=1e-5)


def test_sampler_never_returns_nan_control(short_task, mppi_step):
    ctrl, step = mppi_step
    # A NaN state makes every sample cost NaN: the guard falls back to the previous plan.
    U0 = jnp.full((8, 1), 0.25)
    u, state, info, _ = step(ctrl.init(U0), short_task.x0.at[1].set(jnp.nan), jax.random.PRNGKey(0))
    assert bool(info.fallback) and bool(info.guard) and bool(into_jax.mpc.guard_fired(info))
    assert bool(jnp.all(jnp.isfinite(u))) and float(u[0]) == pytest.approx(0.25)
    assert bool(jnp.all(jnp.isfinite(state.U)))


def _info(cls, **flags):
    """An info NamedTuple of ``cls`` with every field False (``ilqg``: None) but ``flags``."""
    fields = {name: jnp.zeros((), bool) for name in cls._fields}
    if "ilqg" in fields:
        fields["ilqg"] = None
    return cls(**fields | flags)


def test_guard_fired_reads_each_info_s_guard():
    """Each controller's info has a typed ``guard``; guard_fired reads it, no guessing."""
    yes = jnp.ones((), bool)
    cases = [
        (ILQGInfo, "nonfinite"),
        (GradShootInfo, "nonfinite"),
        (CEMInfo, "fallback"),
        (SamplerInfo, "fallback"),
    ]
    for cls, flag in cases:
        assert not bool(into_jax.mpc.guard_fired(_info(cls))), cls.__name__
        assert bool(into_jax.mpc.guard_fired(_info(cls, **{flag: yes}))), cls.__name__
    # InTO: iLQG's non-finite derivatives count too; MPPI has no iLQG (None).
    assert bool(_info(SamplerInfo, ilqg=_info(ILQGInfo, nonfinite=yes)).guard)
    assert not bool(_info(SamplerInfo, ilqg=_info(ILQGInfo)).guard)
    assert not bool(_info(SamplerInfo, ilqg=None).guard)
    with pytest.raises(TypeError, match="must have a boolean `guard`"):
        into_jax.mpc.guard_fired(None)


# -- run_episode's arguments -----------------------------------------------------------------
@pytest.fixture(scope="module")
def slider():
    task = into_jax.make_task(slider_xml(), **slider_kwargs(x0=[0, 0], init_noise=[0.1, 0.0]))
    return task, into_jax.make_controller("mppi", task, num_samples=2, lambda_=0.1, noise_sigma=0.2)


@pytest.mark.parametrize(
    "x0", [[0.2, 0.0], [1, 0], jnp.array([1, 0], jnp.int32)], ids=["floats", "ints", "int32"]
)
def test_run_episode_converts_list_and_integer_x0_to_float(slider, x0):
    task, ctrl = slider
    out = jax.eval_shape(lambda key: mpc.run_episode(task, ctrl, x0, key, 3), jax.random.key(0))
    assert out.X.shape == (4, 2) and out.X.dtype == jnp.float32
    assert out.total_cost.dtype == jnp.float32


@pytest.mark.parametrize("num_steps", [2.7, 3.0, True, "3"])
def test_run_episode_num_steps_must_be_an_integer(slider, num_steps):
    task, ctrl = slider
    with pytest.raises(TypeError, match="num_steps: expected an integer"):
        mpc.run_episode(task, ctrl, task.x0, jax.random.key(0), num_steps)


def test_run_episode_names_a_bad_x0(slider):
    task, ctrl = slider
    with pytest.raises(ValueError, match=r"x0: expected a state of shape \(2,\)"):
        mpc.run_episode(task, ctrl, [0.0, 0.0, 0.0], jax.random.key(0), 3)
    with pytest.raises(TypeError, match="x0:"):
        mpc.run_episode(task, ctrl, ["a", "b"], jax.random.key(0), 3)


# -- what an episode records ----------------------------------------------------------------
T = 6
GOAL = jnp.array([0.5, -0.3, 0.0, 0.0])
X = jnp.array([0.1, 0.0, 0.2, -0.1])
BASE = dict(num_samples=8, lambda_=2.0, beta=0.5, k=0.7, noise_sigma=0.3)


@pytest.fixture(scope="module")
def point_mass():
    return point_mass_goal_task(T, GOAL)


def test_episode_records_the_diagnostics(point_mass):
    task = point_mass
    controller = into(task, **BASE)
    r = fast_jit(lambda key: into_jax.run_episode(task, controller, X, key, num_steps=4))(
        jax.random.PRNGKey(0)
    )
    d = r.diagnostics
    assert d.greedy.shape == (4,) and d.ess.shape == (4,)
    n = int(r.steps)
    assert np.all(np.isfinite(d.ess[:n])) and np.all(d.ess[:n] >= 1.0 - 1e-5)
    assert np.all(np.isfinite(d.cost_range[:n])) and np.all(d.prior_range[:n] >= 0)
    # iLQG reports no weights: NaN rows.
    ilqg = into_jax.make_controller("ilqg", task)
    r2 = fast_jit(lambda key: into_jax.run_episode(task, ilqg, X, key, num_steps=2))(
        jax.random.PRNGKey(0)
    )
    assert np.all(np.isnan(r2.diagnostics.ess)) and not np.any(r2.diagnostics.greedy)
    # iLQG's plan is its own rollout: the second step reuses it as its nominal.
    assert int(r2.nominal_reused_steps) == 1


def test_seed_inputs_refuses_seeds_outside_the_key_range():
    task = point_mass_goal_task(4, [0.1, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"seeds: must be in \[0, 2\*\*32\)"):
        mpc.seed_inputs(task, [0, 2**32])
    with pytest.raises(ValueError, match="seeds"):
        mpc.seed_inputs(task, [-1])
    with pytest.raises(TypeError, match="seeds"):
        mpc.seed_inputs(task, [0.5])
    x0s, keys = mpc.seed_inputs(task, [0, 2**32 - 1])
    assert x0s.shape == (2, task.nx) and keys.shape == (2, 2)
