"""iLQG: Gauss-Newton DDP with box-constrained controls (Tassa et al. 2012, 2014).

:func:`solve` minimises the smooth cost of a :class:`~into_jax.problem.Problem` of
plain functions (``dynamics(x, u)``, ``running_cost(x, u)``, ``terminal_cost(x)`` and
control bounds, as trajax's ``ilqr(cost, dynamics, x0, U)``) or of a
:class:`~into_jax.task.Task` (``task.problem()``: its MJX step and costs).

One iteration from the nominal ``(X, U)``:

1. derivatives: ``A_t, B_t`` by ``jax.jacfwd`` through MJX, its constraint solve
   differentiated implicitly (``derivatives="implicit"``, a task's default; a plain
   problem's ``dynamics`` by ``"jacfwd"`` or ``"central"``); cost expansion by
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

from collections.abc import Callable
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np

from into_jax import derivatives as derivatives_lib
from into_jax import lqr
from into_jax.checks import check_choice, check_int, check_number, check_numbers, check_positive
from into_jax.controller import Controller, PlanState, Prediction, make_init, shift_plan
from into_jax.precision import precise
from into_jax.problem import Problem, as_problem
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
# The cold start's budget by the rule (ILQGParams.cold_iterations): what
# make_controller gives a task without settings of its own (docs/FIDELITY.md).
COLD_ITERATIONS = 20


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
      extra: trajectories of the extra members of the line search's batch
        (``solve(..., extra=V)`` or ``extra_members=``), rolled out in the same batch
        as the line search (``None`` without them).
      policy: the local feedback policy of the last iteration
        (:class:`FeedbackPolicy`: its nominal and gains), which ``extra_members`` and
        :func:`policy_controls` read.
      backward_passes: backward passes run over all iterations (the first try and the
        retries with a larger ``mu``) ``[]``.
      alpha: the step size of the last accepted step (0 if none) ``[]``.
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
    policy: FeedbackPolicy | None = None
    backward_passes: jax.Array | int = 0
    alpha: jax.Array | float = 0.0


class FeedbackPolicy(NamedTuple):
    """iLQG's local policy of one iteration, ``u_t(x, alpha) = U_t + alpha k_t + K_t (x - X_t)``.

    Attributes:
      U: the nominal controls ``[T, nu]``. X: the nominal states ``[T+1, nx]``.
      K: feedback gains ``[T, nu, nx]``. k: feedforward ``[T, nu]``.
      valid: the backward pass that made ``K, k`` succeeded ``[]``.
    """

    U: jax.Array
    X: jax.Array
    K: jax.Array
    k: jax.Array
    valid: jax.Array


def policy_controls(policy: FeedbackPolicy, X: jax.Array, alpha: float | jax.Array) -> jax.Array:
    """``U_t + alpha k_t + K_t (x_t - X_t)`` along the states ``X [..., T+1, nx]``:
    ``[..., T, nu]``, unclipped (the policy's mean where the forward pass clips)."""
    dx = X[..., :-1, :] - policy.X[:-1]
    return policy.U + alpha * policy.k + jnp.einsum("tij,...tj->...ti", policy.K, dx)


class ExtraMembers(NamedTuple):
    """Members of the line search's batch besides its steps: ``M`` rollouts of
    ``u_t = clip(U_t + alpha k_t + K_t (x_t - X_t))`` with ``X`` the iteration's nominal
    states (zero gains and ``alpha`` for an open-loop plan).

    Attributes:
      U: ``[M, T, nu]``. K: ``[M, T, nu, nx]``. k: ``[M, T, nu]``. alpha: ``[M]``.
    """

    U: jax.Array
    K: jax.Array
    k: jax.Array
    alpha: jax.Array


def open_loop_members(V: jax.Array, nx: int) -> ExtraMembers:
    """The open-loop plans ``V [M, T, nu]`` as :class:`ExtraMembers` (zero gains)."""
    M, T, nu = V.shape
    return ExtraMembers(
        U=V,
        K=jnp.zeros((M, T, nu, nx), V.dtype),
        k=jnp.zeros((M, T, nu), V.dtype),
        alpha=jnp.zeros((M,), V.dtype),
    )


class ILQGParams(NamedTuple):
    """iLQG's hyperparameters (build them with :func:`make_params`, which checks them).

    Attributes:
      iterations: iLQG iterations per call from a warm start (the authors: 1 per
        control step).
      cold_iterations: the most iterations per call from a cold start, a plan ``U`` that
        is all zeros (a controller's ``init()`` plan: no warm start); they stop where
        iLQG has converged (``tol``) or ``mu`` passed ``mu_max``. At most ``iterations``
        (the default, 1: the authors' one iteration from the first step on) it has no
        effect. One iteration from a zero plan linearises along an uncontrolled rollout,
        which on an unstable system falls far from any plan worth having; converged
        once, one iteration per control step tracks the optimum (``docs/FIDELITY.md``,
        "iLQG from a cold start"). :func:`into_jax.make_controller` sets it to
        :data:`COLD_ITERATIONS` (20) on a task without settings of its own
        (:func:`into_jax.rules.rule_settings`).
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
        differences of the MJX step, relative step ``fd_eps``). A plain
        :class:`~into_jax.problem.Problem` takes ``"jacfwd"`` or ``"central"``.
      box_qp_unroll: how the backward pass's box QP is compiled
        (:func:`into_jax.lqr.resolve_box_qp_unroll`): ``"auto"`` (the while loop on
        the CPU, unrolled on accelerators), ``None`` (the while loop) or an int
        ``n >= 1`` (``n`` unrolled iterations). The same plans wherever the QP
        converges within ``n`` iterations.
      mu_ladder: how many tries of the ``mu`` schedule one batch of backward passes
        runs at once (:func:`resolve_mu_ladder`): an int ``n >= 1`` (1, the default:
        one after another) or ``"auto"`` (1 on the CPU, ``MU_LADDER`` on
        accelerators). The same pass, ``mu`` and schedule as trying them one after
        another (to rounding); under ``vmap`` the seeds would no longer wait for the
        one needing the most retries (not yet timed on a card: docs/PERF.md).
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
    box_qp_unroll: int | str | None = "auto"
    mu_ladder: int | str = 1
    cold_iterations: int = 1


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
    box_qp_unroll: int | str | None = "auto",
    mu_ladder: int | str = 1,
    cold_iterations: int = 1,
) -> ILQGParams:
    """Checks iLQG hyperparameters; ``ValueError`` names the bad one."""
    check_int("iterations", iterations)
    check_int("cold_iterations", cold_iterations)
    # Numbers are checked, never converted: a string is a TypeError naming the key.
    for name, v in (("mu_init", mu_init), ("mu_min", mu_min), ("tol", tol)):
        if not check_number(name, v, "a number >= 0") >= 0:
            raise ValueError(f"{name}: must be >= 0, got {v!r}")
    check_positive("mu_max", mu_max)
    if not check_number("mu_factor", mu_factor, "a number > 1") > 1:
        raise ValueError(f"mu_factor: must be > 1, got {mu_factor!r}")
    z_min = check_number("z_min", z_min, "a finite number")
    if not np.isfinite(z_min):
        raise ValueError(f"z_min: must be finite, got {z_min!r}")
    alphas = tuple(float(a) for a in check_numbers("alphas", np.atleast_1d(alphas)).ravel())
    if not alphas or any(not (0 < a <= 1) for a in alphas):
        raise ValueError(f"alphas: must be a non-empty sequence of steps in (0, 1], got {alphas}")
    check_choice("line_search", line_search, LINE_SEARCHES)
    check_choice("derivatives", derivatives, derivatives_lib.METHODS)
    check_positive("fd_eps", fd_eps)
    lqr.check_box_qp_unroll(box_qp_unroll)
    check_mu_ladder(mu_ladder)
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
        box_qp_unroll=box_qp_unroll,
        mu_ladder=mu_ladder,
        cold_iterations=int(cold_iterations),
    )


# The tries of the mu schedule one batched backward pass runs on an accelerator under
# mu_ladder="auto": on a card a pass costs its 75 sequential steps at any batch width,
# and from mu_init the schedule needs five retries to reach 1e-3 (docs/PERF.md, "The
# InTO step at its floor").
MU_LADDER = 8


def check_mu_ladder(mu_ladder: int | str) -> None:
    """Raises ``ValueError`` unless ``mu_ladder`` is ``"auto"`` or an int ``>= 1``."""
    if isinstance(mu_ladder, str) and mu_ladder == "auto":
        return
    if isinstance(mu_ladder, bool) or not isinstance(mu_ladder, int) or mu_ladder < 1:
        raise ValueError(f'mu_ladder: must be "auto" or an int >= 1, got {mu_ladder!r}')


def resolve_mu_ladder(mu_ladder: int | str = "auto") -> int:
    """The tries of the ``mu`` schedule one batch of backward passes runs at once.

    ``"auto"`` (resolved when the program is traced): 1 where JAX's default backend is
    the CPU, where a pass costs its flops and the tries run one after another;
    :data:`MU_LADDER` elsewhere, where a batch of passes costs what one does.

    Raises:
      ValueError: ``mu_ladder`` is not ``"auto"`` or an int ``>= 1``.
    """
    check_mu_ladder(mu_ladder)
    if mu_ladder == "auto":
        return 1 if jax.default_backend() == "cpu" else MU_LADDER
    return mu_ladder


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
      extra: trajectories of the extra members (``None`` without them).
      policy: the :class:`FeedbackPolicy` of the last iteration.
      passes: backward passes run. alpha: the step of the last accepted step.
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
    policy: FeedbackPolicy | None = None
    passes: jax.Array | int = 0
    alpha: jax.Array | float = 0.0


class _Fixed(NamedTuple):
    """What every iteration of one :func:`solve` reads, built once outside its loop.

    Attributes:
      x0: the initial state ``[nx]``. lower, upper: control bounds ``[nu]``.
      alphas: line-search steps ``[J]``.
      zeros_bp: a backward pass of zeros (the retry loop's first carry).
      extra_members: ``(U_nominal [T, nu], bp) -> ExtraMembers`` of each iteration's
        forward batch (``None`` without extra members).
    """

    x0: jax.Array
    lower: jax.Array
    upper: jax.Array
    alphas: jax.Array
    zeros_bp: lqr.BackwardPass
    extra_members: Callable[[jax.Array, lqr.BackwardPass], ExtraMembers] | None = None


class _LineSearch(NamedTuple):
    """The outcome of one line search.

    Attributes:
      chosen: the trajectory of the chosen step (meaningful where ``accepted``).
      accepted: a step was accepted ``[]``. cost: its smooth cost ``[]``.
      expected: the reduction the model predicted for it ``[]``.
      all_finite: every rollout of the search was finite ``[]``.
      extra: the trajectories of the extra members (``None`` without them).
      alpha: the chosen step size ``[]``.
    """

    chosen: Trajectory
    accepted: jax.Array
    cost: jax.Array
    expected: jax.Array
    all_finite: jax.Array
    extra: Trajectory | None
    alpha: jax.Array


def _zeros_backward_pass(T: int, nu: int, nx: int, dtype) -> lqr.BackwardPass:
    return lqr.BackwardPass(
        k=jnp.zeros((T, nu), dtype),
        K=jnp.zeros((T, nu, nx), dtype),
        Quu=jnp.zeros((T, nu, nu), dtype),
        Qux=jnp.zeros((T, nu, nx), dtype),
        Qxx=jnp.zeros((T, nx, nx), dtype),
        free=jnp.ones((T, nu), bool),
        expected=jnp.zeros(2, dtype),
        success=jnp.zeros((), bool),
    )


def _backward_pass_with_retries(
    lin: derivatives_lib.Linearization,
    cd: derivatives_lib.CostDerivatives,
    mu: jax.Array,
    dmu: jax.Array,
    du_lower: jax.Array,
    du_upper: jax.Array,
    fixed: _Fixed,
    params: ILQGParams,
) -> tuple[lqr.BackwardPass, jax.Array, jax.Array, jax.Array]:
    """The backward pass (:func:`into_jax.lqr.backward_pass`), retried with a larger
    ``mu`` until every ``Quu`` is positive definite or ``mu > mu_max``.

    The first try uses ``mu``; each retry first raises it by Tassa's schedule
    (``dmu = max(dmu f, f)``, ``mu = max(mu dmu, mu_min)``). ``A [T, nx, nx]``,
    ``B [T, nx, nu]`` come from ``lin``; ``du_lower, du_upper [T, nu]`` bound the
    control change.

    Returns:
      ``(bp, mu, dmu, passes)``: the last pass (``bp.success`` says whether it is
      usable), the regularisation it used, and the number of passes run.
    """

    def cond(c):
        tries, mu_c, _, bp_c = c
        return (tries == 0) | (~bp_c.success & (mu_c <= params.mu_max))

    def one(mu_c):
        return lqr.backward_pass(
            lin.A, lin.B, cd, mu_c, du_lower, du_upper, box_qp_unroll=params.box_qp_unroll
        )

    def body(c):
        tries, mu_c, dmu_c, _ = c
        mu_c, dmu_c = jax.lax.cond(
            tries > 0, lambda: _increase(mu_c, dmu_c, params), lambda: (mu_c, dmu_c)
        )
        return tries + 1, mu_c, dmu_c, one(mu_c)

    start = (jnp.zeros((), jnp.int32), mu, dmu, fixed.zeros_bp)
    rungs = resolve_mu_ladder(params.mu_ladder)
    if rungs > 1:
        # The schedule's first tries in one batch: (mu_i, dmu_i) is the i-th try's
        # regularisation, and try i runs in sequence only where every earlier one
        # failed and mu_{i-1} <= mu_max. The loop below goes on from the try the
        # sequence would stop at (a success, or the last one run), so passes, mu and
        # dmu are those of trying them one after another.
        mus, dmus = [mu], [dmu]
        for _ in range(rungs - 1):
            m, d = _increase(mus[-1], dmus[-1], params)
            mus.append(m)
            dmus.append(d)
        mus, dmus = jnp.stack(mus), jnp.stack(dmus)
        bps = jax.vmap(one)(mus)
        ran = jnp.concatenate([jnp.ones((1,), bool), jnp.cumprod(mus[:-1] <= params.mu_max) > 0])
        stop = bps.success & ran
        last = jnp.where(jnp.any(stop), jnp.argmax(stop), jnp.sum(ran) - 1)
        pick = jax.tree.map(lambda a: a[last], bps)
        start = (last.astype(jnp.int32) + 1, mus[last], dmus[last], pick)
    passes, mu, dmu, bp = jax.lax.while_loop(cond, body, start)
    return bp, mu, dmu, passes


def _judge(
    trajs: Trajectory,
    expected: jax.Array,
    cost: jax.Array,
    bp_success: jax.Array,
    z_min: float,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The acceptance rule for forward-pass rollouts with a leading batch axis ``[J]``.

    A step of smooth cost ``J_j`` from the nominal cost ``cost`` is accepted when the
    backward pass succeeded, its rollout and cost are finite, the actual reduction
    ``a_j = cost - J_j`` is positive, and ``a_j >= z_min e_j`` where the predicted
    reduction ``e_j [J]`` (``expected``) is positive.

    Returns:
      ``(costs [J], ok [J], finite [J])``: the costs (``inf`` where not finite),
      which steps are accepted, which rollouts are finite.
    """
    costs = _safe_cost(trajs.smooth_cost)
    actual = cost - costs
    finite = jnp.all(jnp.isfinite(trajs.X), axis=(-2, -1)) & jnp.all(
        jnp.isfinite(trajs.U), axis=(-2, -1)
    )
    ratio_ok = jnp.where(expected > 0, actual >= z_min * expected, actual > 0)
    ok = bp_success & finite & jnp.isfinite(costs) & ratio_ok & (actual > 0)
    return costs, ok, finite


def _forward_batch(
    problem: Problem,
    s: _SolveState,
    bp: lqr.BackwardPass,
    alpha_j: jax.Array,
    members: ExtraMembers | None,
    fixed: _Fixed,
) -> tuple[Trajectory, Trajectory | None]:
    """Forward-pass rollouts of the steps ``alpha_j [J]``, ``u_t = clip(U_t + alpha k_t
    + K_t (x_t - X_t))``, and of the extra ``members`` (:class:`ExtraMembers`, ``M``
    of them) in the same ``vmap``: one sequential pass over the horizon.

    Returns:
      ``(trajs, extra_trajs)``: fields with a leading ``J`` and ``M`` (``None``
      without members).
    """
    J = alpha_j.shape[0]
    T, nu = s.U.shape
    nx = s.X.shape[-1]
    if members is None:
        trajs = jax.vmap(rollout_feedback, in_axes=(None, 0, None, None, None, None, 0))(
            problem, batched_start(fixed.x0, J), s.U, s.X, bp.K, bp.k, alpha_j
        )
        return trajs, None
    M = members.U.shape[0]
    both = jax.vmap(rollout_feedback, in_axes=(None, 0, 0, None, 0, 0, 0))(
        problem,
        batched_start(fixed.x0, J + M),
        jnp.concatenate([jnp.broadcast_to(s.U, (J, T, nu)), members.U.astype(s.U.dtype)]),
        s.X,
        jnp.concatenate([jnp.broadcast_to(bp.K, (J, T, nu, nx)), members.K.astype(bp.K.dtype)]),
        jnp.concatenate([jnp.broadcast_to(bp.k, (J, T, nu)), members.k.astype(bp.k.dtype)]),
        jnp.concatenate([alpha_j, members.alpha.astype(alpha_j.dtype)]),
    )
    extra_trajs = jax.tree.map(lambda a: a[J:], both)
    chex.assert_shape(extra_trajs.U, (M, T, nu))
    return jax.tree.map(lambda a: a[:J], both), extra_trajs


def _parallel_line_search(
    problem: Problem,
    s: _SolveState,
    bp: lqr.BackwardPass,
    expected: jax.Array,
    members: ExtraMembers | None,
    fixed: _Fixed,
    params: ILQGParams,
) -> _LineSearch:
    """Every step ``alpha_j`` (and the extra members) in one batch of rollouts; the
    cheapest accepted step (:func:`_judge`) wins. ``expected [J]``: the predicted
    reductions ``-(alpha_j e0 + alpha_j^2 e1)``."""
    trajs, extra_trajs = _forward_batch(problem, s, bp, fixed.alphas, members, fixed)
    chex.assert_shape(trajs.X, (len(params.alphas), *s.X.shape))
    costs, ok, finite = _judge(trajs, expected, s.cost, bp.success, params.z_min)
    best = jnp.argmin(jnp.where(ok, costs, jnp.inf))
    return _LineSearch(
        chosen=jax.tree.map(lambda a: a[best], trajs),
        accepted=jnp.any(ok),
        cost=costs[best],
        expected=expected[best],
        all_finite=jnp.all(finite),
        extra=extra_trajs,
        alpha=fixed.alphas[best],
    )


def _backtracking_line_search(
    problem: Problem,
    s: _SolveState,
    bp: lqr.BackwardPass,
    expected: jax.Array,
    members: ExtraMembers | None,
    fixed: _Fixed,
    params: ILQGParams,
) -> _LineSearch:
    """The authors' rule: the steps ``alpha_j`` in order, one rollout each, and the
    first accepted one (:func:`_judge`) wins. ``alpha_0`` is rolled out with the
    extra members; the next step only while none was accepted (and never after a
    failed backward pass). ``expected [J]`` as in :func:`_parallel_line_search`."""
    alphas, n_alpha = fixed.alphas, len(params.alphas)
    first, extra_trajs = _forward_batch(problem, s, bp, alphas[:1], members, fixed)
    costs0, ok0, fin0 = _judge(first, expected[:1], s.cost, bp.success, params.z_min)
    one = jax.tree.map(lambda a: a[0], first)

    def cond(c):
        j, _, ok_c, _, _ = c
        return ~ok_c & (j < n_alpha) & bp.success

    def body(c):
        j, _, _, _, fin_c = c
        traj_j = rollout_feedback(problem, fixed.x0, s.U, s.X, bp.K, bp.k, alphas[j])
        cost_j, ok_j, fin_j = _judge(traj_j, expected[j], s.cost, bp.success, params.z_min)
        return j + 1, traj_j, ok_j, cost_j, fin_c & fin_j

    j, chosen, accepted, cost, all_finite = jax.lax.while_loop(
        cond, body, (jnp.ones((), jnp.int32), one, ok0[0], costs0[0], fin0[0])
    )
    return _LineSearch(
        chosen=chosen,
        accepted=accepted,
        cost=cost,
        expected=expected[j - 1],
        all_finite=all_finite,
        extra=extra_trajs,
        alpha=alphas[j - 1],
    )


def _iteration(problem: Problem, s: _SolveState, fixed: _Fixed, params: ILQGParams) -> _SolveState:
    """One iLQG iteration from the plan ``(s.X [T+1, nx], s.U [T, nu])``.

    Derivatives (non-finite ones raise ``mu``), the backward pass with retries, the
    line search (``params.line_search``) over the predicted reductions
    ``e_j = -(alpha_j e0 + alpha_j^2 e1)``, then the acceptance bookkeeping: an
    accepted step replaces the plan and lowers ``mu``, a rejected one raises it.
    Converged: an accepted step improved by at most ``tol |cost|``, or no step was
    accepted and the model predicts at most that much.
    """
    lin = derivatives_lib.linearize(problem, s.X, s.U, params.derivatives, params.fd_eps)
    cd = derivatives_lib.quadratize(problem, s.X, s.U)
    bad_derivs = lin.nonfinite | cd.nonfinite
    mu, dmu = jax.lax.cond(
        bad_derivs, lambda: _increase(s.mu, s.dmu, params), lambda: (s.mu, s.dmu)
    )
    du_lower, du_upper = fixed.lower - s.U, fixed.upper - s.U
    bp, mu, dmu, passes = _backward_pass_with_retries(
        lin, cd, mu, dmu, du_lower, du_upper, fixed, params
    )
    alphas = fixed.alphas
    expected = -(alphas * bp.expected[0] + alphas**2 * bp.expected[1])
    search = (
        _parallel_line_search if params.line_search == "parallel" else _backtracking_line_search
    )
    members = None if fixed.extra_members is None else fixed.extra_members(s.U, bp)
    ls = search(problem, s, bp, expected, members, fixed, params)

    improvement = jnp.where(ls.accepted, s.cost - ls.cost, 0.0)
    converged = ls.accepted & (improvement <= params.tol * jnp.abs(s.cost))
    # Nothing left to gain: the model predicts (almost) no reduction.
    flat = bp.success & (jnp.max(jnp.abs(expected)) <= params.tol * jnp.abs(s.cost))
    converged = converged | (flat & ~ls.accepted)

    mu_acc, dmu_acc = _decrease(mu, dmu, params)
    mu_rej, dmu_rej = _increase(mu, dmu, params)
    bp_kept = jax.tree.map(lambda a, b: jnp.where(bp.success, a, b), bp, s.bp)
    accepted = ls.accepted
    return _SolveState(
        U=jnp.where(accepted, ls.chosen.U, s.U),
        X=jnp.where(accepted, ls.chosen.X, s.X),
        cost=jnp.where(accepted, ls.cost, s.cost),
        mu=jnp.where(accepted, mu_acc, mu_rej),
        dmu=jnp.where(accepted, dmu_acc, dmu_rej),
        it=s.it + 1,
        done=converged | (~accepted & (mu_rej > params.mu_max)),
        converged=converged,
        accepted=s.accepted | accepted,
        nonfinite=s.nonfinite | bad_derivs | ~ls.all_finite,
        # Keep the last good pass for the sampler but record this pass's outcome.
        bp=bp_kept._replace(success=bp.success | s.bp.success),
        expected_reduction=jnp.where(accepted, ls.expected, s.expected_reduction),
        traj=jax.tree.map(lambda a, b: jnp.where(accepted, a, b), ls.chosen, s.traj),
        extra=ls.extra,
        policy=FeedbackPolicy(U=s.U, X=s.X, K=bp.K, k=bp.k, valid=bp.success),
        passes=s.passes + passes,
        alpha=jnp.where(accepted, ls.alpha, s.alpha),
    )


def _check_inputs(problem: Problem, x0: jax.Array, U: jax.Array, params: ILQGParams) -> None:
    """Shapes of ``x0 [nx]`` and ``U [T, nu]``; for a plain problem also what its
    functions return (a task checked its own when it was built)."""
    if problem.task is not None:
        problem.task.check_state(x0, "x0")
    elif not (isinstance(x0, jax.Array | np.ndarray) and x0.ndim == 1):
        raise ValueError(
            f"x0: expected a state array of shape (nx,), got {getattr(x0, 'shape', x0)!r:.80}"
        )
    if not jnp.issubdtype(x0.dtype, jnp.floating):
        raise TypeError(f"x0: expected a float state array, got dtype {x0.dtype}")
    nu = problem.nu
    if jnp.ndim(U) != 2 or U.shape[1:] != (nu,) or U.shape[0] < 1:
        raise ValueError(f"U: expected controls of shape (T, {nu}), got {jnp.shape(U)}")
    if problem.task is not None:
        return
    if params.derivatives == "implicit":
        raise ValueError(
            "derivatives: 'implicit' differentiates MJX's constraint solve and needs a Task; "
            "for a Problem of plain functions use 'jacfwd' or 'central' "
            "(ilqg.make_params(derivatives=...))"
        )
    x = jax.ShapeDtypeStruct(x0.shape, x0.dtype)
    u = jax.ShapeDtypeStruct((nu,), x0.dtype)
    for name, fn, args, want in (
        ("dynamics", problem.dynamics, (x, u), x0.shape),
        ("running_cost", problem.running_cost, (x, u), ()),
        ("terminal_cost", problem.terminal_cost, (x,), ()),
    ):
        out = jax.eval_shape(fn, *args)
        if getattr(out, "shape", None) != want:
            shape = getattr(out, "shape", type(out).__name__)
            raise ValueError(f"{name}: must return shape {want}, returned {shape}")


def _initial_state(
    problem: Problem,
    x0: jax.Array,
    U: jax.Array,
    params: ILQGParams,
    extra_members: Callable[[jax.Array, lqr.BackwardPass], ExtraMembers] | None,
    nominal: Trajectory | None,
) -> tuple[_SolveState, _Fixed]:
    """The first carry of :func:`solve`'s loop and what every iteration reads.

    The plan is ``U [T, nu]`` clipped (non-finite entries 0) and its trajectory from
    ``x0 [nx]`` is ``nominal`` or a rollout; ``mu = mu_init``, ``dmu = 1``, a zero
    backward pass. With ``extra_members``, the carry holds zero trajectories of their
    shapes (:func:`jax.eval_shape` of the function on the first carry).
    """
    T, nu, nx = U.shape[0], problem.nu, x0.shape[0]
    dtype = x0.dtype
    fixed = _Fixed(
        x0=x0,
        lower=problem.u_lower.astype(dtype),
        upper=problem.u_upper.astype(dtype),
        alphas=jnp.asarray(params.alphas, dtype),
        zeros_bp=_zeros_backward_pass(T, nu, nx, dtype),
        extra_members=extra_members,
    )
    U = clip_plan(problem, U, dtype)
    traj = rollout(problem, x0, U) if nominal is None else nominal
    init = _SolveState(
        U=U,
        X=traj.X,
        cost=_safe_cost(traj.smooth_cost),
        mu=jnp.asarray(params.mu_init, dtype),
        dmu=jnp.ones((), dtype),
        it=jnp.zeros((), jnp.int32),
        done=jnp.zeros((), bool),
        converged=jnp.zeros((), bool),
        accepted=jnp.zeros((), bool),
        nonfinite=~jnp.isfinite(traj.smooth_cost),
        bp=fixed.zeros_bp,
        expected_reduction=jnp.zeros((), dtype),
        traj=traj,
        policy=FeedbackPolicy(
            U=U, X=traj.X, K=fixed.zeros_bp.K, k=fixed.zeros_bp.k, valid=jnp.zeros((), bool)
        ),
        passes=jnp.zeros((), jnp.int32),
        alpha=jnp.zeros((), dtype),
    )
    if extra_members is None:
        return init, fixed
    M = jax.eval_shape(extra_members, U, fixed.zeros_bp).U.shape[0]
    # The shapes of one rollout, with a leading M (tracing the batch would batch the
    # loop body once more, only for its shapes).
    init = init._replace(
        extra=jax.tree.map(
            lambda a: jnp.zeros((M, *a.shape), a.dtype),
            jax.eval_shape(lambda: rollout(problem, x0, U)),
        )
    )
    return init, fixed


@precise
def solve(
    problem: Problem | Task,
    x0: jax.Array,
    U: jax.Array,
    params: ILQGParams | None = None,
    extra: jax.Array | None = None,
    nominal: Trajectory | None = None,
    nominal_reused: jax.Array | bool = False,
    extra_members: Callable[[jax.Array, lqr.BackwardPass], ExtraMembers] | None = None,
) -> ILQGResult:
    """Runs up to ``params.iterations`` iLQG iterations from the plan ``U`` (up to
    ``params.cold_iterations`` where ``U`` is all zeros: a cold start), stopping early
    where iLQG has converged.

    Args:
      problem: a :class:`~into_jax.problem.Problem` of plain functions, or a
        :class:`~into_jax.task.Task` (run as ``task.problem()``); its smooth cost is
        minimised. A plain problem needs ``params.derivatives`` ``"jacfwd"`` or
        ``"central"`` (``"implicit"`` differentiates a task's MJX constraint solve).
      x0: initial state ``[nx]``.
      U: warm start ``[T, nu]``; clipped to the control bounds.
      params: hyperparameters from :func:`make_params`.
      extra: optional open-loop plans ``[M, T, nu]`` that do not depend on iLQG
        (e.g. a sampler's noisy samples). They are rolled out in the same ``vmap`` as
        the line search (with the first step under ``"backtracking"``), one batch of
        ``len(alphas) + M`` (or ``1 + M``) rollouts instead of two
        sequential batches; their trajectories are ``result.extra``. (With
        ``iterations > 1`` every iteration rolls them out again; the last one is kept.)
      extra_members: instead of ``extra``, a function ``(U_nominal [T, nu], bp) ->``
        :class:`ExtraMembers` of each iteration's nominal plan and backward pass
        (:class:`~into_jax.lqr.BackwardPass`): rollouts under iLQG's own feedback (e.g.
        samples around its local policy) that join the line search's batch, so they
        cost no pass over the horizon of their own; their trajectories are
        ``result.extra``.
      nominal: the trajectory of the warm start (of ``U`` clipped, from ``x0``), where the
        caller has it (:func:`nominal_trajectory`); ``None``: rolled out here.
      nominal_reused: recorded as ``result.nominal_reused`` (whether ``nominal`` was
        predicted rather than simulated).

    Returns:
      An :class:`ILQGResult`. ``U`` is always finite: a step whose rollout is not
      finite is never accepted.

    Raises:
      ValueError: ``x0`` or ``U`` has the wrong shape, ``extra`` is not ``[M, T, nu]``,
        or a plain problem asks for ``"implicit"`` derivatives or its functions return
        the wrong shapes.
    """
    params = ILQGParams() if params is None else params
    problem = as_problem(problem)
    _check_inputs(problem, x0, U, params)
    if extra is not None:
        if extra_members is not None:
            raise ValueError("extra: pass either extra or extra_members, not both")
        extra = jnp.asarray(extra, x0.dtype)
        if extra.ndim != 3 or extra.shape[1:] != U.shape:
            raise ValueError(
                f"extra: expected plans of shape (M, {U.shape[0]}, {U.shape[1]}), got {extra.shape}"
            )
        members = open_loop_members(extra, x0.shape[0])
        extra_members = lambda U_nominal, bp: members  # noqa: E731
    init, fixed = _initial_state(problem, x0, U, params, extra_members, nominal)
    # A zero plan is no warm start: its budget is the cold start's (ILQGParams).
    budget = params.iterations
    if params.cold_iterations > params.iterations:
        budget = jnp.where(jnp.all(U == 0), params.cold_iterations, params.iterations)
    s = jax.lax.while_loop(
        lambda s: (s.it < budget) & ~s.done,
        lambda s: _iteration(problem, s, fixed, params),
        init,
    )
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
        nominal=init.traj,
        extra=s.extra,
        nominal_reused=jnp.asarray(nominal_reused, bool),
        policy=s.policy,
        backward_passes=s.passes,
        alpha=s.alpha,
    )


def clip_plan(task: Task | Problem, U: jax.Array, dtype) -> jax.Array:
    """The warm start iLQG plans from: ``U`` in ``dtype``, non-finite entries 0, clipped."""
    problem = as_problem(task)
    lower, upper = problem.u_lower.astype(dtype), problem.u_upper.astype(dtype)
    return jnp.clip(jnp.where(jnp.isfinite(U), U, 0.0).astype(dtype), lower, upper)


# How close the measured state must be to the predicted one for the prediction to be
# reused: rounding of the same physics step in two compiled contexts, not model error.
REUSE_RTOL, REUSE_ATOL = 1e-5, 1e-6


def nominal_trajectory(
    task: Task | Problem, x: jax.Array, U: jax.Array, prediction: Prediction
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
    backward_passes: jax.Array | int = 0
    alpha: jax.Array | float = 0.0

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
            backward_passes=r.backward_passes,
            alpha=r.alpha,
        )


def ilqg(task: Task, *, reuse_nominal: bool = True, **hyperparameters) -> Controller:
    """The iLQG MPC controller: each step runs :func:`solve` from the shifted plan.

    Keyword arguments are those of :func:`make_params` (``iterations=1``,
    ``cold_iterations=1``, ``mu_init``, ``mu_min``, ``mu_max``, ``mu_factor``,
    ``alphas``, ``tol``, ``z_min``, ...). With ``cold_iterations=20`` (what
    :func:`into_jax.make_controller` gives a task without settings of its own) the first
    step, from the zero plan of ``init()``, iterates to convergence, every later one
    runs ``iterations`` from the shifted plan.

    ``reuse_nominal`` (a speed switch; results equal to rounding): the state carries the
    trajectory of the returned plan (:class:`~into_jax.controller.Prediction`), and the
    next step takes its nominal trajectory from it where the plant did what the model
    predicted (:func:`nominal_trajectory`): one rollout per step instead of two.
    """
    params = make_params(**hyperparameters)
    if not isinstance(reuse_nominal, bool):
        raise TypeError(f"reuse_nominal: expected a bool, got {reuse_nominal!r}")

    @precise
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
