"""Design: gradients of results, optimisation with optax, and batched sweeps.

Everything here is a thin layer over one fact: ``beamjax.solve(scene.set(path, x))`` is a JAX
function of ``x`` (a traced solve, differentiated implicitly; see :func:`beamjax.solve`). So

* :func:`value_and_grad` is ``jax.value_and_grad`` of ``objective(solve(scene with x))``;
* :func:`optimize` drives it with an optax optimiser (L-BFGS with a backtracking line search by
  default),
  bounds handled by **projection**: after every update each variable is clipped to its box
  ``[lower, upper]`` (``optax.projections.projection_box``); a line search may try points outside
  the box (legal for ply angles, which are periodic) but every accepted iterate is inside it;
* :func:`sweep` evaluates many designs with ``jax.vmap``, the batch sharded over every device
  (``jax.shard_map`` over a 1-D mesh ``("design",)``, each device running its own share to the
  end of its own Newton loops: one process, many devices; on CPU
  ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` makes N devices) and, after
  ``jax.distributed.initialize()``, over every host: the mesh then spans all processes' devices,
  each process builds its part of the global input batch (``jax.make_array_from_callback``) and
  the results are gathered to every process (``multihost_utils.process_allgather``). Multi-host
  launch: start the same command on every host with ``BEAMJAX_COORDINATOR=host0:1234
  BEAMJAX_NUM_PROCESSES=P BEAMJAX_PROCESS_ID=i`` (the CLI calls ``jax.distributed.initialize`` with
  them), or call ``jax.distributed.initialize(...)`` yourself before :func:`sweep`.

Pure functions of scenes and arrays: no files (``beamjax.io`` and the CLI write the outputs).
"""

from __future__ import annotations

import functools
import math
import time
from typing import Callable, Mapping, Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._config import solver_jit
from .api import solve
from .scene import Scene, SceneError

__all__ = ["set_many", "value_and_grad", "optimize", "default_optimizer", "forward_value_and_grad", "OptimizeResult", "sweep", "Sweeper", "SweepResult", "grid"]


def set_many(scene: Scene, values: Mapping[str, jax.Array]) -> Scene:
    """``scene`` with every ``path -> value`` of ``values`` set (see :meth:`Scene.set`)."""
    for path, value in values.items():
        scene = scene.set(path, value)
    return scene


def _objective_fn(scene: Scene, objective: Callable, to_scene: Callable = lambda x: x):
    """``x -> objective(solve(scene with to_scene(x) set))``, checked to be a scalar."""
    def f(x):
        out = jnp.asarray(objective(solve(set_many(scene, to_scene(x)))))
        if out.shape != ():
            raise ValueError(f"objective: must return a scalar, got an array of shape {out.shape}")
        return out

    return f


def forward_value_and_grad(f: Callable) -> Callable:
    """``x -> (f(x), ∇f(x))`` by forward mode: one ``jvp`` per scalar design variable (vmapped
    over the basis), for pytrees ``x``. Cheaper than reverse mode for a few variables (no adjoint
    sweep, no checkpointed recomputation; a smaller program to compile)."""
    from jax.flatten_util import ravel_pytree

    def vg(x):
        flat, unravel = ravel_pytree(x)
        basis = jnp.eye(flat.size, dtype=flat.dtype)
        values, tangents = jax.vmap(lambda t: jax.jvp(lambda y: f(unravel(y)), (flat,), (t,)))(basis)
        return values[0], unravel(tangents)

    return vg


def _value_and_grad(f, mode):
    if mode not in ("reverse", "forward"):
        raise ValueError(f"mode = {mode!r}: choose 'reverse' (any number of variables) or 'forward' "
                         f"(few variables)")
    return jax.value_and_grad(f) if mode == "reverse" else forward_value_and_grad(f)


