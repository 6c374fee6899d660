"""InTO, the combined sampler (the paper's Algorithm 1).

Each control step, from the measured state ``x`` and the plan ``U`` (the previous
output, shifted):

1. ``[u_iLQG, Quu] = iLQG(x)``, warm-started from ``U``;
2. ``Sigma_c,t = beta * Quu_t^-1`` (``covariance="quu"``), or ``beta`` times the
   inverse Schur complement ``(Quu - Qux Qxx^-1 Qxu)^-1``, the u-block of the
   inverse of the whole Q-Hessian (``covariance="schur"``, the authors' code);
3. the KL-control step of :mod:`into_jax.sampler` with mixing ``k``, sampling around
   the previous plan (``sample_around="previous"``, default) or ``u_iLQG``
   (``"ilqg"``);
4. apply ``u_0``; the plan is shifted and warm-starts iLQG next step.

If iLQG found no positive-definite ``Quu`` (or ``Sigma_c`` is not positive
definite), that step falls back to ``k = 0`` and says so in ``info.ilqg_used``.
If the sampler's mean is not finite the step returns iLQG's plan (or the previous
plan) and sets ``info.fallback``: NaN never reaches a control.

Beyond the paper: ``ess_target`` chooses ``lambda`` each step so that the weights'
effective sample size is that fraction of the samples (:mod:`into_jax.temperature`),
and ``mixing="agreement"`` adapts ``k`` and ``beta`` from how iLQG's plan compares
with the samples (:mod:`into_jax.adaptive`). Both default off (fixed ``lambda``, ``k``).

:func:`sampler_controller` is the machinery; :mod:`into_jax.mppi` and
:mod:`into_jax.naive` configure it.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from into_jax import adaptive, sampler, temperature
from into_jax import ilqg as ilqg_lib
from into_jax.controller import (
    Controller,
    PlanState,
    check_choice,
    check_int,
    check_positive,
    make_init,
    shift_plan,
)
from into_jax.rollout import rollout, rollout_batch
from into_jax.task import Task


class SamplerInfo(NamedTuple):
    """Per-step diagnostics of a sampling controller.

    Attributes:
      weights: normalised importance weights ``[K]``. ess: effective sample size.
      sample_costs: inference costs of the samples ``[K]``.
      ilqg: iLQG's diagnostics (``None`` for MPPI).
      ilqg_used: the iLQG term entered the weights this step (``k > 0`` and valid).
      fallback: the sampler's mean was unusable and a fallback plan was returned.
      lambda_: the temperature used (fixed, or chosen for ``ess_target``).
      num_excluded: samples with a non-finite cost or weight (given zero weight).
      k: the mixing used this step (0 where iLQG was unusable).
      beta_factor: ``beta / beta_0`` used this step (1 unless ``mixing="agreement"``).
    """

    weights: jax.Array
    ess: jax.Array
    sample_costs: jax.Array
    ilqg: ilqg_lib.ILQGInfo | None
    ilqg_used: jax.Array
    fallback: jax.Array
    lambda_: jax.Array
    num_excluded: jax.Array
    k: jax.Array
    beta_factor: jax.Array


def ilqg_precision(result: ilqg_lib.ILQGResult, beta: float, covariance: str):
    """``Sigma_c,t^-1``: ``[T, nu, nu]``, and whether it is finite and PD at every t."""
    H = result.Quu
    if covariance == "schur":
        nx = result.Qxx.shape[-1]
        # A small ridge keeps the solve defined where lxx is singular (zero Q entries).
        ridge = 1e-6 * (1.0 + jnp.trace(result.Qxx, axis1=-2, axis2=-1) / nx)
        Qxx = result.Qxx + ridge[:, None, None] * jnp.eye(nx, dtype=H.dtype)
        Qxu = jnp.swapaxes(result.Qux, -1, -2)
        H = H - result.Qux @ jnp.linalg.solve(Qxx, Qxu)
    H = 0.5 * (H + jnp.swapaxes(H, -1, -2))
    pd = jnp.all(jnp.isfinite(jnp.linalg.cholesky(H)))
    return H / beta, pd & result.backward_pass_ok


def sampler_controller(
    task: Task,
    *,
    num_samples: int,
    lambda_: float | None,
    noise_sigma: Any = 0.25,
    use_ilqg: bool = True,
    k: float = 1.0,
    beta: float = 1.0,
    sample_around: str = "previous",
    covariance: str = "quu",
    ilqg_kwargs: dict | None = None,
    ess_target: float | None = None,
    mixing: str = "fixed",
    k_min: float = 0.0,
    adapt_beta: bool = True,
    beta_max_factor: float = 1e3,
) -> Controller:
    """The general sampling controller that MPPI, InTO and naive are made of.

    ``lambda_`` is the fixed temperature; with ``ess_target`` in ``(0, 1]`` it is
    ignored (may be ``None``) and chosen each step. ``mixing="agreement"`` makes
    ``k`` the upper bound ``k_max`` of the adaptive rule (with ``k_min``,
    ``adapt_beta``, ``beta_max_factor``; :mod:`into_jax.adaptive`).
    """
    num_samples = check_int("num_samples", num_samples)
    if ess_target is None:
        lambda_ = check_positive("lambda_", lambda_)
    else:
        ess_target = temperature.check_ess_target(ess_target)
    beta = check_positive("beta", beta)
    k = adaptive.check_unit("k", k)
    check_choice("sample_around", sample_around, ("previous", "ilqg"))
    check_choice("covariance", covariance, ("quu", "schur"))
    check_choice("mixing", mixing, ("fixed", "agreement"))
    if mixing == "agreement":
        k_min = adaptive.check_unit("k_min", k_min)
        if k_min > k:
            raise ValueError(f"k_min: must be <= k (k_max) = {k}, got {k_min}")
        beta_max_factor = adaptive.check_beta_max_factor(beta_max_factor)
        if not isinstance(adapt_beta, bool):
            raise TypeError(f"adapt_beta: expected a bool, got {adapt_beta!r}")
    if (k > 0 or sample_around == "ilqg" or mixing == "agreement") and not use_ilqg:
        raise ValueError("k > 0, sample_around='ilqg' or mixing='agreement' needs iLQG")
    noise = sampler.make_noise(noise_sigma, task.nu)
    params = ilqg_lib.make_params(**(ilqg_kwargs or {}))
    adaptive_mixing = mixing == "agreement" and k > 0

    def step(state: PlanState, x: jax.Array, key: jax.Array):
        task.check_state(x)
        task.check_plan(state.U, "state.U")
        U_prev = state.U.astype(x.dtype)
        one = jnp.ones((), x.dtype)
        if use_ilqg:
            result = ilqg_lib.solve(task, x, U_prev, params)
            precision_c, valid_c = ilqg_precision(result, beta, covariance)
            k_eff = jnp.where(valid_c, k, 0.0) if k > 0 else 0.0
            U_m = result.U if sample_around == "ilqg" else U_prev
            u_c = result.U if k > 0 else None
            info_ilqg = ilqg_lib.ILQGInfo.of(result)
            backup = result.U
            ilqg_used = valid_c & (k > 0)
        else:
            precision_c, k_eff, u_c, info_ilqg = None, 0.0, None, None
            U_m, backup, ilqg_used = U_prev, U_prev, jnp.zeros((), bool)
        V = sampler.sample_controls(key, U_m, noise, num_samples, task)
        S = rollout_batch(task, x, V).inference_cost
        beta_factor = one
        if adaptive_mixing:
            S_c = rollout(task, x, result.U).inference_cost
            mix = adaptive.agreement_mixing(
                S,
                S_c,
                k_max=k,
                k_min=k_min,
                adapt_beta=adapt_beta,
                beta_max_factor=beta_max_factor,
            )
            k_eff = jnp.where(valid_c, mix.k, 0.0)
            beta_factor = mix.beta_factor
            precision_c = precision_c / beta_factor
        out = sampler.weigh(
            S,
            V,
            U_m,
            noise,
            lambda_,
            k_eff,
            u_c,
            None if u_c is None else precision_c,
            ess_target,
        )
        U_new = jnp.where(out.valid, out.U, backup)
        U_new = jnp.where(jnp.all(jnp.isfinite(U_new)), U_new, U_prev)
        info = SamplerInfo(
            out.weights,
            out.ess,
            out.costs,
            info_ilqg,
            ilqg_used,
            ~out.valid,
            out.lambda_,
            out.num_excluded,
            jnp.asarray(k_eff, x.dtype),
            beta_factor,
        )
        return U_new[0], PlanState(shift_plan(U_new)), info

    return Controller(make_init(task), step)


def into(
    task: Task,
    *,
    num_samples: int,
    lambda_: float | None = None,
    beta: float,
    k: float = 1.0,
    noise_sigma: Any = 0.25,
    sample_around: str = "previous",
    covariance: str = "quu",
    ess_target: float | None = None,
    **ilqg_kwargs: Any,
) -> Controller:
    """InTO: iLQG, then the KL-control step towards ``N(u_iLQG, beta Quu^-1)``.

    Args:
      task: the task.
      num_samples: samples per step ``K >= 1``.
      lambda_: temperature ``> 0`` (unused with ``ess_target``).
      beta: scale of the iLQG covariance ``> 0``.
      k: mixing in ``[0, 1]`` (1: all weight on the iLQG distribution).
      noise_sigma: sampling covariance ``Sigma`` (scalar, ``[nu]`` or ``[nu, nu]``).
      sample_around: ``"previous"`` (the shifted plan) or ``"ilqg"``.
      covariance: ``"quu"`` or ``"schur"``.
      ess_target: if set, in ``(0, 1]``: ``lambda_`` is ignored and chosen each step
        so that the weights' ESS is this fraction of ``K`` (:mod:`into_jax.temperature`).
      **ilqg_kwargs: iLQG hyperparameters (:func:`into_jax.ilqg.make_params`).
    """
    return sampler_controller(
        task,
        num_samples=num_samples,
        lambda_=lambda_,
        noise_sigma=noise_sigma,
        use_ilqg=True,
        k=k,
        beta=beta,
        sample_around=sample_around,
        covariance=covariance,
        ilqg_kwargs=ilqg_kwargs,
        ess_target=ess_target,
    )
