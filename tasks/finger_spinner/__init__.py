"""Finger-spinner (the paper's Section V-B), as the authors built it.

A 2-link finger turns a passive spinner (model: ``finger_spinner.xml``, which cites
the geometry): the finger base at (-0.2, 0, -0.01), the spinner hinge straight below
it at (-0.2, 0, -0.4), 0.39 m away and within the fingertip's reach; the proximal
joint has ``ref = -90`` degrees, so ``q = 0`` points the finger along +x; very soft
contact (``solimp = "0 0.9 0.01"``, ``solref = ".02 1"``). State
``x = (q_proximal, q_distal, q_spinner, and their velocities)`` in R^6; the start is
``(0.57, 0, -4.5, 0, 0, 0)`` (the authors'), the goal spinner angle 0 (the goal state
is 0; the cost ignores the finger).

Deviations forced by MJX (details in the XML): pyramidal friction cones (jacfwd through
MJX's elliptic cones is NaN), solver iterations 4 / 8 line-search, not 200
(docs/FIDELITY.md, "The contact tasks' MJX solver settings and cones"), and no cylinder decorations.

Linearisation (iLQG's ``A_t, B_t``): at the start the spinner rests, held by its
hinge's frictionloss (sticking), and ``jax.jacfwd`` through MJX's solver is wrong
there: MJX's warm start is already the solution, its solver loop runs no iteration,
and forward mode returns ``d omega'/d omega = -6.63`` where central differences of the
same MJX step (and C MuJoCo's ``mjd_transitionFD``) give 0.142; that unstable linear
model fails iLQG's float32 backward pass at every ``mu``. iLQG's default
``derivatives="implicit"`` differentiates the constraint solve implicitly
(:func:`into_jax.derivatives.implicit_forward`, ``docs/DESIGN.md``): the same MJX step,
whose Jacobians match its central differences at the start and ``jacfwd`` in contact
(``python -m into_jax_benchmarks.linearization --task finger_spinner --x64 --contact 4``).
The paper's C++ iLQG "uses derivative information at contacts" of MuJoCo 2.0 and
does not say how it took them; ours are the exact derivatives of the MJX step
(``derivatives="central"`` gives its finite differences instead, ``"jacfwd"`` MJX's
forward mode as it stands).

Measured with C MuJoCo (float64): from the start the fingertip is out of contact
range; over a sweep of both finger angles it penetrates the spinner (at angle -4.5) by
up to 5 cm; 64 episodes of 225 steps of held uniform random controls from the start
touch the spinner in 49 episodes (4.3 % of steps).

Smooth cost (iLQG and the samplers)::

    l(x, u) = (x - g)' Q (x - g) + u' R u
    l_T(x)  = (x - g)' Q_T (x - g)

Cost sets (config entry ``costs``; explicit ``Q``, ``Q_T``, ``R`` entries win):

* ``"paper"`` (default): ``Q = Q_T = diag(0, 0, 1.5e4, 0, 0, 50)``; ``R = 0.1 I`` is
  ours (the paper gives none; as in the cartpole): it keeps ``Quu`` positive definite
  where ``B`` vanishes (finger out of contact).
* ``"authors"``: nothing beyond the paper is known of the authors' finger cost (their
  finger task code was not read), so the same weights as ``"paper"``; the set exists
  so that every task takes ``costs="authors"``.

Inference cost (samplers only) adds, at every ``x_{t+1}``, the paper's contact term::

    contact_cost(x, f) = 1(no finger-spinner contact) * (x - g)' Q (x - g)

i.e. a step without contact costs its state error twice. The feature ``f = [d]`` is the
smallest signed distance between a finger geom (proximal link, fingertip) and a spinner
capsule, read from MJX's contact arrays; "contact" is ``d < CONTACT_TOL = 1e-3`` m
(touching, or within 1 mm: MuJoCo's soft contacts act at ``d < 0``, the millimetre
keeps a grazing contact from flickering). The paper's "error" is not specified
further; the authors' text says it "tracks the global positions of bodies". We use the
state-error quadratic, the one quantity the task defines, so the term is on the cost's
own scale.

Success (ours; the authors' code has none): ``|q_spinner| < 0.2`` rad and
``|qdot_spinner| < 1`` rad/s, held for 50 steps (0.5 s), within 2000 steps (20 s).

Per-seed perturbation of ``x0``: N(0, 0.05^2) on each joint angle, none on velocities.

Hyperparameters (the paper): InTO K = 10, beta = 0.25, lambda = 0.5, k = 1; MPPI
K = 30, lambda = 0.5 (the naive combination as MPPI); Sigma = 0.25 I.
"""

