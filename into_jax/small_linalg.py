"""Cholesky factorisation and solves of tiny matrices without library calls.

The iLQG backward pass factorises ``nu x nu`` control Hessians (``nu`` = 1-3 in the
paper's tasks) about ten times per time step, inside a sequential scan. Each
``jnp.linalg.cholesky`` / ``jax.scipy.linalg.cho_solve`` is a LAPACK (CPU) or
cuSOLVER/cuBLAS (GPU) call whose fixed cost dwarfs the few flops of a 3 x 3
factorisation (``docs/PERF.md``, "What changed and why", has the backward pass before
and after the unrolled arithmetic below). For a static size ``n <= UNROLL_MAX``
the loops here run in Python at trace time and emit only elementwise ``jnp`` ops,
which XLA fuses; larger (or complex) matrices go to the library.

Both functions follow the library's conventions: lower-triangular factors, the
input symmetrised as ``(H + H') / 2`` first, and a factor that is NaN on and below
the diagonal (zero above) when the matrix is not numerically positive definite,
so ``jnp.all(jnp.isfinite(L))`` is a positive-definiteness test either way.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

# Largest static size factorised by unrolled arithmetic. The op count grows as
# n^3 / 6 (cholesky) and n^2 (each solve), so past a few rows the library wins.
UNROLL_MAX = 4


def _unrolled(x: jax.Array) -> bool:
    return x.shape[-1] <= UNROLL_MAX and not jnp.issubdtype(x.dtype, jnp.complexfloating)


def cholesky(H: jax.Array) -> jax.Array:
    """Lower Cholesky factor ``L`` with ``L L' = (H + H') / 2``.

    For ``n <= UNROLL_MAX`` this is the column-by-column (Cholesky-Banachiewicz)
    recursion written out for the static size::

        d_j    = a_jj - sum_{k<j} L_jk^2          (the j-th pivot)
        L_jj   = sqrt(d_j)
        L_ij   = (a_ij - sum_{k<j} L_ik L_jk) / L_jj     for i > j

    The matrix is positive definite iff every pivot ``d_j > 0``. As LAPACK's
    ``potrf`` does (and ``jnp.linalg.cholesky`` after it), a pivot that is
    ``<= 0`` or NaN fails the whole factorisation: the result is then NaN on and
    below the diagonal and zero above it. A zero pivot (singular PSD matrix)
    therefore gives NaN, not a factor with a zero diagonal.

    Args:
      H: real square matrices ``[..., n, n]``; leading dimensions are batch.

    Returns:
      ``L [..., n, n]``, lower triangular, same dtype as ``H``.

    Examples:
      >>> import jax.numpy as jnp
      >>> from into_jax.small_linalg import cholesky
      >>> cholesky(jnp.array([[4.0, 2.0], [2.0, 5.0]])).tolist()
      [[2.0, 0.0], [1.0, 2.0]]

      A matrix that is not positive definite gives a NaN factor:

      >>> L = cholesky(jnp.array([[1.0, 2.0], [2.0, 1.0]]))
      >>> bool(jnp.all(jnp.isfinite(L)))
      False
    """
    if not _unrolled(H):
        return jnp.linalg.cholesky(H)
    n = H.shape[-1]
    a = 0.5 * (H + jnp.swapaxes(H, -1, -2))  # the library symmetrises too
    L = [[None] * n for _ in range(n)]
    ok = None
    for j in range(n):
        d = a[..., j, j]
        for k in range(j):
            d = d - L[j][k] * L[j][k]
        pd = d > 0  # False for NaN as well
        ok = pd if ok is None else ok & pd
        L[j][j] = jnp.sqrt(d)  # NaN for d < 0; d == 0 is caught by `ok`
        inv = 1.0 / L[j][j]  # one division per column, as potrf scales by 1/L_jj
        for i in range(j + 1, n):
            s = a[..., i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s * inv
    zero = jnp.zeros_like(a[..., 0, 0])
    factor = jnp.stack(
        [jnp.stack([L[i][j] if j <= i else zero for j in range(n)], axis=-1) for i in range(n)],
        axis=-2,
    )
    lower = jnp.tril(jnp.ones((n, n), bool))
    # Failure fills the lower triangle with NaN, like the library (no partial factor).
    return jnp.where(ok[..., None, None] | ~lower, factor, jnp.nan)


def cho_solve(L: jax.Array, b: jax.Array) -> jax.Array:
    """Solve ``L L' x = b`` given the lower Cholesky factor ``L``.

    Forward then back substitution, written out for static ``n <= UNROLL_MAX``::

        y_i = (b_i - sum_{k<i} L_ik y_k) / L_ii          i = 0 .. n-1
        x_i = (y_i - sum_{k>i} L_ki x_k) / L_ii          i = n-1 .. 0

    Only the lower triangle of ``L`` is read (as with
    ``jax.scipy.linalg.cho_solve((L, True), b)``, the fallback for larger ``n``).
    A NaN factor gives a NaN solution.

    Args:
      L: lower-triangular factor ``[n, n]`` (use ``jax.vmap`` for batches).
      b: right-hand side, a vector ``[n]`` or a matrix ``[n, m]``.

    Returns:
      ``x``, the shape of ``b``.

    Examples:
      >>> import jax.numpy as jnp
      >>> from into_jax.small_linalg import cho_solve, cholesky
      >>> H = jnp.array([[4.0, 2.0], [2.0, 5.0]])
      >>> cho_solve(cholesky(H), jnp.array([2.0, 7.0])).tolist()
      [-0.25, 1.5]
      >>> cho_solve(cholesky(H), jnp.ones(3))
      Traceback (most recent call last):
      ...
      ValueError: cho_solve wants L [n, n] and b [n] or [n, m]; got (2, 2), (3,)
    """
    if L.ndim != 2 or b.ndim not in (1, 2) or b.shape[0] != L.shape[0]:
        raise ValueError(f"cho_solve wants L [n, n] and b [n] or [n, m]; got {L.shape}, {b.shape}")
    if not _unrolled(L):
        return jax.scipy.linalg.cho_solve((L, True), b)
    n = L.shape[0]
    # Row i of b is a scalar (vector b) or an [m] row (matrix b): the same code
    # serves both, each row operation being one elementwise op over the m columns.
    y = []
    for i in range(n):
        s = b[i]
        for k in range(i):
            s = s - L[i, k] * y[k]
        y.append(s / L[i, i])
    x = [None] * n
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = s - L[k, i] * x[k]
        x[i] = s / L[i, i]
    return jnp.stack(x)
