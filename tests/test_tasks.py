"""The bundled tasks (``into_jax.tasks``): the authors' instances (geometry, in C MuJoCo),
the cost sets, the settings a task registers when it is built, and the controllers on
every contact task.

Geometry checks run C MuJoCo (float64, milliseconds). Cost checks call the task's
cost functions on fixed states; building a task traces its functions once with
``jax.eval_shape`` (no XLA compile of a rollout). The controllers' steps compile (one
pair in the default tier).
"""

import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from fast_compile import fast_jit

import into_jax
from into_jax import tasks
from into_jax.tasks import finger_spinner, obstacle_avoidance, push_object, settings


def _geoms(m, names):
    return {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names}


def _min_distance(m, d, q, a, b):
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    dists = [
        c.dist
        for c in d.contact[: d.ncon]
        if (c.geom1 in a and c.geom2 in b) or (c.geom1 in b and c.geom2 in a)
    ]
    return min(dists, default=np.inf)


# Geometry -------------------------------------------------------------------------
def test_finger_base_spinner_and_joint_reference_are_the_authors():
    m = finger_spinner.make().mj_model
    d = mujoco.MjData(m)
    body = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
    d.qpos[:] = 0.0  # MjData starts at qpos0 = ref, i.e. the model frame
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.xpos[body("proximal")], [-0.2, 0.0, -0.01], atol=1e-12)
    np.testing.assert_allclose(d.xpos[body("spinner")], [-0.2, 0.0, -0.4], atol=1e-12)
    # ref = -90 degrees: at q = 0 the finger points along +x (distal body 0.18 m out).
    np.testing.assert_allclose(d.xpos[body("distal")], [-0.02, 0.0, -0.01], atol=1e-9)
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    for g in _geoms(m, finger_spinner.FINGER_GEOMS + finger_spinner.OBJECT_GEOMS):
        np.testing.assert_allclose(m.geom_solimp[g][:3], [0.0, 0.9, 0.01])
        np.testing.assert_allclose(m.geom_solref[g], [0.02, 1.0])


def test_fingertip_reaches_the_spinner_from_the_start_angle():
    """Sweep both finger joints with the spinner at its start angle -4.5: some
    configuration penetrates (min distance < 0); at x0 itself they are apart."""
    task = finger_spinner.make()
    m = task.mj_model
    d = mujoco.MjData(m)
    a, b = _geoms(m, finger_spinner.FINGER_GEOMS), _geoms(m, finger_spinner.OBJECT_GEOMS)
    x0 = np.asarray(task.x0, np.float64)
    grid = np.linspace(-np.pi, np.pi, 37)
    best = min(_min_distance(m, d, [q1, q2, x0[2]], a, b) for q1 in grid for q2 in grid)
    assert best < 0.0
    assert _min_distance(m, d, x0[:3], a, b) > finger_spinner.CONTACT_TOL


def test_random_controls_from_the_start_touch_the_spinner():
    m = finger_spinner.make().mj_model
    d = mujoco.MjData(m)
    a, b = _geoms(m, finger_spinner.FINGER_GEOMS), _geoms(m, finger_spinner.OBJECT_GEOMS)
    rng = np.random.default_rng(0)
    touched = 0
    for _ in range(8):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = np.asarray(finger_spinner.X0[:3], np.float64)
        hit = False
        for t in range(225):
            if t % 15 == 0:
                d.ctrl[:] = rng.uniform(-1, 1, 2)
            mujoco.mj_step(m, d)
            hit |= any(
                c.dist < finger_spinner.CONTACT_TOL
                and ((c.geom1 in a and c.geom2 in b) or (c.geom1 in b and c.geom2 in a))
                for c in d.contact[: d.ncon]
            )
        touched += hit
    assert touched >= 2, f"only {touched}/8 random episodes touched the spinner"


