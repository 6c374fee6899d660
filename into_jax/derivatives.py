"""Derivatives along a trajectory, ``vmap``ped over time.

* dynamics: ``A_t = df/dx``, ``B_t = df/du`` by ``jax.jacfwd`` through the MJX step
  (forward mode: reverse mode fails on MJX's solver ``while_loop``), or, as a
  diagnostic beyond the paper, by central differences of the same MJX step
  (``method="central"``: where ``jacfwd`` through MJX 3.17's solver is wrong, at a
  sticking frictionloss, ``docs/DESIGN.md``);
* costs: gradients and Hessians of the smooth running and terminal costs.

Non-finite entries (MJX can produce them where contacts make or break) are
replaced by zeros and reported, so that nothing NaN reaches the backward pass.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from into_jax.task import Task


class Linearization(NamedTuple):
    """``A: [T, nx, nx]``, ``B: [T, nx, nu]``; ``nonfinite``: any entry was NaN/Inf."""

    A: jax.Array
    B: jax.Array
    nonfinite: jax.Array


class CostDerivatives(NamedTuple):
    """Second-order expansion of the smooth cost.

    Attributes:
      lx: ``[T+1, nx]`` (the last row is the terminal cost's gradient).
      lu: ``[T, nu]``.
      lxx: ``[T+1, nx, nx]`` (the last is the terminal Hessian).
      luu: ``[T, nu, nu]``.
      lux: ``[T, nu, nx]``.
      nonfinite: any entry was NaN/Inf (replaced by zero).
    """

    lx: jax.Array
    lu: jax.Array
    lxx: jax.Array
    luu: jax.Array
    lux: jax.Array
    nonfinite: jax.Array


def _finite(*arrays: jax.Array) -> tuple[list[jax.Array], jax.Array]:
    bad = jnp.zeros((), bool)
    out = []
    for a in arrays:
        ok = jnp.isfinite(a)
        bad = bad | ~jnp.all(ok)
        out.append(jnp.where(ok, a, 0.0))
    return out, bad


def step_jacobians(task: Task, x: jax.Array, u: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(df/dx [nx, nx], df/du [nx, nu])`` at one ``(x, u)`` by ``jax.jacfwd``."""
    return jax.jacfwd(task.step, argnums=(0, 1))(x, u)


def trajectory_jacobians(task: Task, X: jax.Array, U: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(A [T, nx, nx], B [T, nx, nu])`` at every ``(X[t], U[t])`` by ``jax.jacfwd``.

    ``X: [T, nx]``, ``U: [T, nu]``. The same derivatives, by the same arithmetic, as
    ``vmap`` over ``T`` of :func:`step_jacobians`, in the other order: ``jacfwd``
    through the time-batched step ``F = vmap(f)`` of one offset ``dz = (dx, du)``
    added at every ``t``. The steps are independent, so ``dF_t/dz`` is
    ``[A_t B_t]``: the ``nx + nu`` tangent directions of ``jacfwd``, each given at
    every ``t`` at once. Why this order: JAX batches the step's jaxpr over ``T``
    before differentiating it, so the large ``jvp`` jaxpr is batched once (over the
    directions) instead of twice. The InTO MPC step's tracing fell to 0.58x on the CPU
    and 0.74x on one H200 (PERF.md section 18).
    """
    nx = X.shape[-1]
    F = jax.vmap(task.step)

    def offset(dz: jax.Array) -> jax.Array:  # [nx + nu] -> [T, nx]
        return F(X + dz[:nx], U + dz[nx:].astype(U.dtype))

    J = jax.jacfwd(offset)(jnp.zeros(nx + U.shape[-1], X.dtype))  # [T, nx, nx + nu]
    return J[..., :nx], J[..., nx:]


def step_jacobians_central(
    task: Task, x: jax.Array, u: jax.Array, eps: float
) -> tuple[jax.Array, jax.Array]:
    """``(df/dx [nx, nx], df/du [nx, nu])`` by central differences of the MJX step.

    ``z = (x, u)``; column ``i`` is ``(f(z + h_i e_i) - f(z - h_i e_i)) / (2 h_i)`` with
    ``h_i = eps (1 + |z_i|)``; the ``2 (nx + nu)`` steps run in one ``vmap``.
    """
    nx = x.shape[0]
    z = jnp.concatenate([x, u])
    h = eps * (1.0 + jnp.abs(z))
    E = jnp.diag(h)

    def f(dz):
        return task.step(x + dz[:nx], u + dz[nx:])

    plus, minus = jnp.split(jax.vmap(f)(jnp.concatenate([E, -E])), 2)
    J = ((plus - minus) / (2.0 * h)[:, None]).T  # [nx, nx + nu]
    return J[:, :nx], J[:, nx:]


METHODS = ("jacfwd", "central")


def linearize(
    task: Task, X: jax.Array, U: jax.Array, method: str = "jacfwd", eps: float = 1e-3
) -> Linearization:
    """Jacobians of the control step at ``(X[t], U[t])``, ``t < T``.

    Args:
      X: states ``[T+1, nx]`` (the last is unused). U: controls ``[T, nu]``.
      method: ``"jacfwd"`` (forward mode through MJX, :func:`trajectory_jacobians`)
        or ``"central"`` (:func:`step_jacobians_central`, relative step ``eps``).
    """
    if method == "jacfwd":
        A, B = trajectory_jacobians(task, X[:-1], U)
    elif method == "central":
        A, B = jax.vmap(step_jacobians_central, in_axes=(None, 0, 0, None))(task, X[:-1], U, eps)
    else:
        raise ValueError(f"method: must be one of {METHODS}, got {method!r}")
    (A, B), bad = _finite(A, B)
    return Linearization(A, B, bad)


def quadratize(task: Task, X: jax.Array, U: jax.Array) -> CostDerivatives:
    """Gradients and Hessians of the smooth cost along ``(X [T+1, nx], U [T, nu])``."""
    l = task.running_cost
    lx, lu = jax.vmap(jax.grad(l, argnums=(0, 1)))(X[:-1], U)
    (lxx, lxu), (_, luu) = jax.vmap(jax.hessian(l, argnums=(0, 1)))(X[:-1], U)
    lx_T = jax.grad(task.terminal_cost)(X[-1])
    lxx_T = jax.hessian(task.terminal_cost)(X[-1])
    lx = jnp.concatenate([lx, lx_T[None]], axis=0)
    lxx = jnp.concatenate([lxx, lxx_T[None]], axis=0)
    lux = jnp.swapaxes(lxu, -1, -2)
    (lx, lu, lxx, luu, lux), bad = _finite(lx, lu, lxx, luu, lux)
    return CostDerivatives(lx, lu, lxx, luu, lux, bad)
