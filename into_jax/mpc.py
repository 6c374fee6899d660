"""A thin receding-horizon driver (the paper's Algorithm 1 loop).

* :func:`make_mpc_step` jits one control step of controller + plant;
* :func:`run_episode` is a whole episode as one pure function (``lax.while_loop``
  over control steps), ``vmap``-able over seeds. It stops once the task's success
  criterion has held for ``success_hold_steps`` consecutive steps, so cost is only
  counted until completion; under ``vmap`` the loop runs until every seed is done
  or the budget is spent.
* The same episode in chunks: :func:`start_episode` builds the loop's carry
  (:class:`EpisodeCarry`), :func:`advance_episode` runs up to ``max_steps`` more
  control steps of it (``max_steps`` may be traced, so one compiled program serves
  every chunk), :func:`finish_episode` turns a carry into the :class:`EpisodeResult`.
  The carry is a pytree of arrays that can be saved between chunks; an episode run
  in chunks is the episode run whole, bit for bit (the same loop body, stopped and
  continued). :func:`start_episodes` and :func:`advance_episodes` are the same over
  seeds.

The plant is the task's own MJX control step; the executed cost is the smooth
running cost ``l(x_t, u_t)`` (the objective all methods share).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from into_jax.controller import Controller
from into_jax.precision import precise
from into_jax.task import Task


class StepDiagnostics(NamedTuple):
    """Per-step weight diagnostics along an episode (``[N]`` each; NaN / false for
    controllers that report none, and after completion).

    Attributes:
      greedy: the heaviest sample was the cheapest (``argmax w == argmin S``).
      ess: effective sample size of the step's weights.
      cost_range: ``(max S - min S) / lambda`` over the samples (log-weight units).
      prior_range: spread of the Gaussian (KL) terms of ``log w`` over the samples.
      winner_kind: the kind of the heaviest sample (``into_jax.sampler.KIND_*``: 0 the
        previous-plan candidate, 1 the ``u_iLQG`` candidate, 2 a sample from ``q``, 3
        a sample from ``C``); -1 where the step reported none.
      pick_changed: the Gaussian (KL, proposal) terms moved the pick off ``argmin S``.
      kl_share: their share of the log-weights' spread (``Decision.kl_share``).
      beta: the ``beta`` of the iLQG term used (NaN without one).
    """

    greedy: jax.Array
    ess: jax.Array
    cost_range: jax.Array
    prior_range: jax.Array
    winner_kind: jax.Array
    pick_changed: jax.Array
    kl_share: jax.Array
    beta: jax.Array


def step_diagnostics(info: Any, dtype: Any) -> StepDiagnostics:
    """The :class:`StepDiagnostics` row of one step's controller ``info``."""
    d = getattr(info, "diagnostics", None)
    none = empty_step_diagnostics(dtype)
    if d is None:
        return none
    decision = getattr(info, "decision", None)
    ess = jnp.asarray(info.ess, dtype)
    reported = jnp.isfinite(ess)  # the iLQG variant of a batch reports no weights
    row = none._replace(
        greedy=jnp.asarray(d.greedy, bool),
        ess=ess,
        cost_range=jnp.asarray(d.cost_range, dtype),
        prior_range=jnp.asarray(d.prior_range, dtype),
    )
    if decision is not None:
        row = row._replace(
            winner_kind=jnp.where(reported, decision.winner_kind, -1).astype(jnp.int32),
            pick_changed=jnp.asarray(decision.pick_changed, bool) & reported,
            kl_share=jnp.where(reported, decision.kl_share, jnp.nan).astype(dtype),
        )
    beta = getattr(info, "beta", None)
    if beta is not None and getattr(info, "ilqg", None) is not None:
        row = row._replace(beta=jnp.where(reported, beta, jnp.nan).astype(dtype))
    return row


def empty_step_diagnostics(dtype: Any, shape: tuple[int, ...] = ()) -> StepDiagnostics:
    """A :class:`StepDiagnostics` that reports nothing (NaN, false, -1), of ``shape``."""
    nan = jnp.full(shape, jnp.nan, dtype)
    return StepDiagnostics(
        greedy=jnp.zeros(shape, bool),
        ess=nan,
        cost_range=nan,
        prior_range=nan,
        winner_kind=jnp.full(shape, -1, jnp.int32),
        pick_changed=jnp.zeros(shape, bool),
        kl_share=nan,
        beta=nan,
    )


