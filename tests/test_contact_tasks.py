"""The three contact tasks: models, MJX vs C MuJoCo, contact features, costs, derivatives.

Kept fast for a 2-core CPU (MJX compiles dominate): everything runs in float64, and
each task compiles ONE jitted function (vmapped 20-step rollouts of the test cases and
of the finite-difference stencil, plus jacfwd of the step), computed once in a
module-scoped fixture and shared by every test.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from fast_compile import fast_jit

from into_jax import tasks
from into_jax.rollout import rollout
from into_jax.tasks import finger_spinner, obstacle_avoidance, push_object

MODULES = {
    "finger_spinner": finger_spinner,
    "push_object": push_object,
    "obstacle_avoidance": obstacle_avoidance,
}
NAMES = list(MODULES)
T = 20

# Hand-placed configurations. "contact": about 5 mm of penetration between the
# task's feature geoms (checked against C MuJoCo below); "separated": the task's x0.
# u_contact presses further into the contact; u_free is a free motion from x0.
# Recomputed for the authors' geometry with C MuJoCo (bisection on q1 for a contact
# distance of -5 mm, q2 = q3 = 0): finger -1.2931 (fingertip on the spinner's side,
# spinner upright) -> -4.99 mm; obstacle -0.1049 (arm on obstacle 4) -> -5.02 mm;
# push unchanged (the arm frame is unchanged): -5.00 mm.
CASES = {
    "finger_spinner": dict(
        nx=6,
        contact=[-1.2931, 0.0, 0.0, 0.0, 0.0, 0.0],
        u_contact=[-0.3, -0.2],
        u_free=[0.5, -0.5],
        # A state in contact with every joint moving (frictionloss and cones are
        # then in a smooth regime) for the derivative test.
        jac_point=([-1.2931, 0.0, 0.0, -0.3, -0.2, 0.5], [-0.3, -0.2]),
    ),
    "push_object": dict(
        nx=10,
        contact=[0.0, 0.0, 0.0, 0.42, 0.057, 0.0, 0.0, 0.0, 0.0, 0.0],
        u_contact=[0.5, 0.3, 0.2],
        u_free=[0.4, -0.6, 0.8],
        jac_point=(
            [0.0, 0.0, 0.0, 0.42, 0.057, 0.3, -0.2, 0.4, 0.1, -0.05],
            [0.5, 0.3, 0.2],
        ),
    ),
    "obstacle_avoidance": dict(
        nx=6,
        contact=[-0.1049, 0.0, 0.0, 0.0, 0.0, 0.0],
        u_contact=[-0.3, 0.0, 0.0],
        u_free=[0.6, -0.5, 0.7],
        jac_point=([-0.1049, 0.0, 0.0, -0.2, 0.3, -0.4], [-0.3, 0.2, 0.1]),
    ),
}
# MJX (float64) vs C MuJoCo over T steps: states agree to ATOL_SIM.
ATOL_SIM = {"free": 1e-4, "contact": 5e-3}
# jacfwd vs central differences (eps = 1e-6) of the MJX step, both float64.
FD_EPS, FD_RTOL, FD_ATOL = 1e-6, 1e-5, 1e-6


@pytest.fixture(scope="module")
def results():
    """Per task, all in float64 and from ONE jitted function (one compile per task):

    * 20-step rollouts from the contact, separated and free cases;
    * one-step rollouts of the ``2 (nx + nu)`` central-difference perturbations of the
      derivative point (in the same vmapped batch, so the same compile);
    * ``jax.jacfwd`` of the step at the derivative point.

    The task is built inside ``jax.enable_x64`` so that its MJX data template is
    float64 (DESIGN.md). Results come back as numpy.
    """
    out = {}
    with jax.enable_x64(True):
        for name in NAMES:
            task = MODULES[name].make()
            assert task.template.qpos.dtype == jnp.float64
            case = CASES[name]
            xj, uj = (np.asarray(v, np.float64) for v in case["jac_point"])
            n = task.nx + task.nu
            z = np.concatenate([xj, uj])
            Z = np.concatenate([z + FD_EPS * np.eye(n), z - FD_EPS * np.eye(n)])
            x0s = np.concatenate(
                [[case["contact"], np.asarray(task.x0), np.asarray(task.x0)], Z[:, : task.nx]]
            )
            u = np.concatenate(
                [[case["u_contact"], np.zeros(task.nu), case["u_free"]], Z[:, task.nx :]]
            )
            Us = np.broadcast_to(u[:, None, :], (len(u), T, task.nu))

            def everything(x0s, Us, xj, uj, task=task):
                trajs = jax.vmap(lambda x0, U: rollout(task, x0, U))(x0s, Us)
                A, B = jax.jacfwd(task.step, argnums=(0, 1))(xj, uj)
                return trajs, A, B

            trajs, A, B = jax.tree_util.tree_map(
                np.asarray,
                fast_jit(everything)(
                    jnp.asarray(x0s), jnp.asarray(Us), jnp.asarray(xj), jnp.asarray(uj)
                ),
            )
            cases = _unbatch(trajs, 3)
            X1 = trajs.X[3:, 1]  # one step from each perturbation
            fd = ((X1[:n] - X1[n:]) / (2 * FD_EPS)).T
            out[name] = dict(
                task=task,
                runs=dict(zip(("contact", "separated", "free"), cases, strict=True)),
                A=A,
                B=B,
                fd=fd,
                jac_dist=float(trajs.features[3:, 0, 0].max()),
            )
    return out


def _unbatch(traj, n):
    return [jax.tree_util.tree_map(lambda a, i=i: a[i], traj) for i in range(n)]


def _c_rollout(m, x0, U):
    """C MuJoCo, float64, with the solver warm start cleared every step as MJX does."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = x0[: m.nq], x0[m.nq :]
    X = [np.concatenate([d.qpos, d.qvel])]
    for u in U:
        d.ctrl[:] = u
        d.qacc_warmstart[:] = 0.0
        mujoco.mj_step(m, d)
        X.append(np.concatenate([d.qpos, d.qvel]))
    return np.asarray(X)


