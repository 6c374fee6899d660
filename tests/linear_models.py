"""A point mass on two slide joints: with MuJoCo's semi-implicit Euler and no
gravity, damping or limits, its control step is exactly linear::

    v' = v + dt b u,   q' = q + dt v'      (b = gear / mass)

so ``A = [[I, dt I], [0, I]]`` and ``B = [[dt^2 b I], [dt b I]]``.
"""

import numpy as np

DT = 0.05
MASS = 2.0
GEAR = 3.0
B_GAIN = GEAR / MASS

POINT_MASS_XML = f"""
<mujoco model="point_mass">
  <option timestep="{DT}" integrator="Euler" gravity="0 0 0">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <body name="mass">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <geom type="sphere" size="0.05" mass="{MASS}" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" gear="{GEAR}" ctrllimited="false"/>
    <motor joint="y" gear="{GEAR}" ctrllimited="false"/>
  </actuator>
</mujoco>
"""


def analytic_AB():
    eye = np.eye(2)
    A = np.block([[eye, DT * eye], [np.zeros((2, 2)), eye]])
    B = np.vstack([DT**2 * B_GAIN * eye, DT * B_GAIN * eye])
    return A, B


def point_mass_goal_task(horizon: int, goal, episode_steps: int = 10):
    """The point mass as a Task: quadratic cost to ``goal`` ``[4]``, success within 1 cm."""
    import jax.numpy as jnp

    import into_jax

    goal = jnp.asarray(goal)
    return into_jax.make_task(
        POINT_MASS_XML,
        running_cost=lambda x, u: jnp.sum((x - goal) ** 2) + 0.1 * jnp.sum(u**2),
        terminal_cost=lambda x: 10 * jnp.sum((x - goal) ** 2),
        success=lambda x: jnp.linalg.norm(x - goal) < 1e-2,
        horizon=horizon,
        episode_steps=episode_steps,
        x0=jnp.zeros(4),
    )
