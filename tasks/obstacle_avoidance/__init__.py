"""Obstacle avoidance (the paper's Section V-D).

The push-object arm, without the ball, must reach a joint-space goal past four
static spheres (model: ``obstacle_avoidance.xml``, which cites the geometry). State
``x = (q1, q2, q3, and their velocities)`` in R^6.

Arm frame (the authors'): all three hinges turn about -z (clockwise seen from above
for growing angles) and the first joint has the authors' ``ref = -90`` (radians, as
their ``angle="radian"`` model reads it; not -pi/2). The link directions in the x-y
plane are ``phi1 = pi/2 + ref - q1 = -0.4646 - q1`` (mod 2 pi), ``phi2 = phi1 - q2``,
``phi3 = phi2 - q3``; the base is at the origin, links 0.17 / 0.16 / 0.16 m. So at the
start ``q = 0`` the straight arm points 26.6 degrees below +x (its tip at (0.438,
-0.220)), and at the goal it points at 136.2 degrees (tip (-0.355, 0.338)), towards
the authors' target marker (-0.350, 0.381). Why this frame: it is the frame of the
authors' MJCF (their body rotation, hinge axis and ref; see the XML), so the obstacle
course relative to the arm is theirs; with ref read as -pi/2 the start would point
along +x and the goal at 162.8 degrees. Start: 0; goal
``(3 pi + 0.3, 0, 0, 0, 0, 0)`` = ``(9.72, 0, 0, 0, 0, 0)``: one and a half turns of
the first joint (the authors' and the paper's 9.72 rad; no angle wrapping).

Smooth cost (no distance-to-obstacle term, as in the paper)::

    l(x, u) = (x - g)' Q (x - g) + u' R u
    l_T(x)  = (x - g)' Q_T (x - g)

Cost sets (config entry ``costs``; explicit ``Q``, ``Q_T``, ``R`` entries win):

* ``"paper"`` (default): ``Q = diag(100, 10, 10, 0, 0, 0)``,
  ``Q_T = diag(100, 100, 100, 10, 1, 1)``; ``R = 0.1 I`` is ours (the paper gives
  none; as in the cartpole).
* ``"authors"``: DESIGN.md's record of the authors' code: ``Q = diag(100, 1, 1, 0, 0,
  0)``, ``Q_T = diag(1000, 100, 10, 10, 10, 10)``; ``R = 1e-4 I`` from their
  ``app/tasks/par_mppi_ilqr_planar_obstacle.cpp`` at commit 5e774e7 (that commit's
  terminal weights are diag(5000, 500, 50, 50, 50, 50); we keep DESIGN.md's).

Inference cost adds, at every ``x_{t+1}``, the authors' constant penalty::

    contact_cost(x, f) = 5e5 * 1(arm touches an obstacle)

with ``f = [d]``, the smallest signed distance between an arm capsule and an obstacle
sphere from MJX's contact arrays, and "touches" meaning ``d < CONTACT_TOL = 1e-3`` m.
(The paper writes the term as ``1(x) * error``; the authors' code charges 5e5, which we
follow: a constant makes any touching sample lose to any clean one of similar cost.)

Success (ours): ``|q1 - 9.72| < 0.2``, ``|q2|, |q3| < 0.3`` rad and every joint speed
below 1 rad/s, held for 50 steps (0.5 s), within 1250 steps (12.5 s), and no obstacle
contact in the whole episode: ``failure(x, f) = in_contact(f)`` is checked by the
driver on every executed step, and an episode with any contact cannot succeed.

Per-seed perturbation of ``x0``: N(0, 0.05^2) on the joint angles, none on velocities.

Hyperparameters (the paper): InTO K = 50, beta = 20, lambda = 0.1, k = 1; MPPI
K = 100, lambda = 0.1 (the naive combination as MPPI); Sigma = 0.25 I.
"""

from __future__ import annotations

import os
from typing import Any

import jax.numpy as jnp
import mujoco
import numpy as np

from into_jax.task import Task, load_mjcf, pair_distance_feature, quadratic_form
from into_jax.tasks import _costs, settings

XML = os.path.join(os.path.dirname(__file__), "obstacle_avoidance.xml")

