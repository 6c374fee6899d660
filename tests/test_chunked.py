"""Episodes in chunks of control steps, saved between chunks (``into_jax.mpc``'s
``start_episode``/``advance_episode``/``finish_episode``, ``into-bench run
--chunk-steps``, ``--resume`` mid-episode).

The library tests run a block pushed into a wall (a contact in the fourth to sixth
step, across a chunk boundary) with MPPI; the CLI tests a tiny cartpole group of two
MPPI variants as one program (``--batch-variants``), compiled once for the module:
every chunk length, every resumed run and the killed one use that one program. The
finger (slower to compile) is in the slow tier.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_output import error_line, read_records
from fast_compile import fast_jit

import into_jax
from into_jax import mpc, sharding
from into_jax_benchmarks import cli, report, runner, store

ROOT = Path(__file__).resolve().parent.parent

WALL_XML = """
<mujoco model="wall">
  <option timestep="0.01"/>
  <worldbody>
    <geom name="wall" type="box" size="0.05 0.5 0.5" pos="-0.15 0 0.5"/>
    <body name="block" pos="0 0 0.5">
      <joint name="x" type="slide" axis="1 0 0" damping="1"/>
      <geom name="block" type="box" size="0.05 0.05 0.05" mass="1"/>
    </body>
  </worldbody>
  <actuator><motor joint="x" gear="5" ctrlrange="-1 1" ctrllimited="true"/></actuator>
