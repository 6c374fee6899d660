"""The iLQG backward pass (Riccati recursion) with box-constrained controls.

Tassa, Erez, Todorov (2012) with the "improved" regularisation on ``V_xx``::

    Qx  = lx  + A' Vx          Qu  = lu  + B' Vx
    Qxx = lxx + A' Vxx A       Quu = luu + B' (Vxx + mu I) B
    Qux = lux + B' (Vxx + mu I) A

The control step solves the box QP of Tassa, Mansard, Todorov (2014)::

    k = argmin_{lower <= du <= upper}  1/2 du' Quu du + Qu' du

by projected Newton, and ``K = -Quu_ff^-1 Qux_f`` on the free rows (zero on the
clamped ones). The value update uses the unregularised ``Quu``/``Qux``::

    Vx  = Qx  + K' Quu k + K' Qu + Qux' k
    Vxx = Qxx + K' Quu K + K' Qux + Qux' K

A pass fails (and iLQG raises ``mu``) when a regularised ``Quu`` is not positive
definite or anything is non-finite.

Every factorisation and solve is on ``nu x nu`` matrices and goes through
:mod:`into_jax.small_linalg` (unrolled arithmetic for ``nu <= 4``, no library call
per tiny matrix).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from into_jax import small_linalg
from into_jax.derivatives import CostDerivatives
from into_jax.precision import precise

BOX_QP_ITERATIONS = 8


def check_box_qp_unroll(box_qp_unroll: int | str | None) -> None:
    """Raises ``ValueError`` unless ``box_qp_unroll`` is ``"auto"``, ``None`` or an
    int ``>= 1`` (not a bool)."""
    if box_qp_unroll == "auto" and isinstance(box_qp_unroll, str):
        return
    if box_qp_unroll is not None and (
        isinstance(box_qp_unroll, bool) or not isinstance(box_qp_unroll, int) or box_qp_unroll < 1
    ):
        raise ValueError(
            f'box_qp_unroll: must be "auto", None or an int >= 1, got {box_qp_unroll!r}'
        )


def resolve_box_qp_unroll(box_qp_unroll: int | str | None = "auto") -> int | None:
    """How the box QP's projected-Newton loop is compiled: ``None``, a ``while_loop``;
    an int ``n``, ``n`` unrolled iterations.

    The while loop exits early, but its trip count is data-dependent, which on a GPU
    costs a device-to-host copy of the condition per trip. ``n`` unrolled iterations
    are each a no-op once the QP is solved: the while loop's iterates wherever it
    stops within ``n`` trips (``n >= BOX_QP_ITERATIONS``: always). ``"auto"`` (resolved
    when the program is traced): the while loop where JAX's default backend is the
    CPU, ``BOX_QP_ITERATIONS`` unrolled elsewhere: on a GPU the per-trip copy costs
    more than the masked iterations, on the CPU the early exit wins (docs/PERF.md,
    "What changed and why").

    Raises:
      ValueError: ``box_qp_unroll`` is not ``"auto"``, ``None`` or an int ``>= 1``.
    """
    check_box_qp_unroll(box_qp_unroll)
    if box_qp_unroll == "auto":
        return None if jax.default_backend() == "cpu" else BOX_QP_ITERATIONS
    return box_qp_unroll


# Projected line search of the box QP: steps 1, 1/2, ..., 1/64 and 0 (stay).
_BOX_QP_STEPS = jnp.array([1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625, 0.0])


class BackwardPass(NamedTuple):
    """Result of one backward pass.

    Attributes:
      k: feedforward ``[T, nu]``. K: feedback ``[T, nu, nx]``.
      Quu: regularised control Hessians ``[T, nu, nu]`` (positive definite on success).
      Qux: regularised ``[T, nu, nx]``. Qxx: ``[T, nx, nx]``.
      free: controls not clamped by the box QP ``[T, nu]``.
      expected: ``(sum k'Qu, 1/2 sum k'Quu k)``: ``[2]``; the reduction predicted for
        step ``alpha`` is ``-(alpha e0 + alpha^2 e1)``.
      success: every ``Quu`` was positive definite and everything finite.
    """

    k: jax.Array
    K: jax.Array
    Quu: jax.Array
    Qux: jax.Array
    Qxx: jax.Array
    free: jax.Array
    expected: jax.Array
    success: jax.Array


def _masked_cholesky(H: jax.Array, free: jax.Array) -> jax.Array:
    """Cholesky of ``H`` restricted to ``free`` (identity on the clamped block)."""
    both = free[:, None] & free[None, :]
    eye = jnp.eye(H.shape[0], dtype=H.dtype)
    return small_linalg.cholesky(jnp.where(both, H, eye))


def box_qp(
    H: jax.Array,
    g: jax.Array,
    lower: jax.Array,
    upper: jax.Array,
    x0: jax.Array,
    unroll: int | str | None = "auto",
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``min 1/2 x'Hx + g'x`` s.t. ``lower <= x <= upper`` by projected Newton.

    Args:
      H: positive definite ``[n, n]``. g: ``[n]``. lower, upper: ``[n]`` (may be inf).
      x0: starting point ``[n]`` (clipped into the box).
      unroll: how the iterations are compiled (:func:`resolve_box_qp_unroll`).

    Returns:
      ``(x [n], free [n] bool, L)`` with ``L`` the Cholesky factor of ``H`` on the free set.
      Without active bounds the first Newton step is exact: ``x = -H^-1 g``.

    Examples:
      The unconstrained minimiser ``(2, -0.5)`` leaves the box ``[-1, 1]^2``: the first
      coordinate is clamped at its bound and the second stays free.

      >>> import jax.numpy as jnp
      >>> from into_jax.lqr import box_qp
      >>> lower, upper = -jnp.ones(2), jnp.ones(2)
      >>> x, free, L = box_qp(jnp.eye(2), jnp.array([-2.0, 0.5]), lower, upper, jnp.zeros(2))
      >>> x.tolist(), free.tolist()
      ([1.0, -0.5], [False, True])
    """
    x, free, L, _ = _box_qp(H, g, lower, upper, x0, unroll)
    return x, free, L