class EpisodeResult(NamedTuple):
    """One closed-loop episode.

    Attributes:
      X: visited states ``[N+1, nx]`` (rows after completion repeat the last state).
      U: applied controls ``[N, nu]`` (zero after completion).
      costs: running cost per step ``[N]`` (zero after completion).
      total_cost: sum of ``costs`` (cost until completion).
      success: the criterion held for ``success_hold_steps`` within the budget and
        ``task.failure`` never fired.
      failed: ``task.failure`` fired at some step (the episode then runs on to the
        budget, counting cost, but cannot succeed).
      steps: control steps run (until completion, or ``N``).
      guard_steps: steps where a NaN guard fired (derivatives, samples or plant).
      nominal_reused_steps: steps where iLQG took its nominal trajectory from the
        previous step's prediction (``reuse_nominal``; 0 for controllers without iLQG).
      plant_nonfinite: the plant state became non-finite and the episode stopped.
      diagnostics: :class:`StepDiagnostics` of the sampler's weights per step.
    """

    X: jax.Array
    U: jax.Array
    costs: jax.Array
    total_cost: jax.Array
    success: jax.Array
    failed: jax.Array
    steps: jax.Array
    guard_steps: jax.Array
    plant_nonfinite: jax.Array
    diagnostics: StepDiagnostics
    nominal_reused_steps: jax.Array | int = 0


def guard_fired(info: Any) -> jax.Array:
    """Whether a NaN guard of the controller fired this step: ``info.guard`` ``[]``.

    Every controller's ``info`` has the boolean ``guard``
    (:class:`~into_jax.controller.Controller`): ``ILQGInfo`` and ``GradShootInfo``
    its ``nonfinite``; ``PSInfo`` and ``CEMInfo`` its ``fallback``; ``SamplerInfo``
    its ``fallback`` or iLQG's ``nonfinite``.

    Raises:
      TypeError: ``info`` has no ``guard``.
    """
    try:
        guard = info.guard
    except AttributeError:
        raise TypeError(
            f"info: a controller's info must have a boolean `guard` (see "
            f"into_jax.controller.Controller), got {type(info).__name__}"
        ) from None
    return jnp.asarray(guard, bool)


def nominal_reused(info: Any) -> jax.Array:
    """Whether iLQG reused the predicted nominal this step (``[]`` bool; false for
    controllers without iLQG): ``info.nominal_reused`` or ``info.ilqg.nominal_reused``."""
    inner = getattr(info, "ilqg", info)
    return jnp.asarray(getattr(inner, "nominal_reused", False), bool)


class EpisodeCarry(NamedTuple):
    """The state of an episode between control steps: the carry of the episode's
    ``while_loop`` (one control step per trip), and what :func:`advance_episode`
    takes and returns. Shapes of one episode (a batch of episodes adds leading axes).

    Attributes:
      t: control steps run ``[]`` int32.
      x: the plant's state ``[nx]``.
      ctrl: the controller's state (e.g. a :class:`~into_jax.controller.PlanState`).
      key: the PRNG key still to split ``[2]``.
      hold: consecutive steps of success ``[]`` int32.
      done: success held for ``success_hold_steps`` (and no failure) ``[]`` bool.
      failed: ``task.failure`` fired ``[]`` bool.
      broken: the plant state became non-finite ``[]`` bool.
      total: cost so far ``[]``.
      guards: steps with a guard ``[]`` int32.
      reused: steps that reused the predicted nominal ``[]`` int32.
      X: states ``[N+1, nx]``; U: controls ``[N, nu]``; costs: running costs ``[N]``;
        diag: :class:`StepDiagnostics` rows ``[N]``: the rows of
        :class:`EpisodeResult` filled so far (``N``: the budget).
    """

    t: jax.Array
    x: jax.Array
    ctrl: Any
    key: jax.Array
    hold: jax.Array
    done: jax.Array
    failed: jax.Array
    broken: jax.Array
    total: jax.Array
    guards: jax.Array
    reused: jax.Array
    X: jax.Array
    U: jax.Array
    costs: jax.Array
    diag: StepDiagnostics