def _c_min_distance(m, q, geoms_a, geoms_b):
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    a = set(tasks_geoms(m, geoms_a))
    b = set(tasks_geoms(m, geoms_b))
    dists = [
        c.dist
        for c in d.contact[: d.ncon]
        if (c.geom1 in a and c.geom2 in b) or (c.geom1 in b and c.geom2 in a)
    ]
    return min(dists, default=np.inf)


def tasks_geoms(m, names):
    return [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names]


def _feature_geoms(name):
    mod = MODULES[name]
    if name == "obstacle_avoidance":
        return mod.ARM_GEOMS, mod.OBSTACLE_GEOMS
    if name == "push_object":
        return mod.ARM_GEOMS, mod.OBJECT_GEOMS
    return mod.FINGER_GEOMS, mod.OBJECT_GEOMS


# Models ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_models_load_in_mujoco_and_mjx(results, name):
    task = results[name]["task"]
    assert task.nx == CASES[name]["nx"]
    assert task.dt == pytest.approx(0.01) and task.n_substeps == 1 and task.horizon == 75
    np.testing.assert_array_equal(task.u_lower, -np.ones(task.nu))
    np.testing.assert_array_equal(task.u_upper, np.ones(task.nu))
    m = task.mj_model
    assert m.opt.iterations >= 4, "fewer solver iterations go unstable (docs/FIDELITY.md)"
    assert name in tasks.names()
    assert tasks.default_config(name)["horizon"] == 75


def test_unknown_task_lists_known_names():
    with pytest.raises(ValueError, match="unknown task 'nope'") as err:
        tasks.get("nope")
    for name in NAMES + ["cartpole"]:
        assert name in str(err.value)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("case", ["contact", "separated", "free"])
def test_mjx_matches_c_mujoco(results, name, case):
    task = results[name]["task"]
    traj = results[name]["runs"][case]
    assert np.all(np.isfinite(traj.X))
    X_c = _c_rollout(task.mj_model, traj.X[0].astype(np.float64), traj.U.astype(np.float64))
    atol = ATOL_SIM["contact" if case == "contact" else "free"]
    np.testing.assert_allclose(traj.X, X_c, rtol=0, atol=atol)


# Contact features -----------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_contact_indicator_true_in_contact_false_when_separated(results, name):
    mod, task = MODULES[name], results[name]["task"]
    contact, separated = results[name]["runs"]["contact"], results[name]["runs"]["separated"]
    # features[t] belong to x_{t+1}; the first step starts 5 mm inside the contact.
    assert contact.features[0, 0] < 0.0
    assert bool(mod.in_contact(jnp.asarray(contact.features[0])))
    assert np.all(separated.features[:, 0] > mod.CONTACT_TOL)
    assert not np.any([bool(mod.in_contact(jnp.asarray(f))) for f in separated.features])
    # The hand-placed configurations mean the same in C MuJoCo.
    a, b = _feature_geoms(name)
    m = task.mj_model
    assert _c_min_distance(m, CASES[name]["contact"][: m.nq], a, b) < 0.0
    assert _c_min_distance(m, np.asarray(task.x0)[: m.nq], a, b) > mod.CONTACT_TOL


@pytest.mark.parametrize("name", NAMES)
def test_inference_minus_smooth_cost_is_the_contact_terms(results, name):
    mod = MODULES[name]
    seen = set()
    for traj in results[name]["runs"].values():
        touching = traj.features[:, 0] < mod.CONTACT_TOL
        seen.update(touching.tolist())
        X = traj.X[1:].astype(np.float64)
        if name == "obstacle_avoidance":
            expected = np.where(touching, mod.CONTACT_PENALTY, 0.0)
        else:
            Q = np.asarray(mod.Q, np.float64)
            err = np.einsum("ti,ij,tj->t", X - np.asarray(mod.GOAL), Q, X - np.asarray(mod.GOAL))
            expected = np.where(touching, 0.0, err)
        np.testing.assert_allclose(traj.contact_costs, expected, rtol=1e-5, atol=1e-3)
        scale = float(np.abs(traj.inference_cost)) + 1.0
        np.testing.assert_allclose(
            traj.inference_cost - traj.smooth_cost,
            expected.sum(),
            rtol=0,
            atol=1e-6 * scale,
        )
    assert seen == {True, False}, "the cases must cover steps with and without contact"


# Derivatives ----------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_jacfwd_in_contact_is_finite_and_matches_central_differences_x64(results, name):
    r = results[name]
    nx = r["task"].nx
    A, B, fd = r["A"], r["B"], r["fd"]
    assert A.dtype == np.float64
    # Every perturbed start stays in contact (no contact made or broken inside the stencil).
    assert r["jac_dist"] < 0.0, "the derivative point must be in contact"
    assert np.all(np.isfinite(A)) and np.all(np.isfinite(B))
    np.testing.assert_allclose(A, fd[:, :nx], rtol=FD_RTOL, atol=FD_ATOL)
    np.testing.assert_allclose(B, fd[:, nx:], rtol=FD_RTOL, atol=FD_ATOL)
