"""Cold tracing and compile time of one program at several git revisions.

    python -m into_jax_benchmarks.probes.ab_trace --revs HEAD,worktree --programs step,episode \\
        --task cartpole --method into --rounds 2 \\
        --out ab_trace_cpu_cartpole.json

Each revision's package is a ``git archive`` of it in a temporary folder (``worktree``:
this checkout as it is on disk; a folder: its ``into_jax`` and ``tasks``, for machines
without ``.git``, made by ``bash benchmarks/probes/gpu_run.sh prepare``). Revisions
that link ``into_jax/tasks`` import the tasks as ``into_jax.tasks``, older ones as
``tasks``. Every measurement runs in a process of its own with the persistent
compilation cache off, so every compile is cold; the order of the revisions alternates
over ``--rounds``. Programs:

* ``step``: :func:`into_jax.make_mpc_step` at ``x0`` (the controller's step and the
  plant step);
* ``control``: the controller's ``step`` alone, jitted;
* ``episode``: :func:`into_jax.run_episodes` over ``--seeds`` seeds of
  ``--episode-steps`` steps (the benchmark CLI's program).

Each revision compiles with its own XLA options: :func:`into_jax.compiler_options`
where it has them (passed to its ``make_mpc_step`` where that takes them), else none.
``REV[no-options]`` (e.g. ``--revs 'worktree[no-options],worktree'``) is that revision
compiled without them: the options' effect alone, on one tree.

Printed per run: tracing and lowering (``jit(...).lower()``), the whole compile (that
plus XLA's ``compile()``), and a check value computed by the compiled program (the
first control, or the seeds' total costs), which must agree between revisions.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROGRAMS = ("step", "control", "episode")
NO_OPTIONS = "[no-options]"  # a revision compiled without its XLA options


def _inner(args: argparse.Namespace) -> dict:
    """One cold compile of one program (run with the revision's package on the path)."""
    import jax
    import numpy as np

    import into_jax

    if args.nested:
        from into_jax import tasks
    else:  # a revision whose tasks/ was the top-level package tasks
        import tasks

    task = tasks.get(args.task)
    ctrl = into_jax.make_controller(args.method, task)
    key = jax.random.PRNGKey(0)
    # Each revision's own XLA options (none before into_jax.compiler_options existed).
    has = hasattr(into_jax, "compiler_options") and not args.no_options
    options = into_jax.compiler_options() if has else {}
    if args.program == "episode":
        x0s, keys = into_jax.seed_inputs(task, list(range(args.seeds)))
        fn = jax.jit(
            lambda a, b: into_jax.run_episodes(task, ctrl, a, b, args.episode_steps).total_cost,
            compiler_options=options,
        )
        call = (x0s, keys)
    elif args.program == "step":
        takes = "compiler_options" in inspect.signature(into_jax.make_mpc_step).parameters
        fn = into_jax.make_mpc_step(task, ctrl, **(dict(compiler_options=options) if takes else {}))
        call = (ctrl.init(), task.x0, key)
    else:
        fn = jax.jit(ctrl.step, compiler_options=options)
        call = (ctrl.init(), task.x0, key)
    t0 = time.perf_counter()
    lowered = fn.lower(*call)
    trace_s = time.perf_counter() - t0
    compiled = lowered.compile()
    compile_s = time.perf_counter() - t0
    out = compiled(*call)
    check = out if args.program == "episode" else out[0]
    return dict(
        trace_s=trace_s,
        compile_s=compile_s,
        compiler_options=options,
        check=np.asarray(check).ravel().tolist(),
        device=str(jax.devices()[0]),
        jax=jax.__version__,
    )


def _package(rev: str, tmp: Path) -> tuple[Path, bool]:
    """A folder whose ``into_jax`` and ``tasks`` are those of ``rev``, and whether its
    tasks are ``into_jax.tasks`` there (the link ``into_jax/tasks``; before it, the
    top-level package ``tasks``)."""
    if rev == "worktree":
        dest = ROOT
    elif Path(rev).is_dir():  # a saved copy (machines whose tree has no .git)
        dest = Path(rev).resolve()
    else:
        dest = tmp / "".join(c if c.isalnum() else "_" for c in rev)
        dest.mkdir()
        archive = subprocess.run(
            ["git", "archive", rev, "into_jax", "tasks"], cwd=ROOT, check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "x", "-C", str(dest)], input=archive, check=True)
    return dest, (dest / "into_jax" / "tasks" / "__init__.py").is_file()


