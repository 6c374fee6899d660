r"""First-order shooting: gradient descent on the plan through the MJX rollout.

Each control step, from the measured ``x`` and the warm-started plan ``U``, runs
``steps`` updates of an optax optimiser (Adam by default) on the smooth cost::

    J(U) = sum_t l(x_t, u_t) + l_T(x_T),   x_{t+1} = f(x_t, u_t),  x_0 = x
    g = jax.grad(J)(U)                      (reverse mode through lax.scan of mjx.step)
    U <- clip(U + optax_update(g), u_lower, u_upper)

then applies ``U_0`` and shifts ``U`` and the optimiser's per-control moments (every
leaf of the optax state shaped like ``U``), so both are warm-started. A
non-finite gradient skips that update and sets ``info.nonfinite``; a non-finite
plan is replaced by the previous one: NaN never reaches a control.

Reverse mode and MJX's constraint solver (mujoco-mjx 3.17): ``jax.grad`` through
``mjx.step`` raises "Reverse-mode differentiation does not work for lax.while_loop"
whenever the model has active constraints and ``opt.iterations > 1`` (cartpole with a
slider joint limit at 100 and at 4 iterations; the finger spinner at its 4 iterations
/ 8 line-search steps); with ``opt.iterations = 1`` it works (both models,
``ls_iterations`` 8 kept, finite gradients). Models with
``<flag constraint="disable"/>`` (our cartpole) never enter the solver and
differentiate as they are. So, by default (``grad_solver_iterations=1``), the factory
plans on a copy of the task whose MJX model has ``opt.iterations = 1`` when the model
has constraints and more iterations; the plant (the task the driver steps) is
untouched. Note that one solver iteration is a different physics in contact
(``docs/FIDELITY.md``, "The contact tasks' MJX solver settings and cones"): the plan
is optimised on that model.
"""

from __future__ import annotations

import copy
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import optax
from mujoco import mjx

from into_jax.checks import check_int, check_positive
from into_jax.controller import Controller, shift_plan
from into_jax.precision import precise
from into_jax.rollout import rollout
from into_jax.task import Task


class GradShootState(NamedTuple):
    """The plan ``U: [T, nu]`` and the optax state (moments shaped like ``U``)."""

    U: jax.Array
    opt_state: Any


class GradShootInfo(NamedTuple):
    """Per-step diagnostics of gradient shooting.

    Attributes:
      costs: smooth cost ``J`` before each update ``[steps]``.
      grad_norm: norm of the last gradient ``[]``.
      nonfinite: a gradient or the plan was non-finite and was guarded ``[]``.
    """

    costs: jax.Array
    grad_norm: jax.Array
    nonfinite: jax.Array

    @property
    def guard(self) -> jax.Array:
        """A NaN guard fired (``nonfinite``)."""
        return jnp.asarray(self.nonfinite, bool)


def reverse_mode_task(task: Task, solver_iterations: int | None = 1) -> Task:
    """``task``, or a copy whose MJX model has ``opt.iterations = solver_iterations``.

    The copy is made only where it matters: the model has constraints enabled and
    more solver iterations than ``solver_iterations``. ``None`` returns ``task``.
    """
    m = task.mj_model
    constrained = not (m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    if solver_iterations is None or not constrained or m.opt.iterations <= solver_iterations:
        return task
    mj = copy.deepcopy(m)
    mj.opt.iterations = int(solver_iterations)
    out = copy.copy(task)
    out.mj_model = mj
    out.model = mjx.put_model(mj, impl="jax")
    out.template = mjx.make_data(out.model, impl="jax")
    # The copy's own cached step: the original's is a jit of the original's method,
    # which would step the original model.
    out._jitted_step = jax.jit(out._physics_step)
    return out


def make_value_and_grad(task: Task, grad_solver_iterations: int | None = 1):
    """``(x [nx], U [T, nu]) -> (J, dJ/dU [T, nu])``, reverse mode through the rollout.

    ``J`` is the smooth cost of :func:`into_jax.rollout.rollout` on
    :func:`reverse_mode_task` ``(task, grad_solver_iterations)``.
    """
    plan_task = reverse_mode_task(task, grad_solver_iterations)
    return jax.value_and_grad(lambda x, U: rollout(plan_task, x, U).smooth_cost, argnums=1)


def gradshoot(
    task: Task,
    *,
    learning_rate: float = 0.05,
    steps: int = 5,
    optimizer: optax.GradientTransformation | None = None,
    grad_solver_iterations: int | None = 1,
) -> Controller:
    """The gradient-shooting controller.

    Args:
      task: the task (its smooth cost is minimised).
      learning_rate: Adam's step size ``> 0`` (ignored with ``optimizer``).
      steps: optimiser updates per control step ``>= 1``.
      optimizer: any ``optax.GradientTransformation`` (default ``optax.adam``).
      grad_solver_iterations: MJX solver iterations of the planning model (module
        docstring); ``None`` keeps the task's model (fails in reverse mode when it
        has constraints and more than one iteration).
    """
    learning_rate = check_positive("learning_rate", learning_rate)
    steps = check_int("steps", steps)
    if grad_solver_iterations is not None:
        grad_solver_iterations = check_int("grad_solver_iterations", grad_solver_iterations)
    if optimizer is None:
        optimizer = optax.adam(learning_rate)
    elif not isinstance(optimizer, optax.GradientTransformation):
        raise TypeError(
            f"optimizer: expected an optax.GradientTransformation, got {type(optimizer).__name__}"
        )
    value_and_grad = make_value_and_grad(task, grad_solver_iterations)
    shape = (task.horizon, task.nu)

    def init(U0: Any = None) -> GradShootState:
        if U0 is None:
            U = jnp.zeros(shape, jnp.float32)
        else:
            task.check_plan(U0, "U0")
            U = task.clip_controls(jnp.asarray(U0))
        return GradShootState(U=U, opt_state=optimizer.init(U))

    @precise
    def step(state: GradShootState, x: jax.Array, key: jax.Array):
        del key  # deterministic
        task.check_state(x)
        task.check_plan(state.U, "state.U")
        U0 = state.U.astype(x.dtype)
        opt_state = jax.tree.map(lambda a: a.astype(x.dtype) if _is_plan(a) else a, state.opt_state)

        def update(carry, _):
            U, opt_state, bad = carry
            J, g = value_and_grad(x, U)
            ok = jnp.all(jnp.isfinite(g))
            g = jnp.where(ok, g, 0.0)
            upd, opt_new = optimizer.update(g, opt_state, U)
            U_new = task.clip_controls(optax.apply_updates(U, upd))
            U_new = jnp.where(ok, U_new, U)
            opt_new = jax.tree.map(lambda n, o: jnp.where(ok, n, o), opt_new, opt_state)
            return (U_new, opt_new, bad | ~ok), (J, jnp.linalg.norm(g))

        (U, opt_state, bad), (costs, norms) = jax.lax.scan(
            update, (U0, opt_state, jnp.zeros((), bool)), None, length=steps
        )
        finite = jnp.all(jnp.isfinite(U))
        U = jnp.where(finite, U, U0)
        info = GradShootInfo(costs=costs, grad_norm=norms[-1], nonfinite=bad | ~finite)
        opt_state = jax.tree.map(lambda a: shift_plan(a) if _is_plan(a) else a, opt_state)
        return U[0], GradShootState(U=shift_plan(U), opt_state=opt_state), info

    def _is_plan(a):
        return hasattr(a, "shape") and tuple(a.shape) == shape

    return Controller(init, step)
