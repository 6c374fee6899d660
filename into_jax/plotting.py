"""Matplotlib helpers for notebooks: costs, success, samples by weight, iLQG's band.

Each ``plot_*`` draws on a given ``ax`` (a :class:`matplotlib.axes.Axes`) and
returns what it drew, so figures stay the caller's. matplotlib is imported only
inside the functions that need it: ``import into_jax`` stays light.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def _times(n: int, dt: float | None) -> np.ndarray:
    return np.arange(n) * (1.0 if dt is None else float(dt))


def _component(a: Any, ndim: int, dim: int, name: str) -> np.ndarray:
    """``a[..., dim]`` if ``a`` has ``ndim`` axes, else ``a`` (already one component)."""
    a = np.asarray(a, np.float64)
    if a.ndim == ndim:
        return a[..., dim]
    if a.ndim == ndim - 1:
        return a
    raise ValueError(f"{name}: expected {ndim - 1} or {ndim} axes, got shape {a.shape}")


def plot_cost_curve(
    ax,
    costs: Any,
    *,
    dt: float | None = None,
    steps: int | None = None,
    cumulative: bool = False,
    log: bool = True,
    **line_kwargs: Any,
):
    """Closed-loop running cost per control step (``EpisodeResult.costs``) against time.

    Args:
      costs: ``[N]`` running costs.
      dt: control period (x axis in seconds); ``None``: in steps.
      steps: draw only the first ``steps`` (``EpisodeResult.steps``: until completion).
      cumulative: draw the running sum instead (the episode's cost so far).
      log: log y axis when every value drawn is positive.
    Returns the :class:`~matplotlib.lines.Line2D`.
    """
    c = np.asarray(costs, np.float64).reshape(-1)
    if steps is not None:
        c = c[: int(steps)]
    if cumulative:
        c = np.cumsum(c)
    (line,) = ax.plot(_times(len(c), dt), c, **line_kwargs)
    ax.set_xlabel("time (s)" if dt is not None else "control step")
    ax.set_ylabel("cumulative cost" if cumulative else "running cost")
    if log and len(c) and np.all(c > 0):
        ax.set_yscale("log")
    return line


def success_rates(success: Mapping[str, Any]) -> dict[str, tuple[int, int]]:
    """``{label: (successes, episodes)}`` from ``{label: booleans [S]}``."""
    out = {}
    for label, s in success.items():
        s = np.asarray(s, bool).reshape(-1)
        out[label] = (int(s.sum()), int(s.size))
    return out


def plot_success(ax, success: Mapping[str, Any]):
    """Bar chart of % success per label from ``{label: EpisodeResult.success values}``,
    each bar annotated ``successes/episodes``. Returns the bar container."""
    rates = success_rates(success)
    labels = list(rates)
    pct = [100.0 * n / max(total, 1) for n, total in rates.values()]
    bars = ax.bar(range(len(labels)), pct, color="tab:green")
    for i, (n, total) in enumerate(rates.values()):
        ax.text(i, pct[i] + 2, f"{n}/{total}", ha="center", fontsize=9)
    long = max((len(lab) for lab in labels), default=0) > 8
    ax.set_xticks(
        range(len(labels)), labels, rotation=20 if long else 0, ha="right" if long else "center"
    )
    ax.set_ylim(0, 110)
    ax.set_ylabel("% success")
    return bars


def plot_samples(
    ax,
    samples: Any,
    weights: Any,
    *,
    dim: int = 0,
    dt: float | None = None,
    cmap: str = "viridis",
    colorbar: bool = True,
    linewidth: float = 1.0,
):
    """Sampled trajectories coloured by their importance weight.

    Args:
      samples: ``[K, T]`` or ``[K, T, d]`` (controls ``V`` or states ``X``); with
        ``d`` axes, component ``dim`` is drawn.
      weights: normalised weights ``[K]``; colour is ``w / max(w)`` (the heaviest
        sample is brightest and drawn on top).
    Returns the :class:`~matplotlib.collections.LineCollection`.
    """
    from matplotlib.collections import LineCollection

    y = _component(samples, 3, dim, "samples")
    w = np.asarray(weights, np.float64).reshape(-1)
    if y.shape[0] != w.shape[0]:
        raise ValueError(f"weights: expected {y.shape[0]} weights, got {w.shape[0]}")
    t = _times(y.shape[1], dt)
    order = np.argsort(w)  # lightest first, heaviest on top
    segments = np.stack([np.broadcast_to(t, y[order].shape), y[order]], axis=-1)
    top = np.max(w) if np.max(w) > 0 else 1.0
    lines = LineCollection(
        segments, array=w[order] / top, cmap=cmap, linewidths=linewidth, zorder=2
    )
    lines.set_clim(0.0, 1.0)
    ax.add_collection(lines)
    ax.autoscale_view()
    ax.set_xlabel("time (s)" if dt is not None else "step")
    if colorbar:
        ax.figure.colorbar(lines, ax=ax, label="weight / max weight")
    return lines


def ilqg_band(U: Any, Quu: Any, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation of iLQG's distribution ``N(U, beta * inv(Quu))``.

    ``U: [T, nu]``, ``Quu: [T, nu, nu]`` -> ``(U [T, nu], std [T, nu])`` with
    ``std = sqrt(diag(beta * inv(Quu_t)))``.
    """
    U = np.asarray(U, np.float64)
    Quu = np.asarray(Quu, np.float64)
    if Quu.shape != (*U.shape, U.shape[-1]):
        raise ValueError(f"Quu: expected shape {(*U.shape, U.shape[-1])}, got {Quu.shape}")
    cov = float(beta) * np.linalg.inv(Quu)
    return U, np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1))


