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

:func:`into` is a configuration of :func:`into_jax.sampling.sampler_controller`, the
machinery it shares with MPPI, naive, PS and into-adaptive.
"""

from __future__ import annotations

from typing import Any

from into_jax.ilqg import ILQGParams
from into_jax.sampling import sampler_method


@sampler_method
def into(
    *,
    num_samples: int,
    lambda_: float | None = None,
    beta: float,
    k: float = 1.0,
    noise_sigma: Any = 0.25,
    sample_around: str = "previous",
    covariance: str = "quu",
    candidates: bool = False,
    ess_target: float | None = None,
    temperature: str = "raw",
    beta_rule: str = "fixed",
    kl_ratio: float = 1.0,
    beta_ess_target: float | None = None,
    proposal_share: float = 0.0,
    proposal_feedback: bool = True,
    polish: bool = False,
    ilqg: ILQGParams | None = None,
    knots: int | None = None,
    interpolation: str = "cubic",
) -> dict:
    """InTO: iLQG, then the KL-control step towards ``N(u_iLQG, beta Quu^-1)``.

    Args:
      task: the task (the first argument: ``into(task, **hyperparameters)``).
      num_samples: samples per step ``K >= 1``.
      lambda_: temperature ``> 0`` (unused with ``ess_target``).
      beta: scale of the iLQG covariance ``> 0``.
      k: mixing in ``[0, 1]`` (1: all weight on the iLQG distribution).
      noise_sigma: sampling covariance ``Sigma`` (scalar, ``[nu]`` or ``[nu, nu]``).
      sample_around: ``"previous"`` (the shifted plan) or ``"ilqg"``.
      covariance: ``"quu"`` or ``"schur"`` (or a traced bool, ``True``: ``"schur"``).
      candidates: beyond the paper: the first two of the ``K`` samples are the
        shifted previous plan and ``u_iLQG`` themselves (zero noise); see
        :func:`into_jax.sampling.sampler_controller`.
      ess_target: if set, in ``(0, 1]``: ``lambda_`` is ignored and chosen each step
        so that the weights' ESS is this fraction of ``K`` (:mod:`into_jax.temperature`).
      temperature: ``"raw"`` (the paper's ``lambda``) or ``"normalized"``
        (``lambda_`` dimensionless, relative to the step's cost spread).
      beta_rule: ``"fixed"`` (the paper), ``"ratio"`` (``beta`` per step so that the
        iLQG term's spread is ``kl_ratio`` times the cost term's) or ``"ess"``
        (``beta`` per step for the ESS ``beta_ess_target``).
      kl_ratio, beta_ess_target: the targets of those rules.
      proposal_share: the share of the noisy samples drawn from iLQG's distribution
        ``N(u_iLQG, beta Quu^-1)`` (weights corrected for the mixture), in ``[0, 1)``.
      proposal_feedback: those samples follow iLQG's feedback policy (closed loop,
        rolled out in the line search's batch: the default) or are open-loop draws
        around ``u_iLQG`` (``False``: one more pass over the horizon).
      polish: run iLQG from the sampler's plan and keep it where it lowers ``S``.
      (These seven are beyond the paper; :func:`into_jax.sampling.sampler_controller`.)
      ilqg: iLQG's settings, ``ILQGParams`` (``None``: the defaults); see
        :func:`into_jax.sampling.ilqg_config` (the registry takes flat keys).
      knots: beyond the paper: ``None`` (a control at every step) or an integer in
        ``[2, T]``: the samples are drawn over that many spline knots (hydrax's and
        MJPC's plans); see :func:`into_jax.sampling.sampler_controller`.
      interpolation: the spline through the knots: ``"zero"``, ``"linear"`` or
        ``"cubic"`` (natural cubic, the default).
    """
    return dict(
        num_samples=num_samples,
        lambda_=lambda_,
        noise_sigma=noise_sigma,
        use_ilqg=True,
        k=k,
        beta=beta,
        sample_around=sample_around,
        covariance=covariance,
        candidates=candidates,
        ilqg=ilqg,
        ess_target=ess_target,
        temperature=temperature,
        beta_rule=beta_rule,
        kl_ratio=kl_ratio,
        beta_ess_target=beta_ess_target,
        proposal_share=proposal_share,
        proposal_feedback=proposal_feedback,
        polish=polish,
        knots=knots,
        interpolation=interpolation,
    )
