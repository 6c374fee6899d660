"""Push-T: a spherical pusher pushes a T-shaped block to a goal pose in the plane, after
hydrax's ``pusht`` (the task of Chi et al. 2023, "Diffusion Policy", and of gym-pusht).
The untuned contact task (``tasks.names(group="untuned")``): built only through
:func:`into_jax.make_task`, with no method settings of its own.

Source: hydrax (Kurtz, an MJX sampling-MPC library), ``models/pusht/pusht.xml`` and
``tasks/pusht.py``: the T's boxes and slides, the pusher sphere and its position
actuators. The MJCF here is written after it (``push_t.xml`` says what differs).

State ``x = (T x, T y, T angle, pusher x, pusher y, and the five velocities)`` in R^10;
the T's pose is that of its stem's centre. Start ``x0``: the T at the origin, upright
(angle 0), the pusher 0.1 m below it at rest; per seed ``N(0, 0.02^2)`` on the T's
position, ``N(0, 0.3^2)`` on its angle, none on the pusher or the velocities. Goal
``G``: the T at ``(0.1, 0.1)``, angle 0 (0.14 m away).

Smooth cost (iLQG and the samplers), with ``e_p = (T x, T y) - G_xy``,
``e_a = T angle - G_angle`` and the pusher's position ``s = (pusher x, pusher y)``::

    l(x, u) = w_p |e_p|^2 + w_a e_a^2 + w_reach |s - (T x, T y)|^2 + w_u |u - s|^2
    l_T(x)  = w_T (w_p |e_p|^2 + w_a e_a^2)

with ``w_p = 2500``, ``w_a = 25``, ``w_reach = 100``, ``w_u = 1 / 0.3^2``,
``w_T = 10`` (config entries ``position_weight``, ``angle_weight``, ``reach_weight``,
``control_weight``, ``terminal_factor``): by the untuned tasks' rule
(:data:`into_jax.tasks._costs.UNTUNED_RULE`) an error at the success tolerance (0.02 m,
0.2 rad) costs 1 per step, the terminal state ten times a step, and the actuator's
largest effort 1 (a position actuator's force is ``kp (u - s)``, so the control term is
the commanded displacement, 1 at the whole range of 0.3 m). ``w_reach`` draws the pusher
to the T (1 at 0.1 m, the T's size), as hydrax's "close to block" term does: without it
the smooth cost's gradient with respect to the controls is zero until the pusher
touches the T.

Inference cost (samplers only) adds, at every ``x_{t+1}``, the contact term of the
paper's contact tasks::

    contact_cost(x, f) = 1(no pusher-T contact) * (w_p |e_p|^2 + w_a e_a^2)

where the feature ``f = [d]`` is the smallest signed distance between the pusher and
the T's two boxes from MJX's contact arrays and "contact" is ``d < CONTACT_TOL = 1e-3``
m: a step without contact costs its block error twice.

Success: ``|e_p| < 0.02`` m and ``|wrap(e_a)| < 0.2`` rad, held for 50 steps (0.5 s),
within the budget of 1500 steps (15 s).
"""

from __future__ import annotations

import os
from typing import Any

import jax.numpy as jnp
import mujoco

from into_jax.task import Task, load_mjcf, make_task, pair_distance_feature
from into_jax.tasks import _costs

XML = os.path.join(os.path.dirname(__file__), "push_t.xml")

GOAL = (0.1, 0.1, 0.0)  # T x, T y, T angle
X0 = (0.0, 0.0, 0.0, 0.0, -0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
POSITION_TOL, ANGLE_TOL = 0.02, 0.2
CONTACT_TOL = 1e-3
PUSHER_GEOMS = ["pusher"]
T_GEOMS = ["stem", "bar"]
WEIGHTS = ("position_weight", "angle_weight", "reach_weight", "control_weight", "terminal_factor")


def default_config() -> dict[str, Any]:
    """This task's settings (``tasks.get`` overrides any of them)."""
    return dict(
        horizon=50,  # 0.5 s at dt = 0.01
        episode_steps=1500,  # 15 s
        success_hold_steps=50,  # 0.5 s
        init_noise=(0.02, 0.02, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        position_weight=1.0 / POSITION_TOL**2,
        angle_weight=1.0 / ANGLE_TOL**2,
        reach_weight=100.0,
        control_weight=1.0 / 0.3**2,
        terminal_factor=10.0,
    )


def in_contact(features):
    """The pusher touches the T (``features[0]``: the smallest pusher-T distance)."""
    return features[0] < CONTACT_TOL


def make_costs(position_weight, angle_weight, reach_weight, control_weight, terminal_factor):
    """``(running_cost, terminal_cost, contact_cost)`` with the weights as jit constants."""

    def block_error(x):
        goal = jnp.asarray(GOAL, x.dtype)
        return (
            position_weight * jnp.sum((x[:2] - goal[:2]) ** 2)
            + angle_weight * (x[2] - goal[2]) ** 2
        )

    def running_cost(x, u):
        reach = reach_weight * jnp.sum((x[3:5] - x[:2]) ** 2)
        return block_error(x) + reach + control_weight * jnp.sum((u - x[3:5]) ** 2)

    def terminal_cost(x):
        return terminal_factor * block_error(x)

    def contact_cost(x, features):
        return jnp.where(in_contact(features), 0.0, 1.0).astype(x.dtype) * block_error(x)

    return running_cost, terminal_cost, contact_cost


def success(x):
    goal = jnp.asarray(GOAL, x.dtype)
    angle = x[2] - goal[2]
    angle = jnp.arctan2(jnp.sin(angle), jnp.cos(angle))
    return (jnp.linalg.norm(x[:2] - goal[:2]) < POSITION_TOL) & (jnp.abs(angle) < ANGLE_TOL)


def make(mj_model: mujoco.MjModel | None = None, **overrides: Any) -> Task:
    """Push-T; keyword overrides replace entries of :func:`default_config`.

    ``mj_model`` replaces the bundled model (e.g. with other solver options); it must
    keep the geom names.
    """
    config = {**default_config(), **overrides}
    weights = _costs.pop_weights(config, WEIGHTS)
    running, terminal, contact = make_costs(*weights.values())
    mj_model = load_mjcf(XML) if mj_model is None else mj_model
    return make_task(
        mj_model,
        name="push_t",
        running_cost=running,
        terminal_cost=terminal,
        contact_features=pair_distance_feature(mj_model, PUSHER_GEOMS, T_GEOMS),
        contact_cost=contact,
        success=success,
        x0=jnp.array(X0),
        goal=jnp.array([*GOAL, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        costs="untuned",
        cost_weights=weights,
        **config,
    )
