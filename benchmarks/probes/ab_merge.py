"""One InTO control step with the merged rollout batch against separate rollouts.

``sampler_controller(merge_rollouts=True)`` rolls the samples out in iLQG's
line-search batch and takes the candidates' trajectories from iLQG; ``False`` is the
earlier sequence (line search, then the samples). Both are compiled in one process,
then timed interleaved over rounds so that load drift hits them alike; the bare
K-sample rollout of the same task is timed in the same rounds, for the issue's
"InTO step / rollout" ratio. ``--line-search both`` adds iLQG's backtracking line
search (:class:`into_jax.ilqg.ILQGParams`) beside the parallel one. ``--reuse both``
adds the controllers that take iLQG's nominal trajectory from the previous step's
prediction (``reuse_nominal``, :func:`into_jax.ilqg.nominal_trajectory`); that needs
``--warm-steps`` of at least 1, so that the timed state carries a prediction. Every
program is compiled with :func:`into_jax.compiler_options` (``{}`` on a GPU).

    python -m into_jax_benchmarks.probes.ab_merge --task cartpole --repeats 20 --rounds 5 \\
        --out benchmarks/results/probes/ab_merge_cpu_cartpole.json
    python -m into_jax_benchmarks.probes.ab_merge --task cartpole --candidates on --merged on \\
        --line-search both --warm-steps 200 \\
        --out benchmarks/results/probes/ab_linesearch_cpu_cartpole_warm.json
    python -m into_jax_benchmarks.probes.ab_merge --task cartpole --candidates on --merged on \\
        --reuse both --warm-steps 50 --out benchmarks/results/probes/ab_reuse_cpu_cartpole.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path


def _step(controller, state, x, key):
    """``(u, next state, whether iLQG reused the predicted nominal)`` of one step."""
    u, state, info = controller.step(state, x, key)
    return u, state, info.ilqg.nominal_reused


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m into_jax_benchmarks.probes.ab_merge", description=__doc__
    )
    p.add_argument("--task", default="cartpole")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--candidates", choices=("on", "off", "both"), default="both")
    p.add_argument("--merged", choices=("on", "off", "both"), default="both")
    p.add_argument(
        "--line-search", choices=("parallel", "backtracking", "both"), default="parallel"
    )
    p.add_argument(
        "--reuse",
        choices=("on", "off", "both"),
        default="off",
        help="reuse_nominal of the controllers (default off: the earlier measurements)",
    )
    p.add_argument(
        "--warm-steps",
        type=int,
        default=0,
        help="time at the state and plan reached after this many closed-loop steps of "
        "the first variant from x0 (default 0: x0 and a zero plan)",
    )
    p.add_argument("--out", help="JSON of the medians")
    args = p.parse_args(argv)
    if args.repeats < 1 or args.rounds < 1:
        p.error("--repeats and --rounds must be >= 1")
    if args.warm_steps < 0:
        p.error("--warm-steps must be >= 0")
    if args.reuse != "off" and args.warm_steps < 1:
        p.error("--reuse on/both needs --warm-steps >= 1 (a state with a prediction)")

    import jax
    import jax.numpy as jnp

    import into_jax
    from into_jax import tasks
    from into_jax.ilqg import make_params
    from into_jax.rollout import rollout_batch

    into_jax.enable_compilation_cache()
    task = tasks.get(args.task)
    hp = into_jax.hyperparameters("into", task, preset="paper")
    K = int(hp["num_samples"])
    x, key = task.x0, jax.random.PRNGKey(0)
    U = jnp.zeros((task.horizon, task.nu))
    variants = {}
    onoff = {"on": [True], "off": [False], "both": [False, True]}
    searches = ["parallel", "backtracking"] if args.line_search == "both" else [args.line_search]
    settings = [
        (cand, merge, ls, reuse)
        for cand in onoff[args.candidates]
        for merge in onoff[args.merged]
        for ls in searches
        for reuse in onoff[args.reuse]
    ]
    controllers = {}
    opts = into_jax.compiler_options()  # the library's XLA options ({} on a GPU)
    for cand, merge, ls, reuse in settings:
        ctrl = into_jax.sampling.sampler_controller(
            task,
            num_samples=K,
            lambda_=hp["lambda_"],
            beta=hp["beta"],
            k=hp["k"],
            noise_sigma=hp["noise_sigma"],
            candidates=cand,
            merge_rollouts=merge,
            reuse_nominal=reuse,
            ilqg=make_params(line_search=ls),
        )
        fn = jax.jit(lambda state, x, key, c=ctrl: _step(c, state, x, key), compiler_options=opts)
        name = f"InTO step, candidates={cand}, merged={merge}"
        name += f", {ls}" if len(searches) > 1 else ""
        name += f", reuse={reuse}" if args.reuse == "both" else ""
        t0 = time.perf_counter()
        variants[name] = fn.lower(ctrl.init(U), x, key).compile()
        controllers[name] = ctrl
        print(f"{name}: compile {time.perf_counter() - t0:.1f} s", flush=True)
    states = {n: c.init(U) for n, c in controllers.items()}
    if args.warm_steps:
        # A state and plan from the closed loop (mid-task), not the cold start: the
        # line search accepts alpha = 1 there more often than at x0 with a zero plan.
        # The first variant runs all but the last step; each variant runs the last one
        # itself, so that its state carries its own prediction (reuse_nominal).
        first, plant = next(iter(variants.values())), jax.jit(task.step, compiler_options=opts)
        state = next(iter(states.values()))
        for i in range(args.warm_steps - 1):
            u, state, _ = first(state, x, jax.random.fold_in(key, i))
            x = plant(x, u)
        last = jax.random.fold_in(key, args.warm_steps - 1)
        for n, c in controllers.items():
            u, states[n], _ = variants[n](c.init(state.U), x, last)
        x = plant(x, u)
        print(f"timing at the state after {args.warm_steps} closed-loop steps: x = {x}")
        for n in controllers:
            reused = bool(variants[n](states[n], x, key)[2])
            print(f"{n}: the timed step reuses the predicted nominal: {reused}")
    V = jnp.zeros((K, task.horizon, task.nu))
    roll = jax.jit(lambda V, x: rollout_batch(task, x, V).inference_cost, compiler_options=opts)
    variants[f"rollout of K = {K}"] = roll.lower(V, x).compile()

    def args_of(name):
        return (V, x) if name.startswith("rollout") else (states[name], x, key)

    times = {n: [] for n in variants}
    for n, f in variants.items():
        jax.block_until_ready(f(*args_of(n)))
    for _ in range(args.rounds):
        for n, f in variants.items():
            a = args_of(n)
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                jax.block_until_ready(f(*a))
                times[n].append(time.perf_counter() - t0)
    med = {n: statistics.median(t) * 1e3 for n, t in times.items()}
    ref = med[f"rollout of K = {K}"]
    print(f"{'what':<46} {'median ms':>10} {'/ rollout':>10}")
    for n, m in med.items():
        print(f"{n:<46} {m:>10.3f} {m / ref:>10.2f}")
    if args.out:
        out = dict(
            task=args.task,
            num_samples=K,
            medians_ms=med,
            ratios_to_rollout={n: m / ref for n, m in med.items()},
            device=str(jax.devices()[0]),
            jax=jax.__version__,
            repeats=args.repeats,
            rounds=args.rounds,
            warm_steps=args.warm_steps,
            reuse=args.reuse,
        )
        Path(args.out).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
