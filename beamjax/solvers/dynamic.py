"""Generalized-α time integration of the constrained beam system (docs/formulation.md §7–8).

The scheme is the Arnold–Brüls form (Géradin & Cardona 2001) of Chung & Hulbert's generalized-α,
applied to the index-3 system [P85]–[P86] with augmented-Lagrangian joints:

* parameters from ρ∞ ∈ [0, 1] (F32):
  α_m = (2ρ∞ − 1)/(ρ∞ + 1), α_f = ρ∞/(ρ∞ + 1), γ = ½ − α_m + α_f, β = ¼(γ + ½)²;
* the update (F33), with the acceleration-like variable a:
  q₊ = q + h v + h²(½ − β) a + h²β a₊,  v₊ = v + h(1 − γ) a + hγ a₊,
  (1 − α_m) a₊ + α_m a = (1 − α_f) q̈₊ + α_f q̈;
* the equations enforced exactly at t₊ (F34): f_ine(q₊, v₊, q̈₊) + f_int(q₊) − f_ext(q₊, t₊)
  + Bᵀ(kλ + pΦ) = 0 and kΦ(q₊) = 0.

Newton works on z = [q₊, λ₊] (`beamjax.model.Model.merge`); v₊, a₊ and q̈₊ are functions of q₊,
so the iteration matrix is (F35) S_t = β'M + γ'C_t + K_t with β' = (1 − α_m)/(βh²(1 − α_f)) and
γ' = γ/(βh), plus the joint blocks [[pBᵀB + K_λ, kBᵀ], [kB, 0]]. By default M, C_t, K_t are the
full tangents (closed-form inertia tangents, K_λ of the joints); ``iteration_matrix="paper"``
uses the paper's iteration mass TᵀJT and drops C_t, the inertia part of K_t and K_λ.

Scaling of the augmented Lagrangian (docs/formulation.md §8): k = p = s, with s = β' m̄ + k̄ computed once
at t₀ (m̄ the mean nodal mass, k̄ the mean |diag K_t| over translational DOFs): the 1/(βh²)
factor keeps the conditioning independent of h (Bottasso, Bauchau & Cardona 2007). Converged
results do not depend on k and p. Convergence: one relative residual ‖R‖ / (‖f_ext‖ + ‖reactions‖
+ ‖f_ine‖) ≤ tol whose joint rows are scaled so that they read ‖Φ‖ / L (L a model length).

Initial state: at rest, q̈₀ and λ₀ from [[M, kBᵀ], [kB, 0]] [q̈₀; λ₀] = [f_ext − f_int − f_gyr; 0]
and a₀ = q̈₀ (second order from the first step). After every step the rotation vectors with
|θ| > π are rescaled with their rates (F36).

Time loop: one ``lax.scan`` over the output steps of a *chunk* (``every`` steps per output), jitted
once; the Python driver runs chunk after chunk (same compiled program), reporting progress and
streaming results between chunks. Inside a step, a failed Newton solve cuts the step (halving,
up to ``max_cuts`` times, a ``lax.while_loop``); a step that still fails stops the run with a clear
report, and every finished step is kept.
"""

from __future__ import annotations

import concurrent.futures
import contextvars
import dataclasses
import math
from typing import Callable, Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import linalg as _linalg
from .._config import solver_jit
from ..rotation import rescale_rates
from ..model import constrained_system, model_length
from .newton import NEWTON_METHODS, implicit_root, newton_solve, stop_gradient
from .status import RESULTS, ROUNDOFF, SolverResult, code, from_code

__all__ = ["ADJOINTS", "DynamicSettings", "DynamicState", "DynamicSolution", "Trajectory",
           "alpha_coefficients", "dynamic_trajectory", "initial_state", "restart_state", "run_chunk",
           "solve_dynamic", "start"]

#: ``adjoint`` of `dynamic_trajectory`: "implicit" (reverse-differentiable, no step cuts) or None
ADJOINTS = ("implicit", None)
_STEP_FAILED = int(code(RESULTS.step_failed))

ITERATION_MATRICES = ("full", "paper")
CHECKPOINT_ABOVE = 200  # stored steps beyond which dynamic_trajectory checkpoints its scan
# newton = "modified": at most this many steps start from a fresh factorization after kept
# factors failed, before the kept factors are tried again
MAX_FRESH_STEPS = 16


def _leaf(x) -> jax.Array:
    """``jnp.asarray(x)``, concrete when ``x`` is (a Python float given inside a user's ``jit`` stays
    a known value: the number of steps can be computed from it)."""
    with jax.ensure_compile_time_eval():
        return jnp.asarray(x)


