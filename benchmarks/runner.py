"""Runs ``into-bench`` pairs: builds tasks and controllers, compiles each pair's
episode program once per process, and runs the unfinished pairs of a results folder.

Layering (no import circles): :mod:`benchmarks.spec` <- :mod:`benchmarks.store` <-
:mod:`benchmarks.runner` <- :mod:`benchmarks.cli`. This module imports
:mod:`benchmarks.spec` (pairs, settings, fingerprints) and :mod:`benchmarks.store`
(the folder); nothing here parses a command line: :func:`execute` takes a
:class:`RunOptions`.

The process keeps three caches, keyed by settings (never by seed values): built
``(task, controller)`` pairs (:data:`_BUILT`; building a task traces an MJX step),
compiled episode programs (:data:`_PROGRAMS`) and jitted MPC steps for step timing
(:data:`_STEPS`). Repeated runs in one process (tests, a ``--resume`` after a failure
caught in-process) reuse them instead of re-tracing MJX, which costs far more than
XLA's compile (and is not covered by the persistent compilation cache).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

from benchmarks import store
from benchmarks.spec import Pair, dumps, fingerprint, pair_settings


class RunOptions(NamedTuple):
    """What :func:`execute` needs of a command line."""

    out: Path
    seeds: list[int]
    device: Any  # the first device; the others of its platform follow
    num_devices: int | None  # devices to split the seeds over (None: all of the platform)
    resume: bool
    overwrite: bool
    step_timing_calls: int
    label: str | None  # None: default_label()
    cache_dir: str  # recorded in the manifest
    progress: bool = True


_BUILT: dict[str, tuple[Any, Any]] = {}


def build(pair: Pair):
    """``(task, controller)``; raises the library's ``ValueError``/``TypeError``.

    Built once per process and settings (building a task traces an MJX step).
    """
    import tasks as task_registry
    from into_jax import methods

    key = dumps([pair.task, pair.method, pair.overrides, pair.task_overrides], sort_keys=True)
    if key not in _BUILT:
        task = task_registry.get(pair.task, **pair.task_overrides)
        _BUILT[key] = (task, methods.make_controller(pair.method, task, **pair.overrides))
    return _BUILT[key]


def validate_pairs(parser, pairs: Sequence[Pair], seeds: Sequence[int]) -> dict[str, dict]:
    """Builds every task and controller once; a bad setting exits 2 with its message."""
    settings = {}
    for pair in pairs:
        try:
            task, _ = build(pair)
        except (ValueError, TypeError) as err:
            parser.error(f"{pair.task} / {pair.label}: {err}")
        settings[pair.key] = pair_settings(pair, task, seeds)
    names = [p.part_name for p in pairs]
    if len(set(names)) != len(names):
        parser.error("two (task, method) pairs map to the same part file name")
    return settings


# Compiled programs of this process, keyed by the pair's settings (without the seed
# values), the number of seeds and the device (see the module docstring).
_PROGRAMS: dict[tuple, tuple[Any, float]] = {}
_STEPS: dict[tuple, tuple[Any, float]] = {}


def _program_key(settings: dict, n_seeds: int, device: Any, n_devices: int = 1) -> tuple:
    return (fingerprint({**settings, "seeds": None}), n_seeds, str(device), n_devices)


def time_mpc_step(step, controller, x0, key, calls: int) -> float:
    """Median wall time of ``calls`` calls of the jitted MPC ``step`` (after warm-up)."""
    import jax
    import numpy as np

    keys = jax.random.split(key, calls + 1)
    out = jax.block_until_ready(step(controller.init(), x0, keys[0]))  # warm-up
    _, state, _, x = out
    times = []
    for i in range(calls):
        t0 = time.perf_counter()
        out = jax.block_until_ready(step(state, x, keys[i + 1]))
        times.append(time.perf_counter() - t0)
        _, state, _, x = out
    return float(np.median(times))


def run_pair(
    pair: Pair,
    seeds: Sequence[int],
    settings: dict,
    step_calls: int,
    device: Any = None,
    devices: Sequence[Any] | None = None,
) -> list[dict]:
    """Runs all seeds of ``pair`` as one compiled program; one record per episode.

    With several ``devices`` the seeds are split over them
    (:func:`into_jax.sharding.run_episodes_sharded`); one device runs ``run_episodes``.
    """
    import jax
    import numpy as np

    from into_jax import mpc
    from into_jax.sharding import run_episodes_sharded

    task, controller = build(pair)
    num_steps = task.episode_steps
    x0s, keys = mpc.seed_inputs(task, list(seeds))
    devices = list(devices) if devices else [device if device is not None else jax.devices()[0]]
    n_dev = len(devices)
    pkey = _program_key(settings, len(seeds), device, n_dev)
    reused = pkey in _PROGRAMS
    if not reused:
        fn = jax.jit(
            lambda x0s, keys: run_episodes_sharded(
                task, controller, x0s, keys, num_steps, devices=devices
            )
        )
        t0 = time.perf_counter()
        compiled = fn.lower(x0s, keys).compile()
        _PROGRAMS[pkey] = (compiled, time.perf_counter() - t0)
    compiled, compile_s = _PROGRAMS[pkey]
    t0 = time.perf_counter()
    result = jax.block_until_ready(compiled(x0s, keys))
    batch_s = time.perf_counter() - t0
    result = jax.device_get(result)

    median_step = step_compile = None
    if step_calls > 0:
        skey = _program_key(settings, 1, device)
        if skey not in _STEPS:
            step = mpc.make_mpc_step(task, controller)
            t0 = time.perf_counter()
            jax.block_until_ready(step(controller.init(), x0s[0], keys[0]))
            _STEPS[skey] = (step, time.perf_counter() - t0)
        step, step_compile = _STEPS[skey]
        median_step = time_mpc_step(step, controller, x0s[0], keys[0], step_calls)

    steps = np.asarray(result.steps)
    max_steps = max(int(steps.max()), 1)
    hyper = settings["hyperparameters"]
    fp = fingerprint(settings)
    records = []
    for i, seed in enumerate(seeds):
        n = int(steps[i])
        rec = dict(
            task=pair.task,
            method=pair.method,
            label=pair.label,
            seed=int(seed),
            cost=float(result.total_cost[i]),
            success=bool(result.success[i]),
            steps=n,
            guard_steps=int(result.guard_steps[i]),
            plant_nonfinite=bool(result.plant_nonfinite[i]),
            failed=bool(result.failed[i]) if hasattr(result, "failed") else None,
            **weight_diagnostics(result.diagnostics, i, n),
            episode_steps=int(num_steps),
            horizon=int(task.horizon),
            dt=float(task.dt),
            num_samples=hyper.get("num_samples"),
            costs=getattr(task, "costs", None),
            planning_time_s=batch_s * n / max_steps,
            batch_time_s=batch_s,
            num_seeds_in_batch=len(seeds),
            compile_time_s=compile_s,
            compile_reused=reused,
            num_devices=n_dev,
            median_step_time_s=median_step,
            step_compile_time_s=step_compile,
            settings_fingerprint=fp,
        )
        if i == 0:
            rec["cost_curve"] = [float(c) for c in np.asarray(result.costs[i][:n])]
        records.append(rec)
    return records


def weight_diagnostics(diag, i: int, n: int) -> dict[str, float | None]:
    """Episode ``i``'s weight diagnostics over its ``n`` executed steps (None for a
    controller without weights): the fraction of greedy steps (the cheapest sample
    got the largest weight), the median ESS, and the medians of log10 of the spread
    of ``S/lambda`` and of the KL terms over the samples."""
    import numpy as np

    ess = np.asarray(diag.ess[i][:n], np.float64)
    if n == 0 or not np.any(np.isfinite(ess)):
        keys = ("greedy_frac", "ess_median", "log10_cost_range", "log10_prior_range")
        return dict.fromkeys(keys)

    def log10_median(values):
        v = np.asarray(values[i][:n], np.float64)
        v = v[np.isfinite(v)]
        return float(np.median(np.log10(np.maximum(v, 1e-30)))) if v.size else None

    return dict(
        greedy_frac=float(np.mean(np.asarray(diag.greedy[i][:n]))),
        ess_median=float(np.nanmedian(ess)),
        log10_cost_range=log10_median(diag.cost_range),
        log10_prior_range=log10_median(diag.prior_range),
    )


def default_label() -> str:
    import jax

    return "gpu" if jax.default_backend() in ("gpu", "cuda", "rocm") else jax.default_backend()


def device_list(parser, device: Any, num_devices: int | None) -> list[Any]:
    """``device`` first, then the other devices of its platform: ``num_devices`` of
    them (default all); a count out of range exits 2 naming ``--devices``."""
    import jax

    platform = getattr(device, "platform", None)
    available = jax.devices(platform) if platform else jax.devices()
    if num_devices is not None and not 1 <= num_devices <= len(available):
        parser.error(f"--devices: must be in 1..{len(available)}, got {num_devices}")
    ordered = [device, *[d for d in available if d != device]]
    return ordered[: num_devices or len(available)]


def execute(parser, opts: RunOptions, pairs: Sequence[Pair], argv: Sequence[str]) -> list[dict]:
    """Validates, runs the unfinished pairs (each part written as it finishes), reports."""
    import jax
    from tqdm import tqdm

    devices = device_list(parser, opts.device, opts.num_devices)
    settings = validate_pairs(parser, pairs, opts.seeds)
    out = opts.out
    done = store.finished_pairs(parser, out, pairs, settings, opts.resume, opts.overwrite)
    store.write_manifest(
        out,
        settings,
        argv,
        label=opts.label or default_label(),
        seeds=opts.seeds,
        devices_used=devices,
        step_timing_calls=opts.step_timing_calls,
        cache_dir=opts.cache_dir,
    )

    bar = tqdm(pairs, desc="into-bench", unit="pair", disable=not opts.progress, file=sys.stderr)
    for pair in bar:
        bar.set_postfix_str(pair.key)
        if pair.key in done:
            continue
        with jax.default_device(opts.device):
            records = run_pair(
                pair, opts.seeds, settings[pair.key], opts.step_timing_calls, opts.device, devices
            )
        store.write_part(out, pair, records)
    bar.close()
    n = store.rebuild_results(out)
    print(f"wrote {n} episodes to {out / 'results.jsonl'} (manifest: {out / 'manifest.json'})")
    keys = {p.key for p in pairs}
    records = store.read_jsonl(out / "results.jsonl")
    return [r for r in records if f"{r['task']}__{r['label']}" in keys]
