"""Closed loops of one controller with and without ``reuse_nominal``: do they agree?

Runs ``--steps`` closed-loop steps of the method's controller (its default preset) from
the task's ``x0`` with the sampler keys of ``--seed``, once with iLQG's nominal taken
from the previous step's prediction and once with a rollout of its own, and prints how
many steps reused the prediction and the largest difference of the visited states and
applied controls (0 means bit for bit).

    python -m into_jax_benchmarks.probes.reuse_check --task cartpole --method into --steps 60
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

# The sampling methods that run iLQG, as sampler_controller's fixed arguments.
SAMPLER_METHODS = {"into": dict(use_ilqg=True), "naive": dict(k=0.0, sample_around="ilqg")}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m into_jax_benchmarks.probes.reuse_check", description=__doc__
    )
    p.add_argument("--task", default="cartpole")
    p.add_argument("--method", default="into", choices=("into", "naive", "ilqg"))
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="JSON of the figures")
    args = p.parse_args(argv)
    if args.steps < 2:
        p.error("--steps must be >= 2")

    import jax
    import jax.numpy as jnp
    import numpy as np

    import into_jax
    from into_jax import tasks
    from into_jax.mpc import nominal_reused

    into_jax.enable_compilation_cache()
    task = tasks.get(args.task)
    hp = into_jax.hyperparameters(args.method, task)
    out = {}
    for reuse in (False, True):
        if args.method == "ilqg":
            controller = into_jax.ilqg.ilqg(task, reuse_nominal=reuse, **hp)
        else:
            controller = into_jax.sampling.sampler_controller(
                task, **hp, **SAMPLER_METHODS[args.method], reuse_nominal=reuse
            )

        def loop(x0, key, c=controller):
            def body(carry, i):
                state, x = carry
                u, state, info = c.step(state, x, jax.random.fold_in(key, i))
                return (state, task.step(x, u)), (x, u, nominal_reused(info))

            return jax.lax.scan(body, (c.init(), x0), jnp.arange(args.steps))[1]

        out[reuse] = jax.jit(loop)(task.x0, jax.random.PRNGKey(args.seed))
    (X0, U0, _), (X1, U1, reused) = out[False], out[True]
    figures = dict(
        task=args.task,
        method=args.method,
        steps=args.steps,
        reused_steps=int(np.sum(np.asarray(reused))),
        max_abs_dX=float(jnp.max(jnp.abs(X0 - X1))),
        max_abs_dU=float(jnp.max(jnp.abs(U0 - U1))),
        jax=jax.__version__,
        device=str(jax.devices()[0]),
    )
    print(json.dumps(figures, indent=1))
    if args.out:
        Path(args.out).write_text(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
