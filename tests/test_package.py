"""The package's surface: ``__all__`` holds functions and types, every module is
``into_jax.<module>`` (``docs/DESIGN.md``, "Names at the package level"), and the
distribution claims no generic top-level name ("Packaging")."""

import fnmatch
import importlib.util
import inspect
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import into_jax

ROOT = Path(__file__).resolve().parent.parent
MODULES = sorted(p.stem for p in (ROOT / "into_jax").glob("*.py") if not p.stem.startswith("_"))


def test_all_holds_functions_and_types_only():
    assert len(into_jax.__all__) == len(set(into_jax.__all__))
    for name in into_jax.__all__:
        obj = getattr(into_jax, name)
        assert inspect.isfunction(obj) or inspect.isclass(obj), f"{name}: {type(obj).__name__}"


def test_every_module_is_bound_and_no_package_name_hides_one():
    for m in MODULES:
        assert getattr(into_jax, m) is sys.modules[f"into_jax.{m}"], m
    # Nothing else at the package level: no alias, no factory under a module's name.
    public = {n for n in vars(into_jax) if not n.startswith("_")}
    subpackages = {"tasks"} & public  # bound once something imports into_jax.tasks
    assert public == set(into_jax.__all__) | set(MODULES) | subpackages
    assert callable(into_jax.ilqg.solve) and callable(into_jax.into.into)


# -- packaging: no generic top-level name (docs/DESIGN.md, "Packaging") ---------------------------
def test_the_folders_refuse_their_own_names():
    # Imported as ``tasks`` or ``benchmarks`` (e.g. from the repository root) they would be
    # second copies of into_jax.tasks / into_jax_benchmarks, with registries of their own.
    for folder, name in (("tasks", "into_jax.tasks"), ("benchmarks", "into_jax_benchmarks")):
        spec = importlib.util.spec_from_file_location(
            folder, ROOT / folder / "__init__.py", submodule_search_locations=[]
        )
        module = importlib.util.module_from_spec(spec)
        with pytest.raises(ImportError, match=f"the package {name}"):
            spec.loader.exec_module(module)
    assert "tasks" not in sys.modules and "benchmarks" not in sys.modules


def test_the_folders_are_the_installed_packages_in_a_checkout():
    import into_jax_benchmarks
    from into_jax import tasks

    # In a checkout the links give the folders their installed names.
    for module, name, link in (
        (tasks, "into_jax.tasks", ROOT / "into_jax" / "tasks"),
        (into_jax_benchmarks, "into_jax_benchmarks", ROOT / "into_jax_benchmarks"),
    ):
        folder = name.split(".")[-1].removeprefix("into_jax_")
        assert module.__name__ == name
        assert Path(module.__file__).resolve() == ROOT / folder / "__init__.py"
        assert link.is_symlink() and link.resolve() == ROOT / folder


def test_the_benchmarks_import_no_jax():
    # into-bench table, --help and the argument checks stay fast: the CLI's modules import
    # the library (and JAX) only where a command needs it.
    code = (
        "import sys; import into_jax_benchmarks.cli, into_jax_benchmarks.report; "
        "print(sorted(m for m in ('jax', 'into_jax', 'mujoco') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"


def _packages(folder: str, name: str, skip: tuple[str, ...] = ()) -> set[str]:
    top = ROOT / folder
    return {
        ".".join((name, *p.parent.relative_to(top).parts))
        for p in top.rglob("__init__.py")
        if p.parent.relative_to(top).parts[:1] not in [(s,) for s in skip]
    }


def test_pyproject_installs_every_package_under_into_jax_only():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    setuptools_lib = pytest.importorskip("setuptools")
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    setuptools = config["tool"]["setuptools"]
    expected = {"into_jax"} | _packages("tasks", "into_jax.tasks")
    expected |= _packages("benchmarks", "into_jax_benchmarks", skip=("probes",))
    assert "into_jax.tasks.cartpole" in expected and len(expected) >= 7
    # The packages are found (through the checkout's links), as the wheel build finds them.
    find = setuptools["packages"]["find"]
    assert find["where"] == ["."] and find["namespaces"] is False
    found = setuptools_lib.find_packages(
        where=str(ROOT), include=find["include"], exclude=find["exclude"]
    )
    assert set(found) == expected
    assert setuptools["package-dir"] == {
        "into_jax.tasks": "tasks",
        "into_jax_benchmarks": "benchmarks",
    }
    assert config["project"]["scripts"] == {"into-bench": "into_jax_benchmarks.cli:main"}
    xml = {p.relative_to(ROOT / "tasks").as_posix() for p in (ROOT / "tasks").rglob("*.xml")}
    assert xml and all(fnmatch.fnmatch(x, "*/*.xml") for x in xml)
    assert setuptools["package-data"] == {"into_jax": ["py.typed"], "into_jax.tasks": ["*/*.xml"]}
    assert (ROOT / "into_jax" / "py.typed").is_file()


_OLD_IMPORT = re.compile(
    r"^\s*(?:>>> )?(?:from (?:tasks|benchmarks)\b|import (?:[\w.]+, )*(?:tasks|benchmarks)\b)", re.M
)
_OLD_COMMAND = re.compile(r"-m (?:tasks|benchmarks)\.|[\"']-m[\"'], [\"']benchmarks\.")
# Revisions before the tasks were into_jax.tasks import them as ``tasks``.
_OLD_REVISIONS = {"benchmarks/probes/ab_trace.py"}


def _sources() -> list[Path]:
    """The checkout's code, docs, notebooks and scripts (links not followed; no results)."""
    out = list(ROOT.glob("*.md"))
    for folder in ("into_jax", "tasks", "benchmarks", "tests", "docs", ".ci"):
        for dirpath, dirnames, filenames in os.walk(ROOT / folder):
            dirnames[:] = [d for d in dirnames if d not in ("results", "__pycache__")]
            out += [Path(dirpath) / f for f in filenames]
    return [p for p in out if p.suffix in (".py", ".md", ".ipynb", ".sh", "") and p.is_file()]


def test_code_docs_and_notebooks_use_only_the_installed_names():
    files = _sources()
    assert ROOT / "benchmarks" / "cli.py" in files and ROOT / ".ci" / "run" in files
    bad = []
    for path in files:
        name = path.relative_to(ROOT).as_posix()
        text = path.read_text()
        if path.suffix == ".ipynb":
            cells = json.loads(text)["cells"]
            text = "\n".join("".join(c["source"]) for c in cells)
        if _OLD_IMPORT.search(text) and name not in _OLD_REVISIONS:
            bad.append(f"{name}: {_OLD_IMPORT.search(text).group(0).strip()}")
        if _OLD_COMMAND.search(text):
            bad.append(f"{name}: {_OLD_COMMAND.search(text).group(0)}")
    assert not bad, "\n".join(bad)
