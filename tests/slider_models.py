"""A one-joint slider in MJCF, for the task API's checks (``tests/test_task.py``) and
the episode driver's (``tests/test_mpc.py``): cheap to build, nothing to compile."""

import jax.numpy as jnp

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


def slider_xml(geom="box", floor=None, option="", bits="", floor_bits="", body="", extra=""):
    world = "" if floor is None else FLOOR.format(floor=floor, bits=floor_bits)
    return SLIDER.format(option=option, world=world, geom=geom, bits=bits, body=body, extra=extra)


def slider_kwargs(**over):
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
