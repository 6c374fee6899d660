"""The sampling controller that MPPI, naive, InTO and into-adaptive are made of.

:func:`sampler_controller` runs, each control step, from the measured state ``x``
and the plan ``U`` (the previous output, shifted):

1. optionally iLQG from ``U`` (``use_ilqg``), giving ``u_iLQG`` and the precision
   ``Sigma_c,t^-1`` of :func:`ilqg_precision` (``beta`` times ``Quu^-1`` or the
   inverse Schur complement);
2. ``K`` samples around the sampling mean (the previous plan or ``u_iLQG``), the
   zero-noise candidates in the first slots where enabled, and one batched rollout;
3. the KL-control weights of :mod:`into_jax.sampler` with mixing ``k`` (fixed, or the
   agreement rule of :mod:`into_jax.mixing`) at a fixed or ESS-targeted ``lambda``;
4. the weighted mean (or a fallback plan where it is not finite); ``u_0`` is applied
   and the plan shifted.

The methods are configurations of it: :func:`into_jax.mppi.mppi` (no iLQG, ``k = 0``),
:func:`into_jax.naive.naive` (around ``u_iLQG``, ``k = 0``), :func:`into_jax.into.into`
(the paper's Algorithm 1) and :func:`into_jax.adaptive.into_adaptive` (the agreement
rule and an ESS target). :class:`SamplerInfo` is the per-step info of all of them,
:class:`StepSamples` what their ``explain`` returns (:mod:`into_jax.inspection`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp

from into_jax import ilqg as ilqg_lib
from into_jax import sampler, small_linalg
from into_jax.checks import (
    check_beta_max_factor,
    check_choice,
    check_ess_target,
    check_int,
    check_positive,
    check_unit,
    is_traced,
)
from into_jax.controller import Controller, PlanState, make_init, shift_plan
from into_jax.mixing import agreement_mixing
from into_jax.rollout import rollout_batch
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
      diagnostics: :class:`~into_jax.sampler.WeightDiagnostics`: whether the weights
        were greedy (the cheapest sample won) and the spread of ``S/lambda`` against
        the spread of the KL terms.

    ``guard`` (a property): a NaN guard fired, ``fallback`` or iLQG's ``nonfinite``.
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
    diagnostics: sampler.WeightDiagnostics

    @property
    def guard(self) -> jax.Array:
        """A NaN guard fired: ``fallback``, or iLQG met a non-finite derivative or cost."""
        if self.ilqg is None:
            return jnp.asarray(self.fallback, bool)
        return jnp.asarray(self.fallback, bool) | self.ilqg.guard


class StepSamples(NamedTuple):
    """One sampler step, opened up (shapes for ``K`` samples, horizon ``T``).

    What :attr:`Controller.explain <into_jax.controller.Controller>` of a sampling
    controller returns; its ``step`` returns ``(u, PlanState(next_U), info)`` of it.

    Attributes:
      x: the state planned from ``[nx]``. U_prev: the plan before the step ``[T, nu]``.
      U_m: the sampling mean ``[T, nu]`` (previous plan or ``u_iLQG``).
      V: the sampled controls ``[K, T, nu]`` (clipped: what the plant receives; the
        zero-noise candidates first, where enabled).
      X: the sampled state trajectories ``[K, T+1, nx]``.
      costs: inference costs ``S(V_i)`` ``[K]``.
      log_weights, weights: ``[K]``; ess: effective sample size ``1 / sum w^2``.
      U: the weighted mean ``sum_i w_i V_i`` ``[T, nu]``.
      plan: the plan the controller returns (``U``, or its fallback) ``[T, nu]``;
        u: the control applied, ``plan[0]``; next_U: ``plan`` shifted (the next warm start).
      ilqg: iLQG's :class:`~into_jax.ilqg.ILQGResult` (``None`` without iLQG).
      hessian_c: the iLQG precision at ``beta = 1``: ``Quu`` (or its Schur
        complement), symmetrised ``[T, nu, nu]``; ``Sigma_c = beta * inv(hessian_c)``
        (divided by ``beta_factor`` under ``mixing="agreement"``). Zeros without iLQG.
      ilqg_valid: ``hessian_c`` is positive definite and iLQG's backward pass succeeded.
      noise_precision: ``Sigma^-1`` ``[nu, nu]``.
      lambda_, k, beta: the settings the weights were computed with (``k`` is 0
        where ``ilqg_valid`` is false; ``beta`` includes ``beta_factor``).
      info: the step's :class:`SamplerInfo`.
      prediction: the :class:`~into_jax.controller.Prediction` of ``plan`` for the next
        step (``None`` where the state carried none).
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
    info: SamplerInfo
    prediction: Any = None