from __future__ import annotations

import os
from typing import Any

import jax.numpy as jnp
import mujoco

from into_jax.task import Task, load_mjcf, pair_distance_feature, quadratic_form
from into_jax.tasks import _costs, settings

XML = os.path.join(os.path.dirname(__file__), "finger_spinner.xml")

GOAL = jnp.zeros(6)
X0 = jnp.array([0.57, 0.0, -4.5, 0.0, 0.0, 0.0])
_PAPER = dict(Q=[0.0, 0.0, 1.5e4, 0.0, 0.0, 50.0], Q_T=[0.0, 0.0, 1.5e4, 0.0, 0.0, 50.0])
COSTS = {"paper": dict(_PAPER, R=[0.1, 0.1]), "authors": dict(_PAPER, R=[0.1, 0.1])}
# The paper's weights (module constants kept for callers that read them).
Q = jnp.diag(jnp.array(COSTS["paper"]["Q"]))
Q_T = jnp.diag(jnp.array(COSTS["paper"]["Q_T"]))
R = jnp.diag(jnp.array(COSTS["paper"]["R"]))
CONTACT_TOL = 1e-3
FINGER_GEOMS = ["proximal", "fingertip"]
OBJECT_GEOMS = ["cap1", "cap2"]


def default_config() -> dict[str, Any]:
    """The paper's settings for this task (``tasks.get`` overrides any of them)."""
    return dict(
        horizon=75,  # 0.75 s at dt = 0.01
        episode_steps=2000,
        success_hold_steps=50,
        n_substeps=1,
        init_noise=(0.05, 0.05, 0.05, 0.0, 0.0, 0.0),
        costs="paper",  # or "authors"; see the module docstring
        Q=None,  # None: from the cost set; else a diagonal [6] or a 6x6 matrix
        Q_T=None,
        R=None,  # None, a scalar, [2] or 2x2
    )


def in_contact(features):
    """Finger touches the spinner (``features[0]``: min finger-spinner distance)."""
    return features[0] < CONTACT_TOL


def make_costs(Q, Q_T, R):
    """``(running_cost, terminal_cost, contact_cost)`` with the weights as jit constants."""
    state_error = quadratic_form(GOAL, Q)
    terminal_cost = quadratic_form(GOAL, Q_T)

    def running_cost(x, u):
        return state_error(x) + u @ R.astype(u.dtype) @ u

    def contact_cost(x, features):
        return jnp.where(in_contact(features), 0.0, 1.0).astype(x.dtype) * state_error(x)

    return running_cost, terminal_cost, contact_cost


running_cost, terminal_cost, contact_cost = make_costs(Q, Q_T, R)


def success(x):
    return (jnp.abs(x[2]) < 0.2) & (jnp.abs(x[5]) < 1.0)


def make(mj_model: mujoco.MjModel | None = None, **overrides: Any) -> Task:
    """The finger-spinner task; keyword overrides replace entries of :func:`default_config`.

    ``mj_model`` replaces the bundled model (e.g. with other solver options); it must
    keep the geom names.
    It registers this task's rows of :mod:`into_jax.tasks.settings` first.
    """
    settings.register("finger_spinner")
    cost_config, config = _costs.split_config({**default_config(), **overrides})
    label, w = _costs.resolve(COSTS, 6, 2, **cost_config)
    running, terminal, contact = make_costs(w["Q"], w["Q_T"], w["R"])
    mj_model = load_mjcf(XML) if mj_model is None else mj_model
    contact_features = pair_distance_feature(mj_model, FINGER_GEOMS, OBJECT_GEOMS)

    return Task(
        mj_model,
        name="finger_spinner",
        running_cost=running,
        terminal_cost=terminal,
        contact_features=contact_features,
        contact_cost=contact,
        costs=label,
        cost_weights=w,
        success=success,
        x0=X0,
        goal=GOAL,
        **config,
    )
