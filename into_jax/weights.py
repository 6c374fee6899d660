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
    """``ESS = 1 / sum_i w_i^2`` in ``[1, K]`` for normalised weights."""
    return 1.0 / jnp.sum(w**2)
