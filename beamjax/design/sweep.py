"""Batched sweeps: many designs of one scene solved at once.

:func:`sweep` evaluates many designs with ``jax.vmap``, the batch sharded over every device
(``jax.shard_map`` over a 1-D mesh ``("design",)``, each device running its own share to the end
of its own Newton loops: one process, many devices; on CPU
``XLA_FLAGS=--xla_force_host_platform_device_count=N`` makes N devices) and, after
``jax.distributed.initialize()``, over every host: the mesh then spans all processes' devices,
each process builds its part of the global input batch (``jax.make_array_from_callback``) and the
results are gathered to every process (``multihost_utils.process_allgather``). Multi-host launch:
start the same command on every host with ``BEAMJAX_COORDINATOR=host0:1234
BEAMJAX_NUM_PROCESSES=P BEAMJAX_PROCESS_ID=i`` (the CLI calls ``jax.distributed.initialize`` with
them), or call ``jax.distributed.initialize(...)`` yourself before :func:`sweep`.
"""

from __future__ import annotations

import math
import time
from typing import Mapping, Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._config import solver_jit
from ..api import solve
from ..scene import Scene, SceneError
from .gradients import set_many

__all__ = ["CPU_VECTOR_BATCH", "sweep", "Sweeper", "SweepResult", "grid"]

# designs a CPU device solves together (Sweeper's vector_batch): on the 2-core development
# machine (1 MB L2 per core) 64 and 256 designs of the 2 x 8-element steel double pendulum run
# 1.13-1.17 times more designs per second in groups of 16 than vectorised whole, and smaller
# groups wait less for their slowest design (docs/performance.md, "Against a C++ peer")
CPU_VECTOR_BATCH = 16


class SweepResult(eqx.Module):
    """Outcome of :func:`sweep`: ``values`` path -> (B, ...) swept inputs (the coordinates),
    ``data`` path -> (B, ...) results arrays (the datasets of :class:`~beamjax.results.Results`
    with a leading design axis, ``solver/converged`` (B, T) included), ``analysis``, ``devices``
    (number of devices the batch was sharded over), ``seconds`` (wall time, compile included)."""

    values: dict
    data: dict
    analysis: str = eqx.field(static=True)
    devices: int = eqx.field(static=True)
    seconds: float = eqx.field(static=True)

    @property
    def n_designs(self) -> int:
        return int(next(iter(self.values.values())).shape[0])


def _design_values(scene, values):
    if not values:
        raise ValueError("values: give at least one key path with its values, e.g. "
                         "{'laminates.skin.angles': array of shape (B, 4)}")
    out, n = {}, None
    for path, v in values.items():
        shape = tuple(jnp.shape(scene.get(path)))
        v = np.asarray(v, dtype=np.asarray(scene.get(path)).dtype)
        if v.shape[1:] != shape or v.ndim != len(shape) + 1:
            dims = "".join(f" {s}," for s in shape)
            raise SceneError(f"{path}: sweep values need shape (n_designs,{dims}) "
                             f"with the input's shape {shape} after the design axis; got {v.shape}")
        if n is not None and v.shape[0] != n:
            raise ValueError(f"{path}: {v.shape[0]} designs, but an earlier path has {n}: every path "
                             f"needs the same number of designs (use grid() for an outer product)")
        n = v.shape[0]
        out[path] = v
    return out, n


def grid(axes: Mapping[str, np.ndarray]) -> dict:
    """The outer product of per-path value lists: ``{path: (n_i, ...)}`` -> ``{path: (Πn, ...)}``
    (the last path varies fastest)."""
    paths = list(axes)
    arrays = [np.asarray(axes[p]) for p in paths]
    index = np.stack(np.meshgrid(*[np.arange(len(a)) for a in arrays], indexing="ij"), -1)
    index = index.reshape(-1, len(paths))
    return {p: a[index[:, i]] for i, (p, a) in enumerate(zip(paths, arrays))}


