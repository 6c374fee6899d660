"""Discrete-time dynamics ``x_{t+1} = f(x_t, u_t)`` on top of MJX.

The state vector is ``x = (qpos, qvel[, act])`` of length ``nq + nv + na``. One
control step holds ``u`` fixed for ``n_substeps`` calls of ``mjx.step``.

``f`` is a pure function of ``(x, u)``: every call starts from the same template
``mjx.Data`` (made once by ``mjx.make_data``) with ``qpos``/``qvel``/``act``/``ctrl``
copied in, so nothing (solver warm starts, time) leaks between calls. That is what
makes ``jax.jacfwd`` of the step the true Jacobian of ``f``.

Quaternion joints (free, ball) are differentiated in coordinates, not on the
tangent space; the four tasks here use hinge and slide joints only.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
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


def control_step(
    model: mjx.Model,
    template: mjx.Data,
    layout: StateLayout,
    n_substeps: int,
    x: jax.Array,
    u: jax.Array,
) -> tuple[jax.Array, mjx.Data]:
    """One control step: ``n_substeps`` MJX steps with ``ctrl = u`` held.

    Args:
      model: the MJX model.
      template: a fresh ``mjx.Data`` of that model (``mjx.make_data``).
      layout: sizes of the state blocks.
      n_substeps: MJX steps per control step (static).
      x: state ``[nx]``.
      u: control ``[nu]``. MJX clamps it to ``ctrlrange`` where limited.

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
        data = mjx.step(model, data)
    else:

        def substep(d, _):
            return mjx.step(model, d), None

        data, _ = jax.lax.scan(substep, data, None, length=n_substeps)
    return data_to_state(data, layout), data
