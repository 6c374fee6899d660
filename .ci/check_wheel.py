"""CI: the installed wheel works outside the checkout.

Run with the fresh virtual environment's Python from a folder outside the checkout,
after the wheel was installed there (``.ci/run``):

    python check_wheel.py CHECKOUT

Checks that ``into_jax`` and ``into_jax_benchmarks`` come from that environment, not
the checkout; that the wheel holds ``py.typed`` and every task folder of the checkout
(``tasks/*/__init__.py`` with its MJCF); that every registered task of every group
builds; and that ``into-bench --help`` runs. Prints what it built and how long it took.
"""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import time
from pathlib import Path


def main(checkout: Path) -> None:
    start = time.perf_counter()
    import into_jax
    import into_jax_benchmarks
    from into_jax import tasks

    site = Path(sysconfig.get_paths()["purelib"]).resolve()
    for module in (into_jax, into_jax_benchmarks, tasks):
        path = Path(module.__file__).resolve()
        assert site in path.parents, f"{module.__name__} imported from {path}, not from {site}"
    package = Path(into_jax.__file__).parent
    assert (package / "py.typed").is_file(), "the wheel has no into_jax/py.typed"
    folders = sorted(p.parent.name for p in (checkout / "tasks").glob("*/__init__.py"))
    for name in folders:
        installed = package / "tasks" / name
        assert (installed / "__init__.py").is_file(), f"the wheel lacks the task folder {name}"
        for xml in (checkout / "tasks" / name).glob("*.xml"):
            assert (installed / xml.name).is_file(), f"the wheel lacks tasks/{name}/{xml.name}"
    assert not (package.parent / "into_jax_benchmarks" / "probes").exists(), "probes installed"
    names = tasks.names(group="all")  # every group: the paper's four and the untuned
    for name in names:
        task = tasks.get(name)
        print(f"built {name}: nx {task.nx}, nu {task.nu}, horizon {task.horizon}")
    help_text = subprocess.run(
        [str(Path(sys.executable).parent / "into-bench"), "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "quick" in help_text and "run" in help_text, help_text
    print(
        f"wheel ok: {len(names)} tasks built, {len(folders)} task folders, py.typed "
        f"({time.perf_counter() - start:.1f} s)"
    )


if __name__ == "__main__":
    main(Path(sys.argv[1]).resolve())
