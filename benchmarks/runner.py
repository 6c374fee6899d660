"""Runs ``into-bench`` pairs: builds tasks and controllers, compiles each pair's
episode program once per process, and runs the unfinished pairs of a results folder.

Layering (no import circles): :mod:`into_jax_benchmarks.spec` <- :mod:`into_jax_benchmarks.store` <-
:mod:`into_jax_benchmarks.runner` <- :mod:`into_jax_benchmarks.cli`. This module imports
:mod:`into_jax_benchmarks.spec` (pairs, settings, fingerprints) and :mod:`into_jax_benchmarks.store`
(the folder); nothing here parses a command line: :func:`execute` takes a
:class:`RunOptions`.

The process keeps three caches, keyed by settings (never by seed values): built
``(task, controller)`` pairs (:data:`_BUILT`; building a task traces an MJX step),
compiled episode programs (:data:`_PROGRAMS`) and jitted MPC steps for step timing
(:data:`_STEPS`). Repeated runs in one process (tests, a ``--resume`` after a failure
caught in-process) reuse them instead of re-tracing MJX, which costs far more than
XLA's compile (and is not covered by the persistent compilation cache).

Variants in one program (``RunOptions.batch_variants``, on for ``ablate`` and, for
``run``, wherever the device is not a CPU): :func:`group_pairs` puts pairs whose
controllers are configurations of :func:`into_jax.sampling.sampler_controller` (the
methods with a ``sampler_form``: ``into``, ``mppi``, ``naive``, ``ps``, ``ilqg``,
``into-adaptive``) and agree on everything static (task and its config, episode
steps, seeds, iLQG's settings, every setting that is not a traced input) into one
group, of one method or several; :func:`run_group` runs a group as ONE compiled
program, a ``vmap`` over the variants of the seeds' episodes, with the settings that
differ traced (:func:`into_jax.sampling.batch_forms`; sample counts padded to the
largest). Each pair still gets its own part file and records, and its per-step time
from its own program (:func:`own_step_time`).

Compiles ahead (``RunOptions.compile_workers > 1``): the run's episode programs are
traced one after another and compiled in a pool of threads (:func:`prepare`), so that
their XLA compiles overlap on a machine with cores to spare (a GPU host).

Episodes in chunks (:func:`run_chunks`): every program (a pair's, or a group's) runs
its episodes as :func:`into_jax.mpc.advance_episodes` in chunks of control steps, the
chunk's length a traced argument of its one compiled program; after each chunk the
carry is saved in the results folder (:func:`into_jax_benchmarks.store.save_chunk`),
so a stop loses at most one chunk and ``--resume`` continues mid-episode.
:func:`stop_on_signals` makes SIGTERM stop a run as Ctrl-C does, each after the chunk
in flight is saved.

:class:`Watchdog` (``RunOptions.watchdog_minutes``) is a thread that reports a pair
with no progress (no pair, group or chunk started or finished) for that long, without
stopping it.
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import secrets
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from into_jax_benchmarks import spec, store
from into_jax_benchmarks.spec import Pair, dumps, fingerprint, pair_settings

# Minutes without progress before the watchdog reports (a compile, or one chunk of a
# fixed --chunk-steps, can take long between two progress points: ``--watchdog-minutes``).
DEFAULT_WATCHDOG_MINUTES = 60.0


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
    # group_pairs: variants (of one method or several) in one program; None: on wherever
    # the device is not a CPU (on a CPU the batch computes every variant's union).
    batch_variants: bool | None = False
    compile_workers: int = 1  # > 1: compile the episode programs ahead in threads
    watchdog_minutes: float = DEFAULT_WATCHDOG_MINUTES  # 0: no watchdog
    chunk_steps: int | None = None  # control steps per saved chunk (None: ~CHUNK_TARGET_S)


_BUILT: dict[str, tuple[Any, Any]] = {}


def build(pair: Pair):
    """``(task, controller)``; raises the library's ``ValueError``/``TypeError``.

    Built once per process and settings (building a task traces an MJX step).
    """
    from into_jax import methods
    from into_jax import tasks as task_registry

    for name, value in pair.task_overrides.items():
        found = _loose_item(value)
        if found is not None:  # NumPy would turn ["2", true] into numbers
            raise TypeError(
                f"{name}: expected numbers, got {value!r:.80}, which holds {found!r} (strings "
                "and bools are not converted)"
            )
    key = dumps([pair.task, pair.method, pair.overrides, pair.task_overrides], sort_keys=True)
    if key not in _BUILT:
        task = task_registry.get(pair.task, **pair.task_overrides)
        _BUILT[key] = (task, methods.make_controller(pair.method, task, **pair.overrides))
    return _BUILT[key]


def _loose_item(value: Any) -> Any:
    """The first string or bool inside the lists and tuples of ``value`` (not ``value``
    itself: a task's own checks name a bare one), else ``None``."""
    if type(value) not in (list, tuple):
        return None
    for item in value:
        if isinstance(item, (str, bool)):
            return item
        found = _loose_item(item)
        if found is not None:
            return found
    return None


def one_line(err: BaseException) -> str:
    """An exception as one line: its first non-empty line, at most 300 characters."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    text = lines[0] if lines else type(err).__name__
    return text if len(text) <= 300 else text[:297] + "..."


def validate_pairs(
    parser, pairs: Sequence[Pair], seeds: Sequence[int], devices: Sequence[Any] | None = None
) -> dict[str, dict]:
    """Builds every task and controller once; a bad setting exits 2 with its message.

    With ``devices`` (the seeds are split over them), a pair whose
    :func:`into_jax_benchmarks.spec.memory_estimate` exceeds the first device's memory
    (:func:`into_jax_benchmarks.spec.memory_problem`) exits 2 too, naming the setting to lower
    (``num_samples``, the episode budget) and the bytes, before anything is compiled.
    """
    settings = {}
    per_device = -(-len(seeds) // len(devices)) if devices else len(seeds)
    for pair in pairs:
        try:
            task, _ = build(pair)
        except (ValueError, TypeError) as err:
            parser.error(f"{pair.task} / {pair.label}: {one_line(err)}")
        if devices:
            hyper = spec.effective_hyperparameters(pair.method, task, pair.overrides)
            problem = spec.memory_problem(task, hyper, per_device, devices[0])
            if problem:
                parser.error(f"{pair.task} / {pair.label}: {problem}")
        settings[pair.key] = pair_settings(pair, task, seeds)
    names = [p.part_name for p in pairs]
    if len(set(names)) != len(names):
        parser.error("two (task, method) pairs map to the same part file name")
    return settings


# Compiled programs of this process, keyed by the pair's settings (without the seed
# values), the number of seeds and the device (see the module docstring). _PENDING holds
# the compiles started ahead in a thread pool (RunOptions.compile_workers > 1).
_PROGRAMS: dict[tuple, tuple[Any, float]] = {}
_STEPS: dict[tuple, tuple[Any, float]] = {}
_PENDING: dict[tuple, Any] = {}


def _program_key(settings: dict, n_seeds: int, device: Any, n_devices: int = 1) -> tuple:
    return (fingerprint({**settings, "seeds": None}), n_seeds, str(device), n_devices)


class Program(NamedTuple):
    """An episode program not yet compiled: its cache key, ``lower()`` (traces it) and
    the arguments it is called with."""

    key: tuple
    lower: Callable[[], Any]
    args: tuple


def compiled_program(program: Program, cache: dict | None = None) -> tuple[Any, float, bool]:
    """``(compiled, compile_s, reused)``: from this process's ``cache`` (episode
    programs by default), a compile started ahead (:func:`prepare`), or compiled now."""
    cache = _PROGRAMS if cache is None else cache
    reused = program.key in cache
    if not reused:
        pending = _PENDING.pop(program.key, None)
        if pending is not None:
            cache[program.key] = pending.result()
        else:
            t0 = time.perf_counter()
            compiled = program.lower().compile()
            cache[program.key] = (compiled, time.perf_counter() - t0)
    compiled, compile_s = cache[program.key]
    return compiled, compile_s, reused


def prepare(programs: Sequence[Program], workers: int) -> Any:
    """Traces ``programs`` one after another (tracing holds Python's lock) and compiles
    them in a pool of ``workers`` threads (XLA's compile releases it), so that their
    compiles overlap; returns the pool (shut it down when done). :func:`compiled_program`
    then waits for each."""
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="into-bench-compile")

    def compile_one(lowered, trace_s):
        t0 = time.perf_counter()  # in the thread: not counting the wait for a worker
        compiled = lowered.compile()
        return compiled, trace_s + time.perf_counter() - t0

    for program in programs:
        if program.key in _PROGRAMS or program.key in _STEPS or program.key in _PENDING:
            continue
        t0 = time.perf_counter()
        lowered = program.lower()
        if lowered is not None:  # None: a group that cannot be traced (run pair by pair)
            _PENDING[program.key] = pool.submit(compile_one, lowered, time.perf_counter() - t0)
    return pool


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


def own_step_time(
    pair: Pair, seeds: Sequence[int], settings: dict, step_calls: int, device: Any, platform: str
) -> tuple[float | None, float | None]:
    """``(median_step_s, step_compile_s)`` of ``pair``'s own jitted MPC step, compiled
    on its own (also where its episodes ran in a batch of variants): the honest
    per-step planning time. ``(None, None)`` for ``step_calls == 0``."""
    if step_calls <= 0:
        return None, None
    program = step_program(pair, seeds, settings, device, platform)
    step, step_compile, _ = compiled_program(program, _STEPS)
    _, controller = build(pair)
    x0, key = program.args[1:]
    return time_mpc_step(step, controller, x0, key, step_calls), step_compile


def step_program(
    pair: Pair, seeds: Sequence[int], settings: dict, device: Any, platform: str
) -> Program:
    """``pair``'s own jitted MPC step (:func:`into_jax.mpc.make_mpc_step`) from its first
    seed's start, not yet compiled (:func:`own_step_time` times it)."""
    from into_jax import mpc
    from into_jax.compiler import compiler_options

    task, controller = build(pair)
    x0s, keys = mpc.seed_inputs(task, list(seeds)[:1])
    step = mpc.make_mpc_step(task, controller, compiler_options=compiler_options(platform))
    args = (controller.init(), x0s[0], keys[0])
    key = ("step", *_program_key(settings, 1, device))
    return Program(key=key, lower=lambda: step.lower(*args), args=args)


def _devices_of(device: Any, devices: Sequence[Any] | None) -> list[Any]:
    import jax

    return list(devices) if devices else [device if device is not None else jax.devices()[0]]


# --------------------------------------------------------------------------------------
# Episodes in chunks of control steps
# --------------------------------------------------------------------------------------
# Seconds one chunk aims at where --chunk-steps is not given: a stop (SIGTERM, a
# timeout, a lost machine) loses at most about this much of a program's episodes.
CHUNK_TARGET_S = 30.0
# The first chunk's length where the chunk length follows the measured step time.
FIRST_CHUNK_STEPS = 10

_STARTS: dict[tuple, Any] = {}  # the jitted initial-carry functions, by program key


class ChunkProgram(NamedTuple):
    """The episodes of a pair or a group as one program run in chunks of control steps.

    Attributes:
      key: its cache key (:data:`_PROGRAMS`).
      lower: traces the chunk program ``(*inputs, carry, n) -> carry``
        (:func:`into_jax.mpc.advance_episodes`, split over devices), for
        :func:`compiled_program`; ``n`` is traced, so one compile serves every chunk.
      inputs: its first arguments (a group's traced columns; none for a pair).
      start: the carry before the first control step (host arrays).
      finish: a carry -> the ``EpisodeResult`` (host arrays, padding seeds dropped).
      episode_steps: the budget ``N``.
    """

    key: tuple
    lower: Callable[[], Any]
    inputs: tuple
    start: Callable[[], Any]
    finish: Callable[[Any], Any]
    episode_steps: int


class ChunkOptions(NamedTuple):
    """How :func:`run_chunks` runs a program's chunks.

    Attributes:
      out: the results folder; its ``chunks/<name>/`` gets the carry after every
        chunk (:func:`into_jax_benchmarks.store.save_chunk`). ``None``: nothing saved.
      steps: control steps per chunk; ``None``: a first chunk of
        :data:`FIRST_CHUNK_STEPS`, then as many as take about :data:`CHUNK_TARGET_S`
        at the step time measured in the chunk before.
      resume: continue from the newest saved chunk that matches the program.
      on_chunk: called with a line of progress after each chunk (the watchdog's beat).
    """

    out: Path | None = None
    steps: int | None = None
    resume: bool = False
    on_chunk: Callable[[str], None] | None = None


class Ran(NamedTuple):
    """What :func:`run_chunks` returns: the ``EpisodeResult`` (host arrays), the loop
    iterations run (``max_steps``), the episodes' wall time summed over all chunks,
    also those of earlier processes (``batch_s``), this process's compile
    (``compile_s``, ``reused``), the chunks run in all, their length (``None``:
    from the step time) and the step this process resumed at (0: none)."""

    result: Any
    max_steps: int
    batch_s: float
    compile_s: float
    reused: bool
    chunks: int
    chunk_steps: int | None
    resumed_from: int


def chunk_name(pairs: Sequence[Pair]) -> str:
    """The chunk folder's name of a program: its first pair's part stem, and ``+N``
    for ``N`` more variants."""
    more = f"+{len(pairs) - 1}" if len(pairs) > 1 else ""
    return spec.part_stem(pairs[0].key) + more


def _padded_inputs(task, seeds: Sequence[int], n_devices: int):
    """The seeds' ``x0s, keys``, padded to a multiple of ``n_devices``."""
    from into_jax import mpc
    from into_jax.sharding import pad_seeds, padded_size

    x0s, keys = mpc.seed_inputs(task, list(seeds))
    size = padded_size(len(seeds), n_devices)
    return pad_seeds(x0s, size), pad_seeds(keys, size)


def _carry_shapes(start, *args):
    """The carry's ``ShapeDtypeStruct``s, as host arrays of it have them (no weak
    types: the compiled program is called with host arrays)."""
    import jax

    return jax.tree.map(
        lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype), jax.eval_shape(start, *args)
    )


def _bound():
    import jax
    import jax.numpy as jnp

    return jax.ShapeDtypeStruct((), jnp.int32)


_FINISH: list[Any] = []


def _finished_result(carry, n_seeds: int, axis: int):
    """``finish_episode`` of a host carry, the padding seeds (beyond ``n_seeds`` on
    ``axis``) dropped."""
    import jax

    from into_jax import mpc

    if not _FINISH:
        _FINISH.append(jax.jit(mpc.finish_episode))
    result = jax.device_get(_FINISH[0](carry))
    index = (slice(None),) * axis + (slice(0, n_seeds),)
    return jax.tree.map(lambda a: a[index], result)


def _made_with(program: ChunkProgram, pairs, settings, devices, traced) -> dict:
    """What a program's chunk files must have been made by to be continued: the
    pairs' settings (seeds, hyperparameters, task config), the traced settings, the
    library's source, the versions and the device."""
    from into_jax.compiler import compiler_options

    dev = devices[0]
    return dict(
        pairs={p.key: fingerprint(settings[p.key]) for p in pairs},
        traced=list(traced),
        program=list(program.key[:2]),
        code=store.code_fingerprint(),
        versions={k: v for k, v in store.versions().items() if k != "python"},
        platform=dev.platform,
        device_kind=getattr(dev, "device_kind", str(dev)),
        num_devices=len(devices),
        compiler_options=compiler_options(dev.platform),
    )


def _say(line: str) -> None:
    print(f"into-bench: {line}", file=sys.stderr, flush=True)


def _unfinished(carry, N: int) -> bool:
    import numpy as np

    return bool(
        np.any((np.asarray(carry.t) < N) & ~np.asarray(carry.done) & ~np.asarray(carry.broken))
    )


def run_chunks(
    program: ChunkProgram,
    pairs: Sequence[Pair],
    settings: dict[str, dict],
    devices: Sequence[Any],
    chunks: ChunkOptions | None = None,
    traced: Sequence[str] = (),
) -> Ran:
    """Runs ``program``'s episodes to the end in chunks, saving the carry after each.

    The chunk program is compiled once (:func:`compiled_program`) and called once per
    chunk with the carry and the chunk's length; the carry comes back to the host
    after each chunk (bit for bit what it was on the device), is saved in
    ``chunks.out/chunks/<name>`` (:func:`into_jax_benchmarks.store.save_chunk`), and
    goes in again. A chunk and its save run with SIGINT/SIGTERM held
    (:func:`stop_on_signals`), so a stop loses nothing that was saved and the save
    in progress completes. With ``chunks.resume`` the newest saved chunk made by this
    program (:func:`_made_with`: the same settings, code, versions and device) is
    continued; a file that does not check out is reported in one line and skipped.
    """
    import jax
    import numpy as np

    chunks = chunks or ChunkOptions()
    compiled, compile_s, reused = compiled_program(program)
    N = program.episode_steps
    name = chunk_name(pairs)
    folder = None if chunks.out is None else store.chunk_folder(chunks.out, name)
    made_with = None if folder is None else _made_with(program, pairs, settings, devices, traced)
    carry = program.start()
    leaves, treedef = jax.tree.flatten(carry)
    elapsed, done_chunks, resumed = 0.0, 0, 0
    if folder is not None and chunks.resume and store.chunk_steps(folder):
        layout = [(a.shape, np.asarray(a).dtype.str) for a in leaves]
        found = store.load_chunk(folder, made_with, layout, report=_say)
        if found is None:
            _say(f"{name}: no saved chunk can be continued; its episodes start at step 0")
        else:
            carry = jax.tree.unflatten(treedef, found.leaves)
            elapsed = float(found.meta.get("elapsed_s", 0.0))
            done_chunks = int(found.meta.get("chunks", 0))
            resumed = found.step
            _say(f"{name}: continuing at step {found.step} of {N} ({found.path})")
    step = int(np.max(carry.t))
    n = min(chunks.steps or FIRST_CHUNK_STEPS, N)
    while _unfinished(carry, N):
        with _held_signals():
            t0 = time.perf_counter()
            out = jax.block_until_ready(compiled(*program.inputs, carry, np.int32(n)))
            dt = time.perf_counter() - t0
            carry = jax.device_get(out)
            elapsed += dt
            done_chunks += 1
            before, step = step, int(np.max(carry.t))
            if folder is not None and _unfinished(carry, N):
                meta = dict(
                    made_with=made_with,
                    fingerprint=fingerprint(made_with),
                    pairs=[p.key for p in pairs],
                    elapsed_s=elapsed,
                    chunks=done_chunks,
                    episode_steps=N,
                    saved=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                )
                try:
                    store.save_chunk(folder, step, jax.tree.leaves(carry), meta)
                except OSError as err:  # the episodes go on; only a stop would lose more
                    _say(
                        f"{name}: cannot save the chunk at step {step} in {folder}: "
                        f"{err.strerror or err}; the episodes go on (a stop now loses more "
                        "than one chunk)"
                    )
        if chunks.on_chunk is not None:
            chunks.on_chunk(f"{name}: step {step} of {N}")
        if chunks.steps is None and step > before:
            n = int(min(N, max(1, CHUNK_TARGET_S * (step - before) / max(dt, 1e-9))))
    result = program.finish(carry)
    return Ran(
        result=result,
        max_steps=max(int(np.asarray(result.steps).max()), 1),
        batch_s=elapsed,
        compile_s=compile_s,
        reused=reused,
        chunks=done_chunks,
        chunk_steps=chunks.steps,
        resumed_from=resumed,
    )


# --------------------------------------------------------------------------------------
# Stopping: SIGINT and SIGTERM
# --------------------------------------------------------------------------------------
class Terminated(KeyboardInterrupt):
    """SIGTERM (e.g. from ``timeout``): the run stops as for Ctrl-C, the chunk in
    progress saved, the lock released; the CLI exits with status 143."""


class _Signals:
    installed = False
    held = 0  # depth of _held_signals
    pending: int | None = None  # a signal that came while held


def _stop(signum: int) -> KeyboardInterrupt:
    import signal

    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _on_signal(signum, frame) -> None:
    if _Signals.held and _Signals.pending is None:
        _Signals.pending = signum  # raised once the chunk and its save are done
        return
    raise _stop(signum)  # not in a chunk, or a second signal: at once


@contextlib.contextmanager
def _held_signals():
    """Within, SIGINT and SIGTERM (where :func:`stop_on_signals` handles them) wait
    until the end, where they raise ``KeyboardInterrupt`` / :class:`Terminated`."""
    _Signals.held += 1
    try:
        yield
    finally:
        _Signals.held -= 1
    if not _Signals.held and _Signals.pending is not None:
        signum, _Signals.pending = _Signals.pending, None
        raise _stop(signum)


@contextlib.contextmanager
def stop_on_signals():
    """SIGINT raises ``KeyboardInterrupt`` and SIGTERM :class:`Terminated`, except
    during a chunk and its save (:func:`run_chunks`), where either waits for the save
    to finish. Python runs a handler between bytecodes only, so a signal that comes
    during a compile or a chunk takes effect when that call into XLA returns. Outside
    the main thread (where handlers cannot be set) this does nothing."""
    import signal

    if _Signals.installed or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig in old:
        signal.signal(sig, _on_signal)
    _Signals.installed = True
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        _Signals.installed, _Signals.pending, _Signals.held = False, None, 0


def pair_program(
    pair: Pair, seeds: Sequence[int], settings: dict, device: Any = None, devices=None
) -> ChunkProgram:
    """The episode program of ``pair``'s seeds, in chunks (:func:`run_pair` runs it)."""
    import jax

    from into_jax import mpc
    from into_jax.compiler import compiler_options
    from into_jax.sharding import advance_episodes_sharded

    task, controller = build(pair)
    devices = _devices_of(device, devices)
    x0s, keys = _padded_inputs(task, seeds, len(devices))
    N = task.episode_steps
    key = ("chunk", *_program_key(settings, len(seeds), device, len(devices)))
    if key not in _STARTS:
        _STARTS[key] = jax.jit(lambda x0s, keys: mpc.start_episodes(task, controller, x0s, keys, N))
    start = _STARTS[key]
    fn = jax.jit(
        lambda carry, n: advance_episodes_sharded(task, controller, carry, n, devices=devices),
        compiler_options=compiler_options(devices[0].platform),
    )
    S = len(seeds)
    return ChunkProgram(
        key=key,
        lower=lambda: fn.lower(_carry_shapes(start, x0s, keys), _bound()),
        inputs=(),
        start=lambda: jax.device_get(start(x0s, keys)),
        finish=lambda carry: _finished_result(carry, S, axis=0),
        episode_steps=N,
    )


def run_pair(
    pair: Pair,
    seeds: Sequence[int],
    settings: dict,
    step_calls: int,
    device: Any = None,
    devices: Sequence[Any] | None = None,
    chunks: ChunkOptions | None = None,
) -> list[dict]:
    """Runs all seeds of ``pair`` as one compiled program, in chunks of control steps
    (``chunks``: their length, and where they are saved and resumed; default: one
    chunk, nothing saved); one record per episode.

    With several ``devices`` the seeds are split over them
    (:func:`into_jax.sharding.advance_episodes_sharded`); one device runs
    ``advance_episodes``.
    """
    from into_jax.compiler import compiler_options

    task, _ = build(pair)
    devices = _devices_of(device, devices)
    program = pair_program(pair, seeds, settings, device, devices)
    ran = run_chunks(program, [pair], {pair.key: settings}, devices, chunks)
    platform = devices[0].platform
    median_step, step_compile = own_step_time(pair, seeds, settings, step_calls, device, platform)
    return episode_records(
        pair,
        task,
        seeds,
        settings,
        ran.result,
        max_steps=ran.max_steps,
        batch_s=ran.batch_s,
        compile_s=ran.compile_s,
        reused=ran.reused,
        n_dev=len(devices),
        median_step=median_step,
        step_compile=step_compile,
        compiler_options=compiler_options(platform),
        chunked=ran,
    )


def episode_records(
    pair: Pair,
    task: Any,
    seeds: Sequence[int],
    settings: dict,
    result: Any,
    *,
    max_steps: int,
    batch_s: float,
    compile_s: float,
    reused: bool,
    n_dev: int,
    median_step: float | None,
    step_compile: float | None,
    traced: Sequence[str] = (),
    batched_variants: int = 1,
    compiler_options: dict | None = None,
    chunked: Ran | None = None,
) -> list[dict]:
    """One record per seed of ``pair`` from its ``EpisodeResult`` (host arrays,
    leading axis the seeds); ``max_steps``: the loop iterations the batch ran;
    ``compiler_options``: the XLA options the episode program was compiled with;
    ``chunked``: how its chunks ran (:func:`run_chunks`).

    Times: ``planning_time_s`` is the episode program's wall time per loop iteration
    times the episode's steps, the program's share (``planning_time_shared``: true
    where several methods shared the program, ``batched_variants > 1``);
    ``own_planning_time_s`` is the method's own MPC step's median
    (``median_step_time_s``, :func:`own_step_time`) times its steps, ``None`` where
    the step was not timed."""
    import numpy as np

    steps = np.asarray(result.steps)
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
            nominal_reused_steps=int(result.nominal_reused_steps[i]),
            plant_nonfinite=bool(result.plant_nonfinite[i]),
            failed=bool(result.failed[i]),
            **weight_diagnostics(result.diagnostics, i, n),
            episode_steps=int(task.episode_steps),
            horizon=int(task.horizon),
            dt=float(task.dt),
            num_samples=hyper.get("num_samples"),
            costs=getattr(task, "costs", None),
            # How the RK4 stages were compiled: it changes compile and step times only.
            rk4_stages=getattr(task, "rk4_stages", None),
            # XLA options of the episode program (into_jax.compiler_options): compile
            # and step times only.
            compiler_options=dict(compiler_options or {}),
            planning_time_s=batch_s * n / max_steps,
            batch_time_s=batch_s,
            num_seeds_in_batch=len(seeds),
            compile_time_s=compile_s,
            compile_reused=reused,
            batched_variants=batched_variants,
            traced_hyperparameters=list(traced),
            num_devices=n_dev,
            median_step_time_s=median_step,
            step_compile_time_s=step_compile,
            own_planning_time_s=None if median_step is None else median_step * n,
            planning_time_shared=batched_variants > 1,
            chunks_run=None if chunked is None else chunked.chunks,
            chunk_steps=None if chunked is None else chunked.chunk_steps,
            resumed_from_step=None if chunked is None else chunked.resumed_from,
            settings_fingerprint=fp,
        )
        if i == 0:
            rec["cost_curve"] = [float(c) for c in np.asarray(result.costs[i][:n])]
        records.append(rec)
    return records


