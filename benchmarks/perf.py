"""Timing of the physics floor, of our parts against it, and of whole episodes.

    python -m into_jax_benchmarks.perf --tasks cartpole --out perf.json [--plot DIR]

Rows (each with its compile time), per task:

* ``floor: bare steps``: a ``vmap``ped ``lax.scan`` of the bare control step, ``K x T``;
* ``rollout + costs``: the sampler's rollout (:func:`into_jax.rollout.rollout_batch`);
* ``sampler step``: noise, rollout, the DESIGN.md weights and the weighted mean
  (:func:`into_jax.sampler.sample_step`, ``k = 0``), at the same ``K x T``;
* the same three over ``T`` in ``--T`` at ``K = --T-K`` (scaling in T);
* ``jacfwd over T``: ``vmap`` over ``T`` of ``jax.jacfwd`` of the control step;
* ``--pieces``: the pieces of one iLQG iteration;
* ``mpc step: M``: one jitted control step of each method at the task's (paper's)
  sample counts, beside the paper's own C++ per-step time;
* ``episodes: M, S seeds``: the seed-batched episode program
  (:func:`into_jax.mpc.run_episodes`) of ``--episode-steps`` steps for ``S`` in
  ``--seeds`` (scaling in the number of seeds).

Every figure is the median of ``--repeats`` calls after one warm-up call (episodes:
``--episode-repeats``), timed with ``block_until_ready``; compile time is
``lower().compile()`` wall time, and ``trace_s`` its tracing and lowering part (the
rest is XLA's compile). ``--out`` is rewritten (atomically) after every
row, so a run cut off by a time limit keeps what it measured; ``--resume`` skips
rows already in ``--out``. ``--json`` writes, at the end, a summary for CI: the
versions, each row's median and compile time, and the printed ratios as numbers
(:func:`summary`).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp


def _lower_and_compile(jitted, *args):
    """(compiled, total seconds, seconds of tracing + lowering alone)."""
    t0 = time.perf_counter()
    lowered = jitted.lower(*args)
    trace_s = time.perf_counter() - t0
    compiled = lowered.compile()
    return compiled, time.perf_counter() - t0, trace_s


def _time(fn, *args, repeats):
    """(compile seconds, median call seconds, trace + lowering seconds); compiled with
    the library's XLA options (:func:`into_jax.compiler_options`)."""
    from into_jax.compiler import compiler_options

    jitted = jax.jit(fn, compiler_options=compiler_options())
    compiled, compile_s, trace_s = _lower_and_compile(jitted, *args)
    jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return compile_s, statistics.median(times), trace_s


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


def sampler_step(task, K, T, repeats):
    """One sampler update at ``K x T``: noise, rollout, weights, weighted mean."""
    from into_jax import sampler

    noise = sampler.make_noise(0.25, task.nu)
    U_m = jnp.zeros((T, task.nu))

    def run(key):
        return sampler.sample_step(task, task.x0, key, U_m, noise, K, 0.1).U

    return _time(run, jax.random.PRNGKey(0), repeats=repeats)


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
    _, compile_s, trace_s = _lower_and_compile(step, state, x, key)
    out = step(state, x, key)
    jax.block_until_ready(out)
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        u, state, _, x = step(state, x, jax.random.PRNGKey(i))
        jax.block_until_ready(x)
        times.append(time.perf_counter() - t0)
    return compile_s, statistics.median(times), trace_s


def episodes(task, method, num_seeds, num_steps, repeats):
    """The seed-batched episode program: compile and median wall time."""
    import into_jax

    ctrl = into_jax.make_controller(method, task)
    x0s, keys = into_jax.seed_inputs(task, list(range(num_seeds)))
    return _time(
        lambda x0s, keys: into_jax.run_episodes(task, ctrl, x0s, keys, num_steps).total_cost,
        x0s,
        keys,
        repeats=repeats,
    )


# The paper's C++ per-step time: its Table I planning time over the control steps
# the authors' code ran (1500 / 2000 / 2000 / 1250), in seconds per step.
PAPER_EPISODE_STEPS = {
    "cartpole": 1500,
    "finger_spinner": 2000,
    "push_object": 2000,
    "obstacle_avoidance": 1250,
}


def paper_step_time(task: str, method: str) -> float | None:
    from into_jax_benchmarks.report import PAPER_TABLE_I

    ref = PAPER_TABLE_I.get(task, {}).get(method)
    if ref is None or ref[2] is None or task not in PAPER_EPISODE_STEPS:
        return None
    return ref[2] / PAPER_EPISODE_STEPS[task]


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def _write(path, meta, rows):
    _write_json(path, dict(meta=meta, rows=rows))


def _write_json(path, obj) -> None:
    from into_jax_benchmarks.store import atomic_write

    atomic_write(Path(path), json.dumps(obj, indent=1) + "\n")


