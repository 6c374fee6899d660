"""Headless rendering of visited states with :class:`mujoco.Renderer`.

``render_frames(task, X)`` draws each state of ``X: [n, nx]`` (e.g. an
``EpisodeResult.X``) on the task's C model and returns RGB frames
``[n, height, width, 3]`` (``uint8``); show them with matplotlib
(:func:`into_jax.plotting.plot_frames`) or mediapy, or write an MP4 with
:func:`write_video`.

Rendering needs an OpenGL context without a display: EGL (Debian/Ubuntu:
``apt-get install libegl1 libgl1``) or OSMesa (``apt-get install libosmesa6``),
selected by ``MUJOCO_GL=egl`` or ``MUJOCO_GL=osmesa`` set *before* MuJoCo is first
imported. If it is unset and there is no display, EGL is tried.
"""

from __future__ import annotations

import os
from typing import Any


class RenderUnavailable(RuntimeError):
    """No headless GL backend or no MP4 writer is available (the message says which)."""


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
    """A :class:`mujoco.Renderer`; :class:`RenderUnavailable` (naming the fix) if no GL."""
    import mujoco

    _headless_gl()
    mj_model.vis.global_.offwidth = max(int(mj_model.vis.global_.offwidth), width)
    mj_model.vis.global_.offheight = max(int(mj_model.vis.global_.offheight), height)
    try:
        return mujoco.Renderer(mj_model, height=height, width=width)
    except Exception as err:  # noqa: BLE001 - MuJoCo raises several kinds here
        backend = os.environ.get("MUJOCO_GL") or "default (glfw)"
        raise RenderUnavailable(
            f"no OpenGL context for headless rendering (MUJOCO_GL={backend}): {err}. "
            "Install EGL (apt-get install libegl1 libgl1; with a GPU, its EGL driver) "
            "or OSMesa (apt-get install libosmesa6) and set MUJOCO_GL=egl or osmesa."
        ) from err


def render_frames(task, X, width: int = 320, height: int = 240, camera: Any = None, every: int = 1):
    """RGB frames ``[len(X[::every]), height, width, 3]`` (``uint8``) of states ``X: [n, nx]``.

    Args:
      task: the task whose ``mj_model`` is drawn; the state is ``(qpos, qvel, act)``.
      X: states ``[n, nx]`` (or one state ``[nx]``).
      width, height: frame size in pixels.
      camera: a camera name or id of the model, a :class:`mujoco.MjvCamera`, or
        ``None`` (MuJoCo's free camera, closer in and slightly from above).
      every: draw every ``every``-th state (``X[::every]``).
    """
    import mujoco
    import numpy as np

    X = np.asarray(X, np.float64)
    if X.ndim == 1:
        X = X[None]
    if X.ndim != 2 or X.shape[1] != task.nx:
        raise ValueError(f"X: expected states of shape (n, {task.nx}), got {X.shape}")
    every = int(every)
    if every < 1:
        raise ValueError(f"every: must be an integer >= 1, got {every}")
    X = X[::every]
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
        for x in X:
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


def video_writer():
    """``write(path, frames, fps)`` from imageio or mediapy; :class:`RenderUnavailable` if none."""
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary imageio uses for MP4)

        def write(path, frames, fps):
            imageio.mimwrite(path, list(frames), fps=fps, macro_block_size=1)

        return write
    except ImportError:
        pass
    try:
        import mediapy

        def write(path, frames, fps):
            mediapy.write_video(path, list(frames), fps=fps)

        return write
    except ImportError:
        raise RenderUnavailable(
            "no MP4 writer: pip install imageio imageio-ffmpeg (or mediapy with ffmpeg)"
        ) from None


def write_video(path: str | os.PathLike, frames, fps: float) -> str:
    """Writes ``frames [n, h, w, 3]`` as an MP4 at ``fps``; returns the path."""
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    video_writer()(os.fspath(path), frames, float(fps))
    return os.fspath(path)