def value_and_grad(scene: Scene, objective: Callable, paths, mode: str = "reverse") -> Callable:
    """A jit-compiled ``x -> (objective value, gradient)`` for the numeric inputs ``paths``.

    Args:
        scene: the scene.
        objective: ``objective(results) -> scalar`` of a :class:`~beamjax.results.Results`.
        paths: key paths of the design variables, e.g. ``["laminates.skin.angles"]``.
        mode: "reverse" (``jax.value_and_grad``: one adjoint solve per stored state, whatever the
            number of variables) or "forward" (:func:`forward_value_and_grad`: one tangent solve
            per variable; cheaper for a few variables).

    Returns:
        ``fn(x)`` with ``x`` a dict ``path -> array`` (shapes as ``scene.get(path)``), giving
        ``(value, grads)`` with ``grads`` a dict of the same structure.
    """
    paths = list(paths)
    for p in paths:
        scene.get(p)  # a clear SceneError for an unknown path
    return solver_jit(_value_and_grad(_objective_fn(scene, objective, lambda x: {p: x[p] for p in paths}), mode),
                      jax.jit)


class OptimizeResult(eqx.Module):
    """Outcome of :func:`optimize`.

    Attributes:
        scene: the scene with the optimised values set (``scene.to_toml()`` writes it out).
        x: path -> optimised value (numpy).
        history: (iterations + 1,) objective per iterate, the start first.
        grad_norm: (iterations + 1,) norm of the projected gradient per iterate.
        x_history: path -> (iterations + 1, ...) the iterates.
        converged: whether a convergence test was met (else ``max_steps`` ran out).
        message: how it stopped.
        seconds: wall time (compilation included).
    """

    scene: Scene
    x: dict
    history: np.ndarray
    grad_norm: np.ndarray
    x_history: dict
    converged: bool = eqx.field(static=True)
    message: str = eqx.field(static=True)
    seconds: float = eqx.field(static=True)


def _bounds(x0, variables):
    """name -> (lower, upper) float arrays of the variable's shape (±inf where unbounded)."""
    out = {}
    for path, b in variables.items():
        shape = jnp.shape(x0[path])
        lo, hi = (-np.inf, np.inf) if b is None else b
        lo = np.broadcast_to(np.asarray(-np.inf if lo is None else lo, float), shape)
        hi = np.broadcast_to(np.asarray(np.inf if hi is None else hi, float), shape)
        if np.any(lo >= hi):
            raise ValueError(f"variables[{path!r}]: bounds need lower < upper, got ({b[0]}, {b[1]})")
        out[path] = (jnp.asarray(lo), jnp.asarray(hi))
    return out


def default_optimizer() -> optax.GradientTransformationExtraArgs:
    """L-BFGS with an Armijo backtracking line search (``optax.lbfgs`` with
    ``scale_by_backtracking_linesearch``): its trials need objective values only, so one
    optimisation step compiles one gradient and one forward solve (the zoom line search, optax's
    default, compiles a second gradient); the gradient at the accepted point is computed once."""
    return optax.lbfgs(linesearch=optax.scale_by_backtracking_linesearch(max_backtracking_steps=20))


