"""``dynamics.rolled_rk4_step``: ``mjx.step`` of an RK4 model with the integrator's
stages in a rolled loop (docs/PERF.md, "What changed and why") gives MJX's state, and
``Task``'s ``rk4_stages`` option chooses it, or refuses it where it does not apply.

Cartpole is the bundled RK4 task (hinge and slide joints, no activations).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit
from mujoco import mjx

from into_jax import dynamics, tasks


def _random_data(task, n, seed):
    """``n`` data of ``task`` at random states and controls (a vmapped batch)."""
    rng = np.random.default_rng(seed)
    dtype = task.template.qpos.dtype
    x = jnp.asarray(rng.normal(size=(n, task.nx)) * [1.0, 3.0, 2.0, 5.0], dtype)
    u = jnp.asarray(rng.uniform(-1.5, 1.5, size=(n, task.nu)), dtype)
    return jax.vmap(
        lambda x, u: dynamics.state_to_data(task.template, task.layout, x).replace(ctrl=u)
    )(x, u)


FIELDS = ("qpos", "qvel", "qacc", "qacc_warmstart", "time", "qfrc_actuator", "act")


def _compare(task, tol):
    data = _random_data(task, 16, seed=0)
    mjx_step = fast_jit(jax.vmap(mjx.step, in_axes=(None, 0)))
    rolled = fast_jit(jax.vmap(dynamics.rolled_rk4_step, in_axes=(None, 0)))
    want, got = mjx_step(task.model, data), rolled(task.model, data)
    for name in FIELDS:
        np.testing.assert_allclose(
            np.asarray(getattr(got, name)), np.asarray(getattr(want, name)), err_msg=name, **tol
        )
    # The step moved every state (so equal outputs are not equal inputs passed through).
    assert float(jnp.min(jnp.max(jnp.abs(got.qvel - data.qvel), axis=-1))) > 1e-4


def test_rolled_rk4_step_and_its_jacobian_equal_mjx_step_x64():
    # Same operations in the same order; separately compiled programs may still round
    # differently (fusion), hence a float64 tolerance rather than bit equality. The
    # float32 rollout test below covers float32.
    with jax.enable_x64(True):
        task = tasks.get("cartpole", rk4_stages="unrolled")
        assert task.template.qpos.dtype == jnp.float64
        _compare(task, dict(rtol=1e-13, atol=1e-13))
        rolled = tasks.get("cartpole", rk4_stages="rolled")
        x = jnp.array([0.3, 2.5, -1.0, 4.0], jnp.float64)
        u = jnp.array([0.7], jnp.float64)
        jac = fast_jit(jax.jacfwd(lambda t, x, u: t.step(x, u), argnums=(1, 2)), static_argnums=0)
        (A, B), (A_ref, B_ref) = jac(rolled, x, u), jac(task, x, u)
        np.testing.assert_allclose(np.asarray(A), np.asarray(A_ref), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(B), np.asarray(B_ref), rtol=1e-12, atol=1e-12)
        assert float(jnp.max(jnp.abs(B))) > 1e-4


def test_rk4_stages_option_resolves_and_refuses():
    assert tasks.get("cartpole").rk4_stages == "rolled"  # "auto": rolled where it applies
    assert tasks.get("cartpole", rk4_stages="unrolled").rk4_stages == "unrolled"
    # Finger: Euler integrator; auto falls back to MJX's step, "rolled" is refused.
    assert tasks.get("finger_spinner").rk4_stages == "unrolled"
    with pytest.raises(ValueError, match="rk4_stages.*integrator is not RK4"):
        tasks.get("finger_spinner", rk4_stages="rolled")
    for bad in ("loop", 1, None):
        with pytest.raises(ValueError, match="rk4_stages: must be one of"):
            tasks.get("cartpole", rk4_stages=bad)


def test_rolled_and_unrolled_tasks_give_the_same_rollout():
    from into_jax import rollout

    rolled, unrolled = (tasks.get("cartpole", rk4_stages=s) for s in ("rolled", "unrolled"))
    U = jnp.asarray(np.random.default_rng(1).uniform(-1, 1, (40, 1)), jnp.float32)
    x0 = jnp.array([0.0, 2.0, 0.0, 0.0])  # the pole 65 degrees off upright: it falls
    run = fast_jit(lambda t, U: rollout.rollout(t, x0, U).X, static_argnums=0)
    X, X_ref = run(rolled, U), run(unrolled, U)
    np.testing.assert_allclose(np.asarray(X), np.asarray(X_ref), rtol=1e-5, atol=1e-5)
    assert float(jnp.max(jnp.abs(X_ref[-1] - X_ref[0]))) > 0.5
