"""Inside one sampler step: the samples, their costs and weights, and iLQG's band.

:func:`inspect_step` runs one control step of a sampling controller (``"into"``,
``"mppi"`` or ``"naive"``, with the task's default hyperparameters and the same
overrides :func:`into_jax.make_controller` takes) and returns everything the
controller computes on the way, as a :class:`StepSamples`: the sampled controls
``V``, their inference costs, log-weights, weights and effective sample size, the
iLQG solution with its Hessians, and the plan and control the controller would
return. With the same key it reproduces ``controller.step`` (tested), so the weights
shown are the weights used.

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

from into_jax import ilqg as ilqg_lib
from into_jax import methods, sampler
from into_jax.controller import shift_plan
from into_jax.into import ilqg_precision, sampler_controller
from into_jax.rollout import rollout_batch
from into_jax.task import Task

_SAMPLER_KEYS = (
    "num_samples",
    "lambda_",
    "noise_sigma",
    "k",
    "beta",
    "sample_around",
    "covariance",
)


class StepSamples(NamedTuple):
    """One sampler step, opened up (shapes for ``K`` samples, horizon ``T``).

    Attributes:
      x: the state planned from ``[nx]``. U_prev: the plan before the step ``[T, nu]``.
      U_m: the sampling mean ``[T, nu]`` (previous plan or ``u_iLQG``).
      V: the sampled controls ``[K, T, nu]`` (clipped: what the plant receives).
      X: the sampled state trajectories ``[K, T+1, nx]``.
      costs: inference costs ``S(V_i)`` ``[K]``.
      log_weights, weights: ``[K]``; ess: effective sample size ``1 / sum w^2``.
      U: the weighted mean ``sum_i w_i V_i`` ``[T, nu]``.
      plan: the plan the controller returns (``U``, or its fallback) ``[T, nu]``;
        u: the control applied, ``plan[0]``; next_U: ``plan`` shifted (the next warm start).
      ilqg: iLQG's :class:`~into_jax.ilqg.ILQGResult` (``None`` without iLQG).
      hessian_c: the iLQG precision at ``beta = 1``: ``Quu`` (or its Schur
        complement), symmetrised ``[T, nu, nu]``; ``Sigma_c = beta * inv(hessian_c)``.
        Zeros without iLQG.
      ilqg_valid: ``hessian_c`` is positive definite and iLQG's backward pass succeeded.
      noise_precision: ``Sigma^-1`` ``[nu, nu]``.
      lambda_, k, beta: the settings the weights were computed with (``k`` is 0
        where ``ilqg_valid`` is false, as in the controller).
    """

    x: jax.Array
    U_prev: jax.Array
    U_m: jax.Array
    V: jax.Array
    X: jax.Array
    costs: jax.Array
    log_weights: jax.Array
    weights: jax.Array
    ess: jax.Array
    U: jax.Array
    plan: jax.Array
    u: jax.Array
    next_U: jax.Array
    ilqg: ilqg_lib.ILQGResult | None
    hessian_c: jax.Array
    ilqg_valid: jax.Array
    noise_precision: jax.Array
    lambda_: jax.Array
    k: jax.Array
    beta: jax.Array


def sampler_settings(method: str, task: Task, **overrides: Any) -> dict[str, Any]:
    """The :func:`~into_jax.into.sampler_controller` arguments of a sampling method."""
    params = methods.hyperparameters(method, task, **overrides)
    if method not in ("into", "mppi", "naive"):
        raise ValueError(f"method: {method!r} samples nothing; use 'into', 'mppi' or 'naive'")
    settings = {key: params.pop(key) for key in _SAMPLER_KEYS if key in params}
    if method == "mppi":
        if params:
            raise TypeError(f"mppi: unexpected hyperparameters {sorted(params)}")
        return dict(settings, use_ilqg=False, k=0.0)
    if method == "naive":
        for key in ("k", "beta", "sample_around", "covariance"):
            if key in settings:
                raise TypeError(f"naive: unexpected hyperparameter {key!r}")
        return dict(settings, use_ilqg=True, k=0.0, sample_around="ilqg", ilqg_kwargs=params)
    return dict(settings, use_ilqg=True, ilqg_kwargs=params)


def inspect_step(
    task: Task,
    x: jax.Array,
    key: jax.Array,
    U: jax.Array | None = None,
    method: str = "into",
    **overrides: Any,
) -> StepSamples:
    """One control step of ``make_controller(method, task, **overrides)``, opened up.

    Pure and jittable (``method`` and the overrides are static: close over them).

    Args:
      task: the task.
      x: the measured state ``[nx]``.
      key: the sampler's PRNG key (the key ``controller.step`` would get).
      U: the plan ``[T, nu]`` (``PlanState.U``); ``None``: the zero plan of ``init()``.
      method: ``"into"``, ``"mppi"`` or ``"naive"``.
      **overrides: hyperparameters, as for :func:`into_jax.make_controller`.
    """
    s = sampler_settings(method, task, **overrides)
    sampler_controller(task, **s)  # validates the settings exactly as the controller does
    k, beta = float(s.get("k", 1.0)), float(s.get("beta", 1.0))
    around, covariance = s.get("sample_around", "previous"), s.get("covariance", "quu")
    noise = sampler.make_noise(s.get("noise_sigma", 0.25), task.nu)
    task.check_state(x)
    U_prev = (jnp.zeros((task.horizon, task.nu), jnp.float32) if U is None else U).astype(x.dtype)
    task.check_plan(U_prev, "U")
    result = None
    hessian_c = jnp.zeros((task.horizon, task.nu, task.nu), x.dtype)
    valid_c = jnp.zeros((), bool)
    k_eff, u_c, precision_c = 0.0, None, None
    U_m, backup = U_prev, U_prev
    if s["use_ilqg"]:
        result = ilqg_lib.solve(task, x, U_prev, ilqg_lib.make_params(**s["ilqg_kwargs"]))
        hessian_c, valid_c = ilqg_precision(result, 1.0, covariance)
        if k > 0:
            k_eff = jnp.where(valid_c, k, 0.0)
            u_c, precision_c = result.U, hessian_c / beta
        U_m = result.U if around == "ilqg" else U_prev
        backup = result.U
    # sampler.sample_step, with the rollouts kept; the weighting is the sampler's own.
    V = sampler.sample_controls(key, U_m, noise, int(s["num_samples"]), task)
    trajs = rollout_batch(task, x, V)
    S = trajs.inference_cost
    out = sampler.weigh(
        S, V, U_m, noise, s.get("lambda_"), k_eff, u_c, precision_c, s.get("ess_target")
    )
    w, U_mean = out.weights, out.U
    plan = jnp.where(out.valid, U_mean, backup)
    plan = jnp.where(jnp.all(jnp.isfinite(plan)), plan, U_prev)
    dtype = x.dtype
    return StepSamples(
        x=x,
        U_prev=U_prev,
        U_m=U_m,
        V=V,
        X=trajs.X,
        costs=S,
        log_weights=out.log_weights,
        weights=w,
        ess=out.ess,
        U=U_mean,
        plan=plan,
        u=plan[0],
        next_U=shift_plan(plan),
        ilqg=result,
        hessian_c=hessian_c,
        ilqg_valid=valid_c,
        noise_precision=noise.precision.astype(dtype),
        lambda_=out.lambda_.astype(dtype),
        k=jnp.asarray(k_eff, dtype),
        beta=jnp.asarray(beta, dtype),
    )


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

    The samples, their costs, the sampling mean and iLQG's solution stay those of
    the step; only :func:`into_jax.sampler.log_weights` is recomputed. ``None`` keeps
    the step's value. ``k > 0`` needs iLQG (``samples.ilqg``) with a valid Hessian.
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
        samples.costs, samples.V, samples.U_m, samples.noise_precision, lam, kk, u_c, precision_c
    )
    w, _ = sampler.normalize(logw)
    return Reweighted(
        logw, w, sampler.effective_sample_size(w), jnp.einsum("k,ktu->tu", w, samples.V)
    )
