"""Variants of a method in one compiled program (``into-bench ... --batch-variants``,
the default of ``ablate``; issue 13, item 3). (The traced ``covariance`` of InTO:
``tests/test_sampling.py``.)

The CLI runs use a tiny cartpole (horizon 5, 8 steps) and two InTO variants that
differ in every hyperparameter ``ablate`` varies (``sample_around``, ``covariance``,
``k``, ``beta``): once batched (one episode program, one step program) and once as
separate pairs (two episode programs), all in module-scoped fixtures so that each
program is compiled once for the whole file.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from into_jax_benchmarks import cli, runner
from into_jax_benchmarks.spec import pair_settings, part_stem

# The paper's preset (no zero-noise candidates): with the candidates on, K = 3 and
# lambda = 0.1 on the cartpole, every ablate variant gives the same episodes (the
# candidates always win), and a test of equal costs could not tell them apart.
VARIANTS = "into[paper],into[paper,covariance=schur,sample_around=ilqg,k=0.5,beta=0.01]"
RUN = [
    "run",
    "--tasks",
    "cartpole",
    "--methods",
    VARIANTS,
    "--seeds",
    "2",
    "--set",
    "task.horizon=5",
    "--set",
    "task.episode_steps=8",
    "--no-progress",
]
LABELS = VARIANTS.split(",", 1)
PARTS = [part_stem(f"cartpole__{label}") + ".jsonl" for label in LABELS]


pytestmark = pytest.mark.usefixtures("cli_cache_dir")


def _records(out: Path) -> dict[tuple[str, int], dict]:
    with open(out / "results.jsonl", encoding="utf-8") as f:
        return {(r["label"], r["seed"]): r for r in map(json.loads, f)}


@pytest.fixture(scope="module")
def batched(tmp_path_factory):
    """The two variants as one group; how many programs that compiled."""
    out = tmp_path_factory.mktemp("batched") / "out"
    programs, steps = len(runner._PROGRAMS), len(runner._STEPS)
    argv = [*RUN, "--batch-variants", "--step-timing-calls", "3", "--out", str(out)]
    assert cli.main(argv) == 0
    return out, len(runner._PROGRAMS) - programs, len(runner._STEPS) - steps


@pytest.fixture(scope="module")
def separate(tmp_path_factory):
    """The same two variants as two pairs (``run``'s default: no batching)."""
    out = tmp_path_factory.mktemp("separate") / "out"
    programs = len(runner._PROGRAMS)
    assert cli.main([*RUN, "--step-timing-calls", "0", "--out", str(out)]) == 0
    return out, len(runner._PROGRAMS) - programs


@pytest.mark.slow  # about 4 compiles of the CLI's programs (minutes on CI)
def test_batched_variants_compile_once_and_equal_separate_pairs(batched, separate):
    out_b, new_programs, new_steps = batched
    out_s, new_separate = separate
    # One episode program; each variant's step timed on its own program.
    assert (new_programs, new_steps) == (1, 2)
    assert new_separate == 2
    b, s = _records(out_b), _records(out_s)
    assert sorted(b) == sorted(s) == [(lab, seed) for lab in sorted(LABELS) for seed in (0, 1)]
    for key in b:
        # Same per-episode values as separate pairs. Not bit-identical: the batched
        # program traces the differing settings, which takes other (equivalent) code
        # paths, e.g. a traced sample_around rolls the samples out apart from iLQG's
        # line search, and a traced covariance computes both forms and selects one.
        np.testing.assert_allclose(b[key]["cost"], s[key]["cost"], rtol=1e-5)
        assert (b[key]["success"], b[key]["steps"]) == (s[key]["success"], s[key]["steps"])
        if "cost_curve" in s[key]:
            np.testing.assert_allclose(b[key]["cost_curve"], s[key]["cost_curve"], rtol=1e-5)
        # The same settings (so --resume accepts either's parts).
        assert b[key]["settings_fingerprint"] == s[key]["settings_fingerprint"]
        assert b[key]["batched_variants"] == 2 and s[key]["batched_variants"] == 1
        assert b[key]["traced_hyperparameters"] == ["beta", "covariance", "k", "sample_around"]
        assert s[key]["traced_hyperparameters"] == []
        assert b[key]["median_step_time_s"] > 0 and s[key]["median_step_time_s"] is None
    # The variants differ (a mix-up of variants in the batch would show).
    assert b[(LABELS[0], 0)]["cost"] != b[(LABELS[1], 0)]["cost"]
    # The shared program's compile and wall time on every record of the group.
    for field in ("compile_time_s", "batch_time_s"):
        assert len({r[field] for r in b.values()}) == 1, field
    # Each variant's step program is its own (the same for its seeds).
    for label in LABELS:
        assert len({r["step_compile_time_s"] for k, r in b.items() if k[0] == label}) == 1
    assert not any(r["compile_reused"] for r in b.values())
    parts = sorted(p.name for p in (out_b / "parts").iterdir())
    assert parts == sorted(p.name for p in (out_s / "parts").iterdir())
    assert parts == sorted(PARTS)
    man_b = json.loads((out_b / "manifest.json").read_text())
    man_s = json.loads((out_s / "manifest.json").read_text())
    assert man_b["pairs"] == man_s["pairs"]


@pytest.mark.slow  # about 4 compiles of the CLI's programs (minutes on CI)
def test_resume_of_a_group(batched, separate, tmp_path, monkeypatch):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(batched[0], out)
    argv = [*RUN, "--batch-variants", "--step-timing-calls", "0", "--out", str(out), "--resume"]

    def refuse(*args, **kwargs):
        raise AssertionError("nothing should run")

    # A group whose pairs are all done is skipped.
    with monkeypatch.context() as m:
        m.setattr(runner, "run_group", refuse)
        m.setattr(runner, "run_pair", refuse)
        assert cli.main(argv) == 0
    # A partly done group runs only its missing pair (alone: the program of the
    # separate run above, reused), and leaves the other part as it was.
    kept = (out / "parts" / PARTS[0]).read_bytes()
    (out / "parts" / PARTS[1]).unlink()
    ran, real = [], runner.run_pair

    def run_pair(pair, *args, **kwargs):
        ran.append(pair.key)
        return real(pair, *args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(runner, "run_group", refuse)
        m.setattr(runner, "run_pair", run_pair)
        assert cli.main(argv) == 0
    assert ran == [f"cartpole__{LABELS[1]}"]
    assert (out / "parts" / PARTS[0]).read_bytes() == kept
    recs = _records(out)
    assert len(recs) == 4
    rerun = recs[(LABELS[1], 0)]
    assert rerun["batched_variants"] == 1 and rerun["compile_reused"]
    assert rerun["cost"] == _records(separate[0])[(LABELS[1], 0)]["cost"]


def test_ablation_variants_form_one_group():
    """All of ablate's cartpole variants share one program, and so do the sampler
    methods of a task with one sample count (iLQG joins them); pairs that differ in
    something static (the count, a vector noise_sigma, the mixing rule, a method that
    is not a sampler) do not."""
    from into_jax import methods
    from into_jax import tasks as task_registry

    parser = cli.build_parser()
    task = task_registry.get("cartpole")
    pairs = cli.ablation_pairs(parser, "cartpole")(task_registry, methods, {}, {})
    settings = {p.key: pair_settings(p, task, [0, 1]) for p in pairs}
    groups = runner.group_pairs(pairs, settings)
    assert [len(g) for g in groups] == [len(pairs)] and len(pairs) == 7
    assert runner.varying_keys(pairs, settings) == ("beta", "covariance", "k", "sample_around")

    specs = [
        "into",
        "mppi",
        "into[k=0.5]",
        "into[num_samples=4]",  # another count
        "into[noise_sigma=[0.1]]",  # a vector noise_sigma is static
        "into[noise_sigma=[0.2]]",
        "mppi[lambda_=0.3]",
        "into[k=1]",  # the settings of into, in the group all the same
        "ilqg",
        "ps[use_ilqg=true,num_samples=3]",  # its default K is its own (128)
        "cem",  # not a sampler configuration
        "into-adaptive",  # the agreement rule: static
        "into-adaptive[beta=0.1]",
    ]
    pairs = cli.method_pairs(parser, ["cartpole"], specs, {}, {})
    settings = {p.key: pair_settings(p, task, [0]) for p in pairs}
    groups = [[p.label for p in g] for g in runner.group_pairs(pairs, settings)]
    assert groups == [
        ["into", "mppi", "into[k=0.5]", "mppi[lambda_=0.3]", "into[k=1]", "ilqg"]
        + ["ps[use_ilqg=true,num_samples=3]"],
        ["into[num_samples=4]"],
        ["into[noise_sigma=[0.1]]"],
        ["into[noise_sigma=[0.2]]"],
        ["cem"],
        ["into-adaptive", "into-adaptive[beta=0.1]"],
    ]
    batch = [p for p in pairs if p.label in groups[0]]
    assert runner.varying_keys(batch, settings) == (
        "beta",
        "candidates",
        "greedy",
        "k",
        "lambda_",
        "num_active",
        "plan_from_ilqg",
        "proposal_share",  # the recommended into's mixture, 0 for the others
        "use_ilqg",
    )
    # Pairs that differ in nothing traceable run alone (nothing to vmap over).
    pairs = [p for p in pairs if p.label in ("into", "into[k=1]")]
    assert [len(g) for g in runner.group_pairs(pairs, settings)] == [1, 1]
