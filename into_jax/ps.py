"""Predictive sampling (Howell et al. 2022, MJPC; as in hydrax): the best sample wins.

Each control step, from the measured ``x`` and the shifted previous plan ``U``::

    V_0 = U,   V_i = clip(U + L z_i),  z_i ~ N(0, I),  i = 1..K-1   (Sigma = L L')
    U_new = V_j,   j = argmin_i S(V_i)

``S`` is the task's inference cost (smooth cost plus contact terms), as for the
other samplers. The noise-free plan is always a candidate, so the plan's own cost
never gets worse between re-evaluations at the same state. Samples with a
non-finite cost never win (they count in ``info.num_excluded``); if none is finite
the previous plan is kept and ``info.fallback`` is set: NaN never reaches a control.

Unlike MPPI and InTO there is no temperature: predictive sampling is MPPI's
``lambda -> 0`` limit (with the nominal plan among the samples).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from into_jax import sampler
from into_jax.checks import check_int
from into_jax.controller import Controller, PlanState, make_init, shift_plan
from into_jax.rollout import rollout_batch
from into_jax.task import Task


class PSInfo(NamedTuple):
    """Per-step diagnostics of predictive sampling.

    Attributes:
      sample_costs: inference costs ``[K]`` (index 0: the nominal plan).
      best_index: the winning sample ``[]``. best_cost: its cost ``[]``.
      num_excluded: samples with a non-finite cost ``[]``.
      fallback: no finite sample; the previous plan was kept ``[]``.
    """

    sample_costs: jax.Array
    best_index: jax.Array
    best_cost: jax.Array
    num_excluded: jax.Array
    fallback: jax.Array

    @property
    def guard(self) -> jax.Array:
        """A NaN guard fired (``fallback``)."""
        return jnp.asarray(self.fallback, bool)


def ps(task: Task, *, num_samples: int, noise_sigma: Any = 0.25) -> Controller:
    """The predictive-sampling controller.

    Args:
      task: the task.
      num_samples: candidates per step ``K >= 1``, the nominal plan included
        (``K = 1``: the plan is never changed).
      noise_sigma: sampling covariance ``Sigma`` (scalar, ``[nu]`` or ``[nu, nu]``).
    """
    num_samples = check_int("num_samples", num_samples)
    noise = sampler.make_noise(noise_sigma, task.nu)

    def step(state: PlanState, x: jax.Array, key: jax.Array):
        task.check_state(x)
        task.check_plan(state.U, "state.U")
        U = state.U.astype(x.dtype)
        V = sampler.sample_controls(key, U, noise, num_samples, task)
        V = V.at[0].set(U)
        S = rollout_batch(task, x, V).inference_cost
        finite = jnp.isfinite(S)
        S_ok = jnp.where(finite, S, jnp.inf)
        j = jnp.argmin(S_ok)
        fallback = ~jnp.any(finite) | ~jnp.all(jnp.isfinite(V[j]))
        U_new = jnp.where(fallback, U, V[j])
        info = PSInfo(
            sample_costs=S,
            best_index=j,
            best_cost=S_ok[j],
            num_excluded=jnp.sum(~finite).astype(jnp.int32),
            fallback=fallback,
        )
        return U_new[0], PlanState(U=shift_plan(U_new)), info

    return Controller(make_init(task), step)
