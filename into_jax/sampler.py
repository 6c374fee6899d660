r"""The KL-control sampler shared by MPPI, InTO and the naive combination.

Samples ``V_i = U_m + eps_i``, ``eps_i ~ N(0, Sigma)`` per time step, rolls them out
(``vmap`` over a ``lax.scan`` of MJX), and averages them with importance weights
for the target ``p(V)^(1-k) c(V)^k exp(-S(V)/lambda)`` (``DESIGN.md``)::

    log w(V) = -(S(V) - min S)/lambda
               - 1/2 sum_t [ (1-k) v_t' Sigma^-1 v_t
                            + k (v_t - u_c,t)' P_c,t (v_t - u_c,t)
                            - (v_t - U_m,t)' Sigma^-1 (v_t - U_m,t) ]

with passive ``p = N(0, Sigma)``, proposal ``q = N(U_m, Sigma)`` and the iLQG
distribution ``c = N(u_c, P_c^-1)``, ``P_c = Quu / beta``. ``w = softmax(log w)``
(log-sum-exp) and ``U_new = sum_i w_i V_i``. With ``k = 0`` this is MPPI's weight
(Williams et al. 2017); terms equal for all samples (``log det``) are dropped.

Beyond the paper's fixed settings (each an option; the defaults are the paper's):

* Conditioning. The cost term is ``-(S - min S)/lambda``, and ``S`` may be given as
  per-step costs ``[K, n]`` (:func:`per_step_costs`), centred step by step
  (:func:`into_jax.weights.cost_differences`), so that a spread float32 cannot hold
  in the totals survives.
* ``temperature="normalized"``: the cost term ``-(S - min S) / (lambda_n (max S - min S))``
  with a dimensionless ``lambda_n``, the form of ETH Zurich's ``sampling_based_control``
  (``mppi/src/core/solver.cpp``, ``Solver::compute_weights``: ``h (S - min) / (max - min)``
  with ``h = 1/lambda_n``); DIAL-MPC (``LeCAR-Lab/dial-mpc``, ``dial_core.py``) divides
  by the standard deviation instead. Multiplying all costs by a constant changes nothing.
* ``beta_rule``: ``"fixed"`` (the paper), ``"ratio"`` (the ``beta`` at which the spread of
  the iLQG term is ``kl_ratio`` times the spread of the cost term, :func:`ratio_beta`)
  or ``"ess"`` (the ``beta`` of an ESS target, :func:`into_jax.temperature.solve_beta`).
* A mixture proposal (defensive importance sampling): a share ``s`` of the samples drawn
  from ``C = N(u_c, beta Quu^-1)`` itself (:func:`sample_mixture`) and every sample
  weighted against ``q_mix = (1-s) q + s C`` (:func:`mixture_correction`).
* :func:`decide`: which kind of sample carried the largest weight, and whether the KL
  and proposal terms moved it off the cheapest sample.
* Plans over spline knots (``knots=``, a :class:`~into_jax.splines.KnotBasis`): the
  noise is drawn per knot and interpolated, ``V = clip(Phi theta)``, and the densities
  are over the knots: ``p``, ``q`` per knot, ``c`` and ``C`` iLQG's restricted to the
  knots' plans, ``N(theta_c, beta G^-1)`` with ``G = Phi' blockdiag(Quu_t) Phi``
  (:func:`prior_log_weights`, :class:`KnotProposal`; ``DESIGN.md``).

Samples are clipped to the control bounds before the rollout, so ``V`` is what the
plant receives, and every density above is evaluated at the clipped ``V``; for
unbounded controls the clip does nothing.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np

from into_jax import small_linalg, splines
from into_jax import temperature as temperature_lib
from into_jax.checks import (
    check_choice,
    check_ess_target,
    check_int,
    check_numbers,
    check_positive,
    is_traced,
)
from into_jax.precision import precise
from into_jax.rollout import rollout_batch
from into_jax.splines import KnotBasis
from into_jax.task import Task
from into_jax.weights import (
    cost_differences,
    effective_sample_size,
    finite_range,
    normalize,
)

TEMPERATURES = ("raw", "normalized")
BETA_RULES = ("fixed", "ratio", "ess")

# What a sample slot holds (:func:`sample_kinds`, :class:`Decision`).
KIND_PREVIOUS = 0  # the zero-noise candidate: the shifted previous plan
KIND_ILQG = 1  # the zero-noise candidate: u_iLQG
KIND_Q = 2  # a noisy sample from q = N(U_m, Sigma)
KIND_C = 3  # a sample from C = N(u_c, beta Quu^-1) (the mixture proposal)
KIND_NAMES = ("previous", "ilqg", "q", "c")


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
    s = check_numbers("noise_sigma", noise_sigma, "a number or an array of numbers")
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


def check_share(value: Any) -> float:
    """The mixture share ``s``: a number in ``[0, 1)``; a traced value passes as is.

    Examples:
      >>> from into_jax.sampler import check_share
      >>> check_share(0.25)
      0.25
      >>> check_share(1.0)
      Traceback (most recent call last):
      ...
      ValueError: share: must be in [0, 1) (the fraction of samples drawn from C), got 1.0
    """
    if is_traced(value):
        return value
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise TypeError(f"share: expected a number in [0, 1), got {value!r}") from err
    if not 0.0 <= v < 1.0:
        raise ValueError(
            f"share: must be in [0, 1) (the fraction of samples drawn from C), got {value!r}"
        )
    return v


def per_step_costs(
    running_costs: jax.Array,
    contact_costs: jax.Array | None = None,
    terminal_cost: jax.Array | None = None,
) -> jax.Array:
    """The terms of ``S`` side by side, ``[K, n]``, for :func:`log_weights` and :func:`weigh`.

    ``running_costs [K, T]``, ``contact_costs [K, T]`` and ``terminal_cost [K]`` (the
    fields of a batched :class:`~into_jax.rollout.Trajectory`) become the columns of
    one array whose row sums are the inference costs ``S``. Each kind of term gets its
    own columns so that a term equal for every sample (e.g. a contact cost of the same
    size on all samples) is centred to exactly 0 and cannot mask the others.
    """
    parts = [jnp.asarray(running_costs)]
    if contact_costs is not None:
        parts.append(jnp.asarray(contact_costs))
    if terminal_cost is not None:
        parts.append(jnp.asarray(terminal_cost)[:, None])
    for a in parts:
        if a.ndim != 2 or a.shape[0] != parts[0].shape[0]:
            raise ValueError(
                f"per_step_costs: expected [K, T] running and contact costs and a [K] "
                f"terminal cost, got shapes {[tuple(x.shape) for x in parts]}"
            )
    return jnp.concatenate(parts, axis=1)


def cost_term(
    D: jax.Array, lambda_: float | jax.Array, temperature: str = "raw"
) -> tuple[jax.Array, jax.Array]:
    """The cost term of the log-weights and the scale it divides by: ``([K], [])``.

    ``D = S - min S`` (:func:`into_jax.weights.cost_differences`). ``"raw"`` (the
    paper): ``-D / lambda``, scale ``lambda``. ``"normalized"``: ``-D / (lambda_n R)``
    with ``R = max D - min D`` over the finite samples and a dimensionless
    ``lambda_n = lambda_``, so the cost term spans ``[-1/lambda_n, 0]`` whatever the
    cost scale; where ``R = 0`` (all costs equal) the scale is ``inf`` and the cost
    term 0.
    """
    check_choice("temperature", temperature, TEMPERATURES)
    lam = jnp.asarray(lambda_, D.dtype)
    if temperature == "raw":
        return -D / lam, lam
    spread = finite_range(D, jnp.isfinite(D))
    scale = jnp.where(spread > 0, lam * spread, jnp.inf)
    return -D / scale, scale


def _coordinates(V: jax.Array, U_m: jax.Array, knots: KnotBasis | None):
    """Where the passive ``p`` and the proposal ``q`` are evaluated: the samples and
    their sampling mean per step, ``(V [K, T, nu], U_m [T, nu])``, or their knots
    ``(Phi^+ V [K, n, nu], Phi^+ U_m [n, nu])`` (``p = N(0, Sigma)`` and ``q = N(theta_m,
    Sigma)`` per knot)."""
    if knots is None:
        return V, U_m
    return splines.project(knots, V), splines.project(knots, U_m)


def _ilqg_deviation(V: jax.Array, u_c: jax.Array, H: jax.Array, knots: KnotBasis | None):
    """``V - u_c`` per step ``[K, T, nu]``; over knots ``Phi (theta - theta_c)`` with
    ``theta = Phi^+ V`` and ``theta_c`` the ``H``-weighted projection of ``u_c``
    (:func:`into_jax.splines.weighted_projection`), so that ``sum_t d_t' H_t d_t`` is
    the quadratic form of ``c`` restricted to the knots' plans (no constant)."""
    if knots is None:
        return V - u_c
    H = jnp.broadcast_to(H, (*u_c.shape, u_c.shape[-1]))
    theta_c = splines.weighted_projection(knots, u_c, H).theta
    return splines.interpolate(knots, splines.project(knots, V) - theta_c)


