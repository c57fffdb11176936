"""Nonlinear statics: load stepping with Newton–Raphson and step cutting (FORMULATION §4–6).

The load factor t goes from 0 to 1 in ``steps`` equal steps. Each load step is one call of a
jit-compiled function (`load_step`) that sets the supported DOFs, runs the Newton core and rescales
the rotation vectors (F36); the step function compiles once per model structure and is reused for
every step, every cut step and every later solve of a model of the same structure.

When a step fails (no convergence in ``max_iterations``, or a non-finite residual), the increment is
halved and retried, up to ``max_cuts`` consecutive times; after a successful cut step the solver
works its way back to the scheduled load factors. A step that still fails stops the solve: the
`StaticSolution` keeps every converged step, ``status="failed"`` and a message that names the load
step and the residual history.
"""

from __future__ import annotations

from typing import Callable, Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._config import solver_jit
from ..rotation import rescale
from .newton import STATUS_MESSAGES, ROUNDOFF, implicit_root, newton_solve, stop_gradient

__all__ = ["StaticSettings", "StaticSolution", "StaticPath", "constrained_system", "load_step", "solve_static",
           "static_path"]


class StaticSettings(eqx.Module):
    """Settings of a static solve (SCENES.md [analysis]).

    Attributes:
        steps: number of equal load steps from load factor 0 to 1 (>= 1).
        tolerance: Newton target of ‖r‖ / (‖f_ext‖ + ‖reactions‖).
        max_iterations: Newton iterations per step before the step is cut.
        max_cuts: consecutive halvings of a failing step before the solve stops.
        line_search: halvings of a Newton step that neither lowers the residual nor Crisfield's
            slope (default 0: full Newton steps, robustness from step cutting; a residual-based
            line search slows the roll-up of slender beams, whose first iterate carries a large
            spurious axial force that full steps remove in one or two iterations).
    """

    steps: int = eqx.field(static=True, default=10)
    tolerance: float = eqx.field(static=True, default=1e-10, converter=float)
    max_iterations: int = eqx.field(static=True, default=25)
    max_cuts: int = eqx.field(static=True, default=6)
    line_search: int = eqx.field(static=True, default=0)

    def __check_init__(self):
        for name, lo in (("steps", 1), ("max_iterations", 1), ("max_cuts", 0), ("line_search", 0)):
            v = getattr(self, name)
            if int(v) != v or v < lo:
                raise ValueError(f"analysis.{name} = {v!r} is invalid: need an integer >= {lo}")
        if not (0 < self.tolerance < 1):
            raise ValueError(f"analysis.tolerance = {self.tolerance!r} is invalid: need 0 < tolerance < 1")


class StaticSolution(eqx.Module):
    """The converged load steps of a static solve.

    Attributes:
        load_factors: (T,) load factors; the first entry is the reference state (0).
        q: (T, n_nodes, 6) states [u, θ] per node.
        iterations: (T,) Newton iterations of each step (0 for the reference state).
        residual: (T,) achieved relative residual of each step.
        joint_forces: per joint, (T, n_c) constraint forces kλ (scene order; empty without joints).
        status: "success" | "failed".
        message: summary (the failed step and its residual history on failure; notes on steps
            accepted at the round-off floor).
    """

    load_factors: np.ndarray
    q: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    joint_forces: tuple
    status: str = eqx.field(static=True)
    message: str = eqx.field(static=True)


def _reference_norm(model, r, f_ext, f_ine=None):
    """‖f_ext‖ + ‖reactions‖ (+ ‖f_ine‖) over the nodes, with an absolute floor (eps · max|𝔻|).

    ``r`` (n_blocks, 6) is the unsupported residual, whose supported rows are the reactions;
    ``f_ext``, ``f_ine`` (n, 6) the external and inertia forces assembled in it."""
    fixed = model.fixed
    r_nodes, _ = model.split(r)
    ext = jnp.linalg.norm(jnp.where(fixed, 0.0, f_ext))
    reac = jnp.linalg.norm(jnp.where(fixed, r_nodes, 0.0))
    ine = 0.0 if f_ine is None else jnp.linalg.norm(f_ine)
    floor = jnp.finfo(r.dtype).eps * jnp.max(jnp.abs(model.D))
    return jnp.maximum(ext + reac + ine, floor)


