"""MPPI (Williams et al. 2017): the KL-control sampler with ``k = 0`` and no iLQG.

Samples ``V ~ N(U, Sigma)`` around the shifted previous plan and averages them with
``w ∝ exp(-S/lambda - sum_t (U_t' Sigma^-1 v_t - 1/2 U_t' Sigma^-1 U_t))``
(:func:`into_jax.sampler.log_weights` at ``k = 0``).
"""

from __future__ import annotations

from typing import Any

from into_jax.sampling import sampler_method


@sampler_method
def mppi(
    *,
    num_samples: int,
    lambda_: float | None = None,
    noise_sigma: Any = 0.25,
    ess_target: float | None = None,
    candidates: bool = False,
    temperature: str = "raw",
    knots: int | None = None,
    interpolation: str = "cubic",
) -> dict:
    """The MPPI controller: ``mppi(task, **hyperparameters)``.

    Args:
      task: the task (its inference cost is the sample cost); the first argument.
      num_samples: samples per step ``K >= 1``.
      lambda_: temperature ``> 0`` (unused with ``ess_target``).
      noise_sigma: sampling covariance (scalar, ``[nu]`` or ``[nu, nu]``).
      ess_target: if set, in ``(0, 1]``: ``lambda`` is chosen each step so that the
        weights' ESS is this fraction of ``K`` (:mod:`into_jax.temperature`).
      candidates: beyond the paper: the first sample is the shifted previous plan
        itself (zero noise); see :func:`into_jax.sampling.sampler_controller`.
      temperature: ``"raw"`` (``lambda_`` as given) or ``"normalized"`` (``lambda_``
        dimensionless, relative to the step's cost spread; beyond the paper).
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
        use_ilqg=False,
        k=0.0,
        ess_target=ess_target,
        candidates=candidates,
        temperature=temperature,
        knots=knots,
        interpolation=interpolation,
    )