def _gaussian_terms(x, mean, noise_precision, k, dev, precision_c) -> jax.Array:
    """``-1/2 [(1-k) x' Sigma^-1 x + k d' P_c d - (x - mean)' Sigma^-1 (x - mean)]``
    summed over steps (or knots) and controls: ``[K]``; no iLQG term where ``dev`` is
    ``None``."""
    passive = _quadratic(x, noise_precision)
    proposal = _quadratic(x - mean, noise_precision)
    ilqg_term = jnp.zeros_like(passive) if dev is None else _quadratic(dev, precision_c)
    return -0.5 * ((1.0 - k) * passive + k * ilqg_term - proposal)


def prior_log_weights(
    V: jax.Array,
    U_m: jax.Array,
    noise_precision: jax.Array,
    k: float | jax.Array = 0.0,
    u_c: jax.Array | None = None,
    precision_c: jax.Array | None = None,
    *,
    knots: KnotBasis | None = None,
) -> jax.Array:
    """The Gaussian part of :func:`log_weights`: everything but the cost term::

        g(V) = -1/2 sum_t [ (1-k) v_t' Sigma^-1 v_t + k (v_t - u_c,t)' P_c,t (v_t - u_c,t)
                           - (v_t - U_m,t)' Sigma^-1 (v_t - U_m,t) ]

    i.e. ``(1-k) log p(V) + k log c(V) - log q(V)`` up to a constant. Shapes as in
    :func:`log_weights`; returns ``[K]``.

    ``knots`` (samples drawn over spline knots, :mod:`into_jax.splines`): ``p`` and
    ``q`` are ``N(0, Sigma)`` and ``N(theta_m, Sigma)`` per knot at the samples' knots
    ``theta = Phi^+ V`` (``theta_m = Phi^+ U_m``), and ``c`` is iLQG's restricted to the
    knots' plans, ``N(theta_c, G^-1)`` with ``G = Phi' blockdiag(P_c,t) Phi`` and
    ``theta_c`` the ``P_c``-weighted projection of ``u_c`` (``docs/DESIGN.md``, "Plans
    over spline knots")::

        g(theta) = -1/2 [ (1-k) sum_j theta_j' Sigma^-1 theta_j
                          + k sum_t (Phi (theta - theta_c))_t' P_c,t (Phi (theta - theta_c))_t
                          - sum_j (theta_j - theta_m,j)' Sigma^-1 (theta_j - theta_m,j) ]
    """
    x, mean = _coordinates(V, U_m, knots)
    dev = None if u_c is None else _ilqg_deviation(V, u_c, precision_c, knots)
    return _gaussian_terms(x, mean, noise_precision, k, dev, precision_c)


def ilqg_distance(
    V: jax.Array, u_c: jax.Array, hessian_c: jax.Array, *, knots: KnotBasis | None = None
) -> jax.Array:
    """``q_i = sum_t (v_t - u_c,t)' Quu_t (v_t - u_c,t)``: ``[K]``.

    ``hessian_c``: ``Quu_t`` at ``beta = 1``, ``[T, nu, nu]`` (or one ``[nu, nu]``). The
    iLQG term of the log-weights is ``-k q_i / (2 beta)``. Over ``knots``: ``v - u_c``
    is ``Phi (theta - theta_c)`` (:func:`prior_log_weights`).
    """
    return _quadratic(_ilqg_deviation(V, u_c, hessian_c, knots), hessian_c)


# The mixture proposal -----------------------------------------------------------------


class ILQGProposal(NamedTuple):
    """``C = N(u_c, beta Quu_t^-1)`` per time step, factorised.

    Attributes:
      mean: ``u_c`` ``[T, nu]``, or one mean per sample ``[K, T, nu]`` (the samples of
        iLQG's feedback policy: its mean along each sample's own states).
      chol: lower Cholesky factors ``L_t`` of ``Quu_t`` (at ``beta = 1``) with
        ``Quu_t = L_t L_t'``: ``[T, nu, nu]``; the identity where ``valid`` is false.
      beta: the scale of the covariance ``beta Quu^-1``: ``[]``.
      valid: every ``Quu_t`` is positive definite and ``u_c``, ``beta`` are finite,
        ``beta > 0``: ``[]``. Where false, the mixture falls back to ``s = 0``.
    """

    mean: jax.Array
    chol: jax.Array
    beta: jax.Array
    valid: jax.Array


