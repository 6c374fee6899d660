r"""The KL-control sampler shared by MPPI, InTO and the naive combination.

Samples ``V_i = U_m + eps_i``, ``eps_i ~ N(0, Sigma)`` per time step, rolls them out
(``vmap`` over a ``lax.scan`` of MJX), and averages them with importance weights
for the target ``p(V)^(1-k) c(V)^k exp(-S(V)/lambda)`` (``DESIGN.md``)::

    log w(V) = -S(V)/lambda
               - 1/2 sum_t [ (1-k) v_t' Sigma^-1 v_t
                            + k (v_t - u_c,t)' P_c,t (v_t - u_c,t)
                            - (v_t - U_m,t)' Sigma^-1 (v_t - U_m,t) ]

with passive ``p = N(0, Sigma)``, proposal ``q = N(U_m, Sigma)`` and the iLQG
distribution ``c = N(u_c, P_c^-1)``, ``P_c = Quu / beta``. ``w = softmax(log w)``
(log-sum-exp) and ``U_new = sum_i w_i V_i``. With ``k = 0`` this is MPPI's weight
(Williams et al. 2017); terms equal for all samples (``log det``) are dropped.

Samples are clipped to the control bounds before the rollout, so ``V`` is what the
plant receives; for unbounded controls the clip does nothing.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from into_jax.rollout import rollout_batch
from into_jax.task import Task


class Noise(NamedTuple):
    """Sampling noise ``Sigma: [nu, nu]``, its Cholesky factor and its inverse."""

    sigma: jax.Array
    chol: jax.Array
    precision: jax.Array


def make_noise(noise_sigma: Any, nu: int) -> Noise:
    """``noise_sigma``: a scalar (``s I``), a diagonal ``[nu]`` or a full ``[nu, nu]``.

    Raises:
      ValueError: wrong shape, or not symmetric positive definite.
    """
    try:
        s = np.asarray(noise_sigma, np.float64)
    except (TypeError, ValueError) as err:
        raise TypeError(f"noise_sigma: expected a number or an array, got {noise_sigma!r}") from err
    if s.ndim == 0:
        s = s * np.eye(nu)
    elif s.shape == (nu,):
        s = np.diag(s)
    elif s.shape != (nu, nu):
        raise ValueError(f"noise_sigma: expected a scalar, ({nu},) or ({nu}, {nu}); got {s.shape}")
    if not np.all(np.isfinite(s)) or not np.allclose(s, s.T):
        raise ValueError("noise_sigma: must be a finite symmetric matrix")
    try:
        chol = np.linalg.cholesky(s)
    except np.linalg.LinAlgError:
        raise ValueError(
            f"noise_sigma: must be positive definite, eigenvalues {np.linalg.eigvalsh(s)}"
        ) from None
    return Noise(
        jnp.asarray(s, jnp.float32),
        jnp.asarray(chol, jnp.float32),
        jnp.asarray(np.linalg.inv(s), jnp.float32),
    )


def _quadratic(d: jax.Array, P: jax.Array) -> jax.Array:
    """``sum_t d_t' P_t d_t`` for ``d: [..., T, nu]``, ``P: [nu, nu]`` or ``[T, nu, nu]``."""
    if P.ndim == 2:
        return jnp.einsum("...ti,ij,...tj->...", d, P, d)
    return jnp.einsum("...ti,tij,...tj->...", d, P, d)


def log_weights(
    S: jax.Array,
    V: jax.Array,
    U_m: jax.Array,
    noise_precision: jax.Array,
    lambda_: float | jax.Array,
    k: float | jax.Array = 0.0,
    u_c: jax.Array | None = None,
    precision_c: jax.Array | None = None,
) -> jax.Array:
    """Unnormalised log importance weights of ``DESIGN.md``.

    Args:
      S: inference costs ``[K]``.
      V: samples ``[K, T, nu]``.
      U_m: the sampling mean ``[T, nu]``.
      noise_precision: ``Sigma^-1``: ``[nu, nu]``.
      lambda_: temperature > 0.
      k: mixing in [0, 1] between the passive and the iLQG distribution.
      u_c: iLQG controls ``[T, nu]`` (needed when ``k != 0``).
      precision_c: ``Sigma_c,t^-1 = Quu_t / beta``: ``[T, nu, nu]``.

    Returns:
      ``log w: [K]`` (up to a constant common to all samples).
    """
    passive = _quadratic(V, noise_precision)
    proposal = _quadratic(V - U_m, noise_precision)
    if u_c is None:
        ilqg_term = jnp.zeros_like(passive)
    else:
        ilqg_term = _quadratic(V - u_c, precision_c)
    return -S / lambda_ - 0.5 * ((1.0 - k) * passive + k * ilqg_term - proposal)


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