def _box_qp(H, g, lower, upper, x0, unroll="auto"):
    """:func:`box_qp` that also returns the number of projected-Newton iterations run.

    Each iteration fixes the clamped set ``C`` (at a bound, gradient pointing out),
    takes the Newton step on the free rows and a projected line search over
    ``_BOX_QP_STEPS``. It stops early, before ``BOX_QP_ITERATIONS``, once the whole
    Newton step was taken, stayed inside the box and left ``C`` unchanged: then the
    free gradient is zero and the clamped rows keep their outward gradients, the KKT
    conditions of this convex QP, so further iterations would only move ``x`` by
    rounding. Typical backward-pass steps stop after one iteration (no bound active)
    or two (saturated control: the second finds every row clamped, a zero step).
    """

    def objective(x):
        return 0.5 * x @ H @ x + g @ x

    def clamped_set(x):
        grad = g + H @ x
        return ((x <= lower) & (grad > 0)) | ((x >= upper) & (grad < 0))

    def cond(carry):
        i, _, _, done = carry
        return (i < BOX_QP_ITERATIONS) & ~done

    def body(carry):
        i, x, clamped, _ = carry
        grad = g + H @ x
        free = ~clamped
        L = _masked_cholesky(H, free)
        direction = -small_linalg.cho_solve(L, jnp.where(free, grad, 0.0))
        direction = jnp.where(free, direction, 0.0)
        candidates = jnp.clip(x + _BOX_QP_STEPS[:, None].astype(x.dtype) * direction, lower, upper)
        values = jax.vmap(objective)(candidates)
        best = jnp.argmin(values)
        x_new = candidates[best]
        clamped_new = clamped_set(x_new)
        newton = x + direction
        done = (
            (best == 0)
            & jnp.all((newton >= lower) & (newton <= upper))
            & jnp.all(clamped_new == clamped)
        )
        return i + 1, x_new, clamped_new, done

    x = jnp.clip(x0, lower, upper)
    init = (jnp.zeros((), jnp.int32), x, clamped_set(x), jnp.zeros((), bool))
    unroll = resolve_box_qp_unroll(unroll)
    if unroll is None:
        # At most BOX_QP_ITERATIONS trips; under vmap it runs until every member is
        # done, selecting per member.
        iterations, x, clamped, _ = jax.lax.while_loop(cond, body, init)
    else:
        carry = init
        for _ in range(min(unroll, BOX_QP_ITERATIONS)):
            done = carry[3]
            carry = jax.tree.map(
                lambda new, old, done=done: jnp.where(done, old, new), body(carry), carry
            )
        iterations, x, clamped, _ = carry
    free = ~clamped
    return x, free, _masked_cholesky(H, free), iterations


