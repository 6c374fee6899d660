"""Unrolled small Cholesky / solves against the library, and the backward pass on them.

The reference box QP and backward pass at the bottom are the pre-``small_linalg``
code of :mod:`into_jax.lqr` (a fixed 8-iteration projected Newton on
``jnp.linalg.cholesky`` / ``jax.scipy.linalg.cho_solve``), kept here verbatim in
substance so that the unrolled factorisations and the box QP's early exit are
checked against what the backward pass computed before.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit

from into_jax import lqr, small_linalg
from into_jax.derivatives import CostDerivatives

SIZES = [1, 2, 3, 4, 5]  # 5: the library fallback
# (dtype, rtol, atol): entries are O(1) (eigenvalues of the test matrices in [1, 4]).
PRECISIONS = {
    "x64": (jnp.float64, 1e-10, 1e-12),
    "f32": (jnp.float32, 1e-5, 1e-6),
}


def _spd(rng, n, batch=()):
    """Random SPD matrices with eigenvalues in [1, 4] (well conditioned)."""
    A = rng.normal(size=batch + (n, n))
    Q, _ = np.linalg.qr(A)
    eig = rng.uniform(1.0, 4.0, size=batch + (n,))
    return np.einsum("...ij,...j,...kj->...ik", Q, eig, Q)


def _library_chol(H):
    return jnp.linalg.cholesky(H)


def _library_solve(L, b):
    return jax.scipy.linalg.cho_solve((L, True), b)


def _jaxpr_text(fn, *args):
    return str(jax.make_jaxpr(fn)(*args))  # nested jaxprs (pjit, loops) print inline


@pytest.mark.parametrize("prec", ["x64", "f32"])
@pytest.mark.parametrize("n", SIZES)
def test_factor_and_solves_match_library(n, prec):
    dtype, rtol, atol = PRECISIONS[prec]
    rng = np.random.default_rng(n)
    with jax.enable_x64(prec == "x64"):
        for _ in range(3):
            H = jnp.asarray(_spd(rng, n), dtype)
            b = jnp.asarray(rng.normal(size=n), dtype)
            B = jnp.asarray(rng.normal(size=(n, 3)), dtype)
            L = jax.jit(small_linalg.cholesky)(H)
            L_ref = jax.jit(_library_chol)(H)
            assert L.dtype == dtype and L.shape == (n, n)
            np.testing.assert_allclose(L, L_ref, rtol=rtol, atol=atol)
            np.testing.assert_array_equal(np.triu(np.asarray(L), 1), 0.0)
            np.testing.assert_allclose(L @ L.T, H, rtol=rtol, atol=10 * atol)
            for rhs in (b, B):
                x = jax.jit(small_linalg.cho_solve)(L, rhs)
                assert x.shape == rhs.shape and x.dtype == dtype
                np.testing.assert_allclose(
                    x, jax.jit(_library_solve)(L_ref, rhs), rtol=rtol, atol=atol
                )
                np.testing.assert_allclose(H @ x, rhs, rtol=rtol, atol=10 * atol)


def test_factor_x64_batched_and_symmetrised_like_library():
    rng = np.random.default_rng(7)
    with jax.enable_x64(True):
        for n in (2, 3, 4):
            H = jnp.asarray(_spd(rng, n, batch=(2, 3)))
            # An asymmetric perturbation: both factor (H + H') / 2.
            H = H + 0.1 * jnp.asarray(rng.normal(size=H.shape))
            L = jax.jit(small_linalg.cholesky)(H)
            np.testing.assert_allclose(L, jnp.linalg.cholesky(H), rtol=1e-10, atol=1e-12)


def _non_pd(n):
    eye = np.eye(n)
    cases = {
        "zero": np.zeros((n, n)),
        "negative diagonal": -eye,
        "last pivot negative": np.diag([2.0] * (n - 1) + [-1.0]),
        "last pivot zero (PSD, singular)": np.diag([2.0] * (n - 1) + [0.0]),
        "NaN entry": np.where(eye > 0, np.nan, 0.0) + eye,
    }
    if n >= 2:
        cases["indefinite, positive diagonal"] = eye + 2.0 * (np.ones((n, n)) - eye)
        cases["rank one (PSD, singular)"] = np.ones((n, n))
    return cases


@pytest.mark.parametrize("prec", ["x64", "f32"])
@pytest.mark.parametrize("n", SIZES)
def test_non_pd_gives_the_library_nan_factor(n, prec):
    dtype = PRECISIONS[prec][0]
    with jax.enable_x64(prec == "x64"):
        chol = jax.jit(small_linalg.cholesky)
        for name, M in _non_pd(n).items():
            H = jnp.asarray(M, dtype)
            L, L_ref = chol(H), jnp.linalg.cholesky(H)
            assert not bool(jnp.all(jnp.isfinite(L_ref))), name  # the case is non-PD
            assert not bool(jnp.all(jnp.isfinite(L))), name
            # Same pattern as the library: NaN on and below the diagonal, zero above.
            np.testing.assert_array_equal(np.isnan(L), np.isnan(L_ref), err_msg=name)
            np.testing.assert_array_equal(np.asarray(L)[~np.isnan(L)], 0.0, err_msg=name)
            x = jax.jit(small_linalg.cho_solve)(L, jnp.ones(n, dtype))
            assert not bool(jnp.any(jnp.isfinite(x))), name
        # The PD control case: finite.
        assert bool(jnp.all(jnp.isfinite(chol(jnp.asarray(2.0 * np.eye(n), dtype)))))


def test_unrolled_sizes_make_no_library_call():
    """The point of the module: no cholesky / triangular_solve primitive for n <= 4."""
    library = {"cholesky", "triangular_solve"}
    for n in SIZES:
        H = jnp.eye(n)
        text = _jaxpr_text(small_linalg.cholesky, H) + _jaxpr_text(
            small_linalg.cho_solve, H, jnp.ones((n, 2))
        )
        found = {name for name in library if name in text}
        assert found == (set() if n <= small_linalg.UNROLL_MAX else library), (n, found)


def test_cho_solve_rejects_batched_or_mismatched_shapes():
    with pytest.raises(ValueError, match="cho_solve"):
        small_linalg.cho_solve(jnp.eye(2)[None], jnp.ones(2))
    with pytest.raises(ValueError, match="cho_solve"):
        small_linalg.cho_solve(jnp.eye(2), jnp.ones(3))


# ---------------------------------------------------------------------------
# The reference: lqr.box_qp / lqr.backward_pass before small_linalg and the
# early exit (library factorisations, a fixed 8-iteration fori_loop).


def _ref_masked_cholesky(H, free):
    both = free[:, None] & free[None, :]
    return jnp.linalg.cholesky(jnp.where(both, H, jnp.eye(H.shape[0], dtype=H.dtype)))


def ref_box_qp(H, g, lower, upper, x0):
    steps = jnp.array([1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625, 0.0])

    def objective(x):
        return 0.5 * x @ H @ x + g @ x

    def clamped_set(x):
        grad = g + H @ x
        return ((x <= lower) & (grad > 0)) | ((x >= upper) & (grad < 0))

    def body(_, x):
        grad = g + H @ x
        free = ~clamped_set(x)
        L = _ref_masked_cholesky(H, free)
        direction = -jax.scipy.linalg.cho_solve((L, True), jnp.where(free, grad, 0.0))
        direction = jnp.where(free, direction, 0.0)
        candidates = jnp.clip(x + steps[:, None].astype(x.dtype) * direction, lower, upper)
        return candidates[jnp.argmin(jax.vmap(objective)(candidates))]

    x = jax.lax.fori_loop(0, 8, body, jnp.clip(x0, lower, upper))
    free = ~clamped_set(x)
    return x, free, _ref_masked_cholesky(H, free)


def ref_backward_pass(A, B, cost, mu, du_lower, du_upper):
    eye_x = jnp.eye(A.shape[-1], dtype=A.dtype)

    def step(carry, inputs):
        Vx, Vxx, ok = carry
        A_t, B_t, lx, lu, lxx, luu, lux, lo, hi = inputs
        Qx, Qu = lx + A_t.T @ Vx, lu + B_t.T @ Vx
        Qxx = lxx + A_t.T @ Vxx @ A_t
        Quu = luu + B_t.T @ Vxx @ B_t
        Qux = lux + B_t.T @ Vxx @ A_t
        Vxx_reg = Vxx + mu * eye_x
        Quu_reg = luu + B_t.T @ Vxx_reg @ B_t
        Quu_reg = 0.5 * (Quu_reg + Quu_reg.T)
        Qux_reg = lux + B_t.T @ Vxx_reg @ A_t
        pd = jnp.all(jnp.isfinite(jnp.linalg.cholesky(Quu_reg)))
        H = jnp.where(pd, Quu_reg, jnp.eye(Quu_reg.shape[0], dtype=Quu_reg.dtype))
        k, free, L = ref_box_qp(H, Qu, lo, hi, jnp.zeros_like(Qu))
        K = -jax.scipy.linalg.cho_solve((L, True), jnp.where(free[:, None], Qux_reg, 0.0))
        K = jnp.where(free[:, None], K, 0.0)
        Vx_new = Qx + K.T @ Quu @ k + K.T @ Qu + Qux.T @ k
        Vxx_new = Qxx + K.T @ Quu @ K + K.T @ Qux + Qux.T @ K
        Vxx_new = 0.5 * (Vxx_new + Vxx_new.T)
        expected = jnp.stack([k @ Qu, 0.5 * k @ Quu @ k])
        finite = jnp.all(jnp.isfinite(Vxx_new)) & jnp.all(jnp.isfinite(Vx_new))
        return (Vx_new, Vxx_new, ok & pd & finite), (k, K, Quu_reg, Qux_reg, Qxx, free, expected)

    inputs = (A, B, cost.lx[:-1], cost.lu, cost.lxx[:-1], cost.luu, cost.lux, du_lower, du_upper)
    (_, _, ok), (k, K, Quu, Qux, Qxx, free, expected) = jax.lax.scan(
        step, (cost.lx[-1], cost.lxx[-1], jnp.ones((), bool)), inputs, reverse=True
    )
    return lqr.BackwardPass(
        k=k,
        K=K,
        Quu=Quu,
        Qux=Qux,
        Qxx=Qxx,
        free=free,
        expected=jnp.sum(expected, axis=0),
        success=ok,
    )


# ---------------------------------------------------------------------------


def _qp_problems(rng, n, count):
    """Random box QPs; the bounds are tight enough that some are active."""
    for i in range(count):
        H = _spd(rng, n)
        g = 3.0 * rng.normal(size=n)
        half = rng.uniform(0.2, 2.0, size=n) if i % 3 else np.full(n, np.inf)
        yield H, g, -half, half


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_box_qp_x64_matches_library_reference(n):
    rng = np.random.default_rng(10 + n)
    iterations, active = [], 0
    with jax.enable_x64(True):
        new, ref = jax.jit(lqr._box_qp), jax.jit(ref_box_qp)
        for H, g, lo, hi in _qp_problems(rng, n, 12):
            args = tuple(map(jnp.asarray, (H, g, lo, hi, np.zeros(n))))
            x, free, L, it = new(*args)
            x_ref, free_ref, L_ref = ref(*args)
            np.testing.assert_allclose(x, x_ref, rtol=1e-10, atol=1e-12)
            np.testing.assert_array_equal(free, free_ref)
            np.testing.assert_allclose(L, L_ref, rtol=1e-10, atol=1e-12)
            iterations.append(int(it))
            active += int(not np.all(free))
            if np.all(np.isinf(lo)):  # unconstrained: the first Newton step is exact
                assert int(it) == 1
                np.testing.assert_allclose(x, -np.linalg.solve(H, g), rtol=1e-10, atol=1e-12)
    assert active > 0  # the set exercises clamped rows
    assert max(iterations) <= lqr.BOX_QP_ITERATIONS


def test_box_qp_f32_matches_library_reference_and_exits_early():
    rng = np.random.default_rng(3)
    new, ref = jax.jit(lqr._box_qp), jax.jit(ref_box_qp)
    for n in (1, 2, 3):
        for H, g, lo, hi in _qp_problems(rng, n, 6):
            args = tuple(jnp.asarray(a, jnp.float32) for a in (H, g, lo, hi, np.zeros(n)))
            x, free, _, it = new(*args)
            x_ref, free_ref, _ = ref(*args)
            np.testing.assert_allclose(x, x_ref, rtol=1e-5, atol=1e-6)
            np.testing.assert_array_equal(free, free_ref)
    # A saturated scalar control (the cartpole swing-up case): step 1 clips onto the
    # bound, step 2 finds the row clamped and stops.
    one = jnp.ones(1)
    x, free, _, it = new(2.0 * jnp.eye(1), -10.0 * one, -one, one, 0.0 * one)
    assert float(x[0]) == 1.0 and not bool(free[0]) and int(it) == 2


def _lq_problem(rng, nu, T=12, nx=4, lu_scale=1.0):
    A = np.eye(nx) + 0.1 * rng.normal(size=(T, nx, nx))
    B = 0.3 * rng.normal(size=(T, nx, nu))
    lxx = np.stack([_spd(rng, nx) for _ in range(T + 1)])
    luu = np.stack([0.3 * _spd(rng, nu) for _ in range(T)])
    cost = CostDerivatives(
        lx=rng.normal(size=(T + 1, nx)),
        lu=lu_scale * rng.normal(size=(T, nu)),
        lxx=lxx,
        luu=luu,
        lux=0.1 * rng.normal(size=(T, nu, nx)),
        nonfinite=np.zeros((), bool),
    )
    lo = -rng.uniform(0.1, 1.0, size=(T, nu))
    return A, B, cost, lo, -lo


# A 12-step Riccati recursion: float32 rounding accumulates over the steps, hence
# f32's looser bounds (observed worst: 7e-5 relative on a small K entry at nu = 3).
BACKWARD_TOL = {"x64": (1e-9, 1e-11), "f32": (1e-4, 1e-5)}


@pytest.mark.parametrize("prec", ["x64", "f32"])
@pytest.mark.parametrize("nu", [1, 2, 3, 5])
def test_backward_pass_matches_library_reference(nu, prec):
    dtype = PRECISIONS[prec][0]
    rtol, atol = BACKWARD_TOL[prec]
    rng = np.random.default_rng(20 + nu)
    with jax.enable_x64(prec == "x64"):
        new = fast_jit(lqr.backward_pass)
        ref = fast_jit(ref_backward_pass)
        A, B, cost, lo, hi = jax.tree.map(
            lambda a: jnp.asarray(a, dtype if a.dtype != bool else bool), _lq_problem(rng, nu)
        )
        mu = jnp.asarray(1e-3, dtype)
        bp, bp_ref = new(A, B, cost, mu, lo, hi), ref(A, B, cost, mu, lo, hi)
        assert bp.k.dtype == dtype
        assert bool(bp.success) and bool(bp_ref.success)
        assert 0 < int(jnp.sum(~bp.free)) < bp.free.size  # some clamped, some free
        np.testing.assert_array_equal(bp.free, bp_ref.free)
        for name in ("k", "K", "Quu", "Qux", "Qxx", "expected"):
            np.testing.assert_allclose(
                getattr(bp, name), getattr(bp_ref, name), rtol=rtol, atol=atol, err_msg=name
            )
        # A non-PD control Hessian at one step fails the pass in both.
        bad = cost._replace(luu=cost.luu.at[4].set(-10.0 * jnp.eye(nu, dtype=dtype)))
        assert not bool(new(A, B, bad, mu, lo, hi).success)
        assert not bool(ref(A, B, bad, mu, lo, hi).success)