class DynamicSettings(eqx.Module):
    """Settings of a transient solve (docs/scenes.md, [analysis] kind = "dynamic").

    Attributes:
        t_end: end time (> 0; an array leaf like dt, `end_time` its float).
        dt: time step h (> 0); the number of steps is round(t_end / dt).
        rho_inf: spectral radius at infinite frequency ρ∞ ∈ [0, 1] (a differentiable leaf).
        tolerance: Newton target of the relative residual (forces and ‖Φ‖ / L).
        max_iterations: Newton iterations per step before the step is cut.
        max_cuts: halvings of a failing step before the run stops.
        every: store every n-th step.
        chunk: stored steps per compiled chunk (progress and streaming between chunks).
        iteration_matrix: "full" (default) or "paper" (docs/formulation.md §5, §7).
        line_search: step halvings of a Newton iteration whose residual grew.
        newton: "modified" (default) or "full" (`newton_solve`): "modified" keeps the factored
            iteration matrix across iterations and time steps and factors it anew only when
            an iteration with it fails to lower the residual, lowers it by less than 4x, or
            ``refactor_after`` iterations of one step have not converged (unless the contraction
            just observed predicts convergence at the next iteration); after a step in which the
            kept factors did not do, the next steps factor at their predictor instead of trying
            them (1 step, then 2, 4, ... up to ``MAX_FRESH_STEPS`` while they keep failing: fast
            rotations of stiff members); "full" evaluates and factors it at every iteration.
            Both converge to the same tolerance.
        refactor_after: see ``newton``.

    How the solve is differentiated is not a setting: it is the ``adjoint`` of
    `dynamic_trajectory`.
    """

    # arrays (leaves) even when given as Python floats: a new t_end, dt or rho_inf never recompiles
    # (the time-step programs take the number of steps of a chunk as data)
    t_end: jax.Array = eqx.field(converter=_leaf)
    dt: jax.Array = eqx.field(converter=_leaf)
    rho_inf: jax.Array = eqx.field(converter=_leaf, default=0.9)
    tolerance: float = eqx.field(static=True, default=1e-9, converter=float)
    max_iterations: int = eqx.field(static=True, default=20)
    max_cuts: int = eqx.field(static=True, default=4)
    every: int = eqx.field(static=True, default=1)
    chunk: int = eqx.field(static=True, default=200)
    iteration_matrix: str = eqx.field(static=True, default="full")
    line_search: int = eqx.field(static=True, default=0)
    newton: str = eqx.field(static=True, default="modified")
    refactor_after: int = eqx.field(static=True, default=3)

    def __check_init__(self):
        # a traced t_end or dt (the settings as an argument of a compiled program) was checked when
        # the concrete settings were made
        t_end = None if isinstance(self.t_end, jax.core.Tracer) else self.end_time
        if t_end is not None and not (t_end > 0 and math.isfinite(t_end)):
            raise ValueError(f"analysis.t_end = {t_end!r} is invalid: need a finite time > 0")
        if t_end is not None and not isinstance(self.dt, jax.core.Tracer):
            dt = float(np.asarray(self.dt))
            if not (0 < dt <= t_end):
                raise ValueError(f"analysis.dt = {dt!r} is invalid: need 0 < dt <= t_end = {t_end}")
        if not isinstance(self.rho_inf, jax.core.Tracer):
            r = float(np.asarray(self.rho_inf))
            if not 0.0 <= r <= 1.0:
                raise ValueError(f"analysis.rho_inf = {r} is invalid: need 0 <= rho_inf <= 1")
        for name, lo in (("max_iterations", 1), ("max_cuts", 0), ("every", 1), ("chunk", 1),
                         ("line_search", 0), ("refactor_after", 1)):
            v = getattr(self, name)
            if int(v) != v or v < lo:
                raise ValueError(f"analysis.{name} = {v!r} is invalid: need an integer >= {lo}")
        if self.iteration_matrix not in ITERATION_MATRICES:
            raise ValueError(f"analysis.iteration_matrix = {self.iteration_matrix!r} is invalid; "
                             f"choose one of {', '.join(ITERATION_MATRICES)}")
        if self.newton not in NEWTON_METHODS:
            raise ValueError(f"analysis.newton = {self.newton!r} is invalid; "
                             f"choose one of {', '.join(NEWTON_METHODS)}")
        if not (0 < self.tolerance < 1):
            raise ValueError(f"analysis.tolerance = {self.tolerance!r} is invalid: need 0 < tolerance < 1")

    def _known(self, name: str) -> float:
        """The leaf ``name`` (t_end or dt) as a Python float: both fix the number of time steps, so
        they must be concrete when the solve is traced."""
        x = getattr(self, name)
        if isinstance(x, jax.core.Tracer):
            raise ValueError(f"analysis.{name}: the number of time steps round(t_end / dt) must be known "
                             f"when the solve is traced; {name} is a tracer here (e.g. differentiated, "
                             f"vmapped or a jit argument): keep {name} a concrete value")
        return float(np.asarray(x))

    @property
    def end_time(self) -> float:
        """``t_end`` as a Python float (it must be concrete: it fixes the number of steps)."""
        return self._known("t_end")

    @property
    def n_steps(self) -> int:
        """Number of time steps (needs a concrete t_end and dt)."""
        return max(1, int(round(self.end_time / self._known("dt"))))


