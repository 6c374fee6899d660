"""The package's import graph: no cycles, the library never imports the tasks or the CLI.

Reads the sources with ``ast`` (imports nothing, runs in well under a second).
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "into_jax"


def _module_imports(path: Path) -> set[str]:
    """The top-level module names (``tasks``, ``into_jax.ilqg``, ...) ``path`` imports at
    module level (imports inside functions are lazy and cannot form a cycle at import)."""
    out: set[str] = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "into_jax":  # from into_jax import ilqg, sampler
                out |= {f"into_jax.{a.name}" for a in node.names}
            else:
                out.add(node.module)
    return out


def _graph() -> dict[str, set[str]]:
    modules = {f"into_jax.{p.stem}": p for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    return {m: {i for i in _module_imports(p) if i in modules} for m, p in modules.items()}


def test_no_import_cycles():
    graph = _graph()
    done: set[str] = set()

    def visit(m: str, path: tuple[str, ...]) -> None:
        assert m not in path, f"import cycle: {' -> '.join((*path, m))}"
        if m in done:
            return
        for n in sorted(graph[m]):
            visit(n, (*path, m))
        done.add(m)

    for m in sorted(graph):
        visit(m, ())


def test_library_does_not_import_tasks_or_benchmarks():
    # Anywhere in a module, lazily too: the task set and the CLI build on the library.
    for path in PACKAGE.glob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
                if node.module == "into_jax":
                    names |= {f"into_jax.{a.name}" for a in node.names}
        bad = {
            n
            for n in names
            if n.split(".")[0] in ("tasks", "benchmarks")
            or n.startswith(("into_jax.tasks", "into_jax_benchmarks"))
        }
        assert not bad, f"{path.name} imports {sorted(bad)}"


def test_sampler_configurations_import_the_sampling_core():
    graph = _graph()
    for m in ("mppi", "naive", "adaptive", "inspection"):
        assert "into_jax.sampling" in graph[f"into_jax.{m}"], m
        assert "into_jax.into" not in graph[f"into_jax.{m}"], f"{m} imports into_jax.into"
    assert "into_jax.into" not in graph["into_jax.sampling"]


def _defined_and_imported(path: Path) -> tuple[set[str], set[str]]:
    """Names ``path`` defines at module level, and names it imports at module level."""
    defined: set[str] = set()
    imported: set[str] = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, ast.Assign):
            defined |= {n.id for t in node.targets for n in ast.walk(t) if isinstance(n, ast.Name)}
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            defined.add(node.target.id)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            imported |= {(a.asname or a.name).split(".")[0] for a in node.names}
    return defined, imported - defined


def _uses_of_package_modules(path: Path) -> list[tuple[str, str, int]]:
    """``(module, name, line)`` for each ``from into_jax.M import N`` in ``path`` and each
    ``M.N`` where ``M`` is bound by ``from into_jax import M`` (anywhere in the file)."""
    tree = ast.parse(path.read_text())
    aliases: dict[str, str] = {}
    uses = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "into_jax":
                aliases |= {a.asname or a.name: a.name for a in node.names}
            elif node.module.startswith("into_jax."):
                m = node.module.removeprefix("into_jax.")
                uses += [(m, a.name, node.lineno) for a in node.names]
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in aliases
        ):
            uses.append((aliases[node.value.id], node.attr, node.lineno))
    return uses


def test_names_are_imported_from_the_module_that_defines_them():
    # No module re-exports another's names (the package's __init__ is the one API):
    # code that reads sampler.normalize or imports check_int from controller fails here.
    modules = {p.stem: p for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    reexports = {m: _defined_and_imported(p)[1] for m, p in modules.items()}
    files = [
        *ROOT.glob("into_jax/*.py"),
        *ROOT.glob("tasks/**/*.py"),
        *ROOT.glob("benchmarks/**/*.py"),
        *ROOT.glob("tests/*.py"),
        ROOT / "docs" / "make_api.py",
    ]
    bad = [
        f"{path.relative_to(ROOT)}:{line}: {m}.{name} (defined elsewhere)"
        for path in files
        for m, name, line in _uses_of_package_modules(path)
        if m in reexports and name in reexports[m] and name not in modules
    ]
    assert not bad, "\n".join(bad)
