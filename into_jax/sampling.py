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

import functools
import inspect
from collections.abc import Callable
from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np

from into_jax import ilqg as ilqg_lib
from into_jax import lqr, sampler, small_linalg, splines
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
from into_jax.precision import precise
from into_jax.rollout import batched_start, rollout_batch, rollout_feedback
from into_jax.splines import KnotBasis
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
      decision: :class:`~into_jax.sampler.Decision`: which kind of sample carried the
        largest weight (the previous-plan or ``u_iLQG`` candidate, a sample from ``q``
        or from ``C``), whether the Gaussian terms moved the pick off ``argmin S``, and
        their share of the log-weights' spread.
      beta: the ``beta`` of the iLQG term this step (the rule's choice under
        ``beta_rule``; with ``beta_factor``).
      mixture_used: some samples came from ``C`` and the weights used the mixture.
      polished: the plan is iLQG's polish of the sampler's plan (``polish=True``).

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
    decision: sampler.Decision | None = None
    beta: jax.Array | None = None
    mixture_used: jax.Array | bool = False
    polished: jax.Array | bool = False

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
      proposal, share: the mixture proposal the samples were drawn from,
        ``(1-share) q + share C`` (:func:`~into_jax.sampler.mixture_correction`);
        ``None`` and 0 where every noisy sample came from ``q``.
      knots: the :class:`~into_jax.splines.KnotBasis` the samples were drawn over
        (``knots=n``: ``U_m`` and the noisy samples are plans of its knots, the
        densities are over the knots); ``None``: per step.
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
    proposal: sampler.ILQGProposal | sampler.KnotProposal | None = None
    share: Any = 0.0
    knots: KnotBasis | None = None


def ilqg_precision(result: ilqg_lib.ILQGResult, beta: float, covariance: Any):
    """``Sigma_c,t^-1``: ``[T, nu, nu]``, and whether it is finite and PD at every t.

    ``covariance``: ``"quu"``, ``"schur"``, or a traced bool (``True``: ``"schur"``),
    for which both forms are computed and one is selected.
    """
    return _precision(result.Quu, result.Qux, result.Qxx, result.backward_pass_ok, beta, covariance)


def _precision(Quu, Qux, Qxx, ok, beta, covariance):
    """:func:`ilqg_precision` from a backward pass's ``Quu [T, nu, nu]``, ``Qux [T, nu,
    nx]``, ``Qxx [T, nx, nx]`` and its success ``ok``."""
    if is_traced(covariance):
        (h_q, ok_q), (h_s, ok_s) = (
            _precision(Quu, Qux, Qxx, ok, beta, c) for c in ("quu", "schur")
        )
        schur = jnp.asarray(covariance, bool)
        return jnp.where(schur, h_s, h_q), jnp.where(schur, ok_s, ok_q)
    H = Quu
    if covariance == "schur":
        nx = Qxx.shape[-1]
        # A small ridge keeps the solve defined where lxx is singular (zero Q entries).
        ridge = 1e-6 * (1.0 + jnp.trace(Qxx, axis1=-2, axis2=-1) / nx)
        Qxx = Qxx + ridge[:, None, None] * jnp.eye(nx, dtype=H.dtype)
        Qxu = jnp.swapaxes(Qux, -1, -2)
        H = H - Qux @ jnp.linalg.solve(Qxx, Qxu)
    H = 0.5 * (H + jnp.swapaxes(H, -1, -2))
    # Unrolled for nu <= 4: no LAPACK call (into_jax.small_linalg; docs/PERF.md).
    pd = jnp.all(jnp.isfinite(small_linalg.cholesky(H)))
    return H / beta, pd & ok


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


def _flag(name: str, value: Any) -> tuple[bool, Any]:
    """A switch that may be traced: ``(maybe, on)``.

    ``maybe``: the switch can be on (static: its value; traced: ``True``), which
    decides what the program computes; ``on``: its value, a Python bool or a traced
    ``[]`` bool, which decides what is used.
    """
    if is_traced(value):
        return True, jnp.asarray(value, bool)
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name}: expected a bool, got {value!r}")
    return bool(value), bool(value)


def _select(on: Any, a: Any, b: Any) -> Any:
    """``a`` where ``on`` else ``b``, leaf by leaf; a static ``on`` picks without a ``where``."""
    if on is True:
        return a
    if on is False:
        return b
    return jax.tree.map(lambda x, y: jnp.where(on, x, y), a, b)


def _not(a: Any) -> Any:
    """``not a`` for a switch that may be traced."""
    return (not a) if isinstance(a, bool) else jnp.logical_not(a)


def _and(a: Any, b: Any) -> Any:
    """``a and b`` for switches that may be traced (static where both are)."""
    if a is False or b is False:
        return False
    if a is True:
        return b
    if b is True:
        return a
    return jnp.logical_and(a, b)


class _Config(NamedTuple):
    """The checked, resolved settings of :func:`sampler_controller`.

    The ``*_maybe`` fields are static (what the program computes); the ``*_on`` fields
    are Python bools or traced ``[]`` bools (what it uses). ``num_active`` is ``None``
    (all ``num_samples`` samples count) or an int or traced ``[]`` int.
    """

    num_samples: int
    num_active: Any
    lambda_: Any
    k: Any
    beta: Any
    noise: sampler.Noise
    params: Any
    covariance: Any
    ess_target: Any
    ilqg_maybe: bool
    ilqg_on: Any
    around_maybe: bool
    around_on: Any
    candidates_maybe: bool
    candidates_on: Any
    greedy_on: Any
    ilqg_plan_on: Any
    polish_maybe: bool
    polish_on: Any
    share: Any
    share_maybe: bool
    feedback_c: bool
    temperature: str
    beta_rule: str
    kl_ratio: Any
    beta_ess_target: Any
    k_on: bool
    merged: bool
    static_candidates: bool
    merge_rollouts: bool
    predicting: bool
    adaptive_mixing: bool
    mixing: dict
    basis: KnotBasis | None


def _weight_rules(kw: dict, ess_target) -> tuple[Any, Any, Any, Any]:
    """The checked ``temperature``, ``beta_rule``, ``kl_ratio`` and ``beta_ess_target``.

    ``temperature`` and ``beta_rule`` may be traced bools (``True``: ``"normalized"``;
    ``"ratio"``)."""
    temperature, beta_rule = kw["temperature"], kw["beta_rule"]
    if not is_traced(temperature):
        check_choice("temperature", temperature, sampler.TEMPERATURES)
    if not is_traced(beta_rule):
        check_choice("beta_rule", beta_rule, sampler.BETA_RULES)
    kl_ratio = check_positive("kl_ratio", kw["kl_ratio"])
    beta_ess_target = kw["beta_ess_target"]
    if isinstance(beta_rule, str) and beta_rule == "ess":
        if beta_ess_target is None:
            raise ValueError("beta_ess_target: beta_rule='ess' needs a target in (0, 1]")
        beta_ess_target = check_ess_target(beta_ess_target)
    if (is_traced(beta_rule) or beta_rule != "fixed") and ess_target is not None:
        raise ValueError(
            f"beta_rule: {beta_rule!r} needs a fixed lambda_ (ess_target=None): an "
            "ESS-targeted lambda and beta would chase the same target"
        )
    return temperature, beta_rule, kl_ratio, beta_ess_target