def alpha_coefficients(rho_inf):
    """(α_m, α_f, γ, β) of (F32) from ρ∞."""
    am = (2 * rho_inf - 1) / (rho_inf + 1)
    af = rho_inf / (rho_inf + 1)
    gamma = 0.5 - am + af
    beta = 0.25 * (gamma + 0.5) ** 2
    return am, af, gamma, beta


class DynamicState(eqx.Module):
    """State of the integrator at one time: t, z (n_blocks, 6) = [q; λ], v, q̈ (acc) and a (n, 6)."""

    t: jax.Array
    z: jax.Array
    v: jax.Array
    acc: jax.Array
    a: jax.Array


class DynamicSolution(eqx.Module):
    """The stored steps of a transient solve (first entry: t = 0).

    Attributes:
        time (T,), q (T, n, 6), v (T, n, 6), iterations (T,), factorizations (T,) (iteration
        matrices evaluated and factored in each stored step), residual (T,), kinetic, strain,
        potential (T,) energies, joint_forces (per joint, (T, n_c) = kλ), status ("success" |
        "failed": the status of a results file, `beamjax.results.Results`), message,
        compile_seconds, run_seconds; ``converged``: status is "success".
    """

    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    iterations: np.ndarray
    factorizations: np.ndarray
    residual: np.ndarray
    kinetic: np.ndarray
    strain: np.ndarray
    potential: np.ndarray
    joint_forces: tuple
    status: str = eqx.field(static=True)
    message: str = eqx.field(static=True)
    compile_seconds: float = eqx.field(static=True, default=0.0)
    run_seconds: float = eqx.field(static=True, default=0.0)

    @property
    def converged(self) -> bool:
        return self.status == "success"


def _step_system(zz, args, full=True, target=None, length=None, matrix=True):
    """The Newton function of one step from ``st`` of size h: ``args = (model, st, h, coefs, k)``.
    ``target`` and ``length`` (functions of the model) may be passed precomputed, so that the
    Newton loop does not recompute them every iteration."""
    model, st, h, coefs, k = args
    target = model.support_target(1.0) if target is None else target
    length = model_length(model) if length is None else length
    am, af, gamma, beta = coefs
    bp = (1 - am) / (beta * h**2 * (1 - af))
    gp = gamma / (beta * h)
    q, _ = model.split(zz)
    v, acc, _ = _rates_of(model, st, h, coefs, q)
    return constrained_system(model, zz, st.t + h, k, k, target, length,
                              ramp=False, inertia=(v, acc, bp, gp), full=full, matrix=matrix)


def _rates_of(model, st, h, coefs, q):
    """(v₊, q̈₊, a₊) of the update (F33) as functions of q₊ (n_nodes, 6)."""
    am, af, gamma, beta = coefs
    q_n, _ = model.split(st.z)
    base = q_n + h * st.v + h**2 * (0.5 - beta) * st.a
    a_new = (q - base) / (beta * h**2)
    v = st.v + h * (1 - gamma) * st.a + h * gamma * a_new
    acc = ((1 - am) * a_new + am * st.a - af * st.acc) / (1 - af)
    return v, acc, a_new


def _step(model, st, h, coefs, k, settings, reuse=None, floor=None):
    """One generalized-α step of size h from ``st``. Returns (state, NewtonResult).

    Newton runs on stop-gradient inputs with the chosen iteration matrix; the converged state is
    then differentiated implicitly (`implicit_root`, with the full tangent) with respect to the
    model, the previous state, h, ρ∞ and k. ``reuse``: ``(factors, factored)`` of an earlier
    iteration matrix for ``newton = "modified"`` (None: none); ``floor``: the round-off floor
    of the residual proven by an earlier step (`newton_solve`; None: none)."""
    args = (model, st, h, coefs, k)
    args_c = stop_gradient(args)
    model_c, st_c, h_c, coefs_c, _ = args_c
    q_n, lam_n = model_c.split(st_c.z)
    base = q_n + h_c * st_c.v + h_c**2 * (0.5 - coefs_c[3]) * st_c.a
    a_pred = (coefs_c[1] * st_c.acc - coefs_c[0] * st_c.a) / (1 - coefs_c[0])
    target = model_c.support_target(1.0)
    z0 = jnp.where(model_c.block_fixed, target, model_c.merge(base + h_c**2 * coefs_c[3] * a_pred, lam_n))
    full = settings.iteration_matrix == "full"
    length = model_length(model_c)

    factors, factored = (None, False) if reuse is None else reuse
    res = newton_solve(lambda zz, matrix: _step_system(zz, args_c, full, target, length, matrix), z0,
                       bandwidth=model_c.w, tolerance=settings.tolerance,
                       max_iterations=settings.max_iterations,
                       line_search=settings.line_search, state_scale=length, method=settings.newton,
                       refactor_after=settings.refactor_after, factors=factors, factored=factored,
                       floor=floor)
    z = implicit_root(_step_system, res.q, args)
    q, lam = model.split(z)
    v, acc, a_new = _rates_of(model, st, h, coefs, q)
    th, thd, thdd, tha = jax.vmap(rescale_rates)(q[:, 3:], v[:, 3:], acc[:, 3:], a_new[:, 3:])
    q = q.at[:, 3:].set(th)
    v = v.at[:, 3:].set(thd)
    acc = acc.at[:, 3:].set(thdd)
    a_new = a_new.at[:, 3:].set(tha)
    return DynamicState(t=st.t + h, z=model.merge(q, lam), v=v, acc=acc, a=a_new), res


