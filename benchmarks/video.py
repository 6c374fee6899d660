"""Renders one closed-loop episode to MP4 (``into-bench video``).

The episode runs as one jitted :func:`into_jax.mpc.run_episode`; its visited states
``X`` are then rendered on the C model with :class:`mujoco.Renderer`, headless
(``MUJOCO_GL=egl`` unless set: the CLI sets it before MuJoCo is first imported),
one frame per ``every``-th control step including the initial state, so an episode
of ``n`` steps gives ``len(range(0, n + 1, every))`` frames. The MP4 is written with
``imageio`` (+ ``imageio-ffmpeg``) if importable, else with ``mediapy``. The
rendering itself is :func:`into_jax.render.render_frames`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from into_jax.render import RenderUnavailable as VideoUnavailable
from into_jax.render import make_renderer, render_frames
from into_jax.render import video_writer as _writer

__all__ = ["VideoUnavailable", "frame_count", "make_renderer", "record", "render_states"]


def frame_count(steps: int, every: int) -> int:
    return len(range(0, int(steps) + 1, int(every)))


def render_states(task, X, width: int = 320, height: int = 240, camera: Any = None):
    """RGB frames ``[len(X), height, width, 3]`` of the states ``X: [n, nx]``."""
    return render_frames(task, X, width, height, camera)


def record(
    task,
    controller,
    *,
    seed: int,
    out: str | os.PathLike,
    steps: int | None = None,
    every: int = 1,
    fps: float | None = None,
    width: int = 320,
    height: int = 240,
    camera: Any = None,
) -> int:
    """Runs one episode (seed ``seed``), renders and writes it; returns the frame count."""
    import jax

    from into_jax import mpc
    from into_jax.compiler import compiler_options

    write = _writer()  # fail early, before the slow compile
    num_steps = int(steps or task.episode_steps)
    x0s, keys = mpc.seed_inputs(task, [seed])
    episode = jax.jit(
        lambda x0, key: mpc.run_episode(task, controller, x0, key, num_steps),
        compiler_options=compiler_options(),
    )
    result = jax.device_get(episode(x0s[0], keys[0]))
    n = int(result.steps)
    X = result.X[: n + 1 : every]
    frames = render_states(task, X, width, height, camera)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    write(os.fspath(out), list(frames), fps or max(1.0, 1.0 / (task.dt * every)))
    return len(frames)
