"""Where an InTO program's compile goes, and what the alternatives cost (docs/PERF.md).

    python -m into_jax_benchmarks.probes.compile_probe pieces --task cartpole
    python -m into_jax_benchmarks.probes.compile_probe options --task cartpole
    python -m into_jax_benchmarks.probes.compile_probe rk4-unroll --task cartpole
    python -m into_jax_benchmarks.probes.compile_probe substep-scan --task cartpole
    python -m into_jax_benchmarks.probes.compile_probe mpc-step --task cartpole --rk4-stages rolled
    python -m into_jax_benchmarks.probes.compile_probe widths --task cartpole

* ``pieces``: tracing and XLA compile of pieces alone: one physics step, a K = 1 and a
  13-wide rollout, ``jacfwd`` of one step, ``linearize`` over the horizon.
* ``options``: the controller's step (recommended InTO) lowered once and compiled with
  each XLA option set; compile time, the median call time (all timed interleaved,
  5 rounds x 20 calls), and the size of the optimised HLO (lines, fusions).
* ``rk4-unroll``: the same step with the RK4 stages unrolled (``mjx.step``, MJX's own
  ``unroll=3``) and rolled (the task option ``rk4_stages="rolled"``), compiled in one
  process and timed interleaved (5 rounds x 20 calls), with each task's bare 3-sample
  rollout beside it.
* ``substep-scan``: the step with a one-trip ``lax.scan`` over the substep in
  ``control_step`` against the direct ``mjx.step`` (what ``control_step`` calls for one
  substep), compiled in one process and timed interleaved (5 rounds x 20 calls), with
  the 3-sample rollout beside it.
* ``mpc-step``: one cold compile of ``make_mpc_step`` with ``--rk4-stages``, tracing
  apart from XLA, and the median of 30 calls; one process per compile.
* ``widths``: bare rollouts of K = 1, 3 and 13 and the InTO controller step, timed
  interleaved: what a batch costs against its width.

The persistent compilation cache is off in every mode, so each compile is cold.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import time
from pathlib import Path

OPTIONS = (
    {},
    {"xla_llvm_disable_expensive_passes": True},
    {"xla_backend_optimization_level": 1},
    {"xla_cpu_parallel_codegen_split_count": 2},
    {"xla_cpu_use_fusion_emitters": False},  # into_jax.compiler_options() on the CPU
)


def _controller_step(task_name: str, **task_overrides):
    import jax

    import into_jax
    from into_jax import tasks

    task = tasks.get(task_name, **task_overrides)
    ctrl = into_jax.make_controller("into", task)
    return task, jax.jit(ctrl.step), (ctrl.init(), task.x0, jax.random.PRNGKey(0))


def _median_ms(fn, args, calls: int = 30) -> float:
    return _interleaved_ms({"": (fn, args)}, rounds=1, calls=calls)[""]


def _interleaved_ms(programs: dict, rounds: int = 5, calls: int = 20) -> dict[str, float]:
    """Median call time (ms) of each compiled ``programs[name] = (fn, args)``, timed
    interleaved: ``rounds`` times, each program in turn gets one untimed call and
    ``calls`` timed ones, so a drift of the machine's load hits all alike."""
    import statistics

    import jax

    times = {name: [] for name in programs}
    for _ in range(rounds):
        for name, (fn, args) in programs.items():
            jax.block_until_ready(fn(*args))
            for _ in range(calls):
                t0 = time.perf_counter()
                jax.block_until_ready(fn(*args))
                times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(t) * 1e3 for name, t in times.items()}


def _bare_rollout(task, K: int = 3, compiler_options=None):
    """The compiled bare ``K``-sample rollout of ``task`` (3: the InTO step's yardstick)
    and its arguments."""
    import jax
    import jax.numpy as jnp

    from into_jax import rollout

    U = jnp.zeros((K, task.horizon, task.nu))
    roll = jax.jit(
        lambda x, U: rollout.rollout_batch(task, x, U).X, compiler_options=compiler_options
    )
    return roll.lower(task.x0, U).compile(), (task.x0, U)