def optimize(scene: Scene, objective: Callable, variables: Mapping[str, Optional[tuple]],
             optimizer: Optional[optax.GradientTransformation] = None, max_steps: int = 100,
             rtol: float = 1e-10, gtol: float = 1e-8, callback: Optional[Callable] = None,
             design: Optional[Callable] = None, start: Optional[Mapping] = None,
             mode: str = "reverse") -> OptimizeResult:
    """Minimise ``objective(solve(scene with x))`` over the design variables ``x``.

    Args:
        scene: the starting design (the variables' current values are the start).
        objective: ``objective(results) -> scalar`` to minimise (negate it to maximise).
        variables: ``path -> (lower, upper)`` bounds (``None`` for a side, or for the whole entry,
            means unbounded), e.g. ``{"laminates.skin.angles": (-90, 90)}``.
        optimizer: an optax optimiser; default :func:`default_optimizer` (L-BFGS, backtracking
            line search). Optimisers whose ``update`` takes ``value``, ``grad`` and ``value_fn``
            (L-BFGS) get them.
        max_steps: iteration limit.
        rtol: stop when the objective changes by less than ``rtol · (|f| + eps)`` in two
            consecutive iterations.
        gtol: stop when the norm of the projected gradient (zero components where a bound is active
            and the gradient pushes outward) falls below ``gtol · (|f| + eps)``.
        callback: optional ``callback(k, value, x)`` after every iterate.
        design: optional map from the variables to scene inputs, ``design(x) -> {path: value}``,
            for variables that are not scene inputs themselves (e.g. one angle θ setting the
            lay-ups of several walls, [θ]*4 on two and [−θ]*4 on the others). The variable names
            are then free, and ``start`` gives their initial values.
        start: name -> initial value (default: ``scene.get(name)``, for names that are key paths).
        mode: gradients by "reverse" (default) or "forward" mode (see :func:`value_and_grad`).

    Returns:
        :class:`OptimizeResult` (its ``scene`` has ``design(x)`` set).
    """
    t0 = time.perf_counter()
    paths = list(variables)
    if not paths:
        raise ValueError("variables: name at least one numeric key path to optimise, e.g. "
                         "{'laminates.skin.angles': (-90, 90)}")
    start = {} if start is None else dict(start)
    x0 = {}
    for p in paths:
        if p in start:
            x0[p] = jnp.asarray(start[p], jnp.asarray(1.0).dtype)
        elif design is None:
            x0[p] = jnp.asarray(scene.get(p))
        else:
            raise ValueError(f"start: no initial value for the design variable {p!r} (with a design "
                             f"map, give start={{{p!r}: value}})")
    bounds = _bounds(x0, variables)
    opt = default_optimizer() if optimizer is None else optimizer
    to_scene = (lambda x: x) if design is None else design

    f = _objective_fn(scene, objective, to_scene)
    vg = _value_and_grad(f, mode)
    extra_args = isinstance(opt, optax.GradientTransformationExtraArgs)  # L-BFGS's line search needs them

    def project(x):
        return {p: jnp.clip(x[p], *bounds[p]) for p in paths}

    def projected_grad_norm(x, g):
        parts = []
        for p in paths:
            lo, hi = bounds[p]
            free = ~(((x[p] <= lo) & (g[p] > 0)) | ((x[p] >= hi) & (g[p] < 0)))
            parts.append(jnp.where(free, g[p], 0.0).ravel())
        return jnp.linalg.norm(jnp.concatenate(parts))

    def evaluate(x, state, reuse):
        """(value, grad) at x: the line search's own values at the accepted point when it left
        them in ``state`` and the projection did not move that point, else a fresh evaluation."""
        if not extra_args:
            return vg(x)
        try:
            stored = (optax.tree_utils.tree_get(state, "value"), optax.tree_utils.tree_get(state, "grad"))
        except (KeyError, ValueError):
            stored = (None, None)
        if stored[0] is None or stored[1] is None:  # no line search in this optimiser
            return vg(x)
        return jax.lax.cond(reuse, lambda: stored, lambda: vg(x))

    @functools.partial(solver_jit, jit=jax.jit)
    def step(x, state, reuse):
        value, grad = evaluate(x, state, reuse)
        gnorm = projected_grad_norm(x, grad)
        if extra_args:
            updates, state = opt.update(grad, state, x, value=value, grad=grad, value_fn=f)
        else:
            updates, state = opt.update(grad, state, x)
        trial = optax.apply_updates(x, updates)
        x_new = project(trial)
        moved = jnp.any(jnp.stack([jnp.any(x_new[p] != trial[p]) for p in paths]))
        return value, gnorm, x_new, state, ~moved

    x = project(x0)
    state = opt.init(x)
    reuse = jnp.asarray(False)
    hist, gn, xs = [], [], []
    quiet = 0
    converged, message = False, f"stopped after max_steps = {max_steps} iterations"
    eps = np.finfo(np.float64).eps
    for k in range(max_steps + 1):
        value, gnorm, x_new, state_new, reuse = step(x, state, reuse)
        hist.append(float(value)), gn.append(float(gnorm)), xs.append(jax.tree_util.tree_map(np.asarray, x))
        if callback is not None:
            callback(k, hist[-1], xs[-1])
        if not np.isfinite(hist[-1]):
            message = f"the objective is not finite at iterate {k}: {hist[-1]}"
            break
        if gn[-1] <= gtol * (abs(hist[-1]) + eps):
            converged, message = True, f"projected gradient below gtol after {k} iterations"
            break
        small = k and abs(hist[-1] - hist[-2]) <= rtol * (abs(hist[-1]) + eps)
        quiet = quiet + 1 if small else 0
        if quiet >= 2:  # two in a row: a first, badly scaled quasi-Newton step is not convergence
            converged, message = True, f"objective change below rtol in two iterations, after {k}"
            break
        if k == max_steps:
            break
        x, state = x_new, state_new
    best = {p: np.asarray(x[p]) for p in paths}
    final = set_many(scene, {p: np.asarray(v) for p, v in to_scene({p: jnp.asarray(v) for p, v in best.items()}).items()})
    return OptimizeResult(scene=final, x=best, history=np.asarray(hist), grad_norm=np.asarray(gn),
                          x_history={p: np.stack([xi[p] for xi in xs]) for p in paths}, converged=converged,
                          message=f"{message}; objective {hist[0]:.6g} -> {hist[-1]:.6g}",
                          seconds=time.perf_counter() - t0)


