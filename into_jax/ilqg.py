"""iLQG: Gauss-Newton DDP with box-constrained controls (Tassa et al. 2012, 2014).

One iteration from the nominal ``(X, U)``:

1. derivatives: ``A_t, B_t`` by ``jax.jacfwd`` through MJX, its constraint solve
   differentiated implicitly (``derivatives="implicit"``); cost expansion by
   ``jax.grad``/``jax.hessian`` (:mod:`into_jax.derivatives`). NaN/Inf entries are
   zeroed, reported, and ``mu`` is raised;
2. backward pass (:mod:`into_jax.lqr`) inside a ``lax.while_loop`` that raises the
   Levenberg-Marquardt ``mu`` and retries until every ``Quu`` is positive definite;
3. forward pass with ``u_t = clip(U_t + alpha k_t + K_t (x_t - X_t))``; a step is
   accepted when the actual reduction is at least ``z_min`` times the predicted one.
   ``line_search="parallel"`` (default) rolls out every ``alpha_j`` at once (``vmap``)
   and the cheapest accepted step wins: one pass over the horizon, the shape a GPU
   wants. ``"backtracking"`` is the authors' rule: the steps in order, one rollout
   each, and the first accepted one wins; it stops there, so where ``alpha = 1`` is
   accepted it costs one rollout instead of ``len(alphas)`` (the shape a CPU wants).
   Then ``mu`` decreases, else it increases.

``mu`` follows Tassa's schedule: on increase ``dmu = max(dmu * f, f)``,
``mu = max(mu * dmu, mu_min)``; on decrease ``dmu = min(dmu / f, 1 / f)``,
``mu = mu * dmu`` (0 below ``mu_min``).
"""

from __future__ import annotations

from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np

from into_jax import derivatives as derivatives_lib
from into_jax import lqr
from into_jax.checks import check_choice, check_int, check_positive
from into_jax.controller import Controller, PlanState, Prediction, make_init, shift_plan
from into_jax.rollout import (
    Trajectory,
    batched_start,
    rollout,
    rollout_feedback,
    shift_rollout,
)
from into_jax.task import Task

# The authors' line-search steps: alpha_j = 1.1^(-j^2), j = 0..9.
DEFAULT_ALPHAS = tuple(float(1.1 ** (-(j**2))) for j in range(10))


class ILQGResult(NamedTuple):
    """What one call of :func:`solve` returns.

    Attributes:
      U: controls ``[T, nu]``. X: states ``[T+1, nx]``.
      K: feedback gains ``[T, nu, nx]``. k: feedforward ``[T, nu]``.
      Quu: regularised control Hessians of the last successful backward pass
        ``[T, nu, nu]`` (positive definite when ``backward_pass_ok``).
      Qux: ``[T, nu, nx]``. Qxx: ``[T, nx, nx]`` (for the Schur covariance).
      cost: smooth cost of ``(X, U)``.
      expected_reduction: reduction the quadratic model predicted for the last
        accepted step (0 if none).
      iterations: iterations run. mu: final regularisation.
      converged: the relative improvement fell below ``tol``.
      accepted: at least one step was accepted.
      backward_pass_ok: the last backward pass found every ``Quu`` positive definite.
      nonfinite: a NaN/Inf derivative or cost was met (and guarded).
      trajectory: the :class:`~into_jax.rollout.Trajectory` of ``U`` (states, costs
        and contact terms, so its inference cost needs no second rollout).
      nominal: the trajectory of the (clipped) warm start.
      nominal_reused: ``nominal`` came from the previous step's prediction
        (``solve(..., nominal=...)`` with ``reused``), not from a rollout of its own.
      extra: trajectories of the open-loop plans passed as ``solve(..., extra=V)``,
        rolled out in the same batch as the line search (``None`` without them).
    """

    U: jax.Array
    X: jax.Array
    K: jax.Array
    k: jax.Array
    Quu: jax.Array
    Qux: jax.Array
    Qxx: jax.Array
    cost: jax.Array
    expected_reduction: jax.Array
    iterations: jax.Array
    mu: jax.Array
    converged: jax.Array
    accepted: jax.Array
    backward_pass_ok: jax.Array
    nonfinite: jax.Array
    trajectory: Trajectory
    nominal: Trajectory
    extra: Trajectory | None = None
    nominal_reused: jax.Array | bool = False


