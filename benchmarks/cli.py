"""``into-bench``: run the paper's evaluation (Table I) and report it.

Subcommands::

    into-bench quick  [--out DIR] [--tasks T1,T2] [--seeds N]
    into-bench run    --tasks T1,T2|all --methods into,mppi,naive,ilqg|all --seeds N
                      (tasks: any registered one, ``all`` the paper's four; methods:
                      ``all`` the paper's four, then into-adaptive, ps, cem, gradshoot)
                      --out DIR [--episode-steps N] [--set key=value ...] [--resume]
                      [--devices N]   (seeds split over N devices; default all)
                      [--batch-variants] [--chunk-steps N] [--watchdog-minutes M]
    into-bench table  DIR [DIR ...] [--out FILE.md]
    into-bench plot   DIR [--out PLOTDIR]
    into-bench video  --task T --method M --seed S --out FILE.mp4 [--steps N]
    into-bench ablate --task T --seeds N --out DIR [--no-batch-variants]

Output of ``run`` (and ``quick``, ``ablate``) in ``DIR``:

* ``parts/<task>__<label>.jsonl`` -- one file per finished (task, method), written
  atomically (``.tmp`` then ``os.replace``) as soon as that pair finishes;
* ``results.jsonl`` -- all parts in ``DIR/parts`` concatenated (sorted by file
  name), rebuilt atomically after every pair; one JSON object per episode. A later
  ``--resume`` run with more tasks or methods adds its parts to the same folder;
  ``--overwrite`` starts the folder over;
* ``manifest.json`` -- versions, devices, git commit, command lines, the label, and
  per pair the full hyperparameters and task config;
* ``chunks/<program>/step-<N>.npz`` and ``.json`` -- while a program's episodes run:
  their carry after ``N`` loop iterations (see "Chunks" below), deleted once the
  program's parts are written.

Per-episode record fields: ``task``, ``method`` (registry name), ``label`` (the
method plus any ablation, e.g. ``into[k=0.5]``), ``seed``, ``cost`` (total running
cost until completion), ``success``, ``steps`` (control steps until completion or
the budget), ``guard_steps``, ``plant_nonfinite``, ``failed`` (the task's failure
criterion ended the episode; ``null`` where the library has none),
``episode_steps`` (the budget), ``planning_time_s``, ``batch_time_s``,
``compile_time_s``, ``median_step_time_s``, ``step_compile_time_s``, ``num_samples``,
``num_devices`` (devices the seeds were split over), ``compile_reused`` (the program
was compiled earlier in this process), ``batched_variants`` (how many pairs shared the
episode program: 1 unless ``--batch-variants``), ``traced_hyperparameters`` (the
hyperparameters that were traced inputs of that program, ``[]`` for 1),
``own_planning_time_s`` (the method's own step's median times its steps; ``null``
where not timed), ``planning_time_shared`` (``planning_time_s`` is a program's that
several methods shared), ``chunks_run``, ``chunk_steps`` (``null``: from the step
time), ``resumed_from_step`` (the step this run continued at, 0 if none) and, for the
first seed of each pair only, ``cost_curve`` (the running cost of each executed step,
``steps`` values).

Timing definitions. All seeds of one pair run as one compiled program, in chunks
(``jax.jit(vmap(advance_episode))``, called once per chunk). ``compile_time_s`` is the
wall time of ``.lower(...).compile()`` in the process that finished the episodes (a
hit of JAX's persistent compilation cache makes it small). ``batch_time_s`` is the
wall time of the compiled calls until ``block_until_ready``, summed over the chunks
(also those of an earlier, stopped run that ``--resume`` continued; saving a chunk is
not counted). Under ``vmap`` the while loop runs until the slowest seed is done, so an
episode's ``planning_time_s = batch_time_s * steps / max(steps)`` over the batch: the
batch's time per loop iteration times the episode's own step count.
``median_step_time_s`` is the median wall time of one jitted, unbatched MPC step
(:func:`into_jax.mpc.make_mpc_step`) over ``--step-timing-calls`` calls (default 20)
after a warm-up call, following seed 0's closed loop (0 disables it: ``null``).

Variants in one program (``--batch-variants``; on by default for ``ablate`` and
``quick``, where ``--no-batch-variants`` turns it off, and for ``run`` wherever the
device is not a CPU). Pairs whose controllers are configurations of the sampler
(``into``, ``mppi``, ``naive``, ``ps``, and ``ilqg`` with any of them) that agree on
everything static (task and its config, episode steps, seeds, ``num_samples``, iLQG's
settings) and differ only in settings that can be traced inputs (``lambda_``,
``beta``, ``k``, a scalar ``noise_sigma``, ``sample_around``, ``covariance``,
``candidates``, the method's switches) run as ONE compiled program, ``jit(vmap over
variants of vmap over seeds)``, e.g. all of ``ablate``'s variants of a task. Each pair
keeps its part file, its records (same per-episode values as a separate run up to
float rounding: traced settings take a few other code paths, e.g. a traced
``sample_around`` rolls the samples out apart from iLQG's line search) and its
fingerprint; ``--resume`` runs only
the missing pairs of a group. Timing is then the group's, not separable per
variant: ``compile_time_s`` is the shared program's (on every record of the group),
``batch_time_s`` the group's wall time, and ``planning_time_s = batch_time_s * steps /
max(steps)`` with the maximum over all the group's episodes. ``median_step_time_s``
times one step program of the group (the same traced inputs, compiled once) with each
variant's values: it can exceed a separate run's step (e.g. by the unmerged rollouts).
For per-variant timings run without ``--batch-variants``.

Table I's time (``into-bench table``) is each method's own: ``own_planning_time_s``
where the run timed the method's own MPC step (``--step-timing-calls``: its own program,
compiled ahead with ``--compile-workers``), else ``planning_time_s``, marked
"(shared)" where that is a shared program's (``planning_time_shared``).

Chunks (``--chunk-steps N``). Each program (a pair, or a group of variants) runs its
episodes in chunks of at most ``N`` control steps, one compiled program for every
chunk (the bound is a traced argument). After each chunk the carry of every episode
(states, the controllers' plans, PRNG keys, cost sums, the per-step rows, counters) is
saved in ``DIR/chunks/<first pair's part name>[+M]/step-<loop iterations>.npz``, the
arrays in the order of ``jax.tree.leaves``, beside ``.json``: the program's fingerprint
(the pairs' settings with the seeds, the traced settings, a hash of the library's
source, the versions, the device kind and count, the XLA options), the wall time so
far, and the npz's size and sha256. Both are written through a temporary file,
fsync'ed and renamed, the npz first; older chunk files go only once the new ones are
in. ``--resume`` continues each unfinished program from its newest chunk that checks
out: a chunk of another fingerprint, or whose files are not readable, truncated or of
another sha256, is named in one line and skipped (the one before it, else step 0, is
used). The results equal an unstopped run's bit for bit on the same device. Default:
a first chunk of 10 steps, then as many steps as take about 30 s at the step time
measured in the chunk before (``runner.CHUNK_TARGET_S``), so that a stop loses about
30 s of episodes whatever a step costs. A folder holding chunk files needs
``--resume`` or ``--overwrite`` (which deletes them).

Watchdog (``--watchdog-minutes M``, default 60; 0 turns it off). A thread notices when
no pair (or group) has started or finished, and no chunk of its episodes has ended,
for M minutes and then prints one line on stderr naming the pair (pointing to
``docs/PERF.md``, "The CPU hang") and writes the Python stacks of all threads to
``DIR/watchdog-<time>-<pid>-<hex>.txt``; the run goes on (while the stall lasts it
reports every M minutes). A compile and a chunk run inside XLA with no progress in
between: keep M above the longest compile and chunk (a fixed ``--chunk-steps`` of a
full-length CPU pair's budget can take about 40 minutes).

Concurrency and interruption. ``run`` (``quick``, ``ablate``) locks ``DIR`` for the
whole run (``fcntl.flock`` on ``DIR/.into-bench.lock``, which holds the owner's pid): a
second run into the same folder exits with status 2 and "DIR is in use by pid N",
before it builds any task. A run creates ``DIR`` and its lock file only once every
check has passed (:class:`into_jax_benchmarks.store.FolderLock`), so a refused run leaves no
folder behind. Temporary files carry the writer's pid and a random suffix
(``NAME.<pid>.<hex>.tmp``); a run's start removes only those whose process is gone. A
corrupt ``manifest.json`` is kept beside the new one as ``manifest.json.corrupt-<time>``
(with a message), never dropped silently. Ctrl-C (SIGINT) exits with status 130 and one
line naming the parts kept, the chunks saved and the ``--resume`` command; SIGTERM
(e.g. ``timeout``) does the same with status 143. During a chunk either waits for the
chunk and its save to finish (a second signal stops at once); during an XLA compile
or a chunk it takes effect only when that call returns (often tens of seconds on a
CPU): Python handles the signal between bytecodes, and the call is one call into XLA.

Errors and exit status. 2: a bad argument, one line from argparse, found before
anything is created: names (unknown, or one task or method label given twice),
values (checked, never converted: ``lambda_="0.1"`` is a string, refused), a key given
twice, a ``table --reference`` label the folders do not hold, ``--episode-steps`` with ``--set
task.episode_steps``, seeds beyond uint32, ``--out`` (empty, a file, not writable, a
full disk, a ``parts`` that is a file), ``video --fps``/``--camera``, and a pair whose
memory estimate (:func:`into_jax_benchmarks.spec.memory_estimate`) exceeds the device's. 1: a
failure after that (a pair that raises, a write that fails): one line on stderr saying
what failed, which parts are kept and the ``--resume`` command; episodes whose part
could not be written are saved in the system's temporary folder first (the line names
the file). Any other exception also gives one line (status 1); ``INTO_BENCH_DEBUG=1``
shows its traceback instead. 130: interrupted; 143: terminated (SIGTERM). A
compilation-cache folder that cannot be used (``INTO_JAX_CACHE_DIR`` naming a file) is no
error: the run goes on without the cache and says so on stderr. Files are written
atomically (:func:`into_jax_benchmarks.store.atomic_write`) but never over a folder,
device or FIFO: ``table --out /dev/null`` writes to the device in place.

Part files are named ``<task>__<label>.jsonl`` (characters outside
``[A-Za-z0-9._=+[]-]`` become ``_``); a name longer than 180 characters is cut and
ends in ``~<hash>`` of the full key (the records inside carry the label).

``--set`` takes ``method.key=value`` (a controller hyperparameter, e.g.
``into.lambda_=0.2``) or ``task.key=value`` (a task override, e.g.
``task.horizon=10``). Its values and those of method labels ``name[key=value,...]``
follow one rule (:func:`into_jax_benchmarks.spec.parse_value`): JSON (``0.2``, ``true``,
``[0.1,0.2]``, ``"schur"``), or else a bare word taken as a string (``schur``), so
``--set into.covariance=schur`` and ``--set 'into.covariance="schur"'`` are the same;
anything else exits with status 2 naming the item. Settings are checked by building
every task and controller before anything runs; a bad one exits with status 2.

Code layout (no import circles; each imports only those before it):
:mod:`into_jax_benchmarks.spec` (method labels, ``--set``, the run spec and its fingerprint,
the ablation design) <- :mod:`into_jax_benchmarks.store` (the results folder: lock, part
files, manifest, resume, JSON Lines) <- :mod:`into_jax_benchmarks.runner` (tasks,
controllers, the program caches, running the pairs) <- this module (argparse, the
subcommands, :func:`main`). The names other code imports from here are re-exported.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from into_jax_benchmarks import runner, spec, store
from into_jax_benchmarks.runner import (  # re-exported (tests and older scripts use cli.NAME)
    RunOptions,
    build,
    default_label,
    execute,
    run_pair,
    validate_pairs,
    weight_diagnostics,
)
from into_jax_benchmarks.spec import (  # re-exported
    MAX_PART_STEM,
    SEED_MAX,
    Pair,
    ablation_specs,
    dumps,
    effective_hyperparameters,
    fingerprint,
    method_pairs,
    pair_settings,
    parse_list,
    parse_method_spec,
    parse_sets,
    part_stem,
    safe_name,
    split_methods,
    to_jsonable,
)
from into_jax_benchmarks.store import (  # re-exported
    LOCK_NAME,
    FolderError,
    FolderLock,
    JsonlError,
    ManifestError,
    atomic_write,
    check_out_dir,
    check_record,
    kept_parts,
    load_manifest,
    load_results,
    lock_folder,
    make_out_dir,
    read_jsonl,
    read_jsonl_numbered,
    rebuild_results,
    remove_stale_tmp,
    special_kind,
    tmp_name,
    write_manifest,
)

__all__ = [
    "LOCK_NAME",
    "MAX_PART_STEM",
    "SEED_MAX",
    "COMMANDS",
    "CommandFailed",
    "FolderError",
    "FolderLock",
    "JsonlError",
    "ManifestError",
    "Pair",
    "RunOptions",
    "ablation_pairs",
    "ablation_specs",
    "atomic_write",
    "build",
    "build_parser",
    "check_camera",
    "check_out_dir",
    "check_record",
    "chunk_steps",
    "default_label",
    "dumps",
    "effective_hyperparameters",
    "execute",
    "fingerprint",
    "kept_parts",
    "load_manifest",
    "load_results",
    "lock_folder",
    "main",
    "make_out_dir",
    "method_pairs",
    "nonneg_int",
    "nonneg_minutes",
    "pair_settings",
    "parse_list",
    "parse_method_spec",
    "parse_sets",
    "part_stem",
    "positive_float",
    "positive_int",
    "read_jsonl",
    "read_jsonl_numbered",
    "rebuild_results",
    "remove_stale_tmp",
    "resume_command",
    "run_pair",
    "safe_name",
    "seed_int",
    "special_kind",
    "split_methods",
    "standard_pairs",
    "tmp_name",
    "to_jsonable",
    "validate_pairs",
    "weight_diagnostics",
    "write_manifest",
]

# A function of (task registry, method registry, task overrides, method overrides)
# that returns the run's pairs (exit 2 on a bad name); called with the folder locked.
PairsFn = Callable[..., list[Pair]]


# --------------------------------------------------------------------------------------
# Argument types
# --------------------------------------------------------------------------------------
def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {value}")
    return value


def seed_int(text: str) -> int:
    """A seed: an integer in ``0..SEED_MAX`` (seeds become uint32 PRNG keys)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an integer in 0..{SEED_MAX}, got {text!r}"
        ) from None
    if not 0 <= value <= SEED_MAX:
        raise argparse.ArgumentTypeError(
            f"must be an integer in 0..{SEED_MAX} (seeds are uint32), got {value}"
        )
    return value


