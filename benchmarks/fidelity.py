"""Why InTO does (not) work: a sweep of the sampler's settings in one program per group.

Every row of a grid is one setting of the combined sampler: the temperature
``lambda_``, the noise ``noise_sigma`` (a scalar variance), ``k``, ``beta``, where it
samples (``around_ilqg``) and whether the zero-noise candidates (the shifted
previous plan and ``u_iLQG``) are among the ``K`` samples. These are traced inputs of
:func:`into_jax.sampling.sampler_controller`, so all rows of a group (rows with fixed
``lambda`` in one, ESS-targeted rows in the other) and all seeds run as ONE compiled
program: a ``vmap`` over rows of a ``vmap`` over seeds of the closed-loop episode.
MPPI and the naive combination are rows of the same program: ``k = 0`` around the
previous plan (iLQG runs but nothing uses it, so the plan is MPPI's) and ``k = 0``
around ``u_iLQG``.

Per row it reports success, steps and cost, and along the episodes the weight
diagnostics of :class:`into_jax.mpc.StepDiagnostics`: the fraction of greedy steps
(the cheapest sample got the largest weight), the median ESS, and the medians of
``log10`` of the spread of ``S/lambda`` and of the KL terms over the samples.

    python -m into_jax_benchmarks.fidelity --task cartpole --seeds 5 --episode-steps 800 \\
        --out benchmarks/results/tables/fidelity_cpu_cartpole

``--resume`` skips groups whose JSON is already in ``--out``; each group's JSON is
written as soon as it finishes.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from into_jax_benchmarks.runner import weight_diagnostics

# Row fields, their meaning and the paper's value where a row does not set it.
FIELDS = ("lambda_", "noise_sigma", "k", "beta", "around_ilqg", "candidates", "ess_target")


def cartpole_grid(beta: float) -> list[dict[str, Any]]:
    """Rows that separate the explanations on the cartpole (paper: lambda 0.1,
    Sigma 0.25 I around the previous plan, k = 1, beta 1e-3, K = 3)."""
    rows = [dict(name="into (paper)")]
    rows += [dict(name=f"into lambda={lam:g}", lambda_=lam) for lam in (10.0, 1e3, 1e5, 1e7)]
    rows += [dict(name=f"into Sigma={s:g}", noise_sigma=s) for s in (0.04, 0.01)]
    rows += [
        dict(name=f"into around u_iLQG Sigma={s:g}", around_ilqg=True, noise_sigma=s)
        for s in (0.25, 0.04, 0.01)
    ]
    rows += [
        dict(name="into +candidates", candidates=True),
        dict(name="into +candidates lambda=1e3", candidates=True, lambda_=1e3),
        dict(name="into +candidates Sigma=0.04", candidates=True, noise_sigma=0.04),
        dict(name="into +candidates around u_iLQG", candidates=True, around_ilqg=True),
        dict(name="into +candidates k=0", candidates=True, k=0.0),
        dict(name=f"into +candidates beta={beta * 1e3:g}", candidates=True, beta=beta * 1e3),
        dict(name="mppi (k=0, previous plan)", k=0.0),
        dict(name="naive (k=0, around u_iLQG)", k=0.0, around_ilqg=True),
        dict(name="naive +candidates", k=0.0, around_ilqg=True, candidates=True),
    ]
    rows += [
        dict(name=f"into ESS {e:g}{label}", ess_target=e, candidates=c, around_ilqg=a)
        for e in (0.1, 0.5)
        for label, c, a in (
            ("", False, False),
            (" +candidates", True, False),
            (" +candidates around u_iLQG", True, True),
        )
    ]
    return rows


def default_grid(task_name: str, base: dict[str, Any]) -> list[dict[str, Any]]:
    if task_name == "cartpole":
        return cartpole_grid(float(base["beta"]))
    beta, lam = float(base["beta"]), float(base["lambda_"])
    rows = [dict(name="into (paper)")]
    rows += [dict(name=f"into lambda={lam * f:g}", lambda_=lam * f) for f in (1e2, 1e4)]
    rows += [
        dict(name="into +candidates", candidates=True),
        dict(name="into +candidates around u_iLQG", candidates=True, around_ilqg=True),
        dict(name="into +candidates Sigma=0.04", candidates=True, noise_sigma=0.04),
        dict(name="into +candidates k=0", candidates=True, k=0.0),
        dict(name=f"into +candidates beta={beta * 1e2:g}", candidates=True, beta=beta * 1e2),
        dict(name="mppi (k=0, previous plan)", k=0.0),
        dict(name="naive (k=0, around u_iLQG)", k=0.0, around_ilqg=True),
    ]
    rows += [
        dict(name=f"into ESS {e:g} +candidates", ess_target=e, candidates=True) for e in (0.1, 0.5)
    ]
    return rows


def complete(row: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    """A row with every field set: the row's own values, else the paper's (``base``)."""
    full = dict(
        lambda_=float(base["lambda_"]),
        noise_sigma=float(base.get("noise_sigma", 0.25)),
        k=float(base.get("k", 1.0)),
        beta=float(base["beta"]),
        around_ilqg=base.get("sample_around", "previous") == "ilqg",
        candidates=bool(base.get("candidates", False)),
        ess_target=None,
    )
    full.update({k: v for k, v in row.items() if k != "name"})
    return {"name": row["name"], **full}


def run_group(task, rows, num_samples, seeds, steps, ess: bool):
    """One compiled program over ``rows x seeds``; returns per-(row, seed) records."""
    import jax
    import jax.numpy as jnp

    import into_jax
    from into_jax.compiler import compiler_options

    x0s, keys = into_jax.seed_inputs(task, seeds)
    cols = {f: jnp.asarray([r[f] for r in rows], jnp.float32) for f in FIELDS[:4]}
    cols["around_ilqg"] = jnp.asarray([r["around_ilqg"] for r in rows], bool)
    cols["candidates"] = jnp.asarray([r["candidates"] for r in rows], bool)
    if ess:
        cols["ess_target"] = jnp.asarray([r["ess_target"] for r in rows], jnp.float32)

    def episodes(c):
        controller = into_jax.sampling.sampler_controller(
            task,
            num_samples=num_samples,
            lambda_=c["lambda_"],
            noise_sigma=c["noise_sigma"],
            k=c["k"],
            beta=c["beta"],
            sample_around=c["around_ilqg"],
            candidates=c["candidates"],
            ess_target=c["ess_target"] if ess else None,
        )
        return into_jax.run_episodes(task, controller, x0s, keys, steps)

    program = jax.jit(jax.vmap(episodes), compiler_options=compiler_options())
    t0 = time.perf_counter()
    compiled = program.lower(cols).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(cols))
    run_s = time.perf_counter() - t0
    out = jax.tree.map(np.asarray, out)
    records = []
    for i, row in enumerate(rows):
        for j, seed in enumerate(seeds):
            n = int(out.steps[i, j])
            d = jax.tree.map(lambda a, i=i: a[i], out.diagnostics)  # [seeds, N] rows
            records.append(
                dict(
                    **row,
                    seed=int(seed),
                    success=bool(out.success[i, j]),
                    failed=bool(out.failed[i, j]),
                    steps=n,
                    total_cost=float(out.total_cost[i, j]),
                    guard_steps=int(out.guard_steps[i, j]),
                    **weight_diagnostics(d, j, n),
                )
            )
    return records, compile_s, run_s


def summarise(records: list[dict]) -> list[dict]:
    """Per row: successes, mean steps and cost, the weight diagnostics' means."""
    out = []
    for name in dict.fromkeys(r["name"] for r in records):
        rs = [r for r in records if r["name"] == name]

        def mean(key, rs=rs):
            vals = [r[key] for r in rs if r[key] is not None]
            return float(np.mean(vals)) if vals else None

        out.append(
            dict(
                name=name,
                success=sum(r["success"] for r in rs),
                seeds=len(rs),
                failed=sum(r["failed"] for r in rs),
                steps=mean("steps"),
                cost=mean("total_cost"),
                greedy_frac=mean("greedy_frac"),
                ess_median=mean("ess_median"),
                log10_cost_range=mean("log10_cost_range"),
                log10_prior_range=mean("log10_prior_range"),
            )
        )
    return out