# --------------------------------------------------------------------------------------
# Variants in one program
# --------------------------------------------------------------------------------------
_FORMS: dict[str, dict | None] = {}


def pair_form(pair: Pair) -> dict | None:
    """The :func:`into_jax.sampling.sampler_controller` keywords of ``pair``'s
    controller, completed with the defaults (``None``: not a sampler configuration,
    e.g. ``cem``, ``gradshoot``). Computed once per process and pair."""
    from into_jax import methods, sampling

    if pair.key not in _FORMS:
        task, _ = build(pair)
        params = methods.hyperparameters(pair.method, task, **pair.overrides)
        form = methods.sampler_form(pair.method, methods.factory_arguments(pair.method, params))
        _FORMS[pair.key] = None if form is None else sampling.complete_form(form)
    return _FORMS[pair.key]


def _static_key(pair: Pair, settings: dict, any_count: bool = False) -> str | None:
    """What pairs of one program must share (``None``: the pair runs alone): the task
    and its config, the sample count (``any_count``: not), and every setting of the
    sampler form that cannot be traced.

    Variants of different sample counts share no program: padded to the largest, the
    smaller ones would cost as much as it (on a GPU the batch leaves the latency-bound
    regime). The iLQG variant (``plan_from_ilqg``) uses no samples and joins any."""
    from into_jax.sampling import traced_form

    form = pair_form(pair)
    if form is None:
        return None
    static = {}
    for k, v in form.items():
        if k == "num_samples":
            static[k] = "<any>" if any_count else v
        elif traced_form(k, v) is not None:
            static[k] = "<traced>"
        else:
            static[k] = v._asdict() if hasattr(v, "_asdict") else v
    # Not the seeds: a run's pairs share them, and programs are not keyed by seed values.
    keep = ("task", "task_config", "episode_steps", "horizon", "dt")
    return dumps({**{k: settings[k] for k in keep}, "form": static}, sort_keys=True)