</mujoco>
"""
GOAL = -0.3  # behind the wall: the block is pushed into it
STEPS = 12


@pytest.fixture(scope="module")
def wall():
    task = into_jax.make_task(
        WALL_XML,
        running_cost=lambda x, u: 10 * (x[0] - GOAL) ** 2 + 0.01 * jnp.sum(u**2),
        terminal_cost=lambda x: 10 * (x[0] - GOAL) ** 2,
        success=lambda x: jnp.abs(x[0] - GOAL) < 0.01,
        horizon=5,
        episode_steps=STEPS,
        x0=jnp.array([-0.03, -0.5]),
        init_noise=jnp.array([0.005, 0.0]),
    )
    controller = into_jax.make_controller("mppi", task, num_samples=4, lambda_=0.1, noise_sigma=0.5)
    x0s, keys = mpc.seed_inputs(task, [0, 1])
    return task, controller, x0s, keys


@pytest.fixture(scope="module")
def whole(wall):
    task, controller, x0s, keys = wall
    return jax.device_get(
        fast_jit(lambda a, b: mpc.run_episodes(task, controller, a, b))(x0s, keys)
    )


@pytest.fixture(scope="module")
def chunk_fns(wall):
    """The jitted start, chunk (its bound a traced argument) and finish; ``traces``
    grows by one each time the chunk program is traced."""
    task, controller, x0s, keys = wall
    traces = []

    def advance(carry, n):
        traces.append(1)  # runs when traced, not when called
        return mpc.advance_episodes(task, controller, carry, n)

    start = fast_jit(lambda a, b: mpc.start_episodes(task, controller, a, b))
    return start, fast_jit(advance), fast_jit(mpc.finish_episode), traces


def _same_bits(a, b) -> bool:
    """Every leaf of two pytrees equal, NaN where NaN (bit for bit for these dtypes)."""
    same = jax.tree.map(lambda x, y: np.array_equal(x, y, equal_nan=True), a, b)
    return all(jax.tree.leaves(same))


def test_chunks_of_any_length_give_the_whole_episode_bit_for_bit(wall, whole, chunk_fns):
    task, _, x0s, keys = wall
    start, advance, finish, traces = chunk_fns
    # The wall stops the block short of the goal: the episodes are in contact.
    assert np.all(whole.X[:, :, 0] > -0.056) and np.all(whole.X[:, 6:, 0] < -0.04)
    for lengths in ([5, 3, 0, 1, 100], [STEPS], [1] * STEPS, [4, 4, 4, 4]):
        carry = jax.device_get(start(x0s, keys))  # host arrays in, as a saved carry
        for n in lengths:
            carry = jax.device_get(advance(carry, np.int32(n)))
        assert isinstance(carry, mpc.EpisodeCarry)
        assert _same_bits(jax.device_get(finish(carry)), whole), lengths
    # One program for every chunk length: traced and compiled once.
    assert traces == [1] and advance._cache_size() == 1


def test_one_episode_in_chunks_and_an_unfinished_carry(wall, whole):
    task, controller, x0s, keys = wall
    # One episode's own program (a seed batch's rounds otherwise: 1e-8 apart).
    alone = fast_jit(lambda x0, key: mpc.run_episode(task, controller, x0, key))
    whole = jax.device_get(jax.tree.map(lambda a: a[None], alone(x0s[1], keys[1])))
    start = fast_jit(lambda x0, key: mpc.start_episode(task, controller, x0, key))
    advance = fast_jit(lambda c, n: mpc.advance_episode(task, controller, c, n))
    carry = jax.device_get(advance(jax.device_get(start(x0s[1], keys[1])), np.int32(5)))
    part = mpc.finish_episode(carry)  # an unfinished carry: the steps so far
    assert int(part.steps) == 5 and not bool(part.success)
    np.testing.assert_array_equal(part.costs[:5], whole.costs[0, :5])
    assert np.all(part.X[6:] == part.X[5])  # rows after the last step repeat its state
    carry = jax.device_get(advance(carry, np.int32(100)))
    assert _same_bits(mpc.finish_episode(carry), jax.tree.map(lambda a: a[0], whole))
    # A finished episode's carry comes back unchanged.
    assert _same_bits(jax.device_get(advance(carry, np.int32(3))), carry)
    assert advance._cache_size() == 1


def test_sharded_chunks_on_one_device_and_padding(wall, whole, chunk_fns):
    task, controller, x0s, keys = wall
    start, _, finish, _ = chunk_fns
    size = sharding.padded_size(2, 1)
    carry = jax.device_get(start(sharding.pad_seeds(x0s, size), sharding.pad_seeds(keys, size)))

    def advance(carry, n):  # the chunk program's name and HLO: a compilation-cache hit
        return into_jax.advance_episodes_sharded(task, controller, carry, n, devices=1)

    fn = fast_jit(advance)
    for n in (7, 7):
        carry = jax.device_get(fn(carry, np.int32(n)))
    assert _same_bits(jax.device_get(finish(carry)), whole)
    padded = sharding.pad_seeds(x0s, 5)
    assert padded.shape == (5, task.nx) and np.all(padded[2:] == x0s[1])
    with pytest.raises(ValueError, match="size: must be >= the 2 rows"):
        sharding.pad_seeds(x0s, 1)


def test_chunk_arguments_are_checked(wall):
    task, controller, x0s, keys = wall
    carry = jax.eval_shape(lambda a, b: mpc.start_episodes(task, controller, a, b), x0s, keys)
    with pytest.raises(TypeError, match="carry: expected an EpisodeCarry"):
        mpc.advance_episode(task, controller, {"t": 0}, 3)
    with pytest.raises(TypeError, match="carry: expected an EpisodeCarry"):
        mpc.finish_episode(None)
    for bad, err in ((-1, ValueError), (True, TypeError), (2.5, TypeError), ("3", TypeError)):
        with pytest.raises(err, match="max_steps"):
            mpc.advance_episodes(task, controller, carry, bad)
    with pytest.raises(TypeError, match="max_steps"):
        mpc.advance_episodes(task, controller, carry, jnp.zeros(2, jnp.int32))


# -- into-bench run in chunks ----------------------------------------------------------------
RUN = [
    "run",
    "--tasks",
    "cartpole",
    "--methods",
    "mppi,mppi[noise_sigma=1.0]",
    "--seeds",
    "2",
    "--set",
    "task.horizon=5",
    "--set",
    "task.episode_steps=12",
    "--batch-variants",
    "--step-timing-calls",
    "0",
    "--no-progress",
]
# What differs between two runs of the same episodes: times, and how they were chunked.
TIMING = {
    "batch_time_s",
    "planning_time_s",
    "compile_time_s",
    "compile_reused",
    "chunks_run",
    "chunk_steps",
    "resumed_from_step",
}

pytestmark = pytest.mark.usefixtures("cli_cache_dir")


def _episodes(out: Path) -> dict[tuple, dict]:
    recs = read_records(out)
    keys = [(r["task"], r["label"], r["seed"]) for r in recs]
    assert len(keys) == len(set(keys)) == 4, keys  # none doubled, none lost
    kept = [{f: v for f, v in r.items() if f not in TIMING} for r in recs]
    return dict(zip(keys, kept, strict=True))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The group in one chunk and in chunks of 5: one program compiled, traced once."""
    base = tmp_path_factory.mktemp("chunked")
    programs = len(runner._PROGRAMS)
    traced = []
    real = mpc.advance_episode  # what the chunk program calls when it is traced

    def counted(*args, **kwargs):
        traced.append(1)
        return real(*args, **kwargs)

    with pytest.MonkeyPatch.context() as m:
        m.setattr(mpc, "advance_episode", counted)
        assert cli.main([*RUN, "--chunk-steps", "100", "--out", str(base / "one")]) == 0
        assert cli.main([*RUN, "--chunk-steps", "5", "--out", str(base / "five")]) == 0
    return base / "one", base / "five", len(runner._PROGRAMS) - programs, len(traced)