def ilqg_proposal(u_c: jax.Array, hessian_c: jax.Array, beta: float | jax.Array) -> ILQGProposal:
    """:class:`ILQGProposal` of ``u_c [T, nu]``, ``Quu [T, nu, nu]`` (at ``beta = 1``), ``beta``.

    The factorisation is :func:`into_jax.small_linalg.cholesky` (unrolled for
    ``nu <= 4``); a step whose ``Quu_t`` is not positive definite makes the whole
    proposal invalid (C is a distribution over the whole plan).
    """
    chex.assert_rank(u_c, 2)
    chex.assert_shape(hessian_c, (*u_c.shape, u_c.shape[-1]))
    L = small_linalg.cholesky(hessian_c)
    b = jnp.asarray(beta, u_c.dtype)
    valid = jnp.all(jnp.isfinite(L)) & jnp.all(jnp.isfinite(u_c)) & jnp.isfinite(b) & (b > 0)
    eye = jnp.broadcast_to(jnp.eye(u_c.shape[-1], dtype=u_c.dtype), L.shape)
    return ILQGProposal(
        mean=u_c,
        chol=jnp.where(valid, L, eye),
        beta=jnp.where(valid, b, jnp.ones_like(b)),
        valid=valid,
    )


class KnotProposal(NamedTuple):
    """iLQG's ``C`` restricted to the plans of spline knots: ``N(theta_c, beta G^-1)``.

    ``G = Phi' blockdiag(Quu_t) Phi`` over the flattened knots (at ``beta = 1``,
    :func:`into_jax.splines.knot_precision`) and ``theta_c`` the ``Quu``-weighted
    projection of ``u_c`` (:func:`into_jax.splines.weighted_projection`): the density
    ``C(Phi theta)`` of the per-step ``C``, normalised over ``theta``
    (``docs/DESIGN.md``, "Plans over spline knots").

    Attributes:
      mean: ``theta_c`` ``[n, nu]``.
      chol: the lower Cholesky factor of ``G`` ``[n nu, n nu]`` (row-major knots: knot
        ``j``, control ``a`` at ``j nu + a``); the identity where ``valid`` is false.
      beta: the scale of the covariance ``beta G^-1``: ``[]``.
      valid: every ``Quu_t`` and ``G`` are positive definite, ``u_c`` and ``beta`` finite,
        ``beta > 0``: ``[]``. Where false, the mixture falls back to ``s = 0``.
    """

    mean: jax.Array
    chol: jax.Array
    beta: jax.Array
    valid: jax.Array


def knot_proposal(
    knots: KnotBasis, u_c: jax.Array, hessian_c: jax.Array, beta: float | jax.Array
) -> KnotProposal:
    """:class:`KnotProposal` of ``u_c [T, nu]``, ``Quu [T, nu, nu]`` (at ``beta = 1``),
    ``beta`` over the ``knots``.

    Valid only where every ``Quu_t`` is positive definite, as the per-step ``C``
    (:func:`ilqg_proposal`): ``C`` is iLQG's distribution over the whole plan.
    """
    chex.assert_rank(u_c, 2)
    chex.assert_shape(hessian_c, (*u_c.shape, u_c.shape[-1]))
    proj = splines.weighted_projection(knots, u_c, hessian_c)
    b = jnp.asarray(beta, u_c.dtype)
    per_step = jnp.all(jnp.isfinite(small_linalg.cholesky(hessian_c)))
    valid = proj.valid & per_step & jnp.all(jnp.isfinite(u_c)) & jnp.isfinite(b) & (b > 0)
    eye = jnp.eye(proj.chol.shape[-1], dtype=u_c.dtype)
    return KnotProposal(
        mean=proj.theta,
        chol=jnp.where(valid, proj.chol, eye),
        beta=jnp.where(valid, b, jnp.ones_like(b)),
        valid=valid,
    )


def _check_proposal_knots(proposal: Any, knots: KnotBasis | None) -> None:
    """A :class:`KnotProposal` goes with ``knots``, an :class:`ILQGProposal` without."""
    if isinstance(proposal, KnotProposal) and knots is None:
        raise ValueError("proposal: a KnotProposal is a density over knots; pass its knots=")
    if knots is not None and not isinstance(proposal, KnotProposal):
        raise ValueError(
            "proposal: with knots the proposal C must be over the knots (knot_proposal), "
            f"got {type(proposal).__name__}"
        )


def _solve_lower_transposed(L: jax.Array, z: jax.Array) -> jax.Array:
    """``x_t = L_t^-T z_t`` for ``L: [T, n, n]`` (lower) and ``z: [K, T, n]``.

    Back substitution on ``L_t' x_t = z_t``, written out for static ``n <= UNROLL_MAX``
    (elementwise ops only, as :mod:`into_jax.small_linalg`); the library beyond.
    """
    n = L.shape[-1]
    if n > small_linalg.UNROLL_MAX:
        solve = jax.vmap(
            lambda Lt, zt: jax.scipy.linalg.solve_triangular(Lt, zt.T, lower=True, trans="T").T,
            in_axes=(0, 1),
            out_axes=1,
        )
        return solve(L, z)
    x = [None] * n
    for i in reversed(range(n)):
        acc = z[..., i]
        for j in range(i + 1, n):
            acc = acc - L[:, j, i] * x[j]
        x[i] = acc / L[:, i, i]
    return jnp.stack(x, axis=-1)


def ilqg_noise(key: jax.Array, chol: jax.Array, beta: jax.Array, num_samples: int) -> jax.Array:
    """``sqrt(beta) L_t^-T z``, ``z ~ N(0, I)``: ``[num_samples, T, nu]`` of
    ``N(0, beta Quu_t^-1)`` per step, for ``chol = L [T, nu, nu]`` with ``Quu_t = L_t L_t'``
    (``Cov(L_t^-T z) = (L_t L_t')^-1``)."""
    z = jax.random.normal(key, (num_samples, *chol.shape[:-1]), chol.dtype)
    x = _solve_lower_transposed(chol, z)
    return jnp.sqrt(jnp.asarray(beta, z.dtype)) * x