def _agreement_settings(kw: dict, k) -> dict:
    """The checked settings of ``mixing="agreement"`` (:mod:`into_jax.adaptive`)."""
    mix = {"k_min": check_unit("k_min", kw["k_min"])}
    if not is_traced(k) and mix["k_min"] > k:
        raise ValueError(f"k_min: must be <= k (k_max) = {k}, got {mix['k_min']}")
    mix["beta_max_factor"] = check_beta_max_factor(kw["beta_max_factor"])
    if not isinstance(kw["adapt_beta"], bool):
        raise TypeError(f"adapt_beta: expected a bool, got {kw['adapt_beta']!r}")
    mix["adapt_beta"] = kw["adapt_beta"]
    return mix


def _check_ilqg_needs(ilqg_maybe: bool, used: dict[str, bool]) -> None:
    """``use_ilqg`` must be on where a setting in ``used`` (its name: whether it is
    set) needs iLQG's solution."""
    needs = [name for name, on in used.items() if on]
    if needs and not ilqg_maybe:
        raise ValueError(f"use_ilqg: {', '.join(needs)} needs iLQG (use_ilqg=True)")


def _check_counts(num_samples, num_active, num_candidates: int, greedy_on) -> None:
    """Enough samples for the candidates, and one more for a weighted mean (predictive
    sampling may keep only its candidates)."""
    fewest = max(num_candidates + (0 if greedy_on is True else 1), 1)
    for name, count in (("num_samples", num_samples), ("num_active", num_active)):
        if isinstance(count, int) and count < fewest:
            raise ValueError(
                f"{name}: with candidates=True it counts the {num_candidates} zero-noise "
                f"candidates and must be >= {fewest}, got {count}"
            )


def _configure(task: Task, kw: dict) -> _Config:
    """Checks :func:`sampler_controller`'s settings and resolves the switches."""
    num_samples = check_int("num_samples", kw["num_samples"])
    num_active = kw["num_active"]
    if num_active is not None and not is_traced(num_active):
        num_active = check_int("num_active", num_active)
        if num_active > num_samples:
            raise ValueError(
                f"num_active: must be <= num_samples = {num_samples}, got {num_active}"
            )
    ess_target, lambda_ = kw["ess_target"], kw["lambda_"]
    if ess_target is None:
        lambda_ = check_positive("lambda_", lambda_)
    else:
        ess_target = check_ess_target(ess_target)
    beta = check_positive("beta", kw["beta"])
    k = check_unit("k", kw["k"])
    ilqg_maybe, ilqg_on = _flag("use_ilqg", kw["use_ilqg"])
    sample_around = kw["sample_around"]
    if is_traced(sample_around):  # a traced bool: True is "ilqg"
        around_maybe, around_on = True, jnp.asarray(sample_around, bool)
    else:
        check_choice("sample_around", sample_around, ("previous", "ilqg"))
        around_maybe = around_on = sample_around == "ilqg"
    covariance = kw["covariance"]
    if not is_traced(covariance):  # a traced bool: True is "schur"
        check_choice("covariance", covariance, ("quu", "schur"))
    mixing = kw["mixing"]
    check_choice("mixing", mixing, ("fixed", "agreement"))
    candidates_maybe, candidates_on = _flag("candidates", kw["candidates"])
    greedy_maybe, greedy_on = _flag("greedy", kw["greedy"])
    ilqg_plan_maybe, ilqg_plan_on = _flag("plan_from_ilqg", kw["plan_from_ilqg"])
    polish_maybe, polish_on = _flag("polish", kw["polish"])
    try:
        share = sampler.check_share(kw["proposal_share"])
    except (TypeError, ValueError) as err:  # named as the controller's keyword
        raise type(err)(str(err).replace("share:", "proposal_share:", 1)) from None
    share_maybe = is_traced(share) or share > 0
    temperature, beta_rule, kl_ratio, beta_ess_target = _weight_rules(kw, ess_target)
    mix = _agreement_settings(kw, k) if mixing == "agreement" else {}
    # A traced k may be anything in [0, 1]: keep the iLQG term in the program.
    k_on = is_traced(k) or k > 0
    _check_ilqg_needs(
        ilqg_maybe,
        {
            "k > 0": k_on,
            "sample_around='ilqg'": around_maybe,
            "mixing='agreement'": mixing == "agreement",
            "plan_from_ilqg": ilqg_plan_maybe,
            "polish": polish_maybe,
            "proposal_share > 0": share_maybe,
            f"beta_rule={beta_rule!r}": is_traced(beta_rule) or beta_rule != "fixed",
        },
    )
    num_candidates = (1 + int(ilqg_maybe)) if candidates_maybe else 0
    _check_counts(num_samples, num_active, num_candidates, greedy_on)
    for name in ("merge_rollouts", "reuse_nominal", "proposal_feedback"):
        if not isinstance(kw[name], bool):
            raise TypeError(f"{name}: expected a bool, got {kw[name]!r}")
    knots = splines.check_knots(kw["knots"], task.horizon)
    basis = splines.make_basis(task.horizon, knots, kw["interpolation"])
    if knots is not None and share_maybe and kw["proposal_feedback"]:
        raise ValueError(
            "proposal_feedback: samples from C under iLQG's feedback policy "
            f"(proposal_feedback=True) are not plans of the knots; with knots={knots} "
            "pass proposal_feedback=False (C restricted to the knots, drawn open loop) "
            "or proposal_share=0"
        )
    return _Config(
        num_samples=num_samples,
        num_active=num_active,
        lambda_=lambda_,
        k=k,
        beta=beta,
        noise=sampler.make_noise(kw["noise_sigma"], task.nu),
        params=ilqg_config(kw["ilqg"]),
        covariance=covariance,
        ess_target=ess_target,
        ilqg_maybe=ilqg_maybe,
        ilqg_on=ilqg_on,
        around_maybe=around_maybe,
        around_on=around_on,
        candidates_maybe=candidates_maybe,
        candidates_on=candidates_on,
        greedy_on=greedy_on,
        ilqg_plan_on=ilqg_plan_on,
        polish_maybe=polish_maybe,
        polish_on=polish_on,
        share=share,
        share_maybe=share_maybe,
        feedback_c=kw["proposal_feedback"],
        temperature=temperature,
        beta_rule=beta_rule,
        kl_ratio=kl_ratio,
        beta_ess_target=beta_ess_target,
        k_on=k_on,
        # Samples around the previous plan do not depend on iLQG: they join its line
        # search in one batched rollout (one sequential pass over the horizon, not two).
        # Samples from C under iLQG's feedback policy need only its backward pass, so
        # they join too; open-loop samples around u_iLQG wait for the line search.
        # Over knots the candidates are projections (u_iLQG's waits for the line
        # search), so every sample is rolled out after iLQG.
        merged=kw["merge_rollouts"]
        and ilqg_maybe
        and not around_maybe
        and (not share_maybe or kw["proposal_feedback"])
        and basis is None,
        # Static candidates with a static iLQG take their trajectories from iLQG itself
        # (no rollout); otherwise every slot is rolled out and the candidates' rows are
        # replaced where they are used.
        static_candidates=candidates_on is True and ilqg_on is True,
        merge_rollouts=kw["merge_rollouts"],
        predicting=kw["reuse_nominal"] and ilqg_maybe,
        adaptive_mixing=mixing == "agreement" and k_on,
        mixing=mix,
        basis=basis,
    )