def plot_ilqg_band(
    ax,
    U: Any,
    Quu: Any,
    beta: float,
    *,
    dim: int = 0,
    dt: float | None = None,
    n_std: float = 2.0,
    color: str = "tab:red",
    label: str = "iLQG",
):
    """iLQG's controls with the band ``U ± n_std * sqrt(diag(beta * inv(Quu)))``.

    Returns ``(line, band)``.
    """
    mean, std = ilqg_band(U, Quu, beta)
    m, s = mean[:, dim], std[:, dim]
    t = _times(len(m), dt)
    band = ax.fill_between(
        t,
        m - n_std * s,
        m + n_std * s,
        color=color,
        alpha=0.2,
        label=f"{label} ± {n_std:g} sqrt(beta inv(Quu))",
    )
    (line,) = ax.plot(t, m, color=color, linewidth=2, label=label, zorder=3)
    ax.set_xlabel("time (s)" if dt is not None else "step")
    return line, band


def plot_weights(
    ax,
    weights: Any,
    costs: Any | None = None,
    *,
    label: str | None = None,
    floor: float = 1e-12,
    **kw: Any,
):
    """Weights ``[K]`` against the samples' cost rank (cheapest first) if ``costs`` is
    given, else against the sample index; log y axis, weights below ``floor`` drawn
    at ``floor``. Returns the Line2D."""
    w = np.asarray(weights, np.float64).reshape(-1)
    if costs is not None:
        w = w[np.argsort(np.asarray(costs, np.float64).reshape(-1), kind="stable")]
    (line,) = ax.plot(np.arange(len(w)), np.maximum(w, floor), marker="o", ms=3, label=label, **kw)
    ax.set_yscale("log")
    ax.set_ylim(bottom=floor / 3, top=2.0)
    ax.set_xlabel("sample (by cost rank)" if costs is not None else "sample")
    ax.set_ylabel("weight")
    return line


def plot_frames(
    frames: Any, n: int = 6, *, axes: Sequence[Any] | None = None, dt: float | None = None
):
    """A filmstrip of ``n`` frames spread evenly over ``frames [F, h, w, 3]``.

    ``axes``: ``n`` axes to draw into; ``None``: a new figure. ``dt``: seconds
    between frames, for the titles. Returns the figure.
    """
    import matplotlib.pyplot as plt

    frames = np.asarray(frames)
    if frames.ndim != 4:
        raise ValueError(f"frames: expected [F, h, w, 3], got shape {frames.shape}")
    n = max(1, min(int(n), len(frames)))
    idx = np.linspace(0, len(frames) - 1, n).round().astype(int)
    if axes is None:
        h, w = frames.shape[1:3]
        fig, axes = plt.subplots(1, n, figsize=(2.2 * n, 2.2 * h / w + 0.3), squeeze=False)
        axes = axes[0]
    fig = axes[0].figure
    for ax, i in zip(axes, idx, strict=True):
        ax.imshow(frames[i])
        ax.set_axis_off()
        ax.set_title(f"t = {i * dt:.2f} s" if dt is not None else f"frame {i}", fontsize=8)
    return fig


def save_figure(fig, path: str | os.PathLike, dpi: int = 100) -> str:
    """``fig.savefig(path)`` after creating the folder; returns the path."""
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return os.fspath(path)
