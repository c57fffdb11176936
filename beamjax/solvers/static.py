"""Nonlinear statics: load stepping with Newton–Raphson and step cutting (docs/formulation.md §4–6).

The load factor t goes from 0 to 1 in ``steps`` equal steps. One algorithm, traced: `_advance`
takes the solve from one scheduled load factor to the next as a ``lax.while_loop`` over tries —
each try a secant predictor and one Newton solve (`load_step`: supported DOFs set, the Newton core,
rotation vectors rescaled, F36). When a try fails (no convergence in ``max_iterations``, or a
non-finite residual), the increment is halved and retried, up to ``max_cuts`` consecutive times;
after a successful cut step the solver works its way back to the scheduled load factors. A step
that still fails stops the solve.

Both drivers run the same ``lax.scan`` of `_advance` over scheduled steps (`_scheduled_steps`):

* `static_path`: the scan over all the scheduled steps, one traced program (``jit``, ``vmap``,
  ``jax.grad``; the stored states differentiated implicitly);
* `solve_static`: a host loop over *chunks* of ``settings.chunk`` scheduled steps (`run_chunk`,
  one compiled program; the last, partial chunk computes only its remaining steps), for progress
  and streaming (``on_step``) between chunks. The load path of a scene with no more steps than a
  chunk is one call of one program. It returns a `StaticSolution` with every converged step, and
  on failure ``status="failed"`` and a message that names the load step and the residual history.

`run_chunk` compiles once per model structure and settings and is reused for every chunk and
every later solve of a model of the same structure.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Callable, Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._config import solver_jit
from ..model import constrained_system, model_length
from ..rotation import rescale
from .newton import implicit_root, newton_solve, stop_gradient
from .status import RESULTS, ROUNDOFF, SUCCESS, SolverResult, code, from_code
from .status import message as status_message

__all__ = ["ADJOINTS", "PathState", "StaticSettings", "StaticSolution", "StaticPath",
           "failure_message", "initial_path_state", "load_step", "run_chunk", "solve_static",
           "static_path", "stiffness_scale"]

ADJOINTS = ("implicit", None)
# a load factor within this many ulps of a scheduled one has reached it
_REACH_ULPS = 64


class StaticSettings(eqx.Module):
    """Settings of a static solve (docs/scenes.md, [analysis]).

    Attributes:
        steps: number of equal load steps from load factor 0 to 1 (>= 1).
        tolerance: Newton target of ‖r‖ / (‖f_ext‖ + ‖reactions‖).
        max_iterations: Newton iterations per step before the step is cut.
        max_cuts: consecutive halvings of a failing step before the solve stops.
        line_search: halvings of a Newton step that neither lowers the residual nor Crisfield's
            slope (default 0: full Newton steps, robustness from step cutting; a residual-based
            line search slows the roll-up of slender beams, whose first iterate carries a large
            spurious axial force that full steps remove in one or two iterations).
        chunk: scheduled steps per compiled chunk of `solve_static` (progress and streaming
            between chunks; at most ``steps`` are run per call).
    """

    steps: int = eqx.field(static=True, default=10)
    tolerance: float = eqx.field(static=True, default=1e-10, converter=float)
    max_iterations: int = eqx.field(static=True, default=25)
    max_cuts: int = eqx.field(static=True, default=6)
    line_search: int = eqx.field(static=True, default=0)
    chunk: int = eqx.field(static=True, default=64)

    def __check_init__(self):
        for name, lo in (("steps", 1), ("max_iterations", 1), ("max_cuts", 0), ("line_search", 0),
                         ("chunk", 1)):
            v = getattr(self, name)
            if int(v) != v or v < lo:
                raise ValueError(f"analysis.{name} = {v!r} is invalid: need an integer >= {lo}")
        if not (0 < self.tolerance < 1):
            raise ValueError(f"analysis.tolerance = {self.tolerance!r} is invalid: need 0 < tolerance < 1")


class StaticSolution(eqx.Module):
    """The converged load steps of an eager static solve (`solve_static`; host arrays).

    Attributes:
        load_factors: (T,) load factors; the first entry is the reference state (0).
        q: (T, n_nodes, 6) states [u, θ] per node.
        iterations: (T,) Newton iterations of each step, summed over its cut sub-steps (0 for the
            reference state).
        factorizations: (T,) iteration matrices factored in each step.
        residual: (T,) achieved relative residual of each step.
        joint_forces: per joint, (T, n_c) constraint forces kλ (scene order; empty without joints).
        k: the augmented-Lagrangian scaling used (joint forces are k λ).
        status: "success" | "failed" (the status of a results file, `beamjax.results.Results`).
        message: summary (the failed step and its residual history on failure; notes on steps
            accepted at the round-off floor).
    """

    load_factors: np.ndarray
    q: np.ndarray
    iterations: np.ndarray
    factorizations: np.ndarray
    residual: np.ndarray
    joint_forces: tuple
    k: np.ndarray
    status: str = eqx.field(static=True)
    message: str = eqx.field(static=True)

    @property
    def converged(self) -> bool:
        return self.status == "success"


@functools.partial(solver_jit, export=True)
def _joint_scaling(model):
    return jax.lax.stop_gradient(model.translational_stiffness_scale())


def stiffness_scale(model):
    """The augmented-Lagrangian scaling k = p of the static solve (docs/formulation.md §8): the model's
    translational stiffness scale with joints (compiled), 1 without."""
    if not model.n_joints:
        return jnp.asarray(1.0, model.X.dtype)
    return _joint_scaling(model)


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

    ``k`` is the augmented-Lagrangian scaling (k = p, docs/formulation.md §8). Returns a `NewtonResult`
    whose ``q`` (the block state z) has its rotation vectors rescaled to |θ| ≤ π (F36).
    """
    return _load_step(model, z, t, k, settings)


