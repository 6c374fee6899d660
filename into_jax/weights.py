r"""Normalising importance weights (a leaf: imports nothing of the package).

:mod:`into_jax.sampler` (the weights of one step) and :mod:`into_jax.temperature`
(the ``lambda`` that gives them a target effective sample size) both build on these.

Conditioning. The weights depend on the costs only through ``S_i - min_j S_j``, so
that is what :func:`cost_differences` returns. On a large cost scale the totals
``S_i`` themselves are too coarse in float32 (spacing about ``2^-23 |S|``: 1024 at
``S = 1e10``), and a difference smaller than that is gone before any weight is
computed. From per-step costs ``c_it`` (the terms whose sum over ``t`` is ``S_i``)
it centres each step first::

    d_it = c_it - min_j c_jt,     D_i = sum_t d_it,     S_i - min_j S_j = D_i - min_j D_j

The subtraction of two float32 numbers within a factor 2 of each other is exact
(Sterbenz), so a step where all samples cost about the same contributes its exact
differences, and the sum runs over small numbers. The differences kept are those
the per-step costs hold at their own resolution (``2^-23 |c_it|``); what a per-step
cost lost inside the rollout is out of reach here.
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


def finite_range(values: jax.Array, finite: jax.Array) -> jax.Array:
    """``max - min`` of ``values [K]`` over the entries where ``finite [K]`` holds; 0 if none.

    Examples:
      >>> import jax.numpy as jnp
      >>> from into_jax.weights import finite_range
      >>> x = jnp.array([1.0, 4.0, jnp.inf, -2.0])
      >>> float(finite_range(x, jnp.isfinite(x)))
      6.0
    """
    hi = jnp.max(jnp.where(finite, values, -jnp.inf))
    lo = jnp.min(jnp.where(finite, values, jnp.inf))
    return jnp.where(jnp.any(finite), hi - lo, jnp.zeros_like(hi))


def cost_differences(S: jax.Array) -> jax.Array:
    """``S_i - min_j S_j`` over the finite samples, from totals or per-step costs.

    Args:
      S: the costs of ``K`` samples: totals ``[K]``, or per-step terms ``[K, n]``
        whose row sums are the totals (e.g. running costs, contact costs and the
        terminal cost side by side, :func:`into_jax.sampler.per_step_costs`). Each
        column is centred on its minimum before the sum (module docstring).

    Returns:
      ``D [K]``: 0 at the cheapest finite sample, ``>= 0`` at the other finite ones;
      a sample with a non-finite cost (any non-finite term) keeps a non-finite entry
      (NaN or ``+-inf``), so its weight is excluded downstream.

    Examples:
      Two samples whose totals are ``1e10`` and ``1e10 + 3``: in float32 the totals
      round to the same number, the per-step differences do not.

      >>> import jax.numpy as jnp
      >>> from into_jax.weights import cost_differences
      >>> steps = jnp.array([[5e9, 5e9, 0.0], [5e9, 5e9, 3.0]], jnp.float32)
      >>> cost_differences(steps).tolist(), cost_differences(steps.sum(axis=1)).tolist()
      ([0.0, 3.0], [0.0, 0.0])
    """
    S = jnp.asarray(S)
    if S.ndim == 1:
        finite = jnp.isfinite(S)
        lo = jnp.min(jnp.where(finite, S, jnp.inf))
        return S - jnp.where(jnp.isfinite(lo), lo, jnp.zeros_like(lo))
    if S.ndim != 2:
        raise ValueError(f"S: expected costs [K] or per-step costs [K, n], got shape {S.shape}")
    finite = jnp.all(jnp.isfinite(S), axis=1)
    lo = jnp.min(jnp.where(finite[:, None], S, jnp.inf), axis=0)
    lo = jnp.where(jnp.isfinite(lo), lo, jnp.zeros_like(lo))
    d = jnp.sum(jnp.where(finite[:, None], S - lo, 0.0), axis=1)
    d_min = jnp.min(jnp.where(finite, d, jnp.inf))
    d = d - jnp.where(jnp.isfinite(d_min), d_min, jnp.zeros_like(d_min))
    return jnp.where(finite, d, jnp.sum(S, axis=1))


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