def constrained_system(model, z, t, k, p, target, length, *, ramp=True, inertia=None, full=True, matrix=True):
    """The Newton function of statics and of one generalized-α step.

    Returns (r, band, ref, scale): the residual and its iteration matrix with the supports
    applied (band None when ``matrix`` is False: the residual alone), the reference norm ref, and
    the row weights of the *measured* residual, ``scale`` (n_blocks,): 1 on node rows, ref / (k ·
    length) on joint rows, so that one relative residual ‖r · scale‖ / ref measures both the
    force balance (‖R‖ / ref) and the constraint violation (‖Φ‖ / length). The weights are a
    measure only: the linear solves use r and band as they are (whose joint rows kΦ, kB are
    scaled like the node rows by k), so factors of an earlier iterate stay valid for a modified
    Newton step however ref changes."""
    r, band, f_ext, f_ine = model.system(z, t, k, p, ramp=ramp, inertia=inertia, full=full, matrix=matrix,
                                         parts=True)
    # a measure and a row weighting, not part of the equations (the root does not depend on them):
    # no derivative (the norm of a zero reaction vector would give 0/0 in implicit derivatives)
    ref = jax.lax.stop_gradient(_reference_norm(model, r, f_ext, f_ine))
    r, band = model.apply_supports(r, band, z, target)
    if model.n_joints:
        scale = jnp.where(jnp.asarray(model.block_is_joint), ref / (k * length), 1.0)
    else:
        scale = jnp.ones(model.n_blocks, r.dtype)
    return r, band, ref, scale


def model_length(model):
    """A length scale of the model: its largest reference coordinate plus its longest element."""
    return jnp.max(jnp.abs(model.X)) + jnp.max(model.element_lengths())


@eqx.filter_jit
def _stiffness_scale(model):
    return model.translational_stiffness_scale()


def _static_system(z, args, target=None, length=None, matrix=True):
    """The static Newton function of ``z`` at load factor ``t``: ``args = (model, t, k)``.
    ``target`` and ``length`` (functions of ``args``) may be passed precomputed, so that a Newton
    loop does not recompute them every iteration."""
    model, t, k = args
    target = model.support_target(t) if target is None else target
    length = model_length(model) if length is None else length
    return constrained_system(model, z, t, k, k, target, length, matrix=matrix)


def _load_step(model, z, t, k, settings: StaticSettings):
    target = model.support_target(t)
    z = jnp.where(model.block_fixed, target, z)
    length = model_length(model)
    res = newton_solve(
        lambda zz, matrix: _static_system(zz, (model, t, k), target, length, matrix),
        z,
        bandwidth=model.w,
        tolerance=settings.tolerance,
        max_iterations=settings.max_iterations,
        line_search=settings.line_search,
        state_scale=length,
    )
    q, lam = model.split(res.q)
    q = q.at[:, 3:].set(jax.vmap(rescale)(q[:, 3:]))
    return eqx.tree_at(lambda r: r.q, res, model.merge(q, lam))


@solver_jit
def load_step(model, z, t, k, settings: StaticSettings):
    """One static load step to load factor ``t`` from the converged state ``z`` (n_blocks, 6).

    ``k`` is the augmented-Lagrangian scaling (k = p, FORMULATION §8). Returns a `NewtonResult`
    whose ``q`` (the block state z) has its rotation vectors rescaled to |θ| ≤ π (F36).
    """
    return _load_step(model, z, t, k, settings)


def _predict(z, z_old, dt, dt_old):
    """Secant predictor: extrapolate the last converged increment to the next load factor
    (z + (z − z_old) dt/dt_old), unless a rotation vector was rescaled in the last step (its
    increment then jumps by 2π) or there is no previous step. Cuts the Newton iterations of a
    smooth path (e.g. the roll-up) several-fold; the converged state does not depend on it."""
    if z_old is None:
        return z
    dz = np.asarray(z) - np.asarray(z_old)
    if np.any(np.abs(dz) > 3.0):  # a 2π jump of a rescaled rotation vector
        return z
    return z + jnp.asarray(dz * (dt / dt_old), z.dtype)


