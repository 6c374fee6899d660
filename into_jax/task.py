"""A control task: an MJCF model plus its costs, goal and success criterion.

A :class:`Task` owns the MuJoCo model (C and MJX), the dynamics of one control
step, and two costs over a trajectory ``(x_0..x_T, u_0..u_{T-1})``:

* the **smooth cost**, which iLQG differentiates::

      J(X, U) = sum_{t<T} running_cost(x_t, u_t) + terminal_cost(x_T)

* the **inference cost** ``S``, which the samplers weight by. It is the smooth cost
  plus non-differentiable terms read from MJX's contact arrays::

      S(X, U) = J(X, U) + sum_{t=1..T} contact_cost(x_t, contact_features(data_t))

  where ``data_t`` is the ``mjx.Data`` that produced ``x_t``. (The term of ``x_0``
  would be the same for every sample and cancels in the weights.)

Build tasks from any MJCF with :func:`make_task`; the paper's four live in
:mod:`into_jax.tasks`.
"""

from __future__ import annotations

import copy
import os
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from into_jax import dynamics
from into_jax.checks import check_numbers
from into_jax.precision import precise
from into_jax.problem import Problem

RunningCost = Callable[[jax.Array, jax.Array], jax.Array]
TerminalCost = Callable[[jax.Array], jax.Array]
ContactFeatures = Callable[[mjx.Data], jax.Array]
ContactCost = Callable[[jax.Array, jax.Array], jax.Array]
SuccessFn = Callable[[jax.Array], jax.Array]
FailureFn = Callable[[jax.Array, jax.Array], jax.Array]

# Geom types that MJX's jax backend collides with each other (used only if MJX's
# collision table cannot be imported).
_COLLIDABLE_TYPES = {
    mujoco.mjtGeom.mjGEOM_PLANE: "plane",
    mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
    mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule",
    mujoco.mjtGeom.mjGEOM_BOX: "box",
}


def _no_contact_features(data: mjx.Data) -> jax.Array:
    del data
    return jnp.zeros((0,))


def _no_contact_cost(x: jax.Array, features: jax.Array) -> jax.Array:
    del features
    return jnp.zeros((), x.dtype)


def _never_fails(x: jax.Array, features: jax.Array) -> jax.Array:
    del x, features
    return jnp.zeros((), bool)


def load_mjcf(mjcf: str | os.PathLike) -> mujoco.MjModel:
    """Parses an MJCF file path or XML string, with MuJoCo's message on failure."""
    text = os.fspath(mjcf)
    try:
        if text.lstrip().startswith("<"):
            return mujoco.MjModel.from_xml_string(text)
        if not os.path.exists(text):
            raise ValueError(f"mjcf: no such file {text!r} (and it is not an XML string)")
        return mujoco.MjModel.from_xml_path(text)
    except ValueError as err:  # MuJoCo raises ValueError with its parse message.
        if str(err).startswith("mjcf:"):
            raise
        raise ValueError(f"mjcf: MuJoCo could not load the model: {err}") from err


def contact_disabled(mj_model: mujoco.MjModel) -> bool:
    """Whether the model's options switch contacts off (``<flag contact="disable"/>``
    or ``<flag constraint="disable"/>``): no geometry can then collide."""
    off = int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return bool(int(mj_model.opt.disableflags) & off)


def _geom_label(mj_model: mujoco.MjModel, i: int) -> str:
    name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, int(i)) or f"#{int(i)}"
    return f"{name} ({mujoco.mjtGeom(int(mj_model.geom_type[i])).name})"


