"""Why iLQG's backward pass can fail on a task: the linearised dynamics along a rollout.

    python -m benchmarks.linearization --task finger_spinner [--x64]

Rolls the task out from ``x0`` with zero controls, linearises every step with
``jax.jacfwd`` (:func:`into_jax.derivatives.linearize`) and prints, per time step, the
spectral radius of ``A_t`` (above 1: the linear model is unstable there), the largest
entry of ``A_t`` with its (row, column), and whether iLQG's Riccati recursion
(:func:`into_jax.lqr.backward_pass` at ``mu = mu_init``) stays finite in float32 and,
with ``--x64``, in float64 on the same derivatives. A product of unstable ``A_t`` over
the horizon grows the value Hessian as ``rho^(2T)``: float32 overflows (3.4e38) where
float64 (1.8e308) does not.
"""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.linearization", description=__doc__)
    p.add_argument("--task", default="finger_spinner")
    p.add_argument("--x64", action="store_true", help="also run the recursion in float64")
    p.add_argument("--rows", type=int, default=5, help="time steps to print")
    a = p.parse_args(argv)
    import jax

    if a.x64:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import tasks
    from into_jax import derivatives, ilqg, lqr
    from into_jax.rollout import rollout

    try:
        task = tasks.get(a.task)
    except (ValueError, TypeError) as err:
        p.error(str(err))
    dtype = jnp.float64 if a.x64 else jnp.float32
    x = jnp.asarray(task.x0, dtype)
    U = jnp.zeros((task.horizon, task.nu), dtype)
    traj = jax.jit(lambda U: rollout(task, x, U))(U)
    lin = jax.jit(lambda X, U: derivatives.linearize(task, X, U))(traj.X, U)
    cd = jax.jit(lambda X, U: derivatives.quadratize(task, X, U))(traj.X, U)
    A = np.asarray(lin.A, np.float64)
    radius = np.abs(np.linalg.eigvals(A)).max(axis=1)
    print(f"{a.task}: T = {task.horizon}, zero controls from x0 = {np.asarray(task.x0)}")
    print("| t | spectral radius of A_t | largest |A_t| entry (row, col) |\n| --- | --- | --- |")
    for t in range(min(a.rows, len(A))):
        i, j = np.unravel_index(np.abs(A[t]).argmax(), A[t].shape)
        print(f"| {t} | {radius[t]:.4g} | {A[t, i, j]:.4g} ({i}, {j}) |")
    print(f"largest spectral radius over the horizon: {radius.max():.4g}")
    print(f"product of the radii over the horizon: 10^{np.log10(radius).sum():.1f}")
    mu = ilqg.make_params().mu_init
    lo, hi = task.u_lower - U, task.u_upper - U
    kinds = [jnp.float32] + ([jnp.float64] if a.x64 else [])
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
        print(f"backward pass in {jnp.dtype(kind).name} at mu = {mu:g}: ok = {bool(bp.success)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