def _advance(model, st, h_nominal, coefs, k, settings, active, memory, cuts=True):
    """Advance by h_nominal, cutting the step on Newton failure (bounded halvings).

    ``active`` (bool, may be traced) False: nothing is computed (the state comes back unchanged,
    ok False); the cut loop then runs no pass, so no ``lax.cond`` wraps the step (a step inside a
    conditional is slower on XLA:CPU); the single step without cuts has no loop and is skipped by
    a cond.
    ``memory`` (`_memory`): what one step hands to the next — the round-off floor of the residual
    proven so far (`newton_solve`: later steps stop at it instead of proving it again) and, for
    ``newton = "modified"``, ``(factors, factored, h, skip, span)``: the last factored iteration
    matrix, the step size it was built for, the steps still to start from a fresh factorization
    and the length of that span (`DynamicSettings`). Factors are reused only for a step of the
    same size (β' ∝ 1/h² would make them wrong), and dropped after a failed solve.
    Returns (state, iterations, factorizations, residual, code, ok, memory): ``code`` the status
    code of the step (the worst of its converged sub-steps; on failure that of the last try;
    `RESULTS.step_failed` when not ``active``). ``cuts`` (static) False (`dynamic_trajectory` with
    ``adjoint="implicit"``): a step is never cut, so that the time loop is reverse-differentiable
    (a reverse-differentiable loop of cut sub-steps, e.g. equinox's bounded while loop, multiplies
    compile time several-fold for a path that a well-chosen dt never takes); a failed step ends the
    run. Otherwise the cuts run in a ``lax.while_loop``."""
    t_goal = jax.lax.stop_gradient(st.t + h_nominal)
    tiny = 1e-9 * jax.lax.stop_gradient(h_nominal)

    def attempt(s, h, memory):
        floor, reuse = memory
        if reuse is None:
            new, r = _step(model, s, h, coefs, k, settings, floor=floor)
            return new, r, (r.floor, None)
        F, factored, h_f, skip, span = reuse
        tried = factored & (jnp.abs(h - h_f) <= 1e-6 * h) & (skip == 0)
        new, r = _step(model, s, h, coefs, k, settings, (F, tried), floor)
        good = code(r.status) <= ROUNDOFF
        # kept factors that did not do: the next `span` steps start from a factorization at their
        # predictor (span doubles while kept factors keep failing, and is 1 again once they do)
        failed = tried & r.fell_back
        span = jnp.where(failed, jnp.minimum(2 * span, MAX_FRESH_STEPS), jnp.where(tried, 1, span))
        skip = jnp.where(failed, span, jnp.maximum(skip - 1, 0))
        return new, r, (r.floor, (r.factors, r.factored & good, jnp.where(r.factorizations > 0, h, h_f),
                                  skip, span))

    def cond(c):
        s, h_try, n_cuts, its, nf, res, worst, last, ok, memory = c
        return ok & (jax.lax.stop_gradient(s.t) < t_goal - tiny)

    def body(c):
        s, h_try, n_cuts, its, nf, res, worst, last, ok, memory = c
        h = jnp.minimum(h_try, t_goal - s.t)
        new, r, memory = attempt(s, h, memory)
        rc = code(r.status)
        good = rc <= ROUNDOFF
        s = jax.tree_util.tree_map(lambda a, b: jnp.where(good, a, b), new, s)
        n_cuts = n_cuts + jnp.where(good, 0, 1)
        ok = n_cuts <= settings.max_cuts
        return (s, jnp.where(good, h_try, 0.5 * h_try), n_cuts, its + r.iterations, nf + r.factorizations,
                jnp.where(good, r.residual, res), jnp.where(good, jnp.maximum(worst, rc), worst), rc, ok,
                memory)

    if not cuts:  # one step, no cuts: a failure ends the run (see docstring)
        def one_step():
            new, r, memory_new = attempt(st, jnp.asarray(h_nominal, st.t.dtype), memory)
            rc = code(r.status)
            good = rc <= ROUNDOFF
            return (jax.tree_util.tree_map(lambda a, b: jnp.where(good, a, b), new, st), r.iterations,
                    r.factorizations, r.residual, rc, good, memory_new)

        return jax.lax.cond(active, one_step,
                            lambda: (st, jnp.int32(0), jnp.int32(0), jnp.zeros((), st.t.dtype),
                                     jnp.int32(_STEP_FAILED), jnp.asarray(False), memory))
    init = (st, jnp.asarray(h_nominal, st.t.dtype), jnp.int32(0), jnp.int32(0), jnp.int32(0),
            jnp.asarray(0.0, st.t.dtype), jnp.int32(0), jnp.int32(_STEP_FAILED), jnp.asarray(active), memory)
    out = jax.lax.while_loop(cond, body, init)
    s, _, _, its, nf, res, worst, last, ok, memory = out
    return s, its, nf, res, jnp.where(ok, worst, last), ok, memory


