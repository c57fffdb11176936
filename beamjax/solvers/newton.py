"""One Newton–Raphson core for every nonlinear solve in beamjax (statics and each time step).

The loop is a ``lax.while_loop``: it jit-compiles once, runs under ``vmap``, and reports its outcome
as data (a `beamjax.solvers.status.RESULTS` status, the iteration count and the residual history),
never as an exception inside jit. The public solvers turn a failure status into a clear message at
the edge. The loop's carry is a `NewtonState`; its status is the int32 code of `RESULTS` (`RUNNING`
until the iterate is judged).

Each iteration solves the block-banded linear system with the O(N) factorisation of
`beamjax.linalg`, then takes the full Newton step or, if the residual grew, backtracks (halving the
step up to ``line_search`` times).

Convergence (docs/scenes.md, [analysis]): the relative residual ‖r‖ / ref ≤ ``tolerance``, where ``ref``
is supplied by the caller (‖f_ext‖ + ‖reactions‖ (+ ‖inertia‖)). A step whose residual stalls at the
floating-point floor above ``tolerance`` — the increment is at round-off size relative to the state
and no longer shrinks — is accepted with status ``RESULTS.roundoff`` (the achieved residual is
reported).
The floor so proven may be passed to the next solve of a sequence (``floor``: the time steps of a
transient, whose floor changes slowly): that solve accepts, with status ``roundoff``, an iterate
whose residual is within ``FLOOR_MARGIN`` times that floor, instead of proving it again with
iterations that cannot lower the residual any more.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Callable, Optional

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import linalg as _linalg
from .status import MAX_ITERATIONS, NONFINITE, RESULTS, ROUNDOFF, RUNNING, SUCCESS, SolverResult, from_code

# A stalled residual is accepted only below this relative level: above it, a stall is a failure.
_STALL_ACCEPT = 1e-5
# Modified Newton: an iteration with kept factors that lowers the residual by less than this
# factor asks for a new factorization (kept factors contract the residual by ~1e-2 per iteration
# in smooth motion; a rate this poor means the iteration matrix has changed too much).
_SLOW_CONTRACTION = 0.25
# A residual within this factor of the floor proven by an earlier solve is at the floor (the
# stalled residual fluctuates by ~ ±20 % from one iteration and one step to the next).
FLOOR_MARGIN = 2.0


NEWTON_METHODS = ("full", "modified")


@jax.custom_batching.custom_vmap
def _anywhere(flag):
    """``flag`` (a bool scalar) itself; under ``vmap`` its *unbatched* OR over the batch.

    A ``lax.cond`` on a batched predicate becomes a ``select`` that evaluates both branches for
    every design; on ``_anywhere(flag)`` it stays a conditional, so the expensive branch runs
    (for the whole batch at once) only in passes where some design needs it."""
    return flag


@_anywhere.def_vmap
def _anywhere_vmap(axis_size, in_batched, flag):
    return (jnp.any(flag) if in_batched[0] else flag), False


def _where(pred, fn: Callable, default):
    """``fn()`` where ``pred`` holds, else ``default`` (pytrees of one structure). Unbatched a
    ``lax.cond``; under ``vmap`` ``fn`` runs for the whole batch when ``pred`` holds for any
    design (`_anywhere`) and each design takes its own result."""
    return jax.lax.cond(_anywhere(pred),
                        lambda: jax.tree_util.tree_map(lambda a, b: jnp.where(pred, a, b), fn(), default),
                        lambda: default)


class NewtonResult(SolverResult):
    """Outcome of one Newton solve.

    Attributes:
        q: (n, 6) the solution (the last iterate on failure).
        status: `RESULTS` item: ``successful``, ``roundoff``, ``max_iterations`` or ``nonfinite``.
        iterations: int32, Newton iterations taken.
        factorizations: int32, iteration matrices evaluated and factored in this solve.
        residual: relative residual at ``q``.
        history: (max_iterations + 1,) relative residual per iteration (NaN past the end).
        factors: ``method="modified"``: the `beamjax.linalg.BandFactors` of the last iteration
            matrix factored, for the caller's next solve (``"full"``: None, not kept).
        factored: () bool, ``factors`` hold a factorization (always False for ``"full"``).
        floor: the round-off floor of the measured residual ‖r · scale‖ (absolute): the one this
            solve proved (a stall at round-off), else the ``floor`` it was given.
        fell_back: () bool, ``method="modified"``: factors given or kept did not do (rejected,
            slow or too many iterations) and the solve went on as full Newton.
    """

    q: jax.Array
    status: RESULTS
    iterations: jax.Array
    factorizations: jax.Array
    residual: jax.Array
    history: jax.Array
    factors: _linalg.BandFactors
    factored: jax.Array
    floor: jax.Array
    fell_back: jax.Array


class NewtonState(eqx.Module):
    """The carry of the Newton loop (`newton_solve`): the iterate, the trial point and the
    bookkeeping of the line search, of the kept factors and of the round-off floor.

    Attributes:
        q, r: the accepted iterate and its residual (n, 6).
        dq: the direction from ``q``; ``alpha``: the step fraction of the next trial point.
        halvings: line-search halvings of the current direction.
        slope: |Δqᵀ r(q)| of the current direction (measured residual; Crisfield's test).
        scale: row weights of the measured residual at the last trial (`newton_solve`, ``fn``).
        r_norm, residual: ‖r · scale‖ and ‖r · scale‖ / ref at ``q``.
        iterations: accepted iterations; ``code``: the status code (`RUNNING` while iterating).
        step_prev: ‖Δq‖ of the last accepted direction (the round-off test).
        first: the next trial is the initial point (not yet a Newton step).
        history: (max_iterations + 1,) relative residual per iteration.
        factors, factored: the kept factorization and whether it holds one (``"modified"``).
        fresh: the current direction comes from factors of the current iterate.
        chord: iterations with the current (kept) factors.
        factorizations: iteration matrices factored so far.
        want: the next pass factors the matrix at the iterate (``"modified"``).
        hard: the solve has fallen back to full Newton (kept factors did not do).
        floor: the round-off floor of ‖r · scale‖ known to this solve (0: none).
    """

    q: jax.Array
    r: jax.Array
    dq: jax.Array
    alpha: jax.Array
    halvings: jax.Array
    slope: jax.Array
    scale: jax.Array
    r_norm: jax.Array
    residual: jax.Array
    iterations: jax.Array
    code: jax.Array
    step_prev: jax.Array
    first: jax.Array
    history: jax.Array
    factors: Optional[_linalg.BandFactors]
    factored: jax.Array
    fresh: jax.Array
    chord: jax.Array
    factorizations: jax.Array
    want: jax.Array
    hard: jax.Array
    floor: jax.Array


def newton_solve(
    fn: Callable,
    q0: jax.Array,
    *,
    bandwidth: int,
    tolerance: float,
    max_iterations: int,
    line_search: int = 4,
    state_scale: jax.Array = 1.0,
    method: str = "full",
    refactor_after: int = 3,
    factors: Optional[_linalg.BandFactors] = None,
    factored=False,
    floor=None,
) -> NewtonResult:
    """Solve r(q) = 0 by Newton–Raphson (full or modified) with backtracking.

    The Newton function is traced once per kind of use: every pass of the loop evaluates it at a
    trial point ``q + α Δq``; a trial that improves (or the last allowed halving) is accepted and
    gives the next direction, otherwise α is halved. A trial improves when it lowers ‖r‖ or the slope
    |Δqᵀ r(q + αΔq)| below 0.8 |Δqᵀ r(q)| (Crisfield's test).

    Methods (``method``, static):

    * ``"full"``: residual and iteration matrix are evaluated at every trial point (sharing
      their work), the matrix is factored where a direction is needed (quadratic convergence).
    * ``"modified"``: the trials evaluate the residual alone, and
      the factors are kept — across the iterations of this solve and, passed in
      as ``factors``, from earlier solves (the time steps before) — and the matrix is evaluated
      and factored anew at the current iterate only when (a) no factors are available, (b) a
      direction from kept factors did not lower the residual (that trial is rejected: no line
      search with stale factors), (c) it lowered the residual by less than a factor 4
      (``_SLOW_CONTRACTION``), or (d) ``refactor_after`` iterations of this solve used the same
      factors without converging — unless the last contraction ‖r_k‖ / ‖r_{k−1}‖, repeated once,
      would reach the tolerance (then one more iteration with them, at most one). After (b)–(d)
      the solve goes on as full Newton (a hard step gets quadratic convergence back).
      Convergence is judged on the true residual, so the converged state meets the same
      tolerance; what changes is the cost: residual evaluations and back-substitutions instead
      of tangents and factorizations.

    Args:
        fn: ``fn(q, matrix)`` with q (n, 6) and ``matrix`` a static bool -> ``(r, band, ref,
            scale)``: the residual r (n, 6) whose root is sought (the right-hand side of the
            linear solves), its iteration matrix band (n, 2w+1, 6, 6) ≈ ∂r/∂q (None when
            ``matrix`` is False: then nothing of it need be computed), the reference norm of the
            relative residual, and row weights (n,) of the *measured* residual
            ``r * scale[:, None]`` (convergence is ``‖r · scale‖ / ref ≤ tolerance``). Pure.
        q0: (n, 6) initial iterate.
        bandwidth: the block half-bandwidth w of the band (static int).
        tolerance: target relative residual.
        max_iterations: static cap on accepted Newton iterations.
        line_search: static number of step halvings allowed when the residual grows (directions
            from fresh factors only).
        state_scale: scalar size of the state (e.g. a model length) for the round-off test.
        method: ``"full"`` or ``"modified"`` (static).
        refactor_after: (d) above, static int >= 1 (``"modified"`` only).
        factors: factors of an earlier iteration matrix of the same shape, reused by
            ``"modified"`` while ``factored`` is true (ignored by ``"full"``).
        factored: bool (may be traced): ``factors`` hold a factorization.
        floor: round-off floor of the measured residual ‖r · scale‖ proven by an earlier solve
            of the same model (`NewtonResult.floor`; None or 0: none): an accepted iterate whose
            residual is at most ``FLOOR_MARGIN`` times this (and at most ``_STALL_ACCEPT``
            relative) ends the solve with status ``RESULTS.roundoff``.

    Returns:
        `NewtonResult`.
    """
    if method not in NEWTON_METHODS:
        raise ValueError(f"newton = {method!r} is invalid; choose one of {', '.join(NEWTON_METHODS)}")
    if int(refactor_after) != refactor_after or refactor_after < 1:
        raise ValueError(f"refactor_after = {refactor_after!r} is invalid: need an integer >= 1")
    dtype = q0.dtype
    eps = jnp.finfo(dtype).eps
    modified = method == "modified"
    if not modified:  # full Newton carries no factors between its passes
        factors, factored = None, False
    elif factors is None:
        factors, factored = _linalg.empty_factors(q0.shape[0], bandwidth, q0.shape[1], dtype), False

    def trial(s: NewtonState) -> NewtonState:
        """One pass: the residual at the trial point, its acceptance, the status, and the next
        direction from the current factors (or a request ``want`` to factor at the iterate)."""
        q_t = s.q + s.alpha * s.dq
        r, band, ref, scale = fn(q_t, not modified)
        rm = r * scale[:, None]
        rn = jnp.linalg.norm(rm)
        finite = jnp.isfinite(rn) & jnp.all(jnp.isfinite(q_t))
        # accept a trial that lowers the residual norm, or that lowers the energy-like slope
        # |Δqᵀ r(q + αΔq)| below 0.8 |Δqᵀ r(q)| (Crisfield's line-search test: a residual norm
        # mixes forces of very different stiffness, e.g. the axial residual of a slender beam)
        slope = jnp.abs(jnp.vdot(s.dq, rm))
        improved = finite & ((rn <= s.r_norm) | (slope <= 0.8 * s.slope))
        # the direction that led here: at round-off size it cannot be judged by the residual
        dqn = jnp.linalg.norm(s.dq)
        q_norm = jnp.linalg.norm(q_t) + state_scale * jnp.sqrt(q_t.size)
        tiny = ~s.first & (dqn <= 1e3 * eps * q_norm)
        # a direction from kept (stale) factors must lower the residual, else it is rejected and
        # the matrix is factored at the current iterate (no line search on a stale direction)
        stale = ~s.first & ~s.fresh
        reject = stale & ~(finite & ((rn < s.r_norm) | tiny))
        accept = s.first | jnp.where(stale, ~reject, improved | (finite & tiny) | (s.halvings >= line_search))
        it = s.iterations + jnp.where(accept & ~s.first, 1, 0)
        res = rn / ref
        # at the floor: the increment is at round-off size and no longer shrinking (proven), or
        # the residual is at the floor that an earlier solve proved (known)
        at_floor = tiny & (dqn >= 0.25 * s.step_prev)
        known_floor = rn <= FLOOR_MARGIN * s.floor
        status = jnp.where(
            ~finite & accept,
            NONFINITE,
            jnp.where(
                accept & (res <= tolerance),
                SUCCESS,
                jnp.where(
                    accept & (at_floor | known_floor) & (res <= _STALL_ACCEPT),
                    ROUNDOFF,
                    jnp.where(accept & (it >= max_iterations), MAX_ITERATIONS, RUNNING),
                ),
            ),
        ).astype(jnp.int32)
        need_dir = (accept & (status < 0)) | reject
        chord = s.chord + jnp.where(accept & ~s.first, 1, 0)
        if modified:
            slow = stale & accept & (rn > _SLOW_CONTRACTION * s.r_norm)
            # (d) unless the contraction just observed (linear: kept factors) predicts convergence
            # at the next iteration (one more back-substitution instead of a factorization)
            converges_next = (stale & accept & (rn * rn <= tolerance * ref * s.r_norm)
                              & (chord == refactor_after))
            # the kept factors do not do
            failing = reject | slow | ((chord >= refactor_after) & ~converges_next)
            want = need_dir & (~s.factored | failing | s.hard)
            hard = s.hard | (need_dir & failing)
        else:
            want, hard = jnp.zeros((), bool), s.hard
        q_b = jnp.where(accept, q_t, s.q)
        r_b = jnp.where(accept, r, s.r)

        def direction(F):
            return -_linalg.band_solve(F, r_b.reshape(-1)).reshape(q_t.shape)

        if modified:  # from the kept factors
            dq_new = _where(need_dir & ~want, lambda: direction(s.factors), s.dq)
        else:  # from the matrix at the accepted trial (a new direction follows an accepted trial);
            # the factors are not carried (a copy of them per pass costs more than it is worth).
            # Almost every pass needs it, so a batch-wide conditional would save nothing: under
            # vmap this is a select
            dq_new = jax.lax.cond(need_dir, lambda: direction(_linalg.band_factor(band)), lambda: s.dq)
        return NewtonState(
            q=q_b,
            r=r_b,
            dq=dq_new,
            alpha=jnp.where(accept | reject, jnp.ones((), dtype), 0.5 * s.alpha),
            halvings=jnp.where(accept | reject, 0, s.halvings + 1),
            slope=jnp.where(need_dir & ~want, jnp.abs(jnp.vdot(dq_new, r_b * scale[:, None])), s.slope),
            scale=scale,
            r_norm=jnp.where(accept, rn, s.r_norm),
            residual=jnp.where(accept, res, s.residual),
            iterations=it,
            code=status,
            step_prev=jnp.where(accept & ~s.first, dqn, s.step_prev),
            first=jnp.zeros((), bool),
            history=s.history.at[it].set(jnp.where(accept, res, s.history[it])),
            factors=s.factors,
            factored=s.factored,
            fresh=jnp.where(need_dir, not modified, s.fresh),
            chord=chord,
            factorizations=s.factorizations + jnp.where(need_dir & (not modified), 1, 0),
            want=want,
            hard=hard,
            floor=jnp.where((status == ROUNDOFF) & at_floor & ~known_floor, rn, s.floor),
        )

    def factor(s: NewtonState):
        """The iteration matrix at the iterate, factored, and the Newton direction from it."""
        F = _linalg.band_factor(fn(s.q, True)[1])
        return F, -_linalg.band_solve(F, s.r.reshape(-1)).reshape(s.q.shape)

    def body(s: NewtonState) -> NewtonState:
        if not modified:
            return trial(s)
        # the matrix is evaluated inside a conditional (it runs rarely): a second loop would
        # compile the residual twice. Under vmap the factorization runs for the whole batch when
        # any design asks for it, and then every design whose next direction is not yet taken
        # (no line search under way) takes the fresh factors too: the designs stay in step,
        # refactoring in the same passes instead of one after another
        fresh_ok = s.want | ((s.halvings == 0) & ~s.first & (s.code < 0))
        want = fresh_ok & _anywhere(s.want)
        F, dq = _where(want, lambda: factor(s), (s.factors, s.dq))
        slope = jnp.abs(jnp.vdot(dq, s.r * s.scale[:, None]))
        return trial(dataclasses.replace(
            s, factors=F, dq=dq, slope=jnp.where(want, slope, s.slope), factored=s.factored | want,
            fresh=s.fresh | want, chord=jnp.where(want, 0, s.chord),
            factorizations=s.factorizations + jnp.where(want, 1, 0), want=jnp.zeros((), bool)))

    init = NewtonState(
        q=q0,
        r=jnp.zeros_like(q0),
        dq=jnp.zeros_like(q0),
        alpha=jnp.ones((), dtype),
        halvings=jnp.int32(0),
        slope=jnp.asarray(jnp.inf, dtype),
        scale=jnp.ones(q0.shape[0], dtype),
        r_norm=jnp.asarray(jnp.inf, dtype),
        residual=jnp.asarray(jnp.inf, dtype),
        iterations=jnp.int32(0),
        code=jnp.int32(RUNNING),
        step_prev=jnp.asarray(jnp.inf, dtype),
        first=jnp.ones((), bool),
        history=jnp.full((max_iterations + 1,), jnp.nan, dtype),
        factors=factors,
        factored=jnp.asarray(factored, bool),
        fresh=jnp.zeros((), bool),
        chord=jnp.int32(0),
        factorizations=jnp.int32(0),
        want=jnp.zeros((), bool),
        hard=jnp.zeros((), bool),
        floor=jnp.zeros((), dtype) if floor is None else jnp.asarray(floor, dtype),
    )
    s = jax.lax.while_loop(lambda s: s.code < 0, body, init)
    return NewtonResult(q=s.q, status=from_code(s.code), iterations=s.iterations,
                        factorizations=s.factorizations, residual=s.residual, history=s.history,
                        factors=s.factors, factored=s.factored, floor=s.floor, fell_back=s.hard)


# ----------------------------------------------------------------------------------------------
# implicit differentiation of a converged root
# ----------------------------------------------------------------------------------------------


def stop_gradient(tree):
    """``lax.stop_gradient`` on every inexact array of a pytree (other leaves pass through)."""
    return jax.tree_util.tree_map(lambda x: jax.lax.stop_gradient(x) if eqx.is_inexact_array(x) else x, tree)


def implicit_root(system: Callable, z: jax.Array, args) -> jax.Array:
    """``z``, a root of ``system(z, args)[0]``, made differentiable in ``args`` by the implicit
    function theorem: ``dz = -J⁻¹ (∂r/∂args · dargs)`` with ``J = ∂r/∂z`` at the root.

    The Newton iterations that found ``z`` are never differentiated (``z`` enters through
    ``lax.stop_gradient``). The rule is a ``jax.custom_jvp``: forward mode costs one ``jvp`` of the
    residual and one O(N) banded solve with the exact tangent at the root; reverse mode (JAX
    transposes the rule) one ``vjp`` of the residual and one transposed banded solve
    (`beamjax.linalg.solve`, ``custom_linear_solve``). Nothing is computed when nothing is
    differentiated.

    Args:
        system: ``system(z, args) -> (r, band, ...)``: the residual (n_blocks, 6) and its *exact*
            block-banded Jacobian ∂r/∂z (n_blocks, 2w+1, 6, 6) — e.g. `constrained_system` with
            the full tangents, whatever approximate iteration matrix found the root.
        z: (n_blocks, 6) the converged root.
        args: pytree of the inputs that ``r`` depends on (models, states, loads, time step, ...).

    Returns:
        ``z`` (same value) with derivatives with respect to ``args``.
    """
    dynamic, static = eqx.partition(args, eqx.is_array)

    def residual_system(zz, dyn):
        return system(zz, eqx.combine(dyn, static))

    return _implicit_root(residual_system, jax.lax.stop_gradient(z), dynamic)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _implicit_root(system, z, dynamic):
    return z


@_implicit_root.defjvp
def _implicit_root_jvp(system, primals, tangents):
    z, dynamic = primals
    _, d_dynamic = tangents  # z is a stop_gradient value: its tangent is zero
    _, dr = jax.jvp(lambda d: system(z, d)[0], (dynamic,), (d_dynamic,))
    band = jax.lax.stop_gradient(system(z, dynamic)[1])
    dz = _linalg.solve(band, -dr.reshape(z.shape))
    return z, dz
