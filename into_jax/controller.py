"""The interface every controller shares, and the plan shift of receding horizon.

A controller is a NamedTuple of two pure functions (the optax pattern)::

    state = controller.init()            # or init(U0) with a warm start [T, nu]
    u, state, info = controller.step(state, x, key)

``step`` plans from the measured state ``x: [nx]``, returns the control to apply
``u: [nu]``, the next state (the plan shifted one step) and diagnostics. Both are
jittable; jit them in the driver (:mod:`into_jax.mpc`), not here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from into_jax.rollout import Trajectory
from into_jax.task import Task


class Prediction(NamedTuple):
    """What a controller predicts for the plan it returned (receding-horizon reuse).

    Attributes:
      trajectory: the :class:`~into_jax.rollout.Trajectory` of the returned plan (not
        yet shifted) from the state the step planned from.
      valid: ``trajectory`` really is that plan's rollout (``[]`` bool): the plan was
        one of the rolled-out members, bit for bit.
    """

    trajectory: Trajectory
    valid: jax.Array


class PlanState(NamedTuple):
    """Controller state: the plan ``U: [T, nu]`` that warm-starts the next step.

    ``prediction`` (controllers that run iLQG, unless built with
    ``reuse_nominal=False``): the :class:`Prediction` of the plan's trajectory. Where
    the measured state is the one it predicted, iLQG takes its nominal trajectory from
    it (one physics step instead of a whole rollout). ``None`` (a state built as
    ``PlanState(U)``): no reuse, and the step returns ``None`` there too, so the
    state's structure never changes along a loop.
    """

    U: jax.Array
    prediction: Prediction | None = None


class Controller(NamedTuple):
    """``init(U0=None) -> state`` and ``step(state, x, key) -> (u, state, info)``.

    ``explain(state, x, key)``, where a controller has one (the sampling
    controllers), computes the same step and returns everything on the way
    (:class:`into_jax.sampling.StepSamples`): ``step`` is a view of it.

    ``info`` is the step's diagnostics, a NamedTuple of the controller's module
    (``ILQGInfo``, ``SamplerInfo``, ``PSInfo``, ``CEMInfo``, ``GradShootInfo``).
    Each has a boolean ``guard`` ``[]``: one of the controller's NaN guards fired
    this step (a fallback plan was returned, or a non-finite derivative, cost or
    plan was replaced). :func:`into_jax.mpc.run_episode` counts those steps in
    ``EpisodeResult.guard_steps``; a controller of one's own needs the same field.
    """

    init: Callable[..., Any]
    step: Callable[[Any, jax.Array, jax.Array], tuple[jax.Array, Any, Any]]
    explain: Callable[[Any, jax.Array, jax.Array], Any] | None = None


def shift_plan(U: jax.Array) -> jax.Array:
    """Receding horizon: drop ``U[0]``, move the rest forward, append a zero control.

    Examples:
      >>> import jax.numpy as jnp
      >>> from into_jax import shift_plan
      >>> shift_plan(jnp.array([[1.0], [2.0], [3.0]])).tolist()
      [[2.0], [3.0], [0.0]]
    """
    return jnp.concatenate([U[1:], jnp.zeros_like(U[:1])], axis=0)


def empty_prediction(task: Task, dtype: Any = jnp.float32) -> Prediction:
    """A :class:`Prediction` that holds nothing (``valid = False``): zeros of the shapes."""
    T, nx, nu = task.horizon, task.nx, task.nu
    return Prediction(
        trajectory=Trajectory(
            X=jnp.zeros((T + 1, nx), dtype),
            U=jnp.zeros((T, nu), dtype),
            running_costs=jnp.zeros((T,), dtype),
            terminal_cost=jnp.zeros((), dtype),
            contact_costs=jnp.zeros((T,), dtype),
            features=jnp.zeros((T, *task.feature_shape), task.feature_dtype),
        ),
        valid=jnp.zeros((), bool),
    )


def make_init(task: Task, predict: bool = False) -> Callable[..., PlanState]:
    """``init(U0=None)``: a zero plan, or a checked warm start ``U0: [T, nu]``.

    ``predict``: the state carries an empty :class:`Prediction` (see :class:`PlanState`).
    """

    def init(U0: Any = None) -> PlanState:
        if U0 is None:
            U = jnp.zeros((task.horizon, task.nu), jnp.float32)
        else:
            task.check_plan(U0, "U0")
            U = task.clip_controls(jnp.asarray(U0))
        return PlanState(U=U, prediction=empty_prediction(task, U.dtype) if predict else None)

    return init
