"""Linearisations of the MJX control step against finite differences (x64).

``jacfwd`` through MJX's own step against MuJoCo's C finite differences; the implicit
linearisation (iLQG's default) against central differences of the same MJX step
where ``jacfwd`` is wrong (a sticking frictionloss) and against ``jacfwd`` where it
is right.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from fast_compile import fast_jit

from into_jax import derivatives, ilqg, tasks
from into_jax.task import make_task
from into_jax.tasks import cartpole

POINTS = [
    ([0.0, np.pi, 0.0, 0.0], [0.3]),
    ([0.2, 1.0, -0.5, 2.0], [-0.7]),
    ([0.0, 0.1, 0.3, -1.0], [0.0]),
]


def _jacobians_x64(task):
    f = fast_jit(lambda x, u: derivatives.step_jacobians(task, x, u, "jacfwd"))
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


# A wheel on a hinge with viscous damping, a frictionloss and a joint limit (Euler,
# MJX's few solver iterations as on the contact tasks): the smallest model where
# jacfwd through MJX's solver is wrong. At rest with no torque the frictionloss holds
# the wheel (sticking): MJX's warm start qacc_smooth = 0 is already the solution, so
# its solver loop runs no iteration.
STICKING_HINGE = """
<mujoco model="sticking_hinge">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0" iterations="4" ls_iterations="8"/>
  <worldbody>
    <body name="wheel">
      <joint name="hinge" type="hinge" axis="0 0 1" damping="0.1" frictionloss="0.05"
             limited="true" range="-1 1"/>
      <geom type="capsule" fromto="-0.1 0 0 0.1 0 0" size="0.02" mass="0.5"/>
    </body>
  </worldbody>
  <actuator><motor joint="hinge" ctrllimited="true" ctrlrange="-1 1"/></actuator>
</mujoco>
"""
# (x, u): at rest, sticking; sliding (frictionloss at its bound); past the joint limit
# (its row active, the solver iterates).
HINGE_POINTS = [([0.0, 0.0], [0.0]), ([0.3, 2.0], [0.5]), ([1.05, 0.5], [0.2])]
# Central differences (relative step 1e-6) against exact derivatives, in float64.
HINGE_RTOL, HINGE_ATOL = 1e-6, 1e-7


def _hinge_task(mjcf=STICKING_HINGE):
    return make_task(
        mjcf,
        running_cost=lambda x, u: x @ x + u @ u,
        terminal_cost=lambda x: x @ x,
        horizon=len(HINGE_POINTS),
        episode_steps=1,
        x0=[0.0, 0.0],
        success=lambda x: jnp.abs(x[0]) < 0.1,
    )


@pytest.fixture(scope="module")
def hinge_x64():
    """The hinge's three linearisations at ``HINGE_POINTS`` and the next states of
    MJX's step and of :func:`derivatives.implicit_step`, from one compile (x64)."""
    with jax.enable_x64(True):
        task = _hinge_task()
        assert task.template._impl.efc_J.shape[0] == 2  # frictionloss and limit rows
        X = jnp.asarray([x for x, _ in HINGE_POINTS] + [HINGE_POINTS[0][0]], jnp.float64)
        U = jnp.asarray([u for _, u in HINGE_POINTS], jnp.float64)

        def everything(X, U):
            lin = {m: derivatives.linearize(task, X, U, m, 1e-6) for m in derivatives.METHODS}
            return (
                lin,
                jax.vmap(task.step)(X[:-1], U),
                jax.vmap(derivatives.implicit_step(task))(X[:-1], U),
            )

        lin, mjx_next, implicit_next = jax.tree.map(np.asarray, fast_jit(everything)(X, U))
    return dict(lin=lin, mjx_next=mjx_next, implicit_next=implicit_next)


def test_implicit_linearization_matches_central_differences_of_the_mjx_step_x64(hinge_x64):
    lin = hinge_x64["lin"]
    assert lin["implicit"].A.dtype == np.float64 and lin["implicit"].A.shape == (3, 2, 2)
    assert not lin["implicit"].nonfinite
    # At rest the frictionloss holds the wheel: d(omega')/d(omega) = 0.317.
    np.testing.assert_allclose(lin["central"].A[0, 1, 1], 0.31738554, rtol=1e-7)
    for t in range(len(HINGE_POINTS)):
        np.testing.assert_allclose(
            lin["implicit"].A[t], lin["central"].A[t], rtol=HINGE_RTOL, atol=HINGE_ATOL
        )
        np.testing.assert_allclose(
            lin["implicit"].B[t], lin["central"].B[t], rtol=HINGE_RTOL, atol=HINGE_ATOL
        )