def test_chunked_run_equals_one_chunk_and_compiles_once(runs):
    one, five, programs, traced = runs
    assert (programs, traced) == (1, 1)
    assert _episodes(five) == _episodes(one)
    recs = read_records(five)
    assert {r["chunks_run"] for r in recs} == {3} and {r["chunk_steps"] for r in recs} == {5}
    assert {r["chunks_run"] for r in read_records(one)} == {1}
    assert {r["resumed_from_step"] for r in recs} == {0}
    costs = {(r["label"], r["seed"]): r["cost"] for r in recs}
    assert len(set(costs.values())) == 4  # the variants and seeds differ
    assert not (five / "chunks").exists()  # a finished program leaves no chunk files


def test_a_batched_run_without_step_timing_marks_its_times_shared(runs):
    _, five, _, _ = runs
    recs = read_records(five)
    assert all(r["planning_time_shared"] and r["own_planning_time_s"] is None for r in recs)
    text = report.full_report(recs)
    table_i = text.split("## Table I of the paper")[0]
    assert '"(shared)": the wall time of one program' in table_i
    row = next(line for line in table_i.splitlines() if line.startswith("| Cartpole"))
    assert row.count(" (shared)") == 1  # the time cell
    long = text.split("## Per method")[1].split("##")[0]
    rows = [line for line in long.splitlines() if line.startswith("| Cartpole")]
    assert len(rows) == 2 and all(line.count(" (shared)") == 2 for line in rows)  # time, compile


def test_own_step_times_make_the_time_column_each_method_s_own(runs, tmp_path, monkeypatch):
    def timed(pair, seeds, settings, step_calls, device, platform):
        return 0.01 if "noise_sigma" in pair.label else 0.02, 1.0

    monkeypatch.setattr(runner, "own_step_time", timed)
    argv = [a if a != "0" else "3" for a in RUN]  # --step-timing-calls 3
    assert cli.main([*argv, "--out", str(tmp_path / "o")]) == 0
    recs = read_records(tmp_path / "o")
    for r in recs:
        assert r["own_planning_time_s"] == pytest.approx(r["median_step_time_s"] * r["steps"])
        assert r["planning_time_shared"]  # the program's share is still recorded as such
    stats = report.summarize(recs)
    assert stats[("cartpole", "mppi")]["time_all"] == pytest.approx(0.02 * 12)
    assert stats[("cartpole", "mppi[noise_sigma=1.0]")]["time_all"] == pytest.approx(0.01 * 12)
    table_i = report.full_report(recs).split("## Table I of the paper")[0]
    row = next(line for line in table_i.splitlines() if line.startswith("| Cartpole"))
    assert "(shared)" not in row and "0.24" in row