def sample_controls(
    key: jax.Array, U_m: jax.Array, noise: Noise, num_samples: int, task: Task
) -> jax.Array:
    """``V = clip(U_m + L z)``, ``z ~ N(0, I)``: ``[K, T, nu]``."""
    z = jax.random.normal(key, (num_samples, *U_m.shape), U_m.dtype)
    return task.clip_controls(U_m + z @ noise.chol.astype(U_m.dtype).T)


class SampleStep(NamedTuple):
    """One sampler update.

    Attributes:
      U: the weighted mean ``sum_i w_i V_i``: ``[T, nu]``.
      V: samples ``[K, T, nu]``. costs: inference costs ``S(V_i)``: ``[K]``.
      log_weights, weights: ``[K]``. ess: effective sample size.
      valid: some sample had a finite weight and ``U`` is finite.
      lambda_: the temperature used (fixed, or chosen by :mod:`into_jax.temperature`).
      num_excluded: samples with a non-finite log-weight (zero weight).
    """

    U: jax.Array
    V: jax.Array
    costs: jax.Array
    log_weights: jax.Array
    weights: jax.Array
    ess: jax.Array
    valid: jax.Array
    lambda_: jax.Array
    num_excluded: jax.Array


def weigh(
    S: jax.Array,
    V: jax.Array,
    U_m: jax.Array,
    noise: Noise,
    lambda_: float | None,
    k: float | jax.Array = 0.0,
    u_c: jax.Array | None = None,
    precision_c: jax.Array | None = None,
    ess_target: float | None = None,
) -> SampleStep:
    """Weights rolled-out samples by :func:`log_weights` and averages them.

    With ``ess_target`` set, ``lambda_`` is ignored and chosen per call by
    :func:`into_jax.temperature.solve_temperature` so that the ESS of these same
    weights is ``ess_target`` times the number of finite samples.
    """
    precision = noise.precision.astype(V.dtype)
    if ess_target is None:
        lam = jnp.asarray(lambda_, S.dtype)
        logw = log_weights(S, V, U_m, precision, lambda_, k, u_c, precision_c)
    else:
        from into_jax import temperature  # temperature imports this module

        base = log_weights(jnp.zeros_like(S), V, U_m, precision, 1.0, k, u_c, precision_c)
        lam = temperature.solve_temperature(S, ess_target, base).lambda_
        logw = temperature.tempered_log_weights(S, lam, base)
    w, valid = normalize(logw)
    U = jnp.einsum("k,ktu->tu", w, V)
    valid = valid & jnp.all(jnp.isfinite(U))
    excluded = jnp.sum(~jnp.isfinite(logw)).astype(jnp.int32)
    return SampleStep(U, V, S, logw, w, effective_sample_size(w), valid, lam, excluded)


def sample_step(
    task: Task,
    x0: jax.Array,
    key: jax.Array,
    U_m: jax.Array,
    noise: Noise,
    num_samples: int,
    lambda_: float | None,
    k: float | jax.Array = 0.0,
    u_c: jax.Array | None = None,
    precision_c: jax.Array | None = None,
    ess_target: float | None = None,
) -> SampleStep:
    """Samples around ``U_m``, rolls out, weights by :func:`log_weights`, averages."""
    V = sample_controls(key, U_m, noise, num_samples, task)
    S = rollout_batch(task, x0, V).inference_cost
    return weigh(S, V, U_m, noise, lambda_, k, u_c, precision_c, ess_target)