@precise
def backward_pass(
    A: jax.Array,
    B: jax.Array,
    cost: CostDerivatives,
    mu: jax.Array,
    du_lower: jax.Array,
    du_upper: jax.Array,
    box_qp_unroll: int | str | None = "auto",
) -> BackwardPass:
    """Riccati recursion from ``t = T-1`` down to 0.

    Args:
      A: ``[T, nx, nx]``. B: ``[T, nx, nu]``. cost: the cost expansion.
      mu: Levenberg-Marquardt regularisation on ``V_xx`` (scalar >= 0).
      du_lower, du_upper: bounds on the control change ``[T, nu]``
        (``u_lower - U_t``, ``u_upper - U_t``).
      box_qp_unroll: how the box QP's iterations are compiled
        (:func:`resolve_box_qp_unroll`: ``"auto"``, ``None`` or an int ``>= 1``).

    Raises:
      ValueError: a bad ``box_qp_unroll`` (named).
    """
    unroll = resolve_box_qp_unroll(box_qp_unroll)
    nx = A.shape[-1]
    eye_x = jnp.eye(nx, dtype=A.dtype)

    def step(carry, inputs):
        Vx, Vxx, ok = carry
        A_t, B_t, lx, lu, lxx, luu, lux, lo, hi = inputs
        Qx = lx + A_t.T @ Vx
        Qu = lu + B_t.T @ Vx
        Qxx = lxx + A_t.T @ Vxx @ A_t
        Quu = luu + B_t.T @ Vxx @ B_t
        Qux = lux + B_t.T @ Vxx @ A_t
        Vxx_reg = Vxx + mu * eye_x
        Quu_reg = luu + B_t.T @ Vxx_reg @ B_t
        Quu_reg = 0.5 * (Quu_reg + Quu_reg.T)
        Qux_reg = lux + B_t.T @ Vxx_reg @ A_t

        L_full = small_linalg.cholesky(Quu_reg)
        pd = jnp.all(jnp.isfinite(L_full))
        # With a non-PD Quu the QP is meaningless; solve with identity instead and flag.
        H = jnp.where(pd, Quu_reg, jnp.eye(Quu_reg.shape[0], dtype=Quu_reg.dtype))
        k, free, L = box_qp(H, Qu, lo, hi, jnp.zeros_like(Qu), unroll)
        K = -small_linalg.cho_solve(L, jnp.where(free[:, None], Qux_reg, 0.0))
        K = jnp.where(free[:, None], K, 0.0)

        Vx_new = Qx + K.T @ Quu @ k + K.T @ Qu + Qux.T @ k
        Vxx_new = Qxx + K.T @ Quu @ K + K.T @ Qux + Qux.T @ K
        Vxx_new = 0.5 * (Vxx_new + Vxx_new.T)
        expected = jnp.stack([k @ Qu, 0.5 * k @ Quu @ k])
        finite = jnp.all(jnp.isfinite(Vxx_new)) & jnp.all(jnp.isfinite(Vx_new))
        ok = ok & pd & finite
        out = (k, K, Quu_reg, Qux_reg, Qxx, free, expected)
        return (Vx_new, Vxx_new, ok), out

    Vx_T, Vxx_T = cost.lx[-1], cost.lxx[-1]
    inputs = (A, B, cost.lx[:-1], cost.lu, cost.lxx[:-1], cost.luu, cost.lux, du_lower, du_upper)
    (_, _, ok), (k, K, Quu, Qux, Qxx, free, expected) = jax.lax.scan(
        step, (Vx_T, Vxx_T, jnp.ones((), bool)), inputs, reverse=True
    )
    return BackwardPass(
        k=k,
        K=K,
        Quu=Quu,
        Qux=Qux,
        Qxx=Qxx,
        free=free,
        expected=jnp.sum(expected, axis=0),
        success=ok,
    )
