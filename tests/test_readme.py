"""The README's Python blocks run exactly as written, so the README stays true."""

import pathlib
import re

import pytest

README = pathlib.Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_the_two_setup_commands():
    text = README.read_text()
    assert 'pip install -e ".[test]" && into-bench quick' in text
    assert "```bash\npython -m pytest -q -n 2\n```" in text
    # CI runs the README's test command.
    ci = (README.parent / ".ci" / "run").read_text()
    assert "python3 -m pytest -q -n 2\n" in ci


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index, capsys):
    exec(compile(BLOCKS[index], f"README.md block {index}", "exec"), {})
    out = capsys.readouterr().out
    assert re.search(r"cost \d\.\d{3}e[+-]\d+, success (True|False)", out), out