@pytest.mark.parametrize("v0", [(0.3, 0.0), (0.18, -0.24)])
def test_unpushed_ball_glides_to_rest_on_its_slide_damping_alone(v0):
    # The authors' floor exerts no force on the ball (see push_object.xml), so the ball
    # follows the closed form of MuJoCo's Euler step with implicit damping:
    # v_{n+1} = r v_n with r = m / (m + h b), x_N - x_0 = h v0 r (1 - r^N) / (1 - r).
    m = push_object.make().mj_model
    assert m.opt.gravity[2] == pytest.approx(-9.81)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    np.testing.assert_array_equal(m.dof_frictionloss[3:5], 0.0)
    mass, b, h, n = 0.6, 3.0, m.opt.timestep, 100  # 1 s
    np.testing.assert_allclose(m.dof_damping[3:5], b)
    d = mujoco.MjData(m)
    d.qpos[3:5] = push_object.BALL_START
    d.qvel[3:5] = v0
    for _ in range(n):
        mujoco.mj_step(m, d)
        assert d.nefc == 0  # nothing but the slides acts on the ball
    r = mass / (mass + h * b)
    v0 = np.asarray(v0)
    np.testing.assert_allclose(d.qvel[3:5], v0 * r**n, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(
        d.qpos[3:5] - push_object.BALL_START,
        h * v0 * r * (1 - r**n) / (1 - r),
        rtol=1e-9,
        atol=1e-14,
    )
    assert np.linalg.norm(d.qvel[3:5]) < 0.01 * np.linalg.norm(v0)  # at rest within 1 s


def test_push_arm_is_above_the_floor_and_cannot_touch_it_but_pushes_the_ball():
    m = push_object.make().mj_model
    d = mujoco.MjData(m)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    for g in _geoms(m, push_object.ARM_GEOMS):
        assert not (m.geom_contype[g] & m.geom_conaffinity[floor])
        assert not (m.geom_contype[floor] & m.geom_conaffinity[g])
    mujoco.mj_kinematics(m, d)
    for g in _geoms(m, push_object.ARM_GEOMS):
        assert d.geom_xpos[g][2] - m.geom_size[g][0] > 0.0
    # The arm, straight along +x and touching the ball's -y side, turns about the base
    # (u1 = 1, counter-clockwise) and pushes the ball towards +y.
    d.qpos[:] = [0.0, 0.0, 0.0, 0.42, 0.057]
    d.ctrl[:] = [1.0, 0.0, 0.0]
    for _ in range(100):  # 1 s
        mujoco.mj_step(m, d)
    assert d.qpos[4] - 0.057 > 0.01


@pytest.mark.parametrize("q", [(0, 0, 0), (0.5, 0, 0), (0.3, -0.7, 1.1), (9.72, 0, 0)])
def test_obstacle_arm_frame_matches_the_documented_closed_form(q):
    m = obstacle_avoidance.make().mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    body = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("link2", "link3")]
    tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip")
    expected = obstacle_avoidance.joint_positions(q)
    np.testing.assert_allclose(d.xpos[body, :2], expected[1:3], atol=1e-9)
    np.testing.assert_allclose(d.site_xpos[tip, :2], expected[3], atol=1e-9)


def test_obstacle_arm_frame_numbers():
    """The documented numbers: q = 0 points 26.6 degrees below +x; growing q1 turns
    clockwise; the goal points at 136.2 degrees."""
    tip0 = obstacle_avoidance.joint_positions([0, 0, 0])[3]
    assert np.degrees(np.arctan2(tip0[1], tip0[0])) == pytest.approx(-26.620, abs=1e-3)
    tip1 = obstacle_avoidance.joint_positions([0.1, 0, 0])[3]
    assert np.cross(tip0, tip1) < 0  # clockwise seen from +z
    tipg = obstacle_avoidance.joint_positions([obstacle_avoidance.GOAL_Q1, 0, 0])[3]
    assert np.degrees(np.arctan2(tipg[1], tipg[0])) == pytest.approx(136.2, abs=0.05)


# Cost sets ------------------------------------------------------------------------
def test_cartpole_authors_vs_paper_cost_ratio_in_closed_form():
    """State-only error, u = 0: with x = (a, b, 0, 0) the running cost is
    1e3 a^2 + 5e2 b^2 (paper) vs 2 a^2 + 2 b^2 (authors); terminal identical."""
    paper, authors = tasks.get("cartpole"), tasks.get("cartpole", costs="authors")
    assert (paper.costs, authors.costs) == ("paper", "authors")
    a, b = 0.3, np.pi
    x, u = jnp.array([a, b, 0.0, 0.0]), jnp.zeros(1)
    ratio = float(authors.running_cost(x, u)) / float(paper.running_cost(x, u))
    expected = (2 * a**2 + 2 * b**2) / (1e3 * a**2 + 5e2 * b**2)
    np.testing.assert_allclose(ratio, expected, rtol=1e-6)
    np.testing.assert_allclose(
        float(authors.terminal_cost(x)), float(paper.terminal_cost(x)), rtol=1e-6
    )
    # Control cost: R = 0.01 vs 0.1, on a control-only step.
    u = jnp.array([0.7])
    z = jnp.zeros(4)
    np.testing.assert_allclose(
        float(authors.running_cost(z, u)) / float(paper.running_cost(z, u)), 0.1, rtol=1e-6
    )