def varying_keys(pairs: Sequence[Pair], settings: dict[str, dict] | None = None) -> tuple:
    """The sampler settings whose values differ among ``pairs`` (sorted): the traced
    inputs of their shared program (``num_active`` where their sample counts differ)."""
    from into_jax.sampling import batch_forms

    return tuple(sorted(batch_forms([pair_form(p) for p in pairs])[1]))


def group_pairs(pairs: Sequence[Pair], settings: dict[str, dict]) -> list[list[Pair]]:
    """``pairs`` in groups that can share one program, in order of first appearance.

    Pairs whose controllers are configurations of the sampler (any of ``into``,
    ``into[paper]``, ``mppi``, ``naive``, ``ps``, ``ilqg``, ``into-adaptive``) and
    agree on everything that cannot be traced and on the sample count
    (:func:`_static_key`; ``ilqg`` joins the first group of its task) form a group;
    every other pair (and a group whose pairs do not differ at all) is a group of one.
    """
    buckets: dict[str, list[Pair]] = {}
    counted: dict[str, str] = {}  # a bucket's key without its count -> the bucket
    for pair in pairs:
        key = _static_key(pair, settings[pair.key])
        if key is None:
            buckets["\0" + pair.key] = [pair]
            continue
        loose = _static_key(pair, settings[pair.key], any_count=True)
        if pair_form(pair)["plan_from_ilqg"] is True and loose in counted:
            key = counted[loose]  # the iLQG variant rides in the first matching batch
        else:
            counted.setdefault(loose, key)
        buckets.setdefault(key, []).append(pair)
    groups: list[list[Pair]] = []
    for group in buckets.values():
        if len(group) > 1 and varying_keys(group, settings):
            groups.append(group)
        else:
            groups += [[p] for p in group]
    return groups