def markdown(summary: list[dict]) -> str:
    def f(v, fmt):
        return "" if v is None else format(v, fmt)

    lines = [
        "| row | success | steps | cost | greedy | ESS | log10 S/lambda spread | log10 KL spread |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in summary:
        lines.append(
            f"| {s['name']} | {s['success']}/{s['seeds']} | {f(s['steps'], '.0f')} "
            f"| {f(s['cost'], '.3g')} | {f(s['greedy_frac'], '.2f')} "
            f"| {f(s['ess_median'], '.2f')} | {f(s['log10_cost_range'], '.1f')} "
            f"| {f(s['log10_prior_range'], '.1f')} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m into_jax_benchmarks.fidelity", description=__doc__)
    p.add_argument("--task", required=True)
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--episode-steps", type=int, help="budget (default: the task's)")
    p.add_argument("--costs", help="the task's cost set (paper / authors), if it has one")
    p.add_argument("--out", required=True, help="folder for the JSON and markdown")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--rows", help="comma-separated row-name substrings to keep")
    p.add_argument(
        "--groups", default="fixed,ess", help="programs to run: fixed (lambda), ess, or both"
    )
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error(f"--seeds: must be >= 1, got {args.seeds}")
    if args.episode_steps is not None and args.episode_steps < 1:
        p.error(f"--episode-steps: must be >= 1, got {args.episode_steps}")

    import jax

    import into_jax
    from into_jax import tasks

    into_jax.enable_compilation_cache()
    overrides = {} if args.costs is None else {"costs": args.costs}
    try:
        task = tasks.get(args.task, **overrides)
    except (ValueError, TypeError) as err:
        p.error(str(err))
    base = into_jax.hyperparameters("into", task, preset="paper")
    rows = [complete(r, base) for r in default_grid(args.task, base)]
    names = [r["name"] for r in rows]
    assert len(set(names)) == len(names), "row names must be unique"
    if args.rows:
        keep = [k.strip() for k in args.rows.split(",")]
        rows = [r for r in rows if any(k in r["name"] for k in keep)]
    steps = args.episode_steps or task.episode_steps
    seeds = list(range(args.seeds))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    records: list[dict] = []
    groups = {g.strip() for g in args.groups.split(",")}
    if not groups <= {"fixed", "ess"}:
        p.error(f"--groups: expected fixed, ess or fixed,ess; got {args.groups!r}")
    for ess in (False, True):
        if ("ess" if ess else "fixed") not in groups:
            continue
        group = [r for r in rows if (r["ess_target"] is not None) == ess]
        if not group:
            continue
        path = out / f"{args.task}_{'ess' if ess else 'fixed'}.json"
        if args.resume and path.exists():
            records += json.loads(path.read_text())["records"]
            continue
        print(f"{args.task}: {len(group)} rows x {len(seeds)} seeds, {steps} steps", flush=True)
        recs, compile_s, run_s = run_group(task, group, int(base["num_samples"]), seeds, steps, ess)
        meta = dict(
            task=args.task,
            costs=getattr(task, "costs", "paper"),
            num_samples=int(base["num_samples"]),
            seeds=seeds,
            episode_steps=steps,
            compile_s=compile_s,
            run_s=run_s,
            device=str(jax.devices()[0]),
            jax=jax.__version__,
            command=" ".join(["python -m into_jax_benchmarks.fidelity", *(argv or sys.argv[1:])]),
        )
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(dict(meta=meta, records=recs), indent=1))
        os.replace(tmp, path)
        print(f"  compile {compile_s:.1f} s, run {run_s:.1f} s", flush=True)
        records += recs
    table = markdown(summarise(records))
    (out / f"{args.task}.md").write_text(table + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
