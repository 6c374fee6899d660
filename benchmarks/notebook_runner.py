"""Executes a notebook of ``benchmarks/notebooks`` top to bottom with other parameters.

The notebooks' first code cell is tagged ``parameters``; :func:`execute` inserts a
cell tagged ``injected-parameters`` right after it (papermill's convention) that
assigns the given values, then runs every cell with nbclient in a fresh kernel
whose working directory is the repository root and whose ``PYTHONPATH`` starts with
it (so the kernel imports this checkout's ``into_jax`` and ``into_jax.tasks``)::

    python -m into_jax_benchmarks.notebook_runner benchmarks/notebooks/quickstart.ipynb \\
        --set EPISODE_STEPS=1500 --set "SEEDS=[0, 1, 2]" --save executed.ipynb

Needs ``nbclient``, ``nbformat`` and ``ipykernel`` (the ``test`` extra).
"""

from __future__ import annotations

import argparse
import ast
import os
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "benchmarks" / "notebooks"


def inject_parameters(nb, params: dict[str, Any]):
    """Inserts ``NAME = repr(value)`` lines after the cell tagged ``parameters``."""
    import nbformat

    index = next(
        (
            i
            for i, c in enumerate(nb.cells)
            if "parameters" in c.get("metadata", {}).get("tags", [])
        ),
        None,
    )
    if index is None:
        raise ValueError("notebook: no cell tagged 'parameters'")
    if params:
        source = "# Injected parameters\n" + "".join(f"{k} = {v!r}\n" for k, v in params.items())
        cell = nbformat.v4.new_code_cell(source, metadata={"tags": ["injected-parameters"]})
        nb.cells.insert(index + 1, cell)
    return nb


def execute(
    path: str | os.PathLike,
    params: dict[str, Any] | None = None,
    *,
    timeout: int = 900,
    env: dict[str, str] | None = None,
    save: str | os.PathLike | None = None,
):
    """Runs the notebook ``path`` with ``params``; returns the executed notebook.

    Args:
      timeout: seconds allowed per cell.
      env: extra environment variables for the kernel.
      save: write the executed notebook (with outputs) here.
    Raises ``nbclient.exceptions.CellExecutionError`` if a cell fails.
    """
    import nbclient
    import nbformat

    nb = inject_parameters(nbformat.read(os.fspath(path), as_version=4), params or {})
    kernel_env = dict(os.environ)
    kernel_env["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT), *filter(None, [kernel_env.get("PYTHONPATH")])]
    )
    kernel_env.setdefault("MUJOCO_GL", "egl")
    kernel_env.update(env or {})
    client = nbclient.NotebookClient(
        nb,
        timeout=timeout,
        kernel_name="python3",
        resources={"metadata": {"path": str(ROOT)}},
    )
    client.execute(env=kernel_env)
    if save is not None:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, os.fspath(save))
    return nb


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("notebook")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter (VALUE is a Python literal, else a string); repeatable",
    )
    parser.add_argument("--timeout", type=int, default=3600, help="seconds per cell")
    parser.add_argument("--save", help="write the executed notebook here")
    args = parser.parse_args(argv)
    params = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep or not name.isidentifier():
            parser.error(f"--set: expected NAME=VALUE, got {item!r}")
        try:
            params[name] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            params[name] = value
    start = time.perf_counter()
    execute(args.notebook, params, timeout=args.timeout, save=args.save)
    print(f"{args.notebook}: ran in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
