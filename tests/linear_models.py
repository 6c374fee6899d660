"""A point mass on two slide joints: with MuJoCo's semi-implicit Euler and no
gravity, damping or limits, its control step is exactly linear::

    v' = v + dt b u,   q' = q + dt v'      (b = gear / mass)

so ``A = [[I, dt I], [0, I]]`` and ``B = [[dt^2 b I], [dt b I]]``.
"""

import numpy as np

DT = 0.05
MASS = 2.0
GEAR = 3.0
B_GAIN = GEAR / MASS

POINT_MASS_XML = f"""
<mujoco model="point_mass">
  <option timestep="{DT}" integrator="Euler" gravity="0 0 0">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <body name="mass">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <geom type="sphere" size="0.05" mass="{MASS}" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" gear="{GEAR}" ctrllimited="false"/>
    <motor joint="y" gear="{GEAR}" ctrllimited="false"/>
  </actuator>
</mujoco>
"""


def analytic_AB():
    eye = np.eye(2)
    A = np.block([[eye, DT * eye], [np.zeros((2, 2)), eye]])
    B = np.vstack([DT**2 * B_GAIN * eye, DT * B_GAIN * eye])
    return A, B


def point_mass_goal_task(horizon: int, goal, episode_steps: int = 10):
    """The point mass as a Task: quadratic cost to ``goal`` ``[4]``, success within 1 cm."""
    import jax.numpy as jnp

    import into_jax

    goal = jnp.asarray(goal)
    return into_jax.make_task(
        POINT_MASS_XML,
        running_cost=lambda x, u: jnp.sum((x - goal) ** 2) + 0.1 * jnp.sum(u**2),
        terminal_cost=lambda x: 10 * jnp.sum((x - goal) ** 2),
        success=lambda x: jnp.linalg.norm(x - goal) < 1e-2,
        horizon=horizon,
        episode_steps=episode_steps,
        x0=jnp.zeros(4),
    )


def linear_problem(A, B, Q, R, Q_T, u_lower=None, u_upper=None):
    """``x' = A x + B u`` with the cost ``sum_t x'Qx + u'Ru + x_T' Q_T x_T`` as a plain
    :class:`into_jax.problem.Problem` (no MJCF); unbounded controls by default.

    The matrices are NumPy arrays, cast to the state's dtype inside the functions.
    """
    import jax.numpy as jnp

    from into_jax.problem import Problem

    nu = B.shape[1]
    lower = -np.inf * np.ones(nu) if u_lower is None else u_lower
    upper = np.inf * np.ones(nu) if u_upper is None else u_upper

    def cast(M, x):
        return jnp.asarray(M, x.dtype)

    return Problem(
        dynamics=lambda x, u: cast(A, x) @ x + cast(B, x) @ u,
        running_cost=lambda x, u: x @ cast(Q, x) @ x + u @ cast(R, u) @ u,
        terminal_cost=lambda x: x @ cast(Q_T, x) @ x,
        u_lower=lower,
        u_upper=upper,
    )


def riccati(A, B, Q, R, Q_T, T):
    """Finite-horizon discrete LQR (NumPy) of :func:`linear_problem`'s cost: the gains
    ``K_t [T, nu, nx]`` of ``u_t = K_t x_t``, and ``R + B' P_{t+1} B`` ``[T, nu, nu]``.

    ``P_T = Q_T``; ``K_t = -(R + B'P B)^-1 B'P A``; ``P_t = Q + A'P A + A'P B K_t``.
    """
    P, gains, curvature = Q_T, [], []
    for _ in range(T):
        S = R + B.T @ P @ B
        K = -np.linalg.solve(S, B.T @ P @ A)
        P = Q + A.T @ P @ A + A.T @ P @ B @ K
        gains.append(K)
        curvature.append(S)
    return np.array(gains[::-1]), np.array(curvature[::-1])


def lqr_plan(A, B, gains, x0):
    """The plan ``U [T, nu]`` and states ``X [T+1, nx]`` of ``u_t = K_t x_t`` from ``x0``."""
    x, U, X = x0, [], [x0]
    for K in gains:
        u = K @ x
        x = A @ x + B @ u
        U.append(u)
        X.append(x)
    return np.array(U), np.array(X)


def condensed_qp(A, B, Q, R, Q_T, x0, T):
    """:func:`linear_problem`'s cost as a QP in the stacked plan ``U [T nu]`` (NumPy):
    ``J(U) = 1/2 U'HU + f'U + c``, with ``X_t = Phi_t x0 + G_t U``. Returns ``(H, f)``."""
    nx, nu = B.shape
    Phi, G = [np.eye(nx)], [np.zeros((nx, T * nu))]
    for t in range(T):
        Phi.append(A @ Phi[-1])
        g = A @ G[-1]
        g[:, t * nu : (t + 1) * nu] += B
        G.append(g)
    H = 2 * np.kron(np.eye(T), R)
    f = np.zeros(T * nu)
    for t in range(T + 1):
        W = Q_T if t == T else Q
        H += 2 * G[t].T @ W @ G[t]
        f += 2 * G[t].T @ W @ Phi[t] @ x0
    return H, f
