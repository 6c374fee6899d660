"""Predictive sampling (Howell et al. 2022, MJPC; as in hydrax): the best sample wins.

Each control step, from the measured ``x`` and the shifted previous plan ``U``::

    V_0 = U,   V_i = clip(U + L z_i),  z_i ~ N(0, I),  i = 1..K-1   (Sigma = L L')
    U_new = V_j,   j = argmin_i S(V_i)

``S`` is the task's inference cost (smooth cost plus contact terms), as for the
other samplers. The noise-free plan is always a candidate, so the plan's own cost
never gets worse between re-evaluations at the same state. Samples with a
non-finite cost never win (they count in ``info.num_excluded``); if none is finite
the previous plan is kept and ``info.fallback`` is set: NaN never reaches a control.

Unlike MPPI and InTO there is no temperature: predictive sampling is MPPI's
``lambda -> 0`` limit (with the nominal plan among the samples). With
``use_ilqg=True`` iLQG runs first from ``U`` and ``u_iLQG`` is a second candidate
(``V_1``): iLQG plus a best-of-K pick, the control that tells what InTO's weights
add to iLQG's candidate at the same ``K``.

:func:`ps` is a configuration of :func:`into_jax.sampling.sampler_controller`
(``greedy=True`` with the zero-noise candidates); its ``info`` is a
:class:`~into_jax.sampling.SamplerInfo` (``weights`` one-hot, ``ess`` 1).
"""

from __future__ import annotations

from typing import Any

from into_jax.ilqg import ILQGParams
from into_jax.sampling import sampler_method


@sampler_method
def ps(
    *,
    num_samples: int,
    noise_sigma: Any = 0.25,
    use_ilqg: bool = False,
    proposal_share: float = 0.0,
    proposal_feedback: bool = True,
    beta: float = 1.0,
    ilqg: ILQGParams | None = None,
    knots: int | None = None,
    interpolation: str = "cubic",
) -> dict:
    """The predictive-sampling controller: ``ps(task, **hyperparameters)``.

    Args:
      task: the task (the first argument).
      num_samples: candidates per step ``K``, the zero-noise ones included (``K = 1``
        without iLQG: the plan is never changed; ``K >= 2`` with iLQG).
      noise_sigma: sampling covariance ``Sigma`` (scalar, ``[nu]`` or ``[nu, nu]``).
      use_ilqg: run iLQG first and make ``u_iLQG`` a candidate (iLQG + best-of-K).
      proposal_share: with ``use_ilqg``, that share of the noisy samples is drawn from
        iLQG's distribution ``N(u_iLQG, beta Quu^-1)`` (as InTO's ``proposal_share``):
        the best-of-K control for InTO's mixture proposal (``proposal_feedback`` as
        InTO's: under iLQG's feedback policy by default).
      beta: the scale of that distribution's covariance (``> 0``).
      ilqg: iLQG's settings, ``ILQGParams`` (``None``: the defaults; used with
        ``use_ilqg``).
      knots: beyond the paper: ``None`` (a control at every step) or an integer in
        ``[2, T]``: the samples are drawn over that many spline knots (hydrax's and
        MJPC's plans); see :func:`into_jax.sampling.sampler_controller`.
      interpolation: the spline through the knots: ``"zero"``, ``"linear"`` or
        ``"cubic"`` (natural cubic, the default).
    """
    return dict(
        num_samples=num_samples,
        lambda_=1.0,  # unused: the greedy pick has no temperature
        noise_sigma=noise_sigma,
        use_ilqg=use_ilqg,
        k=0.0,
        candidates=True,
        greedy=True,
        proposal_share=proposal_share,
        proposal_feedback=proposal_feedback,
        beta=beta,
        ilqg=ilqg,
        knots=knots,
        interpolation=interpolation,
    )