def _path_first(path: Path) -> str:
    """``PYTHONPATH`` with ``path`` first (kept after it: e.g. the card's wheels)."""
    rest = os.environ.get("PYTHONPATH", "")
    return os.pathsep.join([str(path), *([rest] if rest else [])])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m into_jax_benchmarks.probes.ab_trace", description=__doc__
    )
    p.add_argument("--revs", default="HEAD,worktree", help="comma-separated git revisions")
    p.add_argument("--programs", default="step", help=f"comma-separated, of {PROGRAMS}")
    p.add_argument("--task", default="cartpole")
    p.add_argument("--method", default="into")
    p.add_argument("--seeds", type=int, default=2, help="episode: seeds (default 2)")
    p.add_argument("--episode-steps", type=int, default=20, help="episode: steps (default 20)")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--out", help="JSON of every run and the medians")
    p.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--program", help=argparse.SUPPRESS)
    p.add_argument("--no-options", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--nested", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.inner:
        print(json.dumps(_inner(args)))
        return 0
    revs = [r for r in args.revs.split(",") if r]
    programs = [q for q in args.programs.split(",") if q]
    bad = [q for q in programs if q not in PROGRAMS]
    if bad or not programs:
        p.error(f"--programs: each must be one of {PROGRAMS}, got {args.programs!r}")
    if len(revs) < 1:
        p.error("--revs: give at least one revision")
    for name, v in (("--rounds", args.rounds), ("--seeds", args.seeds)):
        if v < 1:
            p.error(f"{name} must be >= 1, got {v}")
    if args.episode_steps < 1:
        p.error(f"--episode-steps must be >= 1, got {args.episode_steps}")
    env = {**os.environ, "JAX_ENABLE_COMPILATION_CACHE": "false"}
    runs: dict[str, dict[str, list[dict]]] = {q: {r: [] for r in revs} for q in programs}
    with tempfile.TemporaryDirectory() as tmp:
        paths = {}
        for r in revs:
            if r.removesuffix(NO_OPTIONS) not in paths:
                paths[r.removesuffix(NO_OPTIONS)] = _package(r.removesuffix(NO_OPTIONS), Path(tmp))
        for r_i in range(args.rounds):
            for q in programs:
                for rev in revs if r_i % 2 == 0 else revs[::-1]:
                    cmd = [sys.executable, str(Path(__file__).resolve()), "--inner"]
                    cmd += ["--program", q, "--task", args.task, "--method", args.method]
                    cmd += ["--seeds", str(args.seeds), "--episode-steps", str(args.episode_steps)]
                    cmd += ["--no-options"] if rev.endswith(NO_OPTIONS) else []
                    path, nested = paths[rev.removesuffix(NO_OPTIONS)]
                    cmd += ["--nested"] if nested else []
                    proc = subprocess.run(
                        cmd,
                        env={**env, "PYTHONPATH": _path_first(path)},
                        capture_output=True,
                        text=True,
                        check=False,
                    )
                    if proc.returncode != 0:
                        print(proc.stderr[-3000:], file=sys.stderr)
                        raise SystemExit(f"{rev} / {q}: the inner run failed")
                    row = json.loads(proc.stdout.strip().splitlines()[-1])
                    runs[q][rev].append(row)
                    print(
                        f"{q} @ {rev}: trace + lower {row['trace_s']:.1f} s, compile (all) "
                        f"{row['compile_s']:.1f} s, check {row['check'][:3]}",
                        flush=True,
                    )
    med = {
        q: {
            rev: {k: statistics.median(x[k] for x in rows) for k in ("trace_s", "compile_s")}
            for rev, rows in by_rev.items()
        }
        for q, by_rev in runs.items()
    }
    for q in programs:
        base = med[q][revs[0]]
        for rev in revs:
            m = med[q][rev]
            print(
                f"median, {q} @ {rev}: trace {m['trace_s']:.1f} s "
                f"({m['trace_s'] / base['trace_s']:.2f}x), compile {m['compile_s']:.1f} s "
                f"({m['compile_s'] / base['compile_s']:.2f}x)"
            )
    if args.out:
        doc = dict(
            task=args.task,
            method=args.method,
            revs=revs,
            seeds=args.seeds,
            episode_steps=args.episode_steps,
            runs=runs,
            medians=med,
        )
        Path(args.out).write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
