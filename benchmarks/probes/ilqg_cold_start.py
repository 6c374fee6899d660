"""iLQG near an unstable equilibrium: where one iteration per control step fails and why.

An underactuated double pendulum (:data:`DOUBLE_PENDULUM_XML`, ours: two 0.5 m, 0.5 kg
capsule links, the shoulder driven by a motor limited to +-5 N m, the elbow passive,
dt 0.01 s) and the cartpole are started near upright and closed in a loop with iLQG and
InTO. Three modes:

* ``lqr``: the double pendulum linearised at upright (C MuJoCo's ``mjd_transitionFD``);
  the spectral radius of ``A - B K_0`` for the first gain of the finite-horizon LQR of
  horizon ``T`` and terminal weight ``f Q``: the closed loop of an exactly converged
  MPC. Above 1, no solver can balance it with that horizon and terminal cost.
* ``loop``: closed loops from several offsets (one program per controller, the offsets
  as its seeds): the largest angle, the final state, success; for iLQG with
  ``cold_iterations`` 1 (one iteration from the first, zero plan: the authors' and the
  solver's default) and 20 (the rule's: ``make_controller`` on a task without settings),
  with ``iterations=10`` at every step, for InTO with the two cold budgets, and
  (``--controllers "mppi 64"``, the double pendulum) MPPI.
* ``diag``: one closed loop, printing iLQG's per-step diagnostics (cost, accepted,
  ``mu``, converged, the backward pass, iterations).
* ``hlo``: a hash of the lowered MPC step of ``into`` and ``ilqg`` on the cartpole
  (source locations dropped): run it here and with ``PYTHONPATH`` on an earlier
  revision (``git archive REV into_jax tasks benchmarks into_jax_benchmarks``) to see
  whether a change alters the paper's tasks' programs.

Run from the repository root::

    python -m into_jax_benchmarks.probes.ilqg_cold_start lqr
    python -m into_jax_benchmarks.probes.ilqg_cold_start loop --system double_pendulum \\
        --horizon 75 --out loop_dp75.json
    python -m into_jax_benchmarks.probes.ilqg_cold_start loop --system cartpole --out loop_cp.json
    python -m into_jax_benchmarks.probes.ilqg_cold_start diag --horizon 50 --offset 0.05,0

The finding is in ``docs/FIDELITY.md``, "iLQG from a cold start".
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

DOUBLE_PENDULUM_XML = """
<mujoco model="double_pendulum">
  <option timestep="0.01">
    <flag contact="disable" constraint="disable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 1 0" damping="0.01"/>
    <geom type="capsule" size="0.02" contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <body name="upper" pos="0 0 1">
      <joint name="shoulder"/>
      <geom name="upper" fromto="0 0 0 0 0 0.5" mass="0.5"/>
      <body name="lower" pos="0 0 0.5">
        <joint name="elbow"/>
        <geom name="lower" fromto="0 0 0 0 0 0.5" mass="0.5"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder" joint="shoulder" gear="1" ctrllimited="true" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