def sample_ilqg(
    key: jax.Array,
    proposal: ILQGProposal | KnotProposal,
    num_samples: int,
    *,
    knots: KnotBasis | None = None,
) -> jax.Array:
    """``V = u_c + sqrt(beta) L_t^-T z``, ``z ~ N(0, I)``: ``[num_samples, T, nu]``, unclipped.

    Each step is ``N(u_c,t, beta Quu_t^-1)`` (:func:`ilqg_noise`): narrow where iLQG is
    confident. Where the proposal is invalid the draws are meaningless (identity
    factors); :func:`sample_mixture` replaces them by draws from ``q``.

    Over ``knots`` (a :class:`KnotProposal`): ``theta = theta_c + sqrt(beta) L^-T z``
    with ``z ~ N(0, I) [n nu]`` and ``G = L L'``, and ``V = Phi theta``.
    """
    _check_proposal_knots(proposal, knots)
    if knots is None:
        chol = proposal.chol.astype(proposal.mean.dtype)
        return proposal.mean + ilqg_noise(key, chol, proposal.beta, num_samples)
    theta_c = proposal.mean
    L = proposal.chol.astype(theta_c.dtype)
    z = jax.random.normal(key, (num_samples, L.shape[0]), theta_c.dtype)
    x = jax.scipy.linalg.solve_triangular(L, z.T, lower=True, trans="T").T  # L' x = z
    theta = theta_c + jnp.sqrt(jnp.asarray(proposal.beta, z.dtype)) * x.reshape(
        num_samples, *theta_c.shape
    )
    return splines.interpolate(knots, theta)


def split_mixture(num_noisy: int, share: float) -> tuple[int, int, float]:
    """``(num_q, num_c, s)``: how many of ``num_noisy`` random samples come from q and C.

    ``num_c = floor(share * num_noisy)`` (so at least one sample comes from ``q`` for
    any ``share < 1``), and ``s = num_c / num_noisy`` is the share the weights must use
    (the balance heuristic weighs each component by the fraction of the draws it made).

    Examples:
      >>> from into_jax.sampler import split_mixture
      >>> split_mixture(48, 0.25)
      (36, 12, 0.25)
      >>> split_mixture(10, 0.29)
      (8, 2, 0.2)
    """
    num_noisy = check_int("num_noisy", num_noisy)
    share = check_share(share)
    if is_traced(share):
        raise TypeError("share: the split into sample counts needs a concrete share")
    num_c = min(int(math.floor(share * num_noisy + 1e-9)), num_noisy - 1)
    return num_noisy - num_c, num_c, num_c / num_noisy


def sample_mixture(
    key: jax.Array,
    U_m: jax.Array,
    noise: Noise,
    proposal: ILQGProposal | KnotProposal,
    num_q: int,
    num_c: int,
    task: Task | None = None,
    *,
    knots: KnotBasis | None = None,
) -> tuple[jax.Array, jax.Array]:
    """``num_q`` samples from ``q = N(U_m, Sigma)``, then ``num_c`` from ``C``: ``[n, T, nu]``.

    The ``q`` draws use ``key`` exactly as :func:`sample_controls` does (so ``num_c = 0``
    gives its samples), the ``C`` draws ``fold_in(key, 1)``. Where ``proposal.valid`` is
    false the ``C`` slots are drawn from ``q`` too, and the returned flag (``[]``:
    some sample came from ``C``) is false: weigh them with ``share = 0`` (what
    :func:`mixture_correction` does with the same ``proposal``). ``task``: clip to its
    control bounds (the densities are then evaluated at the clipped ``V``). ``knots``:
    both components draw knots (``q`` around ``Phi^+ U_m``, ``C`` a
    :class:`KnotProposal`), and the samples are their plans ``Phi theta``.
    """
    num_q = check_int("num_q", num_q)
    num_c = check_int("num_c", num_c, minimum=0)
    _check_proposal_knots(proposal, knots)

    def from_q(k, n):
        if knots is None:
            z = jax.random.normal(k, (n, *U_m.shape), U_m.dtype)
            return U_m + z @ noise.chol.astype(U_m.dtype).T
        return _knot_draws(k, U_m, noise, n, knots)

    V = from_q(key, num_q)
    used = jnp.zeros((), bool)
    if num_c > 0:
        key_c = jax.random.fold_in(key, 1)
        from_c = sample_ilqg(key_c, proposal, num_c, knots=knots).astype(U_m.dtype)
        V = jnp.concatenate([V, jnp.where(proposal.valid, from_c, from_q(key_c, num_c))])
        used = jnp.asarray(proposal.valid, bool)
    return (V if task is None else task.clip_controls(V)), used


def log_density_ratio(
    V: jax.Array,
    U_m: jax.Array,
    noise_precision: jax.Array,
    proposal: ILQGProposal | KnotProposal,
    *,
    knots: KnotBasis | None = None,
) -> jax.Array:
    """``log C(V) - log q(V)``, normalising constants included: ``[K]``::

        log C(V) - log q(V) = -1/2 sum_t (v_t - u_c,t)' (Quu_t / beta) (v_t - u_c,t)
                              + 1/2 sum_t log det(Quu_t / beta)
                              + 1/2 sum_t (v_t - U_m,t)' Sigma^-1 (v_t - U_m,t)
                              - T/2 log det(Sigma^-1)

    (the ``(2 pi)^(-T nu / 2)`` of both cancel). ``noise_precision``: ``Sigma^-1 [nu, nu]``.

    Over ``knots`` (a :class:`KnotProposal`), at the samples' knots ``theta = Phi^+ V``::

        log C(theta) - log q(theta) = -1/2 (theta - theta_c)' (G / beta) (theta - theta_c)
                                      + 1/2 log det(G / beta)
                                      + 1/2 sum_j (theta_j - theta_m,j)' Sigma^-1 (...)
                                      - n/2 log det(Sigma^-1)
    """
    _check_proposal_knots(proposal, knots)
    P = noise_precision.astype(V.dtype)
    logdet_p = 2.0 * jnp.sum(jnp.log(jnp.diagonal(small_linalg.cholesky(P))))
    L = proposal.chol.astype(V.dtype)
    beta = proposal.beta.astype(V.dtype)
    diag = jnp.diagonal(L, axis1=-2, axis2=-1)
    logdet_c = 2.0 * jnp.sum(jnp.log(diag)) - diag.size * jnp.log(beta)
    if knots is None:
        T = V.shape[-2]
        y = jnp.einsum("tji,ktj->kti", L, V - proposal.mean)  # L_t' (v_t - u_c,t)
        quad_c = jnp.sum(y**2, axis=(1, 2)) / beta
        quad_q = _quadratic(V - U_m, P)
        return -0.5 * quad_c + 0.5 * logdet_c + 0.5 * quad_q - 0.5 * T * logdet_p
    theta, theta_m = _coordinates(V, U_m, knots)
    n = theta.shape[-2]
    d = (theta - proposal.mean).reshape(theta.shape[0], -1)
    quad_c = jnp.sum((d @ L) ** 2, axis=-1) / beta  # |L' d|^2
    quad_q = _quadratic(theta - theta_m, P)
    return -0.5 * quad_c + 0.5 * logdet_c + 0.5 * quad_q - 0.5 * n * logdet_p