class Sweeper:
    """A compiled sweep of ``scene`` over the inputs ``paths``: ``Sweeper(scene, paths)(values)``
    gives a :class:`SweepResult`; every call with batches of the same size reuses the compiled
    program (``sweep`` builds one for a single use).

    Args:
        scene: the scene; every design is ``scene`` with ``values[path][i]`` set for every path.
        paths: the swept numeric key paths.
        batch_size: designs per compiled batch (default: each call's whole batch, rounded up to a
            multiple of the device count); a last partial batch is padded with copies of the first
            design, so every batch reuses one compiled program.
        devices: optional list of devices (default: every device, of every process after
            ``jax.distributed.initialize``).
        vector_batch: at most this many designs each device solves together (vectorised, their
            Newton loops in lockstep); a device's share of a batch runs as a sequence of equal
            groups (``jax.lax.map``; the share is padded with copies of the first design to a
            whole number of groups). Default `CPU_VECTOR_BATCH` on CPU devices, where larger
            groups leave the caches and run slower per design, and the whole share elsewhere;
            None: the whole share.
    """

    def __init__(self, scene: Scene, paths, batch_size: Optional[int] = None, devices=None,
                 vector_batch: Optional[int] | str = "auto"):
        self.scene, self.paths = scene, list(paths)
        for p in self.paths:
            scene.get(p)
        if batch_size is not None and (int(batch_size) != batch_size or batch_size < 1):
            raise ValueError(f"batch_size = {batch_size!r}: need an integer >= 1")
        self.batch_size = batch_size
        self.devices = list(jax.devices() if devices is None else devices)
        if vector_batch == "auto":
            vector_batch = CPU_VECTOR_BATCH if all(d.platform == "cpu" for d in self.devices) else None
        if vector_batch is not None and (isinstance(vector_batch, bool) or not isinstance(vector_batch, int)
                                         or vector_batch < 1):
            raise ValueError(f"vector_batch = {vector_batch!r}: need an integer >= 1, None or 'auto'")
        self.vector_batch = vector_batch
        mesh = jax.sharding.Mesh(np.asarray(self.devices), ("design",))
        self.sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("design"))

        def one(v):
            return solve(set_many(scene, v), throw=False).data

        def share(v):  # one device's designs (a whole number of groups): group after group
            n = next(iter(v.values())).shape[0]
            g, _ = _groups(n, vector_batch)
            return jax.vmap(one)(v) if g == n else jax.lax.map(one, v, batch_size=g)

        # shard_map, not a sharded vmap: each device iterates its own designs' Newton loops to
        # their own end (a vmapped while loop sharded by the partitioner runs until every design
        # of the whole batch has converged, with an all-reduce of its predicate per iteration)
        spec = jax.sharding.PartitionSpec("design")
        self._batched = solver_jit(jax.shard_map(share, mesh=mesh, in_specs=spec, out_specs=spec,
                                                 check_vma=False),
                                   jax.jit, in_shardings=self.sharding, out_shardings=self.sharding)

    def __call__(self, values: Mapping[str, np.ndarray]) -> SweepResult:
        t0 = time.perf_counter()
        if set(values) != set(self.paths):
            raise ValueError(f"values: this sweeper sweeps {self.paths}; got {list(values)}")
        vals, n = _design_values(self.scene, values)
        n_dev = len(self.devices)
        g, n_groups = _groups(math.ceil(min(self.batch_size or n, n) / n_dev), self.vector_batch)
        bs = n_dev * g * n_groups
        pieces = []
        for start in range(0, n, bs):
            chunk = {p: v[start:start + bs] for p, v in vals.items()}
            m = next(iter(chunk.values())).shape[0]
            if m < bs:
                chunk = {p: np.concatenate([v, np.repeat(v[:1], bs - m, axis=0)]) for p, v in chunk.items()}
            if jax.process_count() > 1:
                arrays = {p: jax.make_array_from_callback(v.shape, self.sharding, lambda idx, v=v: v[idx])
                          for p, v in chunk.items()}
                out = self._batched(arrays)
                from jax.experimental import multihost_utils

                out = multihost_utils.process_allgather(out, tiled=True)
            else:
                out = self._batched({p: jax.device_put(v, self.sharding) for p, v in chunk.items()})
            pieces.append({k: np.asarray(a)[:m] for k, a in out.items()})
        data = {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}
        return SweepResult(values=vals, data=data, analysis=self.scene.analysis_kind, devices=n_dev,
                           seconds=time.perf_counter() - t0)


def _groups(share: int, vector_batch: Optional[int]) -> tuple[int, int]:
    """``(designs per group, groups)`` of a device's ``share``: the fewest groups of at most
    ``vector_batch`` designs, as equal as possible (the share is padded to ``groups x size``, so
    one compiled group body serves all; a padded share gives the same groups again)."""
    n_groups = 1 if vector_batch is None else math.ceil(share / vector_batch)
    return math.ceil(share / n_groups), n_groups


def sweep(scene: Scene, values: Mapping[str, np.ndarray], batch_size: Optional[int] = None,
          devices=None, vector_batch: Optional[int] | str = "auto") -> SweepResult:
    """Solve ``scene`` for many designs at once: ``jax.vmap`` over the designs, the batch sharded
    over ``devices`` (default: every device, of every process after ``jax.distributed``).

    Args:
        scene: the scene; every design is ``scene`` with ``values[path][i]`` set for every path.
        values: path -> (B, ...) the designs (see :func:`grid` for outer products).
        batch_size, devices, vector_batch: see :class:`Sweeper` (which compiles once for repeated
            sweeps).

    Returns:
        :class:`SweepResult` (numpy arrays). A design whose solve fails keeps its partial results
        with ``solver/converged`` False; it never stops the sweep.
    """
    if not values:
        _design_values(scene, values)  # raises the error that names `values`
    return Sweeper(scene, list(values), batch_size, devices, vector_batch)(values)
