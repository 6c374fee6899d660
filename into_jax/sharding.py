"""Seeds of a batch of episodes spread over several devices.

``run_episodes`` is a ``vmap`` of one episode's ``while_loop`` over seeds. Split
over devices with ``jax.shard_map`` on a 1-D ``Mesh`` (axis ``"seeds"``), each
device runs the episodes of its own seeds with no communication at all: its loop
stops when *its* slowest seed is done, not when the slowest of all is (a
GSPMD-partitioned ``vmap`` would all-reduce the loop predicate every step).

The seed count need not divide the device count: the batch is padded with copies
of the last seed, and the padding is dropped from the result. With one device this
is exactly ``run_episodes``.

Usage (inside ``jax.jit``; the inputs may be placed with :func:`seed_sharding`)::

    devices = jax.devices()
    fn = jax.jit(lambda x0s, keys: run_episodes_sharded(task, ctrl, x0s, keys, devices=devices))

Episodes in chunks (:func:`into_jax.mpc.advance_episode`) split the same way:
:func:`advance_episodes_sharded` advances a carry whose seeds (padded with
:func:`pad_seeds` to a multiple of the device count) are split over the devices.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from into_jax.controller import Controller
from into_jax.mpc import EpisodeCarry, EpisodeResult, advance_episodes, run_episodes
from into_jax.task import Task

AXIS = "seeds"


def resolve_devices(devices: Sequence[Any] | int | None = None) -> list[Any]:
    """``None``: all devices of the default backend; ``N``: the first ``N``; else as given."""
    available = jax.devices()
    if devices is None:
        return list(available)
    if isinstance(devices, (bool, str)) or not isinstance(devices, (int, np.integer, Sequence)):
        raise TypeError(f"devices: expected None, an int or a sequence of devices, got {devices!r}")
    if isinstance(devices, (int, np.integer)):
        n = int(devices)
        if not 1 <= n <= len(available):
            raise ValueError(f"devices: must be in 1..{len(available)} (visible devices), got {n}")
        return list(available[:n])
    devices = list(devices)
    if not devices:
        raise ValueError("devices: the sequence of devices is empty")
    return devices


def seed_mesh(devices: Sequence[Any] | int | None = None) -> Mesh:
    """A 1-D mesh with axis ``"seeds"`` over ``devices`` (see :func:`resolve_devices`)."""
    return Mesh(np.asarray(resolve_devices(devices)), (AXIS,))


def seed_sharding(mesh: Mesh) -> NamedSharding:
    """Leading (seed) axis split over the mesh, every other axis whole."""
    return NamedSharding(mesh, PartitionSpec(AXIS))


def padded_size(num_seeds: int, num_devices: int) -> int:
    """The smallest multiple of ``num_devices`` that holds ``num_seeds``."""
    return -(-num_seeds // num_devices) * num_devices


def pad_seeds(a: jax.Array, size: int) -> jax.Array:
    """``a`` ``[S, ...]`` padded to ``[size, ...]`` with copies of its last row.

    Raises:
      ValueError: ``size`` below ``S``.
    """
    extra = size - a.shape[0]
    if extra < 0:
        raise ValueError(f"size: must be >= the {a.shape[0]} rows of a, got {size}")
    if extra == 0:
        return a
    return jnp.concatenate([a, jnp.repeat(a[-1:], extra, axis=0)], axis=0)


def run_episodes_sharded(
    task: Task,
    controller: Controller,
    x0s: jax.Array,
    keys: jax.Array,
    num_steps: int | None = None,
    devices: Sequence[Any] | int | None = None,
) -> EpisodeResult:
    """:func:`into_jax.mpc.run_episodes` with the seeds split over ``devices``.

    Args:
      task, controller, num_steps: as for ``run_episodes``.
      x0s: initial states ``[S, nx]``.
      keys: PRNG keys ``[S, 2]`` (from :func:`into_jax.mpc.seed_inputs`).
      devices: ``None`` (all visible devices), a count, or a sequence of devices.

    Returns:
      The ``EpisodeResult`` of ``run_episodes``, leading axis ``S`` (padding removed).
    """
    x0s = jnp.asarray(x0s)
    keys = jnp.asarray(keys)
    if x0s.ndim != 2 or keys.ndim < 1 or x0s.shape[0] != keys.shape[0]:
        raise ValueError(
            f"x0s, keys: expected [S, nx] and [S, ...] with the same S, got "
            f"{x0s.shape} and {keys.shape}"
        )
    mesh = seed_mesh(devices)
    n_dev = mesh.devices.size
    if n_dev == 1:
        return run_episodes(task, controller, x0s, keys, num_steps)
    S = x0s.shape[0]
    size = padded_size(S, n_dev)
    spec = PartitionSpec(AXIS)

    def local(x0s_local, keys_local):
        return run_episodes(task, controller, x0s_local, keys_local, num_steps)

    # check_vma=False: MJX's scan carries start from a constant data template (not
    # varying over the mesh axis), which the varying-axes type check would reject.
    sharded = jax.shard_map(
        local, mesh=mesh, in_specs=(spec, spec), out_specs=spec, check_vma=False
    )
    out = sharded(pad_seeds(x0s, size), pad_seeds(keys, size))
    # Dropping the padding leaves S rows, which need not divide over the mesh: the
    # results (small) are replicated, so that no uneven sharding reaches the output
    # (jax 0.9.2 raises IndivisibleError recovering one under jit).
    replicated = NamedSharding(mesh, PartitionSpec())
    return jax.tree_util.tree_map(
        lambda a: jax.lax.with_sharding_constraint(a[:S], replicated), out
    )


def advance_episodes_sharded(
    task: Task,
    controller: Controller,
    carry: EpisodeCarry,
    max_steps: jax.Array | int,
    devices: Sequence[Any] | int | None = None,
) -> EpisodeCarry:
    """:func:`into_jax.mpc.advance_episodes` with the seeds split over ``devices``.

    Each device runs the chunk of its own seeds with no communication, as in
    :func:`run_episodes_sharded`; with one device this is ``advance_episodes``.

    Args:
      task, controller, max_steps: as for ``advance_episodes``.
      carry: an :class:`~into_jax.mpc.EpisodeCarry` with leading axis ``S``, a
        multiple of the device count (pad the seeds' ``x0s`` and ``keys`` with
        :func:`pad_seeds` to :func:`padded_size` before
        :func:`~into_jax.mpc.start_episodes`, and drop the padding rows after).
      devices: ``None`` (all visible devices), a count, or a sequence of devices.

    Raises:
      ValueError: ``S`` is not a multiple of the device count.
    """
    mesh = seed_mesh(devices)
    n_dev = mesh.devices.size
    if n_dev == 1:
        return advance_episodes(task, controller, carry, max_steps)
    S = carry.t.shape[0]
    if S % n_dev:
        raise ValueError(
            f"carry: its {S} episodes do not divide over {n_dev} devices; pad the seeds to "
            f"{padded_size(S, n_dev)} with pad_seeds before start_episodes"
        )
    spec = PartitionSpec(AXIS)

    def local(carry_local, bound):
        return advance_episodes(task, controller, carry_local, bound)

    # check_vma=False: as in run_episodes_sharded.
    sharded = jax.shard_map(
        local, mesh=mesh, in_specs=(spec, PartitionSpec()), out_specs=spec, check_vma=False
    )
    return sharded(carry, jnp.asarray(max_steps, jnp.int32))
