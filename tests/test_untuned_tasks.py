"""The untuned tasks (``tasks.names(group="untuned")``): the registry's groups, each
task's docstring, model and closed forms (C MuJoCo, float64, milliseconds), that none has
method settings of its own, and a short InTO episode on each (one small compile per
task, XLA's optimisation off: ``tests/fast_compile.py``).
"""

from __future__ import annotations

import importlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from fast_compile import fast_jit

import into_jax
from into_jax import methods, tasks
from into_jax.tasks import pendulum, push_t, reacher

UNTUNED = ["pendulum", "reacher", "push_t"]
PAPER = ["cartpole", "finger_spinner", "push_object", "obstacle_avoidance"]


# -- the groups ------------------------------------------------------------------------------
def test_groups_keep_the_papers_four_as_the_default():
    assert tasks.names() == PAPER
    assert tasks.names(group="paper") == PAPER
    assert tasks.names(group="untuned") == UNTUNED
    assert tasks.names(group="all") == PAPER + UNTUNED
    assert tasks.GROUPS == ("paper", "untuned", "all")


@pytest.mark.parametrize("group", ["suite", "", "ALL", 3, None])
def test_an_unknown_group_is_refused_naming_the_groups(group):
    with pytest.raises(ValueError, match=r"^group: must be one of paper, untuned, all; got "):
        tasks.names(group=group)


def test_unknown_task_lists_every_group():
    with pytest.raises(ValueError, match="unknown task 'nope'") as err:
        tasks.get("nope")
    for name in PAPER + UNTUNED:
        assert name in str(err.value)


# -- built only through make_task, no settings -----------------------------------------------
@pytest.mark.parametrize("name", UNTUNED)
def test_each_task_has_no_method_settings_and_documents_itself(name):
    task = tasks.get(name)
    assert task.name == name and task.defaults == {} and task.costs == "untuned"
    assert not any(t == name for t, _ in methods.SETTINGS)
    # Every method's base settings on it are its factory's own (no table row).
    for method in into_jax.method_names():
        assert methods.task_settings(task, method) == {}
    module = importlib.import_module(f"into_jax.tasks.{name}")
    doc = module.__doc__
    for word in ("Source:", "Success:", "budget", "cost", "l(x, u)", "l_T(x)"):
        assert word in doc, (name, word)
    assert f"{task.episode_steps} steps" in doc, name
    assert f"held for {task.success_hold_steps} steps" in doc, name
    config = tasks.default_config(name)
    assert set(module.WEIGHTS) <= set(config) and "defaults" not in config
    assert config["episode_steps"] == task.episode_steps and config["horizon"] == task.horizon
    # Weights are checked, never converted.
    with pytest.raises(ValueError, match=f"^{module.WEIGHTS[0]}: must be a finite number >= 0"):
        tasks.get(name, **{module.WEIGHTS[0]: "1"})
    with pytest.raises(ValueError, match=f"^{module.WEIGHTS[-1]}: must be a finite number >= 0"):
        tasks.get(name, **{module.WEIGHTS[-1]: float("nan")})


# -- models and closed forms (C MuJoCo) --------------------------------------------------------
def test_pendulum_cannot_lift_straight_up_and_its_costs_are_periodic():
    m = pendulum.make().mj_model
    # gravity's largest torque, m g l, against the motor's: a swing is needed.
    m_g_l = 1.0 * 9.81 * 0.5
    assert m.actuator_gear[0, 0] * m.actuator_ctrlrange[0, 1] == 1.0 < m_g_l / 4
    d = mujoco.MjData(m)
    d.qpos[:] = np.pi  # hanging down, the full torque: the pole stays below horizontal
    d.ctrl[:] = 1.0
    heights = []  # of the bob above the hinge, in pole lengths: cos(theta)
    for _ in range(200):
        mujoco.mj_step(m, d)
        heights.append(float(np.cos(d.qpos[0])))
    assert -1.0 < max(heights) < 0.0, max(heights)
    task = pendulum.make()
    u = jnp.zeros(1)
    for theta in (0.3, 2.0, np.pi):
        a = float(task.running_cost(jnp.array([theta, 0.0]), u))
        b = float(task.running_cost(jnp.array([theta - 2 * np.pi, 0.0]), u))
        np.testing.assert_allclose(a, b, rtol=1e-5)
        np.testing.assert_allclose(a, 50.0 * (1 - np.cos(theta)), rtol=1e-5)
    # At the success tolerance the running cost is about 1 (the untuned rule).
    at_tol = float(task.running_cost(jnp.array([pendulum.ANGLE_TOL, 0.0]), u))
    np.testing.assert_allclose(at_tol, 50.0 * (1 - np.cos(pendulum.ANGLE_TOL)), rtol=1e-5)
    assert 0.95 < at_tol < 1.0


