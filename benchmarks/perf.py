"""Timing of the physics floor and of one control step of each method.

    python -m benchmarks.perf --tasks cartpole --out perf.json

* floor: a ``vmap``ped ``lax.scan`` of the bare control step over ``K x T``;
* jacfwd floor: ``vmap`` over ``T`` of ``jax.jacfwd`` of the control step;
* per method: the jitted MPC step (controller + plant), at the task's defaults.

Every figure is the median of ``--repeats`` calls after one warm-up call, timed
with ``block_until_ready``; compile time is ``lower().compile()`` wall time.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import jax
import jax.numpy as jnp


def _time(fn, *args, repeats):
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return compile_s, statistics.median(times)


def floor_rollout(task, K, T, repeats):
    from into_jax.rollout import rollout_batch

    U = 0.1 * jax.random.normal(jax.random.PRNGKey(0), (K, T, task.nu))
    return _time(lambda U: rollout_batch(task, task.x0, U).inference_cost, U, repeats=repeats)


def floor_bare_steps(task, K, T, repeats):
    """The bare physics: ``vmap`` over K of a scan of ``task.step`` (no costs)."""
    U = 0.1 * jax.random.normal(jax.random.PRNGKey(0), (K, T, task.nu))

    def run(U):
        def one(Uk):
            return jax.lax.scan(lambda x, u: (task.step(x, u), None), task.x0, Uk)[0]

        return jax.vmap(one)(U)

    return _time(run, U, repeats=repeats)


def floor_jacfwd(task, T, repeats):
    from into_jax import derivatives

    X = jnp.tile(task.x0, (T + 1, 1))
    U = jnp.zeros((T, task.nu))
    return _time(lambda X, U: derivatives.linearize(task, X, U).A, X, U, repeats=repeats)


def ilqg_pieces(task, repeats):
    """Compile and run time of each piece of one iLQG iteration at T = horizon."""
    from into_jax import derivatives, ilqg, lqr
    from into_jax.rollout import rollout

    T = task.horizon
    U = jnp.zeros((T, task.nu))
    X = rollout(task, task.x0, U).X
    lin = derivatives.linearize(task, X, U)
    cd = derivatives.quadratize(task, X, U)
    lo, hi = task.u_lower - U, task.u_upper - U
    params = ilqg.make_params(iterations=1)
    pieces = {
        "rollout": (lambda U: rollout(task, task.x0, U).smooth_cost, (U,)),
        "linearize (vmap over T of jacfwd)": (
            lambda X, U: derivatives.linearize(task, X, U).A,
            (X, U),
        ),
        "quadratize": (lambda X, U: derivatives.quadratize(task, X, U).lxx, (X, U)),
        "backward pass": (lambda: lqr.backward_pass(lin.A, lin.B, cd, 1e-6, lo, hi).k, ()),
        "ilqg.solve, 1 iteration": (lambda U: ilqg.solve(task, task.x0, U, params).U, (U,)),
    }
    return {name: _time(fn, *args, repeats=repeats) for name, (fn, args) in pieces.items()}


def method_step(task, method, repeats):
    import into_jax

    ctrl = into_jax.make_controller(method, task)
    step = into_jax.make_mpc_step(task, ctrl)
    state, x, key = ctrl.init(), task.x0, jax.random.PRNGKey(0)
    t0 = time.perf_counter()
    step.lower(state, x, key).compile()
    compile_s = time.perf_counter() - t0
    out = step(state, x, key)
    jax.block_until_ready(out)
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        u, state, _, x = step(state, x, jax.random.PRNGKey(i))
        jax.block_until_ready(x)
        times.append(time.perf_counter() - t0)
    return compile_s, statistics.median(times)


def main(argv=None):
    import tasks

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default="cartpole")
    p.add_argument("--methods", default="into,mppi,naive,ilqg", help="'' for none")
    p.add_argument("--K", default="1,8,64,512,4096", help="sample counts of the floor")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--out", default=None)
    p.add_argument("--pieces", action="store_true", help="also time the iLQG pieces")
    a = p.parse_args(argv)
    import mujoco

    rows = []
    meta = dict(
        jax=jax.__version__,
        mujoco=mujoco.__version__,
        device=str(jax.devices()[0]),
        platform=platform.platform(),
        python=platform.python_version(),
    )
    print(json.dumps(meta))
    for name in a.tasks.split(","):
        task = tasks.get(name)
        T = task.horizon
        for K in [int(k) for k in a.K.split(",")]:
            c, t = floor_bare_steps(task, K, T, a.repeats)
            rows.append(
                dict(task=name, what="floor: bare steps", K=K, T=T, compile_s=c, median_s=t)
            )
            print(rows[-1], flush=True)
            c, t = floor_rollout(task, K, T, a.repeats)
            rows.append(dict(task=name, what="rollout + costs", K=K, T=T, compile_s=c, median_s=t))
            print(rows[-1], flush=True)
        if a.pieces:
            for what, (c, t) in ilqg_pieces(task, a.repeats).items():
                rows.append(dict(task=name, what=what, K=1, T=T, compile_s=c, median_s=t))
                print(rows[-1], flush=True)
        c, t = floor_jacfwd(task, T, a.repeats)
        rows.append(dict(task=name, what="jacfwd over T", K=1, T=T, compile_s=c, median_s=t))
        print(rows[-1], flush=True)
        for m in [m for m in a.methods.split(",") if m]:
            c, t = method_step(task, m, a.repeats)
            K = task.defaults.get(m, {}).get("num_samples", 0)
            rows.append(dict(task=name, what=f"mpc step: {m}", K=K, T=T, compile_s=c, median_s=t))
            print(rows[-1], flush=True)
    print("\n| task | what | K | T | compile (s) | median (ms) |\n|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['task']} | {r['what']} | {r['K']} | {r['T']} | {r['compile_s']:.1f} | "
            f"{1e3 * r['median_s']:.3f} |"
        )
    if a.out:
        with open(a.out, "w") as f:
            json.dump(dict(meta=meta, rows=rows), f, indent=1)


if __name__ == "__main__":
    main()
