"""What ``into-bench`` leaves behind, read back for the tests: its records and the one
line a failed command prints."""

from __future__ import annotations

import json
from pathlib import Path


def read_records(out: Path) -> list[dict]:
    """The episode records of the results folder ``out`` (``results.jsonl``)."""
    with open(out / "results.jsonl", encoding="utf-8") as f:
        return [json.loads(line) for line in f]


def error_line(err: str) -> str:
    """The one line a failed command printed (status 1 or 130): exactly one."""
    lines = [line for line in err.splitlines() if line.startswith("into-bench ")]
    assert len(lines) == 1, err
    return lines[0]
