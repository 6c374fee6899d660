"""The API reference: doctested ``Examples:``, an up-to-date ``docs/API.md``, docstrings.

Every example runs without compiling an MJX program (seconds on a CPU).
"""

import doctest
import importlib
import importlib.util
import inspect
from pathlib import Path

import pytest

import into_jax

ROOT = Path(__file__).resolve().parent.parent

# Exactly the modules whose docstrings have examples: one that loses them fails.
DOCTESTED = [
    "into_jax.checks",
    "into_jax.controller",
    "into_jax.lqr",
    "into_jax.methods",
    "into_jax.rules",
    "into_jax.sampler",
    "into_jax.small_linalg",
    "into_jax.splines",
    "into_jax.weights",
    "into_jax.tasks",
    "into_jax.sampling",
    "into_jax_benchmarks.spec",
]


def _make_api():
    spec = importlib.util.spec_from_file_location("make_api", ROOT / "docs" / "make_api.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", DOCTESTED)
def test_doctests(name):
    module = importlib.import_module(name)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    result = doctest.testmod(module, optionflags=flags, verbose=False)
    assert result.attempted > 0, f"{name} has no doctested examples"
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


def test_api_reference_is_up_to_date():
    make_api = _make_api()
    current = (ROOT / "docs" / "API.md").read_text()
    assert current == make_api.render(), "docs/API.md is stale: run python docs/make_api.py"


def test_api_reference_is_deterministic():
    text = _make_api().render()
    assert " at 0x" not in text
    for name in into_jax.__all__:
        assert f"`into_jax.{name}`" in text


def test_public_functions_have_docstrings():
    missing = [
        name
        for name in into_jax.__all__
        if inspect.isfunction(getattr(into_jax, name))
        and not (inspect.getdoc(getattr(into_jax, name)) or "").strip()
    ]
    assert not missing, f"public functions without a docstring: {missing}"
