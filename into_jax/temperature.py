r"""Adaptive temperature: the ``lambda`` whose weights hit a target effective sample size.

The weights are those of ``DESIGN.md`` (:func:`into_jax.sampler.log_weights`)::

    log w_i(lambda) = -S_i / lambda + b_i,      w(lambda) = softmax(log w(lambda))

where ``b_i`` collects every term that does not depend on ``lambda`` (the control
terms of the passive, iLQG and proposal densities; ``b = 0`` for pure tempering).
Each control step, :func:`solve_temperature` picks ``lambda`` such that::

    ESS(w(lambda)) = 1 / sum_i w_i(lambda)^2 = target * K_finite

by bisection on ``log lambda`` in a fixed-trip ``lax.fori_loop`` (jittable,
``vmap``-able, no data-dependent trip count). ``K_finite`` counts the samples whose
cost and ``b`` are finite; the others (NaN or infinite costs, e.g. a rollout that
diverged) get zero weight and are counted in ``num_excluded``, as in
:func:`into_jax.weights.normalize`.

Monotonicity: for pure tempering (``b`` constant), with ``eta = 1/lambda`` and
``Z(eta) = sum_i exp(-eta S_i)``, ``log ESS = 2 log Z(eta) - log Z(2 eta)``, so::

    d log ESS / d eta = 2 (E_{2 eta}[S] - E_eta[S]) <= 0,

because the tempered mean ``E_eta[S]`` decreases in ``eta`` (its derivative is
``-Var_eta[S]``). ESS therefore increases with ``lambda``, from 1 (or the number of
tied minimisers) as ``lambda -> 0`` to ``K`` as ``lambda -> inf``, and bisection
finds the unique crossing. With a non-constant ``b`` the ESS tends to
``ESS(softmax(b)) <= K`` as ``lambda -> inf`` and need not be monotone: the
bisection keeps the invariant ``ESS(lambda_hi) >= target`` whenever the target is
reached at all, so it returns a crossing, and where the target is unreachable in
the bracket it returns the bracket's upper end (``reached = False``): the weights
are then as flat in ``S`` as the bracket allows.

Bracket: ``[lo, hi] * scale`` with ``scale`` the median of ``S_i - min S`` over the
finite samples (robust to one huge outlier; the maximum if the median is 0, and 1 if
all costs are equal). The costs are shifted by their minimum before dividing, so
``-S/lambda`` never overflows.

:func:`solve_beta` runs the same bisection on ``log beta`` for the iLQG term
``-k/(2 beta) q_i`` of the weights (``q`` in place of ``S``, ``2 beta / k`` in place of
``lambda``), with an absolute bracket.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from into_jax.checks import check_ess_target
from into_jax.weights import effective_sample_size, normalize


class TemperatureInfo(NamedTuple):
    """What :func:`solve_temperature` chose.

    Attributes:
      lambda_: the chosen temperature ``> 0``: ``[]``.
      ess: the ESS of the weights at ``lambda_``: ``[]``.
      target_ess: ``target * K_finite``: ``[]``.
      num_excluded: samples with a non-finite cost (or ``b``), given zero weight.
      reached: the ESS at ``lambda_`` is within the search's tolerance of the target
        (false when the target is unreachable in the bracket or no sample is finite).
    """

    lambda_: jax.Array
    ess: jax.Array
    target_ess: jax.Array
    num_excluded: jax.Array
    reached: jax.Array


def tempered_log_weights(
    S: jax.Array, lambda_: jax.Array, base: jax.Array | None = None
) -> jax.Array:
    """``-(S - min S)/lambda + b`` with non-finite entries set to ``-inf``: ``[K]``."""
    b = jnp.zeros_like(S) if base is None else base
    finite = jnp.isfinite(S) & jnp.isfinite(b)
    s_min = jnp.min(jnp.where(finite, S, jnp.inf))
    s_min = jnp.where(jnp.isfinite(s_min), s_min, 0.0)
    d = jnp.where(finite, S - s_min, 0.0)
    return jnp.where(finite, -d / lambda_ + jnp.where(finite, b, 0.0), -jnp.inf)


def ess_at(S: jax.Array, lambda_: jax.Array, base: jax.Array | None = None) -> jax.Array:
    """``ESS(softmax(-S/lambda + b))`` over the finite samples: ``[]``."""
    w, _ = normalize(tempered_log_weights(S, lambda_, base))
    return effective_sample_size(w)


def check_bracket(name: str, bracket: tuple[float, float]) -> tuple[float, float]:
    """A search bracket ``(lo, hi)`` with ``0 < lo < hi < inf``, as floats.

    Raises ``TypeError`` (not a pair of numbers) or ``ValueError`` naming ``name``.
    """
    try:
        lo, hi = (float(v) for v in bracket)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name}: expected a pair (lo, hi) of numbers, got {bracket!r}") from err
    if not 0.0 < lo < hi < float("inf"):
        raise ValueError(f"{name}: expected 0 < lo < hi < inf, got {bracket!r}")
    return lo, hi


def _bisect(ess_of, target_ess, log_lo, log_hi, iterations: int):
    """``log x`` in ``[log_lo, log_hi]`` with ``ess_of(x)`` crossing ``target_ess``.

    Keeps the invariant ``ess_of(exp(log_hi)) >= target_ess`` (whenever it held at the
    start) and returns the upper end: a fixed-trip ``fori_loop``, jittable and vmappable.
    """

    def body(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        enough = ess_of(jnp.exp(mid)) >= target_ess
        return jnp.where(enough, lo, mid), jnp.where(enough, mid, hi)

    return jax.lax.fori_loop(0, iterations, body, (log_lo, log_hi))[1]


def solve_temperature(
    S: jax.Array,
    target: float,
    base: jax.Array | None = None,
    *,
    iterations: int = 40,
    bracket: tuple[float, float] = (1e-6, 1e6),
    rtol: float = 1e-2,
) -> TemperatureInfo:
    """The ``lambda`` with ``ESS(softmax(-S/lambda + b)) = target * K_finite``.

    Args:
      S: sample costs ``[K]`` (non-finite entries are excluded).
      target: ESS as a fraction of the finite samples, in ``(0, 1]``.
      base: the ``lambda``-independent log-weight terms ``b: [K]`` (default 0).
      iterations: bisection steps on ``log lambda`` (static). Each halves the
        log-interval; 40 steps shrink the default 27.6-wide one below 3e-11.
      bracket: ``(lo, hi)`` multipliers of the cost scale.
      rtol: relative ESS tolerance for ``reached``.

    Returns:
      :class:`TemperatureInfo`. With no finite sample, ``lambda_`` is the cost scale
      (1) and ``reached`` is false; the caller must not use the weights.
    """
    target = check_ess_target(target)
    lo_f, hi_f = check_bracket("bracket", bracket)
    b = jnp.zeros_like(S) if base is None else base
    finite = jnp.isfinite(S) & jnp.isfinite(b)
    n_finite = jnp.sum(finite)
    s_min = jnp.min(jnp.where(finite, S, jnp.inf))
    d = jnp.where(finite, S - jnp.where(jnp.isfinite(s_min), s_min, 0.0), jnp.nan)
    med = jnp.nanmedian(d)
    dmax = jnp.nanmax(d)
    scale = jnp.where(med > 0, med, jnp.where(dmax > 0, dmax, 1.0))
    scale = jnp.where(jnp.isfinite(scale), scale, 1.0).astype(S.dtype)
    target_ess = (target * n_finite).astype(S.dtype)

    log_lo0 = jnp.log(scale) + jnp.log(jnp.asarray(lo_f, S.dtype))
    log_hi0 = jnp.log(scale) + jnp.log(jnp.asarray(hi_f, S.dtype))
    log_hi = _bisect(lambda lam: ess_at(S, lam, b), target_ess, log_lo0, log_hi0, iterations)
    lam = jnp.exp(log_hi)
    ess = ess_at(S, lam, b)
    # At the bracket's lower end the target may already be exceeded (ties, K*target<=1).
    on_target = jnp.abs(ess - target_ess) <= rtol * target_ess
    at_lower_end = (ess >= target_ess) & (log_hi <= log_lo0 + 1e-3)
    reached = (n_finite > 0) & (on_target | at_lower_end)
    lam = jnp.where(n_finite > 0, lam, 1.0)
    return TemperatureInfo(
        lambda_=lam,
        ess=ess,
        target_ess=target_ess,
        num_excluded=(S.shape[0] - n_finite).astype(jnp.int32),
        reached=reached,
    )


class BetaInfo(NamedTuple):
    """What :func:`solve_beta` chose.

    Attributes:
      beta: the chosen ``beta > 0`` (inside the bracket): ``[]``.
      ess: the ESS of the weights at ``beta``: ``[]``.
      target_ess: ``target * K_finite``: ``[]``.
      reached: the ESS at ``beta`` is within the search's tolerance of the target
        (false where the target is out of reach in the bracket, where ``k = 0`` makes
        the weights independent of ``beta``, or where no sample is finite).
    """

    beta: jax.Array
    ess: jax.Array
    target_ess: jax.Array
    reached: jax.Array


def beta_log_weights(
    q: jax.Array, beta: jax.Array, k: jax.Array | float, base: jax.Array | None = None
) -> jax.Array:
    """``b - k q / (2 beta)`` (shifted, non-finite entries ``-inf``): ``[K]``.

    This is :func:`tempered_log_weights` with ``S = q`` at ``lambda = 2 beta / k``.
    """
    return tempered_log_weights(q, 2.0 * beta / k, base)


def solve_beta(
    q: jax.Array,
    target: float,
    k: float | jax.Array,
    base: jax.Array | None = None,
    *,
    bracket: tuple[float, float] = (1e-6, 1e6),
    iterations: int = 40,
    rtol: float = 1e-2,
) -> BetaInfo:
    r"""The ``beta`` with ``ESS(softmax(b - k q / (2 beta))) = target * K_finite``.

    The iLQG term of the log-weights is ``-k/(2 beta) q_i`` with
    ``q_i = sum_t (v_t - u_c,t)' Quu_t (v_t - u_c,t)`` (:func:`into_jax.sampler.ilqg_distance`)
    and ``b`` everything else (the cost term, the passive and proposal terms). With
    ``eta = k / (2 beta)`` these are the weights of the module docstring with ``q`` for
    ``S`` and ``eta`` for ``1/lambda``, so the same argument applies: for a constant
    ``b`` the ESS increases with ``beta`` (from the number of samples nearest to
    ``u_c`` as ``beta -> 0`` to ``K``), and the bisection on ``log beta`` finds the
    crossing. With a non-constant ``b`` (the usual case: ``b`` holds the costs) the
    ESS tends to ``ESS(softmax(b))`` as ``beta -> inf`` and need not be monotone; the
    bisection keeps ``ESS(beta_hi) >= target`` whenever the target is reached at the
    upper end, so it returns a crossing, and otherwise the bracket's upper end
    (``reached = False``): the iLQG term as weak as the bracket allows.

    Args:
      q: the iLQG distances ``[K]`` (at ``beta = 1``; non-finite entries excluded).
      target: ESS as a fraction of the finite samples, in ``(0, 1]``.
      k: the mixing ``k``; where ``k = 0`` nothing depends on ``beta`` and the
        bracket's upper end is returned with ``reached = False``.
      base: the ``beta``-independent log-weight terms ``b [K]`` (default 0).
      bracket: ``(lo, hi)``, absolute bounds of ``beta``.
      iterations: bisection steps on ``log beta`` (static); 40 shrink the default
        27.6-wide log-interval below 3e-11.
      rtol: relative ESS tolerance for ``reached``.

    Returns:
      :class:`BetaInfo`.
    """
    target = check_ess_target(target)
    lo_f, hi_f = check_bracket("beta_bracket", bracket)
    b = jnp.zeros_like(q) if base is None else base
    finite = jnp.isfinite(q) & jnp.isfinite(b)
    n_finite = jnp.sum(finite)
    target_ess = (target * n_finite).astype(q.dtype)
    k = jnp.asarray(k, q.dtype)
    k_on = k > 0
    k_safe = jnp.where(k_on, k, 1.0)
    log_lo0 = jnp.log(jnp.asarray(lo_f, q.dtype))
    log_hi0 = jnp.log(jnp.asarray(hi_f, q.dtype))

    def ess_of(beta):
        w, _ = normalize(beta_log_weights(q, beta, k_safe, b))
        return effective_sample_size(w)

    log_hi = _bisect(ess_of, target_ess, log_lo0, log_hi0, iterations)
    beta = jnp.where(k_on, jnp.exp(log_hi), jnp.exp(log_hi0))
    w_b, _ = normalize(jnp.where(finite, b, -jnp.inf))
    ess = jnp.where(k_on, ess_of(beta), effective_sample_size(w_b))
    on_target = jnp.abs(ess - target_ess) <= rtol * target_ess
    at_lower_end = (ess >= target_ess) & (log_hi <= log_lo0 + 1e-3)
    reached = k_on & (n_finite > 0) & (on_target | at_lower_end)
    return BetaInfo(beta=beta, ess=ess, target_ess=target_ess, reached=reached)
