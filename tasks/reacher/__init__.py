"""Two-link planar reacher to a random target, after the DeepMind Control Suite's
``reacher-hard``. One of the untuned tasks (``tasks.names(group="untuned")``): built only
through :func:`into_jax.make_task`, with no method settings of its own.

Source: dm_control's ``suite/reacher.xml`` and ``suite/reacher.py`` (Tassa et al. 2018,
"DeepMind Control Suite"): links of 0.12 m and 0.1 m (the fingertip 0.12 m along the
hand), joint damping 0.01, motors of gear 0.05 in +-1, timestep 0.02 s; a target of
radius 0.015 ("hard") at a random angle and a random distance in [0.05, 0.2] m from the
shoulder. The MJCF here is written after it (``reacher.xml`` says what differs).

State ``x = (q_shoulder, q_wrist, a, r, and the four velocities)``: the target is the
point ``r (cos a, sin a)``, carried by two unactuated joints at rest, so that a seed's
initial state (:meth:`into_jax.Task.initial_state`, ``x0 + init_noise * N(0, I)``)
draws it. ``x0 = (0, 0, 0, 0.125, 0, 0, 0, 0)``; ``init_noise`` is ``pi`` on the
shoulder and on the target's angle (a normal of standard deviation ``pi``, wrapped, is
uniform on the circle to within 1.4 %), 1 rad on the wrist and 0.0375 m on the target's
distance (so [0.05, 0.2] m is +-2 standard deviations; the suite draws it uniformly).
A target beyond the arm's reach of 0.24 m (probability 0.1 %) cannot be reached.

The fingertip ``p(x) = 0.12 (cos q1, sin q1) + 0.12 (cos(q1 + q2), sin(q1 + q2))`` and
the target ``g(x) = r (cos a, sin a)`` are closed forms of the state (in the plane of
the arm; ``tests/test_untuned_tasks.py`` checks them against MuJoCo's kinematics).
Costs (per control step), smooth::

    l(x, u) = w_d |p(x) - g(x)|^2 + w_u |u|^2
    l_T(x)  = w_T |p(x) - g(x)|^2

with ``w_d = 1600``, ``w_u = 1``, ``w_T = 16000`` (config entries ``distance_weight``,
``control_weight``, ``terminal_weight``): by the untuned tasks' rule
(:data:`into_jax.tasks._costs.UNTUNED_RULE`), a distance at the success tolerance
(0.025 m) costs 1 per step, a full control 1, and the terminal state ten times a step.
No contacts, so the inference cost is the smooth cost.

Success: the fingertip within ``SUCCESS_DISTANCE = 0.025`` m of the target (the suite's
"hard" tolerance: the target's and the fingertip's radii), held for 25 steps (0.5 s),
within the budget of 250 steps (5 s).
"""

from __future__ import annotations

import os
from typing import Any

import jax.numpy as jnp
import mujoco

from into_jax.task import Task, load_mjcf, make_task
from into_jax.tasks import _costs

XML = os.path.join(os.path.dirname(__file__), "reacher.xml")

ARM, HAND = 0.12, 0.12  # shoulder to wrist, wrist to the fingertip's centre (m)
SUCCESS_DISTANCE = 0.025
X0 = (0.0, 0.0, 0.0, 0.125, 0.0, 0.0, 0.0, 0.0)
WEIGHTS = ("distance_weight", "control_weight", "terminal_weight")


def default_config() -> dict[str, Any]:
    """This task's settings (``tasks.get`` overrides any of them)."""
    return dict(
        horizon=50,  # 1 s at dt = 0.02
        episode_steps=250,  # 5 s
        success_hold_steps=25,  # 0.5 s
        init_noise=(jnp.pi, 1.0, jnp.pi, 0.0375, 0.0, 0.0, 0.0, 0.0),
        distance_weight=1600.0,
        control_weight=1.0,
        terminal_weight=16000.0,
    )


def fingertip(x):
    """The fingertip's ``(x, y)`` in the arm's plane, ``[2]``."""
    q1, q12 = x[0], x[0] + x[1]
    return jnp.stack(
        [ARM * jnp.cos(q1) + HAND * jnp.cos(q12), ARM * jnp.sin(q1) + HAND * jnp.sin(q12)]
    )


def target(x):
    """The target's ``(x, y)``, ``r (cos a, sin a)``, ``[2]``."""
    return x[3] * jnp.stack([jnp.cos(x[2]), jnp.sin(x[2])])


def distance2(x):
    """Squared fingertip-target distance."""
    return jnp.sum((fingertip(x) - target(x)) ** 2)


def make_costs(distance_weight, control_weight, terminal_weight):
    """``(running_cost, terminal_cost)`` with the weights as jit constants."""

    def running_cost(x, u):
        return distance_weight * distance2(x) + control_weight * jnp.sum(u**2)

    def terminal_cost(x):
        return terminal_weight * distance2(x)

    return running_cost, terminal_cost


def success(x):
    return distance2(x) < SUCCESS_DISTANCE**2


def make(mj_model: mujoco.MjModel | None = None, **overrides: Any) -> Task:
    """The reacher; keyword overrides replace entries of :func:`default_config`.

    ``mj_model`` replaces the bundled model (e.g. with other options).
    """
    config = {**default_config(), **overrides}
    weights = _costs.pop_weights(config, WEIGHTS)
    running, terminal = make_costs(*weights.values())
    return make_task(
        load_mjcf(XML) if mj_model is None else mj_model,
        name="reacher",
        running_cost=running,
        terminal_cost=terminal,
        success=success,
        x0=jnp.array(X0),
        costs="untuned",
        cost_weights=weights,
        **config,
    )