class ILQGParams(NamedTuple):
    """iLQG's hyperparameters (build them with :func:`make_params`, which checks them).

    Attributes:
      iterations: iLQG iterations per call (the authors: 1 per control step).
      mu_init, mu_min, mu_max, mu_factor: the Levenberg-Marquardt schedule.
      alphas: line-search steps, largest first (the authors' ``1.1^(-j^2)``).
      tol: relative improvement below which iLQG has converged.
      z_min: accept a step whose actual reduction is at least ``z_min`` times the
        predicted one.
      line_search: ``"parallel"`` (all steps in one batch, the cheapest accepted
        wins) or ``"backtracking"`` (in order, the first accepted wins; the
        authors' rule).
      derivatives: how the dynamics are linearised
        (:func:`into_jax.derivatives.linearize`): ``"implicit"`` (forward mode through
        MJX with its constraint solve differentiated implicitly, right where MJX's
        solver starts at its solution, e.g. a sticking frictionloss), ``"jacfwd"``
        (forward mode through MJX's solver iterations) or ``"central"`` (central
        differences of the MJX step, relative step ``fd_eps``).
    """

    iterations: int = 1
    mu_init: float = 1e-6
    mu_min: float = 1e-6
    mu_max: float = 1e10
    mu_factor: float = 1.6
    alphas: tuple[float, ...] = DEFAULT_ALPHAS
    tol: float = 1e-7
    z_min: float = 0.0
    line_search: str = "parallel"
    derivatives: str = "implicit"
    fd_eps: float = 1e-3


LINE_SEARCHES = ("parallel", "backtracking")


def make_params(
    *,
    iterations: int = 1,
    mu_init: float = 1e-6,
    mu_min: float = 1e-6,
    mu_max: float = 1e10,
    mu_factor: float = 1.6,
    alphas: tuple[float, ...] = DEFAULT_ALPHAS,
    tol: float = 1e-7,
    z_min: float = 0.0,
    line_search: str = "parallel",
    derivatives: str = "implicit",
    fd_eps: float = 1e-3,
) -> ILQGParams:
    """Checks iLQG hyperparameters; ``ValueError`` names the bad one."""
    check_int("iterations", iterations)
    for name, v in (("mu_init", mu_init), ("mu_min", mu_min)):
        if not float(v) >= 0:
            raise ValueError(f"{name}: must be >= 0, got {v!r}")
    check_positive("mu_max", mu_max)
    if not float(mu_factor) > 1:
        raise ValueError(f"mu_factor: must be > 1, got {mu_factor!r}")
    alphas = tuple(float(a) for a in np.atleast_1d(alphas))
    if not alphas or any(not (0 < a <= 1) for a in alphas):
        raise ValueError(f"alphas: must be a non-empty sequence of steps in (0, 1], got {alphas}")
    if not float(tol) >= 0:
        raise ValueError(f"tol: must be >= 0, got {tol!r}")
    check_choice("line_search", line_search, LINE_SEARCHES)
    check_choice("derivatives", derivatives, derivatives_lib.METHODS)
    check_positive("fd_eps", fd_eps)
    return ILQGParams(
        iterations=int(iterations),
        mu_init=float(mu_init),
        mu_min=float(mu_min),
        mu_max=float(mu_max),
        mu_factor=float(mu_factor),
        alphas=alphas,
        tol=float(tol),
        z_min=float(z_min),
        line_search=line_search,
        derivatives=derivatives,
        fd_eps=float(fd_eps),
    )


def _increase(mu, dmu, p: ILQGParams):
    dmu = jnp.maximum(dmu * p.mu_factor, p.mu_factor)
    mu = jnp.maximum(mu * dmu, max(p.mu_min, 1e-6))
    return mu, dmu


def _decrease(mu, dmu, p: ILQGParams):
    dmu = jnp.minimum(dmu / p.mu_factor, 1.0 / p.mu_factor)
    mu = mu * dmu
    return jnp.where(mu > p.mu_min, mu, 0.0 if p.mu_min == 0 else p.mu_min), dmu


def _safe_cost(c):
    return jnp.where(jnp.isfinite(c), c, jnp.inf)


