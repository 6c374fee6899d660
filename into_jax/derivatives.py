"""Derivatives along a trajectory, ``vmap``ped over time.

* dynamics: ``A_t = df/dx``, ``B_t = df/du`` by ``jax.jacfwd`` (forward mode: reverse
  mode fails on MJX's solver ``while_loop``) of the control step, with one of three
  linearisations (:func:`linearize`'s ``method``):

  - ``"implicit"`` (the default): ``jacfwd`` of :func:`implicit_step`, the MJX step
    (the same next state) whose constraint solve is differentiated
    implicitly (:func:`implicit_forward`) instead of through its iterations;
  - ``"jacfwd"``: ``jacfwd`` through MJX's own step, iterations and all. Wrong where
    MJX's solver starts at its solution, e.g. at a sticking frictionloss
    (``docs/DESIGN.md``);
  - ``"central"``: central differences of the MJX step (a check on the other two).
* costs: gradients and Hessians of the smooth running and terminal costs.

:func:`linearize` and :func:`quadratize` take a :class:`~into_jax.task.Task` or a
plain :class:`~into_jax.problem.Problem` (its ``dynamics`` in place of the MJX step);
``"implicit"`` needs a task's MJX model (a plain problem: ``"jacfwd"`` or
``"central"``).

Non-finite entries (MJX can produce them where contacts make or break) are
replaced by zeros and reported, so that nothing NaN reaches the backward pass.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from into_jax import dynamics, small_linalg
from into_jax.precision import precise
from into_jax.problem import Problem, as_problem
from into_jax.task import Task

try:  # The solver's own objective (private in mujoco-mjx 3.17).
    from mujoco.mjx._src.solver import Context as _SolverContext
except ImportError:  # pragma: no cover - the private module moved
    _SolverContext = None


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


def solver_gradient(model: mjx.Model, data: mjx.Data, qacc: jax.Array) -> tuple[jax.Array, Any]:
    """Gradient ``[nv]`` of MJX's constraint-solver objective at ``qacc``, and its context.

    MJX's solver (MuJoCo's primal formulation) minimises over accelerations ``a``::

        c(a) = 1/2 (a - a_0)' M (a - a_0) + s(J a - a_ref)

    with ``a_0 = qacc_smooth`` and ``s`` the constraint cost (``1/2 D r^2`` on the
    active rows, linear beyond a frictionloss row's threshold). Its gradient is

        g(a) = M a - qfrc_smooth - J' f(a)

    where ``f(a)`` is the constraint force (``efc_force``). ``g`` is piecewise linear
    in ``a`` and depends on ``data``'s ``M``, ``qfrc_smooth``, ``efc_J``, ``efc_aref``,
    ``efc_D``, ...; both are MJX's own arithmetic (its solver context, built as the
    solver builds it), so ``g(a) = 0`` exactly where the solver has converged.

    Returns:
      ``(g [nv], context)``; the context holds ``qfrc_constraint`` and ``efc_force``
      at ``qacc``.
    """
    if _SolverContext is None:  # pragma: no cover - the private module moved
        raise ImportError("mujoco.mjx._src.solver.Context is not available in this MJX")
    ctx = _SolverContext.create(model, data.replace(qacc=qacc), grad=False)
    return ctx.Ma - data.qfrc_smooth - ctx.qfrc_constraint, ctx


def _with_tangent(value: jax.Array, tangent_carrier: jax.Array) -> jax.Array:
    """``value`` with the tangent of ``tangent_carrier`` (finite: ``c - c`` is 0)."""
    return value + (tangent_carrier - jax.lax.stop_gradient(tangent_carrier))


def implicit_forward(model: mjx.Model, data: mjx.Data) -> mjx.Data:
    """``mjx.forward`` whose constraint solve is differentiated implicitly.

    The stages are ``mjx.forward``'s (position, velocity, actuation, acceleration,
    the constraint solve ``mjx.solve``, acceleration sensors), so every value is
    MJX's (tests: the next state equals ``mjx.step``'s); only the tangents of
    ``qacc``, ``qfrc_constraint`` and ``efc_force`` differ.

    Why: forward mode through ``mjx.solve`` differentiates its iterates, not its
    solution. Where the warm start already solves the problem the loop exits before
    its first iteration (the spinner at rest, sticking in its hinge's frictionloss:
    ``qacc_smooth = 0`` with zero gradient), so the tangent of ``qacc`` is that of the
    unconstrained ``qacc_smooth`` while ``qfrc_constraint``'s is the force's at that
    unconstrained acceleration.

    How: the solver runs on ``stop_gradient(data)`` (its values only). At its
    solution ``a*`` the gradient :func:`solver_gradient` is ``g(a*, theta) = 0``;
    holding the active set (as forward mode does), the implicit function theorem
    gives::

        da* = -H^-1 (dg/dtheta) dtheta,   H = dg/da (a*)

    (``H = M + J' diag(D * active) J`` for pyramidal cones: the Hessian of MJX's
    Newton solver, ``>= M``, positive definite). Written as ``a* + s -
    stop_gradient(s)`` with ``s = -H^-1 g(a*, theta)``: value ``a*``, tangent ``da*``.
    ``H`` is ``jacfwd`` of ``g`` (``nv`` directions). A non-finite ``s`` (a singular
    ``H``, not met) is zeroed so that the value stays ``a*``. The forces' tangents are
    those of ``f(a*(theta), theta)``.

    Args:
      model: the MJX model.
      data: the ``mjx.Data`` to run forward dynamics on.

    Returns:
      The ``mjx.Data`` after forward dynamics, as ``mjx.forward`` returns it.
    """
    d = mjx.fwd_position(model, data)
    d = mjx.sensor_pos(model, d)
    d = mjx.fwd_velocity(model, d)
    d = mjx.sensor_vel(model, d)
    d = mjx.fwd_actuation(model, d)
    d = mjx.fwd_acceleration(model, d)
    if d._impl.efc_J.size == 0:  # no constraint rows: no solve (as mjx.forward)
        return d.replace(qacc=d.qacc_smooth)
    fixed = jax.lax.stop_gradient(d)
    solved = mjx.solve(model, fixed)
    a_star = solved.qacc

    def g(a: jax.Array, data: mjx.Data) -> jax.Array:
        return solver_gradient(model, data, a)[0]

    H = jax.jacfwd(g)(a_star, fixed)  # [nv, nv]
    s = -small_linalg.cho_solve(small_linalg.cholesky(H), g(a_star, d))
    s = jnp.where(jnp.isfinite(s), s, 0.0)
    qacc = _with_tangent(a_star, s)
    _, ctx = solver_gradient(model, d, qacc)
    d = d.tree_replace(
        {
            "qacc": qacc,
            "qfrc_constraint": _with_tangent(solved.qfrc_constraint, ctx.qfrc_constraint),
            "_impl.efc_force": _with_tangent(solved._impl.efc_force, ctx.efc_force),
        }
    )
    return mjx.sensor_acc(model, d)


def _implicit_physics(task: Task) -> Callable[[mjx.Model, mjx.Data], mjx.Data] | None:
    """The physics step with :func:`implicit_forward`, ``None`` where the task's own
    step has no constraint solve (nothing to change)."""
    if task.template._impl.efc_J.size == 0:
        return None
    integrator = task.mj_model.opt.integrator
    if integrator == mujoco.mjtIntegrator.mjINT_EULER:
        integrate = mjx.euler
    elif integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST:
        integrate = mjx.implicit
    else:
        raise ValueError(
            f"method: 'implicit' needs the Euler or implicitfast integrator where the "
            f"model has constraints; {task.name} uses "
            f"{mujoco.mjtIntegrator(int(integrator)).name} with "
            f"{task.template._impl.efc_J.shape[0]} constraint rows. Use 'jacfwd' or 'central'."
        )

    def physics(model: mjx.Model, data: mjx.Data) -> mjx.Data:
        return integrate(model, implicit_forward(model, data))

    return physics


def _jitted_control_step(model, template, layout, n_substeps, physics):
    # Closes over the task's parts, not the task, so that the cache below keeps no
    # task alive.
    @precise
    def control_step(x: jax.Array, u: jax.Array) -> jax.Array:
        x_next, _ = dynamics.control_step(model, template, layout, n_substeps, x, u, physics)
        return x_next.astype(x.dtype)

    return jax.jit(control_step)


_IMPLICIT_STEPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def implicit_step(task: Task) -> Callable[[jax.Array, jax.Array], jax.Array]:
    """``f(x [nx], u [nu]) -> x_next [nx]``: ``task.step``'s values, with the constraint
    solve differentiated implicitly (:func:`implicit_forward`).

    ``task.step`` itself where the model has no constraint rows. One ``jax.jit`` per
    task (cached while the task lives), so that every ``linearize`` of a program
    reuses its trace.

    Raises:
      ValueError: the model has constraint rows and an integrator other than Euler
        or implicitfast (RK4 repeats ``mjx.forward`` inside MJX's integrator).
    """
    physics = _implicit_physics(task)
    if physics is None:
        return task.step
    step = _IMPLICIT_STEPS.get(task)
    if step is None:
        step = _jitted_control_step(
            task.model, task.template, task.layout, task.n_substeps, physics
        )
        _IMPLICIT_STEPS[task] = step
    return step


METHODS = ("implicit", "jacfwd", "central")
FORWARD_MODE = ("implicit", "jacfwd")  # the methods by jax.jacfwd


def _differentiated_step(
    task: Task | Problem, method: str
) -> Callable[[jax.Array, jax.Array], jax.Array]:
    problem = as_problem(task)
    if method == "implicit":
        if problem.task is None:
            raise ValueError(
                "method: 'implicit' differentiates MJX's constraint solve and needs a Task; "
                "a Problem of plain functions takes 'jacfwd' or 'central'"
            )
        return implicit_step(problem.task)
    if method == "jacfwd":
        return problem.dynamics
    raise ValueError(f"method: must be one of {FORWARD_MODE}, got {method!r}")


def step_jacobians(
    task: Task | Problem, x: jax.Array, u: jax.Array, method: str = "implicit"
) -> tuple[jax.Array, jax.Array]:
    """``(df/dx [nx, nx], df/du [nx, nu])`` at one ``(x, u)`` by ``jax.jacfwd``.

    ``method``: ``"implicit"`` (of :func:`implicit_step`) or ``"jacfwd"`` (through
    MJX's own step, solver iterations and all).
    """
    return jax.jacfwd(_differentiated_step(task, method), argnums=(0, 1))(x, u)


def trajectory_jacobians(
    task: Task | Problem, X: jax.Array, U: jax.Array, method: str = "implicit"
) -> tuple[jax.Array, jax.Array]:
    """``(A [T, nx, nx], B [T, nx, nu])`` at every ``(X[t], U[t])`` by ``jax.jacfwd``.

    ``X: [T, nx]``, ``U: [T, nu]``; ``method`` as in :func:`step_jacobians`. The same
    derivatives, by the same arithmetic, as ``vmap`` over ``T`` of
    :func:`step_jacobians`, in the other order: ``jacfwd`` through the time-batched
    step ``F = vmap(f)`` of one offset ``dz = (dx, du)`` added at every ``t``. The
    steps are independent, so ``dF_t/dz`` is ``[A_t B_t]``: the ``nx + nu`` tangent
    directions of ``jacfwd``, each given at every ``t`` at once. Why this order: JAX
    batches the step's jaxpr over ``T`` before differentiating it, so the large
    ``jvp`` jaxpr is batched once (over the directions) instead of twice, which
    traces faster (docs/PERF.md, "What changed and why").
    """
    nx = X.shape[-1]
    F = jax.vmap(_differentiated_step(task, method))

    def offset(dz: jax.Array) -> jax.Array:  # [nx + nu] -> [T, nx]
        return F(X + dz[:nx], U + dz[nx:].astype(U.dtype))

    J = jax.jacfwd(offset)(jnp.zeros(nx + U.shape[-1], X.dtype))  # [T, nx, nx + nu]
    return J[..., :nx], J[..., nx:]


def step_jacobians_central(
    task: Task | Problem, x: jax.Array, u: jax.Array, eps: float
) -> tuple[jax.Array, jax.Array]:
    """``(df/dx [nx, nx], df/du [nx, nu])`` by central differences of the MJX step.

    ``z = (x, u)``; column ``i`` is ``(f(z + h_i e_i) - f(z - h_i e_i)) / (2 h_i)`` with
    ``h_i = eps (1 + |z_i|)``; the ``2 (nx + nu)`` steps run in one ``vmap``.
    """
    step = as_problem(task).dynamics
    nx = x.shape[0]
    z = jnp.concatenate([x, u])
    h = eps * (1.0 + jnp.abs(z))
    E = jnp.diag(h)

    def f(dz):
        return step(x + dz[:nx], u + dz[nx:])

    plus, minus = jnp.split(jax.vmap(f)(jnp.concatenate([E, -E])), 2)
    J = ((plus - minus) / (2.0 * h)[:, None]).T  # [nx, nx + nu]
    return J[:, :nx], J[:, nx:]


def linearize(
    task: Task | Problem, X: jax.Array, U: jax.Array, method: str = "implicit", eps: float = 1e-3
) -> Linearization:
    """Jacobians of the control step at ``(X[t], U[t])``, ``t < T``.

    Args:
      X: states ``[T+1, nx]`` (the last is unused). U: controls ``[T, nu]``.
      method: ``"implicit"`` (``jacfwd`` of :func:`implicit_step`), ``"jacfwd"``
        (forward mode through MJX's own step; both :func:`trajectory_jacobians`) or
        ``"central"`` (:func:`step_jacobians_central`, relative step ``eps``).
    """
    if method in FORWARD_MODE:
        A, B = trajectory_jacobians(task, X[:-1], U, method)
    elif method == "central":
        A, B = jax.vmap(step_jacobians_central, in_axes=(None, 0, 0, None))(task, X[:-1], U, eps)
    else:
        raise ValueError(f"method: must be one of {METHODS}, got {method!r}")
    (A, B), bad = _finite(A, B)
    return Linearization(A, B, bad)


def quadratize(task: Task | Problem, X: jax.Array, U: jax.Array) -> CostDerivatives:
    """Gradients and Hessians of the smooth cost along ``(X [T+1, nx], U [T, nu])``."""
    problem = as_problem(task)
    l = problem.running_cost
    lx, lu = jax.vmap(jax.grad(l, argnums=(0, 1)))(X[:-1], U)
    (lxx, lxu), (_, luu) = jax.vmap(jax.hessian(l, argnums=(0, 1)))(X[:-1], U)
    lx_T = jax.grad(problem.terminal_cost)(X[-1])
    lxx_T = jax.hessian(problem.terminal_cost)(X[-1])
    lx = jnp.concatenate([lx, lx_T[None]], axis=0)
    lxx = jnp.concatenate([lxx, lxx_T[None]], axis=0)
    lux = jnp.swapaxes(lxu, -1, -2)
    (lx, lu, lxx, luu, lux), bad = _finite(lx, lu, lxx, luu, lux)
    return CostDerivatives(lx, lu, lxx, luu, lux, bad)
