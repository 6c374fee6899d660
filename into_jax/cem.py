r"""The cross-entropy method (Rubinstein 1999) as an MPC planner (as in hydrax/MJPC).

The planner keeps a Gaussian with diagonal covariance per time step,
``N(U_t, diag(std_t^2))``. Each control step runs ``iterations`` rounds of::

    V_i = clip(U + std * z_i),  z_i ~ N(0, I),  i = 1..K      (V_1 = U: the mean)
    E   = the num_elites samples of lowest S
    U   <- (1 - alpha) mean(E) + alpha U
    std <- clip((1 - alpha) std(E) + alpha std, min_std, max_std)

then applies ``U_0`` and shifts ``U`` and ``std`` (the new last step gets ``U = 0``,
``std = max_std``). ``std`` is carried between control steps, so the distribution
narrows while the plan is consistent and widens again only through the shift and
``min_std``. ``max_std`` is the initial standard deviation ``sqrt(noise_sigma)``
(``noise_sigma`` is a variance, as for the other samplers, scalar or ``[nu]``).

Samples with a non-finite cost are never elites (``+inf`` cost); if fewer than
``num_elites`` are finite, the round keeps its mean and std and
``info.fallback`` is set: NaN never reaches a control.

Over spline knots (``knots=n``, :mod:`into_jax.splines`; as hydrax's CEM) each round
draws knot values ``theta_i = m + s * z_i`` (``z_i ~ N(0, I) [n, nu]``) around the
least-squares knots of the mean and std, ``m = Phi^+ U`` and ``s = Phi^+ std``, plays
``V_i = clip(Phi theta_i)``, and fits the elites' knots ``Phi^+ V_i``; the mean and std
it carries are their per-step interpolations, shifted as above. ``knots = T`` is the
per-step CEM.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from into_jax import splines
from into_jax.checks import check_int, check_positive
from into_jax.controller import Controller, shift_plan
from into_jax.precision import precise
from into_jax.rollout import rollout_batch
from into_jax.task import Task


class CEMState(NamedTuple):
    """The planner's Gaussian: mean ``U: [T, nu]`` and standard deviation ``std: [T, nu]``."""

    U: jax.Array
    std: jax.Array


class CEMInfo(NamedTuple):
    """Per-step diagnostics of CEM.

    Attributes:
      sample_costs: inference costs of the last round ``[K]``.
      elite_cost: mean cost of the last round's elites ``[]``.
      mean_std: mean of ``std`` after the update ``[]``.
      num_excluded: samples with a non-finite cost in the last round ``[]``.
      fallback: some round had fewer than ``num_elites`` finite samples, or the
        updated mean or std was not finite and the previous one was kept ``[]``.
    """

    sample_costs: jax.Array
    elite_cost: jax.Array
    mean_std: jax.Array
    num_excluded: jax.Array
    fallback: jax.Array

    @property
    def guard(self) -> jax.Array:
        """A NaN guard fired (``fallback``)."""
        return jnp.asarray(self.fallback, bool)


class _Round(NamedTuple):
    """The carry of CEM's rounds within one control step (the last round's outcome)."""

    U: jax.Array
    std: jax.Array
    costs: jax.Array
    elite_cost: jax.Array
    num_excluded: jax.Array
    fallback: jax.Array


