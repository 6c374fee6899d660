"""Rollouts: a ``lax.scan`` of the control step, ``vmap``ped over samples.

Every function takes a :class:`~into_jax.task.Task` or a plain
:class:`~into_jax.problem.Problem` (a task runs as ``task.problem()``).

Shapes: ``T`` horizon, ``nx`` state, ``nu`` control, ``nf`` contact features,
``K`` samples.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from into_jax.precision import precise
from into_jax.problem import Problem, as_problem
from into_jax.task import Task


class Trajectory(NamedTuple):
    """One rollout.

    Attributes:
      X: states ``[T+1, nx]`` (``X[0] = x0``).
      U: the controls applied ``[T, nu]``.
      running_costs: smooth running cost ``l(x_t, u_t)``: ``[T]``.
      terminal_cost: smooth terminal cost ``l_T(x_T)``: ``[]``.
      contact_costs: ``contact_cost(x_{t+1}, features_{t+1})``: ``[T]``.
      features: contact features of ``x_1..x_T``: ``[T, nf]``.
    """

    X: jax.Array
    U: jax.Array
    running_costs: jax.Array
    terminal_cost: jax.Array
    contact_costs: jax.Array
    features: jax.Array

    @property
    def smooth_cost(self) -> jax.Array:
        """``J = sum_t l(x_t, u_t) + l_T(x_T)``, the cost iLQG minimises."""
        return jnp.sum(self.running_costs, axis=-1) + self.terminal_cost

    @property
    def inference_cost(self) -> jax.Array:
        """``S = J + sum_t contact_cost``, the cost the samplers weight by."""
        return self.smooth_cost + jnp.sum(self.contact_costs, axis=-1)


@precise
def simulate(
    task: Task | Problem,
    x0: jax.Array,
    policy: Callable[[jax.Array, jax.Array], jax.Array],
    horizon: int,
) -> Trajectory:
    """Closed-loop rollout ``u_t = policy(t, x_t)`` for ``horizon`` steps."""
    problem = as_problem(task)

    def body(x, t):
        u = policy(t, x)
        x_next, feats = problem.step_with_data(x, u)
        step_costs = (problem.running_cost(x, u), problem.contact_cost(x_next, feats))
        return x_next, (x_next, u, step_costs, feats)

    x_T, (Xs, U, (running, contact), feats) = jax.lax.scan(body, x0, jnp.arange(horizon))
    X = jnp.concatenate([x0[None], Xs], axis=0)
    return Trajectory(
        X=X,
        U=U,
        running_costs=running,
        terminal_cost=problem.terminal_cost(x_T),
        contact_costs=contact,
        features=feats,
    )


def rollout(task: Task | Problem, x0: jax.Array, U: jax.Array) -> Trajectory:
    """Open-loop rollout of the plan ``U: [T, nu]`` from ``x0: [nx]``."""
    return simulate(task, x0, lambda t, x: U[t], U.shape[0])


def batched_start(x0: jax.Array, K: int) -> jax.Array:
    """``x0 [nx]`` broadcast to ``[K, nx]``, for a ``vmap`` with ``in_axes=0``.

    Why: ``vmap`` of a ``lax.scan`` whose carry starts unbatched (one shared ``x0``)
    but comes out batched makes JAX batch the whole loop body twice (its batching rule
    iterates to a fixed point of which carries are batched). With the start batched,
    once is enough: the traced program is the same, its tracing about half as long.
    """
    return jnp.broadcast_to(x0, (K, *x0.shape))


def rollout_batch(task: Task | Problem, x0: jax.Array, U: jax.Array) -> Trajectory:
    """``vmap`` of :func:`rollout` over plans ``U: [K, T, nu]``; fields gain a leading ``K``."""
    return jax.vmap(rollout, in_axes=(None, 0, 0))(task, batched_start(x0, U.shape[0]), U)


@precise
def shift_rollout(
    task: Task | Problem, x0: jax.Array, U: jax.Array, previous: Trajectory, reuse
) -> Trajectory:
    """The rollout of ``U: [T, nu]`` from ``x0``, reusing ``previous`` where ``reuse`` holds.

    Receding horizon: ``previous`` is the trajectory of the last step's plan from the
    last state; ``U`` is that plan shifted (``U[:-1] == previous.U[1:]``) and ``x0``
    the state it reached (``x0 == previous.X[1]``). Then states ``2..T`` of ``previous``
    are this rollout's ``1..T-1``, and only the appended last control needs simulating:
    one step instead of ``T``. ``reuse`` (a bool ``[]``, possibly traced) says whether
    that holds; where it does not, all ``T`` steps are simulated. One loop serves both
    (a ``while_loop`` from step ``T - 1`` or ``0``), so the program holds one copy of the
    physics step, and under ``vmap`` the loop runs the longest member's trips.

    The caller checks the conditions (:func:`into_jax.ilqg.nominal_trajectory`); the
    running costs are recomputed from the states (``x0`` itself, not ``previous.X[1]``).
    """
    problem = as_problem(task)
    T = U.shape[0]
    reuse = jnp.asarray(reuse, bool)
    X = jnp.concatenate([x0[None], previous.X[2:], previous.X[-1:]], axis=0).astype(x0.dtype)
    X = jnp.where(reuse, X, jnp.zeros_like(X).at[0].set(x0))
    contact = jnp.concatenate([previous.contact_costs[1:], previous.contact_costs[-1:]])
    features = jnp.concatenate([previous.features[1:], previous.features[-1:]], axis=0)

    def body(t, c):
        X, contact, features = c
        x_next, feats = problem.step_with_data(X[t], U[t])
        return (
            X.at[t + 1].set(x_next),
            contact.at[t].set(problem.contact_cost(x_next, feats).astype(contact.dtype)),
            features.at[t].set(feats.astype(features.dtype)),
        )

    start = jnp.where(reuse, T - 1, 0)
    X, contact, features = jax.lax.fori_loop(start, T, body, (X, contact, features))
    return Trajectory(
        X=X,
        U=U,
        running_costs=jax.vmap(problem.running_cost)(X[:-1], U),
        terminal_cost=problem.terminal_cost(X[-1]),
        contact_costs=contact,
        features=features,
    )


def rollout_feedback(
    task: Task | Problem,
    x0: jax.Array,
    U: jax.Array,
    X_ref: jax.Array,
    K: jax.Array,
    k: jax.Array,
    alpha: jax.Array,
) -> Trajectory:
    """iLQG's forward pass: ``u_t = clip(U_t + alpha k_t + K_t (x_t - X_ref_t))``.

    Args:
      U: nominal controls ``[T, nu]``. X_ref: nominal states ``[T+1, nx]``.
      K: feedback gains ``[T, nu, nx]``. k: feedforward ``[T, nu]``. alpha: step size.
    """

    problem = as_problem(task)

    def policy(t, x):
        return problem.clip_controls(U[t] + alpha * k[t] + K[t] @ (x - X_ref[t]))

    return simulate(problem, x0, policy, U.shape[0])