def ratio_values(rows: list[dict]) -> list[dict]:
    """The ratios of one run as ``dict(task, name, value, text)``; ``text`` is the line
    :func:`ratios` prints. Names: ``sampler/floor K=.. T=..``, ``backward pass/rollout``,
    ``mpc step: M/rollout K=..`` (the MPC step over a bare rollout of the method's ``K``
    samples, where the floor sweep has that ``K``), ``mpc step: M/paper`` (paper's time
    over ours: > 1 is faster), ``M S seeds/1 seed``."""
    out = []
    by = {(r["task"], r["what"], r["K"], r["T"]): r for r in rows}

    def add(task, name, value, text):
        out.append(dict(task=task, name=name, value=value, text=text))

    for (task, what, K, T), r in by.items():
        if what == "sampler step":
            f = by.get((task, "floor: bare steps", K, T))
            if f:
                v = r["median_s"] / f["median_s"]
                add(
                    task,
                    f"sampler/floor K={K} T={T}",
                    v,
                    f"{task}: sampler step / floor at K={K}, T={T}: {v:.2f}x",
                )
        if what == "backward pass":
            # Against the iLQG pieces' rollout: one trajectory at the same T (on
            # the GPU the pass should cost at most a quarter of it).
            f = by.get((task, "rollout", K, T))
            if f:
                v = r["median_s"] / f["median_s"]
                add(task, "backward pass/rollout", v, f"{task}: backward pass / rollout: {v:.2f}x")
        if what.startswith("mpc step: "):
            # The yardstick: one bare K-sample rollout of the same task (the floor
            # sweep's "rollout + costs" row at the method's K; at most 2.5x wanted).
            f = by.get((task, "rollout + costs", K, T))
            if f and K > 0:
                v = r["median_s"] / f["median_s"]
                add(
                    task,
                    f"{what}/rollout K={K}",
                    v,
                    f"{task}: {what} / bare rollout of K={K}: {v:.2f}x",
                )
        if what.startswith("mpc step: ") and r.get("paper_s"):
            v = r["paper_s"] / r["median_s"]
            add(
                task,
                f"{what}/paper",
                v,
                f"{task}: {what} {1e3 * r['median_s']:.2f} ms vs the paper's "
                f"{1e3 * r['paper_s']:.2f} ms per step: {v:.2f}x faster",
            )
        if what.startswith("episodes: ") and r.get("seeds", 1) > 1:
            one = [
                q for q in rows if q["task"] == task and q["what"] == what and q.get("seeds") == 1
            ]
            if one:
                v = r["median_s"] / one[0]["median_s"]
                method = r.get("method", what.removeprefix("episodes: "))
                add(
                    task,
                    f"{method} {r['seeds']} seeds/1 seed",
                    v,
                    f"{task}: {method} {r['seeds']} seeds / 1 seed "
                    f"({r['episode_steps']} steps): {v:.2f}x",
                )
    return out


def ratios(rows: list[dict]) -> list[str]:
    """Side-by-side ratios of one run: sampler / floor, backward pass / rollout, MPC step
    / rollout, MPC step / paper, S seeds / 1 seed."""
    return [r["text"] for r in ratio_values(rows)]


def summary(meta: dict, rows: list[dict]) -> dict:
    """The ``--json`` summary: versions, every row's median and compile time, the ratios."""
    return dict(
        meta=meta,
        rows=[
            {
                k: r.get(k)
                for k in ("task", "what", "K", "T", "seeds", "median_s", "compile_s", "trace_s")
            }
            for r in rows
        ],
        ratios=[{k: v for k, v in r.items() if k != "text"} for r in ratio_values(rows)],
    )