GOAL_Q1 = 3 * float(jnp.pi) + 0.3  # 9.7248 rad
GOAL = jnp.array([GOAL_Q1, 0.0, 0.0, 0.0, 0.0, 0.0])
X0 = jnp.zeros(6)
COSTS = {
    "paper": dict(Q=[100.0, 10.0, 10.0, 0, 0, 0], Q_T=[100.0, 100, 100, 10, 1, 1], R=[0.1] * 3),
    "authors": dict(Q=[100.0, 1, 1, 0, 0, 0], Q_T=[1000.0, 100, 10, 10, 10, 10], R=[1e-4] * 3),
}
# The paper's weights (module constants kept for callers that read them).
Q = jnp.diag(jnp.array(COSTS["paper"]["Q"]))
Q_T = jnp.diag(jnp.array(COSTS["paper"]["Q_T"]))
R = jnp.diag(jnp.array(COSTS["paper"]["R"]))
# The arm frame (module docstring): joint 1's ref, in radians, as in the XML.
JOINT1_REF = -90.0
LINK_LENGTHS = (0.17, 0.16, 0.16)
CONTACT_TOL = 1e-3
CONTACT_PENALTY = 5e5
ARM_GEOMS = ["link1", "link2", "link3"]
OBSTACLE_GEOMS = ["obstacle1", "obstacle2", "obstacle3", "obstacle4"]


def default_config() -> dict[str, Any]:
    """The paper's settings for this task (``tasks.get`` overrides any of them)."""
    return dict(
        horizon=75,
        episode_steps=1250,
        success_hold_steps=50,
        n_substeps=1,
        init_noise=(0.05, 0.05, 0.05, 0.0, 0.0, 0.0),
        costs="paper",  # or "authors"; see the module docstring
        Q=None,  # None: from the cost set; else a diagonal [6] or a 6x6 matrix
        Q_T=None,
        R=None,  # None, a scalar, [3] or 3x3
    )


def make_costs(Q, Q_T, R):
    """``(running_cost, terminal_cost)`` with the weights as jit constants."""
    state_error = quadratic_form(GOAL, Q)
    terminal_cost = quadratic_form(GOAL, Q_T)

    def running_cost(x, u):
        return state_error(x) + u @ R.astype(u.dtype) @ u

    return running_cost, terminal_cost


running_cost, terminal_cost = make_costs(Q, Q_T, R)


def joint_positions(q):
    """Closed form of the arm frame: ``[4, 2]`` x-y positions of the base, joints 2
    and 3 and the tip at joint angles ``q`` (numpy)."""
    phi = np.pi / 2 + JOINT1_REF - np.cumsum(np.asarray(q, np.float64)[:3])
    steps = np.asarray(LINK_LENGTHS)[:, None] * np.stack([np.cos(phi), np.sin(phi)], 1)
    return np.concatenate([np.zeros((1, 2)), np.cumsum(steps, 0)])


def in_contact(features):
    """The arm touches an obstacle (``features[0]``: min arm-obstacle distance)."""
    return features[0] < CONTACT_TOL


def contact_cost(x, features):
    return jnp.where(in_contact(features), CONTACT_PENALTY, 0.0).astype(x.dtype)


def failure(x, features):
    del x
    return in_contact(features)


def success(x):
    pose = (jnp.abs(x[0] - GOAL_Q1) < 0.2) & (jnp.abs(x[1]) < 0.3) & (jnp.abs(x[2]) < 0.3)
    return pose & jnp.all(jnp.abs(x[3:6]) < 1.0)


def make(mj_model: mujoco.MjModel | None = None, **overrides: Any) -> Task:
    """The obstacle-avoidance task; keyword overrides replace entries of :func:`default_config`.

    ``mj_model`` replaces the bundled model (e.g. with other solver options); it must
    keep the geom names.
    It registers this task's rows of :mod:`into_jax.tasks.settings` first.
    """
    settings.register("obstacle_avoidance")
    cost_config, config = _costs.split_config({**default_config(), **overrides})
    label, w = _costs.resolve(COSTS, 6, 3, **cost_config)
    running, terminal = make_costs(w["Q"], w["Q_T"], w["R"])
    mj_model = load_mjcf(XML) if mj_model is None else mj_model
    contact_features = pair_distance_feature(mj_model, ARM_GEOMS, OBSTACLE_GEOMS)

    return Task(
        mj_model,
        name="obstacle_avoidance",
        running_cost=running,
        terminal_cost=terminal,
        costs=label,
        cost_weights=w,
        contact_features=contact_features,
        contact_cost=contact_cost,
        failure=failure,
        success=success,
        x0=X0,
        goal=GOAL,
        **config,
    )