class Stop(KeyboardInterrupt):
    """A stop right after a chunk is saved (as Ctrl-C or SIGTERM in the chunk would)."""


def _stop_after(monkeypatch, saves: int, keep: dict | None = None):
    """``store.save_chunk`` that raises :class:`Stop` after its ``saves``-th save;
    ``keep`` gets a copy of each saved chunk's files, by step."""
    real, count = store.save_chunk, []

    def save(folder, step, leaves, meta):
        path = real(folder, step, leaves, meta)
        count.append(step)
        if keep is not None:
            keep[step] = {p.name: p.read_bytes() for p in Path(folder).glob(f"step-{step:08d}.*")}
        if len(count) == saves:
            raise Stop()
        return path

    monkeypatch.setattr(store, "save_chunk", save)
    return count


def _stopped(tmp_path, monkeypatch, capsys, saves=1, keep=None) -> Path:
    out = tmp_path / "o"
    with monkeypatch.context() as m:
        _stop_after(m, saves, keep)
        assert cli.main([*RUN, "--chunk-steps", "5", "--out", str(out)]) == 130
    line = error_line(capsys.readouterr().err)
    step = 5 * saves
    assert f"saved at step {step} ({out / 'chunks' / 'cartpole__mppi+1'})" in line, line
    assert "0 of 2 parts are in" in line and line.endswith("--resume")
    return out


def test_a_run_stopped_after_a_chunk_resumes_mid_episode(runs, tmp_path, monkeypatch, capsys):
    one = runs[0]
    out = _stopped(tmp_path, monkeypatch, capsys)
    folder = out / "chunks" / "cartpole__mppi+1"
    assert sorted(p.name for p in folder.iterdir()) == ["step-00000005.json", "step-00000005.npz"]
    assert not list((out / "parts").iterdir())
    # Episodes in progress need --resume (or --overwrite).
    with pytest.raises(SystemExit) as e:
        cli.main([*RUN, "--chunk-steps", "5", "--out", str(out)])
    assert e.value.code == 2 and "holds episodes in progress" in capsys.readouterr().err
    assert cli.main([*RUN, "--chunk-steps", "5", "--out", str(out), "--resume"]) == 0
    err = capsys.readouterr().err
    assert f"cartpole__mppi+1: continuing at step 5 of 12 ({folder / 'step-00000005.npz'})" in err
    assert _episodes(out) == _episodes(one)
    recs = read_records(out)
    assert {r["resumed_from_step"] for r in recs} == {5} and {r["chunks_run"] for r in recs} == {3}
    assert not (out / "chunks").exists()


