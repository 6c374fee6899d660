"""The notebooks of ``benchmarks/notebooks`` run top to bottom with small parameters.

Each test executes one notebook with nbclient in a fresh kernel (cwd = repository
root, this checkout first on ``PYTHONPATH``; :mod:`into_jax_benchmarks.notebook_runner`), with
the parameter cell overridden, and checks the figures it saved and showed.

Kept cheap for CI: cartpole only; the quickstart's InTO episode is the README
quickstart's program (300 steps, the paper's hyperparameters), so the persistent
compilation cache compiles it once for both; the sampler notebook jits one control
step, not an episode.
"""

import json

import nbformat
import numpy as np
import pytest

import into_jax
from into_jax import tasks
from into_jax_benchmarks import notebook_runner

NOTEBOOKS = notebook_runner.NOTEBOOKS
TIMEOUT = 900  # seconds per cell


def _can_render() -> bool:
    try:
        into_jax.render_frames(tasks.get("cartpole"), np.zeros(4), width=16, height=16)
    except into_jax.render.RenderUnavailable:
        return False
    return True


def _outputs(nb, output_type):
    return [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.output_type == output_type
    ]


def _images(nb) -> int:
    return sum("image/png" in o.get("data", {}) for o in _outputs(nb, "display_data"))


def _assert_png(path):
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, (path, len(data))


def test_notebooks_are_stored_without_outputs():
    for path in sorted(NOTEBOOKS.glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert "parameters" in code[0].metadata.get("tags", []), path
        assert all(not c.outputs and c.execution_count is None for c in code), path
    assert {p.name for p in NOTEBOOKS.glob("*.ipynb")} >= {
        "quickstart.ipynb",
        "inside_the_sampler.ipynb",
    }


@pytest.mark.slow
def test_quickstart_notebook(tmp_path):
    render = _can_render()
    out = tmp_path / "quickstart"
    params = dict(
        EPISODE_STEPS=300,
        SEEDS=[0],
        RENDER_FRAMES=4 if render else 0,
        RENDER_EVERY=10,
        OUT_DIR=str(out),
    )
    nb = notebook_runner.execute(NOTEBOOKS / "quickstart.ipynb", params, timeout=TIMEOUT)
    assert not _outputs(nb, "error")
    figures = ["cost_curve.png", "success.png"] + (["frames.png"] if render else [])
    for name in figures:
        _assert_png(out / name)
    assert _images(nb) == len(figures)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["task"] == "cartpole" and summary["episode_steps"] == 300
    assert set(summary["methods"]) == {"into", "mppi"}
    for m in summary["methods"].values():
        assert m["seeds"] == [0] and 1 <= m["steps"][0] <= 300
        assert np.isfinite(m["cost"][0]) and m["cost"][0] > 0


@pytest.mark.slow
def test_inside_the_sampler_notebook(tmp_path):
    out = tmp_path / "sampler"
    params = dict(WARMUP_STEPS=5, OUT_DIR=str(out))
    nb = notebook_runner.execute(NOTEBOOKS / "inside_the_sampler.ipynb", params, timeout=TIMEOUT)
    assert not _outputs(nb, "error")
    figures = ["ess.png", "samples.png", "ilqg_band.png", "weights_sweep.png"]
    for name in figures:
        _assert_png(out / name)
    assert _images(nb) == len(figures)
    text = "".join(o.get("text", "") for o in _outputs(nb, "stream"))
    assert "ESS" in text and "of 32" in text and "iLQG valid True" in text


def test_notebook_runner_injects_parameters_after_the_parameter_cell():
    nb = nbformat.v4.new_notebook(
        cells=[
            nbformat.v4.new_markdown_cell("# title"),
            nbformat.v4.new_code_cell("A = 1\nB = 'x'", metadata={"tags": ["parameters"]}),
            nbformat.v4.new_code_cell("print(A, B)"),
        ]
    )
    notebook_runner.inject_parameters(nb, {"A": [1, 2], "B": "y"})
    assert [c.cell_type for c in nb.cells] == ["markdown", "code", "code", "code"]
    injected = nb.cells[2]
    assert injected.metadata["tags"] == ["injected-parameters"]
    namespace = {}
    exec(nb.cells[1].source + "\n" + injected.source, namespace)
    assert namespace["A"] == [1, 2] and namespace["B"] == "y"
    bare = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("A = 1")])
    with pytest.raises(ValueError, match="parameters"):
        notebook_runner.inject_parameters(bare, {"A": 2})
