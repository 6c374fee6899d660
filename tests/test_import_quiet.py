"""Importing the package prints nothing about MJX's optional warp backend."""

import subprocess
import sys

from into_jax._mjx_import import without_backend_messages


def test_filter_drops_only_the_backend_lines():
    text = (
        "Failed to import warp: No module named 'warp'\n"
        "something else\n"
        "Failed to import mujoco_warp: No module named 'warp'\n"
        "Failed to import something real\n"
    )
    assert without_backend_messages(text) == "something else\nFailed to import something real\n"


def test_import_prints_no_warp_message():
    out = subprocess.run(
        [sys.executable, "-c", "import into_jax, tasks; print('imported')"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "imported" in out.stdout
    assert "Failed to import warp" not in out.stdout + out.stderr
