"""jacfwd through the MJX control step against MuJoCo's C finite differences (x64)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from fast_compile import fast_jit

import tasks
from into_jax import derivatives
from tasks import cartpole

POINTS = [
    ([0.0, np.pi, 0.0, 0.0], [0.3]),
    ([0.2, 1.0, -0.5, 2.0], [-0.7]),
    ([0.0, 0.1, 0.3, -1.0], [0.0]),
]


def _jacobians_x64(task):
    f = fast_jit(lambda x, u: derivatives.step_jacobians(task, x, u))
    out = []
    for x, u in POINTS:
        A, B = f(jnp.asarray(x, jnp.float64), jnp.asarray(u, jnp.float64))
        assert A.dtype == jnp.float64
        out.append((np.asarray(A), np.asarray(B)))
    return out


def _c_data(m, x, u):
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = x[:2], x[2:]
    d.ctrl[:] = u
    return d


def test_jacfwd_matches_mjd_transitionFD_cartpole_euler_x64():
    # mjd_transitionFD does not support RK4: compare on the same cartpole with Euler.
    m = mujoco.MjModel.from_xml_path(cartpole.XML)
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    with jax.enable_x64(True):
        task = cartpole.make(mj_model=m)
        jacobians = _jacobians_x64(task)
    for (x, u), (A, B) in zip(POINTS, jacobians, strict=True):
        A_fd, B_fd = np.zeros((4, 4)), np.zeros((4, 1))
        mujoco.mjd_transitionFD(m, _c_data(m, x, u), 1e-7, True, A_fd, B_fd, None, None)
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-8)


def test_jacfwd_matches_central_differences_of_c_mj_step_rk4_x64():
    m = mujoco.MjModel.from_xml_path(cartpole.XML)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    with jax.enable_x64(True):
        jacobians = _jacobians_x64(cartpole.make())

    def f(x, u):
        d = _c_data(m, x, u)
        mujoco.mj_step(m, d)
        return np.concatenate([d.qpos, d.qvel])

    eps = 1e-6
    for (x, u), (A, B) in zip(POINTS, jacobians, strict=True):
        x, u = np.asarray(x), np.asarray(u)
        A_fd = np.stack([(f(x + eps * e, u) - f(x - eps * e, u)) / (2 * eps) for e in np.eye(4)], 1)
        B_fd = np.stack([(f(x, u + eps * e) - f(x, u - eps * e)) / (2 * eps) for e in np.eye(1)], 1)
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-8)


def test_central_differences_match_c_mj_step_rk4_x64():
    # The diagnostic alternative to jacfwd (ILQGParams(derivatives="central")), through
    # linearize's vmap over time, against central differences of C mj_step.
    m = mujoco.MjModel.from_xml_path(cartpole.XML)
    X = np.array([x for x, _ in POINTS] + [POINTS[0][0]])
    U = np.array([u for _, u in POINTS])
    with jax.enable_x64(True):
        task = cartpole.make()
        lin = fast_jit(lambda X, U: derivatives.linearize(task, X, U, "central", 1e-6))(
            jnp.asarray(X), jnp.asarray(U)
        )
        assert lin.A.dtype == jnp.float64 and lin.A.shape == (3, 4, 4)

    def f(x, u):
        d = _c_data(m, x, u)
        mujoco.mj_step(m, d)
        return np.concatenate([d.qpos, d.qvel])

    eps = 1e-6
    for t, (x, u) in enumerate(POINTS):
        x, u = np.asarray(x), np.asarray(u)
        A_fd = np.stack([(f(x + eps * e, u) - f(x - eps * e, u)) / (2 * eps) for e in np.eye(4)], 1)
        B_fd = np.stack([(f(x, u + eps * e) - f(x, u - eps * e)) / (2 * eps) for e in np.eye(1)], 1)
        np.testing.assert_allclose(np.asarray(lin.A[t]), A_fd, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(np.asarray(lin.B[t]), B_fd, rtol=1e-6, atol=1e-8)
    with pytest.raises(ValueError, match="method"):
        derivatives.linearize(task, jnp.asarray(X), jnp.asarray(U), "forward")


def test_linearize_vmaps_over_time_and_guards_nonfinite():
    task = tasks.get("cartpole", horizon=4)
    X = jnp.tile(task.x0, (5, 1))
    U = jnp.zeros((4, 1))
    linearize = fast_jit(lambda X, U: derivatives.linearize(task, X, U))  # one compile
    lin = linearize(X, U)
    assert lin.A.shape == (4, 4, 4) and lin.B.shape == (4, 4, 1)
    assert not bool(lin.nonfinite)
    # A NaN state makes the Jacobians NaN: they come back zeroed and flagged.
    lin_nan = linearize(X.at[2].set(jnp.nan), U)
    assert bool(lin_nan.nonfinite)
    assert bool(jnp.all(jnp.isfinite(lin_nan.A))) and bool(jnp.all(jnp.isfinite(lin_nan.B)))


def test_linearize_equals_jacfwd_at_each_step_x64():
    # linearize differentiates the time-batched step (trajectory_jacobians): the same
    # Jacobians as jacfwd of the step at each (x_t, u_t) alone.
    with jax.enable_x64(True):
        task = cartpole.make()
        X = jnp.asarray([x for x, _ in POINTS] + [POINTS[0][0]], jnp.float64)
        U = jnp.asarray([u for _, u in POINTS], jnp.float64)
        lin = fast_jit(lambda X, U: derivatives.linearize(task, X, U))(X, U)
        assert lin.A.dtype == jnp.float64 and lin.A.shape == (3, 4, 4)
        assert lin.B.shape == (3, 4, 1)
        jacobians = _jacobians_x64(task)
    for t, (A, B) in enumerate(jacobians):
        np.testing.assert_allclose(np.asarray(lin.A[t]), A, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(lin.B[t]), B, rtol=1e-12, atol=1e-12)


def test_quadratize_matches_closed_form():
    task = tasks.get("cartpole", horizon=3)
    X = jnp.arange(16.0).reshape(4, 4) / 10
    U = jnp.array([[0.1], [-0.2], [0.3]])
    cd = jax.jit(lambda X, U: derivatives.quadratize(task, X, U))(X, U)
    Q, QT, R = map(np.asarray, (cartpole.Q, cartpole.Q_T, cartpole.R))
    np.testing.assert_allclose(cd.lx[:-1], 2 * np.asarray(X[:-1]) @ Q, rtol=1e-6)
    np.testing.assert_allclose(cd.lx[-1], 2 * QT @ np.asarray(X[-1]), rtol=1e-6)
    np.testing.assert_allclose(cd.lxx[0], 2 * Q, rtol=1e-6)
    np.testing.assert_allclose(cd.lxx[-1], 2 * QT, rtol=1e-6)
    np.testing.assert_allclose(cd.luu[1], 2 * R, rtol=1e-6)
    np.testing.assert_allclose(cd.lu, 2 * np.asarray(U) @ R, rtol=1e-6)
    assert np.all(np.asarray(cd.lux) == 0)


@pytest.mark.slow  # two x64 compiles of the finger step (about a minute each on CI)
@pytest.mark.xfail(
    strict=True,
    reason="MJX 3.17 jacfwd through a sticking frictionloss row: -6.63 vs 0.142 (FD)",
)
def test_jacfwd_of_the_finger_step_at_rest_matches_central_differences_x64():
    # The spinner at rest is held by its hinge's frictionloss (sticking). Central
    # differences of the MJX step itself (and C MuJoCo's mjd_transitionFD) give
    # d(omega')/d(omega) = 0.142; jacfwd gives -6.625, an unstable linear model whose
    # product over 75 steps (10^61.6) overflows iLQG's float32 Riccati recursion
    # (python -m benchmarks.linearization --task finger_spinner --x64). Without the
    # frictionloss both give 0.894. Strict: when MJX's derivative is fixed this passes,
    # and the finger's iLQG row must be re-measured.
    from tasks import finger_spinner

    with jax.enable_x64(True):
        task = finger_spinner.make()
        x, u = jnp.asarray(task.x0, jnp.float64), jnp.zeros(task.nu, jnp.float64)
        A, _ = fast_jit(lambda x, u: derivatives.step_jacobians(task, x, u))(x, u)
        step = fast_jit(task.step)
        eps = 1e-6
        e = jnp.zeros(task.nx, jnp.float64).at[5].set(eps)
        column = (step(x + e, u) - step(x - e, u)) / (2 * eps)
    np.testing.assert_allclose(np.asarray(A)[:, 5], np.asarray(column), rtol=1e-5, atol=1e-7)