def widths(task_name: str) -> dict:
    """What a rollout batch costs against its width: bare rollouts of K = 1, 3 and 13
    (13: the parallel line search's 10 steps beside the paper's 3 samples) and the InTO
    controller step at ``x0``, all with the library's XLA options, timed interleaved."""
    import jax

    import into_jax
    from into_jax import tasks

    task = tasks.get(task_name)
    opts = into_jax.compiler_options()
    ctrl = into_jax.make_controller("into", task)
    args = (ctrl.init(), task.x0, jax.random.PRNGKey(0))
    programs = {"InTO step": (jax.jit(ctrl.step, compiler_options=opts), args)}
    for K in (1, 3, 13):
        programs[f"rollout K={K}"] = _bare_rollout(task, K, opts)
    med = _interleaved_ms(programs)
    return dict(compiler_options=opts, run_ms=med)


def _hlo_size(compiled) -> dict:
    text = compiled.as_text()
    return dict(hlo_lines=text.count("\n"), fusions=len(re.findall(r"\bfusion\b", text)))


def pieces(task_name: str) -> list[dict]:
    import jax
    import jax.numpy as jnp

    from into_jax import derivatives, rollout, tasks

    task = tasks.get(task_name)
    T, nx, nu = task.horizon, task.nx, task.nu
    X, U = jnp.zeros((T + 1, nx)) + task.x0, jnp.zeros((T, nu))
    rows = []
    for name, fn, args in (
        ("one physics step", task.step, (task.x0, U[0])),
        ("rollout, K = 1", lambda x, U: rollout.rollout(task, x, U), (task.x0, U)),
        (
            "rollout, K = 13",
            lambda x, U: rollout.rollout_batch(task, x, U),
            (task.x0, jnp.zeros((13, T, nu))),
        ),
        (
            "jacfwd of one step",
            lambda x, u: jax.jacfwd(task.step, argnums=(0, 1))(x, u),
            (task.x0, U[0]),
        ),
        ("linearize over T", lambda X, U: derivatives.linearize(task, X, U), (X, U)),
    ):
        t0 = time.perf_counter()
        lowered = jax.jit(fn).lower(*args)
        t1 = time.perf_counter()
        lowered.compile()
        rows.append(dict(piece=name, trace_s=t1 - t0, xla_s=time.perf_counter() - t1))
    return rows


def options(task_name: str) -> list[dict]:
    _, step, args = _controller_step(task_name)
    t0 = time.perf_counter()
    lowered = step.lower(*args)
    trace_s = time.perf_counter() - t0
    rows, programs = [], {}
    for i, opts in enumerate(OPTIONS):
        t0 = time.perf_counter()
        compiled = lowered.compile(opts) if opts else lowered.compile()
        xla_s = time.perf_counter() - t0
        programs[i] = (compiled, args)
        row = dict(options=opts, trace_s=trace_s, xla_s=xla_s)
        rows.append({**row, **_hlo_size(compiled), "u": float(compiled(*args)[0][0])})
    med = _interleaved_ms(programs)  # run times interleaved: load drifts hit all alike
    return [{**row, "run_ms": med[i]} for i, row in enumerate(rows)]


def rk4_unroll(task_name: str) -> dict:
    """The controller step with the RK4 stages unrolled (``mjx.step``, MJX's
    ``unroll=3``) and rolled (``dynamics.rolled_rk4_step``, the task option
    ``rk4_stages="rolled"``), compiled in one process and timed interleaved (5 rounds
    x 20 calls). Before that option existed this mode patched MJX's module."""
    programs, rows = {}, {}
    for stages in ("unrolled", "rolled"):
        task, step, args = _controller_step(task_name, rk4_stages=stages)
        t0 = time.perf_counter()
        lowered = step.lower(*args)
        t1 = time.perf_counter()
        compiled = lowered.compile()
        rows[stages] = dict(trace_s=t1 - t0, xla_s=time.perf_counter() - t1)
        programs[f"{stages} step"] = (compiled, args)
        programs[f"{stages} rollout"] = _bare_rollout(task)
    med = _interleaved_ms(programs)
    for n in rows:
        fn, args = programs[f"{n} step"]
        rows[n].update(
            run_ms=med[f"{n} step"], rollout_ms=med[f"{n} rollout"], u=float(fn(*args)[0][0])
        )
        rows[n]["step_over_rollout"] = rows[n]["run_ms"] / rows[n]["rollout_ms"]
    return dict(
        by_stages=rows,
        xla_rolled_over_unrolled=rows["rolled"]["xla_s"] / rows["unrolled"]["xla_s"],
        run_rolled_over_unrolled=rows["rolled"]["run_ms"] / rows["unrolled"]["run_ms"],
        rollout_rolled_over_unrolled=rows["rolled"]["rollout_ms"] / rows["unrolled"]["rollout_ms"],
    )


