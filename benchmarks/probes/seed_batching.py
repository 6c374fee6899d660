"""Closed-loop control steps of S seeds at once: per-step time and what grows with S.

One jitted program steps every seed's controller and plant (``vmap`` over seeds of the
MPC step); a Python loop runs ``--steps`` of them from the seeds' initial states (the
fresh seeds ``0..S-1``), timing each call after the first (``block_until_ready``). So
the figure is the warm MPC step in the steady state of an episode, at every batch
width in ``--seeds``. Per step and seed it records what a ``while_loop`` under ``vmap``
pays for with its slowest member: whether iLQG reused its predicted nominal (else a
rollout of the horizon), its backward passes (the ``mu`` retries), the accepted step
size, and the weights' largest entry.

Each program's compile starts in one of ``--compile-workers`` threads as soon as it is
lowered; the combinations run in order, every task and method at the first seed count
first, and ``--out`` is rewritten after each (a run stopped at a time limit keeps them).
``--profile DIR`` writes a :mod:`jax.profiler` trace of ``--profile-steps`` steps per
(task, method, S) under ``DIR``. Runs against an older tree too (``PYTHONPATH=REV``
before the checkout): fields that tree's info lacks are recorded as null.

    python -m into_jax_benchmarks.probes.seed_batching --tasks finger_spinner \\
        --methods 'into,mppi[num_samples=@into]' --seeds 1,20 --steps 100 --out sb.json
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import os
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np


def _label(spec: str) -> tuple[str, dict]:
    """``NAME[key=value,...]`` -> ``(NAME, overrides)``; values are JSON or bare words."""
    name, _, body = spec.partition("[")
    over = {}
    for item in filter(None, body.rstrip("]").split(",")):
        key, _, raw = item.partition("=")
        try:
            over[key] = json.loads(raw)
        except json.JSONDecodeError:
            over[key] = raw
    return name, over


def _controller(spec: str, task):
    import into_jax

    name, over = _label(spec)
    for key, value in list(over.items()):
        if isinstance(value, str) and value.startswith("@"):  # another method's value
            over[key] = into_jax.hyperparameters(value[1:], task)[key]
    return into_jax.make_controller(name, task, **over)


def _stats(info) -> dict:
    """Per-seed scalars of one step's info (NaN where the controller reports none)."""
    nan = jnp.full((), jnp.nan)
    inner = getattr(info, "ilqg", None)
    if inner is None and hasattr(info, "backward_pass_ok"):
        inner = info  # the iLQG controller's own info
    out = {
        "reused": getattr(inner, "nominal_reused", nan) if inner is not None else nan,
        "passes": getattr(inner, "backward_passes", nan) if inner is not None else nan,
        "alpha": getattr(inner, "alpha", nan) if inner is not None else nan,
        "accepted": getattr(inner, "accepted", nan) if inner is not None else nan,
        "max_weight": jnp.max(info.weights) if hasattr(info, "weights") else nan,
    }
    return {k: jnp.asarray(v, jnp.float32) for k, v in out.items()}


def _program(task, controller, seeds: int):
    import into_jax

    x0s, keys = into_jax.seed_inputs(task, np.arange(seeds))
    states = jax.vmap(lambda _: controller.init())(jnp.arange(seeds))

    def step(states, xs, keys):
        def one(state, x, key):
            key, sub = jax.random.split(key)
            u, state, info = controller.step(state, x, sub)
            return state, task.step(x, u), key, _stats(info)

        return jax.vmap(one)(states, xs, keys)

    return jax.jit(step), (states, x0s, keys)


