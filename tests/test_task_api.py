"""The task API on any MJCF: bad input is named; the controllers run the contact tasks."""

import jax
import jax.numpy as jnp
import pytest
from fast_compile import fast_jit

import into_jax
from into_jax import tasks

GOOD = """
<mujoco model="slider">
  <worldbody>
    <body name="block">
      <joint name="x" type="slide" axis="1 0 0"/>
      <geom name="block" type="{geom}" size="0.05 0.05 0.05" mass="1"/>
    </body>
  </worldbody>
  <actuator><motor joint="x" ctrlrange="-1 1" ctrllimited="true"/></actuator>
</mujoco>
"""


def _kwargs(**over):
    kw = dict(
        running_cost=lambda x, u: jnp.sum(x**2) + jnp.sum(u**2),
        terminal_cost=lambda x: jnp.sum(x**2),
        success=lambda x: jnp.abs(x[0]) < 0.1,
        horizon=5,
        episode_steps=10,
        x0=jnp.zeros(2),
    )
    kw.update(over)
    return kw


def test_broken_mjcf_names_mujocos_message():
    with pytest.raises(ValueError, match=r"mjcf: MuJoCo could not load the model: .*"):
        into_jax.make_task("<mujoco><worldbody><body></mujoco>", **_kwargs())
    with pytest.raises(ValueError, match="mjcf: no such file"):
        into_jax.make_task("/nonexistent/model.xml", **_kwargs())


@pytest.mark.parametrize("geom", ["cylinder", "ellipsoid"])
def test_geometry_mjx_cannot_collide_is_rejected(geom):
    # Only geometry that can collide counts (issue 14): the block needs a partner that
    # MJX cannot collide it with, here a box floor (a lone block is accepted; see
    # tests/test_task_hardening.py).
    floor = '<worldbody>\n    <geom name="floor" type="box" size="1 1 0.1" pos="0 0 -0.5"/>'
    xml = GOOD.format(geom=geom).replace("<worldbody>", floor, 1)
    with pytest.raises(ValueError, match=f"block \\(mjGEOM_{geom.upper()}\\)"):
        into_jax.make_task(xml, **_kwargs())


@pytest.mark.parametrize(
    "over, match",
    [
        (dict(running_cost=lambda x, u: x), "running_cost: must return a scalar"),
        (dict(terminal_cost=lambda x: x[:1]), "terminal_cost: must return a scalar"),
        (dict(running_cost=lambda x, u: jnp.sum(x).astype(jnp.int32)), "float scalar"),
        (dict(running_cost=lambda x, u: x @ jnp.ones(3)), "running_cost: failed"),
        (dict(running_cost=3.0), "running_cost: expected a callable"),
        (dict(contact_cost=lambda x, f: f), "contact_cost: must return a scalar"),
        (dict(success=lambda x: x > 0), "success: must return a scalar"),
        (dict(x0=jnp.zeros(3)), r"x0: expected shape \(2,\)"),
        (dict(horizon=0), "horizon"),
    ],
)
def test_bad_costs_and_settings_are_named(over, match):
    with pytest.raises((ValueError, TypeError), match=match):
        into_jax.make_task(GOOD.format(geom="box"), **_kwargs(**over))


def test_custom_task_accepts_a_loaded_model_and_file(tmp_path):
    path = tmp_path / "slider.xml"
    path.write_text(GOOD.format(geom="box"))
    task = into_jax.make_task(str(path), **_kwargs())
    assert task.name == "slider" and task.nx == 2 and task.nu == 1
    assert float(task.u_lower[0]) == -1.0 and float(task.u_upper[0]) == 1.0


# One program per (task, method) costs 0.5-2.5 min of trace + compile on a 2-core CPU,
# so the whole 4 x 4 matrix (about 20 min cold) is not run here: every method runs
# cartpole in closed loop (tests/test_closed_loop.py), and on each contact task run
# InTO (iLQG + the KL sampler: the union of what the other three methods call) and
# MPPI (the sampler without iLQG). `into-bench run --tasks all --methods all` covers
# the rest.
CONTACT_MATRIX = [(n, m) for n in tasks.names() if n != "cartpole" for m in ("into", "mppi")]
# The default tier keeps one pair (InTO calls everything MPPI does); `-m slow` runs the rest.
DEFAULT_TIER = (("finger_spinner", "into"),)


@pytest.mark.parametrize(
    "name, method",
    [p if p in DEFAULT_TIER else pytest.param(*p, marks=pytest.mark.slow) for p in CONTACT_MATRIX],
)
def test_controllers_run_every_contact_task(name, method):
    """A few jitted MPC steps: finite controls of the right shape (small settings)."""
    task = tasks.get(name, horizon=5)
    # K = 3: InTO's default counts two zero-noise candidates among its samples.
    ctrl = into_jax.make_controller(method, task, num_samples=3)

    @fast_jit
    def step(state, x, key):
        u, state, info = ctrl.step(state, x, key)
        return u, state, info, task.step(x, u)

    state, x = ctrl.init(), task.x0
    for i in range(3):
        u, state, info, x = step(state, x, jax.random.PRNGKey(i))
        assert u.shape == (task.nu,) and state.U.shape == (5, task.nu)
        assert bool(jnp.all(jnp.isfinite(u))) and bool(jnp.all(jnp.isfinite(x)))
        assert bool(jnp.all(u >= task.u_lower)) and bool(jnp.all(u <= task.u_upper))
        assert bool(jnp.all(jnp.isfinite(info.weights))) and float(info.ess) >= 1.0
    assert step._cache_size() == 1