def make_mpc_step(
    task: Task, controller: Controller, *, compiler_options: dict | None = None
) -> Callable:
    """Jitted ``(state, x, key) -> (u, state, info, x_next)``: plan, then step the plant.

    ``compiler_options``: XLA options of the program, e.g. :func:`into_jax.compiler_options`
    (on the CPU: XLA's older fusion emitter, which compiles MJX programs faster, with the
    same results). JAX accepts them only on a top-level ``jax.jit``: with them, the
    returned function cannot be called inside another ``jit``, ``scan`` or ``vmap``
    trace. ``None`` (the default): none, and it can.
    """
    if compiler_options is not None and not isinstance(compiler_options, dict):
        raise TypeError(
            f"compiler_options: expected a dict or None, got {type(compiler_options).__name__}"
        )

    @precise
    def mpc_step(state, x, key):
        u, state, info = controller.step(state, x, key)
        return u, state, info, task.step(x, u)

    return jax.jit(mpc_step, compiler_options=compiler_options)


def as_state(x: Any, arg: str = "x0") -> jax.Array:
    """``x`` as a float array: lists and integer or bool arrays become float32."""
    try:
        arr = jnp.asarray(x)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{arg}: expected a numeric state array, got {type(x).__name__}") from err
    if jnp.issubdtype(arr.dtype, jnp.floating):
        return arr
    if jnp.issubdtype(arr.dtype, jnp.integer) or arr.dtype == jnp.bool_:
        return arr.astype(jnp.float32)
    raise TypeError(f"{arg}: expected a real-valued state, got dtype {arr.dtype}")


def _num_steps(task: Task, num_steps: Any) -> int:
    """The episode budget ``N`` (``task.episode_steps`` by default), checked."""
    if num_steps is None:
        num_steps = task.episode_steps
    if isinstance(num_steps, (bool, np.bool_)) or not isinstance(num_steps, (int, np.integer)):
        raise TypeError(f"num_steps: expected an integer >= 1, got {num_steps!r}")
    N = int(num_steps)
    if N < 1:
        raise ValueError(f"num_steps: must be >= 1, got {N}")
    return N


def _initial_carry(
    task: Task,
    controller: Controller,
    x0: jax.Array,
    key: jax.Array,
    N: int,
    U0: jax.Array | None = None,
) -> EpisodeCarry:
    """The loop's carry before the first control step."""
    task.check_state(x0, "x0")
    x0 = as_state(x0, "x0")
    dtype = x0.dtype
    return EpisodeCarry(
        t=jnp.zeros((), jnp.int32),
        x=x0,
        ctrl=controller.init(U0),
        key=key,
        hold=jnp.zeros((), jnp.int32),
        done=jnp.zeros((), bool),
        failed=jnp.zeros((), bool),
        broken=jnp.zeros((), bool),
        total=jnp.zeros((), dtype),
        guards=jnp.zeros((), jnp.int32),
        reused=jnp.zeros((), jnp.int32),
        X=jnp.zeros((N + 1, task.nx), dtype).at[0].set(x0),
        U=jnp.zeros((N, task.nu), dtype),
        costs=jnp.zeros((N,), dtype),
        diag=empty_step_diagnostics(dtype, (N,)),
    )


@precise
def _loop(
    task: Task,
    controller: Controller,
    N: int,
    carry: EpisodeCarry,
    max_steps: jax.Array | int | None = None,
) -> EpisodeCarry:
    """Runs control steps from ``carry`` until completion or the budget ``N`` (and, with
    ``max_steps``, at most that many more steps). The body is the same either way, so
    an episode stopped and continued is the episode run whole."""
    dtype = carry.x.dtype

    if max_steps is None:

        def cond(c: EpisodeCarry) -> jax.Array:
            return (c.t < N) & ~c.done & ~c.broken

    else:
        t0 = carry.t

        def cond(c: EpisodeCarry) -> jax.Array:
            # (a difference, not t0 + max_steps: no overflow for a large bound)
            return (c.t < N) & ~c.done & ~c.broken & (c.t - t0 < max_steps)

    def body(c: EpisodeCarry) -> EpisodeCarry:
        key, sub = jax.random.split(c.key)
        u, ctrl, info = controller.step(c.ctrl, c.x, sub)
        x_next, features = task.step_with_data(c.x, u)
        failed = c.failed | task.failure(x_next, features)
        broken = ~jnp.all(jnp.isfinite(x_next))
        x_next = jnp.where(broken, c.x, x_next)
        cost = task.running_cost(c.x, u).astype(dtype)
        hold = jnp.where(task.success(x_next), c.hold + 1, 0)
        t = c.t
        return EpisodeCarry(
            t=t + 1,
            x=x_next,
            ctrl=ctrl,
            key=key,
            hold=hold,
            failed=failed,
            done=(hold >= task.success_hold_steps) & ~failed,
            broken=broken,
            total=c.total + cost,
            guards=c.guards + (guard_fired(info) | broken).astype(jnp.int32),
            reused=c.reused + nominal_reused(info).astype(jnp.int32),
            X=c.X.at[t + 1].set(x_next),
            U=c.U.at[t].set(u),
            costs=c.costs.at[t].set(cost),
            diag=jax.tree.map(
                lambda rows, row: rows.at[t].set(row), c.diag, step_diagnostics(info, dtype)
            ),
        )

    return jax.lax.while_loop(cond, body, carry)