def test_jacfwd_through_mjx_solver_is_wrong_only_where_it_starts_at_the_solution_x64(
    hinge_x64,
):
    # MJX 3.17: forward mode through the solver's iterates. At the sticking state it
    # differentiates no iteration at all (d(omega')/d(omega) = -3.01 where the step's
    # is 0.317). When this first assertion fails, MJX's derivative has changed: then
    # "jacfwd" may be right there too, and the finger's iLQG rows should be re-measured.
    lin = hinge_x64["lin"]
    assert abs(lin["jacfwd"].A[0, 1, 1] - lin["central"].A[0, 1, 1]) > 1.0
    # Where the solver iterates (sliding, at the limit) jacfwd is right and the
    # implicit derivative is the same to rounding.
    for t in (1, 2):
        np.testing.assert_allclose(lin["jacfwd"].A[t], lin["implicit"].A[t], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(lin["jacfwd"].B[t], lin["implicit"].B[t], rtol=1e-10, atol=1e-12)


def test_implicit_step_has_the_mjx_step_values_x64(hinge_x64):
    np.testing.assert_array_equal(hinge_x64["implicit_next"], hinge_x64["mjx_next"])


def test_implicit_step_choices_and_validation():
    # Without constraint rows there is no solve: the implicit step is the task's own.
    task = cartpole.make()
    assert task.template._impl.efc_J.size == 0
    assert derivatives.implicit_step(task) == task.step
    # RK4 repeats MJX's forward inside its integrator: refused with constraint rows.
    m = mujoco.MjModel.from_xml_string(STICKING_HINGE)
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    rk4 = _hinge_task(m)
    X, U = jnp.zeros((4, 2)), jnp.zeros((3, 1))
    with pytest.raises(ValueError, match="method: 'implicit' needs the Euler or implicitfast"):
        derivatives.linearize(rk4, X, U, "implicit")
    with pytest.raises(ValueError, match="method: must be one of"):
        derivatives.step_jacobians(task, X[0], U[0], "central")
    # iLQG linearises implicitly unless told otherwise; the choice is checked.
    assert ilqg.ILQGParams().derivatives == "implicit"
    assert ilqg.make_params().derivatives == "implicit"
    assert ilqg.make_params(derivatives="jacfwd").derivatives == "jacfwd"
    with pytest.raises(ValueError, match="derivatives"):
        ilqg.make_params(derivatives="forward")


@pytest.fixture(scope="module")
def finger_x64():
    """The finger at ``x0`` (spinner at rest, sticking), x64: the task, ``x0``, zero
    controls and the column d(x')/d(omega_spinner) by central differences of the MJX
    step (one compile, the 2 perturbed steps in a vmap)."""
    from into_jax.tasks import finger_spinner

    with jax.enable_x64(True):
        task = finger_spinner.make()
        x, u = jnp.asarray(task.x0, jnp.float64), jnp.zeros(task.nu, jnp.float64)
        eps = 1e-6
        e = jnp.zeros(task.nx, jnp.float64).at[5].set(eps)
        pair = fast_jit(jax.vmap(task.step, in_axes=(0, None)))(jnp.stack([x + e, x - e]), u)
        column = np.asarray((pair[0] - pair[1]) / (2 * eps))
    # C MuJoCo's mjd_transitionFD and the same differences agree on 0.142.
    np.testing.assert_allclose(column[5], 0.14226, rtol=1e-4)
    return dict(task=task, x=x, u=u, column=column)


@pytest.mark.slow  # an x64 compile of the finger's implicit Jacobians (~25 s on the CPU)
def test_implicit_jacobian_of_the_finger_step_at_rest_matches_central_differences_x64(
    finger_x64,
):
    # What iLQG linearises with by default, at the state where jacfwd is wrong.
    task, x, u = finger_x64["task"], finger_x64["x"], finger_x64["u"]
    with jax.enable_x64(True):
        A, _ = fast_jit(lambda x, u: derivatives.step_jacobians(task, x, u, "implicit"))(x, u)
    np.testing.assert_allclose(np.asarray(A)[:, 5], finger_x64["column"], rtol=1e-5, atol=1e-7)


@pytest.mark.slow  # an x64 compile of jacfwd through the finger's MJX step (~30 s on the CPU)
@pytest.mark.xfail(
    strict=True,
    reason="MJX 3.17 jacfwd through a solve that starts at its solution: -6.63 vs 0.142 (FD)",
)
def test_jacfwd_of_the_finger_step_at_rest_matches_central_differences_x64(finger_x64):
    # The spinner at rest is held by its hinge's frictionloss (sticking). Central
    # differences of the MJX step itself (and C MuJoCo's mjd_transitionFD) give
    # d(omega')/d(omega) = 0.142; jacfwd through MJX's solver gives -6.625 (it
    # differentiates no solver iteration: the warm start is the solution), an
    # unstable linear model whose product over 75 steps (10^61.6) overflows iLQG's
    # float32 Riccati recursion (python -m into_jax_benchmarks.linearization --task
    # finger_spinner --x64). Strict: when MJX's derivative is fixed this passes.
    task, x, u = finger_x64["task"], finger_x64["x"], finger_x64["u"]
    with jax.enable_x64(True):
        A, _ = fast_jit(lambda x, u: derivatives.step_jacobians(task, x, u, "jacfwd"))(x, u)
    np.testing.assert_allclose(np.asarray(A)[:, 5], finger_x64["column"], rtol=1e-5, atol=1e-7)


@pytest.mark.slow  # one ilqg.solve on the finger (float32): a compile of ~40 s on the CPU
def test_ilqg_backward_pass_at_the_finger_start_succeeds_at_the_first_mu():
    # With jacfwd through MJX's solver every backward pass here failed (mu ended at
    # 2.7e15, after all 14 retries). With the implicit linearisation (the default)
    # the first succeeds: mu_max = mu_init allows that one try and no retry, so
    # backward_pass_ok is its outcome. (From x0 with U = 0 the finger is out of
    # contact, the plan cannot move the spinner, nothing is predicted, no step is
    # accepted, and mu rises once.)
    from into_jax.tasks import finger_spinner

    task = finger_spinner.make()
    mu_init = ilqg.ILQGParams().mu_init
    params = ilqg.make_params(mu_max=mu_init)
    assert params.derivatives == "implicit"
    U = jnp.zeros((task.horizon, task.nu))
    result = fast_jit(lambda x, U: ilqg.solve(task, x, U, params))(task.x0, U)
    assert bool(result.backward_pass_ok)
    assert not bool(result.nonfinite)
    assert float(result.mu) <= mu_init * params.mu_factor * (1 + 1e-6)
    assert bool(jnp.all(jnp.isfinite(result.U)))
    assert bool(jnp.all(jnp.isfinite(result.K)))