class PathState(eqx.Module):
    """The carry of the load stepping (`_advance`).

    Attributes:
        i: scheduled steps done; ``t``: the load factor reached; ``z``: the state there.
        dz, dt_old: the last converged increment and its load increment (the secant predictor).
        cuts: current halvings of the scheduled increment; ``failed``: the solve has stopped.
        iterations, factorizations, residual, code: of the last scheduled step done (the counts
            summed over its cut sub-steps, the code the worst of them).
        t_try: load factor of the last try; ``fail_code``, ``history``: status code and residual
            history of the last failed try (NaN history if none).
    """

    i: jax.Array
    t: jax.Array
    z: jax.Array
    dz: jax.Array
    dt_old: jax.Array
    cuts: jax.Array
    failed: jax.Array
    iterations: jax.Array
    factorizations: jax.Array
    residual: jax.Array
    code: jax.Array
    t_try: jax.Array
    fail_code: jax.Array
    history: jax.Array


def initial_path_state(model, settings: StaticSettings) -> PathState:
    """The reference state (load factor 0, z = 0) before the first load step."""
    dtype = model.X.dtype
    z0 = model.merge(jnp.zeros((model.n_nodes, 6), dtype))
    zero, izero = jnp.zeros((), dtype), jnp.int32(0)
    return PathState(i=izero, t=zero, z=z0, dz=jnp.zeros_like(z0), dt_old=zero, cuts=izero,
                     failed=jnp.zeros((), bool), iterations=izero, factorizations=izero, residual=zero,
                     code=jnp.int32(SUCCESS), t_try=zero, fail_code=jnp.int32(SUCCESS),
                     history=jnp.full((settings.max_iterations + 1,), jnp.nan, dtype))