class _ILQGStage(NamedTuple):
    """iLQG's part of one step (zeros and ``None`` where iLQG does not run)."""

    result: ilqg_lib.ILQGResult | None
    hessian_c: jax.Array
    valid_c: Any
    info: ilqg_lib.ILQGInfo | None


def _ilqg_stage(task, cfg: _Config, state, x, U_prev, extra) -> _ILQGStage:
    """Runs iLQG from ``U_prev`` (with the noisy samples ``extra`` in its line search
    where merged) and builds the precision ``Sigma_c^-1`` at ``beta = 1``."""
    dtype = x.dtype
    if not cfg.ilqg_maybe:
        zeros = jnp.zeros((task.horizon, task.nu, task.nu), dtype)
        return _ILQGStage(None, zeros, jnp.zeros((), bool), None)
    nominal = {}
    if state.prediction is not None:
        traj, reused = ilqg_lib.nominal_trajectory(task, x, U_prev, state.prediction)
        nominal = dict(nominal=traj, nominal_reused=reused)
    members = {"extra_members" if callable(extra) else "extra": extra}
    result = ilqg_lib.solve(task, x, U_prev, cfg.params, **members, **nominal)
    hessian_c, valid_c = ilqg_precision(result, 1.0, cfg.covariance)
    info = ilqg_lib.ILQGInfo.of(result)
    if cfg.ilqg_on is not True:  # a variant without iLQG reports none of its guards
        off = _not(cfg.ilqg_on)
        info = info._replace(
            nonfinite=info.nonfinite & cfg.ilqg_on,
            nominal_reused=jnp.asarray(info.nominal_reused, bool) & cfg.ilqg_on,
            converged=info.converged | off,
        )
    return _ILQGStage(result, hessian_c, valid_c, info)


def _insert_candidates(task, cfg: _Config, V, U_prev, U_ilqg):
    """The zero-noise candidates in slots 0 (the previous plan) and 1 (``u_iLQG``)."""
    if not cfg.candidates_maybe:
        return V
    V = V.at[0].set(_select(cfg.candidates_on, task.clip_controls(U_prev), V[0]))
    if cfg.ilqg_maybe and U_ilqg is not None:
        use = _and(cfg.candidates_on, cfg.ilqg_on)
        if cfg.basis is not None:  # u_iLQG's projection onto the knots may leave the bounds
            U_ilqg = task.clip_controls(U_ilqg)
        V = V.at[1].set(_select(use, U_ilqg, V[1]))
    return V


def _knot_plans(cfg: _Config, stage: _ILQGStage, U_prev, U_ilqg):
    """The previous plan and ``u_iLQG`` as plans of the knots (``knots=n``):
    ``Phi Phi^+ U_prev``, and ``Phi theta_c`` with ``theta_c`` the ``Quu``-weighted
    projection of ``u_iLQG`` (the mean of iLQG's ``c`` restricted to the knots) where
    ``c`` is valid, else ``Phi Phi^+ u_iLQG``. ``U_ilqg`` may be ``None`` (no iLQG)."""
    basis = cfg.basis
    prev = splines.interpolate(basis, splines.project(basis, U_prev))
    if U_ilqg is None:
        return prev, None
    H = jnp.where(jnp.isfinite(stage.hessian_c), stage.hessian_c, 0.0)
    theta = splines.weighted_projection(basis, U_ilqg, H).theta
    theta = jnp.where(stage.valid_c, theta, splines.project(basis, U_ilqg))
    return prev, splines.interpolate(basis, theta)


def _candidate_trajectories(cfg: _Config, trajs, result):
    """The candidates' rows of the rolled-out ``trajs`` replaced by iLQG's own
    trajectories (the nominal, ``u_iLQG``) where iLQG ran and the samples joined its
    line search, as a variant's own program takes them."""
    if cfg.basis is not None:  # the candidates are projections, rolled out themselves
        return trajs
    use = _and(_and(cfg.candidates_on, cfg.ilqg_on), _not(cfg.around_on))
    if is_traced(cfg.share) and not cfg.feedback_c:  # open-loop C samples roll their own
        use = _and(use, jnp.asarray(cfg.share) <= 0)
    if use is False:
        return trajs
    for i, t in enumerate((result.nominal, result.trajectory)):
        trajs = jax.tree.map(lambda a, b, i=i: a.at[i].set(_select(use, b, a[i])), trajs, t)
    return trajs


class _Draw(NamedTuple):
    """How the ``K`` slots of one step are filled (every field may be traced).

    ``kinds [K]`` (``sampler.KIND_*``), the mixture share ``share`` the weights use
    (``num_c / num_noisy``), and the proposal ``C`` (``None`` without iLQG)."""

    kinds: jax.Array
    share: Any
    proposal: sampler.ILQGProposal | None


# The step size of the samples from C under iLQG's feedback policy: the Newton step, whose
# control given the state x is the minimiser of iLQG's quadratic model of Q, the model
# whose curvature Quu is C's precision (docs/DESIGN.md, "The mixture proposal").
C_ALPHA = 1.0