def mixture_correction(
    V: jax.Array,
    U_m: jax.Array,
    noise_precision: jax.Array,
    proposal: ILQGProposal | KnotProposal,
    share: float | jax.Array,
    *,
    knots: KnotBasis | None = None,
) -> jax.Array:
    """``log q(V) - log q_mix(V)`` with ``q_mix = (1-s) q + s C``: ``[K]``.

    Added to the Gaussian terms of the weights (which hold ``-log q``), it turns
    them into ``(1-k) log p + k log c - log q_mix``::

        log q - log q_mix = -log((1-s) + s C/q) = -logaddexp(log(1-s), log s + log C - log q)

    evaluated for every sample, whichever component drew it: the deterministic
    mixture, or balance heuristic (Veach and Guibas 1995; Veach 1997, ch. 9; Owen and
    Zhou 2000, "Safe and effective importance sampling", after Hesterberg's defensive
    mixtures, 1995).
    Since ``q_mix >= (1-s) q``, the weights are at most ``1/(1-s)`` times those
    without ``C``: samples from ``q`` keep the estimate safe where ``C`` is wrong.
    Exactly 0 where ``s = 0`` or ``proposal.valid`` is false. ``knots``: densities over
    the knots (:func:`log_density_ratio`).
    """
    share = check_share(share)
    s = jnp.where(proposal.valid, jnp.asarray(share, V.dtype), 0.0)
    on = s > 0
    s_safe = jnp.where(on, s, 0.5)
    r = log_density_ratio(V, U_m, noise_precision, proposal, knots=knots)
    corr = -jnp.logaddexp(jnp.log1p(-s_safe), jnp.log(s_safe) + r)
    return jnp.where(on, corr, jnp.zeros_like(corr))


def log_weights(
    S: jax.Array,
    V: jax.Array,
    U_m: jax.Array,
    noise_precision: jax.Array,
    lambda_: float | jax.Array,
    k: float | jax.Array = 0.0,
    u_c: jax.Array | None = None,
    precision_c: jax.Array | None = None,
    *,
    temperature: str = "raw",
    proposal: ILQGProposal | KnotProposal | None = None,
    share: float | jax.Array = 0.0,
    knots: KnotBasis | None = None,
) -> jax.Array:
    """Unnormalised log importance weights of ``DESIGN.md``: cost term ``+ g(V)``.

    Args:
      S: inference costs ``[K]``, or their per-step terms ``[K, n]`` (row sums ``S``;
        :func:`per_step_costs`), which keep differences that float32 totals round away.
      V: samples ``[K, T, nu]``.
      U_m: the sampling mean ``[T, nu]``.
      noise_precision: ``Sigma^-1``: ``[nu, nu]``.
      lambda_: temperature > 0 (dimensionless ``lambda_n`` for ``"normalized"``).
      k: mixing in [0, 1] between the passive and the iLQG distribution.
      u_c: iLQG controls ``[T, nu]`` (needed when ``k != 0``).
      precision_c: ``Sigma_c,t^-1 = Quu_t / beta``: ``[T, nu, nu]``.
      temperature: ``"raw"`` (``-(S - min S)/lambda``, the paper) or ``"normalized"``
        (:func:`cost_term`).
      proposal, share: the mixture proposal ``q_mix = (1-s) q + s C``
        (:func:`mixture_correction`); ``share = 0`` (default): ``q`` alone.
      knots: the samples were drawn over these spline knots
        (:class:`~into_jax.splines.KnotBasis`; ``V`` their plans, ``U_m`` the sampling
        mean's): the densities are over the knots (:func:`prior_log_weights`; a
        ``proposal`` is then a :class:`KnotProposal`). ``None``: per step.

    Returns:
      ``log w: [K]`` (up to a constant common to all samples); ``g(V)`` is
      :func:`prior_log_weights` (plus :func:`mixture_correction` with a proposal).
    """
    term, _ = cost_term(cost_differences(S), lambda_, temperature)
    g = prior_log_weights(V, U_m, noise_precision, k, u_c, precision_c, knots=knots)
    if proposal is not None:
        g = g + mixture_correction(V, U_m, noise_precision, proposal, share, knots=knots)
    elif not is_traced(share) and check_share(share) > 0:
        raise ValueError("share: a share > 0 needs the proposal C (ilqg_proposal)")
    return term + g


def _knot_draws(key, U_m: jax.Array, noise: Noise, num_samples: int, knots: KnotBasis):
    """``Phi (theta_m + z L')``, ``z ~ N(0, I) [K, n, nu]``, ``theta_m = Phi^+ U_m``: unclipped."""
    theta_m = splines.project(knots, U_m)
    z = jax.random.normal(key, (num_samples, *theta_m.shape), U_m.dtype)
    return splines.interpolate(knots, theta_m + z @ noise.chol.astype(U_m.dtype).T)


def sample_controls(
    key: jax.Array,
    U_m: jax.Array,
    noise: Noise,
    num_samples: int,
    task: Task,
    *,
    knots: KnotBasis | None = None,
) -> jax.Array:
    """``V = clip(U_m + L z)``, ``z ~ N(0, I)``: ``[K, T, nu]``.

    ``knots``: the noise is drawn per knot and interpolated, ``V = clip(Phi (theta_m +
    z L'))`` with ``theta_m = Phi^+ U_m`` and ``z [K, n, nu]`` (the first ``n`` draws of
    ``K`` are a draw of ``n``, as per step).
    """
    if knots is not None:
        return task.clip_controls(_knot_draws(key, U_m, noise, num_samples, knots))
    z = jax.random.normal(key, (num_samples, *U_m.shape), U_m.dtype)
    return task.clip_controls(U_m + z @ noise.chol.astype(U_m.dtype).T)


# beta tied to the spreads -------------------------------------------------------------