@pytest.mark.parametrize(
    "q", [(0.0, 0.0, 0.0, 0.1), (0.3, -1.2, 2.0, 0.18), (-2.5, 2.9, -1.0, 0.05)]
)
def test_reacher_closed_forms_match_mujoco(q):
    m = mujoco.MjModel.from_xml_path(reacher.XML)
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    x = jnp.asarray([*q, 0.0, 0.0, 0.0, 0.0], jnp.float32)
    finger = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "finger")]
    target = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "target")]
    np.testing.assert_allclose(np.asarray(reacher.fingertip(x)), finger[:2], atol=1e-6)
    np.testing.assert_allclose(np.asarray(reacher.target(x)), target[:2], atol=1e-6)


def test_reacher_seeds_draw_targets_that_stay_put():
    task = reacher.make()
    x = np.asarray(jax.vmap(task.initial_state)(jax.random.split(jax.random.PRNGKey(0), 64)))
    np.testing.assert_array_equal(x[:, 4:], 0.0)  # at rest
    assert np.unique(x[:, 2]).size == 64 and np.unique(x[:, 3]).size == 64
    targets = x[:, 3:4] * np.stack([np.cos(x[:, 2]), np.sin(x[:, 2])], axis=1)
    assert np.ptp(targets[:, 0]) > 0.2 and np.ptp(targets[:, 1]) > 0.2
    # The target keeps its place while the arm moves (C MuJoCo, 2 s of full torque).
    m = task.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = x[0, :4]
    d.ctrl[:] = [1.0, -1.0]
    for _ in range(100):
        mujoco.mj_step(m, d)
    np.testing.assert_array_equal(d.qpos[2:], x[0, 2:4])
    assert abs(d.qpos[0] - x[0, 0]) > 0.5


def test_push_t_pusher_moves_the_t_only_by_touching_it():
    m = push_t.make().mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = push_t.X0[:5]
    d.ctrl[:] = [0.0, 0.1]  # the pusher's target 0.1 m up: it meets the stem and pushes
    touched = 0
    for _ in range(300):
        mujoco.mj_step(m, d)
        touched += d.ncon > 0 and d.contact[0].dist < push_t.CONTACT_TOL
    assert touched > 100 and d.qpos[1] > 0.05 and abs(d.qpos[0]) < 1e-9
    mujoco.mj_resetData(m, d)
    d.qpos[:] = push_t.X0[:5]
    d.ctrl[:] = [0.2, -0.1]  # away from the T: it stays where it is
    for _ in range(300):
        mujoco.mj_step(m, d)
    np.testing.assert_array_equal(d.qpos[:3], 0.0)
    task = push_t.make()
    x, u = jnp.asarray(push_t.X0), jnp.zeros(2)
    # Out of contact a step costs its block error twice in the inference cost.
    block = 2500.0 * (0.1**2 + 0.1**2)
    np.testing.assert_allclose(float(task.contact_cost(x, jnp.array([0.05]))), block, rtol=1e-5)
    np.testing.assert_allclose(float(task.contact_cost(x, jnp.array([-1e-3]))), 0.0, atol=0)
    reach, control = 100.0 * 0.1**2, (0.1**2) / 0.3**2
    np.testing.assert_allclose(float(task.running_cost(x, u)), block + reach + control, rtol=1e-5)


# -- a short InTO episode on each --------------------------------------------------------------
# One compile per task (20-45 s on a 2-core CPU): the contact task in the default tier,
# the other two with `-m slow`.
@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n != "push_t" else n for n in UNTUNED]
)
def test_a_short_into_episode_has_finite_cost(name):
    # K, lambda and beta explicit: the task has no settings, and sample counts and
    # temperatures derived from the task are not this test's subject.
    task = tasks.get(name, horizon=8, episode_steps=4)
    ctrl = into_jax.make_controller("into", task, num_samples=4, lambda_=1.0, beta=0.1)
    run = fast_jit(lambda x0, key: into_jax.run_episode(task, ctrl, x0, key))
    result = run(task.initial_state(jax.random.PRNGKey(1)), jax.random.PRNGKey(2))
    assert int(result.steps) == 4 and int(result.guard_steps) == 0
    assert np.isfinite(float(result.total_cost)) and float(result.total_cost) > 0
    assert np.all(np.isfinite(np.asarray(result.X)))
    assert np.all(np.abs(np.asarray(result.U)) <= np.asarray(task.u_upper) + 1e-6)