def test_push_authors_contact_term_is_1001_plus_indicator_times_the_error():
    paper, authors = tasks.get("push_object"), tasks.get("push_object", costs="authors")
    x = jnp.array([0.1, 0.2, 0.3, 0.0, 0.1, 0.0, 0.0, 0.0, 0.2, -0.1])
    e = np.asarray(x) - np.asarray(push_object.GOAL)
    pos = 1e5 * (e[3] ** 2 + e[4] ** 2)
    vel = 5e2 * (e[8] ** 2 + e[9] ** 2)
    apart, touching = jnp.array([0.05]), jnp.array([-0.002])
    u0 = jnp.zeros(3)
    np.testing.assert_allclose(float(paper.running_cost(x, u0)), pos + vel, rtol=1e-5)
    np.testing.assert_allclose(float(authors.running_cost(x, u0)), pos, rtol=1e-5)
    np.testing.assert_allclose(float(authors.terminal_cost(x)), pos + vel, rtol=1e-5)
    np.testing.assert_allclose(float(paper.contact_cost(x, apart)), pos + vel, rtol=1e-5)
    np.testing.assert_allclose(float(paper.contact_cost(x, touching)), 0.0, atol=0)
    # Sampler's running cost = smooth + contact term = (1001 + 1(no contact)) * error.
    for f, factor in ((apart, 1002.0), (touching, 1001.0)):
        s = float(authors.running_cost(x, u0)) + float(authors.contact_cost(x, f))
        np.testing.assert_allclose(s, factor * pos, rtol=1e-5)
    np.testing.assert_allclose(
        float(authors.running_cost(jnp.asarray(push_object.GOAL), jnp.ones(3))), 3e-7, rtol=1e-4
    )