def ratio_beta(
    cost_term: jax.Array,
    q: jax.Array,
    k: float | jax.Array,
    *,
    kl_ratio: float | jax.Array = 1.0,
    beta: float | jax.Array = 1.0,
    bracket: tuple[float, float] = (1e-6, 1e6),
    finite: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """The ``beta`` at which the iLQG term's spread is ``kl_ratio`` times the cost term's.

    The iLQG term is ``h_i = -k q_i / (2 beta)`` (``q``: :func:`ilqg_distance`), so
    ``spread(h) = k spread(q) / (2 beta)`` and ``spread(h) = r spread(cost term)`` gives::

        beta = k spread(q) / (2 r spread(cost term))

    spreads being ``max - min`` over the finite samples. The result is clamped to
    ``bracket`` (``spread(cost term) = 0`` gives its upper end). Where it is undefined
    (``k = 0``, or all samples equally far from ``u_c``: no ``beta`` changes the
    weights) ``beta`` is returned as given.

    Args:
      cost_term: the cost term of the log-weights ``[K]`` (:func:`cost_term`).
      q: iLQG distances ``[K]``.
      k: the mixing.
      kl_ratio: ``r > 0``, dimensionless.
      beta: the fixed ``beta`` used where the rule is undefined.
      bracket: ``(lo, hi)``, absolute bounds of ``beta``.
      finite: the samples to take spreads over (default: finite ``cost_term`` and ``q``).

    Returns:
      ``(beta [], defined [])``.
    """
    lo, hi = temperature_lib.check_bracket("beta_bracket", bracket)
    kl_ratio = check_positive("kl_ratio", kl_ratio)
    if finite is None:
        finite = jnp.isfinite(cost_term) & jnp.isfinite(q)
    dtype = q.dtype
    num = jnp.asarray(k, dtype) * finite_range(q, finite)
    den = 2.0 * jnp.asarray(kl_ratio, dtype) * finite_range(cost_term, finite)
    defined = (num > 0) & jnp.isfinite(num)
    raw = jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), hi)
    chosen = jnp.clip(raw, lo, hi)
    return jnp.where(defined, chosen, jnp.asarray(beta, dtype)), defined


# Diagnostics --------------------------------------------------------------------------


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


def diagnose(S: jax.Array, prior: jax.Array, lambda_: jax.Array, w: jax.Array):
    """:class:`WeightDiagnostics` of costs ``S [K]``, Gaussian terms ``prior [K]``
    and normalised weights ``w [K]`` at temperature ``lambda_``."""
    finite = jnp.isfinite(S) & jnp.isfinite(prior)
    cheapest = jnp.argmin(jnp.where(finite, S, jnp.inf))
    return WeightDiagnostics(
        greedy=jnp.argmax(w) == cheapest,
        cost_range=finite_range(S, finite) / lambda_,
        prior_range=finite_range(prior, finite),
        max_weight=jnp.max(w),
    )


def sample_kinds(
    num_samples: int,
    *,
    candidates: bool | jax.Array = False,
    ilqg_candidate: bool | jax.Array = False,
    num_from_c: int = 0,
) -> jax.Array:
    """The kind of every sample slot, ``int32 [K]`` (codes ``KIND_*``), in the controller's order.

    Slot 0 holds the previous-plan candidate (``KIND_PREVIOUS``) where ``candidates``,
    slot 1 the ``u_iLQG`` candidate (``KIND_ILQG``) where ``candidates`` and
    ``ilqg_candidate``, the last ``num_from_c`` slots samples from ``C`` (``KIND_C``),
    every other slot a noisy sample from ``q`` (``KIND_Q``). ``candidates`` and
    ``ilqg_candidate`` may be traced booleans (the slots are then ``q`` samples where
    they are false, as in the controller); ``num_from_c`` is static.

    Examples:
      >>> from into_jax.sampler import sample_kinds
      >>> sample_kinds(6, candidates=True, ilqg_candidate=True, num_from_c=2).tolist()
      [0, 1, 2, 2, 3, 3]
    """
    num_samples = check_int("num_samples", num_samples)
    num_from_c = check_int("num_from_c", num_from_c, minimum=0)
    slots = 0 if candidates is False else 1 + (ilqg_candidate is not False)
    if num_samples - num_from_c - slots < 1:
        raise ValueError(
            f"num_from_c: at most {num_samples - slots - 1} of {num_samples} samples may "
            f"come from C beside {slots} candidate slots (one q sample must remain), "
            f"got {num_from_c}"
        )
    kinds = np.full(num_samples, KIND_Q, np.int32)
    if num_from_c:
        kinds[num_samples - num_from_c :] = KIND_C
    kinds = jnp.asarray(kinds)
    if slots:
        on = jnp.asarray(candidates, bool)
        kinds = kinds.at[0].set(jnp.where(on, KIND_PREVIOUS, KIND_Q))
        if slots == 2:
            both = on & jnp.asarray(ilqg_candidate, bool)
            kinds = kinds.at[1].set(jnp.where(both, KIND_ILQG, KIND_Q))
    return kinds


class Decision(NamedTuple):
    """Who decided one sampler step (:func:`decide`); every field is a scalar.

    Attributes:
      winner: index of the heaviest sample (``argmax w``).
      winner_kind: its kind: ``KIND_PREVIOUS`` (0), ``KIND_ILQG`` (1), ``KIND_Q`` (2)
        or ``KIND_C`` (3).
      cheapest: index of the cheapest finite sample (``argmin S``).
      pick_changed: the KL and proposal terms moved the pick off the cheapest
        sample: ``S[winner] > min S`` (a tie in ``S`` counts as unchanged).
      ess: ``1 / sum w^2``.
      kl_share: the share of the log-weight spread that comes from the Gaussian terms
        ``g`` (KL to ``p`` and ``c``, minus the proposal):
        ``spread(g) / (spread(cost term) + spread(g))``, in ``[0, 1]``.
      ilqg_share: the same for the iLQG term ``h = -k q / (2 beta)`` alone:
        ``spread(h) / (spread(cost term) + spread(h))``.

    Spreads are ``max - min`` over the samples with a finite log-weight. Why that
    definition: only differences between samples move the weights, and the log-ratio
    of any two weights is ``(c_i - c_j) + (g_i - g_j)`` with ``|c_i - c_j| <= spread(c)``
    and ``|g_i - g_j| <= spread(g)``; so the two spreads are how far each term can
    move any weight ratio. The share is 0 exactly when ``g`` cannot change any ratio
    (the pick is the cost's), 1 when the costs cannot, and it ignores constants and
    needs no reference sample. ``0/0`` (one finite sample, or nothing varies) is 0.
    """

    winner: jax.Array
    winner_kind: jax.Array
    cheapest: jax.Array
    pick_changed: jax.Array
    ess: jax.Array
    kl_share: jax.Array
    ilqg_share: jax.Array


