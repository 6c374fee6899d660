"""The agreement rule: InTO's mixing ``k`` and scale ``beta`` from the step's costs.

A leaf: it imports nothing of the package. The rule, and why it is this rule, are in
the docstring of :mod:`into_jax.adaptive`; :func:`into_jax.sampling.sampler_controller`
applies it under ``mixing="agreement"``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class MixingInfo(NamedTuple):
    """The adaptive rule's decision this step.

    Attributes:
      k: the mixing used ``[]``. beta_factor: ``beta / beta_0`` ``[]``.
      advantage: ``a`` above ``[]``. ilqg_cost: ``S(u_iLQG)`` ``[]``.
    """

    k: jax.Array
    beta_factor: jax.Array
    advantage: jax.Array
    ilqg_cost: jax.Array


def agreement_mixing(
    sample_costs: jax.Array,
    ilqg_cost: jax.Array,
    *,
    k_max: float = 1.0,
    k_min: float = 0.0,
    adapt_beta: bool = True,
    beta_max_factor: float = 1e3,
) -> MixingInfo:
    """The agreement rule (:mod:`into_jax.adaptive`): ``(k, beta / beta_0)`` from the costs.

    Args:
      sample_costs: inference costs of the samples ``[K]`` (non-finite ignored).
      ilqg_cost: inference cost of iLQG's plan ``[]``.
      k_max, k_min: bounds of ``k``, ``0 <= k_min <= k_max <= 1``.
      adapt_beta: widen ``beta`` by ``exp(a)`` (else ``beta_factor = 1``).
      beta_max_factor: upper bound of ``beta / beta_0`` (``>= 1``).
    """
    finite = jnp.isfinite(sample_costs)
    s_best = jnp.min(jnp.where(finite, sample_costs, jnp.inf))
    s_med = jnp.nanmedian(jnp.where(finite, sample_costs, jnp.nan))
    floor = 1e-6 * (1.0 + jnp.abs(s_best))
    spread = jnp.maximum(s_med - s_best, floor)
    gap = jnp.maximum(ilqg_cost - s_best, 0.0)
    a = jnp.where(jnp.isfinite(ilqg_cost), gap / spread, jnp.inf)
    # No finite sample: nothing contradicts iLQG (and the sampler's mean is unused).
    a = jnp.where(jnp.any(finite), a, 0.0)
    k = k_min + (k_max - k_min) * jnp.exp(-a)
    factor = jnp.minimum(jnp.exp(jnp.minimum(a, 80.0)), beta_max_factor) if adapt_beta else 1.0
    dtype = sample_costs.dtype
    return MixingInfo(
        k=k.astype(dtype),
        beta_factor=jnp.asarray(factor, dtype),
        advantage=jnp.where(jnp.isfinite(a), a, jnp.finfo(dtype).max).astype(dtype),
        ilqg_cost=ilqg_cost.astype(dtype),
    )