def _memory(model, settings, dtype):
    """The memory of `_advance` before the first step: no floor proven, no factors (None for
    ``newton = "full"``)."""
    floor = jnp.zeros((), dtype)
    if settings.newton != "modified":
        return floor, None
    return floor, (_linalg.empty_factors(model.n_blocks, model.w, 6, dtype), jnp.zeros((), bool),
                   jnp.zeros((), dtype), jnp.int32(0), jnp.int32(1))


def _energies(model, t, z, v):
    """(kinetic, strain, potential) energies of the state (t, z, v)."""
    q, _ = model.split(z)
    return model.kinetic_energy(q, v), model.strain_energy(q), model.load_potential(q, t, ramp=False)


def _run_chunk(model, st, ok, k, settings: DynamicSettings, n_remaining, cuts=True):
    """``settings.chunk`` stored steps (``settings.every`` time steps each) from state ``st``.

    Only the first ``n_remaining`` (a traced int) are computed, so the last, partial chunk of a run
    reuses the same compiled program. Returns (state, ok, outputs): outputs a dict of stacked
    arrays (chunk, ...): t, z, v, iterations, factorizations, residual, kinetic, strain, potential,
    status (int32 `RESULTS` codes of the stored steps). Steps after a failure are skipped (status
    ``step_failed``). ``cuts`` (static): failed steps are cut (`_advance`)."""
    coefs = alpha_coefficients(jnp.asarray(settings.rho_inf, st.t.dtype))
    h = jnp.asarray(settings.dt, st.t.dtype)

    def one_output(carry, i):
        st, ok, memory = carry
        active = ok & (i < n_remaining)

        def inner(_, c):
            s, ok, its, nf, res, worst, memory = c
            s2, it2, nf2, res2, code2, ok2, memory = _advance(model, s, h, coefs, k, settings, ok, memory,
                                                               cuts)
            return (s2, ok & ok2, its + it2, nf + nf2, jnp.where(ok, res2, res),
                    jnp.where(ok, jnp.maximum(worst, code2), worst), memory)

        c0 = (st, active, jnp.int32(0), jnp.int32(0), jnp.asarray(0.0, st.t.dtype),
              jnp.where(active, 0, _STEP_FAILED).astype(jnp.int32), memory)
        st2, ok2, its, nf, res, worst, memory = (inner(0, c0) if settings.every == 1
                                                 else jax.lax.fori_loop(0, settings.every, inner, c0))
        out = {"t": st2.t, "z": st2.z, "v": st2.v, "iterations": its, "factorizations": nf, "residual": res,
               "status": worst}
        failed = active & ~ok2
        return (st2, ok & ~failed, memory), out

    # the memory of the steps (the proven round-off floor, the factored iteration matrix of
    # newton = "modified") lives within a chunk: one more factorization and one more proof of the
    # floor per chunk, not an input of the compiled program (and a floor never older than a chunk)
    (st, ok, _), outs = jax.lax.scan(one_output, (st, ok, _memory(model, settings, st.t.dtype)),
                                     jnp.arange(settings.chunk))
    # energies of the stored states after the time loop, vectorized over the chunk (inside the
    # loop they would add to the cost of every step)
    kin, strain, pot = jax.vmap(lambda t, z, v: _energies(model, t, z, v))(outs["t"], outs["z"], outs["v"])
    return st, ok, {**outs, "kinetic": kin, "strain": strain, "potential": pot}


run_chunk = solver_jit(_run_chunk, export=True)  # XLA options, exported programs: beamjax/_config.py


def _initial_state(model, settings: DynamicSettings):
    """State at t = 0 from rest, and the scaling k = p of the joints (docs/formulation.md §7–8)."""
    dtype = model.X.dtype
    am, af, gamma, beta = alpha_coefficients(jnp.asarray(settings.rho_inf, dtype))
    h = settings.dt
    bp = (1 - am) / (beta * h**2 * (1 - af))
    if model.n_joints:
        m_mean = jnp.mean(model.nodal_masses())
        # in the model's dtype, as _chunk_arguments assumes (dt may be a float64 leaf)
        k = jax.lax.stop_gradient(bp * m_mean + model.translational_stiffness_scale()).astype(dtype)
    else:
        k = jnp.asarray(1.0, dtype)
    n = model.n_nodes
    zero = jnp.zeros((n, 6), dtype)
    z = model.merge(zero)
    r, band = model.system(z, 0.0, k, k, ramp=False, inertia=(zero, zero, 1.0, 0.0), stiffness=False,
                           full=False)
    target = model.support_target(1.0)
    r, band = model.apply_supports(r, band, z, target)
    x = _linalg.solve(band, -r)  # implicit derivatives (custom_linear_solve)
    acc, lam = model.split(x)
    st = DynamicState(t=jnp.asarray(0.0, dtype), z=model.merge(zero, lam), v=zero, acc=acc, a=acc)
    return st, k