class _SolveState(NamedTuple):
    """The carry of :func:`solve`'s ``while_loop`` (one iLQG iteration per trip).

    Attributes:
      U, X: the current plan ``[T, nu]`` and its states ``[T+1, nx]``.
      cost: smooth cost of ``(X, U)``. mu, dmu: the regularisation and its factor.
      it: iterations run. done: stop (converged, or ``mu`` above ``mu_max``).
      converged, accepted, nonfinite: as in :class:`ILQGResult` (``accepted`` and
        ``nonfinite`` accumulate over the iterations).
      bp: the last successful backward pass (``success``: any pass succeeded).
      expected_reduction: the model's predicted reduction of the last accepted step.
      traj: the trajectory of ``U``.
      extra: trajectories of ``solve(..., extra=V)`` (``None`` without them).
    """

    U: jax.Array
    X: jax.Array
    cost: jax.Array
    mu: jax.Array
    dmu: jax.Array
    it: jax.Array
    done: jax.Array
    converged: jax.Array
    accepted: jax.Array
    nonfinite: jax.Array
    bp: lqr.BackwardPass
    expected_reduction: jax.Array
    traj: Trajectory
    extra: Trajectory | None = None


def solve(
    task: Task,
    x0: jax.Array,
    U: jax.Array,
    params: ILQGParams | None = None,
    extra: jax.Array | None = None,
    nominal: Trajectory | None = None,
    nominal_reused: jax.Array | bool = False,
) -> ILQGResult:
    """Runs up to ``params.iterations`` iLQG iterations from the plan ``U``.

    Args:
      task: the task (its smooth cost is minimised).
      x0: initial state ``[nx]``.
      U: warm start ``[T, nu]``; clipped to the control bounds.
      params: hyperparameters from :func:`make_params`.
      extra: optional open-loop plans ``[M, T, nu]`` that do not depend on iLQG
        (e.g. a sampler's noisy samples). They are rolled out in the same ``vmap`` as
        the line search (with the first step under ``"backtracking"``), one batch of
        ``len(alphas) + M`` (or ``1 + M``) rollouts instead of two
        sequential batches; their trajectories are ``result.extra``. (With
        ``iterations > 1`` every iteration rolls them out again; the last one is kept.)
      nominal: the trajectory of the warm start (of ``U`` clipped, from ``x0``), where the
        caller has it (:func:`nominal_trajectory`); ``None``: rolled out here.
      nominal_reused: recorded as ``result.nominal_reused`` (whether ``nominal`` was
        predicted rather than simulated).

    Returns:
      An :class:`ILQGResult`. ``U`` is always finite: a step whose rollout is not
      finite is never accepted.
    """
    params = ILQGParams() if params is None else params
    task.check_state(x0, "x0")
    T, nu, nx = U.shape[0], task.nu, task.nx
    if U.shape[1:] != (nu,):
        raise ValueError(f"U: expected controls of shape (T, {nu}), got {U.shape}")
    dtype = x0.dtype
    lower, upper = task.u_lower.astype(dtype), task.u_upper.astype(dtype)
    alphas = jnp.asarray(params.alphas, dtype)

    U = clip_plan(task, U, dtype)
    traj = rollout(task, x0, U) if nominal is None else nominal

    cost0 = _safe_cost(traj.smooth_cost)
    zeros_bp = lqr.BackwardPass(
        k=jnp.zeros((T, nu), dtype),
        K=jnp.zeros((T, nu, nx), dtype),
        Quu=jnp.zeros((T, nu, nu), dtype),
        Qux=jnp.zeros((T, nu, nx), dtype),
        Qxx=jnp.zeros((T, nx, nx), dtype),
        free=jnp.ones((T, nu), bool),
        expected=jnp.zeros(2, dtype),
        success=jnp.zeros((), bool),
    )
    init = _SolveState(
        U=U,
        X=traj.X,
        cost=cost0,
        mu=jnp.asarray(params.mu_init, dtype),
        dmu=jnp.ones((), dtype),
        it=jnp.zeros((), jnp.int32),
        done=jnp.zeros((), bool),
        converged=jnp.zeros((), bool),
        accepted=jnp.zeros((), bool),
        nonfinite=~jnp.isfinite(traj.smooth_cost),
        bp=zeros_bp,
        expected_reduction=jnp.zeros((), dtype),
        traj=traj,
    )
    n_alpha = len(params.alphas)
    if extra is not None:
        extra = jnp.asarray(extra, dtype)
        if extra.ndim != 3 or extra.shape[1:] != (T, nu):
            raise ValueError(f"extra: expected plans of shape (M, {T}, {nu}), got {extra.shape}")
        # The shapes of one rollout, with a leading M (tracing the batch would batch
        # the loop body once more, only for its shapes).
        init = init._replace(
            extra=jax.tree.map(
                lambda a: jnp.zeros((extra.shape[0], *a.shape), a.dtype),
                jax.eval_shape(lambda: rollout(task, x0, extra[0])),
            )
        )
        # Open-loop members of the forward-pass batch: zero gains, no step.
        zeros_K = jnp.zeros((extra.shape[0], T, nu, nx), dtype)
        zeros_k = jnp.zeros((extra.shape[0], T, nu), dtype)

    def iteration(s: _SolveState) -> _SolveState:
        lin = derivatives_lib.linearize(task, s.X, s.U, params.derivatives, params.fd_eps)
        cd = derivatives_lib.quadratize(task, s.X, s.U)
        bad_derivs = lin.nonfinite | cd.nonfinite
        mu, dmu = jax.lax.cond(
            bad_derivs, lambda: _increase(s.mu, s.dmu, params), lambda: (s.mu, s.dmu)
        )
        du_lower, du_upper = lower - s.U, upper - s.U

        # Backward pass, retried with a larger mu until every Quu is PD.
        def bp_cond(c):
            tries, mu_c, _, bp_c = c
            return (tries == 0) | (~bp_c.success & (mu_c <= params.mu_max))

        def bp_body(c):
            tries, mu_c, dmu_c, _ = c
            mu_c, dmu_c = jax.lax.cond(
                tries > 0, lambda: _increase(mu_c, dmu_c, params), lambda: (mu_c, dmu_c)
            )
            bp_new = lqr.backward_pass(lin.A, lin.B, cd, mu_c, du_lower, du_upper)
            return tries + 1, mu_c, dmu_c, bp_new

        _, mu, dmu, bp = jax.lax.while_loop(bp_cond, bp_body, (0, mu, dmu, zeros_bp))

        expected = -(alphas * bp.expected[0] + alphas**2 * bp.expected[1])

        def judge(trajs: Trajectory, expected_j: jax.Array):
            """Costs and acceptance of forward-pass rollouts (a leading batch axis)."""
            costs = _safe_cost(trajs.smooth_cost)
            actual = s.cost - costs
            finite = jnp.all(jnp.isfinite(trajs.X), axis=(-2, -1)) & jnp.all(
                jnp.isfinite(trajs.U), axis=(-2, -1)
            )
            ratio_ok = jnp.where(expected_j > 0, actual >= params.z_min * expected_j, actual > 0)
            ok = bp.success & finite & jnp.isfinite(costs) & ratio_ok & (actual > 0)
            return costs, ok, finite

        def forward(alpha_j: jax.Array, with_extra: bool) -> tuple[Trajectory, Trajectory | None]:
            """Rollouts of the steps ``alpha_j [J]``, and of the extra plans (open loop,
            zero gains) in the same batch: one sequential pass over the horizon."""
            J = alpha_j.shape[0]
            if not with_extra:
                trajs = jax.vmap(rollout_feedback, in_axes=(None, 0, None, None, None, None, 0))(
                    task, batched_start(x0, J), s.U, s.X, bp.K, bp.k, alpha_j
                )
                return trajs, None
            M = extra.shape[0]
            both = jax.vmap(rollout_feedback, in_axes=(None, 0, 0, 0, 0, 0, 0))(
                task,
                batched_start(x0, J + M),
                jnp.concatenate([jnp.broadcast_to(s.U, (J, T, nu)), extra]),
                jnp.broadcast_to(s.X, (J + M, T + 1, nx)),
                jnp.concatenate([jnp.broadcast_to(bp.K, (J, T, nu, nx)), zeros_K]),
                jnp.concatenate([jnp.broadcast_to(bp.k, (J, T, nu)), zeros_k]),
                jnp.concatenate([alpha_j, jnp.zeros((M,), dtype)]),
            )
            extra_trajs = jax.tree.map(lambda a: a[J:], both)
            chex.assert_shape(extra_trajs.U, extra.shape)
            return jax.tree.map(lambda a: a[:J], both), extra_trajs

        if params.line_search == "parallel":
            trajs, extra_trajs = forward(alphas, extra is not None)
            chex.assert_shape(trajs.X, (n_alpha, T + 1, nx))
            costs, ok, finite_traj = judge(trajs, expected)
            best = jnp.argmin(jnp.where(ok, costs, jnp.inf))
            accepted = jnp.any(ok)
            chosen = jax.tree.map(lambda a: a[best], trajs)
            cost_new, expected_new, all_finite = costs[best], expected[best], jnp.all(finite_traj)
        else:
            # Backtracking: alpha_0 (with the extra plans) first, then the next step
            # only while none was accepted. No step can pass a failed backward pass.
            first, extra_trajs = forward(alphas[:1], extra is not None)
            costs0, ok0, fin0 = judge(first, expected[:1])
            one = jax.tree.map(lambda a: a[0], first)

            def bt_cond(c):
                j, _, ok_c, _, _ = c
                return ~ok_c & (j < n_alpha) & bp.success

            def bt_body(c):
                j, _, _, _, fin_c = c
                traj_j = rollout_feedback(task, x0, s.U, s.X, bp.K, bp.k, alphas[j])
                cost_j, ok_j, fin_j = judge(traj_j, expected[j])
                return j + 1, traj_j, ok_j, cost_j, fin_c & fin_j

            j, chosen, accepted, cost_new, all_finite = jax.lax.while_loop(
                bt_cond, bt_body, (jnp.ones((), jnp.int32), one, ok0[0], costs0[0], fin0[0])
            )
            expected_new = expected[j - 1]

        improvement = jnp.where(accepted, s.cost - cost_new, 0.0)
        converged = accepted & (improvement <= params.tol * jnp.abs(s.cost))
        # Nothing left to gain: the model predicts (almost) no reduction.
        flat = bp.success & (jnp.max(jnp.abs(expected)) <= params.tol * jnp.abs(s.cost))
        converged = converged | (flat & ~accepted)

        mu_acc, dmu_acc = _decrease(mu, dmu, params)
        mu_rej, dmu_rej = _increase(mu, dmu, params)
        bp_kept = jax.tree.map(lambda a, b: jnp.where(bp.success, a, b), bp, s.bp)
        return _SolveState(
            U=jnp.where(accepted, chosen.U, s.U),
            X=jnp.where(accepted, chosen.X, s.X),
            cost=jnp.where(accepted, cost_new, s.cost),
            mu=jnp.where(accepted, mu_acc, mu_rej),
            dmu=jnp.where(accepted, dmu_acc, dmu_rej),
            it=s.it + 1,
            done=converged | (~accepted & (mu_rej > params.mu_max)),
            converged=converged,
            accepted=s.accepted | accepted,
            nonfinite=s.nonfinite | bad_derivs | ~all_finite,
            # Keep the last good pass for the sampler but record this pass's outcome.
            bp=bp_kept._replace(success=bp.success | s.bp.success),
            expected_reduction=jnp.where(accepted, expected_new, s.expected_reduction),
            traj=jax.tree.map(lambda a, b: jnp.where(accepted, a, b), chosen, s.traj),
            extra=None if extra is None else extra_trajs,
        )

    def cond(s: _SolveState) -> jax.Array:
        return (s.it < params.iterations) & ~s.done

    s = jax.lax.while_loop(cond, iteration, init)
    bp = s.bp
    return ILQGResult(
        U=s.U,
        X=s.X,
        K=bp.K,
        k=bp.k,
        Quu=bp.Quu,
        Qux=bp.Qux,
        Qxx=bp.Qxx,
        cost=s.cost,
        expected_reduction=s.expected_reduction,
        iterations=s.it,
        mu=s.mu,
        converged=s.converged,
        accepted=s.accepted,
        backward_pass_ok=bp.success,
        nonfinite=s.nonfinite,
        trajectory=s.traj,
        nominal=traj,
        extra=s.extra,
        nominal_reused=jnp.asarray(nominal_reused, bool),
    )