def check_collision_geometry(mj_model: mujoco.MjModel) -> None:
    """Raises ``ValueError`` for geom pairs that can collide but MJX (jax impl) cannot.

    Only geometry that can actually collide counts: nothing when contacts or
    constraints are disabled in ``<option><flag .../>``; otherwise the candidate pairs
    exactly as MJX enumerates them (``mujoco.mjx``'s ``collision_driver.geom_pairs``:
    explicit ``<pair>`` entries, plus geoms of different bodies whose
    ``contype``/``conaffinity`` bits match, without parent-child and ``<exclude>``
    pairs). A pair is refused when MJX's collision table has no function for its two
    geom types (``put_model`` would raise ``NotImplementedError``); cylinders,
    ellipsoids and meshes are fine wherever their partners are supported (e.g.
    cylinder vs plane or sphere).
    """
    if contact_disabled(mj_model):
        return
    try:
        from mujoco.mjx._src import collision_driver
    except ImportError:  # pragma: no cover - private module moved: be conservative
        collision_driver = None
    bad = []
    if collision_driver is not None:
        for g1, g2, _ in collision_driver.geom_pairs(mj_model):
            t1, t2 = mj_model.geom_type[g1], mj_model.geom_type[g2]
            if not collision_driver.has_collision_fn(t1, t2):
                bad.append(f"{_geom_label(mj_model, g1)} with {_geom_label(mj_model, g2)}")
    else:
        for i in range(mj_model.ngeom):
            collides = mj_model.geom_contype[i] != 0 or mj_model.geom_conaffinity[i] != 0
            if collides and mujoco.mjtGeom(int(mj_model.geom_type[i])) not in _COLLIDABLE_TYPES:
                bad.append(_geom_label(mj_model, i))
    if bad:
        raise ValueError(
            "mjcf: geoms that can collide but MJX cannot collide with each other: "
            + ", ".join(bad)
            + ". Use geom types MJX collides (spheres, capsules, boxes and planes collide "
            'with each other), set contype="0" conaffinity="0" on visual-only geoms, '
            "or use contype/conaffinity bits that keep the pair apart."
        )


def _mjx_model_source(mj_model: mujoco.MjModel) -> mujoco.MjModel:
    """The model to hand to ``mjx.put_model``: with contacts disabled, a copy without
    collision bits (MJX checks every candidate pair's geom types even then)."""
    if not contact_disabled(mj_model):
        return mj_model
    source = copy.deepcopy(mj_model)
    source.geom_contype[:] = 0
    source.geom_conaffinity[:] = 0
    return source


def _check_scalar_fn(fn: Callable, name: str, *args: jax.ShapeDtypeStruct) -> None:
    if not callable(fn):
        raise TypeError(f"{name}: expected a callable, got {type(fn).__name__}")
    try:
        out = jax.eval_shape(fn, *args)
    except Exception as err:  # noqa: BLE001 - report any tracing failure with its cause
        shapes = ", ".join(str(a.shape) for a in args)
        raise ValueError(
            f"{name}: failed when called with arrays of shapes {shapes}: {err}"
        ) from err
    if not isinstance(out, jax.ShapeDtypeStruct) or out.shape != ():
        shape = getattr(out, "shape", type(out).__name__)
        raise ValueError(f"{name}: must return a scalar, returned shape {shape}")
    if not jnp.issubdtype(out.dtype, jnp.floating):
        raise ValueError(f"{name}: must return a float scalar, returned dtype {out.dtype}")


def _check_bool_fn(fn: Callable, name: str, example: str, *args: jax.ShapeDtypeStruct) -> None:
    """``fn(*args)`` must trace (with ``jax.eval_shape``) to a scalar bool."""
    if not callable(fn):
        raise TypeError(f"{name}: expected a callable, got {type(fn).__name__}")
    shapes = ", ".join(str(a.shape) for a in args)
    try:
        out = jax.eval_shape(fn, *args)
    except Exception as err:  # noqa: BLE001 - name the function and the cause
        cause = (str(err).strip().splitlines() or [""])[0]
        raise ValueError(
            f"{name}: failed when traced with arrays of shapes {shapes} ({type(err).__name__}: "
            f"{cause}); write it with jnp operations, e.g. {example} (no Python if, and, or "
            "on arrays)"
        ) from err
    if not isinstance(out, jax.ShapeDtypeStruct) or out.shape != ():
        shape = getattr(out, "shape", type(out).__name__)
        raise ValueError(f"{name}: must return a scalar bool, returned shape {shape}")
    if out.dtype != jnp.bool_:
        raise ValueError(
            f"{name}: must return a bool scalar (e.g. {example}), returned dtype {out.dtype}"
        )


