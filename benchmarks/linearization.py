"""Why iLQG's backward pass can fail on a task: the linearised dynamics along a rollout.

    python -m into_jax_benchmarks.linearization --task finger_spinner [--x64] [--methods ...]

Rolls the task out from ``x0`` with zero controls and linearises every step by each
of ``--methods`` (:func:`into_jax.derivatives.linearize`: ``implicit``, iLQG's
default; ``jacfwd`` through MJX's solver iterations; ``central`` differences of the
MJX step). Per method it prints, for the first time steps, the spectral radius of
``A_t`` (above 1: the linear model is unstable there) and the largest entry of
``A_t`` with its (row, column); over the horizon, the largest radius, the product of
the radii, and the largest difference from the central differences' ``A_t, B_t``;
and whether iLQG's Riccati recursion (:func:`into_jax.lqr.backward_pass` at ``mu =
mu_init``) stays finite in float32 and, with ``--x64``, in float64 on the same
derivatives. A product of unstable ``A_t`` over the horizon grows the value Hessian
as ``rho^(2T)``: float32 overflows (3.4e38) where float64 (1.8e308) does not.
Central differences use the relative step ``--fd-eps`` (``1e-6`` suits float64; iLQG's
``fd_eps`` default, ``1e-3``, suits float32).

    python -m into_jax_benchmarks.linearization --task finger_spinner --mpc-step into \
        --methods implicit,jacfwd,central --repeats 20 --rounds 3

times instead one MPC step of that controller (its paper settings, float32, XLA options
of :func:`into_jax.compiler_options`) with iLQG's ``derivatives`` set to each method:
all programs are compiled first, then each round runs ``--repeats`` steps of each in
turn from ``x0`` (the controller state carried), so that load drift hits them alike;
it prints the compile seconds and the median step per method, and each median over
the first method's.
"""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m into_jax_benchmarks.linearization", description=__doc__
    )
    p.add_argument("--task", default="finger_spinner")
    p.add_argument("--x64", action="store_true", help="float64 (and the recursion in both)")
    p.add_argument("--rows", type=int, default=5, help="time steps to print")
    p.add_argument(
        "--methods",
        default="implicit,jacfwd,central",
        help="comma-separated linearize methods (implicit, jacfwd, central)",
    )
    p.add_argument("--fd-eps", type=float, default=None, help="central differences' step")
    p.add_argument("--contact", type=int, default=0, help="compare at x0 and N contact states")
    p.add_argument("--mpc-step", default=None, help="time this controller's MPC step instead")
    p.add_argument("--repeats", type=int, default=20, help="--mpc-step: steps per round")
    p.add_argument("--rounds", type=int, default=3, help="--mpc-step: rounds")
    a = p.parse_args(argv)
    import jax

    if a.x64:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    from into_jax import derivatives, ilqg, lqr, tasks
    from into_jax.rollout import rollout

    methods = [m.strip() for m in a.methods.split(",") if m.strip()]
    bad = [m for m in methods if m not in derivatives.METHODS]
    if bad or not methods:
        p.error(f"--methods: each must be one of {derivatives.METHODS}, got {a.methods!r}")
    eps = a.fd_eps if a.fd_eps is not None else (1e-6 if a.x64 else 1e-3)
    if not eps > 0:
        p.error(f"--fd-eps: must be > 0, got {eps}")
    try:
        task = tasks.get(a.task)
    except (ValueError, TypeError) as err:
        p.error(str(err))
    if a.mpc_step is not None:
        if a.repeats < 1 or a.rounds < 1:
            p.error(f"--repeats, --rounds: must be >= 1, got {a.repeats}, {a.rounds}")
        return time_mpc_steps(task, a.mpc_step, methods, a.repeats, a.rounds)
    if a.contact:
        if a.contact < 0:
            p.error(f"--contact: must be >= 0, got {a.contact}")
        return compare_in_contact(task, methods, a.contact, eps, a.x64)
    dtype = jnp.float64 if a.x64 else jnp.float32
    x = jnp.asarray(task.x0, dtype)
    U = jnp.zeros((task.horizon, task.nu), dtype)
    traj = jax.jit(lambda U: rollout(task, x, U))(U)
    cd = jax.jit(lambda X, U: derivatives.quadratize(task, X, U))(traj.X, U)
    lins = {
        m: jax.jit(lambda X, U, m=m: derivatives.linearize(task, X, U, m, eps))(traj.X, U)
        for m in dict.fromkeys(methods + ["central"])
    }
    A_fd, B_fd = (np.asarray(v, np.float64) for v in (lins["central"].A, lins["central"].B))
    mu = ilqg.make_params().mu_init
    lo, hi = task.u_lower - U, task.u_upper - U
    kinds = [jnp.float32] + ([jnp.float64] if a.x64 else [])
    print(f"{a.task}: T = {task.horizon}, zero controls from x0 = {np.asarray(task.x0)}")
    print(f"({jnp.dtype(dtype).name}; central differences with relative step {eps:g})")
    for method in methods:
        lin = lins[method]
        A = np.asarray(lin.A, np.float64)
        radius = np.abs(np.linalg.eigvals(A)).max(axis=1)
        print(f"\n{method}:")
        print("| t | spectral radius of A_t | largest |A_t| entry (row, col) |")
        print("| --- | --- | --- |")
        for t in range(min(a.rows, len(A))):
            i, j = np.unravel_index(np.abs(A[t]).argmax(), A[t].shape)
            print(f"| {t} | {radius[t]:.4g} | {A[t, i, j]:.4g} ({i}, {j}) |")
        print(f"largest spectral radius over the horizon: {radius.max():.4g}")
        print(f"product of the radii over the horizon: 10^{np.log10(radius).sum():.1f}")
        dA = np.abs(A - A_fd).max()
        dB = np.abs(np.asarray(lin.B, np.float64) - B_fd).max()
        print(f"largest |A_t - A_t(central)| {dA:.3g}, |B_t - B_t(central)| {dB:.3g}")
        for kind in kinds:

            def cast(v, kind=kind):
                return v.astype(kind) if jnp.issubdtype(v.dtype, jnp.floating) else v

            bp = jax.jit(lqr.backward_pass)(
                cast(lin.A),
                cast(lin.B),
                jax.tree.map(cast, cd),
                jnp.asarray(mu, kind),
                cast(lo),
                cast(hi),
            )
            name = jnp.dtype(kind).name
            print(f"backward pass in {name} at mu = {mu:g}: ok = {bool(bp.success)}")
    return 0


