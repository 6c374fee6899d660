"""Cartpole swing-up (the paper's Section V-A).

State ``x = (cart x, pole angle, cart velocity, pole angular velocity)``; angle 0 is
upright (the goal), ``pi`` hanging down (the start). Costs (summed per step, not
multiplied by dt, as in both codes)::

    l(x, u) = x' Q x + u' R u
    l_T(x)  = x' Q_T x

Cost sets (config entry ``costs``; explicit ``Q``, ``Q_T``, ``R`` entries win):

* ``"paper"`` (default): the printed ``Q = diag(1e3, 5e2, 0, 0)``,
  ``Q_T = diag(1e5, 5e4, 5e2, 5e2)``; ``R = 0.1 I`` is ours (the paper gives none;
  it keeps ``Quu`` positive definite where the actuator saturates).
* ``"authors"``: the authors' code (OptimisationBasedControl,
  ``app/tasks/par_mppi_ilqr_cartpole.cpp`` at commit 2427e82, and DESIGN.md's
  final-results commit): ``Q = diag(2, 2, 0, 0)``, ``R = 0.01`` (their iLQG cost;
  the sampler there charges no control cost), terminal ``Q_T = diag(1e5, 5e4, 5e2,
  5e2)``, the printed one, which that file uses.

No contacts, so the inference cost equals the smooth cost.

Success: ``|wrap(angle)| < 0.2`` rad, ``|angular velocity| < 1.5`` rad/s and
``|cart x| < 0.5`` m, held for 0.5 s (50 steps), within 1500 steps (15 s).
"""

from __future__ import annotations

import os
from typing import Any

import jax.numpy as jnp
import mujoco

from into_jax.task import Task, load_mjcf
from into_jax.tasks import _costs, settings

XML = os.path.join(os.path.dirname(__file__), "cartpole.xml")

COSTS = {
    "paper": dict(Q=[1e3, 5e2, 0.0, 0.0], Q_T=[1e5, 5e4, 5e2, 5e2], R=[0.1]),
    "authors": dict(Q=[2.0, 2.0, 0.0, 0.0], Q_T=[1e5, 5e4, 5e2, 5e2], R=[0.01]),
}
# The paper's weights (module constants kept for callers that read them).
Q = jnp.diag(jnp.array(COSTS["paper"]["Q"]))
Q_T = jnp.diag(jnp.array(COSTS["paper"]["Q_T"]))
R = jnp.diag(jnp.array(COSTS["paper"]["R"]))


def default_config() -> dict[str, Any]:
    """The paper's settings for this task (``tasks.get`` overrides any of them)."""
    return dict(
        horizon=75,  # 0.75 s at dt = 0.01
        episode_steps=1500,
        success_hold_steps=50,
        init_noise=(0.02, 0.05, 0.02, 0.05),
        costs="paper",  # or "authors"; see the module docstring
        Q=None,  # None: from the cost set; else a diagonal [4] or a 4x4 matrix
        Q_T=None,
        R=None,  # None, a scalar, [1] or 1x1
    )


def make_costs(Q, Q_T, R):
    """``(running_cost, terminal_cost)`` with the weights as jit constants."""

    def running_cost(x, u):
        return x @ Q.astype(x.dtype) @ x + u @ R.astype(u.dtype) @ u

    def terminal_cost(x):
        return x @ Q_T.astype(x.dtype) @ x

    return running_cost, terminal_cost


running_cost, terminal_cost = make_costs(Q, Q_T, R)


def success(x):
    angle = jnp.arctan2(jnp.sin(x[1]), jnp.cos(x[1]))
    return (jnp.abs(angle) < 0.2) & (jnp.abs(x[3]) < 1.5) & (jnp.abs(x[0]) < 0.5)


def make(mj_model: mujoco.MjModel | None = None, **overrides: Any) -> Task:
    """The cartpole task; keyword overrides replace entries of :func:`default_config`.

    ``mj_model`` replaces the bundled model (e.g. with other solver options).
    It registers this task's rows of :mod:`into_jax.tasks.settings` first.
    """
    settings.register("cartpole")
    cost_config, config = _costs.split_config({**default_config(), **overrides})
    label, w = _costs.resolve(COSTS, 4, 1, **cost_config)
    running, terminal = make_costs(w["Q"], w["Q_T"], w["R"])
    return Task(
        load_mjcf(XML) if mj_model is None else mj_model,
        name="cartpole",
        running_cost=running,
        terminal_cost=terminal,
        costs=label,
        cost_weights=w,
        success=success,
        x0=jnp.array([0.0, jnp.pi, 0.0, 0.0]),
        goal=jnp.zeros(4),
        **config,
    )