def _slot_kinds(cfg: _Config, c_valid) -> tuple[jax.Array, Any]:
    """``(kinds [K], share)``: which slots are candidates, samples from ``q`` and
    samples from ``C``, given whether ``C`` is valid (``[]`` bool).

    Slot 0 is the previous-plan candidate and slot 1 the ``u_iLQG`` candidate where
    enabled; of the other active slots, the last ``num_c = floor(s * num_noisy)``
    (fewer than all) come from ``C`` (:func:`sampler.split_mixture`'s rule) where
    ``C`` is valid; the rest from ``q``."""
    K = cfg.num_samples
    n_active = K if cfg.num_active is None else cfg.num_active
    cand = cfg.candidates_on if cfg.candidates_maybe else False
    ilqg_cand = _and(cand, cfg.ilqg_on) if cfg.ilqg_maybe else False
    slots = jnp.arange(K)
    kinds = jnp.full((K,), sampler.KIND_Q, jnp.int32)
    share = 0.0
    if cfg.share_maybe:
        n_noisy = n_active - jnp.asarray(cand, jnp.int32) - jnp.asarray(ilqg_cand, jnp.int32)
        num_c = jnp.floor(jnp.asarray(cfg.share, jnp.float32) * n_noisy + 1e-6).astype(jnp.int32)
        num_c = jnp.clip(num_c, 0, n_noisy - 1)
        num_c = jnp.where(c_valid & jnp.asarray(cfg.ilqg_on), num_c, 0)
        from_c = (slots >= n_active - num_c) & (slots < n_active)
        kinds = jnp.where(from_c, sampler.KIND_C, kinds)
        share = num_c / jnp.maximum(n_noisy, 1)
    if cand is not False:
        kinds = kinds.at[0].set(jnp.where(jnp.asarray(cand), sampler.KIND_PREVIOUS, kinds[0]))
    if ilqg_cand is not False:
        kinds = kinds.at[1].set(jnp.where(jnp.asarray(ilqg_cand), sampler.KIND_ILQG, kinds[1]))
    return kinds, share


def _c_factor(cfg: _Config, H: jax.Array, ok, beta) -> tuple[jax.Array, jax.Array]:
    """``(L, valid)``: the Cholesky factor of C's precision ``H = L L'`` at ``beta = 1``
    ``[T, nu, nu]`` (the identity where not valid), and whether C is a distribution:
    ``H`` positive definite, ``ok`` (the backward pass succeeded), ``beta`` finite and
    positive, iLQG on."""
    L = small_linalg.cholesky(H)
    b = jnp.asarray(beta, H.dtype)
    valid = jnp.all(jnp.isfinite(L)) & ok & jnp.isfinite(b) & (b > 0) & jnp.asarray(cfg.ilqg_on)
    eye = jnp.broadcast_to(jnp.eye(H.shape[-1], dtype=H.dtype), H.shape)
    return jnp.where(valid, L, eye), valid


def _feedback_members(cfg: _Config, key, V: jax.Array, beta):
    """``(U_nominal, bp) -> ExtraMembers`` of the ``K`` slots ``V [K, T, nu]`` (drawn
    from ``q``): the slots from C follow iLQG's feedback policy with noise,
    ``u_t = clip(U_t + e_t + C_ALPHA k_t + K_t (x_t - X_t))``, ``e_t ~ N(0, beta
    H_t^-1)`` with ``H`` C's precision of that backward pass; every other slot is its
    open-loop plan. The C slots take their draws in order (``fold_in(key, 1)``, the
    first C slot the first draw), as the open-loop C samples do."""
    K = V.shape[0]

    def members(U_nominal, bp):
        H, ok = _precision(bp.Quu, bp.Qux, bp.Qxx, bp.success, 1.0, cfg.covariance)
        L, valid = _c_factor(cfg, H, ok, beta)
        kinds, _ = _slot_kinds(cfg, valid)
        from_c = kinds == sampler.KIND_C
        e = sampler.ilqg_noise(jax.random.fold_in(key, 1), L.astype(V.dtype), beta, K)
        e = e[jnp.clip(jnp.arange(K) - jnp.argmax(from_c), 0, K - 1)]
        c = from_c[:, None, None]
        zero = ilqg_lib.open_loop_members(V, bp.K.shape[-1])
        return ilqg_lib.ExtraMembers(
            U=jnp.where(c, U_nominal + e, V),
            K=jnp.where(c[..., None], bp.K, zero.K),
            k=jnp.where(c, bp.k, zero.k),
            alpha=jnp.where(from_c, jnp.asarray(C_ALPHA, V.dtype), zero.alpha),
        )

    return members


def _sliced(members: Callable, first: int) -> Callable:
    """``members`` without its first ``first`` slots (the candidates iLQG rolls out itself)."""
    return lambda U_nominal, bp: jax.tree.map(lambda a: a[first:], members(U_nominal, bp))


def _draw_plan(cfg: _Config, stage: _ILQGStage, beta, X: jax.Array | None = None) -> _Draw:
    """The slots' kinds (:func:`_slot_kinds`) and the proposal ``C`` the weights use.

    Open loop (``proposal_feedback=False``): ``C = N(u_iLQG, beta H^-1)``. Under
    iLQG's feedback policy: C's mean for each sample is the policy's control along
    that sample's own states ``X [K, T+1, nx]`` (:func:`into_jax.ilqg.policy_controls`),
    valid where the last backward pass succeeded."""
    if not cfg.share_maybe:
        return _Draw(kinds=_slot_kinds(cfg, False)[0], share=0.0, proposal=None)
    result = stage.result
    if cfg.feedback_c:
        L, valid = _c_factor(cfg, stage.hessian_c, stage.valid_c & result.policy.valid, beta)
        b = jnp.asarray(beta, L.dtype)
        proposal = sampler.ILQGProposal(
            mean=ilqg_lib.policy_controls(result.policy, X, C_ALPHA),
            chol=L,
            beta=jnp.where(valid, b, jnp.ones_like(b)),
            valid=valid,
        )
    elif cfg.basis is not None:  # C restricted to the knots' plans
        proposal = sampler.knot_proposal(cfg.basis, result.U, stage.hessian_c, beta)
    else:
        proposal = sampler.ilqg_proposal(result.U, stage.hessian_c, beta)
    kinds, share = _slot_kinds(cfg, proposal.valid)
    return _Draw(kinds=kinds, share=share, proposal=proposal)


