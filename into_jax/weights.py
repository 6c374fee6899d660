"""Normalising importance weights (a leaf: imports nothing of the package).

:mod:`into_jax.sampler` (the weights of one step) and :mod:`into_jax.temperature`
(the ``lambda`` that gives them a target effective sample size) both build on these.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def normalize(log_w: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``softmax`` by log-sum-exp, with non-finite ``log w`` excluded.

    Returns ``(w [K], valid)``; ``valid`` is false when no sample had a finite
    weight (then ``w`` is uniform and the caller should not use it).

    Examples:
      >>> import jax.numpy as jnp
      >>> from into_jax.weights import normalize
      >>> w, valid = normalize(jnp.log(jnp.array([1.0, 1.0, 2.0])))
      >>> [round(float(x), 4) for x in w], bool(valid)
      ([0.25, 0.25, 0.5], True)

      A non-finite ``log w`` gets weight 0; with none finite the result is flagged:

      >>> w, valid = normalize(jnp.array([0.0, jnp.nan, -jnp.inf]))
      >>> [round(float(x), 4) for x in w], bool(valid)
      ([1.0, 0.0, 0.0], True)
      >>> bool(normalize(jnp.array([jnp.nan, jnp.inf]))[1])
      False
    """
    finite = jnp.isfinite(log_w)
    log_w = jnp.where(finite, log_w, -jnp.inf)
    valid = jnp.any(finite)
    shifted = log_w - jnp.max(jnp.where(finite, log_w, -jnp.inf))
    w = jnp.where(finite, jnp.exp(jnp.where(finite, shifted, 0.0)), 0.0)
    w = w / jnp.sum(w)
    uniform = jnp.full_like(w, 1.0 / w.shape[0])
    return jnp.where(valid, w, uniform), valid


def effective_sample_size(w: jax.Array) -> jax.Array:
    """``ESS = 1 / sum_i w_i^2`` in ``[1, K]`` for normalised weights.

    Examples:
      >>> import jax.numpy as jnp
      >>> from into_jax.weights import effective_sample_size
      >>> print(f"{float(effective_sample_size(jnp.array([0.25, 0.25, 0.25, 0.25]))):.4f}")
      4.0000
      >>> print(f"{float(effective_sample_size(jnp.array([0.25, 0.25, 0.5]))):.4f}")
      2.6667
    """
    return 1.0 / jnp.sum(w**2)