def _share(part: jax.Array, whole: jax.Array) -> jax.Array:
    return jnp.where(whole > 0, part / jnp.where(whole > 0, whole, 1.0), jnp.zeros_like(whole))


def decide(
    weights: jax.Array,
    costs: jax.Array,
    cost_term: jax.Array,
    prior: jax.Array,
    ilqg_term: jax.Array | None = None,
    kinds: jax.Array | None = None,
) -> Decision:
    """:class:`Decision` of one step: who carried the largest weight, and why.

    Pure and ``vmap``-able over steps. Args (all ``[K]``):
      weights: the normalised weights.
      costs: ``S``, or ``S - min S`` (only their order is used).
      cost_term: the cost term of the log-weights (``-(S - min S)/lambda``).
      prior: the Gaussian and proposal terms ``g`` (log-weights ``= cost_term + prior``).
      ilqg_term: the iLQG part of ``g``, ``-k q / (2 beta)`` (default 0).
      kinds: ``int32`` kinds of the slots (:func:`sample_kinds`; default all ``KIND_Q``).
    """
    K = weights.shape[0]
    for name, a in (("costs", costs), ("cost_term", cost_term), ("prior", prior)):
        chex.assert_shape(a, (K,), custom_message=name)
    h = jnp.zeros_like(prior) if ilqg_term is None else ilqg_term
    kinds = jnp.full((K,), KIND_Q, jnp.int32) if kinds is None else jnp.asarray(kinds, jnp.int32)
    chex.assert_shape([h, kinds], (K,))
    finite = jnp.isfinite(cost_term) & jnp.isfinite(prior) & jnp.isfinite(costs)
    winner = jnp.argmax(weights).astype(jnp.int32)
    cheapest = jnp.argmin(jnp.where(finite, costs, jnp.inf)).astype(jnp.int32)
    sc = finite_range(cost_term, finite)
    sg = finite_range(prior, finite)
    sh = finite_range(h, finite & jnp.isfinite(h))
    return Decision(
        winner=winner,
        winner_kind=kinds[winner],
        cheapest=cheapest,
        pick_changed=jnp.any(finite) & (costs[winner] > costs[cheapest]),
        ess=effective_sample_size(weights),
        kl_share=_share(sg, sc + sg),
        ilqg_share=_share(sh, sc + sh),
    )


def one_hot_mean(w: jax.Array, V: jax.Array) -> jax.Array:
    """The weighted mean ``sum_i w_i V_i`` of ``V [K, T, nu]`` by ``w [K]``: ``[T, nu]``;
    the heaviest sample itself where its weight is within two float epsilons of 1.

    One-hot to the float's precision: the mean then differs from ``V_j`` by at most
    ``2 eps max_i |V_i - V_j|``, the rounding of the sum itself, but the sum of the
    others' tiny products still moves ``V_j``'s exact zeros (a shifted plan's last
    control). Taking ``V_j`` makes the plan a rolled-out sample bit for bit, so its
    trajectory is known (:attr:`into_jax.controller.Prediction`, ``reuse_nominal``).

    Examples:
      >>> import jax.numpy as jnp
      >>> from into_jax.sampler import one_hot_mean
      >>> V = jnp.array([[[0.0]], [[1.0]]])
      >>> float(one_hot_mean(jnp.array([1.0, 1e-30]), V)[0, 0])
      0.0
      >>> float(one_hot_mean(jnp.array([0.75, 0.25]), V)[0, 0])
      0.25
    """
    mean = jnp.einsum("k,ktu->tu", w, V)
    j = jnp.argmax(w)
    eps = jnp.finfo(V.dtype).eps
    return jnp.where(w[j] >= 1 - 2 * eps, V[j], mean)


