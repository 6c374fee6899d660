"""Pendulum swing-up, after the DeepMind Control Suite's ``pendulum-swingup`` (and
Gymnasium's ``Pendulum``): a torque-limited pendulum swung up from hanging down and
balanced upright. One of the untuned tasks (``tasks.names(group="untuned")``): built
only through :func:`into_jax.make_task`, with no method settings of its own.

Source: dm_control's ``suite/pendulum.xml`` (Tassa et al. 2018, "DeepMind Control
Suite"): pole 0.5 m, bob 1 kg, hinge damping 0.1, motor gear 1, ``ctrl`` in +-1 (a
torque of 1 N m against gravity's 4.9 N m, so a swing is needed), timestep 0.02 s. The
MJCF here is written after it (``pendulum.xml`` says what is left out). The suite starts
from a uniformly random angle; here the pole starts hanging down, ``x0 = (pi, 0)``, with
``N(0, 0.1^2)`` added to the angle and the angular velocity per seed.

State ``x = (theta, omega)``: ``theta = 0`` upright, ``pi`` hanging down. Costs (per
control step, not multiplied by ``dt``), smooth and periodic in ``theta``::

    l(x, u) = w_angle (1 - cos theta) + w_u u^2
    l_T(x)  = w_T (1 - cos theta) + w_T_omega omega^2

with ``w_angle = 50``, ``w_u = 1``, ``w_T = 500``, ``w_T_omega = 10`` (config entries
``angle_weight``, ``control_weight``, ``terminal_weight``, ``terminal_omega_weight``).
The rule behind them, the same on the three untuned tasks (:mod:`into_jax.tasks._costs`,
``UNTUNED_RULE``): the running cost holds the goal's position terms, each weighted so
that an error at the success tolerance costs 1 per step (``50 (1 - cos 0.2) = 0.997``),
and the control, a full control costing 1; the terminal cost holds the position and
velocity terms of the success criterion at ten times that (``10 / OMEGA_TOL^2``).
``2 (1 - cos theta) = (2 sin(theta / 2))^2`` is the squared chord to upright: smooth for
iLQG, and the same whichever way the pole swung. No contacts, so the inference cost is
the smooth cost.

Success: ``|wrap(theta)| < 0.2`` rad and ``|omega| < 1`` rad/s, held for 25 steps
(0.5 s), within the budget of 500 steps (10 s).
"""

from __future__ import annotations

import os
from typing import Any

import jax.numpy as jnp
import mujoco

from into_jax.task import Task, load_mjcf, make_task
from into_jax.tasks import _costs

XML = os.path.join(os.path.dirname(__file__), "pendulum.xml")

ANGLE_TOL = 0.2  # rad
OMEGA_TOL = 1.0  # rad/s
X0 = (jnp.pi, 0.0)
WEIGHTS = ("angle_weight", "control_weight", "terminal_weight", "terminal_omega_weight")


def default_config() -> dict[str, Any]:
    """This task's settings (``tasks.get`` overrides any of them)."""
    return dict(
        horizon=75,  # 1.5 s at dt = 0.02: about one period of the small swing
        episode_steps=500,  # 10 s
        success_hold_steps=25,  # 0.5 s
        init_noise=(0.1, 0.1),
        angle_weight=50.0,
        control_weight=1.0,
        terminal_weight=500.0,
        terminal_omega_weight=10.0,
    )


def make_costs(angle_weight, control_weight, terminal_weight, terminal_omega_weight):
    """``(running_cost, terminal_cost)`` with the weights as jit constants."""

    def running_cost(x, u):
        return angle_weight * (1.0 - jnp.cos(x[0])) + control_weight * jnp.sum(u**2)

    def terminal_cost(x):
        return terminal_weight * (1.0 - jnp.cos(x[0])) + terminal_omega_weight * x[1] ** 2

    return running_cost, terminal_cost


def success(x):
    angle = jnp.arctan2(jnp.sin(x[0]), jnp.cos(x[0]))
    return (jnp.abs(angle) < ANGLE_TOL) & (jnp.abs(x[1]) < OMEGA_TOL)


def make(mj_model: mujoco.MjModel | None = None, **overrides: Any) -> Task:
    """The pendulum swing-up; keyword overrides replace entries of :func:`default_config`.

    ``mj_model`` replaces the bundled model (e.g. with other options).
    """
    config = {**default_config(), **overrides}
    weights = _costs.pop_weights(config, WEIGHTS)
    running, terminal = make_costs(*weights.values())
    return make_task(
        load_mjcf(XML) if mj_model is None else mj_model,
        name="pendulum",
        running_cost=running,
        terminal_cost=terminal,
        success=success,
        x0=jnp.array(X0),
        goal=jnp.zeros(2),
        costs="untuned",
        cost_weights=weights,
        **config,
    )