def clip_plan(task: Task, U: jax.Array, dtype) -> jax.Array:
    """The warm start iLQG plans from: ``U`` in ``dtype``, non-finite entries 0, clipped."""
    lower, upper = task.u_lower.astype(dtype), task.u_upper.astype(dtype)
    return jnp.clip(jnp.where(jnp.isfinite(U), U, 0.0).astype(dtype), lower, upper)


# How close the measured state must be to the predicted one for the prediction to be
# reused: rounding of the same physics step in two compiled contexts, not model error.
REUSE_RTOL, REUSE_ATOL = 1e-5, 1e-6


def nominal_trajectory(
    task: Task, x: jax.Array, U: jax.Array, prediction: Prediction
) -> tuple[Trajectory, jax.Array]:
    """iLQG's nominal trajectory for the warm start ``U`` from ``x``, and whether the
    previous step's ``prediction`` supplied it (``[]`` bool).

    The prediction is reused where it is ``valid``, ``U`` (clipped) is its plan shifted
    (``U[:-1] == prediction.trajectory.U[1:]``, bit for bit) and ``x`` is the state it
    predicted (``prediction.trajectory.X[1]``, to ``REUSE_RTOL``/``REUSE_ATOL``: the
    plant is the same physics step). Then one step is simulated instead of ``T``
    (:func:`into_jax.rollout.shift_rollout`); otherwise the whole rollout.
    """
    U = clip_plan(task, U, x.dtype)
    prev = prediction.trajectory
    x_pred = prev.X[1].astype(x.dtype)
    close = jnp.all(jnp.abs(x - x_pred) <= REUSE_ATOL + REUSE_RTOL * jnp.abs(x))
    same_plan = jnp.all(U[:-1] == prev.U[1:].astype(x.dtype))
    reuse = jnp.asarray(prediction.valid, bool) & close & same_plan
    return shift_rollout(task, x, U, prev, reuse), reuse


