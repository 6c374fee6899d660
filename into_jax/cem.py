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
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from into_jax.controller import Controller, check_int, check_positive, shift_plan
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
      fallback: some round had fewer than ``num_elites`` finite samples ``[]``.
    """

    sample_costs: jax.Array
    elite_cost: jax.Array
    mean_std: jax.Array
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

    def init(U0: Any = None) -> CEMState:
        std = jnp.broadcast_to(max_std, (task.horizon, task.nu))
        if U0 is None:
            return CEMState(jnp.zeros((task.horizon, task.nu), jnp.float32), std)
        task.check_plan(U0, "U0")
        return CEMState(task.clip_controls(jnp.asarray(U0)), std)

    def round_(x, carry, key):
        U, std, _, _, _, bad = carry
        z = jax.random.normal(key, (num_samples, *U.shape), U.dtype)
        V = task.clip_controls(U + std * z).at[0].set(U)
        S = rollout_batch(task, x, V).inference_cost
        finite = jnp.isfinite(S)
        S_ok = jnp.where(finite, S, jnp.inf)
        neg, idx = jax.lax.top_k(-S_ok, num_elites)
        E = V[idx]
        ok = jnp.sum(finite) >= num_elites
        mean_e, std_e = jnp.mean(E, axis=0), jnp.std(E, axis=0)
        U_new = (1 - alpha) * mean_e + alpha * U
        std_new = jnp.clip((1 - alpha) * std_e + alpha * std, min_std, max_std.astype(U.dtype))
        U_new = jnp.where(ok, U_new, U)
        std_new = jnp.where(ok, std_new, std)
        excluded = jnp.sum(~finite).astype(jnp.int32)
        return (U_new, std_new, S, jnp.mean(-neg), excluded, bad | ~ok)

    def step(state: CEMState, x: jax.Array, key: jax.Array):
        task.check_state(x)
        task.check_plan(state.U, "state.U")
        U = state.U.astype(x.dtype)
        std = state.std.astype(x.dtype)
        z = jnp.zeros((), x.dtype)
        carry = (
            U,
            std,
            jnp.zeros((num_samples,), x.dtype),
            z,
            jnp.zeros((), jnp.int32),
            jnp.zeros((), bool),
        )
        keys = jax.random.split(key, iterations)
        carry, _ = jax.lax.scan(lambda c, k: (round_(x, c, k), None), carry, keys)
        U_new, std_new, S, elite_cost, excluded, bad = carry
        finite = jnp.all(jnp.isfinite(U_new)) & jnp.all(jnp.isfinite(std_new))
        bad = bad | ~finite
        U_new, std_new = jnp.where(finite, U_new, U), jnp.where(finite, std_new, std)
        info = CEMInfo(S, elite_cost, jnp.mean(std_new), excluded, bad)
        std_next = jnp.concatenate([std_new[1:], max_std.astype(x.dtype)[None]], axis=0)
        return U_new[0], CEMState(shift_plan(U_new), std_next), info

    return Controller(init, step)
