"""The package's import graph: no cycles, the library never imports the task package.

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
    for path in PACKAGE.glob("*.py"):
        bad = {i for i in _module_imports(path) if i.split(".")[0] in ("tasks", "benchmarks")}
        assert not bad, f"{path.name} imports {sorted(bad)}"


def test_sampler_configurations_import_the_sampling_core():
    graph = _graph()
    for m in ("mppi", "naive", "adaptive", "inspection"):
        assert "into_jax.sampling" in graph[f"into_jax.{m}"], m
        assert "into_jax.into" not in graph[f"into_jax.{m}"], f"{m} imports into_jax.into"
    assert "into_jax.into" not in graph["into_jax.sampling"]
