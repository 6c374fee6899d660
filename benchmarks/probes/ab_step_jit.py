"""Tracing and compile time of one MPC step with the task's cached ``jax.jit`` of the
physics step (:meth:`into_jax.task.Task.step_with_data`) against tracing MJX at every
call site.

Each setting runs in a process of its own with the persistent compilation cache off,
so every compile is cold; the order alternates over ``--rounds``. The control the two
programs return at ``x0`` is printed too: it must be the same.

    python -m into_jax_benchmarks.probes.ab_step_jit --task cartpole --method into --rounds 2 \\
        --out benchmarks/results/probes/ab_step_jit_cpu_cartpole.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _one(task_name: str, method: str, step_jit: bool) -> dict:
    import jax
    import numpy as np

    import into_jax
    from into_jax import tasks

    task = tasks.get(task_name)
    if not step_jit:
        task._jitted_step = task._physics_step  # trace MJX at every call site
    ctrl = into_jax.make_controller(method, task)
    step = into_jax.make_mpc_step(task, ctrl)
    state, x, key = ctrl.init(), task.x0, jax.random.PRNGKey(0)
    t0 = time.perf_counter()
    lowered = step.lower(state, x, key)
    trace_s = time.perf_counter() - t0
    compiled = lowered.compile()
    compile_s = time.perf_counter() - t0
    u = np.asarray(compiled(state, x, key)[0]).tolist()
    return dict(trace_s=trace_s, compile_s=compile_s, u=u, device=str(jax.devices()[0]))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m into_jax_benchmarks.probes.ab_step_jit", description=__doc__
    )
    p.add_argument("--task", default="cartpole")
    p.add_argument("--method", default="into")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--out", help="JSON of every run and the medians")
    p.add_argument("--inner", choices=("on", "off"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.inner:
        print(json.dumps(_one(args.task, args.method, args.inner == "on")))
        return 0
    if args.rounds < 1:
        p.error("--rounds must be >= 1")
    env = {**os.environ, "JAX_ENABLE_COMPILATION_CACHE": "false"}
    runs: dict[str, list[dict]] = {"on": [], "off": []}
    for r in range(args.rounds):
        for setting in ("on", "off") if r % 2 == 0 else ("off", "on"):
            cmd = [
                sys.executable,
                "-m",
                "into_jax_benchmarks.probes.ab_step_jit",
                "--task",
                args.task,
            ]
            cmd += ["--method", args.method, "--inner", setting]
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            row = json.loads(out.stdout.strip().splitlines()[-1])
            runs[setting].append(row)
            print(
                f"step jit {setting}: trace + lower {row['trace_s']:.1f} s, "
                f"compile (all) {row['compile_s']:.1f} s, u = {row['u']}",
                flush=True,
            )
    med = {
        s: {k: statistics.median(r[k] for r in rows) for k in ("trace_s", "compile_s")}
        for s, rows in runs.items()
    }
    for s in ("on", "off"):
        print(
            f"median, step jit {s}: trace {med[s]['trace_s']:.1f} s, "
            f"compile {med[s]['compile_s']:.1f} s"
        )
    print(
        f"on / off: trace {med['on']['trace_s'] / med['off']['trace_s']:.2f}, "
        f"compile {med['on']['compile_s'] / med['off']['compile_s']:.2f}"
    )
    if args.out:
        doc = dict(task=args.task, method=args.method, runs=runs, medians=med)
        Path(args.out).write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