"""
# The quadratic cost a user would write: angles 10, velocities 0.1, torque 0.01.
Q_DIAG = (10.0, 10.0, 0.1, 0.1)
R_DIAG = (0.01,)
ANGLE_TOL, SPEED_TOL = 0.05, 0.5  # success: both angles and both velocities within


def double_pendulum_task(horizon: int = 75, terminal_factor: float = 1.0, episode_steps=400):
    """The double pendulum balanced at upright (``x = 0``) through ``make_task``:
    ``l = x' Q x + u' R u``, ``l_T = f x' Q x``; success: ``|q| < 0.05`` rad and
    ``|qdot| < 0.5`` rad/s, held 50 steps. ``x0`` is upright (pass the offset as the
    episode's initial state)."""
    import jax.numpy as jnp

    import into_jax

    Q = jnp.diag(jnp.asarray(Q_DIAG))
    R = jnp.diag(jnp.asarray(R_DIAG))
    QT = float(terminal_factor) * Q

    def success(x):
        return jnp.all(jnp.abs(x[:2]) < ANGLE_TOL) & jnp.all(jnp.abs(x[2:]) < SPEED_TOL)

    return into_jax.make_task(
        DOUBLE_PENDULUM_XML,
        running_cost=lambda x, u: x @ Q.astype(x.dtype) @ x + u @ R.astype(u.dtype) @ u,
        terminal_cost=lambda x: x @ QT.astype(x.dtype) @ x,
        success=success,
        horizon=horizon,
        episode_steps=episode_steps,
        success_hold_steps=50,
        x0=jnp.zeros(4),
    )


def lqr_table(horizons=(25, 50, 75, 100, 150), factors=(1, 10, 100)) -> list[dict]:
    """Spectral radius of the converged finite-horizon MPC's closed loop at upright."""
    import mujoco

    m = mujoco.MjModel.from_xml_string(DOUBLE_PENDULUM_XML)
    d = mujoco.MjData(m)
    A, B = np.zeros((4, 4)), np.zeros((4, 1))
    mujoco.mjd_transitionFD(m, d, 1e-6, True, A, B, None, None)
    Q, R = np.diag(Q_DIAG), np.diag(R_DIAG)
    rows = []
    for T in horizons:
        for f in factors:
            P = f * Q
            for _ in range(T):  # Riccati recursion from the terminal weight back to t = 0
                K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
                P = Q + A.T @ P @ (A - B @ K)
            rho = float(np.abs(np.linalg.eigvals(A - B @ K)).max())
            rows.append(dict(horizon=T, terminal_factor=f, spectral_radius=rho))
    return rows


def _system(name: str, horizon: int, terminal_factor: float):
    """``(task, offsets [S, nx], steps)`` of a system near upright."""
    import jax.numpy as jnp

    from into_jax import tasks

    if name == "double_pendulum":
        task = double_pendulum_task(horizon, terminal_factor)
        offsets = [
            (a, b, 0.0, 0.0)
            for a, b in [
                (0.05, 0),
                (0, 0.05),
                (0.1, 0),
                (0, 0.1),
                (0.2, 0),
                (0, 0.2),
                (0.3, 0),
                (0, 0.3),
            ]
        ]
        return task, jnp.asarray(offsets, jnp.float32), 400
    task = tasks.get("cartpole", episode_steps=300)
    offsets = [
        (x, th, 0.0, 0.0)
        for x, th in [(0, 0.1), (0.3, -0.1), (0, 0.3), (0.3, -0.3), (0, 0.5), (0.3, -0.5)]
    ]
    return task, jnp.asarray(offsets, jnp.float32), 300


def _controllers(name: str, task) -> dict:
    import into_jax

    ilqg = lambda **kw: into_jax.make_controller("ilqg", task, **kw)  # noqa: E731
    if name == "cartpole":  # the paper's InTO settings (its row), both cold budgets
        into = lambda **kw: into_jax.make_controller("into", task, **kw)  # noqa: E731
    else:
        into = lambda **kw: into_jax.make_controller(  # noqa: E731
            "into", task, num_samples=8, lambda_=1.0, beta=0.1, noise_sigma=0.5, **kw
        )
    return {
        "ilqg cold 1": lambda: ilqg(cold_iterations=1),
        "ilqg cold 20": lambda: ilqg(cold_iterations=20),
        "ilqg 10 per step": lambda: ilqg(iterations=10, cold_iterations=20),
        "into cold 1": lambda: into(cold_iterations=1),
        "into cold 20": lambda: into(cold_iterations=20),
        # Sampling alone, as a user would set it (the double pendulum only).
        "mppi 64": lambda: into_jax.make_controller(
            "mppi", task, num_samples=64, lambda_=1.0, noise_sigma=1.0
        ),
    }


def closed_loops(name: str, horizon: int, terminal_factor: float, which=None) -> list[dict]:
    import jax

    import into_jax
    from into_jax.compiler import compiler_options

    task, offsets, steps = _system(name, horizon, terminal_factor)
    angles = [0, 1] if name == "double_pendulum" else [1]
    rows = []
    for label, build in _controllers(name, task).items():
        if (which and label not in which) or (label == "mppi 64" and name == "cartpole"):
            continue
        ctrl = build()
        keys = jax.random.split(jax.random.PRNGKey(0), offsets.shape[0])
        t0 = time.perf_counter()
        run = jax.jit(
            lambda x0s, keys, ctrl=ctrl: into_jax.run_episodes(task, ctrl, x0s, keys, steps),
            compiler_options=compiler_options(),
        )
        res = jax.block_until_ready(run(offsets, keys))
        X = np.asarray(res.X)
        for i, x0 in enumerate(np.asarray(offsets)):
            rows.append(
                dict(
                    system=name,
                    horizon=task.horizon,
                    controller=label,
                    x0=[round(float(v), 3) for v in x0],
                    success=bool(res.success[i]),
                    max_angle=float(np.abs(X[i][:, angles]).max()),
                    final_abs_state=float(np.abs(X[i][-1]).max()),
                    cost=float(res.total_cost[i]),
                )
            )
            r = rows[-1]
            print(
                f"{name} T {task.horizon} {label:17s} x0 {r['x0']}: success {r['success']!s:5} "
                f"max angle {r['max_angle']:.3f} final {r['final_abs_state']:.1e} "
                f"cost {r['cost']:.4g}",
                flush=True,
            )
        print(f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    return rows


def diagnostics(horizon: int, terminal_factor: float, offset, cold_iterations: int, steps: int):
    """Per-step iLQG diagnostics of one closed loop of the double pendulum."""
    import jax
    import jax.numpy as jnp

    import into_jax

    task = double_pendulum_task(horizon, terminal_factor)
    ctrl = into_jax.make_controller("ilqg", task, cold_iterations=cold_iterations)

    @jax.jit
    def step(state, x):
        u, state, info = ctrl.step(state, x, jax.random.PRNGKey(0))
        return u, state, info, task.step(x, u)

    state, x = ctrl.init(), jnp.asarray([*offset, 0.0, 0.0][:4], jnp.float32)
    for t in range(steps):
        u, state, info, x_next = step(state, x)
        print(
            f"{t:3d} x {np.asarray(x).round(3)} u {float(u[0]):+.3f} cost {float(info.cost):.4g} "
            f"accepted {bool(info.accepted)} mu {float(info.mu):.2g} converged "
            f"{bool(info.converged)} bp_ok {bool(info.backward_pass_ok)} "
            f"iterations {int(info.iterations)}",
            flush=True,
        )
        x = x_next


def program_hashes() -> dict[str, str]:
    """sha256 (16 hex digits) of the lowered cartpole MPC step of ``into`` and ``ilqg``."""
    import hashlib
    import re

    import jax

    import into_jax
    from into_jax import tasks

    task = tasks.get("cartpole")
    out = {}
    for method in ("into", "ilqg"):
        ctrl = into_jax.make_controller(method, task)
        step = into_jax.make_mpc_step(task, ctrl)
        text = jax.jit(step).lower(ctrl.init(), task.x0, jax.random.PRNGKey(0)).as_text()
        text = re.sub(r"#loc\d* = .*\n", "", re.sub(r"loc\(.*?\)", "", text))
        out[method] = hashlib.sha256(text.encode()).hexdigest()[:16]
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("mode", choices=("lqr", "loop", "diag", "hlo"))
    p.add_argument("--system", choices=("double_pendulum", "cartpole"), default="double_pendulum")
    p.add_argument("--horizon", type=int, default=75)
    p.add_argument("--terminal-factor", type=float, default=1.0)
    p.add_argument("--controllers", help="comma-separated labels of the loop mode (default all)")
    p.add_argument("--offset", default="0.05,0", help="diag: the two angles (rad)")
    p.add_argument("--cold-iterations", type=int, default=1, help="diag: iLQG's cold budget")
    p.add_argument("--steps", type=int, default=60, help="diag: control steps")
    p.add_argument("--out", help="write the rows as JSON here")
    args = p.parse_args(argv)
    if args.mode == "lqr":
        rows = lqr_table()
        for r in rows:
            print(
                f"T {r['horizon']:3d}  Q_T = {r['terminal_factor']:3g} Q: spectral radius "
                f"{r['spectral_radius']:.4f}"
            )
    elif args.mode == "hlo":
        rows = [program_hashes()]
        print(rows[0])
    elif args.mode == "loop":
        which = args.controllers.split(",") if args.controllers else None
        rows = closed_loops(args.system, args.horizon, args.terminal_factor, which)
    else:
        offset = [float(v) for v in args.offset.split(",")]
        diagnostics(args.horizon, args.terminal_factor, offset, args.cold_iterations, args.steps)
        rows = []
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