def predict(trajectory: Trajectory, plan: jax.Array) -> Prediction:
    """The :class:`Prediction` of ``plan`` from a rolled-out ``trajectory``: valid where
    ``trajectory.U`` is ``plan`` bit for bit and its states are finite."""
    valid = jnp.all(trajectory.U == plan) & jnp.all(jnp.isfinite(trajectory.X))
    return Prediction(trajectory=trajectory, valid=valid)


class ILQGInfo(NamedTuple):
    """Per-step diagnostics of the iLQG controller (the fields of :class:`ILQGResult`)."""

    cost: jax.Array
    iterations: jax.Array
    mu: jax.Array
    converged: jax.Array
    accepted: jax.Array
    backward_pass_ok: jax.Array
    nonfinite: jax.Array
    nominal_reused: jax.Array | bool = False

    @property
    def guard(self) -> jax.Array:
        """A NaN guard fired: a non-finite derivative or cost was met (``nonfinite``)."""
        return jnp.asarray(self.nonfinite, bool)

    @classmethod
    def of(cls, r: ILQGResult) -> ILQGInfo:
        return cls(
            cost=r.cost,
            iterations=r.iterations,
            mu=r.mu,
            converged=r.converged,
            accepted=r.accepted,
            backward_pass_ok=r.backward_pass_ok,
            nonfinite=r.nonfinite,
            nominal_reused=r.nominal_reused,
        )


