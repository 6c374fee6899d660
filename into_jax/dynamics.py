"""Discrete-time dynamics ``x_{t+1} = f(x_t, u_t)`` on top of MJX.

The state vector is ``x = (qpos, qvel[, act])`` of length ``nq + nv + na``. One
control step holds ``u`` fixed for ``n_substeps`` calls of ``mjx.step``.

``f`` is a pure function of ``(x, u)``: every call starts from the same template
``mjx.Data`` (made once by ``mjx.make_data``) with ``qpos``/``qvel``/``act``/``ctrl``
copied in, so nothing (solver warm starts, time) leaks between calls. That is what
makes ``jax.jacfwd`` of the step the true Jacobian of ``f``.

Quaternion joints (free, ball) are differentiated in coordinates, not on the
tangent space; the four tasks here use hinge and slide joints only.

For RK4 models, :func:`rolled_rk4_step` is ``mjx.step`` with the integrator's three
later stages in a rolled loop instead of MJX's unrolled one: the same arithmetic in
the same order (the same state to float64 rounding), but two copies of
``mjx.forward`` per step in the program instead of four, which is what XLA's compile
time scales with (``docs/PERF.md``, "What changed and why").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx


class StateLayout(NamedTuple):
    """Sizes of the blocks of the state vector ``x = (qpos, qvel, act)``."""

    nq: int
    nv: int
    na: int

    @property
    def size(self) -> int:
        return self.nq + self.nv + self.na


def state_layout(mj_model: mujoco.MjModel) -> StateLayout:
    """The block sizes ``(nq, nv, na)`` of ``mj_model``'s state vector."""
    return StateLayout(int(mj_model.nq), int(mj_model.nv), int(mj_model.na))


def state_to_data(template: mjx.Data, layout: StateLayout, x: jax.Array) -> mjx.Data:
    """Writes the state vector ``x: [nx]`` into a copy of ``template``."""
    nq, nv, na = layout
    dtype = template.qpos.dtype
    x = x.astype(dtype)
    replace = {"qpos": x[:nq], "qvel": x[nq : nq + nv]}
    if na:
        replace["act"] = x[nq + nv :]
    return template.replace(**replace)


def data_to_state(data: mjx.Data, layout: StateLayout) -> jax.Array:
    """Reads ``x = (qpos, qvel[, act])`` out of ``data``: ``[nx]``."""
    parts = [data.qpos, data.qvel]
    if layout.na:
        parts.append(data.act)
    return jnp.concatenate(parts)


# MuJoCo's RK4 tableau (mj_RungeKutta): the sub-diagonal of A (A's row sums too, so
# also the stage times' fractions of the step) and the weights B. numpy float64, as
# MJX keeps them, so that the arithmetic below promotes exactly as MJX's does.
_RK4_A = np.array([0.5, 0.5, 1.0])
_RK4_B = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0


def rolled_rk4_applies(mj_model: mujoco.MjModel) -> str | None:
    """``None`` where :func:`rolled_rk4_step` equals ``mjx.step`` for ``mj_model``,
    else the reason it does not apply: the model must use the RK4 integrator, have
    no actuator activations (``na == 0``) and only hinge and slide joints (whose
    positions integrate linearly)."""
    if mj_model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4:
        return "the model's integrator is not RK4"
    if mj_model.na:
        return f"the model has actuator activations (na = {mj_model.na})"
    linear = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    if any(int(j) not in linear for j in mj_model.jnt_type):
        return "the model has free or ball joints"
    return None


def rolled_rk4_step(model: mjx.Model, data: mjx.Data) -> mjx.Data:
    """``mjx.step`` of an RK4 model, with stages 2-4 in a rolled ``lax.scan``.

    MuJoCo's RK4: with ``f_i = (qvel_i, qacc_i)`` from ``mjx.forward`` at stage state
    ``s_i = s_0 + h a_i f_{i-1}`` (``a = (1/2, 1/2, 1)``, ``h`` the timestep), the new
    state is ``qvel = qvel_0 + h sum_i b_i qacc_i`` and ``qpos = qpos_0 + h sum_i b_i
    qvel_i`` (``b = (1, 2, 2, 1) / 6``). MJX unrolls the three stages (three copies
    of ``forward`` in the compiled program); here they are one loop body. The
    operations are MJX's (``mujoco.mjx._src.forward.rungekutta4`` and ``_advance``,
    mujoco-mjx 3.17) in the same order, so the result is MJX's (x64 tests: to 1e-13;
    bit for bit in a first probe); the returned data carries stage 4's derived
    quantities (contacts, forces), as MJX's does. Only for models where
    :func:`rolled_rk4_applies` returns ``None``.

    Args:
      model: the MJX model (RK4, ``na == 0``, hinge and slide joints).
      data: the ``mjx.Data`` to advance.

    Returns:
      The advanced ``mjx.Data``.
    """
    h = model.opt.timestep
    d0 = mjx.forward(model, data)
    # Stage times t_0 + h c_i with c = (1/2, 1/2, 1), as MJX computes them.
    times = d0.time + jnp.asarray(_RK4_A) * h
    tableau = jnp.vstack([jnp.asarray(_RK4_A), jnp.asarray(_RK4_B[1:]), times]).T

    def stage(carry, abt):
        qvel_sum, qacc_sum, qvel_prev, d = carry
        a, b, t = abt
        qpos = d0.qpos + h * (a * qvel_prev)  # hinge/slide: linear in the velocity
        qvel = d0.qvel + (a * d.qacc) * h
        d = mjx.forward(model, d.replace(qpos=qpos, qvel=qvel, time=t))
        return (qvel_sum + b * qvel, qacc_sum + b * d.qacc, qvel, d), None

    init = (_RK4_B[0] * d0.qvel, _RK4_B[0] * d0.qacc, d0.qvel, d0)
    (qvel_sum, qacc_sum, _, d4), _ = jax.lax.scan(stage, init, tableau)
    return d4.replace(
        qpos=d0.qpos + h * qvel_sum,
        qvel=d0.qvel + qacc_sum * h,
        time=d0.time + h,
        qacc_warmstart=d4.qacc,
    )


def control_step(
    model: mjx.Model,
    template: mjx.Data,
    layout: StateLayout,
    n_substeps: int,
    x: jax.Array,
    u: jax.Array,
    physics: Callable[[mjx.Model, mjx.Data], mjx.Data] = mjx.step,
) -> tuple[jax.Array, mjx.Data]:
    """One control step: ``n_substeps`` MJX steps with ``ctrl = u`` held.

    Args:
      model: the MJX model.
      template: a fresh ``mjx.Data`` of that model (``mjx.make_data``).
      layout: sizes of the state blocks.
      n_substeps: MJX steps per control step (static).
      x: state ``[nx]``.
      u: control ``[nu]``. MJX clamps it to ``ctrlrange`` where limited.
      physics: the physics step, ``mjx.step`` or :func:`rolled_rk4_step` (static).

    Returns:
      ``(x_next [nx], data_next)``; ``data_next`` carries the contact arrays of the
      new state, for the tasks' contact costs.
    """
    data = state_to_data(template, layout, x).replace(ctrl=u.astype(template.ctrl.dtype))

    if n_substeps == 1:
        # No loop for one substep: under vmap a scan whose carry is the whole
        # mjx.Data (model constants unbatched, the state batched) is batched over and
        # over until its carry's batching settles (6 passes of the step here), which
        # was most of a controller program's tracing.
        data = physics(model, data)
    else:

        def substep(d, _):
            return physics(model, d), None

        data, _ = jax.lax.scan(substep, data, None, length=n_substeps)
    return data_to_state(data, layout), data