_start = solver_jit(_initial_state, export=True)


def initial_state(model, settings: DynamicSettings):
    """The state at rest at t = 0 and the joints' scaling k (docs/formulation.md §7–8), compiled."""
    return _start(model, settings)


def _chunk_arguments(model, settings: DynamicSettings):
    """Placeholder arguments of `run_chunk` with the shapes and dtypes of a real call (a zero
    state, ok False, no step to compute): calling it with them compiles the chunk program and
    runs nothing of the time loop."""
    dtype = model.X.dtype
    zeros = jnp.zeros((model.n_nodes, 6), dtype)
    st = DynamicState(t=jnp.zeros((), dtype), z=jnp.zeros((model.n_blocks, 6), dtype), v=zeros, acc=zeros,
                      a=zeros)
    return model, st, jnp.asarray(False), jnp.zeros((), dtype), settings, jnp.int32(0)


def start(model, settings: DynamicSettings, compile_chunk: bool = True):
    """``(state, k, energies)`` at t = 0, energies as numpy ``(kinetic, strain, potential)``.

    The run starts at rest in the reference configuration (q = 0, v = 0), so all three energies
    are zero there: no velocity, the strains (F20) vanish in the reference configuration, and the
    load potential is −Σ f·u (tested against the model's own energies of that state, which are
    exactly zero); they are not evaluated.

    ``compile_chunk``: also compile the time-step chunk program (`run_chunk`), in this thread,
    while the initial state is compiled and computed in a worker thread: XLA compiles without
    holding Python's lock, so on two or more cores the two compilations overlap. Once compiled,
    this costs a call of the chunk program that computes no step. The worker thread sees JAX's
    global settings, not thread-local contexts of the caller (``with jax.default_device(...)``): set those
    globally, or pass False."""
    if compile_chunk:
        with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
            # in a copy of this context: the worker sees the caller's `program_store`
            initial = pool.submit(contextvars.copy_context().run, _start, model, settings)
            run_chunk(*_chunk_arguments(model, settings))
            st, k = initial.result()
    else:
        st, k = _start(model, settings)
    zero = np.zeros((), np.asarray(st.t).dtype)
    return st, k, (zero, zero.copy(), zero.copy())


RESTART_FIELDS = ("t", "z", "v", "acc", "a")  # the DynamicState fields a restart holds


def restart_state(restart: dict) -> DynamicState:
    """The `DynamicState` of a restart (see `solve_dynamic`), as JAX arrays."""
    return DynamicState(**{f: jnp.asarray(restart[f]) for f in RESTART_FIELDS})