class BatchUnsupported(Exception):
    """A group's program could not be built with traced settings (e.g. a check that
    needs a concrete value); :func:`execute` then runs its pairs one by one."""


def group_program(
    pairs: Sequence[Pair],
    seeds: Sequence[int],
    settings: dict[str, dict],
    device=None,
    devices=None,
) -> tuple[ChunkProgram, tuple[str, ...], dict]:
    """The one episode program of a group's variants x seeds, in chunks; the traced
    settings and their columns (one value per variant). Its carry's leaves have the
    leading axes ``[variants, seeds]``."""
    import jax
    import jax.numpy as jnp

    from into_jax import mpc, sampling
    from into_jax.compiler import compiler_options
    from into_jax.sharding import advance_episodes_sharded

    task, _ = build(pairs[0])
    static, columns = sampling.batch_forms([pair_form(p) for p in pairs])
    cols = {k: jnp.asarray(v) for k, v in columns.items()}
    traced = tuple(sorted(cols))
    devices = _devices_of(device, devices)
    x0s, keys = _padded_inputs(task, seeds, len(devices))
    N = task.episode_steps

    def controller(row):
        return sampling.sampler_controller(task, **static, **row)

    fp = fingerprint({"static": _static_key(pairs[0], settings[pairs[0].key]), "traced": traced})
    key = ("chunk-variants", fp, len(pairs), len(seeds), str(device), len(devices))
    if key not in _STARTS:
        _STARTS[key] = jax.jit(
            lambda cols, x0s, keys: jax.vmap(
                lambda row: mpc.start_episodes(task, controller(row), x0s, keys, N)
            )(cols)
        )
    start = _STARTS[key]

    def advance(cols, carry, n):
        return jax.vmap(
            lambda row, c: advance_episodes_sharded(task, controller(row), c, n, devices=devices)
        )(cols, carry)

    fn = jax.jit(advance, compiler_options=compiler_options(devices[0].platform))

    def lower():
        try:
            return fn.lower(cols, _carry_shapes(start, cols, x0s, keys), _bound())
        except (ValueError, TypeError) as err:  # a check that traced values cannot pass
            raise BatchUnsupported(f"{pairs[0].key} and its variants: {err}") from err

    program = ChunkProgram(
        key=key,
        lower=lower,
        inputs=(cols,),
        start=lambda: jax.device_get(start(cols, x0s, keys)),
        finish=lambda carry: _finished_result(carry, len(seeds), axis=1),
        episode_steps=N,
    )
    return program, traced, cols