def _episode_loop(task: Task, controller: Controller, N: int, carry: EpisodeCarry) -> EpisodeResult:
    """Runs the control steps from ``carry`` until completion or the budget ``N``."""
    return finish_episode(_loop(task, controller, N, carry))


def finish_episode(carry: EpisodeCarry) -> EpisodeResult:
    """The :class:`EpisodeResult` of an episode's carry; pure and jittable.

    Any carry will do: a finished episode's gives its result, an unfinished one's the
    steps run so far (``steps`` of them; ``success`` false until the criterion held).
    A batch of carries (leading axes, e.g. ``[S]`` from :func:`start_episodes`) gives
    a batch of results.

    Raises:
      TypeError: ``carry`` is not an :class:`EpisodeCarry`.
    """
    _check_carry(carry)
    c = carry
    # Rows after completion hold the final state, so plots need no masking.
    idx = jnp.arange(c.X.shape[-2])
    X = jnp.where((idx <= c.t[..., None])[..., None], c.X, c.x[..., None, :])
    return EpisodeResult(
        X=X,
        U=c.U,
        costs=c.costs,
        total_cost=c.total,
        success=c.done,
        failed=c.failed,
        steps=c.t,
        guard_steps=c.guards,
        plant_nonfinite=c.broken,
        diagnostics=c.diag,
        nominal_reused_steps=c.reused,
    )


def _check_carry(carry: Any) -> None:
    if not isinstance(carry, EpisodeCarry):
        raise TypeError(
            f"carry: expected an EpisodeCarry (from start_episode or start_episodes), got "
            f"{type(carry).__name__}"
        )


def _check_max_steps(max_steps: Any) -> None:
    """A bound of control steps: an integer >= 0, or a traced integer scalar."""
    if isinstance(max_steps, (bool, np.bool_)):
        raise TypeError(f"max_steps: expected an integer >= 0, got {max_steps!r}")
    if isinstance(max_steps, (int, np.integer)):
        if max_steps < 0:
            raise ValueError(f"max_steps: must be >= 0, got {max_steps}")
        return
    dtype = getattr(max_steps, "dtype", None)
    if dtype is None or not jnp.issubdtype(dtype, jnp.integer) or jnp.ndim(max_steps) != 0:
        raise TypeError(
            f"max_steps: expected an integer >= 0 or an integer scalar array, got {max_steps!r:.80}"
        )


def start_episode(
    task: Task,
    controller: Controller,
    x0: jax.Array,
    key: jax.Array,
    num_steps: int | None = None,
    U0: jax.Array | None = None,
) -> EpisodeCarry:
    """The carry of an episode before its first control step; pure and jittable.

    ``finish_episode(advance_episode(task, controller, start_episode(...), N))`` is
    :func:`run_episode` with the same arguments.

    Args:
      task, controller, x0, key, num_steps, U0: as for :func:`run_episode`
        (``num_steps``, static, sets the shapes of the carry's rows ``[N]``).
    """
    N = _num_steps(task, num_steps)
    return _initial_carry(task, controller, x0, key, N, U0)


def start_episodes(
    task: Task,
    controller: Controller,
    x0s: jax.Array,
    keys: jax.Array,
    num_steps: int | None = None,
) -> EpisodeCarry:
    """:func:`start_episode` over seeds: ``x0s: [S, nx]``, ``keys: [S, 2]`` give a carry
    with leading axis ``S`` in every leaf (the batched carry :func:`run_episodes`
    enters its loop with; see there)."""
    N = _num_steps(task, num_steps)
    return jax.vmap(lambda x0, key: _initial_carry(task, controller, x0, key, N))(x0s, keys)


