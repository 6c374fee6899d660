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

import chex
import jax
import jax.numpy as jnp
import numpy as np

from into_jax import temperature
from into_jax.checks import is_traced  # also re-exported from here
from into_jax.rollout import rollout_batch
from into_jax.task import Task
from into_jax.weights import effective_sample_size, normalize  # also re-exported from here


class Noise(NamedTuple):
    """Sampling noise ``Sigma: [nu, nu]``, its Cholesky factor and its inverse."""

    sigma: jax.Array
    chol: jax.Array
    precision: jax.Array


def make_noise(noise_sigma: Any, nu: int) -> Noise:
    """``noise_sigma``: a scalar (``s I``), a diagonal ``[nu]`` or a full ``[nu, nu]``.

    A traced ``noise_sigma`` (inside ``jit``/``vmap``) must be a scalar variance ``s``:
    then ``Sigma = s I``, ``chol = sqrt(s) I`` and ``Sigma^-1 = I / s`` are built in JAX.

    Raises:
      ValueError: wrong shape, or not symmetric positive definite.
    """
    if is_traced(noise_sigma):
        s = jnp.asarray(noise_sigma, jnp.float32)
        if s.ndim != 0:
            raise ValueError(
                f"noise_sigma: a traced noise_sigma must be a scalar variance, got shape {s.shape}"
            )
        eye = jnp.eye(nu, dtype=jnp.float32)
        return Noise(sigma=s * eye, chol=jnp.sqrt(s) * eye, precision=eye / s)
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
        sigma=jnp.asarray(s, jnp.float32),
        chol=jnp.asarray(chol, jnp.float32),
        precision=jnp.asarray(np.linalg.inv(s), jnp.float32),
    )


def _quadratic(d: jax.Array, P: jax.Array) -> jax.Array:
    """``sum_t d_t' P_t d_t`` for ``d: [..., T, nu]``, ``P: [nu, nu]`` or ``[T, nu, nu]``."""
    if P.ndim == 2:
        return jnp.einsum("...ti,ij,...tj->...", d, P, d)
    return jnp.einsum("...ti,tij,...tj->...", d, P, d)


def prior_log_weights(
    V: jax.Array,
    U_m: jax.Array,
    noise_precision: jax.Array,
    k: float | jax.Array = 0.0,
    u_c: jax.Array | None = None,
    precision_c: jax.Array | None = None,
) -> jax.Array:
    """The Gaussian part of :func:`log_weights`: everything but ``-S/lambda``::

        g(V) = -1/2 sum_t [ (1-k) v_t' Sigma^-1 v_t + k (v_t - u_c,t)' P_c,t (v_t - u_c,t)
                           - (v_t - U_m,t)' Sigma^-1 (v_t - U_m,t) ]

    i.e. ``(1-k) log p(V) + k log c(V) - log q(V)`` up to a constant. Shapes as in
    :func:`log_weights`; returns ``[K]``.
    """
    passive = _quadratic(V, noise_precision)
    proposal = _quadratic(V - U_m, noise_precision)
    if u_c is None:
        ilqg_term = jnp.zeros_like(passive)
    else:
        ilqg_term = _quadratic(V - u_c, precision_c)
    return -0.5 * ((1.0 - k) * passive + k * ilqg_term - proposal)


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
    """Unnormalised log importance weights of ``DESIGN.md``: ``-S/lambda + g(V)``.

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
      ``log w: [K]`` (up to a constant common to all samples); ``g(V)`` is
      :func:`prior_log_weights`.
    """
    return -S / lambda_ + prior_log_weights(V, U_m, noise_precision, k, u_c, precision_c)


def sample_controls(
    key: jax.Array, U_m: jax.Array, noise: Noise, num_samples: int, task: Task
) -> jax.Array:
    """``V = clip(U_m + L z)``, ``z ~ N(0, I)``: ``[K, T, nu]``."""
    z = jax.random.normal(key, (num_samples, *U_m.shape), U_m.dtype)
    return task.clip_controls(U_m + z @ noise.chol.astype(U_m.dtype).T)


class WeightDiagnostics(NamedTuple):
    """What decided the weights of one sampler step (``log w = -S/lambda + g``).

    Attributes:
      greedy: the heaviest sample is the cheapest one (``argmax w == argmin S``):
        the weights picked by cost alone, whatever the Gaussian terms said.
      cost_range: spread of the cost term, ``(max S - min S) / lambda``, over the
        finite samples, in log-weight units.
      prior_range: spread of the Gaussian terms ``g(V)`` (KL to the passive and the
        iLQG distributions, minus the proposal) over the same samples.
      max_weight: the largest normalised weight (1: one-hot).

    ``cost_range >> prior_range`` means the iLQG term cannot change the winner;
    ``cost_range >> 1`` with ``max_weight`` near 1 means one-hot weights.
    """

    greedy: jax.Array
    cost_range: jax.Array
    prior_range: jax.Array
    max_weight: jax.Array