def test_a_damaged_chunk_is_reported_and_recomputed(runs, tmp_path, monkeypatch, capsys):
    one = runs[0]
    kept: dict[int, dict[str, bytes]] = {}
    out = _stopped(tmp_path, monkeypatch, capsys, saves=2, keep=kept)
    folder = out / "chunks" / "cartpole__mppi+1"
    resume = [*RUN, "--chunk-steps", "5", "--out", str(out), "--resume"]

    def restore(step):
        for name, data in kept[step].items():
            (folder / name).write_bytes(data)

    # The newest chunk truncated, the one before it still there: continued from that.
    restore(5)
    npz = folder / "step-00000010.npz"
    npz.write_bytes(npz.read_bytes()[:-100])
    assert cli.main(resume) == 0
    err = capsys.readouterr().err
    bad = [line for line in err.splitlines() if "not used" in line]
    assert bad == [
        f"into-bench: {folder / 'step-00000010.json'}: step-00000010.npz is truncated or corrupt "
        f"({len(kept[10]['step-00000010.npz']) - 100} bytes, not "
        f"{len(kept[10]['step-00000010.npz'])}); not used"
    ]
    assert "continuing at step 5 of 12" in err
    assert _episodes(out) == _episodes(one)

    # Each other way a chunk can be wrong, alone in the folder: step 0 again.
    def flip(path):
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))

    cases = {
        "sidecar": (lambda: (folder / "step-00000010.json").write_text('{"step": 1'), "JSON"),
        "bits": (lambda: flip(folder / "step-00000010.npz"), "sha256 differs"),
        "missing": (lambda: (folder / "step-00000010.npz").unlink(), "is missing"),
        "code": (lambda: monkeypatch.setattr(store, "_CODE", ["0" * 16]), "(other code)"),
    }
    for name, (damage, text) in cases.items():
        shutil.rmtree(out)
        _stopped(tmp_path, monkeypatch, capsys, saves=2)
        assert sorted(p.name for p in folder.iterdir())[0] == "step-00000010.json"
        damage()
        assert cli.main(resume) == 0, name
        err = capsys.readouterr().err
        bad = [line for line in err.splitlines() if "not used" in line]
        assert len(bad) == 1 and text in bad[0], (name, err)
        assert (
            "cartpole__mppi+1: no saved chunk can be continued; its episodes start at step 0" in err
        )
        assert _episodes(out) == _episodes(one), name
        assert {r["resumed_from_step"] for r in read_records(out)} == {0}
        monkeypatch.undo()


def test_a_chunk_that_cannot_be_saved_is_one_line_and_the_run_goes_on(
    runs, tmp_path, monkeypatch, capsys
):
    import errno

    def full(folder, step, leaves, meta):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(store, "save_chunk", full)
    out = tmp_path / "o"
    assert cli.main([*RUN, "--chunk-steps", "5", "--out", str(out)]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if "cannot save" in line]
    assert len(lines) == 2 and "cannot save the chunk at step 5" in lines[0]
    assert "No space left on device; the episodes go on" in lines[0]
    assert _episodes(out) == _episodes(runs[0])


def test_load_chunk_never_reads_a_file_of_other_arrays(tmp_path):
    leaves = [np.arange(6, dtype=np.float32).reshape(2, 3), np.array([True, False])]
    made = {"code": "x"}
    meta = {"made_with": made, "fingerprint": runner.fingerprint(made), "elapsed_s": 1.5}
    store.save_chunk(tmp_path, 3, leaves, meta)
    store.save_chunk(tmp_path, 7, [a + 1 for a in leaves[:1]] + leaves[1:], meta)
    assert store.chunk_steps(tmp_path) == [7]  # the older one went once the new one was in
    layout = [(a.shape, a.dtype.str) for a in leaves]
    got = store.load_chunk(tmp_path, made, layout)
    assert got.step == 7 and got.meta["elapsed_s"] == 1.5
    np.testing.assert_array_equal(got.leaves[0], leaves[0] + 1)
    lines = []
    assert store.load_chunk(tmp_path, made, [((2, 4), "<f4"), ((2,), "|b1")], lines.append) is None
    assert len(lines) == 1 and "holds other arrays than this program's carry" in lines[0]


# -- a real SIGTERM --------------------------------------------------------------------------
CHILD = textwrap.dedent(
    """
    import sys, time
    from into_jax_benchmarks import cli, store
    real = store.save_chunk

    def slow(*args, **kwargs):  # time for the test to send SIGTERM during a chunk
        path = real(*args, **kwargs)
        print("saved", path, flush=True)
        time.sleep(1.5)
        return path

    store.save_chunk = slow
    sys.exit(cli.main(sys.argv[1:]))
    """
)