def advance_episode(
    task: Task, controller: Controller, carry: EpisodeCarry, max_steps: jax.Array | int
) -> EpisodeCarry:
    """Runs up to ``max_steps`` more control steps of an episode; pure and jittable.

    The episode stops earlier where it is complete, failed for good (the plant's state
    non-finite) or at its budget ``N`` (the carry's ``U.shape[0]``); a finished
    episode's carry comes back unchanged. Chunks of any lengths give the episode run
    whole, bit for bit. ``max_steps`` may be a traced integer (a ``jit`` argument), so
    that one compiled program runs every chunk.

    Args:
      task, controller: as for :func:`run_episode` (the carry's own).
      carry: an :class:`EpisodeCarry` of one episode (:func:`start_episode`, or an
        earlier call's result).
      max_steps: how many control steps at most: an integer >= 0 ``[]``.

    Raises:
      TypeError: ``carry`` is not an :class:`EpisodeCarry`, or ``max_steps`` is not
        an integer.
      ValueError: a concrete ``max_steps`` below 0.
    """
    _check_carry(carry)
    _check_max_steps(max_steps)
    return _loop(task, controller, carry.U.shape[0], carry, max_steps)


def advance_episodes(
    task: Task, controller: Controller, carry: EpisodeCarry, max_steps: jax.Array | int
) -> EpisodeCarry:
    """:func:`advance_episode` over seeds: ``carry`` with leading axis ``S`` (from
    :func:`start_episodes`), one ``max_steps`` for all. Under ``vmap`` the loop runs
    until every episode has run ``max_steps`` more steps or is finished."""
    _check_carry(carry)
    _check_max_steps(max_steps)
    return jax.vmap(lambda c: advance_episode(task, controller, c, max_steps))(carry)


def run_episode(
    task: Task,
    controller: Controller,
    x0: jax.Array,
    key: jax.Array,
    num_steps: int | None = None,
    U0: jax.Array | None = None,
) -> EpisodeResult:
    """Runs one closed-loop episode; pure and jittable (``num_steps`` is static).

    Args:
      task: the task (plant, cost and success criterion).
      controller: any controller (``init``/``step``).
      x0: initial state ``[nx]``.
      key: PRNG key for the samplers.
      num_steps: budget ``N`` of control steps (default ``task.episode_steps``).
      U0: optional warm start ``[T, nu]``.
    """
    N = _num_steps(task, num_steps)
    return _episode_loop(task, controller, N, _initial_carry(task, controller, x0, key, N, U0))


def run_episodes(
    task: Task,
    controller: Controller,
    x0s: jax.Array,
    keys: jax.Array,
    num_steps: int | None = None,
) -> EpisodeResult:
    """``vmap`` of :func:`run_episode` over seeds: ``x0s: [S, nx]``, ``keys: [S, ...]``.

    The same results as ``jax.vmap(run_episode)``. The loop's carry enters the
    ``vmap`` batched in every leaf (``out_axes=0`` broadcasts the seed-independent
    ones, such as the controller's initial plan): a carry that starts unbatched and
    comes out batched makes JAX batch the whole loop body twice (the batching rule of
    ``while_loop`` iterates to a fixed point), which doubled this program's tracing.
    """
    N = _num_steps(task, num_steps)
    carry = jax.vmap(lambda x0, key: _initial_carry(task, controller, x0, key, N))(x0s, keys)
    return jax.vmap(lambda c: _episode_loop(task, controller, N, c))(carry)


def seed_inputs(task: Task, seeds: Any) -> tuple[jax.Array, jax.Array]:
    """Per-seed initial states and sampler keys: ``([S, nx], [S, 2])``.

    Raises:
      ValueError: a seed outside ``[0, 2**32)`` (the PRNG's key range), or no seed.
      TypeError: seeds that are not integers.
    """
    arr = np.atleast_1d(np.asarray(seeds))
    if arr.size == 0:
        raise ValueError("seeds: expected at least one seed")
    if arr.dtype.kind not in "iu":
        raise TypeError(f"seeds: expected integers, got {seeds!r:.120}")
    if arr.min() < 0 or arr.max() >= 2**32:
        raise ValueError(f"seeds: must be in [0, 2**32), got {seeds!r:.120}")
    keys = jax.vmap(jax.random.PRNGKey)(jnp.asarray(arr.astype(np.uint32)))
    init_keys, run_keys = jax.vmap(jax.random.split, out_axes=1)(keys)
    return jax.vmap(task.initial_state)(init_keys), run_keys