def _resolve_rk4_stages(rk4_stages: Any, mj_model: mujoco.MjModel) -> str:
    """``"rolled"`` or ``"unrolled"`` for the ``rk4_stages`` argument (see :class:`Task`)."""
    choices = ("auto", "rolled", "unrolled")
    if not isinstance(rk4_stages, str) or rk4_stages not in choices:
        raise ValueError(f"rk4_stages: must be one of {choices}, got {rk4_stages!r}")
    why_not = dynamics.rolled_rk4_applies(mj_model)
    if rk4_stages == "rolled" and why_not:
        raise ValueError(
            f'rk4_stages: "rolled" needs an RK4 model without activations '
            f"and with hinge and slide joints only; {why_not}"
        )
    if rk4_stages == "auto":
        return "unrolled" if why_not else "rolled"
    return rk4_stages


class Task:
    """An optimal-control task on an MJX model.

    Attributes:
      name: registry name.
      mj_model: the C ``mujoco.MjModel``.
      model: the ``mjx.Model``.
      template: a fresh ``mjx.Data`` that every control step starts from.
      layout: sizes ``(nq, nv, na)`` of the state vector.
      nx, nu: state and control dimensions.
      dt: duration of one control step (``n_substeps * timestep``).
      horizon: planning horizon ``T`` in control steps.
      episode_steps: control steps in one episode (the budget for success).
      u_lower, u_upper: ``[nu]`` control bounds (``+-inf`` where unlimited).
      x0: nominal initial state ``[nx]``.
      goal: goal state ``[nx]`` (informative; costs define the task).
      success_hold_steps: ``success`` must hold this many consecutive steps.
      failure: ``failure(x, features) -> bool``; once true in an episode, the episode
        cannot succeed (e.g. touching an obstacle). Default: never.
      defaults: per-method hyperparameters of this task, ``{"into": {...}, ...}``: each
        method named replaces that method's row of the settings table
        (:data:`into_jax.methods.SETTINGS`, looked up by ``name``; the bundled tasks'
        rows are ``tasks/settings.py``); methods not named keep the table's row.
      costs: which cost set the task's costs implement, for reports (the bundled
        tasks: ``"paper"``, ``"authors"``, or ``"<set>+custom Q,..."``; default
        ``"custom"``).
      cost_weights: informative ``{"Q": ..., "Q_T": ..., "R": ...}`` (may be empty);
        the cost functions, not these, define the task.
      rk4_stages: how an RK4 model's stages are compiled, ``"rolled"`` (one loop
        body: :func:`into_jax.dynamics.rolled_rk4_step`, MJX's state to rounding)
        or ``"unrolled"`` (``mjx.step``, MJX's own). The constructor's ``"auto"``
        resolves to ``"rolled"`` where the model allows it (RK4, no activations,
        hinge and slide joints), else ``"unrolled"``. Rolled, a program holds half
        the copies of ``mjx.forward``, so it compiles faster and runs as fast or
        faster (``docs/PERF.md``, "What changed and why").
    """

    def __init__(
        self,
        mj_model: mujoco.MjModel,
        *,
        name: str,
        running_cost: RunningCost,
        terminal_cost: TerminalCost,
        horizon: int,
        episode_steps: int,
        x0: Any,
        success: SuccessFn,
        success_hold_steps: int = 1,
        contact_features: ContactFeatures | None = None,
        contact_cost: ContactCost | None = None,
        failure: FailureFn | None = None,
        n_substeps: int = 1,
        init_noise: Any = 0.0,
        goal: Any = None,
        defaults: Mapping[str, Mapping[str, Any]] | None = None,
        costs: str = "custom",
        cost_weights: Mapping[str, Any] | None = None,
        rk4_stages: str = "auto",
    ):
        if not isinstance(mj_model, mujoco.MjModel):
            raise TypeError(f"mj_model: expected mujoco.MjModel, got {type(mj_model).__name__}")
        check_collision_geometry(mj_model)
        if mj_model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and mj_model.nu:
            # In mujoco-mjx 3.17 jacfwd through an elliptic-cone step is NaN in every
            # entry, even out of contact; iLQG would see zeroed derivatives.
            warnings.warn(
                "mjcf: elliptic friction cones give NaN jacfwd derivatives in MJX; iLQG's "
                'guard will zero them. Use <option cone="pyramidal"/>.',
                stacklevel=2,
            )
        for arg, value in (
            ("horizon", horizon),
            ("episode_steps", episode_steps),
            ("n_substeps", n_substeps),
            ("success_hold_steps", success_hold_steps),
        ):
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"{arg}: must be an integer >= 1, got {value!r}")
            if value < 1:
                raise ValueError(f"{arg}: must be an integer >= 1, got {value!r}")
        if mj_model.nu < 1:
            raise ValueError("mj_model: the model has no actuators (nu = 0); nothing to control")
        if not isinstance(costs, str):
            raise TypeError(f"costs: expected a string label, got {type(costs).__name__}")
        self.name = name
        self.costs = costs
        self.cost_weights = dict(cost_weights or {})
        self.mj_model = mj_model
        try:
            self.model = mjx.put_model(_mjx_model_source(mj_model), impl="jax")
        except NotImplementedError as err:
            raise ValueError(f"mjcf: MJX does not support this model: {err}") from err
        self.template = mjx.make_data(self.model, impl="jax")
        self.layout = dynamics.state_layout(mj_model)
        self.nx = self.layout.size
        self.nu = int(mj_model.nu)
        self.n_substeps = int(n_substeps)
        self.dt = float(mj_model.opt.timestep) * self.n_substeps
        self.horizon = int(horizon)
        self.episode_steps = int(episode_steps)
        self.success_hold_steps = int(success_hold_steps)

        limited = np.asarray(mj_model.actuator_ctrllimited, bool)
        ctrlrange = np.asarray(mj_model.actuator_ctrlrange, np.float64)
        self.u_lower = jnp.asarray(np.where(limited, ctrlrange[:, 0], -np.inf), jnp.float32)
        self.u_upper = jnp.asarray(np.where(limited, ctrlrange[:, 1], np.inf), jnp.float32)

        self.x0 = self._vector(x0, "x0")
        self.goal = None if goal is None else self._vector(goal, "goal")
        noise = check_numbers("init_noise", init_noise, f"a number or [{self.nx}] numbers")
        if noise.ndim > 1 or noise.size not in (1, self.nx):
            raise ValueError(
                f"init_noise: expected a number or shape ({self.nx},), got {noise.shape}"
            )
        if not np.all(np.isfinite(noise)):
            raise ValueError(f"init_noise: must be finite, got {init_noise!r}")
        self.init_noise = jnp.broadcast_to(jnp.asarray(noise, jnp.float32), (self.nx,))

        self.running_cost = running_cost
        self.terminal_cost = terminal_cost
        self.success = success
        self.contact_features = contact_features or _no_contact_features
        self.contact_cost = contact_cost or _no_contact_cost
        self.failure = failure or _never_fails
        if defaults is not None and not isinstance(defaults, Mapping):
            raise TypeError(
                "defaults: expected a mapping {method: {hyperparameter: value}}, got "
                f"{type(defaults).__name__}"
            )
        for m, d in (defaults or {}).items():
            if not isinstance(d, Mapping):
                raise TypeError(
                    f"defaults: entry {m!r} must be a mapping of hyperparameters, got "
                    f"{type(d).__name__}"
                )
        # Any method names: the registry (into_jax.methods) owns the list of methods.
        self.defaults = {m: dict(d) for m, d in (defaults or {}).items()}
        self.rk4_stages = _resolve_rk4_stages(rk4_stages, mj_model)
        self._physics = dynamics.rolled_rk4_step if self.rk4_stages == "rolled" else mjx.step
        self._jitted_step = jax.jit(self._physics_step)  # see step_with_data
        self._check_functions()

    def _vector(self, value: Any, arg: str) -> jax.Array:
        arr = check_numbers(arg, value, f"[{self.nx}] numbers (nq+nv+na)")
        if arr.shape != (self.nx,):
            raise ValueError(f"{arg}: expected shape ({self.nx},) = nq+nv+na, got {arr.shape}")
        with np.errstate(over="ignore"):  # a value beyond float32 becomes inf: refused
            arr = arr.astype(np.float32)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{arg}: must be finite (in float32), got {value!r:.120}")
        return jnp.asarray(arr)

    def _check_functions(self) -> None:
        x = jax.ShapeDtypeStruct((self.nx,), jnp.float32)
        u = jax.ShapeDtypeStruct((self.nu,), jnp.float32)
        _check_scalar_fn(self.running_cost, "running_cost", x, u)
        _check_scalar_fn(self.terminal_cost, "terminal_cost", x)
        try:
            feats = jax.eval_shape(lambda: self.step_with_data(self.x0, jnp.zeros(self.nu))[1])
        except Exception as err:  # noqa: BLE001
            raise ValueError(f"contact_features: failed on the model's mjx.Data: {err}") from err
        if not isinstance(feats, jax.ShapeDtypeStruct) or feats.ndim != 1:
            shape = getattr(feats, "shape", type(feats).__name__)
            raise ValueError(f"contact_features: must return a 1-D array, returned shape {shape}")
        # The shape [nf] and dtype of the contact features (empty controller states).
        self.feature_shape, self.feature_dtype = tuple(feats.shape), feats.dtype
        _check_scalar_fn(
            self.contact_cost, "contact_cost", x, jax.ShapeDtypeStruct(feats.shape, feats.dtype)
        )
        f = jax.ShapeDtypeStruct(feats.shape, feats.dtype)
        _check_bool_fn(self.success, "success", "jnp.abs(x[0]) < 0.1", x)
        _check_bool_fn(self.failure, "failure", "features[0] < 0.0", x, f)

    # Dynamics -----------------------------------------------------------------
    @precise
    def _physics_step(self, x: jax.Array, u: jax.Array) -> tuple[jax.Array, jax.Array]:
        x_next, data = dynamics.control_step(
            self.model, self.template, self.layout, self.n_substeps, x, u, self._physics
        )
        return x_next.astype(x.dtype), self.contact_features(data)

    def step_with_data(self, x: jax.Array, u: jax.Array) -> tuple[jax.Array, jax.Array]:
        """One control step: ``(x [nx], u [nu]) -> (x_next [nx], features [nf])``.

        The MJX step is traced once per task and dtype (a ``jax.jit`` of it, cached):
        every call site of a controller's program (rollouts, the line-search batch,
        ``jacfwd``, the plant) reuses that trace, and ``vmap``/``jvp`` transform its
        jaxpr instead of tracing MJX again: less tracing, the same results
        (``docs/PERF.md``, "What changed and why").
        """
        return self._jitted_step(x, u)

    def step(self, x: jax.Array, u: jax.Array) -> jax.Array:
        """One control step ``f(x, u)``: ``[nx], [nu] -> [nx]``."""
        return self.step_with_data(x, u)[0]

    def clip_controls(self, u: jax.Array) -> jax.Array:
        return jnp.clip(u, self.u_lower.astype(u.dtype), self.u_upper.astype(u.dtype))

    def problem(self) -> Problem:
        """This task as the plain control problem iLQG and the rollouts run on.

        A :class:`~into_jax.problem.Problem` of this task's own functions (``step``,
        ``step_with_data``, the costs and bounds, and the task itself for the
        ``"implicit"`` linearisation), so every program traces the same MJX step.
        Built once per task and cached (a copy of the task builds its own).
        """
        cached = self.__dict__.get("_problem")
        if cached is None or cached.task is not self:
            cached = Problem(
                dynamics=self.step,
                running_cost=self.running_cost,
                terminal_cost=self.terminal_cost,
                u_lower=self.u_lower,
                u_upper=self.u_upper,
                step_with_data=self.step_with_data,
                contact_cost=self.contact_cost,
                task=self,
            )
            self._problem = cached
        return cached

    def initial_state(self, key: jax.Array) -> jax.Array:
        """``x0`` plus a per-seed perturbation ``init_noise * N(0, I)``: ``[nx]``."""
        return self.x0 + self.init_noise * jax.random.normal(key, (self.nx,), self.x0.dtype)

    # Validation helpers used by the algorithms --------------------------------
    def check_state(self, x: Any, arg: str = "x") -> None:
        try:
            shape = jnp.shape(x)
        except (TypeError, ValueError) as err:
            raise TypeError(f"{arg}: expected a state array [nx], got {type(x).__name__}") from err
        if shape != (self.nx,):
            raise ValueError(f"{arg}: expected a state of shape ({self.nx},), got {shape}")

    def check_plan(self, U: Any, arg: str = "U") -> None:
        shape = jnp.shape(U)
        if shape != (self.horizon, self.nu):
            raise ValueError(
                f"{arg}: expected controls of shape (horizon, nu) = "
                f"({self.horizon}, {self.nu}), got {shape}"
            )

    def __repr__(self) -> str:
        return (
            f"Task(name={self.name!r}, nx={self.nx}, nu={self.nu}, horizon={self.horizon}, "
            f"dt={self.dt}, episode_steps={self.episode_steps})"
        )