def cem(
    task: Task,
    *,
    num_samples: int,
    num_elites: int,
    noise_sigma: Any = 0.25,
    min_std: float = 0.05,
    iterations: int = 1,
    alpha: float = 0.0,
    knots: int | None = None,
    interpolation: str = "cubic",
) -> Controller:
    """The CEM controller.

    Args:
      task: the task.
      num_samples: samples per round ``K >= 2`` (the current mean is one of them).
      num_elites: elites per round, ``1 <= num_elites <= num_samples``.
      noise_sigma: initial (and maximal) variance per control, scalar or ``[nu]``.
      min_std: floor of the standard deviation, ``0 < min_std <= sqrt(noise_sigma)``.
      iterations: rounds per control step ``>= 1``.
      alpha: smoothing towards the previous mean and std, in ``[0, 1)``.
      knots: ``None`` (a control at every step) or an integer in ``[2, T]``: sample
        over that many spline knots (module docstring).
      interpolation: ``"zero"``, ``"linear"`` or ``"cubic"`` (natural cubic, the default).
    """
    num_samples = check_int("num_samples", num_samples, minimum=2)
    num_elites = check_int("num_elites", num_elites)
    if num_elites > num_samples:
        raise ValueError(f"num_elites: must be <= num_samples = {num_samples}, got {num_elites}")
    iterations = check_int("iterations", iterations)
    try:
        var = np.broadcast_to(np.asarray(noise_sigma, np.float64), (task.nu,))
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"noise_sigma: expected a positive scalar or shape ({task.nu},), got {noise_sigma!r}"
        ) from err
    if not np.all(np.isfinite(var)) or not np.all(var > 0):
        raise ValueError(f"noise_sigma: variances must be finite and > 0, got {noise_sigma!r}")
    max_std = jnp.asarray(np.sqrt(var), jnp.float32)
    min_std = check_positive("min_std", min_std)
    if min_std > float(np.min(np.sqrt(var))):
        raise ValueError(
            f"min_std: must be <= sqrt(noise_sigma) = {float(np.min(np.sqrt(var))):.3g}, "
            f"got {min_std}"
        )
    try:
        alpha = float(alpha)
    except (TypeError, ValueError) as err:
        raise TypeError(f"alpha: expected a number in [0, 1), got {alpha!r}") from err
    if not 0.0 <= alpha < 1.0:
        raise ValueError(f"alpha: must be in [0, 1), got {alpha}")
    basis = splines.make_basis(task.horizon, knots, interpolation)

    def init(U0: Any = None) -> CEMState:
        std = jnp.broadcast_to(max_std, (task.horizon, task.nu))
        if U0 is None:
            return CEMState(U=jnp.zeros((task.horizon, task.nu), jnp.float32), std=std)
        task.check_plan(U0, "U0")
        return CEMState(U=task.clip_controls(jnp.asarray(U0)), std=std)

    def round_(x: jax.Array, carry: _Round, key: jax.Array) -> _Round:
        U, std = carry.U, carry.std
        hi = max_std.astype(U.dtype)
        if basis is None:
            z = jax.random.normal(key, (num_samples, *U.shape), U.dtype)
            V = task.clip_controls(U + std * z).at[0].set(U)
        else:  # the Gaussian over the knots of the mean and std
            m = splines.project(basis, U)
            s = jnp.clip(splines.project(basis, std), min_std, hi)
            z = jax.random.normal(key, (num_samples, *m.shape), U.dtype)
            V = task.clip_controls(splines.interpolate(basis, (m + s * z).at[0].set(m)))
        S = rollout_batch(task, x, V).inference_cost
        finite = jnp.isfinite(S)
        S_ok = jnp.where(finite, S, jnp.inf)
        neg, idx = jax.lax.top_k(-S_ok, num_elites)
        E = V[idx] if basis is None else splines.project(basis, V[idx])
        ok = jnp.sum(finite) >= num_elites
        mean_e, std_e = jnp.mean(E, axis=0), jnp.std(E, axis=0)
        if basis is None:
            U_new = (1 - alpha) * mean_e + alpha * U
            std_new = jnp.clip((1 - alpha) * std_e + alpha * std, min_std, hi)
        else:
            m_new = (1 - alpha) * mean_e + alpha * m
            s_new = jnp.clip((1 - alpha) * std_e + alpha * s, min_std, hi)
            U_new = task.clip_controls(splines.interpolate(basis, m_new))
            std_new = jnp.clip(splines.interpolate(basis, s_new), min_std, hi)
        U_new = jnp.where(ok, U_new, U)
        std_new = jnp.where(ok, std_new, std)
        excluded = jnp.sum(~finite).astype(jnp.int32)
        return _Round(
            U=U_new,
            std=std_new,
            costs=S,
            elite_cost=jnp.mean(-neg),
            num_excluded=excluded,
            fallback=carry.fallback | ~ok,
        )

    @precise
    def step(state: CEMState, x: jax.Array, key: jax.Array):
        task.check_state(x)
        task.check_plan(state.U, "state.U")
        U = state.U.astype(x.dtype)
        std = state.std.astype(x.dtype)
        carry = _Round(
            U=U,
            std=std,
            costs=jnp.zeros((num_samples,), x.dtype),
            elite_cost=jnp.zeros((), x.dtype),
            num_excluded=jnp.zeros((), jnp.int32),
            fallback=jnp.zeros((), bool),
        )
        keys = jax.random.split(key, iterations)
        last, _ = jax.lax.scan(lambda c, k: (round_(x, c, k), None), carry, keys)
        finite = jnp.all(jnp.isfinite(last.U)) & jnp.all(jnp.isfinite(last.std))
        U_new = jnp.where(finite, last.U, U)
        std_new = jnp.where(finite, last.std, std)
        info = CEMInfo(
            sample_costs=last.costs,
            elite_cost=last.elite_cost,
            mean_std=jnp.mean(std_new),
            num_excluded=last.num_excluded,
            fallback=last.fallback | ~finite,
        )
        std_next = jnp.concatenate([std_new[1:], max_std.astype(x.dtype)[None]], axis=0)
        return U_new[0], CEMState(U=shift_plan(U_new), std=std_next), info

    return Controller(init, step)