def _samples_stage(task, cfg: _Config, x, key, U_prev, stage: _ILQGStage, V_merged):
    """The samples ``V [K, T, nu]``, their sampling mean, their trajectories and how
    the slots were filled (:class:`_Draw`)."""
    result = stage.result
    U_ilqg = None if result is None else result.U
    feedback = cfg.share_maybe and cfg.feedback_c
    if cfg.merged:  # rolled out in iLQG's line-search batch
        V = _insert_candidates(task, cfg, V_merged, U_prev, U_ilqg)
        if cfg.static_candidates:  # iLQG's own trajectories of U_prev and u_iLQG
            cands = jax.tree.map(lambda a, b: jnp.stack([a, b]), result.nominal, result.trajectory)
            trajs = jax.tree.map(lambda c, r: jnp.concatenate([c, r]), cands, result.extra)
        else:
            trajs = _candidate_trajectories(cfg, result.extra, result)
        draw = _draw_plan(cfg, stage, cfg.beta, trajs.X)
        if feedback:  # the C slots' controls are what the feedback policy applied
            V = jnp.where((draw.kinds == sampler.KIND_C)[:, None, None], trajs.U, V)
        return V, U_prev, trajs, draw
    if cfg.basis is not None:  # the candidates and the sampling mean are plans of the knots
        U_prev, U_ilqg = _knot_plans(cfg, stage, U_prev, U_ilqg)
    if result is None:
        U_m = U_prev
    else:
        U_m = _select(_and(cfg.around_on, cfg.ilqg_on), U_ilqg, U_prev)
    V = sampler.sample_controls(key, U_m, cfg.noise, cfg.num_samples, task, knots=cfg.basis)
    if feedback:
        V = _insert_candidates(task, cfg, V, U_prev, U_ilqg)
        policy = result.policy
        bp = lqr.BackwardPass(
            k=policy.k,
            K=policy.K,
            Quu=result.Quu,
            Qux=result.Qux,
            Qxx=result.Qxx,
            free=jnp.ones(policy.k.shape, bool),
            expected=jnp.zeros(2, V.dtype),
            success=policy.valid,
        )
        m = _feedback_members(cfg, key, V, cfg.beta)(policy.U, bp)
        trajs = jax.vmap(rollout_feedback, in_axes=(None, 0, 0, None, 0, 0, 0))(
            task, batched_start(x, V.shape[0]), m.U, policy.X, m.K, m.k, m.alpha
        )
        draw = _draw_plan(cfg, stage, cfg.beta, trajs.X)
        V = jnp.where((draw.kinds == sampler.KIND_C)[:, None, None], trajs.U, V)
    else:
        draw = _draw_plan(cfg, stage, cfg.beta)
        if draw.proposal is not None:
            # The C slots take C's draws in order (the first C slot its first draw).
            K = cfg.num_samples
            from_c = draw.kinds == sampler.KIND_C
            first = jnp.argmax(from_c)
            V_c = sampler.sample_ilqg(jax.random.fold_in(key, 1), draw.proposal, K, knots=cfg.basis)
            V_c = task.clip_controls(V_c.astype(V.dtype))[jnp.clip(jnp.arange(K) - first, 0, K - 1)]
            V = jnp.where(from_c[:, None, None], V_c, V)
        V = _insert_candidates(task, cfg, V, U_prev, U_ilqg)
        trajs = rollout_batch(task, x, V)
    traced_merge = (cfg.around_maybe and cfg.around_on is not True) or (
        is_traced(cfg.share) and not cfg.feedback_c
    )
    if traced_merge and cfg.merge_rollouts and result is not None:
        # A traced sample_around or proposal_share: a variant whose own program merges
        # its samples into iLQG's line search takes its candidates' trajectories from
        # iLQG, as that program does.
        trajs = _candidate_trajectories(cfg, trajs, result)
    return V, U_m, trajs, draw


def _choices(value: Any, pair: tuple[str, str]) -> list[tuple[str, Any]]:
    """``[(choice, on)]``: a static string is its one choice; a traced bool (True: the
    second of ``pair``) gives both, each with the condition it is used under."""
    if isinstance(value, str):
        return [(value, True)]
    on = jnp.asarray(value, bool)
    return [(pair[0], jnp.logical_not(on)), (pair[1], on)]


def _greedy(out: sampler.SampleStep, V: jax.Array, kinds: jax.Array) -> sampler.SampleStep:
    """Predictive sampling's pick: all weight on the finite sample of least cost."""
    j = out.decision.cheapest
    finite = jnp.isfinite(out.costs) & jnp.isfinite(out.log_weights)
    w = jax.nn.one_hot(j, V.shape[0], dtype=out.weights.dtype)
    valid = jnp.any(finite) & jnp.all(jnp.isfinite(V[j]))
    one = jnp.ones_like(out.ess)
    d = out.diagnostics._replace(greedy=jnp.ones((), bool), max_weight=one)
    decision = out.decision._replace(
        winner=j, winner_kind=kinds[j], pick_changed=jnp.zeros((), bool), ess=one
    )
    return out._replace(U=V[j], weights=w, ess=one, valid=valid, diagnostics=d, decision=decision)


def _weights_stage(task, cfg: _Config, stage: _ILQGStage, V, U_m, trajs, draw: _Draw):
    """The importance weights of the samples and their mean (:func:`sampler.weigh`),
    from per-step costs (well conditioned on any cost scale)."""
    dtype = V.dtype
    one = jnp.ones((), dtype)
    S = trajs.inference_cost
    S_steps = sampler.per_step_costs(trajs.running_costs, trajs.contact_costs, trajs.terminal_cost)
    K = cfg.num_samples
    if cfg.num_active is not None:  # padding rows of a batch of variants weigh nothing
        active = jnp.arange(K) < cfg.num_active
        S = jnp.where(active, S, jnp.inf)
        S_steps = jnp.where(active[:, None], S_steps, jnp.inf)
    result = stage.result
    k_eff = _select(_and(stage.valid_c, cfg.ilqg_on), cfg.k, 0.0) if cfg.k_on else 0.0
    u_c = result.U if cfg.k_on else None
    beta_factor = one
    if cfg.adaptive_mixing:
        mix = agreement_mixing(S, result.trajectory.inference_cost, k_max=cfg.k, **cfg.mixing)
        k_eff = jnp.where(stage.valid_c, mix.k, 0.0)
        beta_factor = mix.beta_factor
    beta_eff = cfg.beta * one * beta_factor
    # Where iLQG's Hessian is unusable k is 0; zeros keep 0 * its term finite.
    hessian_c = None
    if u_c is not None:
        hessian_c = jnp.where(jnp.isfinite(stage.hessian_c), stage.hessian_c, 0.0)

    def weigh(temperature: str, beta_rule: str) -> sampler.SampleStep:
        return sampler.weigh(
            S_steps,
            V,
            U_m,
            cfg.noise,
            cfg.lambda_,
            k_eff,
            u_c,
            None,
            cfg.ess_target,
            temperature=temperature,
            hessian_c=hessian_c,
            beta=None if u_c is None else beta_eff,
            beta_rule=beta_rule,
            kl_ratio=cfg.kl_ratio,
            beta_ess_target=cfg.beta_ess_target,
            proposal=draw.proposal,
            share=draw.share,
            kinds=draw.kinds,
            knots=cfg.basis,
        )

    # A traced temperature or beta rule weighs every combination and picks one (the
    # weights are cheap beside the rollouts).
    temps = _choices(cfg.temperature, sampler.TEMPERATURES[:2])
    rules = _choices(cfg.beta_rule, sampler.BETA_RULES[:2])
    outs = {(t, r): weigh(t, r) for t, _ in temps for r, _ in rules}
    out = None
    for t, t_on in temps:
        for r, r_on in rules:
            out = outs[t, r] if out is None else _select(_and(t_on, r_on), outs[t, r], out)
    if cfg.num_active is not None:
        out = out._replace(num_excluded=out.num_excluded - (K - cfg.num_active))
    if cfg.greedy_on is not False:
        out = _select(cfg.greedy_on, _greedy(out, V, draw.kinds), out)
    beta_used = beta_eff if u_c is None else out.beta
    return out, k_eff, beta_used, beta_factor