def mpc_step(task_name: str, rk4_stages: str) -> dict:
    """One cold compile of :func:`into_jax.make_mpc_step` (recommended InTO) with the
    task's ``rk4_stages``, tracing apart from XLA, and the median of 30 calls at ``x0``.
    One process per compile: run it once per setting, alternating."""
    import jax

    import into_jax
    from into_jax import tasks

    task = tasks.get(task_name, rk4_stages=rk4_stages)
    ctrl = into_jax.make_controller("into", task)
    args = (ctrl.init(), task.x0, jax.random.PRNGKey(0))
    t0 = time.perf_counter()
    lowered = jax.jit(into_jax.make_mpc_step(task, ctrl)).lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    return dict(
        rk4_stages=task.rk4_stages,
        trace_s=t1 - t0,
        xla_s=t2 - t1,
        all_s=t2 - t0,
        run_ms=_median_ms(compiled, args),
        u=float(compiled(*args)[0][0]),
    )


def substep_scan(task_name: str) -> dict:
    import jax
    from mujoco import mjx

    import into_jax
    from into_jax import dynamics, tasks

    def scan_step(model, template, layout, n_substeps, x, u, physics=mjx.step):
        data = dynamics.state_to_data(template, layout, x).replace(
            ctrl=u.astype(template.ctrl.dtype)
        )
        data, _ = jax.lax.scan(lambda d, _: (physics(model, d), None), data, None, n_substeps)
        return dynamics.data_to_state(data, layout), data

    programs = {}
    for name in ("direct", "scan"):
        saved = dynamics.control_step
        if name == "scan":
            dynamics.control_step = scan_step  # looked up when the task's step is traced
        try:
            task = tasks.get(task_name)
            ctrl = into_jax.make_controller("into", task)
            step = jax.jit(ctrl.step).lower(ctrl.init(), task.x0, jax.random.PRNGKey(0)).compile()
            roll = _bare_rollout(task)
            state, x, key = ctrl.init(), task.x0, jax.random.PRNGKey(0)
            for _ in range(20):  # a closed-loop state
                u, state, _ = step(state, x, key)
                x = task.step(x, u)
        finally:
            dynamics.control_step = saved
        programs[f"{name} step"] = (step, (state, x, key))
        programs[f"{name} rollout"] = roll
    med = _interleaved_ms(programs)
    us = {n: float(fn(*args)[0][0]) for n, (fn, args) in programs.items() if n.endswith("step")}
    return dict(
        medians_ms=med,
        step_direct_over_scan=med["direct step"] / med["scan step"],
        rollout_direct_over_scan=med["direct rollout"] / med["scan rollout"],
        u={n.split()[0]: v for n, v in us.items()},
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m into_jax_benchmarks.probes.compile_probe", description=__doc__
    )
    p.add_argument(
        "mode", choices=("pieces", "options", "rk4-unroll", "substep-scan", "mpc-step", "widths")
    )
    p.add_argument(
        "--rk4-stages",
        default="auto",
        help="mpc-step: the task's rk4_stages (auto|rolled|unrolled)",
    )
    p.add_argument("--task", default="cartpole")
    p.add_argument("--out", help="JSON of the rows")
    args = p.parse_args(argv)
    os.environ["JAX_ENABLE_COMPILATION_CACHE"] = "false"
    import jax

    jax.config.update("jax_enable_compilation_cache", False)
    if args.mode == "mpc-step":
        result = mpc_step(args.task, args.rk4_stages)
    else:
        modes = {"pieces": pieces, "options": options, "rk4-unroll": rk4_unroll, "widths": widths}
        result = {**modes, "substep-scan": substep_scan}[args.mode](args.task)
    for row in result if isinstance(result, list) else [result]:
        print(json.dumps(row))
    if args.out:
        Path(args.out).write_text(json.dumps(dict(mode=args.mode, task=args.task, result=result)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