def make_task(mjcf: str | os.PathLike | mujoco.MjModel, **kwargs: Any) -> Task:
    """Builds a :class:`Task` from an MJCF file path, XML string or ``MjModel``.

    Args:
      mjcf: path to an ``.xml`` file, an XML string, or a loaded ``mujoco.MjModel``.
      **kwargs: the keyword arguments of :class:`Task` (``running_cost``,
        ``terminal_cost``, ``horizon``, ``episode_steps``, ``x0``, ``success``, and
        optionally ``contact_features``, ``contact_cost``, ``defaults``, ...).
        ``name`` defaults to the model's name.

    Raises:
      ValueError: the MJCF does not parse (MuJoCo's message is included), uses
        geometry MJX cannot collide, or a cost returns the wrong shape.
    """
    if not isinstance(mjcf, (str, os.PathLike, mujoco.MjModel)):
        raise TypeError(
            "mjcf: expected an MJCF file path, an XML string or a mujoco.MjModel, got "
            f"{type(mjcf).__name__}"
        )
    mj_model = mjcf if isinstance(mjcf, mujoco.MjModel) else load_mjcf(mjcf)
    # The model's name is the first string of MuJoCo's name buffer.
    model_name = bytes(mj_model.names).split(b"\0", 1)[0].decode() or "custom"
    kwargs.setdefault("name", model_name)
    return Task(mj_model, **kwargs)