def _advance(model, k, settings: StaticSettings, s: PathState, active=True) -> PathState:
    """Load steps from ``s`` to the next scheduled load factor (or to the failure): a
    ``lax.while_loop`` over tries. Nothing is computed once the solve has failed, or when
    ``active`` (a traced bool) is False."""
    dtype = s.t.dtype
    n_steps = settings.steps
    step0 = jnp.asarray(1.0 / n_steps, dtype)
    reach = _REACH_ULPS * jnp.finfo(dtype).eps
    goal = (s.i + 1).astype(dtype) / n_steps
    i_goal = s.i + 1
    s = eqx.tree_at(lambda p: (p.iterations, p.factorizations, p.code), s,
                    (jnp.int32(0), jnp.int32(0), jnp.int32(SUCCESS)))

    def cond(s):
        return (s.i < i_goal) & ~s.failed & active

    def body(s):
        t_next = s.t + step0 / 2.0 ** s.cuts.astype(dtype)
        t_goal = jnp.where(t_next >= goal - reach, goal, t_next)
        # secant predictor: the last converged increment extrapolated to t_goal, unless there is no
        # previous step or a rotation vector was rescaled in it (its increment then jumps by 2π)
        use = (s.dt_old > 0) & ~jnp.any(jnp.abs(s.dz) > 3.0)
        ratio = jnp.where(use, (t_goal - s.t) / jnp.where(use, s.dt_old, 1.0), 0.0)
        r = _load_step(model, s.z + ratio * s.dz, t_goal, k, settings)
        r_code = code(r.status)
        good = r_code <= ROUNDOFF
        reached = good & (t_goal == goal)
        cuts = jnp.where(good, jnp.where(reached, jnp.maximum(s.cuts - 1, 0), s.cuts), s.cuts + 1)
        return PathState(
            i=jnp.where(reached, i_goal, s.i),
            t=jnp.where(good, t_goal, s.t),
            z=jnp.where(good, r.q, s.z),
            dz=jnp.where(good, r.q - s.z, s.dz),
            dt_old=jnp.where(good, t_goal - s.t, s.dt_old),
            cuts=cuts,
            failed=cuts > settings.max_cuts,
            iterations=s.iterations + r.iterations,
            factorizations=s.factorizations + r.factorizations,
            residual=jnp.where(good, r.residual, s.residual),
            code=jnp.where(good, jnp.maximum(s.code, r_code), s.code),
            t_try=t_goal,
            fail_code=jnp.where(good, s.fail_code, r_code),
            history=jnp.where(good, s.history, r.history),
        )

    return jax.lax.while_loop(cond, body, s)


def _scheduled_steps(model, k, settings: StaticSettings, s: PathState, n: int, n_remaining):
    """A ``lax.scan`` of `_advance` over ``n`` (static) scheduled steps from ``s``, of which only
    the first ``n_remaining`` (traced) are computed. Returns the final state and, per step,
    (t, z, iterations, factorizations, residual, status code) after it (`_step_status`)."""
    i0 = s.i

    def scheduled(s, j):
        s = _advance(model, k, settings, s, j < n_remaining)
        return s, (s.t, s.z, s.iterations, s.factorizations, s.residual, _step_status(s, i0 + j + 1))

    return jax.lax.scan(scheduled, s, jnp.arange(n))


@functools.partial(solver_jit, export=True)
def run_chunk(model, k, settings: StaticSettings, state: PathState, n_remaining):
    """``min(settings.chunk, settings.steps)`` scheduled steps from ``state`` in one compiled
    program, the first ``n_remaining`` (a traced int) computed: the step of `solve_static`'s host
    loop. Returns ``(state, (t, z, iterations, factorizations, residual, code))``, arrays per step
    as `_scheduled_steps`."""
    return _scheduled_steps(model, k, settings, state, min(settings.chunk, settings.steps), n_remaining)


def _step_status(s: PathState, i):
    """Status code of scheduled step ``i`` after `_advance` to it: the worst code of its sub-steps;
    the failed try's code for the step where the solve stopped, `step_failed` after it."""
    return jnp.where(s.i >= i, s.code, jnp.where(s.i == i - 1, s.fail_code, code(RESULTS.step_failed)))


def failure_message(s, settings: StaticSettings) -> str:
    """The message of a failed solve from its final (concrete) `PathState`."""
    hist = np.asarray(s.history)
    hist = hist[np.isfinite(hist)] if np.any(np.isfinite(hist)) else hist
    return (f"load step {int(s.i) + 1} of {settings.steps} failed at load factor {float(s.t_try):.6g} "
            f"(last converged load factor {float(s.t):.6g}) after {settings.max_cuts} step cuts: "
            f"{status_message(from_code(s.fail_code))}; residual history of the last try: "
            + ", ".join(f"{h:.3e}" for h in hist)
            + ". Try more load steps, a larger max_iterations, or check supports and loads.")


RESTART_FIELDS = tuple(f.name for f in dataclasses.fields(PathState))  # a restart's PathState fields


def _chunk_settings(settings: StaticSettings) -> StaticSettings:
    """Settings that run the same chunks share one compiled program."""
    return dataclasses.replace(settings, chunk=min(settings.chunk, settings.steps))


def start(model, settings: StaticSettings = StaticSettings()) -> None:
    """Compile the programs of `solve_static` for this model and settings (a call of the chunk
    program that computes no step), so that a caller can tell compiling from solving."""
    settings = _chunk_settings(settings)
    run_chunk(model, stiffness_scale(model), settings, initial_path_state(model, settings), jnp.int32(0))


