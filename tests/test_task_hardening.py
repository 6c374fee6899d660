"""Input checks of the task API and ``run_episode`` (issue 14), and the collision check
that refuses only geometry that can actually collide. Traces only; nothing compiles."""

import warnings

import jax
import jax.numpy as jnp
import pytest

import into_jax
from into_jax import mpc

SLIDER = """
<mujoco model="slider">
  {option}
  <worldbody>
    {world}
    <body name="block" pos="0 0 0.5">
      <joint name="x" type="slide" axis="1 0 0"/>
      <geom name="block" type="{geom}" size="0.05 0.05 0.05" mass="1" {bits}/>
      {body}
    </body>
  </worldbody>
  {extra}
  <actuator><motor joint="x" ctrlrange="-1 1" ctrllimited="true"/></actuator>
</mujoco>
"""
FLOOR = '<geom name="floor" type="{floor}" size="1 1 0.1" pos="0 0 -0.5" {bits}/>'


def _xml(geom="box", floor=None, option="", bits="", floor_bits="", body="", extra=""):
    world = "" if floor is None else FLOOR.format(floor=floor, bits=floor_bits)
    return SLIDER.format(option=option, world=world, geom=geom, bits=bits, body=body, extra=extra)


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


# -- bad arguments ---------------------------------------------------------------------------
@pytest.mark.parametrize("mjcf", [None, 123, 1.5, ["<mujoco/>"]])
def test_make_task_names_mjcf_for_a_wrong_type(mjcf):
    with pytest.raises(TypeError, match="^mjcf: expected an MJCF file path"):
        into_jax.make_task(mjcf, **_kwargs())


@pytest.mark.parametrize(
    "over, error, match",
    [
        (dict(horizon=True), ValueError, "horizon: must be an integer >= 1, got True"),
        (dict(episode_steps=False), ValueError, "episode_steps: must be an integer"),
        (dict(n_substeps=2.0), ValueError, "n_substeps: must be an integer"),
        (dict(init_noise=float("nan")), ValueError, "init_noise: must be finite"),
        (dict(init_noise=[0.1, float("inf")]), ValueError, "init_noise: must be finite"),
        (dict(init_noise=[0.1, 0.1, 0.1]), ValueError, r"init_noise: expected .*\(2,\)"),
        (dict(defaults=5), TypeError, "defaults: expected a mapping"),
        (dict(defaults={"into": 5}), TypeError, "defaults: entry 'into' must be a mapping"),
        (dict(success=lambda x: jnp.abs(x[0]) - 0.1), ValueError, "success: must return a bool"),
        (dict(success=lambda x: (x[0] < 0.1).astype(jnp.int32)), ValueError, "success:"),
    ],
)
def test_bad_task_settings_are_named(over, error, match):
    with pytest.raises(error, match=match):
        into_jax.make_task(_xml(), **_kwargs(**over))


@pytest.fixture(scope="module")
def slider():
    task = into_jax.make_task(_xml(), **_kwargs(x0=[0, 0], init_noise=[0.1, 0.0]))
    return task, into_jax.make_controller("mppi", task, num_samples=2, lambda_=0.1, noise_sigma=0.2)


def test_task_accepts_list_and_integer_x0(slider):
    task, _ = slider
    assert task.x0.dtype == jnp.float32 and task.x0.shape == (2,)
    task2 = into_jax.make_task(_xml(), **_kwargs(x0=jnp.array([1, 0], jnp.int32)))
    assert task2.x0.dtype == jnp.float32 and float(task2.x0[0]) == 1.0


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


# -- collision geometry: refuse only what can collide ------------------------------------------
@pytest.mark.parametrize(
    "xml",
    [
        # Contacts switched off: a cylinder over a box (a pair MJX cannot collide).
        _xml("cylinder", "box", option='<option><flag contact="disable"/></option>'),
        _xml("cylinder", "box", option='<option><flag constraint="disable"/></option>'),
        _xml("ellipsoid", "box", option='<option><flag contact="disable"/></option>'),
        # Bits that match no other geom.
        _xml(
            "cylinder",
            "box",
            bits='contype="2" conaffinity="2"',
            floor_bits='contype="1" conaffinity="1"',
        ),
        # The cylinder's only partner is a geom of its own body.
        _xml("cylinder", None, body='<geom name="b2" type="box" size="0.1 0.1 0.1"/>'),
        # No partner at all (the old rule refused this).
        _xml("cylinder"),
        # Pairs MJX supports: cylinder and ellipsoid on a plane, cylinder on a sphere.
        _xml("cylinder", "plane"),
        _xml("ellipsoid", "plane"),
        _xml("cylinder", "sphere"),
        # A cylinder excluded from colliding with the world body.
        _xml("cylinder", "box", extra='<contact><exclude body1="world" body2="block"/></contact>'),
    ],
    ids=[
        "contact-disabled",
        "constraint-disabled",
        "ellipsoid-contact-disabled",
        "bits-do-not-match",
        "same-body",
        "no-partner",
        "cylinder-plane",
        "ellipsoid-plane",
        "cylinder-sphere",
        "excluded",
    ],
)
def test_geometry_that_cannot_collide_unsupported_is_accepted(xml):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning either
        task = into_jax.make_task(xml, **_kwargs())
    assert task.nx == 2
    # The task's own step traces (MJX accepted the model).
    assert jax.eval_shape(task.step, task.x0, jnp.zeros(1)).shape == (2,)


