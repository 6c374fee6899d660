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

from into_jax.task import Task


class PlanState(NamedTuple):
    """Controller state: the plan ``U: [T, nu]`` that warm-starts the next step."""

    U: jax.Array


class Controller(NamedTuple):
    """``init(U0=None) -> state`` and ``step(state, x, key) -> (u, state, info)``.

    ``explain(state, x, key)``, where a controller has one (the sampling
    controllers), computes the same step and returns everything on the way
    (:class:`into_jax.into.StepSamples`): ``step`` is a view of it.
    """

    init: Callable[..., Any]
    step: Callable[[Any, jax.Array, jax.Array], tuple[jax.Array, Any, Any]]
    explain: Callable[[Any, jax.Array, jax.Array], Any] | None = None


def shift_plan(U: jax.Array) -> jax.Array:
    """Receding horizon: drop ``U[0]``, move the rest forward, append a zero control."""
    return jnp.concatenate([U[1:], jnp.zeros_like(U[:1])], axis=0)


def make_init(task: Task) -> Callable[..., PlanState]:
    """``init(U0=None)``: a zero plan, or a checked warm start ``U0: [T, nu]``."""

    def init(U0: Any = None) -> PlanState:
        if U0 is None:
            return PlanState(jnp.zeros((task.horizon, task.nu), jnp.float32))
        task.check_plan(U0, "U0")
        return PlanState(task.clip_controls(jnp.asarray(U0)))

    return init


def _traced(value: Any) -> bool:
    return isinstance(value, jax.core.Tracer)


def check_positive(name: str, value: Any) -> float:
    """A finite number > 0, as a float; a traced value (inside ``jit``) passes as is."""
    if _traced(value):
        return value
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name}: expected a positive number, got {value!r}") from err
    if not v > 0 or v != v or v == float("inf"):
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
    return v


def check_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        try:
            import numpy as np

            if isinstance(value, np.integer):
                value = int(value)
            else:
                raise TypeError
        except TypeError:
            raise TypeError(f"{name}: expected an integer >= {minimum}, got {value!r}") from None
    if value < minimum:
        raise ValueError(f"{name}: must be an integer >= {minimum}, got {value}")
    return value


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name}: must be one of {choices}, got {value!r}")
    return value