def solve_static(model, settings: StaticSettings = StaticSettings(), on_step: Optional[Callable] = None):
    """Solve the static equilibrium of ``model`` for load factors 0 → 1.

    Args:
        model: a `beamjax.model.Model`.
        settings: `StaticSettings`.
        on_step: optional ``on_step(k, load_factor, q, iterations, residual)`` called (in Python)
            after each converged step, k = 1, 2, ...; used to stream results to a file.

    Returns:
        `StaticSolution` (status "failed" with the converged steps kept if a step fails after
        ``max_cuts`` step cuts).
    """
    dtype = model.X.dtype
    z = model.merge(jnp.zeros((model.n_nodes, 6), dtype))
    k = _stiffness_scale(model) if model.n_joints else jnp.asarray(1.0, dtype)
    ts, qs, its, res, lams = [0.0], [np.zeros((model.n_nodes, 6))], [0], [0.0], [np.zeros((model.n_joints, 6))]
    targets = [k / settings.steps for k in range(1, settings.steps + 1)]
    t_done, cuts, n_roundoff = 0.0, 0, 0
    z_old, dt_old = None, None
    status, message = "success", ""
    target_i = 0
    dt = targets[0]
    while target_i < len(targets):
        t_goal = min(t_done + dt, targets[target_i])
        result = load_step(model, _predict(z, z_old, t_goal - t_done, dt_old), jnp.asarray(t_goal, dtype), k, settings)
        code = int(result.status)
        if code <= ROUNDOFF:
            z_old, dt_old = z, t_goal - t_done
            z = result.q
            t_done = t_goal
            n_roundoff += code == ROUNDOFF
            q_new, lam_new = model.split(z)
            ts.append(t_done)
            qs.append(np.asarray(q_new))
            lams.append(np.asarray(lam_new))
            its.append(int(result.iterations))
            res.append(float(result.residual))
            if on_step is not None:
                on_step(len(ts) - 1, t_done, qs[-1], its[-1], res[-1])
            if np.isclose(t_done, targets[target_i], rtol=0, atol=1e-14):
                target_i += 1
                cuts = max(cuts - 1, 0)
            dt = (1.0 / settings.steps) / 2**cuts
            continue
        cuts += 1
        if cuts > settings.max_cuts:
            hist = np.asarray(result.history)
            hist = hist[np.isfinite(hist)] if np.any(np.isfinite(hist)) else hist
            status = "failed"
            message = (
                f"load step {target_i + 1} of {settings.steps} failed at load factor {t_goal:.6g} "
                f"(last converged load factor {t_done:.6g}) after {settings.max_cuts} step cuts: "
                f"{STATUS_MESSAGES[code]}; residual history of the last try: "
                + ", ".join(f"{h:.3e}" for h in hist)
                + ". Try more load steps, a larger max_iterations, or check supports and loads."
            )
            break
        dt = dt / 2
    if status == "success":
        message = f"converged in {len(ts) - 1} load steps, {int(np.sum(its))} Newton iterations"
        if n_roundoff:
            message += f"; {n_roundoff} step(s) accepted at the round-off floor"
    return StaticSolution(
        load_factors=np.asarray(ts),
        q=np.stack(qs),
        iterations=np.asarray(its, np.int32),
        residual=np.asarray(res),
        joint_forces=tuple(np.stack([np.asarray(k) * l[j, : jt.n_constraints] for l in lams])
                           for j, jt in enumerate(model.joints)),
        status=status,
        message=message,
    )


# ----------------------------------------------------------------------------------------------
# the traced solve: jit, vmap and differentiation
# ----------------------------------------------------------------------------------------------


class StaticPath(eqx.Module):
    """The scheduled load steps of `static_path` (arrays; differentiable).

    Attributes:
        load_factors: (steps + 1,) 0, 1/steps, ..., 1.
        z: (steps + 1, n_blocks, 6) converged block states [q; λ] (steps after a failure repeat the
            last converged state).
        iterations: (steps + 1,) int32 Newton iterations per scheduled step (cut sub-steps summed).
        residual: (steps + 1,) achieved relative residuals.
        converged: (steps + 1,) bool, the scheduled steps that converged.
        k: the augmented-Lagrangian scaling used (joint forces are k λ).
        failed_at: load factor where the solve stopped (``inf`` when every step converged).
        history: (max_iterations + 1,) relative residuals of the last failed try (NaN if none).
    """

    load_factors: jax.Array
    z: jax.Array
    iterations: jax.Array
    residual: jax.Array
    converged: jax.Array
    k: jax.Array
    failed_at: jax.Array
    history: jax.Array