@pytest.mark.parametrize(
    "xml, geom",
    [
        (_xml("cylinder", "box"), "block (mjGEOM_CYLINDER) with floor (mjGEOM_BOX)"),
        (_xml("ellipsoid", "box"), "block (mjGEOM_ELLIPSOID) with floor (mjGEOM_BOX)"),
        # Bits match in one direction only: contype of one & conaffinity of the other.
        (
            _xml(
                "cylinder",
                "box",
                bits='contype="2" conaffinity="0"',
                floor_bits='contype="0" conaffinity="2"',
            ),
            "block (mjGEOM_CYLINDER) with floor (mjGEOM_BOX)",
        ),
        # An explicit <pair> collides even without matching bits.
        (
            _xml(
                "cylinder",
                "box",
                bits='contype="0" conaffinity="0"',
                floor_bits='contype="0" conaffinity="0"',
                extra='<contact><pair geom1="block" geom2="floor"/></contact>',
            ),
            "block (mjGEOM_CYLINDER) with floor (mjGEOM_BOX)",
        ),
    ],
    ids=["cylinder-box", "ellipsoid-box", "one-way-bits", "explicit-pair"],
)
def test_geometry_that_collides_unsupported_is_refused(xml, geom):
    with pytest.raises(ValueError, match="^mjcf: geoms that can collide but MJX cannot") as e:
        into_jax.make_task(xml, **_kwargs())
    assert geom in str(e.value)


# -- values checked, not converted; success and failure alike (issue 27) ----------------------
@pytest.mark.parametrize(
    "over, error, match",
    [
        (dict(x0=[float("nan"), 0.0]), ValueError, r"^x0: must be finite"),
        (dict(x0=[float("inf"), 0.0]), ValueError, r"^x0: must be finite"),
        (dict(x0=[1e39, 0.0]), ValueError, r"^x0: must be finite \(in float32\)"),
        (dict(x0=["a", "b"]), TypeError, r"^x0: expected \[2\] numbers"),
        (dict(x0=["0.1", "0"]), TypeError, r"^x0: expected \[2\] numbers"),
        (dict(x0=[True, False]), TypeError, r"^x0: expected \[2\] numbers"),
        (dict(x0=None), TypeError, r"^x0: expected \[2\] numbers"),
        (dict(goal=["a", "b"]), TypeError, r"^goal: expected \[2\] numbers"),
        (dict(goal=[0.0, float("nan")]), ValueError, "^goal: must be finite"),
        (dict(init_noise="0.1"), TypeError, "^init_noise: expected a number"),
    ],
)
def test_bad_vectors_are_named(over, error, match):
    with pytest.raises(error, match=match):
        into_jax.make_task(_xml(), **_kwargs(**over))


def _py_and(x, *features):
    return (x[0] < 0.1) and (x[1] < 0.1)  # Python's `and` on traced arrays


@pytest.mark.parametrize("name", ["success", "failure"])
@pytest.mark.parametrize(
    "fn, error, match",
    [
        (_py_and, ValueError, "failed when traced .*TracerBoolConversionError"),
        (lambda x, *f: x[0] - 1.0, ValueError, "must return a bool scalar"),
        (lambda x, *f: (x[0] > 0).astype(jnp.int32), ValueError, "must return a bool.*int32"),
        (lambda x, *f: x > 0, ValueError, r"must return a scalar bool.*\(2,\)"),
        ("always", TypeError, "expected a callable, got str"),
    ],
    ids=["not-traceable", "float", "int", "vector", "not-callable"],
)
def test_success_and_failure_are_checked_alike(name, fn, error, match):
    with pytest.raises(error, match=f"^{name}: {match}"):
        into_jax.make_task(_xml(), **_kwargs(**{name: fn}))
