"""``into-bench``'s argument checks that need no compile: a name given twice in
``--tasks``/``--methods``, a ``--reference`` label the folders do not hold, and a
compilation-cache folder that is a file (``INTO_JAX_CACHE_DIR``).

Each refused command exits 2 with one line naming the item, before any task is
built; ``tests/data/small_results`` (a committed tiny run) serves ``table``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import into_jax
from into_jax_benchmarks import cli

DATA = Path(__file__).parent / "data" / "small_results"


def _error_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if ": error: " in line]


def _exit_2(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    assert "Traceback" not in err
    errors = _error_lines(err)
    assert len(errors) == 1, err
    return errors[0]


@pytest.mark.parametrize(
    "command, tasks, methods, flag, name",
    [
        ("run", "cartpole,cartpole", "mppi", "--tasks", "'cartpole'"),
        ("run", "cartpole,finger_spinner,cartpole", "mppi", "--tasks", "'cartpole'"),
        ("run", "cartpole", "mppi,mppi", "--methods", "'mppi'"),
        ("run", "cartpole", "into[k=0.5],mppi,into[ k=0.5]", "--methods", "'into[k=0.5]'"),
        ("quick", "cartpole,cartpole", None, "--tasks", "'cartpole'"),
        # The untuned tasks are known to the CLI (tasks.names("all")).
        ("run", "pendulum,push_t,pendulum", "ilqg", "--tasks", "'pendulum'"),
    ],
)
def test_a_repeated_name_exits_2_naming_it(
    command, tasks, methods, flag, name, tmp_path, monkeypatch, capsys
):
    monkeypatch.setenv("INTO_JAX_CACHE_DIR", str(tmp_path / "cache"))
    argv = [command, "--tasks", tasks, "--seeds", "1", "--out", str(tmp_path / "o")]
    if methods is not None:
        argv += ["--methods", methods]
    line = _exit_2(argv, capsys)
    assert f"{flag}: {name} is given twice" in line, line
    assert not (tmp_path / "o").exists()


def test_distinct_labels_of_one_method_are_not_repeats(tmp_path, monkeypatch, capsys):
    # into and into[paper] are two rows; the run gets past the repeat check and stops
    # at the unknown task given after them.
    monkeypatch.setenv("INTO_JAX_CACHE_DIR", str(tmp_path / "cache"))
    argv = ["run", "--tasks", "nosuch", "--methods", "into,into[paper]", "--seeds", "1"]
    line = _exit_2([*argv, "--out", str(tmp_path / "o")], capsys)
    assert "unknown task 'nosuch'" in line and "twice" not in line


def test_table_refuses_an_unknown_reference_naming_the_labels(capsys):
    line = _exit_2(["table", str(DATA), "--reference", "nosuch"], capsys)
    assert "--reference: no row is labelled 'nosuch'" in line, line
    for label in ("into", "mppi", "naive", "ilqg"):
        assert label in line.split("the folders hold", 1)[1], line


def test_table_takes_a_reference_the_folder_holds(capsys):
    # (That folder predates the decision fields, so it prints no comparisons.)
    assert cli.main(["table", str(DATA), "--reference", "mppi"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("## Table I (ours)") and not captured.err


def test_cache_dir_that_is_a_file_is_refused_by_the_library(tmp_path, monkeypatch):
    afile = tmp_path / "afile"
    afile.write_text("x", encoding="utf-8")
    monkeypatch.setenv("INTO_JAX_CACHE_DIR", str(afile))
    with pytest.raises(ValueError, match=r"^INTO_JAX_CACHE_DIR: .*afile is a file, not a folder"):
        into_jax.enable_compilation_cache()
    with pytest.raises(ValueError, match=r"^path: .*afile/sub cannot be created"):
        into_jax.enable_compilation_cache(afile / "sub")


def test_cli_runs_without_the_cache_when_its_folder_is_a_file(tmp_path, monkeypatch, capsys):
    # The cache is switched on before the pairs are built: the line about it comes
    # first, then the (cheap) refusal of the repeated task ends the command.
    afile = tmp_path / "afile"
    afile.write_text("x", encoding="utf-8")
    monkeypatch.setenv("INTO_JAX_CACHE_DIR", str(afile))
    argv = ["run", "--tasks", "cartpole,cartpole", "--methods", "mppi", "--seeds", "1"]
    with pytest.raises(SystemExit) as e:
        cli.main([*argv, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    assert "FileExistsError" not in err and "unexpected" not in err, err
    assert (
        f"JAX compilation cache: off, running without it: INTO_JAX_CACHE_DIR: {afile} is a "
        "file, not a folder" in err
    ), err
    assert afile.read_text(encoding="utf-8") == "x"


def test_tasks_all_stays_the_papers_four(capsys):
    from into_jax import tasks
    from into_jax_benchmarks import spec

    parser = cli.build_parser()
    known, four = tasks.names("all"), tasks.names()
    assert spec.parse_list(parser, "all", known, "tasks", all_names=four) == four
    assert spec.parse_list(parser, "reacher,cartpole", known, "tasks") == ["reacher", "cartpole"]