def solve_static(model, settings: StaticSettings = StaticSettings(), on_step: Optional[Callable] = None,
                 resume: Optional[dict] = None, stop: Optional[Callable] = None,
                 on_chunk: Optional[Callable] = None):
    """Solve the static equilibrium of ``model`` for load factors 0 → 1.

    Args:
        model: a `beamjax.model.Model`.
        settings: `StaticSettings`.
        on_step: optional ``on_step(k, load_factor, q, iterations, residual, joint_forces)`` called
            (in Python) after each converged scheduled step, k = 1, 2, ...; ``joint_forces`` a tuple
            of (n_c,) arrays kλ per joint; used to stream results to a file.
        resume: a restart of an earlier solve of the same model that stopped (the ``on_chunk``
            argument of its last finished chunk): the solve goes on from there and returns the
            steps after it only. Chunks end where they end in an uninterrupted solve, so the
            steps are the same.
        stop: optional ``stop() -> bool``, asked before each chunk; True ends the solve there with
            status "interrupted", the converged steps kept.
        on_chunk: optional ``on_chunk(restart)`` after each chunk whose steps all converged:
            ``restart`` a dict of numpy arrays, the `PathState` fields and the ``iterations`` and
            ``roundoff`` counts so far.

    Returns:
        `StaticSolution` (status "failed" with the converged steps kept if a step fails after
        ``max_cuts`` step cuts, "interrupted" when ``stop`` asked).
    """
    settings = _chunk_settings(settings)
    k = stiffness_scale(model)
    k_np = np.asarray(k)
    ts, qs, its, nfs, res, lams = [], [], [], [], [], []
    if resume is None:
        s = initial_path_state(model, settings)
        ts, qs, its, nfs, res, lams = [0.0], [np.zeros((model.n_nodes, 6))], [0], [0], [0.0], \
            [np.zeros((model.n_joints, 6))]
        n_roundoff, prior_its = 0, 0
    else:
        s = PathState(**{f: jnp.asarray(resume[f]) for f in RESTART_FIELDS})
        # the residual history of the last failed try has max_iterations + 1 entries
        s = eqx.tree_at(lambda p: p.history, s, initial_path_state(model, settings).history)
        n_roundoff, prior_its = int(resume["roundoff"]), int(resume["iterations"])
    status, message = "success", ""
    while int(s.i) < settings.steps:
        done = int(s.i)
        if stop is not None and stop():
            status = "interrupted"
            message = (f"stopped at load factor {float(s.t):.6g} after {done} of {settings.steps} load "
                       f"steps, on request; the steps so far are kept")
            break
        s, outs = run_chunk(model, k, settings, s, jnp.int32(min(settings.chunk, settings.steps - done)))
        t_c, z_c, its_c, nfs_c, res_c, codes_c = jax.device_get(outs)
        for j in range(int(s.i) - done):  # the converged scheduled steps of this chunk
            n_roundoff += int(codes_c[j]) == ROUNDOFF
            q_new, lam_new = model.split(z_c[j])
            ts.append(float(t_c[j]))
            qs.append(np.asarray(q_new))
            lams.append(np.asarray(lam_new))
            its.append(int(its_c[j]))
            nfs.append(int(nfs_c[j]))
            res.append(float(res_c[j]))
            if on_step is not None:
                on_step(done + j + 1, ts[-1], qs[-1], its[-1], res[-1],
                        tuple(k_np * lams[-1][i, : jt.n_constraints] for i, jt in enumerate(model.joints)))
        if bool(s.failed):
            status, message = "failed", failure_message(s, settings)
            break
        if on_chunk is not None:
            restart = {f: np.asarray(getattr(s, f)) for f in RESTART_FIELDS}
            on_chunk({**restart, "iterations": prior_its + int(np.sum(its)), "roundoff": n_roundoff})
    if status == "success":
        message = (f"converged in {settings.steps} load steps, {prior_its + int(np.sum(its))} Newton "
                   f"iterations")
        if n_roundoff:
            message += f"; {n_roundoff} step(s) accepted at the round-off floor"
    empty = np.zeros((0, model.n_joints, 6))
    lam_all = np.stack(lams) if lams else empty
    return StaticSolution(
        load_factors=np.asarray(ts),
        q=np.stack(qs) if qs else np.zeros((0, model.n_nodes, 6)),
        iterations=np.asarray(its, np.int32),
        factorizations=np.asarray(nfs, np.int32),
        residual=np.asarray(res),
        joint_forces=tuple(k_np * lam_all[:, j, : jt.n_constraints] for j, jt in enumerate(model.joints)),
        k=k_np,
        status=status,
        message=message,
    )


