r"""Plans over spline knots: ``T`` control steps from ``n`` knot values, ``V = Phi theta``.

A sampler that searches over knots (``knots=n``, as hydrax and MJPC do) draws the
knot values ``theta [n, nu]`` and plays the per-step controls ``V = clip(Phi theta)``
``[T, nu]``; ``Phi [T, n]`` is a fixed interpolation matrix, the same for every
control dimension. The knots sit at ``t_j = j (T-1)/(n-1)``, ``j = 0..n-1``: the first
at the first step, the last at the last. Three interpolations, each linear in
``theta`` (so ``Phi`` is a matrix), with ``s = t (n-1)/(T-1)`` the step's position in
knot units, ``i`` its segment and ``u = s - i`` its place in it:

* ``"zero"``: zero-order hold, the last knot at or before ``t`` (hydrax's ``"zero"``):
  ``v_t = theta_floor(s)``; the last knot holds the last step only.
* ``"linear"``: ``v_t = (1-u) theta_i + u theta_{i+1}``.
* ``"cubic"``: the natural cubic spline through the knots (C2, zero curvature at
  both ends; hydrax's ``"cubic"`` is interpax's C2 spline)::

      v_t = (1-u) theta_i + u theta_{i+1}
            + h^2/6 [((1-u)^3 - (1-u)) M_i + (u^3 - u) M_{i+1}],   h = (T-1)/(n-1),

  with ``M_0 = M_{n-1} = 0`` and ``M_{i-1} + 4 M_i + M_{i+1} = 6 (theta_{i-1} - 2
  theta_i + theta_{i+1}) / h^2``: ``M`` is linear in ``theta``, and so is ``v``.

Every interpolation passes through its knots, so with ``n = T`` (a knot at every
step) ``Phi`` is the identity, exactly. ``Phi`` has full column rank, and the
least-squares projection of a plan ``U [T, nu]`` onto the knots is ``Phi^+ U`` with
``Phi^+ = (Phi' Phi)^-1 Phi'`` (:func:`project`); ``Phi^+ Phi = I``. iLQG's plan meets
the knots through the projection weighted by its ``Quu_t`` (:func:`weighted_projection`;
``docs/DESIGN.md``, "Plans over spline knots").
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from into_jax import small_linalg
from into_jax.checks import check_choice

INTERPOLATIONS = ("zero", "linear", "cubic")


class KnotBasis(NamedTuple):
    """The interpolation of a plan from its knots.

    Attributes:
      phi: ``Phi [T, n]``: ``V = Phi theta`` (per control dimension).
      pinv: ``Phi^+ = (Phi' Phi)^-1 Phi'`` ``[n, T]``: the least-squares knots of a plan.

    Both are cast to the plan's dtype where used (float64 in x64 programs).
    """

    phi: Any
    pinv: Any

    @property
    def num_knots(self) -> int:
        """``n``."""
        return self.phi.shape[-1]


def check_knots(knots: Any, horizon: int) -> int | None:
    """``knots``: ``None`` (a control at every step) or an integer in ``[2, horizon]``.

    Examples:
      >>> from into_jax.splines import check_knots
      >>> check_knots(4, 75), check_knots(None, 75)
      (4, None)
      >>> check_knots(1, 75)
      Traceback (most recent call last):
      ...
      ValueError: knots: must be an integer in [2, 75] (the horizon T = 75) or None, got 1
    """
    if knots is None:
        return None
    if isinstance(knots, np.integer):
        knots = int(knots)
    if isinstance(knots, bool) or not isinstance(knots, int):
        raise TypeError(
            f"knots: expected None or an integer in [2, {horizon}] (the horizon T = "
            f"{horizon}), got {knots!r}"
        )
    if not 2 <= knots <= horizon:
        raise ValueError(
            f"knots: must be an integer in [2, {horizon}] (the horizon T = {horizon}) or "
            f"None, got {knots}"
        )
    return knots


def check_interpolation(interpolation: Any) -> str:
    """``interpolation``: one of :data:`INTERPOLATIONS`."""
    if not isinstance(interpolation, str):
        raise TypeError(f"interpolation: expected one of {INTERPOLATIONS}, got {interpolation!r}")
    return check_choice("interpolation", interpolation, INTERPOLATIONS)


def knot_times(horizon: int, knots: int) -> np.ndarray:
    """``t_j = j (T-1)/(n-1)``: the knots' steps ``[n]`` (float64).

    Examples:
      >>> from into_jax.splines import knot_times
      >>> knot_times(7, 4).tolist()
      [0.0, 2.0, 4.0, 6.0]
    """
    return np.arange(knots) * (horizon - 1) / (knots - 1)


def interpolation_matrix(horizon: int, knots: int, interpolation: str) -> np.ndarray:
    """``Phi [T, n]`` (float64) of the module docstring's interpolations.

    The segment and the place in it come from integer arithmetic (``t (n-1) = i (T-1)
    + r``, ``u = r / (T-1)``), so a step that is a knot gets that knot's unit row
    exactly.

    Examples:
      >>> from into_jax.splines import interpolation_matrix
      >>> interpolation_matrix(4, 2, "linear").round(4).tolist()
      [[1.0, 0.0], [0.6667, 0.3333], [0.3333, 0.6667], [0.0, 1.0]]
      >>> interpolation_matrix(4, 2, "zero").tolist()
      [[1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    """
    check_interpolation(interpolation)
    T, n = horizon, knots
    t = np.arange(T)
    seg, rem = np.divmod(t * (n - 1), T - 1)
    phi = np.zeros((T, n))
    if interpolation == "zero":
        phi[t, seg] = 1.0
        return phi
    # The last step is the end of the last segment (u = 1), not the start of another.
    last = seg == n - 1
    seg = np.where(last, n - 2, seg)
    u = np.where(last, 1.0, rem / (T - 1))
    phi[t, seg] += 1.0 - u
    phi[t, seg + 1] += u
    if interpolation == "cubic" and n > 2:
        h = (T - 1) / (n - 1)
        # M = A^-1 (6 / h^2) D theta on the inner knots (natural ends: M_0 = M_{n-1} = 0).
        m = n - 2
        A = 4.0 * np.eye(m) + np.eye(m, k=1) + np.eye(m, k=-1)
        D = np.zeros((m, n))
        for i in range(m):
            D[i, i : i + 3] = (1.0, -2.0, 1.0)
        M = np.zeros((n, n))
        M[1:-1] = np.linalg.solve(A, 6.0 / h**2 * D)
        a = h**2 / 6 * ((1 - u) ** 3 - (1 - u))
        b = h**2 / 6 * (u**3 - u)
        phi += a[:, None] * M[seg] + b[:, None] * M[seg + 1]
    return phi


def make_basis(horizon: int, knots: int | None, interpolation: str) -> KnotBasis | None:
    """The :class:`KnotBasis` of ``knots`` knots over ``horizon`` steps (checked), or
    ``None`` where ``knots`` is ``None`` (a control at every step).

    ``Phi^+`` is ``solve(Phi' Phi, Phi')`` in float64, so with ``knots = horizon``
    both are the identity, exactly.
    """
    knots = check_knots(knots, horizon)
    interpolation = check_interpolation(interpolation)
    if knots is None:
        return None
    phi = interpolation_matrix(horizon, knots, interpolation)
    pinv = np.linalg.solve(phi.T @ phi, phi.T)
    return KnotBasis(phi=phi, pinv=pinv)


def project(basis: KnotBasis, U: jax.Array) -> jax.Array:
    """The least-squares knots ``Phi^+ U`` of plans ``U [..., T, nu]``: ``[..., n, nu]``."""
    return jnp.einsum("jt,...tu->...ju", jnp.asarray(basis.pinv, U.dtype), U)


def interpolate(basis: KnotBasis, theta: jax.Array) -> jax.Array:
    """The plans ``Phi theta`` ``[..., T, nu]`` of knots ``theta [..., n, nu]``.

    Examples:
      >>> import jax.numpy as jnp
      >>> from into_jax.splines import interpolate, make_basis, project
      >>> basis = make_basis(7, 4, "cubic")
      >>> theta = jnp.array([[0.0], [1.0], [-1.0], [0.5]])
      >>> U = interpolate(basis, theta)
      >>> U.shape, [round(float(x), 5) for x in U[::2, 0]]
      ((7, 1), [0.0, 1.0, -1.0, 0.5])
      >>> bool(jnp.allclose(project(basis, U), theta, atol=1e-5))
      True
    """
    return jnp.einsum("tj,...ju->...tu", jnp.asarray(basis.phi, theta.dtype), theta)


def knot_precision(basis: KnotBasis, H: jax.Array) -> jax.Array:
    """``G = Phi' blockdiag(H_t) Phi`` over the flattened knots ``[n nu, n nu]``.

    ``G[(j, a), (l, b)] = sum_t Phi_tj Phi_tl H_t[a, b]`` (row-major: knot ``j``,
    control ``a`` at index ``j nu + a``), so that for knots ``theta [n, nu]``,
    ``vec(theta)' G vec(theta) = sum_t (Phi theta)_t' H_t (Phi theta)_t``.
    ``H [T, nu, nu]``.
    """
    phi = jnp.asarray(basis.phi, H.dtype)
    n, nu = phi.shape[1], H.shape[-1]
    G = jnp.einsum("tj,tl,tab->jalb", phi, phi, H).reshape(n * nu, n * nu)
    return 0.5 * (G + G.T)


class WeightedProjection(NamedTuple):
    """The knots of a plan under per-step weights ``H_t`` (:func:`weighted_projection`).

    Attributes:
      theta: ``theta_c [n, nu]``: the weighted least-squares knots where ``G`` is
        positive definite, else the plain ones ``Phi^+ U`` (finite either way).
      chol: the lower Cholesky factor of ``G = Phi' blockdiag(H_t) Phi`` ``[n nu, n nu]``
        (NaN where ``G`` is not positive definite).
      valid: ``G`` is positive definite and ``theta_c`` finite ``[]``.
    """

    theta: jax.Array
    chol: jax.Array
    valid: jax.Array


def weighted_projection(basis: KnotBasis, U: jax.Array, H: jax.Array) -> WeightedProjection:
    """``theta_c = argmin_theta sum_t (Phi theta - U)_t' H_t (Phi theta - U)_t``.

    The normal equations ``G vec(theta_c) = sum_t Phi_t' H_t U_t`` with ``G`` of
    :func:`knot_precision`, solved by its Cholesky factor. For a Gaussian ``N(U_t,
    H_t^-1)`` per step this is the mean of its restriction to the knots' plans:
    ``sum_t (Phi theta - U)_t' H_t (Phi theta - U)_t = (theta - theta_c)' G (theta -
    theta_c) + const``. A plan on the knots (``U = Phi theta``) is its own projection.

    Args:
      basis: the knots.
      U: the plan ``[T, nu]``.
      H: per-step weights, positive definite ``[T, nu, nu]`` (any positive multiple
        gives the same ``theta_c``).
    """
    n, nu = basis.num_knots, U.shape[-1]
    G = knot_precision(basis, H.astype(U.dtype))
    phi = jnp.asarray(basis.phi, U.dtype)
    rhs = jnp.einsum("tj,tab,tb->ja", phi, H.astype(U.dtype), U).reshape(n * nu)
    L = small_linalg.cholesky(G)
    theta = small_linalg.cho_solve(L, rhs).reshape(n, nu)
    valid = jnp.all(jnp.isfinite(L)) & jnp.all(jnp.isfinite(theta))
    return WeightedProjection(theta=jnp.where(valid, theta, project(basis, U)), chol=L, valid=valid)
