"""Notebook helpers: plotting (numbers and files), rendering, the compilation cache."""

import matplotlib

matplotlib.use("Agg")

import jax  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import into_jax  # noqa: E402
from into_jax import plotting  # noqa: E402


@pytest.fixture
def ax():
    fig, ax = plt.subplots()
    yield ax
    plt.close(fig)


def _saved(fig, tmp_path, name="fig.png"):
    path = plotting.save_figure(fig, tmp_path / "sub" / name)
    size = (tmp_path / "sub" / name).stat().st_size
    assert size > 1000, size
    return path


def test_ilqg_band_is_sqrt_of_diag_of_beta_inv_quu():
    rng = np.random.default_rng(0)
    T, nu, beta = 5, 2, 0.3
    A = rng.normal(size=(T, nu, nu))
    Quu = A @ np.swapaxes(A, 1, 2) + np.eye(nu)
    U = rng.normal(size=(T, nu))
    mean, std = plotting.ilqg_band(U, Quu, beta)
    np.testing.assert_array_equal(mean, U)
    for t in range(T):  # closed form of the 2x2 inverse: inv = adj / det
        a, b, d = Quu[t, 0, 0], Quu[t, 0, 1], Quu[t, 1, 1]
        det = a * d - b * b
        np.testing.assert_allclose(std[t], np.sqrt(beta * np.array([d, a]) / det), rtol=1e-12)
    with pytest.raises(ValueError, match="Quu"):
        plotting.ilqg_band(U, Quu[:, :1], beta)


def test_plot_ilqg_band_spans_two_std(ax, tmp_path):
    T, beta = 8, 1e-3
    U = np.linspace(-1, 1, T)[:, None]
    Quu = np.full((T, 1, 1), 4.0)
    line, band = plotting.plot_ilqg_band(ax, U, Quu, beta, dt=0.01)
    std = np.sqrt(beta / 4.0)
    ys = band.get_paths()[0].vertices[:, 1]
    np.testing.assert_allclose(ys.max(), 1 + 2 * std, rtol=1e-9)
    np.testing.assert_allclose(ys.min(), -1 - 2 * std, rtol=1e-9)
    np.testing.assert_allclose(line.get_xdata(), 0.01 * np.arange(T))
    _saved(ax.figure, tmp_path)


def test_plot_samples_colours_by_weight(ax, tmp_path):
    rng = np.random.default_rng(1)
    K, T = 12, 10
    V = rng.normal(size=(K, T, 2))
    w = rng.dirichlet(np.ones(K))
    lines = plotting.plot_samples(ax, V, w, dim=1, dt=0.01)
    segs = lines.get_segments()
    assert len(segs) == K
    # Drawn lightest first: the last segment is the heaviest sample, at colour 1.
    np.testing.assert_allclose(segs[-1][:, 1], V[np.argmax(w), :, 1])
    np.testing.assert_allclose(lines.get_array()[-1], 1.0)
    np.testing.assert_allclose(np.sort(lines.get_array()), np.sort(w / w.max()))
    _saved(ax.figure, tmp_path)
    with pytest.raises(ValueError, match="weights"):
        plotting.plot_samples(ax, V, w[:-1])
    plotting.plot_samples(ax, V[..., 0], w, colorbar=False)  # [K, T] works too


def test_plot_cost_curve_success_weights(tmp_path):
    fig, axes = plt.subplots(1, 3)
    costs = np.array([4.0, 3.0, 2.0, 0.0, 0.0])
    line = plotting.plot_cost_curve(axes[0], costs, dt=0.5, steps=3)
    np.testing.assert_allclose(line.get_xdata(), [0, 0.5, 1.0])
    assert axes[0].get_yscale() == "log"
    line = plotting.plot_cost_curve(axes[0], costs, cumulative=True)
    np.testing.assert_allclose(line.get_ydata(), np.cumsum(costs))
    assert plotting.success_rates({"a": [True, False, True], "b": np.zeros(2, bool)}) == {
        "a": (2, 3),
        "b": (0, 2),
    }
    bars = plotting.plot_success(axes[1], {"into": [True, False, True], "mppi": [False]})
    np.testing.assert_allclose([b.get_height() for b in bars], [200 / 3, 0.0])
    assert {t.get_text() for t in axes[1].texts} == {"2/3", "0/1"}
    line = plotting.plot_weights(axes[2], [0.1, 0.6, 0.3], costs=[3.0, 1.0, 2.0])
    np.testing.assert_allclose(line.get_ydata(), [0.6, 0.3, 0.1])
    _saved(fig, tmp_path)
    plt.close(fig)


def test_plot_frames_filmstrip(tmp_path):
    frames = np.zeros((10, 24, 32, 3), np.uint8)
    frames[:, :, :, 0] = np.arange(10)[:, None, None] * 20
    fig = plotting.plot_frames(frames, n=4, dt=0.1)
    images = [ax.get_images()[0].get_array() for ax in fig.axes]
    assert [int(im[0, 0, 0]) for im in images] == [0, 60, 120, 180]  # frames 0, 3, 6, 9
    assert fig.axes[-1].get_title() == "t = 0.90 s"
    _saved(fig, tmp_path)
    plt.close(fig)
    with pytest.raises(ValueError, match="frames"):
        plotting.plot_frames(frames[0])


def test_render_frames_headless():
    from into_jax import tasks

    task = tasks.get("cartpole")
    X = np.array([[0.0, np.pi, 0, 0], [0.3, 2.0, 0, 0], [-0.3, 0.0, 0, 0]])
    try:
        frames = into_jax.render_frames(task, X, width=64, height=48)
    except into_jax.render.RenderUnavailable as err:
        pytest.skip(str(err))
    assert frames.shape == (3, 48, 64, 3) and frames.dtype == np.uint8
    assert frames.std() > 0 and not np.array_equal(frames[0], frames[2])
    assert into_jax.render_frames(task, X, 64, 48, every=2).shape == (2, 48, 64, 3)
    with pytest.raises(ValueError, match="X: expected states"):
        into_jax.render_frames(task, X[:, :3])


def test_enable_compilation_cache(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(jax.config, "update", lambda name, value: calls.append((name, value)))
    path = into_jax.enable_compilation_cache(tmp_path / "c", min_compile_time_secs=2)
    assert path == str(tmp_path / "c") and (tmp_path / "c").is_dir()
    assert ("jax_compilation_cache_dir", path) in calls
    assert ("jax_persistent_cache_min_compile_time_secs", 2.0) in calls
    monkeypatch.setenv("INTO_JAX_CACHE_DIR", str(tmp_path / "env"))
    assert into_jax.enable_compilation_cache() == str(tmp_path / "env")