# ----------------------------------------------------------------------------------------------
# the traced solve: jit, vmap and differentiation
# ----------------------------------------------------------------------------------------------


class StaticPath(SolverResult):
    """The scheduled load steps of `static_path` (arrays; differentiable).

    Attributes:
        load_factors: (steps + 1,) 0, 1/steps, ..., 1.
        z: (steps + 1, n_blocks, 6) converged block states [q; λ] (steps after a failure repeat the
            last converged state).
        status: `RESULTS` per scheduled step (steps + 1,): the worst of its cut sub-steps; the
            failed try's status at the step where the solve stopped, ``step_failed`` after it.
        iterations: (steps + 1,) int32 Newton iterations per scheduled step (cut sub-steps summed).
        factorizations: (steps + 1,) int32 iteration matrices factored per scheduled step.
        residual: (steps + 1,) achieved relative residuals.
        k: the augmented-Lagrangian scaling used (joint forces are k λ).
        failed_at: load factor where the solve stopped (``inf`` when every step converged).
        history: (max_iterations + 1,) relative residuals of the last failed try (NaN if none).
    """

    load_factors: jax.Array
    z: jax.Array
    status: RESULTS
    iterations: jax.Array
    factorizations: jax.Array
    residual: jax.Array
    k: jax.Array
    failed_at: jax.Array
    history: jax.Array


def static_path(model, settings: StaticSettings = StaticSettings(), adjoint: Optional[str] = "implicit") \
        -> StaticPath:
    """Nonlinear statics as one traced program: ``jit``, ``vmap`` and ``jax.grad``/``jvp`` work.

    The algorithm of `solve_static` (`_scheduled_steps`), as one ``lax.scan`` over the ``steps``
    scheduled load factors (cut sub-steps are not stored). A failure is data (``status``, ``failed_at``),
    never an exception inside jit.

    Args:
        model: a `beamjax.model.Model` (its float leaves may be tracers).
        settings: `StaticSettings`.
        adjoint: how the stored states are differentiated. ``"implicit"`` (default): each stored
            state is a root of the static residual at its load factor, differentiated by the
            implicit function theorem (`implicit_root`: one banded solve with the tangent at that
            state, reverse mode one transposed solve); the load path and the Newton iterations are
            never differentiated (elastic statics has no history: the state at load factor t
            depends only on the inputs and t). ``None``: no derivatives (the states are constants).

    Returns:
        `StaticPath`.
    """
    if adjoint not in ADJOINTS:
        raise ValueError(f"adjoint = {adjoint!r} is invalid; choose one of {ADJOINTS}")
    return _path(model, settings, adjoint)


@solver_jit
def _path(model, settings: StaticSettings, adjoint: Optional[str]) -> StaticPath:
    """The program of `static_path`, compiled once per structure when called outside a trace."""
    dtype = model.X.dtype
    n_steps = settings.steps
    model_c = stop_gradient(model)
    k = stiffness_scale(model_c)
    s0 = initial_path_state(model_c, settings)

    s, (_, Z, its, nfs, res, codes) = _scheduled_steps(model_c, k, settings, s0, n_steps, n_steps)
    first = lambda a, x: jnp.concatenate([jnp.asarray(x, a.dtype)[None], a])  # noqa: E731
    Z = jnp.concatenate([s0.z[None], Z])
    its, nfs, res, codes = first(its, 0), first(nfs, 0), first(res, 0.0), first(codes, SUCCESS)
    lf = jnp.arange(n_steps + 1).astype(dtype) / n_steps
    # the steps from the failure on repeat the last converged scheduled state
    done = codes <= ROUNDOFF
    Z = jnp.where(done[:, None, None], Z, Z[s.i])
    if adjoint == "implicit":
        # implicit derivatives of every stored state (the reference state z = 0 is exact)
        t_state = jnp.where(done, lf, lf[s.i])
        Z = jax.vmap(lambda z, t: implicit_root(_static_system, z, (model, t, k)))(Z, t_state)
    failed_at = jnp.where(s.failed, s.t, jnp.inf)
    return StaticPath(load_factors=lf, z=Z, status=from_code(codes), iterations=its, factorizations=nfs,
                      residual=res, k=k, failed_at=failed_at, history=s.history)
