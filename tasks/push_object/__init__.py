"""Push object (the paper's Section V-C).

A 3-link planar arm pushes a ball on x/y slides towards a goal (model:
``push_object.xml``, which cites the geometry). As in the authors' model the ball
sits on a floor with gravity on, on x/y slides with its centre at its radius; there
the floor contact gives no constraint rows (measured with C MuJoCo, see the XML), so
the ball is slowed by its slide damping alone (``b = 3``, ``m = 0.6``: time constant
0.2 s; from 0.3 m/s it glides 6 cm), and our floor plane is visual.
State ``x = (q1, q2, q3, ball x, ball y, and the 5 velocities)``
in R^10; start: arm straight along +x, ball at (-0.15, 0.42) at rest (the authors');
goal: ball at (0.25, -0.22) at rest. (The paper prints the goal as
``(0, 0, 0, 0.25, -0.22, 0.022, 0, 0, 0, 0)``; the 0.022 sits on a velocity whose
weight is 0, so it changes nothing, and we use 0.)

Smooth cost (iLQG and the samplers)::

    l(x, u) = (x - g)' Q (x - g) + u' R u
    l_T(x)  = (x - g)' Q_T (x - g)

Inference cost (samplers only) adds, at every ``x_{t+1}``::

    contact_cost(x, f) = (c + 1(no arm-ball contact)) * (x - g)' Q (x - g)

Cost sets (config entry ``costs``; explicit ``Q``, ``Q_T``, ``R`` entries win; ``c``
belongs to the set):

* ``"paper"`` (default): ``Q = diag(0, 0, 0, 1e5, 1e5, 0, 0, 0, 5e2, 5e2)``,
  ``Q_T = diag(0, 0, 0, 1e5, 1e5, 0, 0, 0, 0, 0)``, ``c = 0`` (the paper's binary
  term); ``R = 0.1 I`` is ours (the paper gives none; as in the cartpole).
* ``"authors"``: the authors' final-results code as DESIGN.md records it: the
  sampler's running cost is the state error times ``(1001 + 1(no contact))``, i.e.
  ``c = 1000`` on top of the smooth cost's own error term; the velocity weights sit in
  the terminal cost: ``Q = diag(0, 0, 0, 1e5, 1e5, 0, ..., 0)``,
  ``Q_T = diag(0, 0, 0, 1e5, 1e5, 0, 0, 0, 5e2, 5e2)``; ``R = 1e-7 I``. (The position
  and velocity weights are the paper's, moved; that reading is ours. An earlier
  commit of theirs, ``app/tasks/par_mppi_ilqr_planar_push_2d.cpp`` at 5e774e7, has
  other numbers: Q = diag(.., 10, 10, .., 0.1, 0.1), Q_T = diag(.., 1e3, 1e3, .., 10,
  10), R = 0.1, and factors (1 + 1(no contact)) running, (1 + 1000 1(no contact))
  terminal.) iLQG sees only the smooth cost, as their iLQG's own ``CostFunction``.

with ``f = [d]``, the smallest signed distance between an arm capsule and the ball from
MJX's contact arrays, and contact meaning ``d < CONTACT_TOL = 1e-3`` m (see the
finger-spinner task for why the millimetre and why the state-error quadratic).

Success (ours): ball within 0.04 m of the goal (about its radius) and slower than
0.05 m/s, held for 50 steps (0.5 s), within 2000 steps (20 s).

Per-seed perturbation of ``x0``: N(0, 0.05^2) on the arm angles, N(0, 0.01^2) m on the
ball position, none on velocities.

Hyperparameters (the paper): InTO K = 50, beta = 1, lambda = 0.25, k = 1; MPPI
K = 80, lambda = 0.25 (the naive combination as MPPI); Sigma = 0.25 I.
"""

from __future__ import annotations

import os
from typing import Any

import jax.numpy as jnp
import mujoco

from into_jax.task import Task, load_mjcf, pair_distance_feature, quadratic_form
from into_jax.tasks import _costs, settings

XML = os.path.join(os.path.dirname(__file__), "push_object.xml")