def ilqg(task: Task, *, reuse_nominal: bool = True, **hyperparameters) -> Controller:
    """The iLQG MPC controller: each step runs :func:`solve` from the shifted plan.

    Keyword arguments are those of :func:`make_params` (``iterations=1``, ``mu_init``,
    ``mu_min``, ``mu_max``, ``mu_factor``, ``alphas``, ``tol``, ``z_min``, ...).

    ``reuse_nominal`` (a speed switch; results equal to rounding): the state carries the
    trajectory of the returned plan (:class:`~into_jax.controller.Prediction`), and the
    next step takes its nominal trajectory from it where the plant did what the model
    predicted (:func:`nominal_trajectory`): one rollout per step instead of two.
    """
    params = make_params(**hyperparameters)
    if not isinstance(reuse_nominal, bool):
        raise TypeError(f"reuse_nominal: expected a bool, got {reuse_nominal!r}")

    def step(state: PlanState, x: jax.Array, key: jax.Array):
        del key  # deterministic
        task.check_state(x)
        task.check_plan(state.U, "state.U")
        U = state.U.astype(x.dtype)
        if state.prediction is None:
            result = solve(task, x, U, params)
            return result.U[0], PlanState(U=shift_plan(result.U)), ILQGInfo.of(result)
        nominal, reused = nominal_trajectory(task, x, U, state.prediction)
        result = solve(task, x, U, params, nominal=nominal, nominal_reused=reused)
        next_state = PlanState(
            U=shift_plan(result.U), prediction=predict(result.trajectory, result.U)
        )
        return result.U[0], next_state, ILQGInfo.of(result)

    return Controller(make_init(task, predict=reuse_nominal), step)


def ilqg_sampler_form(*, reuse_nominal: bool = True, **hyperparameters) -> dict:
    """The iLQG controller as keywords of :func:`into_jax.sampling.sampler_controller`
    (``plan_from_ilqg=True``: the plan is ``u_iLQG``, the one sample is not used), so
    that it can join a batch of sampling methods as one more variant. The same
    plans as :func:`ilqg` (to rounding).
    """
    return dict(
        num_samples=1,
        lambda_=1.0,
        use_ilqg=True,
        k=0.0,
        plan_from_ilqg=True,
        ilqg=make_params(**hyperparameters),
        reuse_nominal=reuse_nominal,
    )


ilqg.sampler_form = ilqg_sampler_form