def _plan_stage(cfg: _Config, stage: _ILQGStage, out: sampler.SampleStep, U_prev):
    """The plan returned: the weighted mean, ``u_iLQG`` for the iLQG variant, or a
    fallback (iLQG's plan, else the previous one) where the mean is not usable."""
    result = stage.result
    backup = U_prev if result is None else _select(cfg.ilqg_on, result.U, U_prev)
    plan = jnp.where(out.valid, out.U, backup)
    if cfg.ilqg_plan_on is not False:
        plan = _select(cfg.ilqg_plan_on, result.U, plan)
    plan = jnp.where(jnp.all(jnp.isfinite(plan)), plan, U_prev)
    chex.assert_shape(plan, U_prev.shape)
    fallback = _and(~out.valid, _not(cfg.ilqg_plan_on))
    return plan, jnp.asarray(fallback, bool)


def _prediction(stage: _ILQGStage, out: sampler.SampleStep, trajs, plan):
    """The plan's own trajectory, where the plan is the heaviest sample (one-hot
    weights) or iLQG's plan, bit for bit; else none is valid."""
    heaviest = jax.tree.map(lambda a: a[jnp.argmax(out.weights)], trajs)
    from_sample = jnp.all(heaviest.U == plan)
    traj = jax.tree.map(
        lambda a, b: jnp.where(from_sample, a, b), heaviest, stage.result.trajectory
    )
    return ilqg_lib.predict(traj, plan)


