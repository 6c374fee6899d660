"""Tests of ``into-bench`` (into_jax_benchmarks.cli): run, resume, table, plot, video, bad args,
and errors after validation (one line, nothing lost, nothing created by a refused run,
special files left alone, one folder however spelt).

Everything calls ``into_jax_benchmarks.cli.main`` in-process so that traced and compiled
programs are shared between tests (tracing MJX costs far more than compiling it).
The run tests use two cheap pairs on a tiny cartpole: ``mppi`` and
``mppi[num_samples=4]``; ``tests/data/small_results`` (a real tiny run of all four
methods, committed) serves the table and plot tests.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import shlex
import stat
import tempfile
import threading
from pathlib import Path
from types import SimpleNamespace

import pytest

from into_jax_benchmarks import cli, report, runner, spec, store, video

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


pytestmark = pytest.mark.usefixtures("cli_cache_dir")


@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "a"
    assert cli.main(["run", *RUN, "--out", str(out)]) == 0
    return out


def _records(out: Path) -> list[dict]:
    with open(out / "results.jsonl", encoding="utf-8") as f:
        return [json.loads(line) for line in f]


def _error_line(err: str) -> str:
    """The one line a failed command printed (status 1 or 130): exactly one."""
    lines = [line for line in err.splitlines() if line.startswith("into-bench ")]
    assert len(lines) == 1, err
    return lines[0]


# -- run ---------------------------------------------------------------------------------
def test_run_writes_jsonl_and_manifest(base_run):
    recs = _records(base_run)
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
    line = _error_line(err)
    assert "cartpole__mppi[num_samples=4]: RuntimeError: injected failure in" in line
    assert "1 of 2 parts are in" in line and "continue with: into-bench run" in line
    assert ran == ["cartpole__mppi"]
    parts = sorted((out / "parts").glob("*.jsonl"))
    assert [p.name for p in parts] == ["cartpole__mppi.jsonl"]
    assert not list((out / "parts").glob("*.tmp"))
    first = parts[0].read_bytes()
    assert len(_records(out)) == 2  # results.jsonl rebuilt after the finished pair

    assert cli.main(["run", *RUN, "--out", str(out), "--resume"]) == 0
    assert (out / "parts" / "cartpole__mppi.jsonl").read_bytes() == first
    recs = _records(out)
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
    again = {r["seed"]: (r["cost"], r["steps"], r["success"]) for r in _records(out)}
    first = {
        r["seed"]: (r["cost"], r["steps"], r["success"])
        for r in _records(base_run)
        if r["label"] == "mppi"
    }
    assert again == first
    assert all(r["median_step_time_s"] is None for r in _records(out))


# -- bad arguments -------------------------------------------------------------------------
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


def test_set_is_json_not_eval():
    parser = cli.build_parser()
    task, methods = cli.parse_sets(
        parser,
        ["task.horizon=5", "into.noise_sigma=[0.1]", 'into.covariance="schur"', "mppi.k=1e-3"],
        ["into", "mppi"],
    )
    assert task == {"horizon": 5}
    assert methods == {"into": {"noise_sigma": [0.1], "covariance": "schur"}, "mppi": {"k": 1e-3}}
    with pytest.raises(SystemExit):
        cli.parse_sets(parser, ["into.k=__import__('os').getcwd()"], ["into"])
    name, over = cli.parse_method_spec(parser, "into[k=0.5,covariance=schur]", ["into"])
    assert (name, over) == ("into", {"k": 0.5, "covariance": "schur"})
    # A bare word is a preset.
    assert cli.parse_method_spec(parser, "into[paper]", ["into"]) == ("into", {"preset": "paper"})
    assert cli.parse_method_spec(parser, "into[paper,k=0.5]", ["into"]) == (
        "into",
        {"preset": "paper", "k": 0.5},
    )


@pytest.mark.parametrize(
    "raw, value",
    [
        ("schur", "schur"),
        ('"schur"', "schur"),
        ("a-b.c_1", "a-b.c_1"),
        ("0.2", 0.2),
        ("1e-3", 1e-3),
        ("-3", -3),
        ("true", True),
        ("false", False),
        ("null", None),
        ("[0.1,0.2]", [0.1, 0.2]),
        ('["a", 1]', ["a", 1]),
    ],
)
def test_one_value_rule_for_set_and_method_labels(raw, value):
    parser = cli.build_parser()
    _, over = cli.parse_sets(parser, [f"into.covariance={raw}"], ["into"])
    assert over == {"into": {"covariance": value}}
    assert cli.parse_method_spec(parser, f"into[covariance={raw}]", ["into"]) == (
        "into",
        {"covariance": value},
    )


@pytest.mark.parametrize("raw", ["0.2)", "a b", "1.2.3", "'schur'", "True", "None", "[1,"])
def test_a_bad_value_exits_2_naming_the_item(raw, capsys):
    parser = cli.build_parser()
    with pytest.raises(SystemExit) as e:
        cli.parse_sets(parser, [f"into.k={raw}"], ["into"])
    assert e.value.code == 2
    assert f"--set 'into.k={raw}'" in capsys.readouterr().err.replace('"', "'")
    with pytest.raises(SystemExit) as e:
        cli.parse_method_spec(parser, f"into[k={raw}]", ["into"])
    assert e.value.code == 2
    assert "value of k" in capsys.readouterr().err


def test_into_paper_preset_is_the_papers_settings_exactly():
    from into_jax import methods, tasks

    paper = {
        "cartpole": dict(num_samples=3, lambda_=0.1, beta=1e-3, k=1.0, noise_sigma=0.25),
        "finger_spinner": dict(num_samples=10, lambda_=0.5, beta=0.25, k=1.0, noise_sigma=0.25),
        "push_object": dict(num_samples=50, lambda_=0.25, beta=1.0, k=1.0, noise_sigma=0.25),
        "obstacle_avoidance": dict(num_samples=50, lambda_=0.1, beta=20.0, k=1.0, noise_sigma=0.25),
    }
    for name, expected in paper.items():
        task = tasks.get(name)
        # The paper's values, with the paper's (off) value of what the recommendation adds.
        assert methods.hyperparameters("into", task, preset="paper") == {
            **expected,
            "candidates": False,
        }
        # Overrides win over the preset; the recommended preset adds only its overlay.
        assert methods.hyperparameters("into", task, preset="paper", k=0.5)["k"] == 0.5
        assert methods.hyperparameters("into", task, preset="recommended") == {
            **expected,
            **methods.RECOMMENDED["into"],
        }
        # Either preset's settings, passed back as overrides, give the same settings.
        for preset in methods.presets("into"):
            params = methods.hyperparameters("into", task, preset=preset)
            assert methods.hyperparameters("into", task, **params) == params
    with pytest.raises(ValueError, match="preset"):
        methods.hyperparameters("mppi", tasks.get("cartpole"), preset="recommended")
    with pytest.raises(TypeError, match="into: unexpected hyperparameter 'lamda_'; valid: "):
        methods.make_controller("into", tasks.get("cartpole"), lamda_=0.1)


def test_ablation_variants():
    from into_jax import methods, tasks

    specs = cli.ablation_specs(tasks.get("cartpole"), methods, {})
    assert specs[0] == "into"
    for label in (
        "into[sample_around=ilqg]",
        "into[covariance=schur]",
        "into[k=0]",
        "into[k=0.5]",
        "into[beta=0.0001]",
        "into[beta=0.01]",
    ):
        assert label in specs
    # Variants equal to the default (k = 1, beta x 1, quu, previous) are the baseline.
    assert "into[k=1]" not in specs and "into[covariance=quu]" not in specs
    parser = cli.build_parser()
    pairs = cli.method_pairs(parser, ["cartpole"], specs, {}, {"into": {"lambda_": 0.2}})
    assert all(p.overrides["lambda_"] == 0.2 for p in pairs)
    assert {p.overrides.get("k") for p in pairs} >= {0, 0.5}


# -- table and plot on committed results ------------------------------------------------------
def test_table(tmp_path, capsys):
    md = tmp_path / "table.md"
    assert cli.main(["table", str(DATA), "--out", str(md)]) == 0
    text = capsys.readouterr().out
    assert md.read_text().strip() == text.strip()
    assert "## Table I (ours)" in text
    assert "Table I of the paper" in text and "NOT our results" in text
    for ref in ("6.69e+03", "1.45e+08", "2.12e+11", "8.79e+05", "11.376", "33.13"):
        assert ref in text
    for method in ("Ours (InTO)", "MPPI", "Naive", "iLQG"):
        assert method in text
    claims = text.split("qualitative claims")[-1]
    assert claims.count("| **") == 6
    assert "**not measured**" in claims  # the small results have cartpole only
    verdicts = dict((c, v) for c, v, _ in report.claims(report.summarize(_records(DATA))))
    assert verdicts["iLQG fails (0 %) the three contact tasks"] == report.UNMEASURED
    assert verdicts["iLQG is best on cartpole (lowest cost)"] in (report.HOLDS, report.FAILS)


def test_table_of_several_folders_joins_them_and_refuses_a_repeated_episode(tmp_path, capsys):
    # A second folder with the same episodes under another task name joins the table;
    # the same episodes in two folders are refused (exit 2, naming both folders).
    other = tmp_path / "other"
    other.mkdir()
    lines = (DATA / "results.jsonl").read_text().splitlines()
    renamed = [json.dumps({**json.loads(line), "task": "push_object"}) for line in lines]
    (other / "results.jsonl").write_text("\n".join(renamed) + "\n")
    assert cli.main(["table", str(DATA), str(other), str(DATA)]) == 0
    text = capsys.readouterr().out
    claims = text.split("qualitative claims")[-1]
    assert "push_object" in claims and "cartpole" in claims
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "results.jsonl").write_text((DATA / "results.jsonl").read_text())
    with pytest.raises(SystemExit) as e:
        cli.main(["table", str(DATA), str(copy)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert str(copy) in err and str(DATA) in err and "seed 0" in err


def test_table_missing_dir(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["table", str(tmp_path)])
    assert e.value.code == 2
    assert "results.jsonl" in capsys.readouterr().err


def test_plot(tmp_path):
    pytest.importorskip("matplotlib")
    assert cli.main(["plot", str(DATA), "--out", str(tmp_path / "plots")]) == 0
    names = {"cost.png", "success.png", "planning_time.png", "cost_curve.png"}
    assert {p.name for p in (tmp_path / "plots").iterdir()} == names
    for name in names:
        data = (tmp_path / "plots" / name).read_bytes()
        assert len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"


def test_small_results_are_json():
    recs = _records(DATA)
    assert {r["method"] for r in recs} == {"into", "mppi", "naive", "ilqg"}
    assert all(FIELDS <= set(r) for r in recs)
    man = json.loads((DATA / "manifest.json").read_text())
    assert set(man["pairs"]) == {f"cartpole__{m}" for m in ("into", "mppi", "naive", "ilqg")}


# -- video ---------------------------------------------------------------------------------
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
    recs = [r for r in _records(DATA) if r["method"] == "into"]
    extra = [dict(r, method="ps", label="ps") for r in recs]
    text = report.markdown_table(recs + extra)
    table_i, per_method = text.split("\n\n")[:2]
    assert "Predictive sampling" not in table_i and "| ps |" in per_method


def test_claim_verdicts_need_every_task_to_hold_outright():
    from into_jax_benchmarks import report

    tasks_all = report.TASK_ORDER
    assert report._verdict(True, list(tasks_all), tasks_all) == report.HOLDS
    assert report._verdict(True, ["cartpole"], tasks_all) == report.PARTIAL
    assert report._verdict(False, ["cartpole"], tasks_all) == report.FAILS


@pytest.mark.parametrize(
    "folder",
    ["table_cpu_cartpole20", "table_cpu_finger_full", "table_cpu_push_full"],
)
def test_committed_full_tables_keep_their_settings(folder):
    # A setting added later (spec.ADDED_LATER, e.g. iLQG's line_search) must not change
    # what the committed folders recorded, or `--resume` on them would redo every pair.
    # They were made with iLQG's jacfwd linearisation, the default then: with it named,
    # today's settings are theirs; with today's default ("implicit") the methods that
    # run iLQG differ in that one key, so `--resume` reruns them (their results change).
    from into_jax import methods, tasks
    from into_jax_benchmarks import spec

    root = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "tables" / folder
    pairs = json.loads((root / "manifest.json").read_text())["pairs"]
    assert pairs
    built = {}  # building a task traces its functions: once per task config
    for key, rec in pairs.items():
        s = rec.get("settings", rec)
        config = json.dumps([s["task"], s.get("task_overrides", {})], sort_keys=True)
        if config not in built:
            built[config] = tasks.get(s["task"], **s.get("task_overrides", {}))
        task = built[config]
        runs_ilqg = "derivatives" in methods.valid_keys(s["method"])
        then = {"derivatives": "jacfwd"} if runs_ilqg else {}
        eff = spec.effective_hyperparameters(s["method"], task, {**then, **s["overrides"]})
        if runs_ilqg and "derivatives" not in s["overrides"]:
            del eff["derivatives"]  # the default then, so not recorded
        assert json.loads(spec.dumps(eff)) == s["effective_hyperparameters"], key
        now = spec.effective_hyperparameters(s["method"], task, s["overrides"])
        if runs_ilqg and s["method"] != "ps":
            assert now.get("derivatives") == "implicit", key


# -- errors after validation (issue 27) --------------------------------------------------------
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
    line = _error_line(err)
    # The finished pair is kept, named, and the line says how to continue.
    assert [p.name for p in (out / "parts").iterdir()] == ["cartpole__mppi.jsonl"]
    assert len(_records(out)) == 2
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
    assert len(_records(out)) == 4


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


def test_an_unexpected_error_is_one_line_unless_debugging(tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("deep inside\nmore lines")

    monkeypatch.setattr(report, "full_report", broken)
    monkeypatch.delenv("INTO_BENCH_DEBUG", raising=False)
    assert cli.main(["table", str(DATA)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "more lines" not in err
    assert _error_line(err) == (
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
    # quick starts over by default, but not with --resume.
    args = cli.build_parser().parse_args(["quick", "--resume"])
    assert args.overwrite is None and args.resume


# -- never writing over what is not ours --------------------------------------------------------
def test_table_out_writes_into_a_fifo_and_leaves_it_a_fifo(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    # Nobody reads it: refused at once (no hang), the FIFO left as it is.
    with pytest.raises(SystemExit) as e:
        cli.main(["table", str(DATA), "--out", str(fifo)])
    assert e.value.code == 2
    assert "is a FIFO that nobody reads" in capsys.readouterr().err
    # A reader (and a writer of ours that holds it open until the table is written, so
    # that the reader sees the end only after the table).
    rfd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    hold = os.open(fifo, os.O_WRONLY)
    os.set_blocking(rfd, True)
    got: list[bytes] = []

    def read():
        while chunk := os.read(rfd, 1 << 16):
            got.append(chunk)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert cli.main(["table", str(DATA), "--out", str(fifo)]) == 0
    finally:
        os.close(hold)
        reader.join(timeout=30)
        os.close(rfd)
    text = capsys.readouterr().out
    assert b"".join(got) == (text.strip() + "\n").encode()
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and sorted(tmp_path.iterdir()) == [fifo]


def test_table_out_onto_a_character_device_writes_in_place(tmp_path, capsys):
    """A private copy of /dev/null (where the system allows one): never the real node."""
    node = tmp_path / "null"
    try:
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except (PermissionError, OSError) as err:
        pytest.skip(f"cannot make a device node here: {err}")
    rdev = os.stat(node).st_rdev
    assert cli.main(["table", str(DATA), "--out", str(node)]) == 0
    assert "## Table I (ours)" in capsys.readouterr().out
    st = os.stat(node)
    assert stat.S_ISCHR(st.st_mode) and st.st_rdev == rdev
    assert sorted(tmp_path.iterdir()) == [node]  # no temporary file left


def test_plot_leaves_a_fifo_in_its_folder_as_it_is(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    os.mkfifo(tmp_path / "cost.png")  # nobody reads it
    assert cli.main(["plot", str(DATA), "--out", str(tmp_path)]) == 1
    line = _error_line(capsys.readouterr().err)
    assert line == (
        f"into-bench plot: error: cannot write {tmp_path / 'cost.png'}: is a FIFO that nobody "
        "reads (left as it is)"
    )
    assert stat.S_ISFIFO(os.stat(tmp_path / "cost.png").st_mode)


def test_atomic_write_keeps_links_and_modes_and_refuses_folders(tmp_path):
    target = tmp_path / "real.md"
    target.write_text("old")
    target.chmod(0o600)
    link = tmp_path / "link.md"
    link.symlink_to(target)
    cli.atomic_write(link, "new")
    assert link.is_symlink() and target.read_text() == "new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    folder = tmp_path / "folder"
    folder.mkdir()
    with pytest.raises(IsADirectoryError, match="is a folder, not a file"):
        cli.atomic_write(folder, "x")
    assert folder.is_dir() and not list(folder.iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "link.md", "real.md"]


# -- one folder, however spelt ------------------------------------------------------------------
def test_two_spellings_of_one_folder_are_one_folder(tmp_path, capsys):
    assert cli.main(["table", str(DATA)]) == 0
    alone = capsys.readouterr().out
    link = tmp_path / "link"
    link.symlink_to(DATA)
    spellings = [
        str(DATA),
        str(DATA) + "/",
        os.path.relpath(DATA),
        str(DATA / "." / "parts" / ".."),
        str(link),
    ]
    assert cli.main(["table", *spellings]) == 0
    assert capsys.readouterr().out == alone
    # Writing the table over one of its inputs is refused, however spelt.
    with pytest.raises(SystemExit) as e:
        cli.main(["table", str(link) + "/", "--out", str(DATA / "results.jsonl")])
    assert e.value.code == 2
    assert "is an input of the table" in capsys.readouterr().err


# -- the report's intervals and decisions (issue 24) ------------------------------------------
def _rows(costs_a, ok_a, costs_b, ok_b, seeds_b=None):
    from into_jax_benchmarks import report

    def recs(label, costs, ok, seeds):
        return [
            dict(task="cartpole", method="into", label=label, seed=s, cost=c, success=o)
            for s, c, o in zip(seeds, costs, ok, strict=True)
        ]

    seeds_a = list(range(len(costs_a)))
    stats = report.summarize(
        recs("into", costs_a, ok_a, seeds_a)
        + recs("mppi", costs_b, ok_b, seeds_b if seeds_b is not None else seeds_a)
    )
    return stats[("cartpole", "into")], stats[("cartpole", "mppi")]


def test_bootstrap_comparison_pairs_seeds_and_brackets_the_estimate():
    from into_jax_benchmarks import report

    # a is half of b on every seed: the paired ratio is exactly 0.5 in every resample.
    a, b = _rows([1.0, 2.0, 3.0, 4.0], [True] * 4, [2.0, 4.0, 6.0, 8.0], [True] * 4)
    c = report.bootstrap_comparison(a, b)
    assert c["paired"] and c["ratio"] == pytest.approx(0.5)
    assert c["ratio_ci"] == pytest.approx((0.5, 0.5))
    assert c["d_success"] == 0 and c["d_success_ci"] == (0.0, 0.0)
    assert report.comparison_verdict(c) == "better"
    # Success first: 4/4 against 0/4 is better whatever the cost.
    a, b = _rows([9.0] * 4, [True] * 4, [1.0] * 4, [False] * 4)
    c = report.bootstrap_comparison(a, b)
    assert c["d_success"] == 100 and c["d_success_ci"][0] == 100
    assert report.comparison_verdict(c) == "better"
    # Overlapping, noisy costs on other seeds: unpaired, and no difference shown.
    a, b = _rows([1.0, 5.0, 2.0, 6.0], [True] * 4, [2.0, 4.0, 1.0, 6.0], [True] * 4, [7, 8, 9, 10])
    c = report.bootstrap_comparison(a, b)
    assert not c["paired"]
    lo, hi = c["ratio_ci"]
    assert lo < c["ratio"] < hi and lo < 1 < hi
    assert report.comparison_verdict(c) == "no difference shown"


def test_table_filters_seeds_and_renders_decisions(tmp_path):
    from into_jax_benchmarks import report

    base = dict(
        task="cartpole", method="into", label="into", success=True, cost=1.0, planning_time_s=1.0
    )
    decided = dict(
        ess_median=1.0,
        won_by_previous_frac=0.25,
        won_by_ilqg_frac=0.75,
        won_by_q_frac=0.0,
        won_by_c_frac=0.0,
        pick_changed_frac=0.5,
        kl_share_median=0.4,
        beta_median=1e-3,
    )
    records = [dict(base, seed=s, **decided) for s in (0, 1, 100)]
    records += [dict(base, label="mppi", method="mppi", seed=s, cost=3.0) for s in (0, 1, 100)]
    text = report.full_report(records)
    assert "## Who decided the samplers' steps" in text
    assert "| Cartpole | into |  | 1 | 0.25 | 0.75 | 0.00 | 0.00 | 0.50 | 0.40 | 0.001 |" in text
    assert (
        "| Cartpole | mppi | 3 / 3 paired | +0 [+0, +0] | 0.333 [0.333, 0.333] | better |" in text
    )
    assert cli.seed_ranges("0-1,100") == frozenset({0, 1, 100})
    with pytest.raises(argparse.ArgumentTypeError, match="seed ranges"):
        cli.seed_ranges("0-x")
    with pytest.raises(argparse.ArgumentTypeError, match="A <= B"):
        cli.seed_ranges("5-1")


def test_method_values_may_name_another_method():
    parser = cli.build_parser()
    pairs = cli.method_pairs(
        parser, ["cartpole", "finger_spinner"], ["ps[use_ilqg=true,num_samples=@into]"], {}, {}
    )
    assert [p.overrides["num_samples"] for p in pairs] == [3, 10]
    assert {p.label for p in pairs} == {"ps[use_ilqg=true,num_samples=@into]"}
    with pytest.raises(SystemExit):
        cli.method_pairs(parser, ["cartpole"], ["ps[num_samples=@nosuch]"], {}, {})
    with pytest.raises(SystemExit):
        cli.method_pairs(parser, ["cartpole"], ["ps[noise_sigma=@ilqg]"], {}, {})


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
