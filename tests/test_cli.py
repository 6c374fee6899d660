"""``into-bench`` (``into_jax_benchmarks.cli``): run, resume, bad arguments (exit 2 with
one line naming the argument), the folder lock, the watchdog, video, and errors after
validation (one line, nothing lost, nothing created by a refused run).

Everything calls ``into_jax_benchmarks.cli.main`` in-process so that traced and compiled
programs are shared between tests (tracing MJX costs far more than compiling it).
The run tests use two cheap pairs on a tiny cartpole: ``mppi`` and
``mppi[num_samples=4]``; ``tests/data/small_results`` (a real tiny run of all four
methods, committed) serves the tests of ``table`` and ``plot`` input. The tables
themselves: ``tests/test_report.py``; labels and ``--set``: ``tests/test_spec.py``; the
results folder's files: ``tests/test_store.py``.
"""

from __future__ import annotations

import errno
import json
import os
import shlex
import stat
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from cli_output import error_line, read_records

from into_jax_benchmarks import cli, report, runner, spec, store, video

ROOT = Path(__file__).resolve().parent.parent

DATA = Path(__file__).parent / "data" / "small_results"

TINY = ["--set", "task.horizon=5", "--set", "task.episode_steps=8"]

RUN = [
    "--tasks",
    "cartpole",
    "--methods",
    "mppi,mppi[num_samples=4]",
    "--seeds",
    "2",
    *TINY,
    "--step-timing-calls",
    "3",
    "--no-progress",
]

RUN_MPPI = ["run", "--tasks", "cartpole", "--methods", "mppi", "--seeds", "1", "--no-progress"]

FIELDS = {
    "task",
    "method",
    "label",
    "seed",
    "cost",
    "success",
    "steps",
    "guard_steps",
    "planning_time_s",
    "median_step_time_s",
    "compile_time_s",
}

GOOD_LINE = (DATA / "results.jsonl").read_text(encoding="utf-8").splitlines()[0]

pytestmark = pytest.mark.usefixtures("cli_cache_dir")


@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "a"
    assert cli.main(["run", *RUN, "--out", str(out)]) == 0
    return out


# -- run ---------------------------------------------------------------------------------
def test_run_writes_jsonl_and_manifest(base_run):
    recs = read_records(base_run)
    assert len(recs) == 4
    for r in recs:
        assert FIELDS <= set(r)
        assert r["task"] == "cartpole" and r["method"] == "mppi"
        assert 1 <= r["steps"] <= 8 and r["episode_steps"] == 8
        assert r["compile_time_s"] > 0 and r["median_step_time_s"] > 0
        assert r["planning_time_s"] <= r["batch_time_s"] + 1e-12
        # run does not batch variants unless asked (--batch-variants).
        assert r["batched_variants"] == 1 and r["traced_hyperparameters"] == []
    assert {(r["label"], r["seed"]) for r in recs} == {
        (lab, s) for lab in ("mppi", "mppi[num_samples=4]") for s in (0, 1)
    }
    assert {r["num_samples"] for r in recs if r["label"] == "mppi[num_samples=4]"} == {4}
    # Cost curves for the first seed of each pair only, summing to the total cost.
    curves = [r for r in recs if "cost_curve" in r]
    assert sorted(r["label"] for r in curves) == ["mppi", "mppi[num_samples=4]"]
    for r in curves:
        assert r["seed"] == 0 and len(r["cost_curve"]) == r["steps"]
        assert sum(r["cost_curve"]) == pytest.approx(r["cost"], rel=1e-4)
    parts = sorted(p.name for p in (base_run / "parts").iterdir())
    assert parts == ["cartpole__mppi.jsonl", "cartpole__mppi[num_samples=4].jsonl"]

    man = json.loads((base_run / "manifest.json").read_text())
    for pkg in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "python"):
        assert man["versions"][pkg]
    assert man["devices"] and man["label"] == "cpu" and man["num_devices_used"] == 1
    assert "git_commit" in man and man["command"].startswith("into-bench run")
    pair = man["pairs"]["cartpole__mppi[num_samples=4]"]
    assert pair["hyperparameters"]["num_samples"] == 4
    assert pair["hyperparameters"]["lambda_"] == 0.1
    assert pair["task_config"]["horizon"] == 5 and pair["task_config"]["episode_steps"] == 8
    assert man["compilation_cache_dir"] == os.environ["INTO_JAX_CACHE_DIR"]


def test_existing_out_needs_resume_or_overwrite(base_run, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["run", *RUN, "--out", str(base_run)])
    assert e.value.code == 2
    assert "--resume" in capsys.readouterr().err