class SampleStep(NamedTuple):
    """One sampler update.

    Attributes:
      U: the weighted mean ``sum_i w_i V_i``: ``[T, nu]`` (:func:`one_hot_mean`).
      V: samples ``[K, T, nu]``. costs: inference costs ``S(V_i)``: ``[K]`` (the row
        sums where per-step costs were given).
      log_weights, weights: ``[K]``. ess: effective sample size.
      valid: some sample had a finite weight and ``U`` is finite.
      lambda_: the temperature used (fixed, or chosen by :mod:`into_jax.temperature`;
        the dimensionless ``lambda_n`` under ``temperature="normalized"``).
      num_excluded: samples with a non-finite log-weight (zero weight).
      diagnostics: :class:`WeightDiagnostics` (greedy? cost vs Gaussian terms).
      beta: the ``beta`` of the iLQG term (the rule's choice, or the one given; 0
        where the caller passed ``precision_c`` with ``beta`` folded in, or no iLQG term).
      beta_reached: the beta rule met its goal (``"ess"``: the ESS target within
        tolerance; ``"ratio"``: the rule was defined; ``"fixed"``: true).
      mixture_used: the weights used the mixture proposal (``share > 0`` and a
        valid ``C``).
      decision: :class:`Decision` (who carried the largest weight, and why).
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
    beta: jax.Array | None = None
    beta_reached: jax.Array | None = None
    mixture_used: jax.Array | None = None
    decision: Decision | None = None


@precise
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
    *,
    temperature: str = "raw",
    hessian_c: jax.Array | None = None,
    beta: float | jax.Array | None = None,
    beta_rule: str = "fixed",
    kl_ratio: float | jax.Array = 1.0,
    beta_ess_target: float | jax.Array | None = None,
    beta_bracket: tuple[float, float] = (1e-6, 1e6),
    proposal: ILQGProposal | KnotProposal | None = None,
    share: float | jax.Array = 0.0,
    kinds: jax.Array | None = None,
    knots: KnotBasis | None = None,
) -> SampleStep:
    """Weights rolled-out samples by :func:`log_weights` and averages them.

    With ``ess_target`` set, ``lambda_`` is ignored and chosen per call by
    :func:`into_jax.temperature.solve_temperature` so that the ESS of these same
    weights is ``ess_target`` times the number of finite samples.

    Shapes (checked with ``chex``: an ``AssertionError`` is a caller's bug): ``S: [K]``
    or per-step ``[K, n]`` (:func:`per_step_costs`), ``V: [K, T, nu]``, ``U_m: [T, nu]``.

    The iLQG term comes either as ``precision_c = Quu / beta`` (``beta`` folded in), or
    as ``hessian_c = Quu`` (at ``beta = 1``, ``[T, nu, nu]``) with ``beta``; the beta
    rules need the latter:

    * ``beta_rule="fixed"`` (default, the paper): ``beta`` as given.
    * ``"ratio"``: per call, :func:`ratio_beta` with ``kl_ratio`` (``beta`` where the
      rule is undefined).
    * ``"ess"``: per call, :func:`into_jax.temperature.solve_beta` for
      ``beta_ess_target`` (``beta`` where ``k = 0``).

    Both are clamped to ``beta_bracket`` and need a fixed ``lambda_``
    (``ess_target=None``): the ESS-targeted ``lambda`` and beta would chase one target.
    ``temperature``, ``proposal``, ``share`` and ``knots`` are as in
    :func:`log_weights`; ``kinds`` (:func:`sample_kinds`) labels the slots for
    :attr:`SampleStep.decision`. The
    string options are static; ``lambda_``, ``k``, ``beta``, ``kl_ratio`` and
    ``share`` may be traced.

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

      The same weights at a cost scale of ``1e10`` in float32, from per-step costs
      (the totals ``1e10`` and ``1e10 + log 3`` are one float32 number):

      >>> steps = jnp.array([[5e9, 5e9, 0.0], [5e9, 5e9, jnp.log(3.0)]], jnp.float32)
      >>> step = weigh(steps, V, jnp.zeros((1, 1)), make_noise(1.0, 1), lambda_=1.0)
      >>> [round(float(w), 4) for w in step.weights]
      [0.75, 0.25]
    """
    chex.assert_rank(V, 3)
    chex.assert_rank(S, {1, 2})
    chex.assert_axis_dimension(S, 0, V.shape[0])
    chex.assert_shape(U_m, V.shape[1:])
    check_choice("temperature", temperature, TEMPERATURES)
    check_choice("beta_rule", beta_rule, BETA_RULES)
    if precision_c is not None and hessian_c is not None:
        raise ValueError("precision_c: pass precision_c (Quu / beta) or hessian_c with beta")
    if hessian_c is not None:
        if beta is None:
            raise ValueError("beta: hessian_c needs beta (the fixed beta, or the rule's fallback)")
        beta = check_positive("beta", beta)
    if beta_rule != "fixed":
        if u_c is None or hessian_c is None:
            raise ValueError(f"beta_rule: {beta_rule!r} needs u_c and hessian_c (Quu at beta=1)")
        if ess_target is not None:
            raise ValueError(
                f"beta_rule: {beta_rule!r} needs a fixed lambda_ (ess_target=None): "
                "an ESS-targeted lambda and beta would chase the same target"
            )
        if beta_rule == "ess":
            if beta_ess_target is None:
                raise ValueError("beta_ess_target: beta_rule='ess' needs a target in (0, 1]")
            beta_ess_target = check_ess_target(beta_ess_target)
    share = check_share(share)
    if proposal is None and not is_traced(share) and share > 0:
        raise ValueError("share: a share > 0 needs the proposal C (ilqg_proposal)")
    K = V.shape[0]
    if kinds is not None:
        chex.assert_shape(kinds, (K,))

    D = cost_differences(S)
    totals = S if S.ndim == 1 else jnp.sum(S, axis=1)
    precision = noise.precision.astype(V.dtype)
    if proposal is None:
        correction, mixture_used = None, jnp.zeros((), bool)
    else:
        correction = mixture_correction(V, U_m, precision, proposal, share, knots=knots)
        mixture_used = jnp.asarray(proposal.valid, bool) & (jnp.asarray(share) > 0)
    dtype = D.dtype
    beta_used = jnp.zeros((), dtype) if beta is None else jnp.asarray(beta, dtype)
    beta_reached = jnp.ones((), bool)
    # Where p and q are evaluated (per step, or at the knots), and the deviation from
    # c's mean, computed once for every term below.
    x, mean = _coordinates(V, U_m, knots)
    dev = None
    if u_c is not None:
        dev = _ilqg_deviation(V, u_c, precision_c if hessian_c is None else hessian_c, knots)

    if beta_rule == "fixed":
        P_c = precision_c if hessian_c is None else hessian_c / beta_used
        prior = _gaussian_terms(x, mean, precision, k, dev, P_c)
        if correction is not None:
            prior = prior + correction
        if u_c is None:
            h = jnp.zeros_like(prior)
        else:
            h = -0.5 * k * _quadratic(dev, P_c)
        if ess_target is None:
            term, scale = cost_term(D, lambda_, temperature)
            lam = jnp.asarray(lambda_, dtype)
            logw = term + prior
        else:
            scale = temperature_lib.solve_temperature(D, ess_target, prior).lambda_
            logw = temperature_lib.tempered_log_weights(D, scale, prior)
            term = -D / scale
            lam = scale
            if temperature == "normalized":
                spread = finite_range(D, jnp.isfinite(D))
                lam = jnp.where(spread > 0, scale / jnp.where(spread > 0, spread, 1.0), scale)
    else:
        term, scale = cost_term(D, lambda_, temperature)
        lam = jnp.asarray(lambda_, dtype)
        q = _quadratic(dev, hessian_c)  # ilqg_distance
        rest = _gaussian_terms(x, mean, precision, k, None, None)  # passive and proposal
        if correction is not None:
            rest = rest + correction
        finite = jnp.isfinite(term) & jnp.isfinite(rest) & jnp.isfinite(q)
        if beta_rule == "ratio":
            beta_used, beta_reached = ratio_beta(
                term,
                q,
                k,
                kl_ratio=kl_ratio,
                beta=beta_used,
                bracket=beta_bracket,
                finite=finite,
            )
        else:
            info = temperature_lib.solve_beta(
                q, beta_ess_target, k, term + rest, bracket=beta_bracket
            )
            k_on = jnp.asarray(k) > 0
            beta_used = jnp.where(k_on, info.beta, beta_used)
            beta_reached = info.reached
        h = -0.5 * k * q / beta_used
        prior = rest + h
        logw = term + prior

    w, valid = normalize(logw)
    U = one_hot_mean(w, V)
    valid = valid & jnp.all(jnp.isfinite(U))
    excluded = jnp.sum(~jnp.isfinite(logw)).astype(jnp.int32)
    return SampleStep(
        U=U,
        V=V,
        costs=totals,
        log_weights=logw,
        weights=w,
        ess=effective_sample_size(w),
        valid=valid,
        lambda_=lam,
        num_excluded=excluded,
        diagnostics=diagnose(D, prior, scale, w),
        beta=beta_used,
        beta_reached=beta_reached,
        mixture_used=mixture_used,
        decision=decide(w, D, term, prior, h, kinds),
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