def ilqg_precision(result: ilqg_lib.ILQGResult, beta: float, covariance: Any):
    """``Sigma_c,t^-1``: ``[T, nu, nu]``, and whether it is finite and PD at every t.

    ``covariance``: ``"quu"``, ``"schur"``, or a traced bool (``True``: ``"schur"``),
    for which both forms are computed and one is selected.
    """
    if sampler.is_traced(covariance):
        (h_q, ok_q), (h_s, ok_s) = (ilqg_precision(result, beta, c) for c in ("quu", "schur"))
        schur = jnp.asarray(covariance, bool)
        return jnp.where(schur, h_s, h_q), jnp.where(schur, ok_s, ok_q)
    H = result.Quu
    if covariance == "schur":
        nx = result.Qxx.shape[-1]
        # A small ridge keeps the solve defined where lxx is singular (zero Q entries).
        ridge = 1e-6 * (1.0 + jnp.trace(result.Qxx, axis1=-2, axis2=-1) / nx)
        Qxx = result.Qxx + ridge[:, None, None] * jnp.eye(nx, dtype=H.dtype)
        Qxu = jnp.swapaxes(result.Qux, -1, -2)
        H = H - result.Qux @ jnp.linalg.solve(Qxx, Qxu)
    H = 0.5 * (H + jnp.swapaxes(H, -1, -2))
    # Unrolled for nu <= 4: no LAPACK call (see into_jax.small_linalg and PERF.md §7).
    pd = jnp.all(jnp.isfinite(small_linalg.cholesky(H)))
    return H / beta, pd & result.backward_pass_ok


