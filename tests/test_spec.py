"""The run spec (``into_jax_benchmarks.spec``): one value rule for ``--set`` and method
labels, presets in labels, the ablation's variants, values that name another method,
short part names for long labels, and the committed folders' settings (what
``--resume`` compares)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from into_jax_benchmarks import cli, spec

pytestmark = pytest.mark.usefixtures("cli_cache_dir")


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


@pytest.mark.parametrize(
    "folder",
    ["table_cpu_cartpole20", "table_cpu_finger_full", "table_cpu_push_full"],
)
def test_committed_full_tables_keep_their_settings(folder):
    # A setting added later (spec.ADDED_LATER, e.g. iLQG's line_search) must not change
    # what the committed folders recorded, or `--resume` on them would redo every pair.
    # Two defaults have changed since they were made: iLQG's linearisation (jacfwd
    # then, "implicit" now) and the recommended InTO (the candidates then; now also the
    # mixture proposal, proposal_share 0.5). With those named as they were, today's
    # settings are theirs; with today's defaults the pairs they concern differ in those
    # keys, so `--resume` reruns them (their results change).
    from into_jax import methods, tasks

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
        valid = methods.valid_keys(s["method"])
        then = {k: v for k, v in THEN.items() if k in valid and k not in s["overrides"]}
        eff = spec.effective_hyperparameters(s["method"], task, {**then, **s["overrides"]})
        for k in then:  # named here, but the defaults then, so not recorded
            eff.pop(k, None)
        assert json.loads(spec.dumps(eff)) == s["effective_hyperparameters"], key
        now = spec.effective_hyperparameters(s["method"], task, s["overrides"])
        if "derivatives" in then and s["method"] != "ps":
            assert now.get("derivatives") == "implicit", key


# The defaults of the settings that changed since the committed full tables were made.
THEN = {"derivatives": "jacfwd", "proposal_share": 0.0, "proposal_feedback": False}
# Since the fresh tables were made: the samples from C were open-loop draws around
# u_iLQG (now under iLQG's feedback policy, in the line search's batch).
THEN_FRESH = {"proposal_feedback": False}


@pytest.mark.parametrize("folder", ["table_cpu_cartpole_fresh", "table_cpu_finger_fresh"])
def test_committed_fresh_tables_keep_their_settings(folder):
    # The tables of the fresh seeds: with the settings that changed since named as they
    # were (THEN_FRESH), their commands give their records; with today's defaults the
    # pairs they concern record the new setting, so `--resume` reruns them.
    from into_jax import methods, tasks

    root = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "tables" / folder
    pairs = json.loads((root / "manifest.json").read_text())["pairs"]
    assert len(pairs) == 8
    task = None
    for key, s in pairs.items():
        assert set(s.get("task_overrides", {})) <= {"episode_steps"}, key  # the finger's 1000
        task = task or tasks.get(s["task"], **s.get("task_overrides", {}))
        assert s["method"] in methods.names(), key
        valid = methods.valid_keys(s["method"])
        then = {k: v for k, v in THEN_FRESH.items() if k in valid and k not in s["overrides"]}
        eff = spec.effective_hyperparameters(s["method"], task, {**then, **s["overrides"]})
        for k in then:
            eff.pop(k, None)
        assert json.loads(spec.dumps(eff)) == s["effective_hyperparameters"], key
        now = spec.effective_hyperparameters(s["method"], task, s["overrides"])
        assert now.get("proposal_feedback", True) is True, key
