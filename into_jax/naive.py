"""The naive combination of the paper's Section V.

iLQG's output is MPPI's sampling mean, and MPPI's output (shifted) warm-starts
iLQG at the next step. The weights are plain MPPI weights (``k = 0``) around that
mean: the samples never learn how confident iLQG is.
"""

from __future__ import annotations

from typing import Any

from into_jax.ilqg import ILQGParams
from into_jax.sampling import sampler_method


@sampler_method
def naive(
    *,
    num_samples: int,
    lambda_: float,
    noise_sigma: Any = 0.25,
    candidates: bool = False,
    temperature: str = "raw",
    ilqg: ILQGParams | None = None,
    knots: int | None = None,
    interpolation: str = "cubic",
) -> dict:
    """The naive combination controller: ``naive(task, **hyperparameters)``.

    Args:
      task: the task (the first argument).
      num_samples: MPPI samples per step ``K >= 1``.
      lambda_: MPPI temperature ``> 0``.
      noise_sigma: sampling covariance.
      candidates: beyond the paper: the first two samples are the shifted previous
        plan and ``u_iLQG`` (zero noise); see :func:`into_jax.sampling.sampler_controller`.
      temperature: ``"raw"`` (``lambda_`` as given) or ``"normalized"`` (``lambda_``
        dimensionless, relative to the step's cost spread; beyond the paper).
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
        k=0.0,
        sample_around="ilqg",
        candidates=candidates,
        temperature=temperature,
        ilqg=ilqg,
        knots=knots,
        interpolation=interpolation,
    )