def contact_states(task, n: int, seed: int = 0, episodes: int = 200, steps: int = 300):
    """Up to ``n`` ``(x, u, dist)`` of C MuJoCo from ``x0`` under random held controls
    where some contact penetrates by more than 1 mm (one state per episode at most)."""
    import mujoco
    import numpy as np

    m = task.mj_model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(task.u_lower), task.u_lower, -1.0)
    hi = np.where(np.isfinite(task.u_upper), task.u_upper, 1.0)
    x0 = np.asarray(task.x0, np.float64)
    found = []
    for _ in range(episodes):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = x0[: m.nq], x0[m.nq : m.nq + m.nv]
        for t in range(steps):
            if t % 10 == 0:
                d.ctrl[:] = rng.uniform(lo, hi)
            mujoco.mj_step(m, d)
            dist = d.contact.dist[: d.ncon]
            # Past the first steps of contact, and not always the first state found.
            if dist.size and dist.min() < -1e-3 and rng.uniform() < 0.05:
                found.append((np.concatenate([d.qpos, d.qvel]), d.ctrl.copy(), dist.min()))
                break
        if len(found) == n:
            break
    return found


def compare_in_contact(task, methods: list[str], n: int, eps: float, x64: bool) -> int:
    """Prints each method's largest difference from central differences and from
    ``implicit`` at ``x0`` and at ``n`` contact states."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from into_jax import derivatives

    dtype = jnp.float64 if x64 else jnp.float32
    points = [(np.asarray(task.x0, np.float64), np.zeros(task.nu), None)]
    points += contact_states(task, n)
    X = jnp.asarray(np.stack([p[0] for p in points] + [points[0][0]]), dtype)
    U = jnp.asarray(np.stack([p[1] for p in points]), dtype)
    names = list(dict.fromkeys(methods + ["central", "implicit"]))
    lins = {
        m: jax.tree.map(
            np.asarray, jax.jit(lambda X, U, m=m: derivatives.linearize(task, X, U, m, eps))(X, U)
        )
        for m in names
    }
    print(
        f"{task.name}: x0 and {len(points) - 1} contact states ({jnp.dtype(dtype).name}, "
        f"central differences with relative step {eps:g})"
    )
    print("| state | deepest contact (m) | method | max dA, dB vs central | vs implicit |")
    print("| --- | --- | --- | --- | --- |")
    for t, (_, _, dist) in enumerate(points):
        where = "x0" if dist is None else f"{dist:.4f}"
        for m in methods:
            A, B = lins[m].A[t], lins[m].B[t]
            row = []
            for ref in ("central", "implicit"):
                dA = np.abs(A - lins[ref].A[t]).max()
                dB = np.abs(B - lins[ref].B[t]).max()
                row.append(f"{dA:.3g}, {dB:.3g}")
            print(f"| {t} | {where} | {m} | {row[0]} | {row[1]} |")
    return 0


def time_mpc_steps(task, method: str, derivatives: list[str], repeats: int, rounds: int) -> int:
    """Prints the compile time and median MPC step of ``method`` per iLQG ``derivatives``."""
    import statistics
    import time

    import jax

    import into_jax

    programs = {}
    for d in derivatives:
        ctrl = into_jax.make_controller(method, task, derivatives=d)
        step = into_jax.make_mpc_step(task, ctrl, compiler_options=into_jax.compiler_options())
        state, x, key = ctrl.init(), task.x0, jax.random.PRNGKey(0)
        t0 = time.perf_counter()
        compiled = step.lower(state, x, key).compile()
        compile_s = time.perf_counter() - t0
        jax.block_until_ready(compiled(state, x, key))
        programs[d] = dict(step=compiled, state=state, x=x, compile_s=compile_s, times=[])
        print(f"{method}[derivatives={d}]: compiled in {compile_s:.1f} s", flush=True)
    for r in range(rounds):
        for prog in programs.values():
            for i in range(repeats):
                t0 = time.perf_counter()
                _, prog["state"], _, prog["x"] = prog["step"](
                    prog["state"], prog["x"], jax.random.PRNGKey(r * repeats + i)
                )
                jax.block_until_ready(prog["x"])
                prog["times"].append(time.perf_counter() - t0)
    base = statistics.median(programs[derivatives[0]]["times"])
    print(f"\n{task.name}, {method} MPC step, {rounds} rounds x {repeats} steps, medians:")
    print("| derivatives | compile (s) | median step (ms) | / first |\n| --- | --- | --- | --- |")
    for d, prog in programs.items():
        med = statistics.median(prog["times"])
        print(f"| {d} | {prog['compile_s']:.1f} | {1e3 * med:.2f} | {med / base:.2f}x |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
