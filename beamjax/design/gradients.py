"""Gradients of results with respect to scene inputs.

``beamjax.solve(scene.set(path, x))`` is a JAX function of ``x``: a traced solve, differentiated
implicitly (one banded solve with the converged tangent per stored step; see
:func:`beamjax.solve`). :func:`value_and_grad` is ``jax.value_and_grad`` (or forward mode) of
``objective(solve(scene with x))``, compiled once.
"""

from __future__ import annotations

from typing import Callable, Mapping

import jax
import jax.numpy as jnp

from .._config import solver_jit
from ..api import solve
from ..scene import Scene

__all__ = ["set_many", "value_and_grad", "forward_value_and_grad", "objective_function", "converged",
           "scalar_objective", "gradient_transform"]


def set_many(scene: Scene, values: Mapping[str, jax.Array]) -> Scene:
    """``scene`` with every ``path -> value`` of ``values`` set (see :meth:`Scene.set`)."""
    for path, value in values.items():
        scene = scene.set(path, value)
    return scene


def converged(results) -> jax.Array:
    """() bool: every stored step of a traced solve converged (and a modal solve's frequencies
    are finite)."""
    data = results.data
    ok = jnp.all(data["solver/converged"]) if "solver/converged" in data else jnp.asarray(True)
    if "modal/frequencies" in results.data:
        ok = ok & jnp.all(jnp.isfinite(results.data["modal/frequencies"]))
    return ok


def objective_function(scene: Scene, objective: Callable, to_scene: Callable = lambda x: x) -> Callable:
    """``x -> objective(solve(scene with to_scene(x) set))``, checked to be a scalar; a solve that
    fails raises at run time (``throw=True``).

    Args:
        scene: the scene.
        objective: ``objective(results) -> scalar``.
        to_scene: map from the variables ``x`` to ``{path: value}`` of scene inputs.
    """
    def f(x):
        return scalar_objective(objective, solve(set_many(scene, to_scene(x))))

    return f


def scalar_objective(objective: Callable, results) -> jax.Array:
    """``objective(results)`` as a JAX scalar; a clear error for any other shape."""
    out = jnp.asarray(objective(results))
    if out.shape != ():
        raise ValueError(f"objective: must return a scalar, got an array of shape {out.shape}")
    return out


def forward_value_and_grad(f: Callable, has_aux: bool = False) -> Callable:
    """``(x, *args) -> (f(x, *args), ∇_x f)`` by forward mode: one ``jvp`` per scalar design
    variable (vmapped over the basis), for pytrees ``x``; with ``has_aux``, f returns
    ``(value, aux)`` and the result is ``((value, aux), ∇_x value)`` (as ``jax.value_and_grad``).
    Cheaper than reverse mode for a few variables (no adjoint sweep, no checkpointed
    recomputation; a smaller program to compile)."""
    from jax.flatten_util import ravel_pytree

    def vg(x, *args):
        flat, unravel = ravel_pytree(x)
        basis = jnp.eye(flat.size, dtype=flat.dtype)
        out, tangents = jax.vmap(lambda t: jax.jvp(lambda y: f(unravel(y), *args), (flat,), (t,)))(basis)
        first = jax.tree_util.tree_map(lambda a: a[0], out)
        return first, unravel(tangents[0] if has_aux else tangents)

    return vg


def gradient_transform(f: Callable, mode: str, has_aux: bool = False) -> Callable:
    """``(x, *args) -> (f(x, *args), ∇_x f)`` by ``mode`` = "reverse" (``jax.value_and_grad``) or
    "forward" (:func:`forward_value_and_grad`); ``has_aux`` as in ``jax.value_and_grad``."""
    if mode not in ("reverse", "forward"):
        raise ValueError(f"mode = {mode!r}: choose 'reverse' (any number of variables) or 'forward' "
                         f"(few variables)")
    if mode == "reverse":
        return jax.value_and_grad(f, has_aux=has_aux)
    return forward_value_and_grad(f, has_aux=has_aux)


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
    f = objective_function(scene, objective, lambda x: {p: x[p] for p in paths})
    return solver_jit(gradient_transform(f, mode), jax.jit)