def test_obstacle_and_finger_authors_weights():
    obs = tasks.get("obstacle_avoidance", costs="authors")
    np.testing.assert_array_equal(np.diag(obs.cost_weights["Q"]), [100, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(np.diag(obs.cost_weights["Q_T"]), [1000, 100, 10, 10, 10, 10])
    x = jnp.zeros(6)  # error (-9.72, 0, ...): only q1 weighs
    ratio = float(obs.terminal_cost(x)) / float(tasks.get("obstacle_avoidance").terminal_cost(x))
    np.testing.assert_allclose(ratio, 10.0, rtol=1e-6)
    fp, fa = tasks.get("finger_spinner"), tasks.get("finger_spinner", costs="authors")
    x = jnp.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    assert float(fp.running_cost(x, jnp.ones(2))) == float(fa.running_cost(x, jnp.ones(2)))


def test_explicit_weights_win_over_the_preset_and_are_jit_constants():
    task = tasks.get("cartpole", costs="authors", Q=[1.0, 0, 0, 0], R=[[0.5]])
    assert task.costs == "authors+custom Q,R"
    np.testing.assert_allclose(np.diag(task.cost_weights["Q_T"]), [1e5, 5e4, 5e2, 5e2])
    x, u = jnp.array([2.0, 1.0, 0.0, 0.0]), jnp.array([2.0])
    cost = jax.jit(task.running_cost)(x, u)
    np.testing.assert_allclose(float(cost), 4.0 + 0.5 * 4.0, rtol=1e-6)
    # A full matrix works too (JSON nested lists, as from `--set task.Q=[[...]]`).
    full = np.diag([1.0, 2.0, 3.0, 4.0]).tolist()
    assert tasks.get("cartpole", Q=full).costs == "paper+custom Q"
    # Task defaults carry the entries (None: from the cost set).
    cfg = tasks.default_config("push_object")
    assert cfg["costs"] == "paper" and cfg["Q"] is None and cfg["R"] is None


@pytest.mark.parametrize(
    "over, match",
    [
        (dict(costs="nope"), r"costs: must be 'paper' or 'authors', got 'nope'"),
        (dict(costs=3), r"costs: must be 'paper' or 'authors', got 3"),
        (dict(Q=[1.0, 2.0]), r"Q: expected a diagonal of length 4 or a 4x4 matrix, got"),
        (dict(Q_T=[[1.0, 0.0], [0.0, 1.0]]), r"Q_T: expected a diagonal of length 4"),
        (dict(Q=[1.0, float("nan"), 0, 0]), r"Q: entries must be finite"),
        (dict(Q=[1.0, float("inf"), 0, 0]), r"Q: entries must be finite"),
        (dict(Q=[1.0, -1.0, 0, 0]), r"Q: must be positive semi-definite"),
        (dict(Q=[[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), r"Q: .*symmetric"),
        (dict(R="big"), r"R: expected a diagonal of length 1 or a 1x1 matrix or a scalar"),
        (dict(R=[0.1, 0.1]), r"R: expected a diagonal of length 1"),
    ],
)
def test_bad_cost_settings_are_named(over, match):
    with pytest.raises(ValueError, match=match):
        tasks.get("cartpole", **over)


def test_bad_weights_on_a_contact_task_name_its_sizes():
    with pytest.raises(ValueError, match=r"R: expected a diagonal of length 3 or a 3x3"):
        tasks.get("obstacle_avoidance", R=[1.0, 1.0])
    with pytest.raises(ValueError, match=r"Q: expected a diagonal of length 10 or a 10x10"):
        tasks.get("push_object", Q=[1.0] * 6)


def test_straight_arm_meets_each_obstacle_where_the_closed_form_frame_points_at_it():
    # benchmarks/probes/obstacle_course.py's sweep: with q2 = q3 = 0 the arm points along
    # phi1 = pi/2 + ref - q1 (ref = -90 rad), so it is centred on an obstacle at angle
    # theta where q1 = pi/2 - 90 - theta (mod 2 pi); six crossings lie between start
    # and goal, the last one ending before the goal.
    from into_jax_benchmarks.probes.obstacle_course import touching_intervals

    m = obstacle_avoidance.make().mj_model
    step = 0.005
    intervals = touching_intervals(step)
    crossings = sorted(iv for ivs in intervals.values() for iv in ivs)
    assert len(crossings) == 6
    assert crossings[-1][1] < obstacle_avoidance.GOAL_Q1
    for name, ivs in intervals.items():
        x, y = m.geom_pos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)][:2]
        base = (np.pi / 2 - 90.0 - np.arctan2(y, x)) % (2 * np.pi)
        for lo, hi in ivs:
            centre = 0.5 * (lo + hi)
            n = round((centre - base) / (2 * np.pi))
            assert abs(centre - (base + 2 * np.pi * n)) < 2 * step, (name, lo, hi)


# -- the settings a bundled task registers ---------------------------------------------------
# A fresh interpreter: importing registers nothing; building a task registers its own
# rows, once; a row registered before is kept.
REGISTRATION = """
from into_jax import methods
import into_jax.tasks, into_jax.tasks.settings as settings
import into_jax.tasks.cartpole, into_jax.tasks.finger_spinner
import into_jax.tasks.obstacle_avoidance, into_jax.tasks.push_object
assert methods.SETTINGS == {}, methods.SETTINGS
methods.register_settings("cartpole", "ps", {"num_samples": 5})
task = into_jax.tasks.get("cartpole")
rows = {k: v for k, v in methods.SETTINGS.items()}
assert {t for t, _ in rows} == {"cartpole"}, rows
assert rows.pop(("cartpole", "ps")) == {"num_samples": 5}
assert rows == {("cartpole", m): settings.paper_settings("cartpole", m)
                for m in settings.PAPER_SETTINGS["cartpole"] if m != "ps"}
into_jax.tasks.get("cartpole")
assert methods.SETTINGS == {**rows, ("cartpole", "ps"): {"num_samples": 5}}
settings.register()
assert {t for t, _ in methods.SETTINGS} == set(settings.PAPER_SETTINGS)
print("ok")
"""


def test_importing_registers_nothing_and_building_a_task_registers_its_rows():
    out = subprocess.run([sys.executable, "-c", REGISTRATION], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.splitlines()[-1] == "ok"
    with pytest.raises(ValueError, match="task_name: no settings for 'nosuch'"):
        settings.register("nosuch")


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