# Contact helpers -----------------------------------------------------------------
def geom_ids(mj_model: mujoco.MjModel, names: list[str]) -> np.ndarray:
    """Geom ids of ``names``; ``ValueError`` for an unknown name."""
    ids = []
    for n in names:
        i = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, n)
        if i < 0:
            raise ValueError(f"geom: no geom named {n!r} in the model")
        ids.append(i)
    return np.asarray(ids, np.int32)


def _contact(data: mjx.Data):
    # Tasks build their MJX data with impl="jax" (mujoco-mjx 3.17): the contacts are
    # on its DataJAX ``_impl`` (``mjx.Data`` itself has no ``contact`` field).
    return data._impl.contact


def min_pair_distance(data: mjx.Data, geoms_a: np.ndarray, geoms_b: np.ndarray) -> jax.Array:
    """Smallest signed contact distance between any geom of ``a`` and any of ``b``.

    MJX keeps a fixed-size contact list of every candidate pair; ``dist < 0`` is
    penetration. Returns ``+inf`` when no candidate pair links the two sets.
    """
    contact = _contact(data)
    g1, g2 = contact.geom[:, 0], contact.geom[:, 1]
    in_a1, in_b2 = jnp.isin(g1, geoms_a), jnp.isin(g2, geoms_b)
    in_b1, in_a2 = jnp.isin(g1, geoms_b), jnp.isin(g2, geoms_a)
    pair = (in_a1 & in_b2) | (in_b1 & in_a2)
    return jnp.min(jnp.where(pair, contact.dist, jnp.inf), initial=jnp.inf)


def pair_distance_feature(
    mj_model: mujoco.MjModel, geoms_a: list[str], geoms_b: list[str]
) -> ContactFeatures:
    """``contact_features`` of one entry: the smallest contact distance between the
    named geom sets (:func:`min_pair_distance`), shape ``[1]``."""
    a, b = geom_ids(mj_model, geoms_a), geom_ids(mj_model, geoms_b)

    def contact_features(data: mjx.Data) -> jax.Array:
        return jnp.reshape(min_pair_distance(data, a, b), (1,))

    return contact_features


def quadratic_form(goal: jax.Array, weight: jax.Array) -> TerminalCost:
    """``x -> (x - goal)' W (x - goal)``, in the dtype of ``x``."""

    def cost(x: jax.Array) -> jax.Array:
        e = x - goal.astype(x.dtype)
        return e @ weight.astype(x.dtype) @ e

    return cost