def solve_dynamic(model, settings: DynamicSettings, on_chunk: Optional[Callable] = None,
                  progress: Optional[Callable] = None, initial=None, resume: Optional[dict] = None,
                  stop: Optional[Callable] = None) -> DynamicSolution:
    """Integrate the model from rest at t = 0 to ``settings.t_end``.

    Args:
        model: a `beamjax.model.Model`.
        settings: `DynamicSettings`.
        on_chunk: optional ``on_chunk(outputs)`` called after each chunk with the stored steps of
            that chunk (dict of numpy arrays: t, q, v, joint_forces, iterations, residual, kinetic,
            strain, potential) and ``restart``, the restart after it — for streaming to a file.
        progress: optional ``progress(t, t_end)`` after each chunk.
        initial: the output of `start` for this model and settings, if the caller has it (the
            programs are then compiled already); None: `start` is called here.
        resume: a ``restart`` of an earlier run of the same model and settings that stopped (dict:
            the integrator state t, z (n_blocks, 6), v, acc, a (n_nodes, 6) after its last finished
            chunk, ``stored``: its stored steps, the initial one included, and its ``iterations`` and
            ``factorizations`` so far). The run goes on from there and returns the steps after it
            only; chunks end where they end in an uninterrupted run, so the steps are the same.
        stop: optional ``stop() -> bool``, asked before each chunk; True ends the run there with
            status "interrupted", every finished step kept.

    Returns:
        `DynamicSolution` (status "failed" with every finished step kept when a step fails after
        ``max_cuts`` cuts, "interrupted" when ``stop`` asked); ``compile_seconds`` is the time
        before the time loop (`start`: the compilation of both programs on a first call).
    """
    import time as _time

    t0 = _time.perf_counter()
    st, k, (kin, strain, pot) = start(model, settings) if initial is None else initial
    compile_s = _time.perf_counter() - t0
    n_out_total = settings.n_steps // settings.every
    ok = jnp.asarray(True)
    lists = {key: [] for key in ("t", "q", "v", "iterations", "factorizations", "residual", "kinetic",
                                 "strain", "potential", "lam")}

    def record(t, z, v, its, nf, res, kin, strain, pot):
        q, lam = model.split(z)
        lists["t"].append(t), lists["q"].append(q), lists["v"].append(v), lists["lam"].append(lam)
        lists["iterations"].append(its), lists["factorizations"].append(nf), lists["residual"].append(res)
        lists["kinetic"].append(kin), lists["strain"].append(strain), lists["potential"].append(pot)

    if resume is None:
        record(np.asarray(st.t)[None], np.asarray(st.z)[None], np.asarray(st.v)[None],
               np.zeros(1, np.int32), np.zeros(1, np.int32), np.zeros(1), kin[None], strain[None], pot[None])
        done, total_its, total_nf = 0, 0, 0  # stored steps, Newton iterations, factorizations so far
    else:
        st = restart_state(resume)
        done = int(resume["stored"]) - 1
        total_its, total_nf = int(resume["iterations"]), int(resume["factorizations"])
    status, message = "success", ""
    t_last = float(np.asarray(st.t))
    while done < n_out_total:
        if stop is not None and stop():
            status = "interrupted"
            message = (f"stopped at t = {t_last:.6g} of {settings.end_time:g} after {done} of "
                       f"{n_out_total} stored time steps, on request; the steps so far are kept")
            break
        n_out = min(settings.chunk, n_out_total - done)
        st, ok, outs = run_chunk(model, st, ok, k, settings, jnp.int32(n_out))
        outs = jax.tree_util.tree_map(np.asarray, outs)
        n_good = int(np.sum(outs["status"] <= ROUNDOFF))
        sl = slice(0, n_good)
        record(outs["t"][sl], outs["z"][sl], outs["v"][sl], outs["iterations"][sl],
               outs["factorizations"][sl], outs["residual"][sl], outs["kinetic"][sl], outs["strain"][sl],
               outs["potential"][sl])
        done += n_good
        total_its += int(np.sum(outs["iterations"][sl]))
        total_nf += int(np.sum(outs["factorizations"][sl]))
        if on_chunk is not None and n_good:
            q, lam = model.split(outs["z"][sl])
            restart = {f: np.asarray(getattr(st, f)) for f in RESTART_FIELDS}
            restart.update(stored=done + 1, iterations=total_its, factorizations=total_nf)
            on_chunk({"t": outs["t"][sl], "q": q, "v": outs["v"][sl],
                      "joint_forces": tuple(np.asarray(k) * lam[:, j, : jt.n_constraints]
                                            for j, jt in enumerate(model.joints)),
                      "iterations": outs["iterations"][sl], "residual": outs["residual"][sl],
                      "kinetic": outs["kinetic"][sl], "strain": outs["strain"][sl],
                      "potential": outs["potential"][sl],
                      "restart": restart if n_good == n_out else None})
        t_last = float(outs["t"][n_good - 1]) if n_good else t_last
        if progress is not None:
            progress(t_last, settings.end_time)
        if n_good < n_out:
            status = "failed"
            message = (f"the time step after t = {t_last:.6g} failed: Newton did not converge even after "
                       f"{settings.max_cuts} step cuts. Try a smaller dt, a larger max_iterations or a "
                       f"smaller rho_inf.")
            break
    if status == "success":
        per = settings.every * max(n_out_total, 1)
        message = (f"integrated {settings.n_steps} steps to t = {settings.end_time:g} with "
                   f"{total_its} Newton iterations ({total_its / per:.2f} per step) and "
                   f"{total_nf} factorizations of the iteration matrix "
                   f"({total_nf / per:.2f} per step)")
    if not lists["t"]:  # resumed and stopped at once: no new step
        zn, zb = np.zeros((0, model.n_nodes, 6)), np.zeros((0, model.n_blocks, 6))
        record(np.zeros(0), zb, zn, np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0),
               np.zeros(0), np.zeros(0), np.zeros(0))
    lam = np.concatenate(lists["lam"])
    return DynamicSolution(
        time=np.concatenate(lists["t"]), q=np.concatenate(lists["q"]), v=np.concatenate(lists["v"]),
        iterations=np.concatenate(lists["iterations"]),
        factorizations=np.concatenate(lists["factorizations"]),
        residual=np.concatenate(lists["residual"]),
        kinetic=np.concatenate(lists["kinetic"]), strain=np.concatenate(lists["strain"]),
        potential=np.concatenate(lists["potential"]),
        joint_forces=tuple(np.asarray(k) * lam[:, j, : jt.n_constraints]
                           for j, jt in enumerate(model.joints)),
        status=status, message=message, compile_seconds=compile_s,
        run_seconds=_time.perf_counter() - t0 - compile_s,
    )


