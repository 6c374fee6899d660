"""Renders one closed-loop episode to MP4 (``into-bench video``).

The episode runs as one jitted :func:`into_jax.mpc.run_episode`; its visited states
``X`` are then rendered on the C model with :class:`mujoco.Renderer`, headless
(``MUJOCO_GL=egl`` unless set: the CLI sets it before MuJoCo is first imported),
one frame per ``every``-th control step including the initial state, so an episode
of ``n`` steps gives ``len(range(0, n + 1, every))`` frames. The MP4 is written with
``imageio`` (+ ``imageio-ffmpeg``) if importable, else with ``mediapy``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


class VideoUnavailable(RuntimeError):
    """No headless GL backend or no MP4 writer is available (the message says which)."""


def frame_count(steps: int, every: int) -> int:
    return len(range(0, int(steps) + 1, int(every)))


def _writer():
    """``write(path, frames, fps)`` from imageio or mediapy; ``VideoUnavailable`` if none."""
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary imageio uses for MP4)

        def write(path, frames, fps):
            imageio.mimwrite(path, frames, fps=fps, macro_block_size=1)

        return write
    except ImportError:
        pass
    try:
        import mediapy

        def write(path, frames, fps):
            mediapy.write_video(path, frames, fps=fps)

        return write
    except ImportError:
        raise VideoUnavailable(
            "no MP4 writer: pip install imageio imageio-ffmpeg (or mediapy with ffmpeg)"
        ) from None


def _headless_gl() -> None:
    """If MuJoCo was imported without a headless backend, switch its context to EGL."""
    if os.environ.get("MUJOCO_GL"):
        return
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:
        return
    if getattr(gl_context, "_MUJOCO_GL", "") in ("", "glfw") and not os.environ.get("DISPLAY"):
        try:
            from mujoco.egl import GLContext

            gl_context.GLContext = GLContext
        except Exception:  # noqa: BLE001 - fall back to whatever MuJoCo chose
            pass


def make_renderer(mj_model, width: int, height: int):
    import mujoco

    _headless_gl()
    mj_model.vis.global_.offwidth = max(int(mj_model.vis.global_.offwidth), width)
    mj_model.vis.global_.offheight = max(int(mj_model.vis.global_.offheight), height)
    try:
        return mujoco.Renderer(mj_model, height=height, width=width)
    except Exception as err:  # noqa: BLE001 - MuJoCo raises several kinds here
        backend = os.environ.get("MUJOCO_GL") or "default (glfw)"
        raise VideoUnavailable(
            f"no OpenGL context for headless rendering (MUJOCO_GL={backend}): {err}. "
            "Install EGL (apt-get install libegl1 libgl1; with a GPU, its EGL driver) "
            "or OSMesa (apt-get install libosmesa6) and set MUJOCO_GL=egl or osmesa."
        ) from err


def render_states(task, X, width: int = 320, height: int = 240, camera: Any = None):
    """RGB frames ``[len(X), height, width, 3]`` of the states ``X: [n, nx]``."""
    import mujoco
    import numpy as np

    mj_model = task.mj_model
    nq, nv, na = task.layout  # the state is (qpos, qvel, act)
    renderer = make_renderer(mj_model, width, height)
    data = mujoco.MjData(mj_model)
    cam = camera
    if isinstance(camera, str) and camera.lstrip("-").isdigit():
        cam = int(camera)
    if cam is None:  # MuJoCo's default free camera, closer in and slightly from above
        cam = mujoco.MjvCamera()
        mujoco.mjv_defaultFreeCamera(mj_model, cam)
        cam.distance *= 0.5
        cam.elevation = -15.0
    frames = []
    try:
        for x in np.asarray(X, np.float64):
            data.qpos[:] = x[:nq]
            data.qvel[:] = x[nq : nq + nv]
            if na:
                data.act[:] = x[nq + nv : nq + nv + na]
            mujoco.mj_forward(mj_model, data)
            renderer.update_scene(data, camera=cam)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return np.stack(frames)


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

    write = _writer()  # fail early, before the slow compile
    num_steps = int(steps or task.episode_steps)
    x0s, keys = mpc.seed_inputs(task, [seed])
    episode = jax.jit(lambda x0, key: mpc.run_episode(task, controller, x0, key, num_steps))
    result = jax.device_get(episode(x0s[0], keys[0]))
    n = int(result.steps)
    X = result.X[: n + 1 : every]
    frames = render_states(task, X, width, height, camera)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    write(os.fspath(out), list(frames), fps or max(1.0, 1.0 / (task.dt * every)))
    return len(frames)
