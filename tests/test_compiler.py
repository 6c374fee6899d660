"""``into_jax.compiler_options``: what it returns per backend, that a program compiled
with it computes what one compiled without it does, and ``make_mpc_step``'s option."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import into_jax
from into_jax import compiler, derivatives, rollout, tasks


@pytest.fixture(scope="module")
def task():
    return tasks.get("cartpole", horizon=4)


def test_options_per_backend():
    assert jax.default_backend() == "cpu"  # the test machines
    assert compiler.compiler_options() == {"xla_cpu_use_fusion_emitters": False}
    assert compiler.compiler_options("cpu") == compiler.CPU_COMPILER_OPTIONS
    for backend in ("gpu", "cuda", "rocm", "tpu"):
        assert compiler.compiler_options(backend) == {}
    # A fresh dict each call: changing one changes nothing else.
    compiler.compiler_options("cpu")["xla_cpu_use_fusion_emitters"] = True
    assert compiler.CPU_COMPILER_OPTIONS == {"xla_cpu_use_fusion_emitters": False}
    for bad in ("npu", "CPU"):
        with pytest.raises(ValueError, match="backend: must be one of"):
            compiler.compiler_options(bad)
    with pytest.raises(TypeError, match="backend: expected a str or None, got int"):
        compiler.compiler_options(3)


def test_an_option_this_jaxlib_does_not_know_is_not_passed(monkeypatch):
    monkeypatch.setattr(compiler, "CPU_COMPILER_OPTIONS", {"xla_cpu_no_such_option": True})
    compiler._cpu_options_known.cache_clear()
    try:
        assert compiler.compiler_options("cpu") == {}
    finally:
        compiler._cpu_options_known.cache_clear()


def test_same_rollout_and_jacobians_with_the_options(task):
    key = jax.random.PRNGKey(3)
    U = 0.5 * jax.random.normal(key, (2, task.horizon, task.nu))

    def program(U):
        trajs = rollout.rollout_batch(task, task.x0, U)
        lin = derivatives.linearize(task, trajs.X[0], U[0])
        return trajs.X, trajs.inference_cost, lin.A, lin.B

    plain = jax.jit(program)(U)
    with_options = jax.jit(program, compiler_options=into_jax.compiler_options())(U)
    for a, b in zip(plain, with_options, strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-6, atol=1e-6)


def test_make_mpc_step_takes_compiler_options(task):
    ctrl = into_jax.make_controller("mppi", task, num_samples=2)
    args = (ctrl.init(), task.x0, jax.random.PRNGKey(0))
    plain = into_jax.make_mpc_step(task, ctrl)
    fast = into_jax.make_mpc_step(task, ctrl, compiler_options=into_jax.compiler_options())
    u0, _, _, x0 = plain(*args)
    u1, _, _, x1 = fast(*args)
    np.testing.assert_allclose(np.asarray(u1), np.asarray(u0), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(np.asarray(x1), np.asarray(x0), rtol=1e-6, atol=1e-7)
    # Without options it nests in another trace; with them JAX refuses that.
    jax.jit(lambda s, x, k: plain(s, x, k)[0]).trace(*args)
    with pytest.raises(ValueError, match="compiler_options"):
        jax.jit(lambda s, x, k: fast(s, x, k)[0]).trace(*args)
    with pytest.raises(TypeError, match="compiler_options: expected a dict or None"):
        into_jax.make_mpc_step(task, ctrl, compiler_options=[("a", 1)])
    assert jnp.shape(u0) == (task.nu,)
