"""Finger-spinner (the paper's Section V-B).

A 2-link finger turns a passive spinner (model: ``finger_spinner.xml``; it documents
two departures from the authors' model: the spinner sits 0.4 m beside the finger base,
because at (-0.2, -0.4) the finger cannot reach it from the start angle, and friction
cones are pyramidal, because jacfwd through MJX's elliptic cones is NaN). State
``x = (q_proximal, q_distal, q_spinner, and their velocities)`` in R^6; the start is
``(0.57, 0, -4.5, 0, 0, 0)`` (the authors'), the goal spinner angle 0 (the goal state
is 0; the cost ignores the finger).

Smooth cost (iLQG and the samplers), the paper's Q::

    l(x, u) = (x - g)' Q (x - g) + u' R u,   Q = Q_T = diag(0, 0, 1.5e4, 0, 0, 50)
    l_T(x)  = (x - g)' Q_T (x - g)

``R = 0.1 I`` is ours (the paper gives none; as in the cartpole): it keeps ``Quu``
positive definite where ``B`` vanishes (finger out of contact).

Inference cost (samplers only) adds, at every ``x_{t+1}``, the paper's contact term::

    contact_cost(x, f) = 1(no finger-spinner contact) * (x - g)' Q (x - g)

i.e. a step without contact costs its state error twice. The feature ``f = [d]`` is the
smallest signed distance between a finger capsule and a spinner capsule, read from
MJX's contact arrays; "contact" is ``d < CONTACT_TOL = 1e-3`` m (touching, or within
1 mm: MuJoCo's soft contacts act at ``d < 0``, the millimetre keeps a grazing contact
from flickering). The paper's "error" is not specified further; the authors' text says
it "tracks the global positions of bodies". We use the state-error quadratic, the one
quantity the task defines, so the term is on the cost's own scale.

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

XML = os.path.join(os.path.dirname(__file__), "finger_spinner.xml")

GOAL = jnp.zeros(6)
X0 = jnp.array([0.57, 0.0, -4.5, 0.0, 0.0, 0.0])
Q = jnp.diag(jnp.array([0.0, 0.0, 1.5e4, 0.0, 0.0, 50.0]))
Q_T = Q
R = 0.1 * jnp.eye(2)
CONTACT_TOL = 1e-3
FINGER_GEOMS = ["proximal", "distal"]
OBJECT_GEOMS = ["cap1", "cap2"]


def default_config() -> dict[str, Any]:
    """The paper's settings for this task (``tasks.get`` overrides any of them)."""
    return dict(
        horizon=75,  # 0.75 s at dt = 0.01
        episode_steps=2000,
        success_hold_steps=50,
        n_substeps=1,
        init_noise=(0.05, 0.05, 0.05, 0.0, 0.0, 0.0),
        defaults={
            "into": dict(num_samples=10, lambda_=0.5, beta=0.25, k=1.0, noise_sigma=0.25),
            "mppi": dict(num_samples=30, lambda_=0.5, noise_sigma=0.25),
            "naive": dict(num_samples=30, lambda_=0.5, noise_sigma=0.25),
            "ilqg": dict(),
            # Beyond the paper. into-adaptive: the paper's InTO K and beta only (no
            # lambda or k: those are automatic, the same settings on every task);
            # ps and cem: samplers, at MPPI's sample count (the sampling-only budget).
            "into-adaptive": dict(num_samples=10, beta=0.25),
            "ps": dict(num_samples=30, noise_sigma=0.25),
            "cem": dict(num_samples=30, num_elites=3, noise_sigma=0.25),
            "gradshoot": dict(),
        },
    )


state_error = quadratic_form(GOAL, Q)
terminal_cost = quadratic_form(GOAL, Q_T)


def running_cost(x, u):
    return state_error(x) + u @ R.astype(u.dtype) @ u


def in_contact(features):
    """Finger touches the spinner (``features[0]``: min finger-spinner distance)."""
    return features[0] < CONTACT_TOL


def contact_cost(x, features):
    return jnp.where(in_contact(features), 0.0, 1.0).astype(x.dtype) * state_error(x)


def success(x):
    return (jnp.abs(x[2]) < 0.2) & (jnp.abs(x[5]) < 1.0)


def make(mj_model: mujoco.MjModel | None = None, **overrides: Any) -> Task:
    """The finger-spinner task; keyword overrides replace entries of :func:`default_config`.

    ``mj_model`` replaces the bundled model (e.g. with other solver options); it must
    keep the geom names.
    """
    config = {**default_config(), **overrides}
    mj_model = load_mjcf(XML) if mj_model is None else mj_model
    contact_features = pair_distance_feature(mj_model, FINGER_GEOMS, OBJECT_GEOMS)

    return Task(
        mj_model,
        name="finger_spinner",
        running_cost=running_cost,
        terminal_cost=terminal_cost,
        contact_features=contact_features,
        contact_cost=contact_cost,
        success=success,
        x0=X0,
        goal=GOAL,
        **config,
    )
