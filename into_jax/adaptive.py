r"""Adaptive mixing ``k`` and scale ``beta`` for InTO, and ``into-adaptive``.

The paper (Section IV) suggests adapting ``k`` "when the control distribution is
uninformative". InTO's target is ``p(V)^(1-k) c(V)^k exp(-S(V)/lambda)`` with
``c = N(u_iLQG, beta Quu^-1)``; ``c`` is informative when iLQG's plan is good *in the
cost the samplers see*. We measure exactly that, each control step, at the price of
one extra rollout (of ``u_iLQG``; ``K`` rollouts are already paid for):

**The agreement rule.** With ``S_c = S(u_iLQG)`` the inference cost of iLQG's plan,
``S_best = min_i S(V_i)`` and ``S_med = median_i S(V_i)`` over the finite samples::

    a    = max(S_c - S_best, 0) / max(S_med - S_best, eps (1 + |S_best|))
    k    = k_min + (k_max - k_min) exp(-a)
    beta = beta_0 * min(exp(a), beta_max_factor)      (adapt_beta=True)

* ``a = 0``: iLQG's plan is at least as good as every sample: ``k = k_max`` and
  ``beta = beta_0`` (the paper's hand-tuned InTO at ``k = 1``).
* ``a = 1``: the best sample beats iLQG by the samples' own spread (iLQG is no
  better than a median sample): ``k`` has dropped by ``e``, ``beta`` widened by ``e``.
* ``a >> 1`` (or ``S_c`` not finite): ``k -> k_min``, MPPI's weights (at ``k_min = 0``).

Why this signal and not iLQG's expected-versus-actual reduction: (1) ``S`` contains
the non-differentiable contact terms that iLQG never sees; on the contact tasks
iLQG's quadratic model can be accurate (ratio near 1) about a plan that never makes
contact, and is then precisely "uninformative" for ``S``. The agreement rule notices
this, the reduction ratio cannot. (2) With one iLQG iteration per control step the
reduction ratio is one noisy number whose denominator goes to 0 near convergence
(exactly when iLQG is most informative); the normaliser ``S_med - S_best`` is the
scale of costs the weights act on. (3) It is scale free: multiplying the cost by a
constant changes neither ``a`` nor ``k``, so one setting serves every task.

Why adapt ``beta`` as well: in the log-weight ``k`` and ``beta`` meet only as
``k / beta`` in the iLQG term, while ``k`` alone sets the ``(1 - k)`` passive term.
Lowering ``k`` moves weight from ``c`` to the passive prior; widening ``beta`` by the
same factor ``exp(a)`` makes the remaining ``c^k = N(u_iLQG, beta/k Quu^-1)`` (up to
normalisation) tolerant of samples far from an iLQG plan that the samples have just
shown to be poor, instead of penalising them with an overconfident ``Quu``: the
iLQG term's precision in the weights scales as ``k / beta``, about ``exp(-2a)`` for
``k_min = 0``. ``adapt_beta=False`` turns this off; ``beta_max_factor`` bounds it.

``into-adaptive`` = this rule + the ESS-targeted ``lambda`` of
:mod:`into_jax.temperature`. It has no per-task ``lambda`` or ``k``: only the task's
``K``, horizon and ``beta_0`` (the paper's), the same ``ess_target`` everywhere.
"""

from __future__ import annotations

from typing import Any

# The rule's arithmetic is the leaf module into_jax.mixing: sampling.py uses it, and
# this module's into_adaptive is a configuration of sampling.py's sampler_controller.
from into_jax.ilqg import ILQGParams
from into_jax.sampling import sampler_method


@sampler_method
def into_adaptive(
    *,
    num_samples: int,
    beta: float,
    ess_target: float = 0.5,
    k_max: float = 1.0,
    k_min: float = 0.0,
    adapt_beta: bool = True,
    beta_max_factor: float = 1e3,
    noise_sigma: Any = 0.25,
    sample_around: str = "previous",
    covariance: str = "quu",
    candidates: bool = False,
    ilqg: ILQGParams | None = None,
    knots: int | None = None,
    interpolation: str = "cubic",
) -> dict:
    """InTO with an ESS-targeted ``lambda`` and the agreement rule for ``k``, ``beta``.

    Args:
      task: the task (the first argument: ``into_adaptive(task, **hyperparameters)``).
      num_samples: samples per step ``K >= 1``.
      beta: ``beta_0``, the scale of the iLQG covariance when iLQG agrees ``> 0``.
      ess_target: ESS of the weights as a fraction of ``K``, in ``(0, 1]``.
      k_max, k_min: bounds of the adaptive ``k`` in ``[0, 1]``.
      adapt_beta: widen ``beta`` with the disagreement (module docstring).
      beta_max_factor: bound of ``beta / beta_0``, ``>= 1``.
      noise_sigma, sample_around, covariance, candidates: as :func:`into_jax.into.into`
        (``candidates=True``: the shifted previous plan and ``u_iLQG`` are the first two
        samples, with zero noise).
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
        lambda_=None,
        ess_target=ess_target,
        noise_sigma=noise_sigma,
        use_ilqg=True,
        k=k_max,
        k_min=k_min,
        mixing="agreement",
        adapt_beta=adapt_beta,
        beta_max_factor=beta_max_factor,
        beta=beta,
        sample_around=sample_around,
        covariance=covariance,
        candidates=candidates,
        ilqg=ilqg,
        knots=knots,
        interpolation=interpolation,
    )
