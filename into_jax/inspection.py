"""Inside one sampler step: the samples, their costs and weights, and iLQG's band.

:func:`inspect_step` runs one control step of a sampling controller (``"into"``,
``"mppi"``, ``"naive"`` or ``"into-adaptive"``, with the task's default
hyperparameters and the same overrides :func:`into_jax.make_controller` takes) and
returns everything the controller computes on the way, as a :class:`StepSamples`:
the sampled controls ``V``, their inference costs, log-weights, weights and
effective sample size, the iLQG solution with its Hessians, and the plan and control
the controller would return. It calls the controller's own ``explain``, the function
its ``step`` is a view of, so the weights shown are the weights used.

:func:`reweight` recomputes the weights of the *same* samples for another ``k``,
``beta`` or ``lambda_`` (no new rollouts), to see how the weights move::

    inspect = jax.jit(lambda x, U, key: into_jax.inspect_step(task, x, key, U, "into"))
    s = inspect(task.x0, None, jax.random.PRNGKey(0))
    w = into_jax.reweight(s, lambda_=10.0).weights
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from into_jax import methods, sampler, weights
from into_jax.controller import PlanState
from into_jax.sampling import StepSamples
from into_jax.task import Task

__all__ = ["Reweighted", "StepSamples", "inspect_step", "reweight"]


def inspect_step(
    task: Task,
    x: jax.Array,
    key: jax.Array,
    U: jax.Array | None = None,
    method: str = "into",
    **overrides: Any,
) -> StepSamples:
    """One control step of ``make_controller(method, task, **overrides)``, opened up.

    It runs the controller's own ``explain`` (the code its ``step`` runs), so the
    weights shown are the weights used, for every setting (``ess_target``,
    ``candidates``, ``preset``, ``mixing``). Pure and jittable (``method`` and the
    overrides are static: close over them).

    Args:
      task: the task.
      x: the measured state ``[nx]``.
      key: the sampler's PRNG key (the key ``controller.step`` would get).
      U: the plan ``[T, nu]`` (``PlanState.U``); ``None``: the zero plan of ``init()``.
      method: a sampling method (``"into"``, ``"mppi"``, ``"naive"``, ``"into-adaptive"``).
      **overrides: hyperparameters, as for :func:`into_jax.make_controller`.
    """
    controller = methods.make_controller(method, task, **overrides)
    if controller.explain is None:
        sampling = [m for m in methods.names() if m in ("into", "mppi", "naive", "into-adaptive")]
        raise ValueError(f"method: {method!r} samples nothing; use one of {', '.join(sampling)}")
    state = controller.init() if U is None else PlanState(U=jnp.asarray(U))
    return controller.explain(state, x, key)


class Reweighted(NamedTuple):
    """Weights of the same samples under other settings: ``log_weights``, ``weights``
    ``[K]``, ``ess`` and the weighted mean ``U`` ``[T, nu]``."""

    log_weights: jax.Array
    weights: jax.Array
    ess: jax.Array
    U: jax.Array


def reweight(
    samples: StepSamples,
    *,
    lambda_: float | jax.Array | None = None,
    k: float | jax.Array | None = None,
    beta: float | jax.Array | None = None,
) -> Reweighted:
    """The importance weights of ``samples.V`` for another ``lambda_``, ``k`` or ``beta``.

    The samples, their costs, the sampling mean, the proposal they were drawn from
    (``samples.proposal`` and ``samples.share``: a changed ``beta`` moves the target
    ``C``, not the distribution the samples came from) and iLQG's solution stay those
    of the step; only :func:`into_jax.sampler.log_weights` is recomputed, with the raw
    temperature, over the knots where the samples were drawn over knots
    (``samples.knots``). ``None`` keeps the step's value. ``k > 0`` needs iLQG
    (``samples.ilqg``) with a valid Hessian.
    """
    lam = samples.lambda_ if lambda_ is None else jnp.asarray(lambda_, samples.V.dtype)
    kk = samples.k if k is None else jnp.asarray(k, samples.V.dtype)
    b = samples.beta if beta is None else jnp.asarray(beta, samples.V.dtype)
    if samples.ilqg is None:
        if k is not None and float(k) != 0.0:
            raise ValueError("k: needs iLQG; these samples come from a method without it")
        u_c, precision_c = None, None
    else:
        u_c, precision_c = samples.ilqg.U, samples.hessian_c / b
    logw = sampler.log_weights(
        samples.costs,
        samples.V,
        samples.U_m,
        samples.noise_precision,
        lam,
        kk,
        u_c,
        precision_c,
        proposal=samples.proposal,
        share=samples.share,
        knots=samples.knots,
    )
    w, _ = weights.normalize(logw)
    return Reweighted(
        log_weights=logw,
        weights=w,
        ess=weights.effective_sample_size(w),
        U=sampler.one_hot_mean(w, samples.V),
    )
