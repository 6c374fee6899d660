"""Before/after timing of ``into_jax/lqr.py`` revisions in one process.

    python -m into_jax_benchmarks.probes.ab_lqr --revs 4f84b4e,438b267,worktree \\
        --repeats 20 --rounds 5

Each revision's ``into_jax/lqr.py`` (``git show REV:into_jax/lqr.py``; ``worktree``:
the file on disk) is loaded as its own module; the rest of the package (including
``small_linalg``) is the working tree's. For each revision this times, on the task's
own inputs of :func:`into_jax_benchmarks.perf.ilqg_pieces`, the backward pass alone and, with
``--solve``, one ``ilqg.solve`` iteration (``ilqg``'s ``lqr`` swapped for that module
while tracing). All programs compile first; the timing then interleaves the
revisions for ``--rounds`` rounds of ``--repeats`` calls each, so that load drift on
a shared machine hits every revision alike. Printed: the median of all calls per
revision, its ratio to the first revision and to one rollout (the
revision-independent reference, timed in the same rounds); ``--out`` writes them as
JSON. A revision's box QP runs as its ``backward_pass``'s default ``box_qp_unroll``
says (``gpu_run.sh prepare`` saves copies with other defaults); revisions from
before that parameter keep their own setting.
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import json
import statistics
import subprocess
import sys
import time
import types
from pathlib import Path

import jax
import jax.numpy as jnp

ROOT = Path(__file__).resolve().parents[2]


def load_lqr(rev: str):
    """``into_jax/lqr.py`` at ``rev`` as a fresh module.

    ``rev`` is a git revision, ``worktree`` (the file on disk), or a path ending in
    ``.py`` (a saved copy, for machines whose copy of the tree has no ``.git``).
    """
    if rev == "worktree":
        source = (ROOT / "into_jax" / "lqr.py").read_text()
    elif rev.endswith(".py"):
        source = Path(rev).read_text()
    else:
        source = subprocess.run(
            ["git", "show", f"{rev}:into_jax/lqr.py"],
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    name = "_lqr_at_" + "".join(c if c.isalnum() else "_" for c in rev)
    spec = importlib.util.spec_from_loader(name, loader=None)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclass/NamedTuple machinery looks modules up
    exec(compile(source, f"lqr.py@{rev}", "exec"), module.__dict__)
    return module


def _solve_form(ilqg, lqr_module):
    """``(module, params)`` for one ``ilqg.solve`` iteration on ``lqr_module``: its
    ``backward_pass``'s default ``box_qp_unroll`` as iLQG's, or, for a revision
    without that parameter, a stand-in module whose ``backward_pass`` drops it."""
    unroll = inspect.signature(lqr_module.backward_pass).parameters.get("box_qp_unroll")
    if unroll is not None:
        return lqr_module, ilqg.make_params(iterations=1, box_qp_unroll=unroll.default)

    def backward_pass(*args, box_qp_unroll=None):
        del box_qp_unroll  # the revision reads its own setting
        return lqr_module.backward_pass(*args)

    module = types.SimpleNamespace(**{**vars(lqr_module), "backward_pass": backward_pass})
    return module, ilqg.make_params(iterations=1)


def programs(task, lqr_module, solve: bool):
    """Compiled (name -> (callable, args)) for one lqr revision."""
    from into_jax import derivatives, ilqg
    from into_jax.rollout import rollout

    T = task.horizon
    U = jnp.zeros((T, task.nu))
    X = rollout(task, task.x0, U).X
    lin = derivatives.linearize(task, X, U)
    cd = derivatives.quadratize(task, X, U)
    lo, hi = task.u_lower - U, task.u_upper - U
    out = {}
    # Inputs as arguments (not closed-over constants) so XLA cannot fold anything.
    bp = jax.jit(lambda *a: lqr_module.backward_pass(*a).k)
    bp_args = (lin.A, lin.B, cd, jnp.asarray(1e-6), lo, hi)
    out["backward pass"] = (bp.lower(*bp_args).compile(), bp_args)
    if solve:
        module, params = _solve_form(ilqg, lqr_module)
        saved = ilqg.lqr
        ilqg.lqr = module  # ilqg calls lqr.backward_pass at trace time
        try:
            fn = jax.jit(lambda U: ilqg.solve(task, task.x0, U, params).U)
            out["ilqg.solve, 1 iteration"] = (fn.lower(U).compile(), (U,))
        finally:
            ilqg.lqr = saved
    return out


def main(argv=None):
    from into_jax import tasks

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--revs", default="4f84b4e,worktree")
    p.add_argument("--task", default="cartpole")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--solve", action="store_true", help="also one ilqg.solve iteration")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    task = tasks.get(a.task)
    revs = [r for r in a.revs.split(",") if r]
    from into_jax.rollout import rollout

    # A revision-independent reference, timed in the same rounds: the iLQG pieces'
    # single rollout, for the backward pass / rollout ratio of each revision.
    U0 = jnp.zeros((task.horizon, task.nu))
    ref = jax.jit(lambda U: rollout(task, task.x0, U).smooth_cost).lower(U0).compile()
    jax.block_until_ready(ref(U0))  # warm-up call
    compiled = {"rollout": {"rollout": (ref, (U0,))}}
    for rev in revs:
        t0 = time.perf_counter()
        compiled[rev] = programs(task, load_lqr(rev), a.solve)
        for fn, args in compiled[rev].values():
            jax.block_until_ready(fn(*args))  # warm-up call
        print(f"{rev}: compiled in {time.perf_counter() - t0:.1f} s", flush=True)
    times = {(rev, name): [] for rev in compiled for name in compiled[rev]}
    for _ in range(a.rounds):
        for rev in compiled:
            for name, (fn, args) in compiled[rev].items():
                for _ in range(a.repeats):
                    t0 = time.perf_counter()
                    jax.block_until_ready(fn(*args))
                    times[(rev, name)].append(time.perf_counter() - t0)
    medians = {key: statistics.median(v) for key, v in times.items()}
    rows = []
    roll = medians[("rollout", "rollout")]
    print(f"| {a.task} | rollout (reference) | - | {1e3 * roll:.3f} ms | |")
    for (rev, name), m in medians.items():
        if rev == "rollout":
            continue
        base = medians[(revs[0], name)]
        rows.append(
            dict(
                rev=rev,
                what=name,
                median_s=m,
                vs_first=m / base,
                vs_rollout=m / roll,
                calls=len(times[(rev, name)]),
            )
        )
        print(
            f"| {a.task} | {name} | {rev} | {1e3 * m:.3f} ms | {m / base:.2f}x of {revs[0]} "
            f"| {m / roll:.2f}x rollout |"
        )
    if a.out:
        out = dict(task=a.task, rollout_s=roll, rows=rows)
        Path(a.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
