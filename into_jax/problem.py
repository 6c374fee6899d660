"""A control problem of plain functions: what iLQG (:func:`into_jax.ilqg.solve`) and
the rollouts (:mod:`into_jax.rollout`) need of a task.

The finite-horizon problem, for a plan ``U = (u_0..u_{T-1})`` from ``x_0``::

    minimise_U  J(X, U) = sum_{t<T} running_cost(x_t, u_t) + terminal_cost(x_T)
    subject to  x_{t+1} = dynamics(x_t, u_t),   u_lower <= u_t <= u_upper

The samplers also weight by contact terms read from the simulator's data,
``contact_cost(x_{t+1}, features_{t+1})`` with ``(x_{t+1}, features_{t+1}) =
step_with_data(x_t, u_t)``; a plain problem has none (no features, zero cost).

A :class:`~into_jax.task.Task` adapts to a :class:`Problem` with ``task.problem()``
(built once per task). Any function of ``x [nx]`` and ``u [nu]`` written with
``jnp`` operations will do, e.g. a linear system::

    problem = Problem(
        dynamics=lambda x, u: A @ x + B @ u,
        running_cost=lambda x, u: x @ Q @ x + u @ R @ u,
        terminal_cost=lambda x: x @ Q_T @ x,
        u_lower=-jnp.ones(nu),
        u_upper=jnp.ones(nu),
    )
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

Dynamics = Callable[[jax.Array, jax.Array], jax.Array]
StepWithData = Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array]]


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """A finite-horizon control problem of plain functions (module docstring).

    Attributes:
      dynamics: ``f(x [nx], u [nu]) -> x_next [nx]``.
      running_cost: ``l(x [nx], u [nu]) -> []``.
      terminal_cost: ``l_T(x [nx]) -> []``.
      u_lower, u_upper: control bounds ``[nu]``, concrete (not traced) arrays
        (``-inf``/``+inf`` where unlimited; ``u_lower <= u_upper``). A float JAX array
        is kept; anything else is stored as a float64 NumPy array. They are cast to
        the state's dtype where used.
      step_with_data: ``(x, u) -> (x_next [nx], features [nf])``, the step with the
        contact features the samplers' ``contact_cost`` reads. ``None``:
        ``(dynamics(x, u), [])`` (``nf = 0``).
      contact_cost: ``(x_next [nx], features [nf]) -> []``. ``None``: zero.
      task: the :class:`~into_jax.task.Task` this problem adapts (``task.problem()``),
        ``None`` for a plain problem. Only the ``"implicit"`` linearisation
        (:func:`into_jax.derivatives.linearize`) uses it: it differentiates MJX's
        constraint solve, which a plain ``dynamics`` does not expose.

    Raises:
      TypeError: a function is not callable.
      ValueError: the bounds are not ``[nu]`` (``nu >= 1``), hold NaN, or
        ``u_lower > u_upper`` somewhere.
    """

    dynamics: Dynamics
    running_cost: Callable[[jax.Array, jax.Array], jax.Array]
    terminal_cost: Callable[[jax.Array], jax.Array]
    u_lower: Any
    u_upper: Any
    step_with_data: StepWithData | None = None
    contact_cost: Callable[[jax.Array, jax.Array], jax.Array] | None = None
    task: Any = None

    def __post_init__(self):
        for name in ("dynamics", "running_cost", "terminal_cost"):
            if not callable(getattr(self, name)):
                raise TypeError(
                    f"{name}: expected a callable, got {type(getattr(self, name)).__name__}"
                )
        for name in ("step_with_data", "contact_cost"):
            value = getattr(self, name)
            if value is not None and not callable(value):
                raise TypeError(f"{name}: expected a callable or None, got {type(value).__name__}")
        bounds = []
        for name in ("u_lower", "u_upper"):
            value = getattr(self, name)
            try:
                arr = np.array(value, dtype=np.float64)  # a copy: frozen below
            except (TypeError, ValueError) as err:
                raise ValueError(f"{name}: expected [nu] numbers, got {value!r:.80}") from err
            if arr.ndim != 1 or arr.size < 1:
                raise ValueError(f"{name}: expected shape (nu,) with nu >= 1, got {arr.shape}")
            if np.any(np.isnan(arr)):
                raise ValueError(f"{name}: must not hold NaN (use +-inf where unlimited)")
            bounds.append(arr)
        if bounds[0].shape != bounds[1].shape:
            raise ValueError(
                f"u_lower, u_upper: expected the same shape (nu,), got {bounds[0].shape} "
                f"and {bounds[1].shape}"
            )
        if np.any(bounds[0] > bounds[1]):
            raise ValueError("u_lower, u_upper: must satisfy u_lower <= u_upper")
        for name, arr in zip(("u_lower", "u_upper"), bounds, strict=True):
            value = getattr(self, name)
            if not (isinstance(value, jax.Array) and jnp.issubdtype(value.dtype, jnp.floating)):
                # float64 on the host, so that an x64 solve sees the bounds as given.
                arr.flags.writeable = False
                object.__setattr__(self, name, arr)
        if self.step_with_data is None:
            object.__setattr__(self, "step_with_data", _no_data(self.dynamics))
        if self.contact_cost is None:
            object.__setattr__(self, "contact_cost", _no_contact_cost)

    @property
    def nu(self) -> int:
        """The control dimension (of the bounds)."""
        return int(self.u_lower.shape[0])

    def clip_controls(self, u: jax.Array) -> jax.Array:
        """``u`` clipped into ``[u_lower, u_upper]``, in the dtype of ``u``."""
        return jnp.clip(u, self.u_lower.astype(u.dtype), self.u_upper.astype(u.dtype))


def _no_data(dynamics: Dynamics) -> StepWithData:
    def step_with_data(x: jax.Array, u: jax.Array) -> tuple[jax.Array, jax.Array]:
        return dynamics(x, u), jnp.zeros((0,), x.dtype)

    return step_with_data


def _no_contact_cost(x: jax.Array, features: jax.Array) -> jax.Array:
    del features
    return jnp.zeros((), x.dtype)


def as_problem(task_or_problem: Any) -> Problem:
    """``task_or_problem`` as a :class:`Problem`: itself, or a task's ``problem()``.

    Raises:
      TypeError: it is neither (names the argument ``task``).
    """
    if isinstance(task_or_problem, Problem):
        return task_or_problem
    adapter = getattr(type(task_or_problem), "problem", None)
    if not callable(adapter):
        raise TypeError(
            "task: expected an into_jax.Task or an into_jax.problem.Problem, got "
            f"{type(task_or_problem).__name__}"
        )
    return task_or_problem.problem()
