"""Do iLQG and InTO make contact on the contact tasks? Short closed-loop episodes.

    python -m into_jax_benchmarks.probes.contact_report --steps 60 --seeds 1 --out report.json

For each contact task and method: run the seed-batched episode (the same program as
``into-bench run``, so a warm compilation cache is reused), then replay the executed
states in C MuJoCo (``mj_forward``) and read the contact list: the smallest distance
between the task's two geom sets at each step, "contact" when below the task's
``CONTACT_TOL``. Reports whether and when contact was first made, the cost after N
steps, and the planning time per step (batch wall time / steps).
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

GEOMS = {
    "finger_spinner": ("FINGER_GEOMS", "OBJECT_GEOMS"),
    "push_object": ("ARM_GEOMS", "OBJECT_GEOMS"),
    "obstacle_avoidance": ("ARM_GEOMS", "OBSTACLE_GEOMS"),
}


def min_distances(task, X: np.ndarray, names_a, names_b) -> np.ndarray:
    """Per state, the smallest C-MuJoCo contact distance between the two geom sets."""
    from into_jax.task import geom_ids

    m = task.mj_model
    a, b = set(geom_ids(m, names_a).tolist()), set(geom_ids(m, names_b).tolist())
    d = mujoco.MjData(m)
    nq, nv = m.nq, m.nv
    out = np.full(len(X), np.inf)
    for i, x in enumerate(X):
        d.qpos[:], d.qvel[:] = x[:nq], x[nq : nq + nv]
        mujoco.mj_forward(m, d)
        for j in range(d.ncon):
            c = d.contact[j]
            g1, g2 = int(c.geom1), int(c.geom2)
            if (g1 in a and g2 in b) or (g1 in b and g2 in a):
                out[i] = min(out[i], float(c.dist))
    return out


def _episodes(task, controller, num_steps):
    """The seed-batched episode program, built as ``into-bench run`` builds it."""
    from into_jax import mpc
    from into_jax.compiler import compiler_options

    return jax.jit(
        lambda x0s, keys: mpc.run_episodes(task, controller, x0s, keys, num_steps),
        compiler_options=compiler_options(),
    )


def main(argv=None):
    import into_jax
    from into_jax import tasks

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default=",".join(GEOMS))
    p.add_argument("--methods", default="ilqg,into")
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--out")
    a = p.parse_args(argv)
    cache = into_jax.enable_compilation_cache()
    print(f"JAX compilation cache: {cache} (set INTO_JAX_CACHE_DIR to move it)", file=sys.stderr)
    rows = []
    for name in a.tasks.split(","):
        task = tasks.get(name, episode_steps=a.steps)
        mod = importlib.import_module(f"tasks.{name}")
        ga, gb = (getattr(mod, g) for g in GEOMS[name])
        x0s, keys = into_jax.seed_inputs(task, list(range(a.seeds)))
        for method in a.methods.split(","):
            ctrl = into_jax.make_controller(method, task)
            fn = _episodes(task, ctrl, a.steps)
            t0 = time.perf_counter()
            compiled = fn.lower(x0s, keys).compile()
            compile_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            r = jax.block_until_ready(compiled(x0s, keys))
            wall = time.perf_counter() - t0
            for s in range(a.seeds):
                steps = int(r.steps[s])
                dist = min_distances(task, np.asarray(r.X[s, : steps + 1]), ga, gb)
                touching = np.nonzero(dist < mod.CONTACT_TOL)[0]
                rows.append(
                    dict(
                        task=name,
                        method=method,
                        seed=s,
                        steps=steps,
                        cost=float(r.total_cost[s]),
                        contact_steps=int(len(touching)),
                        first_contact_step=int(touching[0]) if len(touching) else None,
                        min_distance=float(np.min(dist)),
                        guard_steps=int(r.guard_steps[s]),
                        step_time_s=wall / max(int(jnp.max(r.steps)), 1),
                        compile_s=compile_s,
                    )
                )
                print(rows[-1], flush=True)
    print(
        "\n| task | method | seed | steps | cost | steps in contact | first contact | "
        "min dist (m) | s/step |\n|---|---|---|---|---|---|---|---|---|"
    )
    for w in rows:
        print(
            f"| {w['task']} | {w['method']} | {w['seed']} | {w['steps']} | {w['cost']:.3e} | "
            f"{w['contact_steps']} | {w['first_contact_step']} | {w['min_distance']:.3f} | "
            f"{w['step_time_s']:.3f} |"
        )
    if a.out:
        with open(a.out, "w") as f:
            json.dump(
                dict(jax=jax.__version__, device=str(jax.devices()[0]), rows=rows), f, indent=1
            )


if __name__ == "__main__":
    main()