BALL_START = (-0.15, 0.42)
BALL_GOAL = (0.25, -0.22)
GOAL = jnp.array([0.0, 0.0, 0.0, *BALL_GOAL, 0.0, 0.0, 0.0, 0.0, 0.0])
X0 = jnp.array([0.0, 0.0, 0.0, *BALL_START, 0.0, 0.0, 0.0, 0.0, 0.0])
_POS = [0.0, 0.0, 0.0, 1e5, 1e5, 0.0, 0.0, 0.0, 0.0, 0.0]
_POS_VEL = [0.0, 0.0, 0.0, 1e5, 1e5, 0.0, 0.0, 0.0, 5e2, 5e2]
COSTS = {
    "paper": dict(Q=_POS_VEL, Q_T=_POS, R=[0.1] * 3),
    "authors": dict(Q=_POS, Q_T=_POS_VEL, R=[1e-7] * 3),
}
# ``c`` of the contact term (module docstring), per cost set.
CONTACT_OFFSET = {"paper": 0.0, "authors": 1000.0}
# The paper's weights (module constants kept for callers that read them).
Q = jnp.diag(jnp.array(COSTS["paper"]["Q"]))
Q_T = jnp.diag(jnp.array(COSTS["paper"]["Q_T"]))
R = jnp.diag(jnp.array(COSTS["paper"]["R"]))
CONTACT_TOL = 1e-3
SUCCESS_RADIUS = 0.04
SUCCESS_SPEED = 0.05
ARM_GEOMS = ["link1", "link2", "link3"]
OBJECT_GEOMS = ["ball"]


def default_config() -> dict[str, Any]:
    """The paper's settings for this task (``tasks.get`` overrides any of them)."""
    return dict(
        horizon=75,
        episode_steps=2000,
        success_hold_steps=50,
        n_substeps=1,
        init_noise=(0.05, 0.05, 0.05, 0.01, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0),
        costs="paper",  # or "authors"; see the module docstring
        Q=None,  # None: from the cost set; else a diagonal [10] or a 10x10 matrix
        Q_T=None,
        R=None,  # None, a scalar, [3] or 3x3
    )


def in_contact(features):
    """The arm touches the ball (``features[0]``: min arm-ball distance)."""
    return features[0] < CONTACT_TOL


def make_costs(Q, Q_T, R, offset=0.0):
    """``(running_cost, terminal_cost, contact_cost)`` with the weights as jit constants;
    ``offset`` is ``c`` of the contact term."""
    state_error = quadratic_form(GOAL, Q)
    terminal_cost = quadratic_form(GOAL, Q_T)

    def running_cost(x, u):
        return state_error(x) + u @ R.astype(u.dtype) @ u

    def contact_cost(x, features):
        factor = jnp.where(in_contact(features), offset, offset + 1.0).astype(x.dtype)
        return factor * state_error(x)

    return running_cost, terminal_cost, contact_cost


running_cost, terminal_cost, contact_cost = make_costs(Q, Q_T, R)


def success(x):
    goal = jnp.asarray(BALL_GOAL, x.dtype)
    near = jnp.linalg.norm(x[3:5] - goal) < SUCCESS_RADIUS
    slow = jnp.linalg.norm(x[8:10]) < SUCCESS_SPEED
    return near & slow


def make(mj_model: mujoco.MjModel | None = None, **overrides: Any) -> Task:
    """The push-object task; keyword overrides replace entries of :func:`default_config`.

    ``mj_model`` replaces the bundled model (e.g. with other solver options); it must
    keep the geom names.
    It registers this task's rows of :mod:`into_jax.tasks.settings` first.
    """
    settings.register("push_object")
    cost_config, config = _costs.split_config({**default_config(), **overrides})
    label, w = _costs.resolve(COSTS, 10, 3, **cost_config)
    offset = CONTACT_OFFSET[cost_config.get("costs", "paper")]
    running, terminal, contact = make_costs(w["Q"], w["Q_T"], w["R"], offset)
    mj_model = load_mjcf(XML) if mj_model is None else mj_model
    contact_features = pair_distance_feature(mj_model, ARM_GEOMS, OBJECT_GEOMS)

    return Task(
        mj_model,
        name="push_object",
        running_cost=running,
        terminal_cost=terminal,
        contact_features=contact_features,
        contact_cost=contact,
        costs=label,
        cost_weights=dict(w, contact_offset=offset),
        success=success,
        x0=X0,
        goal=GOAL,
        **config,
    )
