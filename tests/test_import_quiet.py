"""Importing the package prints nothing about MJX's optional warp backend, and the
process's stdout is never replaced to get there."""

import io
import subprocess
import sys

from into_jax._mjx_import import print_unless_backend_message


def test_the_print_drops_only_the_backend_messages():
    out = io.StringIO()
    print_unless_backend_message("Failed to import warp:", "No module named 'warp'", file=out)
    print_unless_backend_message("something else", file=out)
    print_unless_backend_message("Failed to import mujoco_warp:", "No module named warp", file=out)
    print_unless_backend_message("Failed to import something real", file=out)
    print_unless_backend_message(file=out)
    assert out.getvalue() == "something else\nFailed to import something real\n\n"


# Run in a fresh interpreter: the import happens once per process. The stand-in stdout
# records every write; it must be the one sys.stdout throughout, and MJX's warp module
# must be left as MJX made it.
SCRIPT = """
import builtins, importlib.machinery, importlib.util, sys
class Recorder:
    def __init__(self, stream):
        self.stream, self.writes = stream, []
    def write(self, text):
        self.writes.append(text)
        return self.stream.write(text)
    def flush(self):
        self.stream.flush()
recorder, original_print = Recorder(sys.stdout), builtins.print
sys.stdout = recorder
import into_jax
from into_jax import tasks
import mujoco.mjx.warp as warp_module
assert sys.stdout is recorder, "sys.stdout was replaced"
assert builtins.print is original_print, "builtins.print was replaced"
assert recorder.writes == [], recorder.writes
assert "print" not in vars(warp_module)
assert isinstance(warp_module.__loader__, importlib.machinery.SourceFileLoader)
assert warp_module.__spec__.loader is warp_module.__loader__
if importlib.util.find_spec("warp") is None:
    assert warp_module.WARP_INSTALLED is False
assert not any(type(f).__module__ == "into_jax._mjx_import" for f in sys.meta_path)
print("imported")
"""


def test_import_prints_no_warp_message_and_leaves_stdout_alone():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout == "imported\n"
    assert "Failed to import" not in out.stderr