def _finite_range(values: jax.Array, finite: jax.Array) -> jax.Array:
    hi = jnp.max(jnp.where(finite, values, -jnp.inf))
    lo = jnp.min(jnp.where(finite, values, jnp.inf))
    return jnp.where(jnp.any(finite), hi - lo, 0.0)


def diagnose(S: jax.Array, prior: jax.Array, lambda_: jax.Array, w: jax.Array):
    """:class:`WeightDiagnostics` of costs ``S [K]``, Gaussian terms ``prior [K]``
    and normalised weights ``w [K]`` at temperature ``lambda_``."""
    finite = jnp.isfinite(S) & jnp.isfinite(prior)
    cheapest = jnp.argmin(jnp.where(finite, S, jnp.inf))
    return WeightDiagnostics(
        greedy=jnp.argmax(w) == cheapest,
        cost_range=_finite_range(S, finite) / lambda_,
        prior_range=_finite_range(prior, finite),
        max_weight=jnp.max(w),
    )


class SampleStep(NamedTuple):
    """One sampler update.

    Attributes:
      U: the weighted mean ``sum_i w_i V_i``: ``[T, nu]``.
      V: samples ``[K, T, nu]``. costs: inference costs ``S(V_i)``: ``[K]``.
      log_weights, weights: ``[K]``. ess: effective sample size.
      valid: some sample had a finite weight and ``U`` is finite.
      lambda_: the temperature used (fixed, or chosen by :mod:`into_jax.temperature`).
      num_excluded: samples with a non-finite log-weight (zero weight).
      diagnostics: :class:`WeightDiagnostics` (greedy? cost vs Gaussian terms).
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
    diagnostics: WeightDiagnostics


def weigh(
    S: jax.Array,
    V: jax.Array,
    U_m: jax.Array,
    noise: Noise,
    lambda_: float | jax.Array | None,
    k: float | jax.Array = 0.0,
    u_c: jax.Array | None = None,
    precision_c: jax.Array | None = None,
    ess_target: float | jax.Array | None = None,
) -> SampleStep:
    """Weights rolled-out samples by :func:`log_weights` and averages them.

    With ``ess_target`` set, ``lambda_`` is ignored and chosen per call by
    :func:`into_jax.temperature.solve_temperature` so that the ESS of these same
    weights is ``ess_target`` times the number of finite samples.

    Shapes (checked with ``chex``: an ``AssertionError`` is a caller's bug): ``S: [K]``,
    ``V: [K, T, nu]``, ``U_m: [T, nu]``.

    Examples:
      Two samples of one step of one control around ``U_m = 0`` (so MPPI's prior term
      is zero); the cheaper sample (cost 0 against ``log 3``) gets weight 3/4:

      >>> import jax.numpy as jnp
      >>> from into_jax.sampler import make_noise, weigh
      >>> S = jnp.array([0.0, jnp.log(3.0)])
      >>> V = jnp.array([[[1.0]], [[-1.0]]])
      >>> step = weigh(S, V, jnp.zeros((1, 1)), make_noise(1.0, 1), lambda_=1.0)
      >>> [round(float(w), 4) for w in step.weights], round(float(step.U[0, 0]), 4)
      ([0.75, 0.25], 0.5)
      >>> print(f"{float(step.ess):.4f}")
      1.6000
    """
    chex.assert_rank(V, 3)
    chex.assert_shape(S, V.shape[:1])
    chex.assert_shape(U_m, V.shape[1:])
    precision = noise.precision.astype(V.dtype)
    prior = prior_log_weights(V, U_m, precision, k, u_c, precision_c)
    if ess_target is None:
        lam = jnp.asarray(lambda_, S.dtype)
        logw = -S / lam + prior
    else:
        lam = temperature.solve_temperature(S, ess_target, prior).lambda_
        logw = temperature.tempered_log_weights(S, lam, prior)
    w, valid = normalize(logw)
    U = jnp.einsum("k,ktu->tu", w, V)
    valid = valid & jnp.all(jnp.isfinite(U))
    excluded = jnp.sum(~jnp.isfinite(logw)).astype(jnp.int32)
    return SampleStep(
        U=U,
        V=V,
        costs=S,
        log_weights=logw,
        weights=w,
        ess=effective_sample_size(w),
        valid=valid,
        lambda_=lam,
        num_excluded=excluded,
        diagnostics=diagnose(S, prior, lam, w),
    )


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