class Trajectory(SolverResult):
    """The stored steps of `dynamic_trajectory` (arrays; differentiable).

    Attributes (T = n_steps // every + 1 stored steps, the first at t = 0):
        t (T,), z (T, n_blocks, 6) = [q; λ], v (T, n, 6); status: `RESULTS` per stored step (T,)
        (the worst of its time steps; ``step_failed`` after a failed step, whose entries repeat
        the last good state); iterations, factorizations (T,) int32, residual (T,); kinetic,
        strain, potential (T,); k (the joints' scaling; joint forces are k λ).
    """

    t: jax.Array
    z: jax.Array
    v: jax.Array
    status: RESULTS
    iterations: jax.Array
    factorizations: jax.Array
    residual: jax.Array
    kinetic: jax.Array
    strain: jax.Array
    potential: jax.Array
    k: jax.Array


def dynamic_trajectory(model, settings: DynamicSettings, checkpoint_every: Optional[int] = None,
                       adjoint: Optional[str] = "implicit") -> Trajectory:
    """A transient solve as one traced program: ``jit``, ``vmap``, ``jax.grad`` and ``jax.jvp`` work.

    The integrator of `solve_dynamic` (every step a Newton solve), as a ``lax.scan`` over segments
    of ``checkpoint_every`` stored steps.

    ``adjoint`` chooses how the solve is differentiated:

    * ``"implicit"`` (default): every step's converged state is differentiated implicitly
      (`implicit_root`: one banded solve with the full tangent per step; reverse mode one
      transposed solve per step, i.e. a discrete adjoint sweep); the Newton iterations are never
      differentiated. A step is never cut (the time loop stays reverse-differentiable): a failed
      step ends the run.
    * ``None``: not reverse-differentiable; failed steps are cut as in `solve_dynamic` (a
      ``lax.while_loop``).

    **Memory of reverse mode** (the checkpointing rule): up to ``CHECKPOINT_ABOVE`` (200) stored
    steps the scan keeps every step's residuals (states and banded tangents; memory ∝ steps, no
    recomputation: a gradient costs about 2–2.5 forward solves). Beyond, the scan is cut into
    segments of S = ⌈√n_out⌉ stored steps, each a ``jax.checkpoint``: the forward pass keeps one
    state per segment, the backward pass recomputes one segment at a time, so peak memory is about
    ``(n_out / S) × state + S × every × step`` ∝ √steps, at the price of one more forward pass
    (about 3 forward solves per gradient). ``checkpoint_every`` sets S explicitly.

    Args:
        model: a `beamjax.model.Model` (float leaves may be tracers).
        settings: `DynamicSettings` (``dt`` must be concrete: it fixes the number of steps).
        checkpoint_every: stored steps per checkpointed segment (default: all of them up to
            ``CHECKPOINT_ABOVE`` stored steps, else ⌈√n_out⌉).
        adjoint: ``"implicit"`` or None (above).

    Returns:
        `Trajectory`.
    """
    if adjoint not in ADJOINTS:
        raise ValueError(f"adjoint = {adjoint!r} is invalid; choose one of {ADJOINTS}")
    cuts = adjoint is None
    n_out = settings.n_steps // settings.every
    if checkpoint_every is None:
        checkpoint_every = n_out if n_out <= CHECKPOINT_ABOVE else math.ceil(math.sqrt(n_out))
    elif int(checkpoint_every) != checkpoint_every or checkpoint_every < 1:
        raise ValueError(f"checkpoint_every = {checkpoint_every!r} is invalid: need an integer >= 1 "
                         f"(stored steps per checkpointed segment)")
    seg = min(int(checkpoint_every), n_out)
    return _trajectory(model, settings, n_out, seg, cuts)


@solver_jit
def _trajectory(model, settings: DynamicSettings, n_out: int, seg: int, cuts: bool) -> Trajectory:
    """The program of `dynamic_trajectory` (``n_out`` stored steps in segments of ``seg``; static
    ints), compiled once per structure when called outside a trace."""
    n_seg = math.ceil(n_out / seg)
    seg_settings = dataclasses.replace(settings, chunk=seg)
    st0, k = _initial_state(model, settings)

    def segment(carry, i):
        st, ok = carry
        st, ok, outs = _run_chunk(model, st, ok, k, seg_settings, n_out - i * seg, cuts)
        return (st, ok), outs

    if n_seg > 1:  # one segment: nothing to gain from recomputing it
        segment = jax.checkpoint(segment)

    _, outs = jax.lax.scan(segment, (st0, jnp.asarray(True)), jnp.arange(n_seg))
    outs = jax.tree_util.tree_map(lambda a: a.reshape((n_seg * seg,) + a.shape[2:])[:n_out], outs)
    kin0, strain0, pot0 = _energies(model, st0.t, st0.z, st0.v)
    first = {"t": st0.t, "z": st0.z, "v": st0.v, "iterations": jnp.int32(0), "factorizations": jnp.int32(0),
             "residual": jnp.zeros((), st0.t.dtype), "kinetic": kin0, "strain": strain0,
             "potential": pot0, "status": jnp.int32(0)}
    full = {key: jnp.concatenate([jnp.asarray(first[key])[None], outs[key]]) for key in first}
    full["status"] = from_code(full["status"])
    return Trajectory(k=k, **full)
