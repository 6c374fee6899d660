"""iLQG: Gauss-Newton DDP with box-constrained controls (Tassa et al. 2012, 2014).

One iteration from the nominal ``(X, U)``:

1. derivatives: ``A_t, B_t`` by ``jax.jacfwd`` through MJX; cost expansion by
   ``jax.grad``/``jax.hessian`` (:mod:`into_jax.derivatives`). NaN/Inf entries are
   zeroed, reported, and ``mu`` is raised;
2. backward pass (:mod:`into_jax.lqr`) inside a ``lax.while_loop`` that raises the
   Levenberg-Marquardt ``mu`` and retries until every ``Quu`` is positive definite;
3. forward pass: every line-search step ``alpha_j`` at once (``vmap``), with
   ``u_t = clip(U_t + alpha k_t + K_t (x_t - X_t))``; a step is accepted when the
   actual reduction is at least ``z_min`` times the predicted one, and the
   cheapest accepted step wins. Then ``mu`` decreases, else it increases.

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

from into_jax import derivatives, lqr
from into_jax.checks import check_int, check_positive
from into_jax.controller import Controller, PlanState, make_init, shift_plan
from into_jax.rollout import Trajectory, rollout, rollout_feedback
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


class ILQGParams(NamedTuple):
    iterations: int = 1
    mu_init: float = 1e-6
    mu_min: float = 1e-6
    mu_max: float = 1e10
    mu_factor: float = 1.6
    alphas: tuple[float, ...] = DEFAULT_ALPHAS
    tol: float = 1e-7
    z_min: float = 0.0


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
    return ILQGParams(
        iterations=int(iterations),
        mu_init=float(mu_init),
        mu_min=float(mu_min),
        mu_max=float(mu_max),
        mu_factor=float(mu_factor),
        alphas=alphas,
        tol=float(tol),
        z_min=float(z_min),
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
) -> ILQGResult:
    """Runs up to ``params.iterations`` iLQG iterations from the plan ``U``.

    Args:
      task: the task (its smooth cost is minimised).
      x0: initial state ``[nx]``.
      U: warm start ``[T, nu]``; clipped to the control bounds.
      params: hyperparameters from :func:`make_params`.
      extra: optional open-loop plans ``[M, T, nu]`` that do not depend on iLQG
        (e.g. a sampler's noisy samples). They are rolled out in the same ``vmap`` as
        the line search, one batch of ``len(alphas) + M`` rollouts instead of two
        sequential batches; their trajectories are ``result.extra``. (With
        ``iterations > 1`` every iteration rolls them out again; the last one is kept.)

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

    U = jnp.clip(jnp.where(jnp.isfinite(U), U, 0.0).astype(dtype), lower, upper)
    traj = rollout(task, x0, U)

    def _batch(plans):
        return jax.vmap(rollout, in_axes=(None, None, 0))(task, x0, plans)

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
        init = init._replace(
            extra=jax.tree.map(
                lambda a: jnp.zeros(a.shape, a.dtype), jax.eval_shape(lambda: _batch(extra))
            )
        )
        # Open-loop members of the forward-pass batch: zero gains, no step.
        zeros_K = jnp.zeros((extra.shape[0], T, nu, nx), dtype)
        zeros_k = jnp.zeros((extra.shape[0], T, nu), dtype)

    def iteration(s: _SolveState) -> _SolveState:
        lin = derivatives.linearize(task, s.X, s.U)
        cd = derivatives.quadratize(task, s.X, s.U)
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

        # Forward pass: all line-search steps at once (and the extra plans, open loop,
        # in the same batch: one sequential pass over the horizon instead of two).
        if extra is None:
            trajs = jax.vmap(rollout_feedback, in_axes=(None, None, None, None, None, None, 0))(
                task, x0, s.U, s.X, bp.K, bp.k, alphas
            )
        else:
            M = extra.shape[0]
            both = jax.vmap(rollout_feedback, in_axes=(None, None, 0, 0, 0, 0, 0))(
                task,
                x0,
                jnp.concatenate([jnp.broadcast_to(s.U, (n_alpha, T, nu)), extra]),
                jnp.broadcast_to(s.X, (n_alpha + M, T + 1, nx)),
                jnp.concatenate([jnp.broadcast_to(bp.K, (n_alpha, T, nu, nx)), zeros_K]),
                jnp.concatenate([jnp.broadcast_to(bp.k, (n_alpha, T, nu)), zeros_k]),
                jnp.concatenate([alphas, jnp.zeros((M,), dtype)]),
            )
            trajs = jax.tree.map(lambda a: a[:n_alpha], both)
            extra_trajs = jax.tree.map(lambda a: a[n_alpha:], both)
            chex.assert_shape(extra_trajs.U, extra.shape)
        chex.assert_shape(trajs.X, (n_alpha, T + 1, nx))
        costs = _safe_cost(trajs.smooth_cost)
        expected = -(alphas * bp.expected[0] + alphas**2 * bp.expected[1])
        actual = s.cost - costs
        finite_traj = jnp.all(jnp.isfinite(trajs.X), axis=(1, 2)) & jnp.all(
            jnp.isfinite(trajs.U), axis=(1, 2)
        )
        ratio_ok = jnp.where(expected > 0, actual >= params.z_min * expected, actual > 0)
        ok = bp.success & finite_traj & jnp.isfinite(costs) & ratio_ok & (actual > 0)
        best = jnp.argmin(jnp.where(ok, costs, jnp.inf))
        accepted = jnp.any(ok)

        improvement = jnp.where(accepted, actual[best], 0.0)
        converged = accepted & (improvement <= params.tol * jnp.abs(s.cost))
        # Nothing left to gain: the model predicts (almost) no reduction.
        flat = bp.success & (jnp.max(jnp.abs(expected)) <= params.tol * jnp.abs(s.cost))
        converged = converged | (flat & ~accepted)

        mu_acc, dmu_acc = _decrease(mu, dmu, params)
        mu_rej, dmu_rej = _increase(mu, dmu, params)
        bp_kept = jax.tree.map(lambda a, b: jnp.where(bp.success, a, b), bp, s.bp)
        return _SolveState(
            U=jnp.where(accepted, trajs.U[best], s.U),
            X=jnp.where(accepted, trajs.X[best], s.X),
            cost=jnp.where(accepted, costs[best], s.cost),
            mu=jnp.where(accepted, mu_acc, mu_rej),
            dmu=jnp.where(accepted, dmu_acc, dmu_rej),
            it=s.it + 1,
            done=converged | (~accepted & (mu_rej > params.mu_max)),
            converged=converged,
            accepted=s.accepted | accepted,
            nonfinite=s.nonfinite | bad_derivs | ~jnp.all(finite_traj),
            # Keep the last good pass for the sampler but record this pass's outcome.
            bp=bp_kept._replace(success=bp.success | s.bp.success),
            expected_reduction=jnp.where(accepted, expected[best], s.expected_reduction),
            traj=jax.tree.map(lambda a, b: jnp.where(accepted, a[best], b), trajs, s.traj),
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
    )


class ILQGInfo(NamedTuple):
    """Per-step diagnostics of the iLQG controller (the fields of :class:`ILQGResult`)."""

    cost: jax.Array
    iterations: jax.Array
    mu: jax.Array
    converged: jax.Array
    accepted: jax.Array
    backward_pass_ok: jax.Array
    nonfinite: jax.Array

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
        )


def ilqg(task: Task, **hyperparameters) -> Controller:
    """The iLQG MPC controller: each step runs :func:`solve` from the shifted plan.

    Keyword arguments are those of :func:`make_params` (``iterations=1``, ``mu_init``,
    ``mu_min``, ``mu_max``, ``mu_factor``, ``alphas``, ``tol``, ``z_min``).
    """
    params = make_params(**hyperparameters)

    def step(state: PlanState, x: jax.Array, key: jax.Array):
        del key  # deterministic
        task.check_state(x)
        task.check_plan(state.U, "state.U")
        result = solve(task, x, state.U.astype(x.dtype), params)
        return result.U[0], PlanState(U=shift_plan(result.U)), ILQGInfo.of(result)

    return Controller(make_init(task), step)