def run_group(
    pairs: Sequence[Pair],
    seeds: Sequence[int],
    settings: dict[str, dict],
    step_calls: int,
    device: Any = None,
    devices: Sequence[Any] | None = None,
    on_records: Callable[[Pair, list[dict]], None] | None = None,
    chunks: ChunkOptions | None = None,
) -> list[dict]:
    """Runs the variants ``pairs`` (a group of :func:`group_pairs`, of one method or
    several) x ``seeds`` as one compiled program in chunks (``chunks``, as for
    :func:`run_pair`): ``vmap`` over the variants of the seeds' episodes (split over
    ``devices`` as :func:`run_pair` does), one
    :func:`into_jax.sampling.sampler_controller` with the differing settings traced
    (:func:`into_jax.sampling.batch_forms`).

    Each pair's records are those :func:`run_pair` writes, plus ``batched_variants``
    and ``traced_hyperparameters``; ``compile_time_s``, ``batch_time_s`` and
    ``planning_time_s`` are the group's (the loop runs until the slowest episode of
    all variants), marked ``planning_time_shared``. Step timing (``step_calls > 0``)
    compiles and times each pair's own MPC step (:func:`own_step_time`), so the
    per-step time and ``own_planning_time_s`` are the method's, not the batch's.
    ``on_records(pair, records)`` is called as each pair's records are ready;
    returns all records.
    """
    import jax

    from into_jax.compiler import compiler_options

    task, _ = build(pairs[0])
    devices = _devices_of(device, devices)
    program, traced, _ = group_program(pairs, seeds, settings, device, devices)
    ran = run_chunks(program, pairs, settings, devices, chunks, traced)
    platform = devices[0].platform
    records = []
    for v, pair in enumerate(pairs):
        median_step, step_compile = own_step_time(
            pair, seeds, settings[pair.key], step_calls, device, platform
        )
        recs = episode_records(
            pair,
            task,
            seeds,
            settings[pair.key],
            jax.tree.map(lambda a, v=v: a[v], ran.result),
            max_steps=ran.max_steps,
            batch_s=ran.batch_s,
            compile_s=ran.compile_s,
            reused=ran.reused,
            n_dev=len(devices),
            median_step=median_step,
            step_compile=step_compile,
            traced=traced,
            batched_variants=len(pairs),
            compiler_options=compiler_options(platform),
            chunked=ran,
        )
        if on_records is not None:
            on_records(pair, recs)
        records += recs
    return records