def test_resume_after_failure(base_run, tmp_path, monkeypatch, capsys):
    # The run dies in its second pair: the first pair's part is on disk.
    out, real, ran = tmp_path / "c", runner.run_pair, []

    def fail_after_one(pair, *args, **kwargs):
        if ran:
            raise RuntimeError(f"injected failure in {pair.key}")
        ran.append(pair.key)
        return real(pair, *args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(runner, "run_pair", fail_after_one)
        assert cli.main(["run", *RUN, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    line = error_line(err)
    assert "cartpole__mppi[num_samples=4]: RuntimeError: injected failure in" in line
    assert "1 of 2 parts are in" in line and "continue with: into-bench run" in line
    assert ran == ["cartpole__mppi"]
    parts = sorted((out / "parts").glob("*.jsonl"))
    assert [p.name for p in parts] == ["cartpole__mppi.jsonl"]
    assert not list((out / "parts").glob("*.tmp"))
    first = parts[0].read_bytes()
    assert len(read_records(out)) == 2  # results.jsonl rebuilt after the finished pair

    assert cli.main(["run", *RUN, "--out", str(out), "--resume"]) == 0
    assert (out / "parts" / "cartpole__mppi.jsonl").read_bytes() == first
    recs = read_records(out)
    keys = [(r["task"], r["label"], r["seed"]) for r in recs]
    assert len(keys) == len(set(keys)) == 4
    man = json.loads((out / "manifest.json").read_text())
    assert len(man["commands"]) == 2
    # Resuming with other settings is refused.
    with pytest.raises(SystemExit) as e:
        cli.main(["run", *RUN, "--set", "mppi.lambda_=0.3", "--out", str(out), "--resume"])
    assert e.value.code == 2


def test_deterministic(base_run, tmp_path, monkeypatch, capsys):
    # A fresh trace and compile (no in-process reuse) gives identical costs.
    monkeypatch.setattr(runner, "_PROGRAMS", {})
    args = [a if a != "mppi,mppi[num_samples=4]" else "mppi" for a in RUN]
    args[args.index("--step-timing-calls") + 1] = "0"
    out = tmp_path / "b"
    assert cli.main(["run", *args, "--out", str(out)]) == 0
    # The run names the compilation cache it uses (the folder the manifest records).
    err = capsys.readouterr().err
    assert f"JAX compilation cache: {os.environ['INTO_JAX_CACHE_DIR']} (" in err
    assert "watchdog" not in err and not list(out.glob("watchdog-*"))  # a normal run
    again = {r["seed"]: (r["cost"], r["steps"], r["success"]) for r in read_records(out)}
    first = {
        r["seed"]: (r["cost"], r["steps"], r["success"])
        for r in read_records(base_run)
        if r["label"] == "mppi"
    }
    assert again == first
    assert all(r["median_step_time_s"] is None for r in read_records(out))


def test_small_results_are_json():
    recs = read_records(DATA)
    assert {r["method"] for r in recs} == {"into", "mppi", "naive", "ilqg"}
    assert all(FIELDS <= set(r) for r in recs)
    man = json.loads((DATA / "manifest.json").read_text())
    assert set(man["pairs"]) == {f"cartpole__{m}" for m in ("into", "mppi", "naive", "ilqg")}


# -- bad arguments -----------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv, message",
    [
        (["--tasks", "nope", "--methods", "mppi", "--seeds", "1"], "unknown task"),
        (["--tasks", "cartpole", "--methods", "bogus", "--seeds", "1"], "unknown method"),
        (["--tasks", "cartpole", "--methods", "mppi", "--seeds", "0"], "--seeds"),
        (["--tasks", "cartpole", "--methods", "mppi", "--seeds", "x"], "--seeds"),
        (
            ["--tasks", "cartpole", "--methods", "mppi", "--seeds", "1", "--set", "mppi.foo=1"],
            "foo",
        ),
        (
            [
                "--tasks",
                "cartpole",
                "--methods",
                "mppi",
                "--seeds",
                "1",
                "--set",
                "mppi.lambda_=0.2)",
            ],
            "'mppi.lambda_=0.2)': value '0.2)' is neither JSON nor a bare word",
        ),
        (  # a bare word is a string, which the factory refuses (naming the key)
            [
                "--tasks",
                "cartpole",
                "--methods",
                "mppi",
                "--seeds",
                "1",
                "--set",
                "mppi.lambda_=abc",
            ],
            "lambda_",
        ),
        (
            ["--tasks", "cartpole", "--methods", "mppi[candidates=True]", "--seeds", "1"],
            "value of candidates: 'True' is Python; write JSON's true",
        ),
        (["--tasks", "cartpole", "--methods", "into", "--seeds", "1", "--set", "into.k=2"], "k:"),
        (
            ["--tasks", "cartpole", "--methods", "mppi", "--seeds", "1", "--set", "task.bogus=1"],
            "bogus",
        ),
        (
            ["--tasks", "cartpole", "--methods", "mppi", "--seeds", "1", "--set", "into.k=0.5"],
            "not among --methods",
        ),
        (
            ["--tasks", "cartpole", "--methods", "mppi", "--seeds", "1", "--set", "noequals"],
            "expected method.key=value",
        ),
        (
            ["--tasks", "cartpole", "--methods", "mppi", "--seeds", "1", "--devices", "99"],
            "--devices",
        ),
        (["--tasks", "cartpole", "--methods", "into[bogus]", "--seeds", "1"], "unknown preset"),
        (["--tasks", "cartpole", "--methods", "mppi[recommended]", "--seeds", "1"], "preset"),
        (
            ["--tasks", "cartpole", "--methods", "mppi", "--seeds", "1"]
            + ["--set", 'task.costs="bogus"'],
            "costs:",
        ),
        (
            ["--tasks", "cartpole", "--methods", "mppi", "--seeds", "1", "--set", "task.Q=[1,2]"],
            "Q:",
        ),
        (["--tasks", "cartpole", "--methods", "into[lamda_=0.1]", "--seeds", "1"], "lamda_"),
    ],
)
def test_bad_args_exit_2(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["run", *argv, "--out", str(tmp_path / "bad")])
    assert e.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "bad" / "results.jsonl").exists()


def _results(tmp_path: Path, *lines: str, manifest: str | None = None) -> str:
    d = tmp_path / "res"
    d.mkdir()
    (d / "results.jsonl").write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    if manifest is not None:
        (d / "manifest.json").write_text(manifest, encoding="utf-8")
    return str(d)


def _file(tmp_path: Path) -> Path:
    f = tmp_path / "afile"
    f.write_text("x", encoding="utf-8")
    return f


def _corrupt_part(tmp_path: Path) -> list[str]:
    out = tmp_path / "out"
    (out / "parts").mkdir(parents=True)
    (out / "parts" / "cartpole__mppi.jsonl").write_text('{"seed": 0}\n{"seed": 1,\n')
    return [*RUN_MPPI, "--out", str(out), "--resume"]


# (argv builder from tmp_path, texts the one error line must contain)
CASES = {
    "set-task-defaults-int": (
        lambda t: [*RUN_MPPI, "--out", str(t / "o"), "--set", "task.defaults=5"],
        ["defaults:"],
    ),
    "out-is-a-file": (lambda t: [*RUN_MPPI, "--out", str(_file(t))], ["--out", "is a file"]),
    "out-under-a-file": (
        lambda t: [*RUN_MPPI, "--out", str(_file(t) / "sub")],
        ["--out", "cannot create"],
    ),
    "out-cannot-be-created": (
        lambda t: [*RUN_MPPI, "--out", "/proc/into-bench-no/such"],
        ["--out", "cannot create"],
    ),
    "set-horizon-bool": (
        lambda t: [*RUN_MPPI, "--out", str(t / "o"), "--set", "task.horizon=true"],
        ["horizon:", "True"],
    ),
    "set-init-noise-nan": (
        lambda t: [*RUN_MPPI, "--out", str(t / "o"), "--set", "task.init_noise=NaN"],
        ["init_noise:", "finite"],
    ),
    "resume-corrupt-part": (
        _corrupt_part,
        ["--resume", "cartpole__mppi.jsonl: line 2", "--overwrite"],
    ),
    "watchdog-negative": (
        lambda t: [*RUN_MPPI, "--out", str(t / "o"), "--watchdog-minutes=-1"],
        ["--watchdog-minutes", "minutes >= 0", "'-1'"],
    ),
    "watchdog-not-a-number": (
        lambda t: [*RUN_MPPI, "--out", str(t / "o"), "--watchdog-minutes", "soon"],
        ["--watchdog-minutes", "expected a number of minutes", "'soon'"],
    ),
    "watchdog-nan": (
        lambda t: [*RUN_MPPI, "--out", str(t / "o"), "--watchdog-minutes", "nan"],
        ["--watchdog-minutes", "finite"],
    ),
    "ablate-watchdog-negative": (
        lambda t: (
            ["ablate", "--task", "cartpole", "--seeds", "1", "--out", str(t / "o")]
            + ["--watchdog-minutes=-0.5"]
        ),
        ["--watchdog-minutes", "minutes >= 0"],
    ),
    "ablate-unknown-task": (
        lambda t: ["ablate", "--task", "nope", "--seeds", "1", "--out", str(t / "o")],
        ["--task: unknown task 'nope'"],
    ),
    "table-empty-object": (
        lambda t: ["table", _results(t, GOOD_LINE, "{}")],
        ["results.jsonl: line 2", "'task'"],
    ),
    "table-json-array": (
        lambda t: ["table", _results(t, "[1, 2]")],
        ["results.jsonl", "line 1: expected a JSON object, got list"],
    ),
    "table-wrong-field-type": (
        lambda t: ["table", _results(t, json.dumps({"task": "c", "method": "m", "cost": "x"}))],
        ["results.jsonl: line 1", "'cost'"],
    ),
    "plot-empty-object": (
        lambda t: ["plot", _results(t, "{}")],
        ["results.jsonl: line 1", "'task'"],
    ),
    "table-not-json-line-number": (
        lambda t: ["table", _results(t, GOOD_LINE, "", GOOD_LINE, '{"task": ')],
        ["not JSON Lines: line 4"],
    ),
    "table-corrupt-manifest": (
        lambda t: ["table", _results(t, GOOD_LINE, manifest="{not json")],
        ["manifest.json: not JSON"],
    ),
    "table-manifest-not-object": (
        lambda t: ["table", _results(t, GOOD_LINE, manifest="[1]")],
        ["manifest.json: expected a JSON object"],
    ),
    "table-out-under-a-file": (
        lambda t: ["table", str(DATA), "--out", str(_file(t) / "x.md")],
        ["--out", "is a file"],
    ),
    "table-out-is-a-folder": (
        lambda t: ["table", str(DATA), "--out", str(t)],
        ["--out", "is a folder"],
    ),
    "plot-out-is-a-file": (
        lambda t: ["plot", str(DATA), "--out", str(_file(t))],
        ["--out", "is a file"],
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_exits_2_with_one_line(case, tmp_path, capsys):
    make_argv, texts = CASES[case]
    argv = make_argv(tmp_path)
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert len(errors) == 1, err
    for text in texts:
        assert text in errors[0], errors[0]


def test_methods_all_includes_the_methods_beyond_the_paper(capsys):
    """``--methods all`` pairs every registered method (nothing is run here); the
    table lists the new methods in the per-method table, not in Table I's columns."""
    from into_jax import methods

    parser = cli.build_parser()
    args = parser.parse_args(
        ["run", "--tasks", "cartpole", "--methods", "all", "--out", "x", "--seeds", "1"]
    )
    from into_jax import tasks as task_registry

    pairs = cli.standard_pairs(parser, args.tasks, args.methods)(task_registry, methods, {}, {})
    assert [p.method for p in pairs] == [
        "into",
        "mppi",
        "naive",
        "ilqg",
        "into-adaptive",
        "ps",
        "cem",
        "gradshoot",
    ]
    name, over = cli.parse_method_spec(parser, "into-adaptive[ess_target=0.3]", methods.names())
    assert (name, over) == ("into-adaptive", {"ess_target": 0.3})
    _, method_over = cli.parse_sets(parser, ["into-adaptive.k_min=0.1"], methods.names())
    assert method_over == {"into-adaptive": {"k_min": 0.1}}
    recs = [r for r in read_records(DATA) if r["method"] == "into"]
    extra = [dict(r, method="ps", label="ps") for r in recs]
    text = report.markdown_table(recs + extra)
    table_i, per_method = text.split("\n\n")[:2]
    assert "Predictive sampling" not in table_i and "| ps |" in per_method


# -- the folder lock ---------------------------------------------------------------------
HOLD = """
import fcntl, os, sys, time
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT, 0o644)
fcntl.flock(fd, fcntl.LOCK_EX)
os.pwrite(fd, f"{os.getpid()}\\n".encode(), 0)
print("locked", flush=True)
time.sleep(120)
"""


@pytest.fixture
def held_lock(tmp_path):
    """A second process that holds DIR's lock (as a running into-bench would)."""
    out = tmp_path / "locked"
    out.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out / cli.LOCK_NAME)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "locked"
        yield out, proc.pid
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("command", ["run", "ablate"])
def test_second_run_into_a_locked_folder_exits_2(command, held_lock, monkeypatch, capsys):
    out, pid = held_lock

    def no_build(*args, **kwargs):
        raise AssertionError("built a task before taking the lock")

    from into_jax import tasks

    monkeypatch.setattr(runner, "build", no_build)
    monkeypatch.setattr(tasks, "get", no_build)
    argv = (
        [*RUN_MPPI, "--out", str(out)]
        if command == "run"
        else ["ablate", "--task", "cartpole", "--seeds", "1", "--out", str(out)]
    )
    t0 = time.perf_counter()
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"{out} is in use by pid {pid}" in err and "Traceback" not in err
    assert time.perf_counter() - t0 < 30
    assert not (out / "parts").exists() and not (out / "manifest.json").exists()


def test_lock_held_by_this_process_stops_a_cli_subprocess(tmp_path):
    """The other direction: this process holds the lock the CLI takes; ``python -m
    into_jax_benchmarks.cli run`` in a second process exits 2 naming our pid."""
    out = tmp_path / "mine"
    out.mkdir()
    parser = cli.build_parser()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with cli.lock_folder(parser, out) as lock:
        assert lock.read_text().strip() == str(os.getpid())
        proc = subprocess.run(
            [sys.executable, "-m", "into_jax_benchmarks.cli", *RUN_MPPI, "--out", str(out)],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
    assert proc.returncode == 2, proc.stderr
    assert f"{out} is in use by pid {os.getpid()}" in proc.stderr
    assert "Traceback" not in proc.stderr
    # Released: the lock can be taken again at once.
    with cli.lock_folder(parser, out):
        pass


# -- the watchdog ------------------------------------------------------------------------
def _fake_pair(sleep_s: float):
    """A stand-in for ``runner.run_pair`` that takes ``sleep_s`` and compiles nothing."""
    template = json.loads(GOOD_LINE)

    def slow_pair(pair, seeds, *args, **kwargs):
        time.sleep(sleep_s)
        return [
            dict(template, task=pair.task, method=pair.method, label=pair.label, seed=s)
            for s in seeds
        ]

    return slow_pair


def test_watchdog_reports_a_stalled_pair_and_lets_it_finish(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(runner, "WATCHDOG_POLL_S", 0.01)
    monkeypatch.setattr(runner, "run_pair", _fake_pair(0.6))
    out = tmp_path / "o"
    # 0.003 minutes = 0.18 s without progress.
    assert cli.main([*RUN_MPPI, "--out", str(out), "--watchdog-minutes", "0.003"]) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "watchdog" in line]
    ours = [line for line in lines if "cartpole__mppi has made no progress for" in line]
    assert ours, err
    line = ours[0]
    assert line.startswith("into-bench: watchdog: ") and "minutes" in line
    assert 'docs/PERF.md, "The CPU hang"' in line and "not stopped" in line
    stacks = sorted(out.glob("watchdog-*.txt"))
    assert len(stacks) == len(lines)  # one file per report, each name unique
    path = Path(line.rsplit("Python stacks of all threads: ", 1)[1])
    assert path in stacks
    text = path.read_text(encoding="utf-8")
    assert text.startswith("into-bench watchdog: no progress in cartpole__mppi")
    assert "slow_pair" in text  # the main thread's stack, caught in the stalled pair
    assert "Thread 0x" in text or "Current thread" in text
    # The run itself went on to the end.
    assert len(cli.read_jsonl(out / "results.jsonl")) == 1


@pytest.mark.parametrize("minutes", ["0.5", "0"])
def test_watchdog_is_silent_on_a_normal_run_and_off_at_0(minutes, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(runner, "WATCHDOG_POLL_S", 0.01)
    # With 0 the watchdog is off: even a pair far slower than the polls is not reported.
    monkeypatch.setattr(runner, "run_pair", _fake_pair(0.0 if minutes != "0" else 0.3))
    out = tmp_path / "o"
    assert cli.main([*RUN_MPPI, "--out", str(out), "--watchdog-minutes", minutes]) == 0
    assert "watchdog" not in capsys.readouterr().err
    assert not list(out.glob("watchdog-*"))


# -- video -------------------------------------------------------------------------------
def test_video_frame_count(tmp_path, capsys):
    try:
        video._writer()
    except video.VideoUnavailable as err:
        pytest.skip(str(err))
    out = tmp_path / "ep.mp4"
    argv = ["video", "--task", "cartpole", "--method", "mppi", "--seed", "0", "--steps", "6"]
    rc = cli.main(
        [*argv, "--every", "2", *TINY, "--width", "64", "--height", "48", "--out", str(out)]
    )
    captured = capsys.readouterr()
    if rc == 1 and "OpenGL" in captured.err:
        pytest.skip(captured.err.strip())
    assert rc == 0, captured.err
    expected = video.frame_count(6, 2)  # states 0, 2, 4, 6 (no success within 6 steps)
    assert f"wrote {expected} frames" in captured.out
    assert out.stat().st_size > 0
    import imageio.v2 as imageio

    with imageio.get_reader(out) as reader:  # (list(reader) would ask len(): inf)
        frames = [frame for frame in reader]
    assert len(frames) == expected
    assert frames[0].shape == (48, 64, 3)


@pytest.mark.parametrize(
    "extra, text",
    [
        (["--fps", "-1"], "--fps: must be a finite number > 0, got '-1'"),
        (["--fps", "0"], "--fps: must be a finite number > 0, got '0'"),
        (["--fps", "nan"], "--fps: must be a finite number > 0"),
        (["--seed", "4294967296"], "--seed: must be an integer in 0..4294967295"),
        (["--camera", "nosuch"], "--camera 'nosuch': the cartpole model has no such camera; "),
        (["--camera", "3"], "allowed: -1 (the free camera)"),
        (["--set", "into.k=0.5"], "--set into.*: method 'into' is not --method"),
        (["--steps", str(10**12)], f"an episode budget of {10**12} steps"),
        (["--steps", str(10**6), "--width", "4000", "--height", "4000"], "the frames need"),
        (["--out", ""], "--out: empty"),
    ],
)
def test_video_refuses_bad_arguments_before_compiling(extra, text, tmp_path, monkeypatch, capsys):
    def no_record(*args, **kwargs):
        raise AssertionError("compiled an episode")

    monkeypatch.setattr(video, "record", no_record)
    argv = ["video", "--task", "cartpole", "--method", "mppi", "--out", str(tmp_path / "e.mp4")]
    with pytest.raises(SystemExit) as e:
        cli.main([*argv, *TINY, *extra])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "Traceback" not in err
    assert text in err
    assert not list(tmp_path.iterdir())


def test_video_takes_the_free_camera_by_id(tmp_path, monkeypatch, capsys):
    seen = {}
    monkeypatch.setattr(video, "record", lambda task, ctrl, **kw: seen.update(kw) or 3)
    argv = ["video", "--task", "cartpole", "--method", "mppi", "--camera", "-1", *TINY]
    assert cli.main([*argv, "--out", str(tmp_path / "e.mp4")]) == 0
    assert seen["camera"] == "-1" and "wrote 3 frames" in capsys.readouterr().out


# -- errors after validation -------------------------------------------------------------
# These fail (or run) before any compile: runner.run_pair is replaced by a stand-in that
# returns one real record per seed, with the pair's fingerprint (so --resume accepts it).
GOOD = json.loads((DATA / "results.jsonl").read_text(encoding="utf-8").splitlines()[0])

FAKE_RUN = ["run", *RUN]  # two pairs, two seeds (nothing compiles with _fake_pairs)

REAL_ATOMIC_WRITE = store.atomic_write


def _fake_pairs(monkeypatch, fail_on: int | None = None, exc: BaseException | None = None):
    """Replaces ``runner.run_pair``; the ``fail_on``-th call (1-based) raises ``exc``.
    Returns the list of pair keys it was called with."""
    calls: list[str] = []

    def fake(pair, seeds, settings, *args, **kwargs):
        calls.append(pair.key)
        if len(calls) == fail_on:
            raise exc
        fp = spec.fingerprint(settings)
        return [
            dict(GOOD, task=pair.task, method=pair.method, label=pair.label, seed=s)
            | {"settings_fingerprint": fp}
            for s in seeds
        ]

    monkeypatch.setattr(runner, "run_pair", fake)
    return calls


def _enospc_on(name: str):
    """``store.atomic_write`` that fails with a full disk for the file ``name``."""
    real = store.atomic_write

    def write(path, text):
        if Path(path).name == name:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real(path, text)

    return write


@pytest.mark.parametrize("fault", ["exception", "disk-full-part", "ctrl-c"])
def test_a_late_failure_is_one_line_and_keeps_finished_episodes(
    fault, tmp_path, monkeypatch, capsys
):
    out = tmp_path / "o"
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where rescued parts go
    second = "cartpole__mppi[num_samples=4].jsonl"
    if fault == "disk-full-part":
        _fake_pairs(monkeypatch)
        monkeypatch.setattr(store, "atomic_write", _enospc_on(second))
    else:
        exc = KeyboardInterrupt() if fault == "ctrl-c" else ValueError("boom\nline two")
        _fake_pairs(monkeypatch, fail_on=2, exc=exc)
    rc = cli.main([*FAKE_RUN, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == (130 if fault == "ctrl-c" else 1), err
    assert "Traceback" not in err and "line two" not in err
    line = error_line(err)
    # The finished pair is kept, named, and the line says how to continue.
    assert [p.name for p in (out / "parts").iterdir()] == ["cartpole__mppi.jsonl"]
    assert len(read_records(out)) == 2
    assert "1 of 2 parts are in" in line and "(cartpole__mppi.jsonl)" in line
    command = line.split("continue with: ", 1)[1]
    assert command.startswith("into-bench run ") and command.endswith("--resume")
    if fault == "ctrl-c":
        assert line.startswith("into-bench run: interrupted; ")
    elif fault == "exception":
        assert "error: cartpole__mppi[num_samples=4]: ValueError: boom;" in line
    else:
        # The episodes whose part could not be written are saved, and the line says where.
        assert f"cannot write {out / 'parts' / second}: No space left on device" in line
        rescued = Path(line.split("episodes are saved in ", 1)[1].split(" (copy them to ")[0])
        assert rescued.parent == tmp_path and rescued.name.endswith(second)
        recs = [json.loads(x) for x in rescued.read_text().splitlines()]
        assert [(r["label"], r["seed"]) for r in recs] == [
            ("mppi[num_samples=4]", s) for s in (0, 1)
        ]
        monkeypatch.setattr(store, "atomic_write", REAL_ATOMIC_WRITE)
    # The printed command continues the run (and runs only the missing pair).
    calls = _fake_pairs(monkeypatch)
    assert cli.main(shlex.split(command)[1:]) == 0
    assert calls == ["cartpole__mppi[num_samples=4]"]
    assert len(read_records(out)) == 4


ONE = ["--tasks", "cartpole", "--seeds", "1", "--no-progress"]


@pytest.mark.parametrize(
    "argv, texts",
    [
        (["--tasks", "nosuch", "--methods", "mppi", "--seeds", "1"], ["unknown task 'nosuch'"]),
        ([*ONE, "--methods", "mppi", "--first-seed", "4294967296"], ["--first-seed", "0..42949"]),
        (
            ["--tasks", "cartpole", "--methods", "mppi", "--first-seed", "4294967295"]
            + ["--seeds", "2"],
            ["the last seed 4294967296 is beyond 4294967295"],
        ),
        (
            [*ONE, "--methods", f"mppi[num_samples={10**12}]", *TINY],
            [f"num_samples={10**12}", "needs at least", "bytes", "lower num_samples"],
        ),
        (
            [*ONE, "--methods", "mppi", "--episode-steps", "2"]
            + ["--set", 'task.episode_steps={"a":1}'],
            ["--episode-steps and --set task.episode_steps"],
        ),
        ([*ONE, "--methods", "mppi", "--devices", "99", *TINY], ["--devices: must be in 1.."]),
        (
            [*ONE, "--methods", 'mppi[lambda_="0.1"]', *TINY],
            ["lambda_: expected float | None, got '0.1'"],
        ),
        (
            [*ONE, "--methods", "mppi[lambda_=0.1,lambda_=0.2]"],
            ["lambda_ is given twice"],
        ),
        (
            [*ONE, "--methods", "mppi", "--set", "mppi.lambda_=0.1", "--set", "mppi.lambda_=0.2"],
            ["mppi.lambda_ is already set by --set 'mppi.lambda_=0.1'"],
        ),
        ([*ONE, "--methods", "mppi", "--set", "task.horizon=0"], ["horizon: must be an integer"]),
        (
            [*ONE, "--methods", "mppi", "--set", 'task.Q=["2",2,0,0]'],
            ["Q: expected numbers, got ['2', 2, 0, 0], which holds '2'"],
        ),
        (
            ["--tasks", "cartpole", "--methods", "mppi", "--seeds", "1", "--out", ""],
            ["--out: empty"],
        ),
        (
            [*ONE, "--methods", "mppi", "--set", "task.horizon=5", "--episode-steps", str(10**12)],
            [f"an episode budget of {10**12} steps", "lower the episode budget"],
        ),
        ([*ONE, "--methods", "mppi", "--step-timing-calls", "1000000"], ["0..100000"]),
    ],
    ids=[
        "unknown-task",
        "seed-uint32",
        "last-seed-uint32",
        "memory",
        "budget-twice",
        "devices",
        "string-number",
        "key-twice-in-label",
        "key-twice-in-set",
        "bad-task-value",
        "string-in-task-list",
        "empty-out",
        "memory-episodes",
        "step-timing-calls",
    ],
)
def test_a_refused_run_creates_nothing(argv, texts, tmp_path, monkeypatch, capsys):
    calls = _fake_pairs(monkeypatch)
    empty = tmp_path / "empty"  # an existing folder gets nothing either (no lock file)
    empty.mkdir()
    monkeypatch.chdir(tmp_path)  # (where an empty --out would have written)
    for out in (tmp_path / "new" / "out", empty):
        with pytest.raises(SystemExit) as e:
            cli.main(["run", *argv, "--out", str(out)][: None if "--out" not in argv else -2])
        err = capsys.readouterr().err
        assert e.value.code == 2 and "Traceback" not in err
        errors = [line for line in err.splitlines() if ": error: " in line]
        assert len(errors) == 1, err
        for text in texts:
            assert text in errors[0], errors[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"] and not list(empty.iterdir())
    assert calls == []


def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.parametrize(
    "problem", ["parts-is-a-file", "results-is-a-fifo", "part-is-a-folder", "disk-full", "lock"]
)
def test_folder_problems_are_found_before_anything_runs(problem, tmp_path, monkeypatch, capsys):
    calls = _fake_pairs(monkeypatch)
    out = tmp_path / "o"
    out.mkdir()
    texts = {
        "parts-is-a-file": "parts is a file, not a folder",
        "results-is-a-fifo": "results.jsonl is a FIFO, not a file",
        "part-is-a-folder": "cartpole__mppi.jsonl is a folder, not a file",
        "disk-full": "bytes free (a full disk)",
        "lock": "cannot write the lock file",
    }
    if problem == "parts-is-a-file":
        (out / "parts").write_text("x")
    elif problem == "results-is-a-fifo":
        os.mkfifo(out / "results.jsonl")
    elif problem == "part-is-a-folder":
        (out / "parts" / "cartpole__mppi.jsonl").mkdir(parents=True)
    elif problem == "disk-full":
        monkeypatch.setattr(store.shutil, "disk_usage", lambda p: SimpleNamespace(free=0))
    else:  # the lock file cannot be written: a full disk
        monkeypatch.setattr(os, "pwrite", _no_space)
    before = sorted(p.name for p in out.iterdir())
    with pytest.raises(SystemExit) as e:
        cli.main([*FAKE_RUN, "--out", str(out)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "Traceback" not in err
    assert texts[problem] in err and f"--out {out}" in err
    assert calls == []  # nothing ran
    if problem != "lock":  # found before the folder is touched
        assert sorted(p.name for p in out.iterdir()) == before
    if problem == "results-is-a-fifo":
        assert stat.S_ISFIFO(os.stat(out / "results.jsonl").st_mode)


def test_an_unexpected_error_is_one_line_unless_debugging(tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("deep inside\nmore lines")

    monkeypatch.setattr(report, "full_report", broken)
    monkeypatch.delenv("INTO_BENCH_DEBUG", raising=False)
    assert cli.main(["table", str(DATA)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "more lines" not in err
    assert error_line(err) == (
        "into-bench table: error: ZeroDivisionError: deep inside (unexpected; run with "
        "INTO_BENCH_DEBUG=1 for the traceback)"
    )
    monkeypatch.setenv("INTO_BENCH_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        cli.main(["table", str(DATA)])


def test_resume_command():
    argv = ["quick", "--out", "a b", "--overwrite", "--methods", "mppi[k=1]"]
    assert cli.resume_command(argv) == "into-bench quick --out 'a b' --methods 'mppi[k=1]' --resume"
    assert cli.resume_command(["run", "--resume"]) == "into-bench run --resume"
    # quick runs its methods as one program unless told otherwise.
    assert cli.build_parser().parse_args(["quick"]).batch_variants is True
    assert cli.build_parser().parse_args(["quick", "--no-batch-variants"]).batch_variants is False
    run = ["run", "--tasks", "cartpole", "--seeds", "1", "--out", "x"]
    assert cli.build_parser().parse_args(run).batch_variants is None  # auto: off on a CPU
    # quick starts over by default, but not with --resume.
    args = cli.build_parser().parse_args(["quick", "--resume"])
    assert args.overwrite is None and args.resume


def test_gpu_command_buffers_set_xla_flags_only_before_jax(monkeypatch, capsys):
    import sys

    monkeypatch.setenv("XLA_FLAGS", "--xla_dump_to=/tmp/x")
    cli.use_gpu_command_buffers()  # jax is imported in this process: no effect, said so
    assert os.environ["XLA_FLAGS"] == "--xla_dump_to=/tmp/x"
    assert "no effect" in capsys.readouterr().err
    modules = {k: v for k, v in sys.modules.items() if k != "jax"}
    monkeypatch.setattr(sys, "modules", modules)
    cli.use_gpu_command_buffers()
    assert os.environ["XLA_FLAGS"] == "--xla_dump_to=/tmp/x " + cli.GPU_COMMAND_BUFFER_FLAGS
    args = cli.build_parser().parse_args(
        ["run", "--tasks", "cartpole", "--seeds", "1", "--out", "o"]
    )
    assert args.gpu_command_buffers is False and args.compile_workers == 1
    assert args.batch_variants is None  # auto: on wherever the device is not a CPU