def static_path(model, settings: StaticSettings = StaticSettings()) -> StaticPath:
    """Nonlinear statics as one traced program: ``jit``, ``vmap`` and ``jax.grad``/``jvp`` work.

    The same algorithm as `solve_static` — equal load steps, secant predictor, step halving on a
    failed Newton solve (at most ``max_cuts`` consecutive halvings), rescaled rotation vectors —
    as a ``lax.while_loop`` over tries, storing the ``steps`` scheduled load factors (cut
    sub-steps are not stored). A failure is data (``converged``, ``failed_at``), never an
    exception inside jit.

    Derivatives: each stored state is a root of the static residual at its load factor, so it is
    differentiated by the implicit function theorem (`implicit_root`): one banded solve with the
    tangent at that state per stored step, reverse mode one transposed solve; the load path and the
    Newton iterations are never differentiated. (Elastic statics has no history: the state at load
    factor t depends only on the inputs and t.)

    Args:
        model: a `beamjax.model.Model` (its float leaves may be tracers).
        settings: `StaticSettings`.

    Returns:
        `StaticPath`.
    """
    dtype = model.X.dtype
    n_steps = settings.steps
    model_c = stop_gradient(model)
    k = stop_gradient(model_c.translational_stiffness_scale()) if model.n_joints \
        else jnp.asarray(1.0, dtype)
    z0 = model.merge(jnp.zeros((model.n_nodes, 6), dtype))
    step0 = jnp.asarray(1.0 / n_steps, dtype)
    hist0 = jnp.full((settings.max_iterations + 1,), jnp.nan, dtype)
    init = {
        "i": jnp.int32(0), "t": jnp.zeros((), dtype), "z": z0, "dz": jnp.zeros_like(z0),
        "dt_old": jnp.zeros((), dtype), "cuts": jnp.int32(0), "failed": jnp.zeros((), bool),
        "Z": jnp.broadcast_to(z0, (n_steps + 1,) + z0.shape), "its": jnp.zeros(n_steps + 1, jnp.int32),
        "res": jnp.zeros(n_steps + 1, dtype), "its_acc": jnp.int32(0), "history": hist0,
    }

    def cond(s):
        return (s["i"] < n_steps) & ~s["failed"]

    def body(s):
        goal = (s["i"] + 1).astype(dtype) / n_steps
        dt = step0 / 2.0 ** s["cuts"].astype(dtype)
        t_goal = jnp.minimum(s["t"] + dt, goal)
        # secant predictor, unless a rotation vector jumped by 2π in the last step (see _predict)
        use = (s["dt_old"] > 0) & ~jnp.any(jnp.abs(s["dz"]) > 3.0)
        ratio = jnp.where(use, (t_goal - s["t"]) / jnp.where(use, s["dt_old"], 1.0), 0.0)
        r = _load_step(model_c, s["z"] + ratio * s["dz"], t_goal, k, settings)
        good = r.status <= ROUNDOFF
        reached = good & (jnp.abs(t_goal - goal) <= 1e-14)
        i_rec = s["i"] + 1
        new = dict(s)
        new["z"] = jnp.where(good, r.q, s["z"])
        new["dz"] = jnp.where(good, r.q - s["z"], s["dz"])
        new["dt_old"] = jnp.where(good, t_goal - s["t"], s["dt_old"])
        new["t"] = jnp.where(good, t_goal, s["t"])
        its_acc = s["its_acc"] + r.iterations
        new["its_acc"] = jnp.where(reached, 0, its_acc)
        new["Z"] = jnp.where(reached, s["Z"].at[i_rec].set(r.q), s["Z"])
        new["its"] = jnp.where(reached, s["its"].at[i_rec].set(its_acc), s["its"])
        new["res"] = jnp.where(reached, s["res"].at[i_rec].set(r.residual), s["res"])
        new["i"] = jnp.where(reached, i_rec, s["i"])
        cuts = jnp.where(good, jnp.where(reached, jnp.maximum(s["cuts"] - 1, 0), s["cuts"]), s["cuts"] + 1)
        new["cuts"] = cuts
        new["failed"] = cuts > settings.max_cuts
        new["history"] = jnp.where(good, s["history"], r.history)
        return new

    s = jax.lax.while_loop(cond, body, init)
    index = jnp.arange(n_steps + 1)
    converged = index <= s["i"]
    Z = jnp.where(converged[:, None, None], s["Z"], s["Z"][s["i"]])
    lf = index.astype(dtype) / n_steps
    # implicit derivatives of every stored state (the reference state z = 0 is exact)
    t_state = jnp.where(converged, lf, lf[s["i"]])
    Z = jax.vmap(lambda z, t: implicit_root(_static_system, z, (model, t, k)))(Z, t_state)
    failed_at = jnp.where(s["failed"], s["t"], jnp.inf)
    return StaticPath(load_factors=lf, z=Z, iterations=s["its"], residual=s["res"], converged=converged,
                      k=k, failed_at=failed_at, history=s["history"])