def ilqg_config(
    ilqg: ilqg_lib.ILQGParams | None = None, flat: dict[str, Any] | None = None
) -> ilqg_lib.ILQGParams:
    """iLQG's settings, checked: ``ilqg`` with the flat keys ``flat`` replacing its fields.

    Every field goes through :func:`into_jax.ilqg.make_params` (its ``ValueError`` names
    the bad one), whichever way it came: ``ILQGParams(...)``, flat keys, or both.

    Examples:
      >>> from into_jax.ilqg import ILQGParams
      >>> ilqg_config(ILQGParams(iterations=2), {"mu_init": 1e-3})[:2]
      (2, 0.001)
      >>> ilqg_config({"iterations": 2})
      Traceback (most recent call last):
      ...
      TypeError: ilqg: expected an into_jax.ilqg.ILQGParams or None, got dict
    """
    if ilqg is not None and not isinstance(ilqg, ilqg_lib.ILQGParams):
        raise TypeError(
            f"ilqg: expected an into_jax.ilqg.ILQGParams or None, got {type(ilqg).__name__}"
        )
    return ilqg_lib.make_params(**{**(ilqg._asdict() if ilqg else {}), **(flat or {})})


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
    candidates: bool = False,
    ilqg: ilqg_lib.ILQGParams | None = None,
    ilqg_kwargs: dict | None = None,
    ess_target: float | None = None,
    mixing: str = "fixed",
    k_min: float = 0.0,
    adapt_beta: bool = True,
    beta_max_factor: float = 1e3,
    merge_rollouts: bool = True,
    reuse_nominal: bool = True,
) -> Controller:
    """The general sampling controller that MPPI, InTO and naive are made of.

    ``lambda_`` is the fixed temperature; with ``ess_target`` in ``(0, 1]`` it is
    ignored (may be ``None``) and chosen each step. ``mixing="agreement"`` makes
    ``k`` the upper bound ``k_max`` of the adaptive rule (with ``k_min``,
    ``adapt_beta``, ``beta_max_factor``; :mod:`into_jax.adaptive`).

    ``candidates=True`` (beyond the paper) replaces the first samples by zero-noise
    candidates: the shifted previous plan, and ``u_iLQG`` where iLQG runs. They are
    weighted by the same formula as the noisy samples (as if drawn from ``q``), so
    with greedy weights the plan is never worse on ``S`` than the best candidate,
    and the iLQG term can favour ``u_iLQG`` itself. ``num_samples`` counts them: at
    least one noisy sample must remain.

    ``lambda_``, ``beta``, ``k`` and a scalar ``noise_sigma`` may be traced arrays,
    and ``sample_around`` / ``candidates`` / ``covariance`` traced booleans (``True``:
    around ``u_iLQG``; with the candidates; ``"schur"``). Build the controller inside
    the jitted function: one compiled program then serves every value, and a sweep is
    a ``vmap`` over them. Range checks only run on concrete values; with a traced
    ``k`` the iLQG term is always computed.

    ``ilqg``: iLQG's settings (:class:`~into_jax.ilqg.ILQGParams`, checked by
    :func:`~into_jax.ilqg.make_params`; ``None``: its defaults). ``ilqg_kwargs``, flat
    keywords of ``make_params`` (the older spelling), replace fields of ``ilqg``.

    ``merge_rollouts`` (a speed switch; results are the same): when the samples do not
    depend on iLQG (``sample_around="previous"``), roll them out in the same batch as
    iLQG's line search, and take the candidates' trajectories from iLQG itself.
    """
    num_samples = check_int("num_samples", num_samples)
    if ess_target is None:
        lambda_ = check_positive("lambda_", lambda_)
    else:
        ess_target = check_ess_target(ess_target)
    beta = check_positive("beta", beta)
    k = check_unit("k", k)
    # sample_around and candidates may be traced booleans (True: around u_iLQG; with
    # the candidates), so that a sweep over them is one program.
    around_traced = is_traced(sample_around)
    if not around_traced:
        check_choice("sample_around", sample_around, ("previous", "ilqg"))
    if not sampler.is_traced(covariance):  # a traced bool: True is "schur"
        check_choice("covariance", covariance, ("quu", "schur"))
    check_choice("mixing", mixing, ("fixed", "agreement"))
    candidates_traced = is_traced(candidates)
    if not candidates_traced and not isinstance(candidates, bool):
        raise TypeError(f"candidates: expected a bool, got {candidates!r}")
    if mixing == "agreement":
        k_min = check_unit("k_min", k_min)
        if k_min > k:
            raise ValueError(f"k_min: must be <= k (k_max) = {k}, got {k_min}")
        beta_max_factor = check_beta_max_factor(beta_max_factor)
        if not isinstance(adapt_beta, bool):
            raise TypeError(f"adapt_beta: expected a bool, got {adapt_beta!r}")
    # A traced k may be anything in [0, 1]: keep the iLQG term in the program.
    k_on = is_traced(k) or k > 0
    around_ilqg = around_traced or sample_around == "ilqg"
    if (k_on or around_ilqg or mixing == "agreement") and not use_ilqg:
        raise ValueError("k > 0, sample_around='ilqg' or mixing='agreement' needs iLQG")
    candidates_on = candidates_traced or candidates
    num_candidates = (1 + int(use_ilqg)) if candidates_on else 0
    if num_samples <= num_candidates:
        raise ValueError(
            f"num_samples: with candidates=True it counts the {num_candidates} zero-noise "
            f"candidates and must be >= {num_candidates + 1}, got {num_samples}"
        )
    noise = sampler.make_noise(noise_sigma, task.nu)
    params = ilqg_config(ilqg, ilqg_kwargs)
    adaptive_mixing = mixing == "agreement" and k_on

    # Samples around the previous plan do not depend on iLQG: they join its line search
    # in one batched rollout (one sequential pass over the horizon, not two), and the
    # candidates reuse iLQG's own trajectories of U_prev and u_iLQG (no rollout).
    if not isinstance(merge_rollouts, bool):
        raise TypeError(f"merge_rollouts: expected a bool, got {merge_rollouts!r}")
    merged = merge_rollouts and use_ilqg and not around_ilqg
    if not isinstance(reuse_nominal, bool):
        raise TypeError(f"reuse_nominal: expected a bool, got {reuse_nominal!r}")
    predicting = reuse_nominal and use_ilqg
    num_rolled = num_samples - (num_candidates if candidates is True else 0)

    def explain(state: PlanState, x: jax.Array, key: jax.Array) -> StepSamples:
        task.check_state(x)
        task.check_plan(state.U, "state.U")
        U_prev = state.U.astype(x.dtype)
        dtype = x.dtype
        one = jnp.ones((), dtype)
        hessian_c = jnp.zeros((task.horizon, task.nu, task.nu), dtype)
        nominal = {}
        if use_ilqg and state.prediction is not None:
            nominal_traj, reused = ilqg_lib.nominal_trajectory(task, x, U_prev, state.prediction)
            nominal = dict(nominal=nominal_traj, nominal_reused=reused)
        if merged:
            V = sampler.sample_controls(key, U_prev, noise, num_samples, task)
            extra = V[num_samples - num_rolled :]
            result = ilqg_lib.solve(task, x, U_prev, params, extra=extra, **nominal)
        elif use_ilqg:
            result = ilqg_lib.solve(task, x, U_prev, params, **nominal)
        if use_ilqg:
            hessian_c, valid_c = ilqg_precision(result, 1.0, covariance)
            k_eff = jnp.where(valid_c, k, 0.0) if k_on else 0.0
            if around_traced:
                U_m = jnp.where(jnp.asarray(sample_around, bool), result.U, U_prev)
            else:
                U_m = result.U if around_ilqg else U_prev
            u_c = result.U if k_on else None
            info_ilqg = ilqg_lib.ILQGInfo.of(result)
            backup = result.U
            ilqg_used = valid_c & k_on & (jnp.asarray(k) > 0)
        else:
            result, valid_c, k_eff, u_c, info_ilqg = None, jnp.zeros((), bool), 0.0, None, None
            U_m, backup, ilqg_used = U_prev, U_prev, jnp.zeros((), bool)
        if not merged:
            V = sampler.sample_controls(key, U_m, noise, num_samples, task)
        if candidates_on:
            use = jnp.asarray(candidates, bool)
            V = V.at[0].set(jnp.where(use, task.clip_controls(U_prev), V[0]))
            if use_ilqg:
                V = V.at[1].set(jnp.where(use, result.U, V[1]))
        if merged:
            trajs = result.extra
            if num_rolled < num_samples:  # static candidates: iLQG's own trajectories
                cands = jax.tree.map(
                    lambda a, b: jnp.stack([a, b]), result.nominal, result.trajectory
                )
                trajs = jax.tree.map(lambda c, r: jnp.concatenate([c, r]), cands, trajs)
            elif candidates_on:  # traced candidates: every slot was rolled out
                for i, t in enumerate((result.nominal, result.trajectory)):
                    trajs = jax.tree.map(
                        lambda a, b, i=i: a.at[i].set(jnp.where(use, b, a[i])), trajs, t
                    )
        else:
            trajs = rollout_batch(task, x, V)
        # Sample i's trajectory is trajs[i], whichever way (merged, candidates) it came.
        chex.assert_shape(V, (num_samples, task.horizon, task.nu))
        chex.assert_shape(trajs.U, V.shape)
        chex.assert_shape(trajs.X, (num_samples, task.horizon + 1, task.nx))
        S = trajs.inference_cost
        beta_eff = beta * one
        if adaptive_mixing:
            S_c = result.trajectory.inference_cost  # S(u_iLQG), from iLQG's own rollout
            mix = agreement_mixing(
                S,
                S_c,
                k_max=k,
                k_min=k_min,
                adapt_beta=adapt_beta,
                beta_max_factor=beta_max_factor,
            )
            k_eff = jnp.where(valid_c, mix.k, 0.0)
            beta_factor = mix.beta_factor
        else:
            beta_factor = one
        beta_eff = beta_eff * beta_factor
        out = sampler.weigh(
            S,
            V,
            U_m,
            noise,
            lambda_,
            k_eff,
            u_c,
            None if u_c is None else hessian_c / beta_eff,
            ess_target,
        )
        plan = jnp.where(out.valid, out.U, backup)
        plan = jnp.where(jnp.all(jnp.isfinite(plan)), plan, U_prev)
        chex.assert_shape(plan, U_prev.shape)
        prediction = None
        if nominal:
            # The plan's own trajectory, where the plan is the heaviest sample (one-hot
            # weights) or iLQG's plan (the fallback), bit for bit; else none is valid.
            heaviest = jax.tree.map(lambda a: a[jnp.argmax(out.weights)], trajs)
            from_sample = jnp.all(heaviest.U == plan)
            traj = jax.tree.map(
                lambda a, b: jnp.where(from_sample, a, b), heaviest, result.trajectory
            )
            prediction = ilqg_lib.predict(traj, plan)
        info = SamplerInfo(
            weights=out.weights,
            ess=out.ess,
            sample_costs=out.costs,
            ilqg=info_ilqg,
            ilqg_used=ilqg_used,
            fallback=~out.valid,
            lambda_=out.lambda_,
            num_excluded=out.num_excluded,
            k=jnp.asarray(k_eff, dtype),
            beta_factor=beta_factor,
            diagnostics=out.diagnostics,
        )
        return StepSamples(
            x=x,
            U_prev=U_prev,
            U_m=U_m,
            V=V,
            X=trajs.X,
            costs=S,
            log_weights=out.log_weights,
            weights=out.weights,
            ess=out.ess,
            U=out.U,
            plan=plan,
            u=plan[0],
            next_U=shift_plan(plan),
            ilqg=result,
            hessian_c=hessian_c,
            ilqg_valid=valid_c,
            noise_precision=noise.precision.astype(dtype),
            lambda_=out.lambda_.astype(dtype),
            k=jnp.asarray(k_eff, dtype),
            beta=jnp.asarray(beta_eff, dtype),
            info=info,
            prediction=prediction,
        )

    def step(state: PlanState, x: jax.Array, key: jax.Array):
        s = explain(state, x, key)
        return s.u, PlanState(U=s.next_U, prediction=s.prediction), s.info

    return Controller(make_init(task, predict=predicting), step, explain)
