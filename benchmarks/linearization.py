"""Why iLQG's backward pass can fail on a task: the linearised dynamics along a rollout.

    python -m benchmarks.linearization --task finger_spinner [--x64] [--methods ...]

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
"""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.linearization", description=__doc__)
    p.add_argument("--task", default="finger_spinner")
    p.add_argument("--x64", action="store_true", help="float64 (and the recursion in both)")
    p.add_argument("--rows", type=int, default=5, help="time steps to print")
    p.add_argument(
        "--methods",
        default="implicit,jacfwd,central",
        help="comma-separated linearize methods (implicit, jacfwd, central)",
    )
    p.add_argument("--fd-eps", type=float, default=None, help="central differences' step")
    a = p.parse_args(argv)
    import jax

    if a.x64:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import tasks
    from into_jax import derivatives, ilqg, lqr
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


if __name__ == "__main__":
    raise SystemExit(main())