def weight_diagnostics(diag, i: int, n: int) -> dict[str, float | None]:
    """Episode ``i``'s weight diagnostics over its ``n`` executed steps (None for a
    controller without weights): the fraction of greedy steps (the cheapest sample
    got the largest weight), the median ESS, the medians of log10 of the spread of
    ``S/lambda`` and of the KL terms over the samples; who decided: the fraction of
    steps whose heaviest sample was the previous-plan candidate, the ``u_iLQG``
    candidate, a sample from ``q`` or from ``C``, the fraction where the KL and
    proposal terms moved the pick off ``argmin S``, the median share of the
    log-weights' spread from those terms, and the median ``beta`` used."""
    import numpy as np

    ess = np.asarray(diag.ess[i][:n], np.float64)
    keys = ("greedy_frac", "ess_median", "log10_cost_range", "log10_prior_range")
    keys += tuple(f"won_by_{k}_frac" for k in WINNER_KINDS)
    keys += ("pick_changed_frac", "kl_share_median", "beta_median")
    if n == 0 or not np.any(np.isfinite(ess)):
        return dict.fromkeys(keys)

    def log10_median(values):
        v = np.asarray(values[i][:n], np.float64)
        v = v[np.isfinite(v)]
        return float(np.median(np.log10(np.maximum(v, 1e-30)))) if v.size else None

    def median(values):
        v = np.asarray(values[i][:n], np.float64)
        v = v[np.isfinite(v)]
        return float(np.median(v)) if v.size else None

    kinds = np.asarray(diag.winner_kind[i][:n])
    out = dict(
        greedy_frac=float(np.mean(np.asarray(diag.greedy[i][:n]))),
        ess_median=float(np.nanmedian(ess)),
        log10_cost_range=log10_median(diag.cost_range),
        log10_prior_range=log10_median(diag.prior_range),
    )
    for code, name in enumerate(WINNER_KINDS):
        out[f"won_by_{name}_frac"] = float(np.mean(kinds == code))
    out["pick_changed_frac"] = float(np.mean(np.asarray(diag.pick_changed[i][:n])))
    out["kl_share_median"] = median(diag.kl_share)
    out["beta_median"] = median(diag.beta)
    return out


