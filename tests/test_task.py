"""The task API on any MJCF (``into_jax.task``): bad input is named, values are checked
and not converted, and the collision check refuses only geometry that can actually
collide. Traces only; nothing compiles."""

import warnings

import jax
import jax.numpy as jnp
import pytest
from slider_models import slider_kwargs, slider_xml

import into_jax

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


# -- bad arguments ---------------------------------------------------------------------------
def test_broken_mjcf_names_mujocos_message():
    with pytest.raises(ValueError, match=r"mjcf: MuJoCo could not load the model: .*"):
        into_jax.make_task("<mujoco><worldbody><body></mujoco>", **slider_kwargs())
    with pytest.raises(ValueError, match="mjcf: no such file"):
        into_jax.make_task("/nonexistent/model.xml", **slider_kwargs())


@pytest.mark.parametrize("mjcf", [None, 123, 1.5, ["<mujoco/>"]])
def test_make_task_names_mjcf_for_a_wrong_type(mjcf):
    with pytest.raises(TypeError, match="^mjcf: expected an MJCF file path"):
        into_jax.make_task(mjcf, **slider_kwargs())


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
        into_jax.make_task(GOOD.format(geom="box"), **slider_kwargs(**over))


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
        into_jax.make_task(slider_xml(), **slider_kwargs(**over))


def test_custom_task_accepts_a_loaded_model_and_file(tmp_path):
    path = tmp_path / "slider.xml"
    path.write_text(GOOD.format(geom="box"))
    task = into_jax.make_task(str(path), **slider_kwargs())
    assert task.name == "slider" and task.nx == 2 and task.nu == 1
    assert float(task.u_lower[0]) == -1.0 and float(task.u_upper[0]) == 1.0


def test_task_accepts_list_and_integer_x0():
    task = into_jax.make_task(slider_xml(), **slider_kwargs(x0=[0, 0], init_noise=[0.1, 0.0]))
    assert task.x0.dtype == jnp.float32 and task.x0.shape == (2,)
    task2 = into_jax.make_task(slider_xml(), **slider_kwargs(x0=jnp.array([1, 0], jnp.int32)))
    assert task2.x0.dtype == jnp.float32 and float(task2.x0[0]) == 1.0


# -- collision geometry: refuse only what can collide ----------------------------------------
@pytest.mark.parametrize("geom", ["cylinder", "ellipsoid"])
def test_geometry_mjx_cannot_collide_is_rejected(geom):
    # Only geometry that can collide counts (issue 14): the block needs a partner that
    # MJX cannot collide it with, here a box floor (a lone block is accepted: below).
    floor = '<worldbody>\n    <geom name="floor" type="box" size="1 1 0.1" pos="0 0 -0.5"/>'
    xml = GOOD.format(geom=geom).replace("<worldbody>", floor, 1)
    with pytest.raises(ValueError, match=f"block \\(mjGEOM_{geom.upper()}\\)"):
        into_jax.make_task(xml, **slider_kwargs())


@pytest.mark.parametrize(
    "xml",
    [
        # Contacts switched off: a cylinder over a box (a pair MJX cannot collide).
        slider_xml("cylinder", "box", option='<option><flag contact="disable"/></option>'),
        slider_xml("cylinder", "box", option='<option><flag constraint="disable"/></option>'),
        slider_xml("ellipsoid", "box", option='<option><flag contact="disable"/></option>'),
        # Bits that match no other geom.
        slider_xml(
            "cylinder",
            "box",
            bits='contype="2" conaffinity="2"',
            floor_bits='contype="1" conaffinity="1"',
        ),
        # The cylinder's only partner is a geom of its own body.
        slider_xml("cylinder", None, body='<geom name="b2" type="box" size="0.1 0.1 0.1"/>'),
        # No partner at all (the old rule refused this).
        slider_xml("cylinder"),
        # Pairs MJX supports: cylinder and ellipsoid on a plane, cylinder on a sphere.
        slider_xml("cylinder", "plane"),
        slider_xml("ellipsoid", "plane"),
        slider_xml("cylinder", "sphere"),
        # A cylinder excluded from colliding with the world body.
        slider_xml(
            "cylinder", "box", extra='<contact><exclude body1="world" body2="block"/></contact>'
        ),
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
        task = into_jax.make_task(xml, **slider_kwargs())
    assert task.nx == 2
    # The task's own step traces (MJX accepted the model).
    assert jax.eval_shape(task.step, task.x0, jnp.zeros(1)).shape == (2,)


@pytest.mark.parametrize(
    "xml, geom",
    [
        (slider_xml("cylinder", "box"), "block (mjGEOM_CYLINDER) with floor (mjGEOM_BOX)"),
        (slider_xml("ellipsoid", "box"), "block (mjGEOM_ELLIPSOID) with floor (mjGEOM_BOX)"),
        # Bits match in one direction only: contype of one & conaffinity of the other.
        (
            slider_xml(
                "cylinder",
                "box",
                bits='contype="2" conaffinity="0"',
                floor_bits='contype="0" conaffinity="2"',
            ),
            "block (mjGEOM_CYLINDER) with floor (mjGEOM_BOX)",
        ),
        # An explicit <pair> collides even without matching bits.
        (
            slider_xml(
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
        into_jax.make_task(xml, **slider_kwargs())
    assert geom in str(e.value)


# -- values checked, not converted; success and failure alike ------------------------------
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
        into_jax.make_task(slider_xml(), **slider_kwargs(**over))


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
        into_jax.make_task(slider_xml(), **slider_kwargs(**{name: fn}))