# ----------------------------------------------------------------------------------------------
# sweeps
# ----------------------------------------------------------------------------------------------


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
            raise SceneError(f"{path}: sweep values need shape (n_designs,{''.join(f' {s},' for s in shape)}) "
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
    index = np.stack(np.meshgrid(*[np.arange(len(a)) for a in arrays], indexing="ij"), -1).reshape(-1, len(paths))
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
    """

    def __init__(self, scene: Scene, paths, batch_size: Optional[int] = None, devices=None):
        self.scene, self.paths = scene, list(paths)
        for p in self.paths:
            scene.get(p)
        if batch_size is not None and (int(batch_size) != batch_size or batch_size < 1):
            raise ValueError(f"batch_size = {batch_size!r}: need an integer >= 1")
        self.batch_size = batch_size
        self.devices = list(jax.devices() if devices is None else devices)
        mesh = jax.sharding.Mesh(np.asarray(self.devices), ("design",))
        self.sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("design"))

        def one(v):
            return solve(set_many(scene, v), throw=False).data

        # shard_map, not a sharded vmap: each device iterates its own designs' Newton loops to
        # their own end (a vmapped while loop sharded by the partitioner runs until every design
        # of the whole batch has converged, with an all-reduce of its predicate per iteration)
        spec = jax.sharding.PartitionSpec("design")
        self._batched = solver_jit(jax.shard_map(jax.vmap(one), mesh=mesh, in_specs=spec, out_specs=spec,
                                                 check_vma=False),
                                   jax.jit, in_shardings=self.sharding, out_shardings=self.sharding)

    def __call__(self, values: Mapping[str, np.ndarray]) -> SweepResult:
        t0 = time.perf_counter()
        if set(values) != set(self.paths):
            raise ValueError(f"values: this sweeper sweeps {self.paths}; got {list(values)}")
        vals, n = _design_values(self.scene, values)
        n_dev = len(self.devices)
        bs = n_dev * math.ceil(min(self.batch_size or n, n) / n_dev)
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


def sweep(scene: Scene, values: Mapping[str, np.ndarray], batch_size: Optional[int] = None,
          devices=None) -> SweepResult:
    """Solve ``scene`` for many designs at once: ``jax.vmap`` over the designs, the batch sharded
    over ``devices`` (default: every device, of every process after ``jax.distributed``).

    Args:
        scene: the scene; every design is ``scene`` with ``values[path][i]`` set for every path.
        values: path -> (B, ...) the designs (see :func:`grid` for outer products).
        batch_size, devices: see :class:`Sweeper` (which compiles once for repeated sweeps).

    Returns:
        :class:`SweepResult` (numpy arrays). A design whose solve fails keeps its partial results
        with ``solver/converged`` False; it never stops the sweep.
    """
    if not values:
        _design_values(scene, values)  # raises the error that names `values`
    return Sweeper(scene, list(values), batch_size, devices)(values)
