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

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from into_jax.controller import Controller, check_positive
from into_jax.task import Task


class MixingInfo(NamedTuple):
    """The adaptive rule's decision this step.

    Attributes:
      k: the mixing used ``[]``. beta_factor: ``beta / beta_0`` ``[]``.
      advantage: ``a`` above ``[]``. ilqg_cost: ``S(u_iLQG)`` ``[]``.
    """

    k: jax.Array
    beta_factor: jax.Array
    advantage: jax.Array
    ilqg_cost: jax.Array


def check_unit(name: str, value: Any) -> float:
    """A number in ``[0, 1]``, as a float; a traced value (inside ``jit``) passes as is."""
    if isinstance(value, jax.core.Tracer):
        return value
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name}: expected a number in [0, 1], got {value!r}") from err
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"{name}: must be in [0, 1], got {value!r}")
    return v


def agreement_mixing(
    sample_costs: jax.Array,
    ilqg_cost: jax.Array,
    *,
    k_max: float = 1.0,
    k_min: float = 0.0,
    adapt_beta: bool = True,
    beta_max_factor: float = 1e3,
) -> MixingInfo:
    """The agreement rule (module docstring): ``(k, beta / beta_0)`` from the costs.

    Args:
      sample_costs: inference costs of the samples ``[K]`` (non-finite ignored).
      ilqg_cost: inference cost of iLQG's plan ``[]``.
      k_max, k_min: bounds of ``k``, ``0 <= k_min <= k_max <= 1``.
      adapt_beta: widen ``beta`` by ``exp(a)`` (else ``beta_factor = 1``).
      beta_max_factor: upper bound of ``beta / beta_0`` (``>= 1``).
    """
    finite = jnp.isfinite(sample_costs)
    s_best = jnp.min(jnp.where(finite, sample_costs, jnp.inf))
    s_med = jnp.nanmedian(jnp.where(finite, sample_costs, jnp.nan))
    floor = 1e-6 * (1.0 + jnp.abs(s_best))
    spread = jnp.maximum(s_med - s_best, floor)
    gap = jnp.maximum(ilqg_cost - s_best, 0.0)
    a = jnp.where(jnp.isfinite(ilqg_cost), gap / spread, jnp.inf)
    # No finite sample: nothing contradicts iLQG (and the sampler's mean is unused).
    a = jnp.where(jnp.any(finite), a, 0.0)
    k = k_min + (k_max - k_min) * jnp.exp(-a)
    factor = jnp.minimum(jnp.exp(jnp.minimum(a, 80.0)), beta_max_factor) if adapt_beta else 1.0
    dtype = sample_costs.dtype
    return MixingInfo(
        k.astype(dtype),
        jnp.asarray(factor, dtype),
        jnp.where(jnp.isfinite(a), a, jnp.finfo(dtype).max).astype(dtype),
        ilqg_cost.astype(dtype),
    )


def into_adaptive(
    task: Task,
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
    **ilqg_kwargs: Any,
) -> Controller:
    """InTO with an ESS-targeted ``lambda`` and the agreement rule for ``k``, ``beta``.

    Args:
      task: the task.
      num_samples: samples per step ``K >= 1``.
      beta: ``beta_0``, the scale of the iLQG covariance when iLQG agrees ``> 0``.
      ess_target: ESS of the weights as a fraction of ``K``, in ``(0, 1]``.
      k_max, k_min: bounds of the adaptive ``k`` in ``[0, 1]``.
      adapt_beta: widen ``beta`` with the disagreement (module docstring).
      beta_max_factor: bound of ``beta / beta_0``, ``>= 1``.
      noise_sigma, sample_around, covariance: as :func:`into_jax.into.into`.
      **ilqg_kwargs: iLQG hyperparameters (:func:`into_jax.ilqg.make_params`).
    """
    from into_jax.into import sampler_controller

    return sampler_controller(
        task,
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
        ilqg_kwargs=ilqg_kwargs,
    )


def check_beta_max_factor(value: Any) -> float:
    v = check_positive("beta_max_factor", value)
    if v < 1.0:
        raise ValueError(f"beta_max_factor: must be >= 1, got {value!r}")
    return v