def _summary(rows: list[dict], seeds: int) -> dict:
    """What the loop recorded: fractions over steps (and over seeds where said)."""
    arr = {k: np.stack([r[k] for r in rows]) for k in rows[0]}  # [steps, S]

    def frac(a):
        return None if np.all(np.isnan(a)) else float(np.nanmean(a))

    reused = arr["reused"]
    passes = arr["passes"]
    return {
        "reused_frac": frac(reused),
        "all_seeds_reused_frac": None
        if np.all(np.isnan(reused))
        else float(np.mean(np.all(reused > 0.5, axis=1))),
        "passes_mean": frac(passes),
        "passes_max_over_seeds_mean": None
        if np.all(np.isnan(passes))
        else float(np.mean(np.nanmax(passes, axis=1))),
        "steps_with_a_retry_frac": None
        if np.all(np.isnan(passes))
        else float(np.mean(np.nanmax(passes, axis=1) > 1)),
        "alpha_one_frac": frac((arr["alpha"] == 1.0).astype(float) + 0 * arr["alpha"]),
        "accepted_frac": frac(arr["accepted"]),
        "one_hot_frac": frac(
            (arr["max_weight"] >= 1 - 2**-22).astype(float) + 0 * arr["max_weight"]
        ),
        "seeds": seeds,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m into_jax_benchmarks.probes.seed_batching", description=__doc__
    )
    p.add_argument("--tasks", default="finger_spinner")
    p.add_argument("--methods", default="into")
    p.add_argument("--seeds", default="1,20")
    p.add_argument("--steps", type=int, default=100)
    p.add_argument(
        "--first-seeds-only",
        default="",
        help="methods run at the first of --seeds only (e.g. the sampler step to compare with)",
    )
    p.add_argument("--compile-workers", type=int, default=8)
    p.add_argument("--profile", default=None, help="folder for jax.profiler traces")
    p.add_argument("--profile-steps", type=int, default=5)
    p.add_argument(
        "--profile-only", default="", help="TASK:METHOD[,...]: profile only these (default all)"
    )
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)

    from into_jax import tasks
    from into_jax_benchmarks.spec import split_methods

    # In the order given: every task and method at the first seed count, then the next.
    combos = [
        (t, m, int(n))
        for n in args.seeds.split(",")
        for t in args.tasks.split(",")
        for m in split_methods(args.methods)
    ]
    first = int(args.seeds.split(",")[0])
    at = len(args.tasks.split(",")) * len(split_methods(args.methods))
    combos[at:at] = [  # the --first-seeds-only methods, after the first seed count's
        (t, m, first) for t in args.tasks.split(",") for m in split_methods(args.first_seeds_only)
    ]
    import jaxlib

    meta = {
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "device_kind": jax.devices()[0].device_kind,
        "platform": platform.platform(),
        "matmul_precision": os.environ.get("INTO_JAX_MATMUL_PRECISION"),
        "argv": argv,
    }
    built, inputs, futures = {}, {}, {}

    def compile_one(lowered):
        t0 = time.perf_counter()
        exe = lowered.compile()
        return exe, time.perf_counter() - t0

    # Each program's compile starts as soon as it is lowered (tracing is serial).
    pool = concurrent.futures.ThreadPoolExecutor(args.compile_workers)
    for key in combos:
        t, m, n = key
        task = built.setdefault(t, tasks.get(t))
        fn, inputs[key] = _program(task, _controller(m, task), n)
        t0 = time.perf_counter()
        lowered = fn.lower(*inputs[key])
        inputs[key] = (inputs[key], time.perf_counter() - t0)
        futures[key] = pool.submit(compile_one, lowered)
        print(f"lowered {t} {m} S={n} in {inputs[key][1]:.1f} s", flush=True)

    results = []
    only = [o for o in args.profile_only.split(",") if o]
    for key in combos:
        t, m, n = key
        exe, compile_s = futures[key].result()
        carry, trace_s = inputs[key]
        times, rows = [], []
        for i in range(args.steps):
            t0 = time.perf_counter()
            states, xs, keys, st = exe(*carry)
            jax.block_until_ready(states)
            if i > 0:
                times.append(time.perf_counter() - t0)
            else:  # from x0 with the zero plan: no prediction to reuse
                first_s = time.perf_counter() - t0
            carry = (states, xs, keys)
            rows.append({k: np.asarray(v) for k, v in st.items()})
        if args.profile and (not only or f"{t}:{m}" in only):
            folder = Path(args.profile) / f"{t}__{m}__S{n}".replace("[", "(").replace("]", ")")
            with jax.profiler.trace(str(folder)):
                for _ in range(args.profile_steps):
                    states, xs, keys, st = exe(*carry)
                    jax.block_until_ready(states)
                    carry = (states, xs, keys)
        med = statistics.median(times)
        row = {
            "task": t,
            "method": m,
            "seeds": n,
            "steps": args.steps,
            "median_step_s": med,
            "first_step_s": first_s,
            "p90_step_s": float(np.percentile(times, 90)),
            "episode_steps_per_s": n / med,
            "compile_s": compile_s,
            "trace_s": trace_s,
            **_summary(rows, n),
        }
        results.append(row)
        # Rewritten after every row, so a run stopped at its time limit keeps them.
        tmp = Path(args.out + ".tmp")
        tmp.write_text(json.dumps({"meta": meta, "rows": results}, indent=1))
        tmp.replace(args.out)
        print(
            f"{t:18s} {m:28s} S={n:4d} step {1e3 * med:8.2f} ms (first {1e3 * first_s:7.1f})"
            f" {n / med:9.1f} ep-steps/s  compile {compile_s:5.1f} s  "
            f"reused {row['reused_frac']}  all-reused {row['all_seeds_reused_frac']}  "
            f"passes {row['passes_mean']} (max over seeds {row['passes_max_over_seeds_mean']})",
            flush=True,
        )
    pool.shutdown(wait=False, cancel_futures=True)
    for r in results:  # the ratios of one run: each S against S = 1 of its (task, method)
        base = [b for b in results if b["task"] == r["task"] and b["method"] == r["method"]]
        one = min(base, key=lambda b: b["seeds"])
        if one is not r and math.isfinite(one["median_step_s"]):
            print(
                f"{r['task']} {r['method']}: S={r['seeds']} / S={one['seeds']} = "
                f"{r['median_step_s'] / one['median_step_s']:.2f}x"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