# The kinds of sample slot (into_jax.sampler.KIND_NAMES), as the records name them.
WINNER_KINDS = ("previous", "ilqg", "q", "c")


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


# --------------------------------------------------------------------------------------
# The watchdog
# --------------------------------------------------------------------------------------
# How often the watchdog looks, in seconds (at most; tests make it small).
WATCHDOG_POLL_S = 30.0


class Watchdog:
    """A daemon thread that reports when :meth:`beat` has not been called for
    ``minutes`` (``0``: no thread): one line on stderr naming what is running, and
    the Python stacks of all threads (``faulthandler``) in a new file in ``out``.
    It never stops the run; while the stall lasts it reports again every ``minutes``.

    Progress is a beat: a pair (or a group of variants) starting or finishing, or a
    chunk of its episodes done. A pair's compile and each chunk run inside XLA without
    a beat, so ``minutes`` must exceed the longest compile or chunk.
    """

    def __init__(self, out: Path, minutes: float):
        self.out = out
        self.limit_s = 60.0 * minutes
        self.reports: list[Path] = []  # stack files written
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.beat("starting")

    def beat(self, what: str) -> None:
        """Progress: ``what`` (e.g. a pair's key) is what runs from now on."""
        with self._lock:
            self._what, self._since, self._due = what, time.monotonic(), self.limit_s

    def __enter__(self) -> Watchdog:
        if self.limit_s > 0:
            self._thread = threading.Thread(target=self._watch, name="into-bench-watchdog")
            self._thread.daemon = True
            self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()

    def _watch(self) -> None:
        while not self._stop.wait(min(WATCHDOG_POLL_S, self.limit_s / 2)):
            with self._lock:
                what, idle, due = self._what, time.monotonic() - self._since, self._due
                if idle >= due:
                    self._due += self.limit_s  # the next report, if the stall lasts
            if idle >= due:
                self._report(what, idle)

    def _report(self, what: str, idle_s: float) -> None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = self.out / f"watchdog-{stamp}-{os.getpid()}-{secrets.token_hex(3)}.txt"
        try:
            with open(path, "x", encoding="utf-8") as f:
                f.write(f"into-bench watchdog: no progress in {what} for {idle_s / 60:.1f} min\n")
                f.flush()
                faulthandler.dump_traceback(file=f, all_threads=True)
            where = f"Python stacks of all threads: {path}"
            self.reports.append(path)
        except OSError as err:
            where = f"could not write the stacks to {path}: {err.strerror or err}"
        print(
            f"into-bench: watchdog: {what} has made no progress for {idle_s / 60:.1f} minutes "
            f'(not stopped; a stall? see docs/PERF.md, "The CPU hang"); {where}',
            file=sys.stderr,
            flush=True,
        )


# --------------------------------------------------------------------------------------
# A whole run
# --------------------------------------------------------------------------------------
class RunFailed(Exception):
    """A pair failed while it ran (``pair``: its key; the cause is ``__cause__``)."""

    def __init__(self, pair: str, err: BaseException):
        super().__init__(f"{pair}: {type(err).__name__}: {one_line(err)}")
        self.pair = pair


def execute(
    parser,
    opts: RunOptions,
    pairs: Sequence[Pair],
    argv: Sequence[str],
    lock: store.FolderLock | None = None,
) -> list[dict]:
    """Validates, runs the unfinished pairs (each part written as it finishes), reports.

    Everything that can be checked before compiling is checked before the folder is
    created: the devices, every task and controller (and their memory estimate), the
    parts already there. Only then ``lock`` (a :class:`into_jax_benchmarks.store.FolderLock`
    the caller entered; default: one taken here) creates the folder and takes the
    lock. With ``opts.batch_variants`` the unfinished pairs run in the groups of
    :func:`group_pairs` (:func:`run_group`); a group of one runs as :func:`run_pair`.

    Raises:
      RunFailed: a pair raised while it ran (its finished predecessors are on disk).
      into_jax_benchmarks.store.FolderError: a write into the folder failed (the message says
        where the episodes went).
    """
    with contextlib.ExitStack() as stack:
        if lock is None:
            lock = stack.enter_context(store.FolderLock(parser, opts.out))
        dog = stack.enter_context(Watchdog(opts.out, opts.watchdog_minutes))
        return _execute(parser, opts, pairs, argv, dog, lock)