@pytest.mark.parametrize(
    "signum",
    [signal.SIGTERM, pytest.param(signal.SIGKILL, marks=pytest.mark.slow)],
    ids=["SIGTERM", "SIGKILL"],
)
def test_a_stopped_process_loses_at_most_a_chunk_and_resume_continues(
    signum, runs, tmp_path, capsys
):
    one = runs[0]
    out = tmp_path / "o"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    argv = [*RUN, "--chunk-steps", "1", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, *argv],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()  # the first chunk is saved
        assert line.startswith("saved "), proc.stderr.read()[-3000:]
        proc.send_signal(signum)  # during the sleep after the save
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    folder = out / "chunks" / "cartpole__mppi+1"
    if signum == signal.SIGTERM:  # stopped as Ctrl-C stops it, with its own status
        assert proc.returncode == 143, err[-3000:]
        assert "Traceback" not in err
        line = error_line(err)
        assert line.startswith("into-bench run: terminated (SIGTERM); 0 of 2 parts are in")
        assert "episodes in progress are saved at step 1 (" in line
    else:  # killed: nothing ran after the save; what a kill in the next save leaves
        assert proc.returncode == -signal.SIGKILL
        (folder / "step-00000002.npz").write_bytes(b"PK\x03\x04 cut short")  # no sidecar
        (folder / "step-00000002.json.4194303.0123abcd.tmp").write_text('{"step": 2,')
    assert store.chunk_steps(folder) == [1]
    with cli.lock_folder(cli.build_parser(), out):  # released
        pass
    assert cli.main([*RUN, "--chunk-steps", "5", "--out", str(out), "--resume"]) == 0
    err = capsys.readouterr().err
    assert "continuing at step 1 of 12" in err and "not used" not in err
    assert _episodes(out) == _episodes(one)


@pytest.mark.parametrize(
    "value, text",
    [
        ("0", "must be an integer >= 1 (control steps per chunk), got 0"),
        ("-3", "must be an integer >= 1 (control steps per chunk), got -3"),
        ("2.5", "expected an integer >= 1 (control steps per chunk), got '2.5'"),
        ("ten", "expected an integer >= 1 (control steps per chunk), got 'ten'"),
    ],
)
def test_bad_chunk_steps_exit_2(value, text, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([*RUN, f"--chunk-steps={value}", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and f"argument --chunk-steps: {text}" in err
    assert not (tmp_path / "o").exists()


# -- the finger ------------------------------------------------------------------------------
@pytest.mark.slow  # the finger's programs take minutes to compile on a CPU
def test_finger_group_in_chunks_equals_one_chunk(tmp_path):
    argv = [
        "run",
        "--tasks",
        "finger_spinner",
        "--methods",
        "into,ilqg",
        "--seeds",
        "2",
        "--set",
        "task.horizon=8",
        "--set",
        "task.episode_steps=12",
        "--batch-variants",
        "--step-timing-calls",
        "0",
        "--no-progress",
    ]
    assert cli.main([*argv, "--chunk-steps", "100", "--out", str(tmp_path / "one")]) == 0
    assert cli.main([*argv, "--chunk-steps", "5", "--out", str(tmp_path / "five")]) == 0
    assert _episodes(tmp_path / "five") == _episodes(tmp_path / "one")
    assert {r["chunks_run"] for r in read_records(tmp_path / "five")} == {3}
    assert {r["batched_variants"] for r in read_records(tmp_path / "five")} == {2}


def test_chunk_file_names_and_steps_are_what_the_folder_shows(tmp_path):
    store.save_chunk(tmp_path / "a", 12, [np.zeros(2)], {"fingerprint": "f"})
    assert store.saved_chunks(tmp_path.parent / tmp_path.name) == []  # not under chunks/
    assert store.chunk_steps(tmp_path / "a") == [12]
    (tmp_path / "a" / "step-00000012.json").unlink()
    assert store.chunk_steps(tmp_path / "a") == []  # without its sidecar it does not count