def _polish(task, cfg: _Config, x, plan, prediction):
    """iLQG from the sampler's plan (``polish=True``): its result replaces the plan
    where it lowers the inference cost ``S`` (iLQG's line search judges the smooth
    cost only). Returns the plan, whether it was polished, and its prediction."""
    r = ilqg_lib.solve(task, x, plan, cfg.params)
    better = r.trajectory.inference_cost < r.nominal.inference_cost
    use = _and(cfg.polish_on, better & jnp.all(jnp.isfinite(r.U)))
    plan = _select(use, r.U, plan)
    if prediction is not None:
        prediction = _select(use, ilqg_lib.predict(r.trajectory, r.U), prediction)
    return plan, use, prediction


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
    greedy: bool = False,
    plan_from_ilqg: bool = False,
    num_active: int | None = None,
    temperature: str = "raw",
    beta_rule: str = "fixed",
    kl_ratio: float = 1.0,
    beta_ess_target: float | None = None,
    proposal_share: float = 0.0,
    proposal_feedback: bool = True,
    polish: bool = False,
    ilqg: ilqg_lib.ILQGParams | None = None,
    ess_target: float | None = None,
    mixing: str = "fixed",
    k_min: float = 0.0,
    adapt_beta: bool = True,
    beta_max_factor: float = 1e3,
    merge_rollouts: bool = True,
    reuse_nominal: bool = True,
    knots: int | None = None,
    interpolation: str = "cubic",
) -> Controller:
    """The general sampling controller that MPPI, InTO, naive and PS are made of.

    ``lambda_`` is the fixed temperature; with ``ess_target`` in ``(0, 1]`` it is
    ignored (may be ``None``) and chosen each step. ``mixing="agreement"`` makes
    ``k`` the upper bound ``k_max`` of the adaptive rule (with ``k_min``,
    ``adapt_beta``, ``beta_max_factor``; :mod:`into_jax.adaptive`).

    ``candidates=True`` (beyond the paper) replaces the first samples by zero-noise
    candidates: the shifted previous plan, and ``u_iLQG`` where iLQG runs. They are
    weighted by the same formula as the noisy samples (as if drawn from ``q``), so
    with greedy weights the plan is never worse on ``S`` than the best candidate,
    and the iLQG term can favour ``u_iLQG`` itself. ``num_samples`` counts them: at
    least one noisy sample must remain (none needed with ``greedy``).

    ``greedy=True`` returns the finite sample of least cost ``S`` instead of the
    weighted mean (predictive sampling, :func:`into_jax.ps.ps`: MPPI's
    ``lambda -> 0`` limit). ``plan_from_ilqg=True`` returns ``u_iLQG`` itself (the
    iLQG controller as a configuration of this one, for a batch of methods).
    ``num_active`` (``None``: all): only the first ``num_active`` of the
    ``num_samples`` samples count; the rest weigh nothing. Samples are drawn so that
    the first ``n`` of a draw of ``K`` are a draw of ``n`` (JAX's partitionable
    threefry), so a padded controller weighs the same samples as an unpadded one.

    Beyond the paper:

    * ``temperature``: ``"raw"`` (the paper: ``-(S - min S)/lambda``) or
      ``"normalized"`` (``lambda_`` is then dimensionless: ``-(S - min S) /
      (lambda_ (max S - min S))``, :func:`sampler.cost_term`). The costs enter per
      step (:func:`sampler.per_step_costs`), so the Gaussian terms survive float32 on
      any cost scale.
    * ``beta_rule``: ``"fixed"`` (the paper), ``"ratio"`` (per step, the ``beta`` at
      which the iLQG term's spread is ``kl_ratio`` times the cost term's,
      :func:`sampler.ratio_beta`) or ``"ess"`` (the ``beta`` whose weights have ESS
      ``beta_ess_target``, :func:`into_jax.temperature.solve_beta`); ``beta`` is the
      fallback where the rule is undefined.
    * ``proposal_share`` in ``[0, 1)``: that share of the noisy samples is drawn from
      iLQG's distribution ``C = N(u_iLQG, beta Quu^-1)`` itself (narrow where iLQG is
      confident), and every sample is weighted against the mixture ``(1-s) q + s C``
      (defensive importance sampling, :func:`sampler.mixture_correction`).
      ``proposal_feedback=True`` (the default): each sample from ``C`` follows iLQG's
      local feedback policy with ``N(0, beta Quu_t^-1)`` noise, ``u_t = clip(U_t + e_t +
      k_t + K_t (x_t - X_t))`` (the Newton step: given ``x_t``, ``C``'s mean is the
      minimiser of iLQG's quadratic model), so it needs only the backward pass and
      rolls out in the line search's batch; its density is evaluated along each
      sample's own states. ``False``: open-loop draws around ``u_iLQG``, rolled out
      after the line search (one more pass over the horizon).
    * ``polish=True``: iLQG from the sampler's plan, kept where it lowers ``S``.
    * ``knots=n`` (an integer in ``[2, T]``; ``None``, the default: a control at every
      step): the noise is drawn over ``n`` spline knots and interpolated
      (``interpolation``: ``"zero"``, ``"linear"`` or ``"cubic"``, the default; as
      hydrax and MJPC), ``V = clip(Phi (theta_m + z L'))`` with ``z ~ N(0, I)`` per knot
      and ``theta_m = Phi^+ U_m`` the least-squares knots of the sampling mean
      (:mod:`into_jax.splines`); the state stays a per-step plan. The weights' densities
      are over the knots: ``p``, ``q`` per knot, iLQG's ``c`` restricted to the knots'
      plans (:func:`sampler.prior_log_weights`); the candidates are the projections of
      the previous plan and of ``u_iLQG`` (``Quu``-weighted: ``c``'s mean over the
      knots), and the samples from ``C`` are drawn from ``C`` restricted to the knots,
      open loop (``proposal_feedback=True`` with ``proposal_share > 0`` is refused).
      Every sample is rolled out after iLQG (``merge_rollouts`` then has no effect).
      ``knots = T`` is the per-step sampler (``Phi = I``) to rounding.

    Traced settings: ``lambda_``, ``beta``, ``k``, a scalar ``noise_sigma`` and
    ``num_active``, ``kl_ratio``, ``proposal_share`` may be traced arrays, and
    ``use_ilqg``, ``polish``, ``sample_around``,
    ``candidates``, ``covariance``, ``greedy``, ``plan_from_ilqg`` traced booleans
    (``True``: with iLQG; around ``u_iLQG``; with the candidates; ``"schur"``; ...).
    Build the controller inside the jitted function: one compiled program then serves
    every value, and a batch of variants (of several methods) is a ``vmap`` over them.
    A traced switch computes everything it may need (a traced ``use_ilqg`` runs iLQG
    and ignores it where off). Range checks only run on concrete values. ``knots``
    and ``interpolation`` are static: they set the shapes of the program.

    ``ilqg``: iLQG's settings (:class:`~into_jax.ilqg.ILQGParams`, checked by
    :func:`~into_jax.ilqg.make_params`; ``None``: its defaults).

    ``merge_rollouts`` (a speed switch; results are the same): when the samples do not
    depend on iLQG (``sample_around="previous"``), roll them out in the same batch as
    iLQG's line search, and take the candidates' trajectories from iLQG itself.
    ``reuse_nominal`` (a speed switch): iLQG's nominal trajectory from the previous
    step's prediction (:func:`into_jax.ilqg.nominal_trajectory`).
    """
    cfg = _configure(task, dict(locals()))

    @precise
    def explain(state: PlanState, x: jax.Array, key: jax.Array) -> StepSamples:
        task.check_state(x)
        task.check_plan(state.U, "state.U")
        U_prev = state.U.astype(x.dtype)
        V_merged = extra = None
        if cfg.merged:
            V_merged = sampler.sample_controls(key, U_prev, cfg.noise, cfg.num_samples, task)
            if not cfg.static_candidates:  # every slot joins the line search
                V_merged = _insert_candidates(task, cfg, V_merged, U_prev, None)
            first = 2 if cfg.static_candidates else 0
            extra = V_merged[first:]
            if cfg.share_maybe:  # the samples from C follow iLQG's feedback policy
                extra = _sliced(_feedback_members(cfg, key, V_merged, cfg.beta), first)
        stage = _ilqg_stage(task, cfg, state, x, U_prev, extra)
        V, U_m, trajs, draw = _samples_stage(task, cfg, x, key, U_prev, stage, V_merged)
        # Sample i's trajectory is trajs[i], whichever way (merged, candidates) it came.
        chex.assert_shape(V, (cfg.num_samples, task.horizon, task.nu))
        chex.assert_shape(trajs.U, V.shape)
        chex.assert_shape(trajs.X, (cfg.num_samples, task.horizon + 1, task.nx))
        out, k_eff, beta_eff, beta_factor = _weights_stage(task, cfg, stage, V, U_m, trajs, draw)
        plan, fallback = _plan_stage(cfg, stage, out, U_prev)
        prediction = None
        if state.prediction is not None and cfg.ilqg_maybe:
            prediction = _prediction(stage, out, trajs, plan)
        polished = False
        if cfg.polish_maybe:
            plan, polished, prediction = _polish(task, cfg, x, plan, prediction)
        dtype = x.dtype
        ess, diagnostics = out.ess, out.diagnostics
        if cfg.ilqg_plan_on is not False:  # the iLQG variant reports no weights
            ess = jnp.where(cfg.ilqg_plan_on, jnp.nan, ess)
            diagnostics = diagnostics._replace(greedy=diagnostics.greedy & _not(cfg.ilqg_plan_on))
        ilqg_used = _and(_and(stage.valid_c, cfg.ilqg_on), cfg.k_on)
        if cfg.k_on:
            ilqg_used = _and(ilqg_used, jnp.asarray(cfg.k) > 0)
        info = SamplerInfo(
            weights=out.weights,
            ess=ess,
            sample_costs=out.costs,
            ilqg=stage.info,
            ilqg_used=jnp.asarray(ilqg_used, bool),
            fallback=fallback,
            lambda_=out.lambda_,
            num_excluded=out.num_excluded,
            k=jnp.asarray(k_eff, dtype),
            beta_factor=beta_factor,
            diagnostics=diagnostics,
            decision=out.decision,
            beta=jnp.asarray(beta_eff, dtype),
            mixture_used=out.mixture_used,
            polished=jnp.asarray(polished, bool),
        )
        return StepSamples(
            x=x,
            U_prev=U_prev,
            U_m=U_m,
            V=V,
            X=trajs.X,
            costs=out.costs,
            log_weights=out.log_weights,
            weights=out.weights,
            ess=out.ess,
            U=out.U,
            plan=plan,
            u=plan[0],
            next_U=shift_plan(plan),
            ilqg=stage.result,
            hessian_c=stage.hessian_c,
            ilqg_valid=jnp.asarray(stage.valid_c, bool),
            noise_precision=cfg.noise.precision.astype(dtype),
            lambda_=out.lambda_.astype(dtype),
            k=jnp.asarray(k_eff, dtype),
            beta=jnp.asarray(beta_eff, dtype),
            info=info,
            prediction=prediction,
            proposal=draw.proposal,
            share=jnp.asarray(draw.share, dtype),
            knots=cfg.basis,
        )

    def step(state: PlanState, x: jax.Array, key: jax.Array):
        s = explain(state, x, key)
        return s.u, PlanState(U=s.next_U, prediction=s.prediction), s.info

    return Controller(make_init(task, predict=cfg.predicting), step, explain)