def plot(rows: list[dict], folder) -> list[Path]:
    """Scaling plots (PNG): time against K, against T, and against the seed count."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    task_names = sorted({r["task"] for r in rows})
    # The T sweep runs at one K; the K sweep's row at that K (T = horizon) joins it.
    t_ks = {r["K"] for r in rows if r.get("sweep") == "T"}
    t_whats = {r["what"] for r in rows if r.get("sweep") == "T"}
    series = [
        ("K", "scaling_K.png", lambda r: r.get("sweep") == "K", "samples K (T fixed)"),
        ("T", "scaling_T.png", lambda r: r["K"] in t_ks and r["what"] in t_whats, "horizon T"),
        ("seeds", "scaling_seeds.png", lambda r: r.get("sweep") == "seeds", "seeds S"),
    ]
    for xkey, name, keep, xlabel in series:
        sel = [r for r in rows if keep(r)]
        if not sel:
            continue
        fig, axes = plt.subplots(1, len(task_names), figsize=(4.5 * len(task_names), 3.6))
        axes = [axes] if len(task_names) == 1 else list(axes)
        for ax, task in zip(axes, task_names, strict=True):
            for what in sorted({r["what"] for r in sel if r["task"] == task}):
                pts = sorted(
                    (r[xkey], r["median_s"]) for r in sel if r["task"] == task and r["what"] == what
                )
                if pts:
                    ax.plot(*zip(*pts, strict=True), marker="o", label=what)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(xlabel)
            ax.set_ylabel("median wall time (s)")
            ax.set_title(task)
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = folder / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def main(argv=None):
    from into_jax import methods, tasks

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default="cartpole")
    p.add_argument("--methods", default="into,mppi,naive,ilqg", help="'' for none")
    p.add_argument("--K", default="1,8,64,512,4096", help="sample counts of the floor")
    p.add_argument("--T", default="", help="horizons for the T sweep (at K = --T-K)")
    p.add_argument("--T-K", type=int, default=64, dest="t_k")
    p.add_argument("--seeds", default="", help="seed counts of the episode sweep, e.g. 1,4,20")
    p.add_argument("--episode-methods", default="into,mppi")
    p.add_argument("--episode-steps", type=int, default=100)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--episode-repeats", type=int, default=3)
    p.add_argument("--out", default=None)
    p.add_argument("--resume", action="store_true", help="skip rows already in --out")
    p.add_argument("--plot", default=None, help="folder for the scaling PNGs")
    p.add_argument("--pieces", action="store_true", help="also time the iLQG pieces")
    p.add_argument("--json", default=None, help="write a summary (medians, ratios) here")
    a = p.parse_args(argv)
    import importlib.metadata

    import mujoco

    meta = dict(
        jax=jax.__version__,
        jaxlib=getattr(jax.lib, "__version__", None) or jax.__version__,
        mujoco=mujoco.__version__,
        mujoco_mjx=importlib.metadata.version("mujoco-mjx"),
        device=str(jax.devices()[0]),
        device_kind=jax.devices()[0].device_kind,
        platform=platform.platform(),
        python=platform.python_version(),
        argv=list(argv) if argv is not None else None,
    )
    rows: list[dict] = []
    if a.resume and a.out and Path(a.out).exists():
        rows = json.loads(Path(a.out).read_text())["rows"]
    done = {(r["task"], r["what"], r["K"], r["T"], r.get("seeds")) for r in rows}
    print(json.dumps(meta), flush=True)

    def measure(row: dict, fn, *args) -> None:
        key = (row["task"], row["what"], row["K"], row["T"], row.get("seeds"))
        if key in done:
            return
        c, t, trace = fn(*args)
        rows.append(dict(row, compile_s=c, median_s=t, trace_s=trace))
        done.add(key)
        print(rows[-1], flush=True)
        if a.out:
            _write(a.out, meta, rows)

    for name in a.tasks.split(","):
        task = tasks.get(name)
        T = task.horizon
        for K in _ints(a.K):
            base = dict(task=name, K=K, T=T, sweep="K")
            measure(
                dict(base, what="floor: bare steps"),
                floor_bare_steps,
                task,
                K,
                T,
                a.repeats,
            )
            measure(dict(base, what="rollout + costs"), floor_rollout, task, K, T, a.repeats)
            measure(dict(base, what="sampler step"), sampler_step, task, K, T, a.repeats)
        for Tn in _ints(a.T):
            base = dict(task=name, K=a.t_k, T=Tn, sweep="T")
            measure(
                dict(base, what="floor: bare steps"),
                floor_bare_steps,
                task,
                a.t_k,
                Tn,
                a.repeats,
            )
            measure(dict(base, what="sampler step"), sampler_step, task, a.t_k, Tn, a.repeats)
        measure(
            dict(task=name, what="jacfwd over T", K=1, T=T),
            floor_jacfwd,
            task,
            T,
            a.repeats,
        )
        if a.pieces:
            done_pieces = any(
                r["task"] == name and r["what"] == "ilqg.solve, 1 iteration" for r in rows
            )
            if not done_pieces:
                for what, (c, t, trace) in ilqg_pieces(task, a.repeats).items():
                    row = dict(task=name, what=what, K=1, T=T, compile_s=c, median_s=t)
                    rows.append(dict(row, trace_s=trace))
                    print(rows[-1], flush=True)
                if a.out:
                    _write(a.out, meta, rows)
        for m in [m for m in a.methods.split(",") if m]:
            K = methods.task_settings(task, m).get("num_samples", 0)
            measure(
                dict(task=name, what=f"mpc step: {m}", K=K, T=T, paper_s=paper_step_time(name, m)),
                method_step,
                task,
                m,
                a.repeats,
            )
        for m in [m for m in a.episode_methods.split(",") if m]:
            K = methods.task_settings(task, m).get("num_samples", 0)
            for S in _ints(a.seeds):
                measure(
                    dict(
                        task=name,
                        what=f"episodes: {m}",
                        method=m,
                        K=K,
                        T=T,
                        seeds=S,
                        episode_steps=a.episode_steps,
                        sweep="seeds",
                    ),
                    episodes,
                    task,
                    m,
                    S,
                    a.episode_steps,
                    a.episode_repeats,
                )
    print("\n| task | what | K | T | seeds | compile (s) | median (ms) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['task']} | {r['what']} | {r['K']} | {r['T']} | {r.get('seeds', '')} | "
            f"{r['compile_s']:.1f} | {1e3 * r['median_s']:.3f} |"
        )
    for line in ratios(rows):
        print(line)
    if a.json:
        _write_json(a.json, summary(meta, rows))
    if a.plot:
        for path in plot(rows, a.plot):
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
