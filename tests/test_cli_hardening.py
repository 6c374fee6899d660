"""Hardening of ``into-bench`` (issue 14): bad input exits 2 with one line naming the
argument, the results folder is locked, temporary files are unique, corrupt files
are named. Nothing here compiles an MJX program: every case fails (or passes) before
a compile, at most after building a task (a trace of one MJX step)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from into_jax_benchmarks import cli, runner

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).parent / "data" / "small_results"
RUN = ["run", "--tasks", "cartpole", "--methods", "mppi", "--seeds", "1", "--no-progress"]
GOOD_LINE = (DATA / "results.jsonl").read_text(encoding="utf-8").splitlines()[0]


@pytest.fixture(autouse=True)
def _cache_dir(tmp_path_factory, monkeypatch):
    if not os.environ.get("INTO_JAX_CACHE_DIR"):
        monkeypatch.setenv("INTO_JAX_CACHE_DIR", str(tmp_path_factory.mktemp("jax_cache")))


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
    return [*RUN, "--out", str(out), "--resume"]


# (argv builder from tmp_path, texts the one error line must contain)
CASES = {
    "set-task-defaults-int": (
        lambda t: [*RUN, "--out", str(t / "o"), "--set", "task.defaults=5"],
        ["defaults:"],
    ),
    "out-is-a-file": (lambda t: [*RUN, "--out", str(_file(t))], ["--out", "is a file"]),
    "out-under-a-file": (
        lambda t: [*RUN, "--out", str(_file(t) / "sub")],
        ["--out", "cannot create"],
    ),
    "out-cannot-be-created": (
        lambda t: [*RUN, "--out", "/proc/into-bench-no/such"],
        ["--out", "cannot create"],
    ),
    "set-horizon-bool": (
        lambda t: [*RUN, "--out", str(t / "o"), "--set", "task.horizon=true"],
        ["horizon:", "True"],
    ),
    "set-init-noise-nan": (
        lambda t: [*RUN, "--out", str(t / "o"), "--set", "task.init_noise=NaN"],
        ["init_noise:", "finite"],
    ),
    "resume-corrupt-part": (
        _corrupt_part,
        ["--resume", "cartpole__mppi.jsonl: line 2", "--overwrite"],
    ),
    "watchdog-negative": (
        lambda t: [*RUN, "--out", str(t / "o"), "--watchdog-minutes=-1"],
        ["--watchdog-minutes", "minutes >= 0", "'-1'"],
    ),
    "watchdog-not-a-number": (
        lambda t: [*RUN, "--out", str(t / "o"), "--watchdog-minutes", "soon"],
        ["--watchdog-minutes", "expected a number of minutes", "'soon'"],
    ),
    "watchdog-nan": (
        lambda t: [*RUN, "--out", str(t / "o"), "--watchdog-minutes", "nan"],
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


# -- the folder lock -------------------------------------------------------------------------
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
        [*RUN, "--out", str(out)]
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
            [sys.executable, "-m", "into_jax_benchmarks.cli", *RUN, "--out", str(out)],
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


# -- temporary files and part names --------------------------------------------------------
def test_temporary_names_are_unique_and_only_stale_ones_are_removed(tmp_path):
    target = tmp_path / "results.jsonl"
    names = {cli.tmp_name(target).name for _ in range(50)}
    assert len(names) == 50
    assert all(n.startswith(f"results.jsonl.{os.getpid()}.") and n.endswith(".tmp") for n in names)
    cli.atomic_write(target, "x\n")
    assert target.read_text() == "x\n" and not list(tmp_path.glob("*.tmp"))

    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    try:
        files = {
            "live": tmp_path / f"a.jsonl.{live.pid}.0123abcd.tmp",
            "dead": tmp_path / f"a.jsonl.{dead.pid}.0123abcd.tmp",
            "own": tmp_path / f"a.jsonl.{os.getpid()}.0123abcd.tmp",
            "other": tmp_path / "a.jsonl.tmp",  # no pid: not ours to judge
        }
        for f in files.values():
            f.write_text("partial")
        cli.remove_stale_tmp(tmp_path)
        assert {k for k, f in files.items() if f.exists()} == {"live", "other"}
    finally:
        live.kill()
        live.wait()


def test_long_labels_get_short_part_names(tmp_path):
    parser = cli.build_parser()
    digits = "1" * 300
    specs = [f"mppi[lambda_=0.{digits}]", f"mppi[lambda_=0.{digits}2]", "mppi[num_samples=4]"]
    pairs = cli.method_pairs(parser, ["cartpole"], specs, {}, {})
    names = [p.part_name for p in pairs]
    assert len(set(names)) == 3
    # Normal names are unchanged (so --resume finds part files of earlier runs).
    assert names[2] == "cartpole__mppi[num_samples=4].jsonl"
    for name in names[:2]:
        assert len(name) <= cli.MAX_PART_STEM + len(".jsonl")
        assert name.startswith("cartpole__mppi[lambda_=0.111")
        # The file system takes the name and its temporary name.
        cli.atomic_write(tmp_path / name, "{}\n")
        assert (tmp_path / name).exists()
        assert len(cli.tmp_name(tmp_path / name).name.encode()) <= 255


# -- corrupt manifest on --resume ------------------------------------------------------------
def test_corrupt_manifest_is_kept_beside_the_new_one(tmp_path, capsys):
    (tmp_path / "manifest.json").write_text('{"commands": ["into-bench run', encoding="utf-8")
    cli.write_manifest(
        tmp_path,
        {"cartpole__mppi": {"seeds": [0]}},
        ["run"],
        label="cpu",
        seeds=[0],
        devices_used=[],
        step_timing_calls=0,
        cache_dir="",
    )
    kept = list(tmp_path.glob("manifest.json.corrupt-*"))
    assert len(kept) == 1
    assert kept[0].read_text(encoding="utf-8") == '{"commands": ["into-bench run'
    err = capsys.readouterr().err
    assert "manifest.json" in err and kept[0].name in err
    man = json.loads((tmp_path / "manifest.json").read_text(encoding="utf-8"))
    assert man["commands"] == ["into-bench run"]


# -- the watchdog (issue 14) -----------------------------------------------------------------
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
    assert cli.main([*RUN, "--out", str(out), "--watchdog-minutes", "0.003"]) == 0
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
    assert cli.main([*RUN, "--out", str(out), "--watchdog-minutes", minutes]) == 0
    assert "watchdog" not in capsys.readouterr().err
    assert not list(out.glob("watchdog-*"))