def sampler_method(form: Callable[..., dict]) -> Callable[..., Controller]:
    """A method's factory from its *form*: ``form(**hyperparameters)`` returns the
    keywords of :func:`sampler_controller` that the method is.

    The factory is ``factory(task, **hyperparameters) = sampler_controller(task,
    **form(**hyperparameters))``, with ``form``'s keyword-only signature and
    docstring (so :func:`into_jax.methods.valid_keys` reads its hyperparameters), and
    ``factory.sampler_form = form``: a batch of several methods on one task builds
    one :func:`sampler_controller` of their forms with the differing settings traced
    (``into-bench run --batch-variants``).
    """

    @functools.wraps(form)
    def factory(task: Task, **hyperparameters: Any) -> Controller:
        return sampler_controller(task, **form(**hyperparameters))

    sig = inspect.signature(form)
    task_param = inspect.Parameter("task", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=Task)
    factory.__signature__ = sig.replace(
        parameters=[task_param, *sig.parameters.values()], return_annotation=Controller
    )
    factory.__kwdefaults__ = form.__kwdefaults__  # the defaults, as a function's own
    factory.sampler_form = form
    return factory


# The settings of sampler_controller that a batch of variants can trace (one compiled
# program for every value), with the form each takes as a traced input.
_BOOL_CHOICES = {
    "sample_around": ("previous", "ilqg"),
    "covariance": ("quu", "schur"),
    "temperature": ("raw", "normalized"),
    "beta_rule": ("fixed", "ratio"),
}
_BOOL_SWITCHES = ("use_ilqg", "candidates", "greedy", "plan_from_ilqg", "polish")
_NUMBERS = ("lambda_", "beta", "k", "noise_sigma", "ess_target", "kl_ratio", "proposal_share")
TRACEABLE = (*_NUMBERS, "num_active", *_BOOL_SWITCHES, *_BOOL_CHOICES)
# Static settings whose refusal says why: they fix the program's shapes or constants.
_STATIC_WHY = {
    "knots": "which sets the shapes of the program (the samples' knots) and cannot be traced",
    "interpolation": "which sets the program's interpolation matrix and cannot be traced",
}


def traced_form(key: str, value: Any) -> bool | float | int | None:
    """The value a setting of :func:`sampler_controller` takes as a traced input
    (``"ilqg"`` and ``"schur"`` -> ``True``, a number -> ``float``, a count -> ``int``),
    or ``None`` where it cannot be traced (``None``, a vector ``noise_sigma``, a key
    outside :data:`TRACEABLE`) and stays static.

    Examples:
      >>> from into_jax.sampling import traced_form
      >>> traced_form("sample_around", "ilqg"), traced_form("k", 1), traced_form("k", None)
      (True, 1.0, None)
    """
    if key in _BOOL_CHOICES:
        choices = _BOOL_CHOICES[key]
        return value == choices[1] if value in choices else None
    if key in _BOOL_SWITCHES:
        return bool(value) if isinstance(value, (bool, np.bool_)) else None
    if key == "num_active":
        ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
        return int(value) if ok else None
    if key not in _NUMBERS or isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if np.isfinite(value) else None


def complete_form(form: dict) -> dict:
    """``form`` with every keyword of :func:`sampler_controller` it leaves out at its
    default, and iLQG's settings as one checked ``ILQGParams`` (so two forms compare
    key by key)."""
    sig = inspect.signature(sampler_controller).parameters
    unknown = sorted(set(form) - set(sig) - {"task"})
    if unknown:
        raise TypeError(f"form: unexpected keyword {unknown[0]!r} of sampler_controller")
    full = {k: p.default for k, p in sig.items() if p.kind is p.KEYWORD_ONLY}
    missing = sorted(k for k, v in full.items() if v is inspect.Parameter.empty and k not in form)
    if missing:
        raise TypeError(f"form: missing the keyword {missing[0]!r} of sampler_controller")
    full = {**full, **form}
    full["ilqg"] = ilqg_config(full["ilqg"])
    return full


def batch_forms(forms: list[dict]) -> tuple[dict, dict[str, np.ndarray]]:
    """One :func:`sampler_controller` for several variants (of one method or several).

    ``forms``: the keywords of each variant (a method's ``sampler_form``,
    :func:`into_jax.methods.sampler_form`). Returns ``(static, columns)``: the
    keywords every variant shares, and for each keyword that differs an array with
    one traced value per variant (:func:`traced_form`), so that::

        jax.vmap(lambda row: run_episodes(task, sampler_controller(task, **static, **row),
                                          x0s, keys))(columns)

    runs every variant in one compiled program, each as its own controller would (to
    rounding). Variants with different sample counts are padded to the largest:
    ``num_active`` is each one's own count (:func:`sampler_controller`).

    Raises:
      ValueError: the variants differ in a setting that cannot be traced (named).

    Examples:
      >>> from into_jax.sampling import batch_forms
      >>> static, cols = batch_forms([
      ...     dict(num_samples=8, lambda_=0.1, use_ilqg=False, k=0.0),
      ...     dict(num_samples=4, lambda_=0.5, use_ilqg=True, k=1.0, beta=0.25),
      ... ])
      >>> static["num_samples"], sorted(cols)
      (8, ['beta', 'k', 'lambda_', 'num_active', 'use_ilqg'])
      >>> cols["num_active"].tolist(), cols["use_ilqg"].tolist()
      ([8, 4], [False, True])
    """
    if not forms:
        raise ValueError("forms: expected at least one variant")
    forms = [complete_form(f) for f in forms]
    # A variant that never runs iLQG (use_ilqg False) takes the iLQG settings of one that
    # does: its own are unused, and they may differ (make_controller's rules for a task
    # without settings give only the methods that run iLQG a cold start).
    runs = [f["ilqg"] for f in forms if not ilqg_unused(f)] or [forms[0]["ilqg"]]
    forms = [{**f, "ilqg": runs[0]} if ilqg_unused(f) else f for f in forms]
    counts = [f["num_samples"] for f in forms]
    if len(set(counts)) > 1:
        if any(f["num_active"] is not None for f in forms):
            raise ValueError("num_active: variants with their own num_active cannot be padded")
        forms = [{**f, "num_samples": max(counts), "num_active": f["num_samples"]} for f in forms]
    varying = [k for k in forms[0] if any(_differ(f[k], forms[0][k]) for f in forms[1:])]
    columns = {}
    for key in varying:
        values = [traced_form(key, f[key]) for f in forms]
        if any(v is None for v in values):
            why = _STATIC_WHY.get(key, "which cannot be traced")
            raise ValueError(
                f"{key}: the variants differ in {key!r}, {why} "
                f"(traceable: {', '.join(TRACEABLE)}); run them as separate programs"
            )
        columns[key] = np.asarray(values)
    static = {k: v for k, v in forms[0].items() if k not in columns}
    return static, columns


def ilqg_unused(form: dict) -> bool:
    """The variant ``form`` never runs iLQG (``use_ilqg`` is the constant ``False``), so
    its ``ilqg`` settings do not matter."""
    use = form.get("use_ilqg", True)
    return isinstance(use, (bool, np.bool_)) and not use


def _differ(a: Any, b: Any) -> bool:
    """Two settings differ (arrays and tuples compared by value)."""
    try:
        return not bool(np.all(np.asarray(a) == np.asarray(b))) or np.shape(a) != np.shape(b)
    except (TypeError, ValueError):
        return a != b