# More calls than this only repeat the median (and the keys of a huge count fill memory).
MAX_STEP_TIMING_CALLS = 100_000


def step_calls(text: str) -> int:
    value = nonneg_int(text)
    if value > MAX_STEP_TIMING_CALLS:
        raise argparse.ArgumentTypeError(
            f"must be an integer in 0..{MAX_STEP_TIMING_CALLS}, got {value}"
        )
    return value


def chunk_steps(text: str) -> int:
    """``--chunk-steps``: control steps per saved chunk, an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an integer >= 1 (control steps per chunk), got {text!r}"
        ) from None
    if value < 1:
        raise argparse.ArgumentTypeError(
            f"must be an integer >= 1 (control steps per chunk), got {value}"
        )
    return value


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def nonneg_minutes(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number of minutes >= 0, got {text!r}"
        ) from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(
            f"must be a finite number of minutes >= 0 (0: off), got {text!r}"
        )
    return value


# --------------------------------------------------------------------------------------
# Subcommands
# --------------------------------------------------------------------------------------
def _common_run_args(p: argparse.ArgumentParser, seeds_default: int | None) -> None:
    if seeds_default is None:
        p.add_argument("--seeds", type=positive_int, required=True, help="number of seeds N")
    else:
        p.add_argument("--seeds", type=positive_int, default=seeds_default, help="seeds N")
    p.add_argument(
        "--first-seed",
        type=seed_int,
        default=0,
        help=f"seeds are FIRST..FIRST+N-1, all in 0..{SEED_MAX} (uint32)",
    )
    p.add_argument("--episode-steps", type=positive_int, help="episode budget (control steps)")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="method.key=VALUE or task.key=VALUE override (repeatable; VALUE: see below)",
    )
    p.add_argument("--resume", action="store_true", help="skip (task, method) pairs done in DIR")
    p.add_argument(
        "--overwrite",
        action="store_true",
        default=False,
        help="delete earlier results in DIR (quick: the default, unless --resume)",
    )
    p.add_argument(
        "--devices",
        type=positive_int,
        help="devices to split the seeds over (default: all visible devices)",
    )
    p.add_argument("--label", help="run label for the manifest (default: cpu / gpu)")
    p.add_argument(
        "--step-timing-calls",
        type=step_calls,
        default=20,
        help="calls of a jitted MPC step to time (median); 0 skips it",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--batch-variants",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="run the pairs of a task whose controllers are sampler configurations (into, "
        "mppi, naive, ps, ilqg, ...) and differ only in traceable settings as one compiled "
        "program (default: on for ablate and quick, and for run wherever the device is not "
        "a CPU)",
    )
    p.add_argument(
        "--compile-workers",
        type=positive_int,
        default=1,
        metavar="N",
        help="trace all the run's episode programs first and compile them in N threads "
        "at once (for a GPU host with cores to spare; default 1: one after another)",
    )
    p.add_argument(
        "--gpu-command-buffers",
        action="store_true",
        help=f"append {GPU_COMMAND_BUFFER_FLAGS!r} to XLA_FLAGS before JAX starts (XLA's "
        "command buffers for loops and conditionals on a GPU: fewer kernel launches)",
    )
    p.add_argument(
        "--chunk-steps",
        type=chunk_steps,
        metavar="N",
        help="run each episode program in chunks of N control steps, saving its episodes "
        "after each in DIR/chunks (a stop loses at most one chunk; --resume continues "
        f"mid-episode); default: chunks of about {runner.CHUNK_TARGET_S:g} s at the "
        "measured step time",
    )
    p.add_argument(
        "--watchdog-minutes",
        type=nonneg_minutes,
        default=runner.DEFAULT_WATCHDOG_MINUTES,
        metavar="M",
        help="report a pair with no progress for M minutes (stacks to DIR); 0: off "
        f"(default {runner.DEFAULT_WATCHDOG_MINUTES:g})",
    )


VALUES_EPILOG = """\
values of --set KEY=VALUE and of method labels NAME[key=value,...] (one rule):
  JSON                 0.2  1e-3  true  null  [0.1,0.2]  "schur"
  else a bare word     schur  authors  (a string: letters, digits, _ - .)
  anything else        an error naming the item (Python's True/False/None too)
examples:
  --set into.lambda_=0.2 --set into.covariance=schur --set 'task.Q=[2,2,0,0]'
  --methods 'into,into[k=0.5,covariance=schur],mppi[candidates=true]'
  a key given twice (in one label, or in two --set) is an error; so is a string where
  a number is expected (lambda_="0.1"): values are checked, never converted
"""
EXIT_EPILOG = """exit status: 0 done; 1 failed after the arguments were accepted (one line says what
failed, what was kept and how to go on); 2 a bad argument (before anything is
created); 130 interrupted (Ctrl-C; the finished parts and the last saved chunk are
kept, --resume continues); 143 the same for SIGTERM.
INTO_BENCH_DEBUG=1 shows the traceback of an unexpected error instead of one line.
"""
# The help formatting of the subcommands that take --set or method labels.
_WITH_VALUES = dict(
    epilog=VALUES_EPILOG + EXIT_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="into-bench",
        description="InTO benchmarks: the paper's Table I on MJX.",
        **_WITH_VALUES,
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser(
        "quick", help="cartpole, all four methods, a few seeds, on the CPU", **_WITH_VALUES
    )
    p.add_argument("--out", default=os.path.join("out", "quick"))
    p.add_argument("--tasks", default="cartpole")
    _common_run_args(p, seeds_default=3)
    # Quick must finish in minutes on a laptop CPU, where each MJX program costs about
    # a minute to compile: a 7 s budget (iLQG swings up in 4.5-5.7 s here), no second
    # program for step timing (time per step comes from the episode batch), the five
    # methods as one program (one compile instead of five: docs/PERF.md), and a fresh
    # folder each time.
    # (--overwrite's None: on unless --resume; the budget applies unless --episode-steps
    # or --set task.episode_steps gives one.)
    p.set_defaults(
        default_episode_steps=700, step_timing_calls=0, overwrite=None, batch_variants=True
    )

    p = sub.add_parser("run", help="run tasks x methods x seeds; results to DIR", **_WITH_VALUES)
    p.add_argument(
        "--tasks", required=True, help="T1,T2 (any registered task) or all (the paper's four)"
    )
    p.add_argument(
        "--methods",
        default="all",
        help="comma-separated, e.g. into,mppi,naive,ilqg,into-adaptive,ps,cem,gradshoot; "
        "or all (every registered method)",
    )
    p.add_argument("--out", required=True)
    _common_run_args(p, seeds_default=None)

    p = sub.add_parser("ablate", help="InTO variants on one task (same table)", **_WITH_VALUES)
    p.add_argument("--task", required=True)
    p.add_argument("--out", required=True)
    _common_run_args(p, seeds_default=None)
    p.set_defaults(batch_variants=True)  # all variants of the task in one program

    _exit_help = dict(epilog=EXIT_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p = sub.add_parser(
        "table",
        help="markdown Table I of DIR (or of several DIRs together) beside the paper's",
        **_exit_help,
    )
    p.add_argument("dir", nargs="+", help="results folder(s); episodes may not repeat across them")
    p.add_argument(
        "--out",
        help="also write the markdown to this file (a device or FIFO is written in place)",
    )
    p.add_argument(
        "--seeds",
        type=seed_ranges,
        metavar="A-B[,C-D]",
        help="only these seeds (e.g. 0-19 for the fresh seeds, 100-119 for the tuning ones)",
    )
    p.add_argument(
        "--reference",
        metavar="LABEL",
        help="the row compared with every other row of its task, with 95 %% bootstrap "
        "intervals (default: into); a label the folders do not hold exits 2",
    )

    p = sub.add_parser("plot", help="PNG plots of DIR (in DIR/plots)", **_exit_help)
    p.add_argument("dir")
    p.add_argument("--out", help="folder for the PNGs (default DIR/plots)")

    p = sub.add_parser("video", help="render one closed-loop episode to MP4", **_WITH_VALUES)
    p.add_argument("--task", required=True)
    p.add_argument("--method", required=True)
    p.add_argument("--seed", type=seed_int, default=0, help=f"0..{SEED_MAX}")
    p.add_argument("--out", required=True, help="FILE.mp4")
    p.add_argument("--steps", type=positive_int, help="control steps (default: episode budget)")
    p.add_argument("--every", type=positive_int, default=1, help="render every n-th step")
    p.add_argument("--fps", type=positive_float, help="frames per second > 0 (default: real time)")
    p.add_argument("--width", type=positive_int, default=320)
    p.add_argument("--height", type=positive_int, default=240)
    p.add_argument(
        "--camera", help="a camera of the model: name or id, -1 the free camera (default)"
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="method.key= or task.key=VALUE (see below)",
    )
    return parser


class CommandFailed(Exception):
    """A failure after the arguments were accepted: :func:`main` prints ``message`` as
    one line on stderr and returns ``status`` (1, or 130 when interrupted)."""

    def __init__(self, message: str, status: int = 1):
        super().__init__(message)
        self.status = status


def resume_command(argv: Sequence[str]) -> str:
    """The command line that continues the run of ``argv``: with ``--resume``, without
    ``--overwrite``."""
    args = [a for a in argv if a != "--overwrite"]
    if "--resume" not in args:
        args.append("--resume")
    return "into-bench " + shlex.join(args)


def _kept(out: Path, pairs: Sequence[Pair] | None) -> str:
    """``"2 of 3 parts are in DIR/parts (a.jsonl, b.jsonl)"``, or that nothing was
    written where the run had not begun."""
    if pairs is None or not out.is_dir():
        return f"nothing was written to {out}" if not out.exists() else f"{out} is unchanged"
    names = kept_parts(out, pairs)
    shown = ", ".join(names[:4]) + (f", and {len(names) - 4} more" if len(names) > 4 else "")
    text = f"{len(names)} of {len(pairs)} parts are in {out / 'parts'}" + (
        f" ({shown})" if names else ""
    )
    saved = store.saved_chunks(out)
    if saved:
        text += "; episodes in progress are saved at " + ", ".join(
            f"step {step} ({out / store.CHUNKS / name})" for name, step in saved[:2]
        )
    return text


def _prepare_run(
    parser: argparse.ArgumentParser,
    args: argparse.Namespace,
    argv: Sequence[str],
    pairs_fn: PairsFn,
    *,
    device=None,
    label: str | None = None,
) -> list[dict]:
    """Checks the arguments, builds the pairs and runs them
    (:func:`into_jax_benchmarks.runner.execute`).

    Nothing is created until every check passed: the seeds' range, ``--set`` (no key
    twice, no clash with ``--episode-steps``), ``--out`` (:func:`check_out_dir`), a
    lock held by another run (before any task is built), the tasks and controllers,
    their memory estimate and the parts already in ``--out``. A failure after that
    raises :class:`CommandFailed` naming the parts kept and the ``--resume`` command.

    ``device``: the first device (default ``jax.devices()[0]``); ``label``: the
    manifest's label (default ``--label``, else the backend's name).
    """
    import jax

    from into_jax import methods
    from into_jax import tasks as task_registry

    last = args.first_seed + args.seeds - 1
    if last > SEED_MAX:
        parser.error(
            f"--first-seed {args.first_seed} --seeds {args.seeds}: the last seed {last} is "
            f"beyond {SEED_MAX}; seeds are uint32 (0..{SEED_MAX})"
        )
    seeds = range(args.first_seed, last + 1)
    overwrite = (not args.resume) if args.overwrite is None else args.overwrite
    if args.resume and overwrite:
        parser.error("--resume and --overwrite exclude each other")
    task_over, method_over = parse_sets(parser, args.set, methods.names())
    if args.episode_steps is not None:
        if "episode_steps" in task_over:
            parser.error(
                "--episode-steps and --set task.episode_steps: both set the episode budget; "
                "give one"
            )
        task_over["episode_steps"] = args.episode_steps
    elif getattr(args, "default_episode_steps", None) is not None:
        task_over.setdefault("episode_steps", args.default_episode_steps)
    out = check_out_dir(parser, args.out)
    pairs = None
    try:
        # Entering takes an existing lock (another run's: exit 2 before any task is
        # built, since building traces MJX); runner.execute creates the folder and the
        # lock only when everything is checked, and the lock is held to the last record.
        with FolderLock(parser, out) as lock:
            cache_dir = _enable_cache()
            pairs = pairs_fn(task_registry, methods, task_over, method_over)
            opts = RunOptions(
                out=out,
                seeds=seeds,
                device=device if device is not None else jax.devices()[0],
                num_devices=args.devices,
                resume=args.resume,
                overwrite=overwrite,
                step_timing_calls=args.step_timing_calls,
                label=label or args.label,
                cache_dir=cache_dir,
                progress=not args.no_progress,
                batch_variants=args.batch_variants,
                compile_workers=args.compile_workers,
                watchdog_minutes=args.watchdog_minutes,
                chunk_steps=args.chunk_steps,
            )
            with runner.stop_on_signals():
                return runner.execute(parser, opts, pairs, argv, lock=lock)
    except KeyboardInterrupt as err:
        what, status = "interrupted", 130
        if isinstance(err, runner.Terminated):
            what, status = "terminated (SIGTERM)", 143
        if pairs is None or not lock.acquired:
            raise CommandFailed(f"{what}; {_kept(out, None)}", status) from None
        raise CommandFailed(
            f"{what}; {_kept(out, pairs)}; continue with: {resume_command(argv)}", status
        ) from None
    except runner.RunFailed as err:
        hint = ""
        if "RESOURCE_EXHAUSTED" in str(err) or "out of memory" in str(err).lower():
            hint = " (out of memory: lower num_samples or --seeds)"
        raise CommandFailed(
            f"error: {err}{hint}; {_kept(out, pairs)}; continue with: {resume_command(argv)}"
        ) from err
    except FolderError as err:
        raise CommandFailed(
            f"error: {err}; {_kept(out, pairs)}; continue with: {resume_command(argv)}"
        ) from err


def _enable_cache() -> str | None:
    """:func:`into_jax.enable_compilation_cache`, and a line on stderr naming its folder.

    A folder that cannot be used (``INTO_JAX_CACHE_DIR`` naming a file, say) turns the
    cache off rather than the run: the line on stderr says so and why (``None``)."""
    from into_jax import enable_compilation_cache

    try:
        path = enable_compilation_cache()
    except ValueError as err:
        print(f"JAX compilation cache: off, running without it: {err}", file=sys.stderr)
        return None
    print(f"JAX compilation cache: {path} (set INTO_JAX_CACHE_DIR to move it)", file=sys.stderr)
    return path


def standard_pairs(parser: argparse.ArgumentParser, tasks: str, methods_text: str) -> PairsFn:
    """The pairs of ``run`` (and ``quick``): ``--tasks`` x ``--methods``."""

    def make(task_registry, methods, task_over, method_over):
        # Any registered task; "all" is the paper's four (names()'s default group).
        task_names = parse_list(
            parser, tasks, task_registry.names("all"), "tasks", all_names=task_registry.names()
        )
        if methods_text.strip() == "all":
            specs = methods.names()
        else:
            specs = split_methods(methods_text)
            if not specs:
                parser.error("--methods: no methods given")
            spec.refuse_repeats(parser, "--methods", [s.replace(" ", "") for s in specs])
        pairs = method_pairs(parser, task_names, specs, task_over, method_over)
        unused = sorted(set(method_over) - {p.method for p in pairs})
        if unused:
            parser.error(f"--set {unused[0]}.*: method {unused[0]!r} is not among --methods")
        return pairs

    return make


def ablation_pairs(parser: argparse.ArgumentParser, task: str) -> PairsFn:
    """The pairs of ``ablate``: InTO's variants
    (:func:`into_jax_benchmarks.spec.ablation_specs`)."""

    def make(task_registry, methods, task_over, method_over):
        task_names = parse_list(parser, task, task_registry.names("all"), "tasks", "--task")
        unused = sorted(set(method_over) - {"into"})
        if unused:
            parser.error(f"--set {unused[0]}.*: ablate runs InTO only (use into.key=...)")
        pairs = []
        for t in task_names:
            try:
                task_obj = task_registry.get(t, **task_over)
                specs = ablation_specs(task_obj, methods, method_over.get("into", {}))
            except (ValueError, TypeError) as err:
                parser.error(f"{t}: {runner.one_line(err)}")
            pairs += method_pairs(parser, [t], specs, task_over, method_over)
        return pairs

    return make


def cmd_run(parser, args, argv) -> int:
    from into_jax_benchmarks import report

    pairs_fn = standard_pairs(parser, args.tasks, args.methods)
    records = _prepare_run(parser, args, argv, pairs_fn)
    print(report.markdown_table(records))
    return 0


def cmd_quick(parser, args, argv) -> int:
    import jax

    from into_jax.methods import PAPER_METHODS
    from into_jax_benchmarks import report

    # The paper's four, InTO twice: the recommended settings and the paper's own.
    methods_text = ",".join(["into", "into[paper]", *PAPER_METHODS[1:]])
    pairs_fn = standard_pairs(parser, args.tasks, methods_text)
    records = _prepare_run(
        parser, args, argv, pairs_fn, device=jax.devices("cpu")[0], label=args.label or "cpu"
    )
    print(report.quick_table(records))
    return 0


def cmd_ablate(parser, args, argv) -> int:
    from into_jax_benchmarks import report

    records = _prepare_run(parser, args, argv, ablation_pairs(parser, args.task))
    print(report.markdown_table(records))
    return 0


def _check_out_file(parser, text: str, *, special: tuple[str, ...] = ()) -> Path:
    """``--out FILE`` checked before any work: exit 2 for an empty name, a folder, a
    parent that is a file, or an existing target that is not a regular file (other
    than the kinds in ``special``, which are written in place)."""
    if not text.strip():
        parser.error("--out: empty; give a file name")
    target = Path(text)
    for above in target.parents:
        if above.exists() and not above.is_dir():
            parser.error(f"--out {text}: {above} is a file, not a folder")
    kind = special_kind(target)
    if kind == "a folder":
        parser.error(f"--out {text}: is a folder; give a file name")
    if kind is not None and kind not in special:
        allowed = "a regular file" + "".join(f" or {k}" for k in special)
        parser.error(f"--out {text}: is {kind} (left as it is); give {allowed}")
    return target


def seed_ranges(text: str) -> frozenset[int]:
    """``"0-19,100-119"`` -> the seeds of those inclusive ranges (a single ``5`` too)."""
    seeds: set[int] = set()
    for item in text.split(","):
        lo, sep, hi = item.strip().partition("-")
        try:
            a, b = int(lo), int(hi if sep else lo)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected seed ranges such as 0-19,100-119, got {text!r}"
            ) from None
        if a < 0 or b < a:
            raise argparse.ArgumentTypeError(f"expected 0 <= A <= B in A-B, got {item!r}")
        seeds.update(range(a, b + 1))
    return frozenset(seeds)


def cmd_table(parser, args, argv) -> int:
    from into_jax_benchmarks import report

    # A folder is known by its resolved path: "base", "base/" and "./base" are one.
    folders: dict[Path, str] = {}
    for folder in args.dir:
        folders.setdefault(Path(folder).resolve(), folder)
    target = None
    if args.out is not None:
        # Written in place onto a character device (/dev/null, a terminal) or a FIFO.
        target = _check_out_file(parser, args.out, special=("a character device", "a FIFO"))
        if special_kind(target) is None:
            inputs = {f / name for f in folders for name in ("results.jsonl", "manifest.json")}
            if target.resolve() in inputs:
                parser.error(f"--out {args.out}: is an input of the table; give another file")
    records, manifests, where = [], [], {}
    for resolved, folder in folders.items():
        recs, manifest = load_results(parser, folder)
        for r in recs:  # one (task, label, seed) may come from one folder only
            key = (r["task"], r["label"], r["seed"])
            if key in where and where[key] != resolved:
                parser.error(
                    f"{folder}: {key[0]} / {key[1]} / seed {key[2]} is also in "
                    f"{folders[where[key]]}; give each episode once"
                )
            where[key] = resolved
        records += recs
        manifests.append(manifest)
    if args.seeds is not None:
        records = [r for r in records if r["seed"] in args.seeds]
        if not records:
            parser.error(f"--seeds: no episode of {', '.join(args.dir)} has one of these seeds")
    labels = list(dict.fromkeys(str(r.get("label", r["method"])) for r in records))
    if args.reference is not None and args.reference not in labels:
        parser.error(
            f"--reference: no row is labelled {args.reference!r}; the folders hold "
            f"{', '.join(labels) or 'no rows'}"
        )
    manifest = manifests[0] if len(manifests) == 1 else manifests
    text = report.full_report(records, manifest, reference=args.reference or "into")
    print(text)
    if target is not None:
        try:
            atomic_write(target, text + "\n")
        except OSError as err:
            parser.error(f"--out {args.out}: cannot write: {err.strerror or err}")
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


def cmd_plot(parser, args, argv) -> int:
    from into_jax_benchmarks import report

    if args.out is not None and not args.out.strip():
        parser.error("--out: empty; give a folder name")
    records, _ = load_results(parser, args.dir)  # before the folder is made
    folder = Path(args.out) if args.out is not None else Path(args.dir) / "plots"
    make_out_dir(parser, str(folder), "--out" if args.out is not None else "DIR")
    try:
        files = report.plot(records, folder)
    except ImportError as err:
        raise CommandFailed(f"error: needs matplotlib (pip install matplotlib): {err}") from err
    except OSError as err:
        where = err.filename or folder
        raise CommandFailed(f"error: cannot write {where}: {err.strerror or err}") from err
    for f in files:
        print(f)
    return 0


def check_camera(parser, task, camera: str | None) -> None:
    """``--camera``: a camera name of ``task``'s model, an id ``0..ncam-1`` or ``-1``
    (MuJoCo's free camera); anything else exits 2 listing the allowed values."""
    if camera is None:
        return
    import mujoco

    model = task.mj_model
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
    text = camera.strip()
    if text.lstrip("-").isdigit() and -1 <= int(text) < model.ncam:
        return
    if text and text in names:
        return
    allowed = ["-1 (the free camera)"]
    if model.ncam:
        allowed.append(f"ids 0..{model.ncam - 1}")
    allowed += [repr(n) for n in names if n]
    parser.error(
        f"--camera {camera!r}: the {task.name} model has no such camera; allowed: "
        + ", ".join(allowed)
    )


def cmd_video(parser, args, argv) -> int:
    from into_jax import methods
    from into_jax import tasks as task_registry
    from into_jax_benchmarks import video

    if args.task not in task_registry.names("all"):
        parser.error(
            f"--task: unknown task {args.task!r}; known: {', '.join(task_registry.names('all'))}"
        )
    if args.method not in methods.names():
        parser.error(
            f"--method: unknown method {args.method!r}; known: {', '.join(methods.names())}"
        )
    out = _check_out_file(parser, args.out)
    task_over, method_over = parse_sets(parser, args.set, methods.names())
    unused = sorted(set(method_over) - {args.method})
    if unused:
        parser.error(f"--set {unused[0]}.*: method {unused[0]!r} is not --method")
    _enable_cache()
    pair = Pair(args.task, args.method, args.method, method_over.get(args.method, {}), task_over)
    try:
        task, controller = runner.build(pair)
    except (ValueError, TypeError) as err:
        parser.error(f"{args.task} / {args.method}: {runner.one_line(err)}")
    check_camera(parser, task, args.camera)  # before the episode's compile
    import jax

    steps = args.steps or task.episode_steps
    hyper = spec.effective_hyperparameters(args.method, task, pair.overrides)
    problem = spec.memory_problem(task, hyper, 1, jax.devices()[0], episode_steps=steps)
    if problem:
        parser.error(f"{args.task} / {args.method} (--steps {steps}): {problem}")
    frames = video.frame_count(steps, args.every) * args.width * args.height * 3
    host = spec.host_memory()
    if host is not None and frames > host:
        parser.error(
            f"--steps {steps} --every {args.every} --width {args.width} --height "
            f"{args.height}: the frames need {spec.format_bytes(frames)} ({frames} bytes), more "
            f"than the host's {spec.format_bytes(host)}; render fewer or smaller frames"
        )
    try:
        n = video.record(
            task,
            controller,
            seed=args.seed,
            out=out,
            steps=args.steps,
            every=args.every,
            fps=args.fps,
            width=args.width,
            height=args.height,
            camera=args.camera,
        )
    except video.VideoUnavailable as err:
        raise CommandFailed(f"error: {err}") from err
    except OSError as err:
        raise CommandFailed(f"error: cannot write {args.out}: {err.strerror or err}") from err
    print(f"wrote {n} frames to {args.out}")
    return 0


COMMANDS = {
    "quick": cmd_quick,
    "run": cmd_run,
    "ablate": cmd_ablate,
    "table": cmd_table,
    "plot": cmd_plot,
    "video": cmd_video,
}


# XLA's command buffers (CUDA graphs) for while loops and conditionals, from the
# smallest graph on: the episode's control-step loop and iLQG's loops become graphs.
GPU_COMMAND_BUFFER_FLAGS = (
    "--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL --xla_gpu_graph_min_graph_size=1"
)


def use_gpu_command_buffers() -> None:
    """Appends :data:`GPU_COMMAND_BUFFER_FLAGS` to ``XLA_FLAGS``; JAX reads it when its
    backend starts, so this must run before JAX is imported (the CLI does it in
    :func:`main`; the library never sets ``XLA_FLAGS``)."""
    if "jax" in sys.modules:
        print(
            "into-bench: --gpu-command-buffers has no effect: JAX was imported before it",
            file=sys.stderr,
        )
        return
    flags = os.environ.get("XLA_FLAGS", "")
    os.environ["XLA_FLAGS"] = f"{flags} {GPU_COMMAND_BUFFER_FLAGS}".strip()


def _debug() -> bool:
    """``INTO_BENCH_DEBUG`` set (and not ``0``): errors keep their tracebacks."""
    return os.environ.get("INTO_BENCH_DEBUG", "") not in ("", "0")


def main(argv: Sequence[str] | None = None) -> int:
    """Runs one subcommand; returns the exit status (a bad argument exits 2 through
    ``SystemExit``).

    After the arguments are accepted, a failure is one line on stderr, never a
    traceback: :class:`CommandFailed` (status 1, or 130 for Ctrl-C) says what failed
    and what was kept; any other exception is the safety net, one line naming its type
    and ``INTO_BENCH_DEBUG=1``, which re-raises it instead.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "gpu_command_buffers", False):
        use_gpu_command_buffers()
    if args.command == "video" and "mujoco" not in sys.modules:
        # Headless rendering: MuJoCo picks its GL backend when it is first imported.
        os.environ.setdefault("MUJOCO_GL", "egl")
    sub = parser._subparsers._group_actions[0].choices[args.command]  # noqa: SLF001
    try:
        return COMMANDS[args.command](sub, args, argv)
    except CommandFailed as err:
        if _debug():
            raise
        print(f"{sub.prog}: {err}", file=sys.stderr)
        return err.status
    except KeyboardInterrupt as err:
        if isinstance(err, runner.Terminated):
            print(f"{sub.prog}: terminated (SIGTERM)", file=sys.stderr)
            return 143
        print(f"{sub.prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # noqa: BLE001 - the safety net: one line, not a traceback
        if _debug():
            raise
        print(
            f"{sub.prog}: error: {type(err).__name__}: {runner.one_line(err)} (unexpected; "
            "run with INTO_BENCH_DEBUG=1 for the traceback)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