def _programs_of(groups, opts: RunOptions, settings, devices) -> list[Program]:
    """The episode programs of ``groups`` (a group that cannot be traced is left out:
    it falls back to its pairs when it runs), then the pairs' own step programs where
    steps are timed."""
    programs, steps = [], []
    platform = devices[0].platform
    for group in groups:
        if opts.step_timing_calls > 0:
            steps += [
                step_program(p, opts.seeds, settings[p.key], opts.device, platform) for p in group
            ]
        if len(group) == 1:
            p = group[0]
            programs.append(pair_program(p, opts.seeds, settings[p.key], opts.device, devices))
            continue
        program = group_program(group, opts.seeds, settings, opts.device, devices)[0]
        programs.append(program._replace(lower=_or_none(program.lower)))
    return programs + steps


def _forget_chunks(out: Path, pairs: Sequence[Pair]) -> None:
    """Deletes a finished program's chunk files (its parts are written)."""
    try:
        store.remove_chunks(out, chunk_name(pairs))
    except OSError as err:
        _say(f"cannot delete {store.chunk_folder(out, chunk_name(pairs))}: {err.strerror or err}")


def _or_none(lower):
    def wrapped():
        try:
            return lower()
        except BatchUnsupported:
            return None

    return wrapped


def _execute(
    parser, opts: RunOptions, pairs, argv, dog: Watchdog, lock: store.FolderLock
) -> list[dict]:
    import jax
    from tqdm import tqdm

    devices = device_list(parser, opts.device, opts.num_devices)
    dog.beat("building the tasks and controllers")
    settings = validate_pairs(parser, pairs, opts.seeds, devices)
    out = opts.out
    args = (parser, out, pairs, settings, opts.resume, opts.overwrite)
    store.finished_pairs(*args, prepare=False)  # the checks, before anything is created
    lock.acquire()
    done = store.finished_pairs(*args)
    try:
        store.write_manifest(
            out,
            settings,
            argv,
            label=opts.label or default_label(),
            seeds=list(opts.seeds),
            devices_used=devices,
            step_timing_calls=opts.step_timing_calls,
            cache_dir=opts.cache_dir,
        )
    except OSError as err:
        raise store.FolderError(
            f"cannot write {out / 'manifest.json'}: {err.strerror or err} (nothing has run)"
        ) from err
    seeds = list(opts.seeds)

    todo = [p for p in pairs if p.key not in done]
    batch = opts.batch_variants
    if batch is None:
        batch = getattr(opts.device, "platform", "cpu") != "cpu"
    groups = group_pairs(todo, settings) if batch else [[p] for p in todo]
    pool = None
    if opts.compile_workers > 1 and groups:
        dog.beat(f"tracing {len(groups)} programs to compile them in threads")
        with jax.default_device(opts.device):
            pool = prepare(_programs_of(groups, opts, settings, devices), opts.compile_workers)
    bar = tqdm(
        total=len(pairs),
        initial=len(pairs) - len(todo),
        desc="into-bench",
        unit="pair",
        disable=not opts.progress,
        file=sys.stderr,
    )

    def finished(pair: Pair, records: list[dict]) -> None:
        store.write_part(out, pair, records)
        bar.update()
        dog.beat(f"what comes after {pair.key}")

    def beat(line: str) -> None:
        dog.beat(line)
        bar.set_postfix_str(line)

    chunks = ChunkOptions(out=out, steps=opts.chunk_steps, resume=opts.resume, on_chunk=beat)

    def alone(pair: Pair) -> None:
        dog.beat(pair.key)
        step_calls = opts.step_timing_calls
        try:
            records = run_pair(
                pair, seeds, settings[pair.key], step_calls, opts.device, devices, chunks=chunks
            )
        except Exception as err:  # noqa: BLE001 - named with its pair; the parts stay
            raise RunFailed(pair.key, err) from err
        finished(pair, records)
        _forget_chunks(out, [pair])

    try:
        for group in groups:
            more = f" (and {len(group) - 1} more variants in one program)" if len(group) > 1 else ""
            bar.set_postfix_str(group[0].key + more)
            with jax.default_device(opts.device):
                if len(group) == 1:
                    alone(group[0])
                    continue
                dog.beat(group[0].key + more)
                try:
                    run_group(
                        group,
                        seeds,
                        settings,
                        opts.step_timing_calls,
                        opts.device,
                        devices,
                        on_records=finished,
                        chunks=chunks,
                    )
                    _forget_chunks(out, group)
                except BatchUnsupported as err:  # raised before anything ran
                    print(
                        f"into-bench: cannot batch the variants ({err}); running them one by one",
                        file=sys.stderr,
                    )
                    for pair in group:
                        alone(pair)
                except (store.FolderError, RunFailed):
                    raise
                except Exception as err:  # noqa: BLE001 - named with its group
                    raise RunFailed(group[0].key + more, err) from err
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown(wait=True)
    dog.beat("writing results.jsonl")
    try:
        n = store.rebuild_results(out)
        records = store.read_jsonl(out / "results.jsonl")
    except OSError as err:
        raise store.FolderError(
            f"cannot rebuild {out / 'results.jsonl'}: {err.strerror or err} (the parts are "
            "written; a --resume run rebuilds it)"
        ) from err
    print(f"wrote {n} episodes to {out / 'results.jsonl'} (manifest: {out / 'manifest.json'})")
    keys = {p.key for p in pairs}
    return [r for r in records if f"{r['task']}__{r['label']}" in keys]
