"""Bounded, constrained minimisation of a response: a projected L-BFGS from one or many starts.

The method (a projected quasi-Newton method with an active set, after Bertsekas' two-metric
projection and L-BFGS-B):

* **Scaled variables.** Each scalar variable x_i is optimised as z_i = x_i / s_i, with s_i its
  period (periodic variables), the width of its box (bounded ones), else ``max(|x_i⁰|, 1)``, so
  that one unit of z is "the whole range" of every variable.
* **Periodic variables.** Ply angles (key paths ``laminates.<name>.angles``) have period 180°
  (θ and θ + 180° are the same ply); any variable may be declared periodic with
  :class:`Variable`. A periodic variable whose box spans a whole period is not bounded at all: its
  box is only the interval its values are reported in (wrapped after each step), so the box's ends
  are ordinary points. Clipping a ply angle to ±90° instead would stop it where the periodic
  objective has zero slope, a false stationary point. A box narrower than a period is a real bound.
* **Direction.** The gradient restricted to the free variables (a variable at a bound whose
  gradient pushes outward is held), the L-BFGS two-loop recursion on it (memory ``memory``,
  curvature pairs with sᵀy > 0 only, initial scaling sᵀy / yᵀy), restricted to the free variables
  again. Without a curvature pair, or when the result is not a descent direction, the projected
  steepest descent, scaled to a step of ``initial_step`` (in z) along its largest component.
* **Projected line search.** Trials on the projected path z(α) = P(z + α d), α = 1, 1/2, 1/4, …,
  each accepted only if it satisfies the sufficient-decrease test on the projected step,
  f(z(α)) ≤ f(z) + c₁ ∇fᵀ(z(α) − z) with ∇fᵀ(z(α) − z) < 0, and f(z(α)) < f(z): every accepted
  iterate lies in the box and lowers the objective. When the quasi-Newton direction finds no such
  point in ``max_backtracks`` halvings, the projected steepest-descent path is searched (and the
  memory is reset); when that fails too, the run stops at the point it has ("no decrease").
  A trial whose solve fails (a Newton step that does not converge) has an infinite objective and
  is rejected like any other.
* **Convergence.** First order: the projected gradient in z, ‖P(∇f)‖∞ ≤ ``gtol`` · max(|f|, |f⁰|)
  (a change of the variables by their whole range would change f by less than a fraction ``gtol``).
  A first-order point is then **verified** by probing f at ±``probe`` along every coordinate and
  two random directions (projected into the box): if a probe is lower by more than
  ``probe_tol`` · max(|f|, |f⁰|), the point is a saddle or a maximum, not a minimum, and the run
  continues from the lowest probe (memory reset; at most ``max_escapes`` times); otherwise the run
  has converged. A run also stops, not converged, when the objective stalls (two changes in a row
  below ``rtol`` · max(|f|, |f⁰|) without the first-order test), at ``max_steps``, or when the
  objective is not finite. The result is always the best design seen, never worse than the start.
* **Constraints** ``lower <= fn(results, scene) <= upper`` (:class:`Constraint`), by an augmented
  Lagrangian (Powell–Hestenes–Rockafellar): with the scaled constraints c = g / scale (g <= 0
  feasible) the function minimised is ``f / |f⁰| + Σ_j (max(0, λ_j + μ c_j)² − λ_j²) / (2μ)``, a
  bound-constrained problem that the projected L-BFGS above solves (to its first-order test);
  then λ ← max(0, λ + μ c), and μ ← 10 μ when the violation ``‖max(c, −λ/μ)‖∞`` fell by less than a
  factor 4. A run has converged when a subproblem converged with a violation below ``ctol``; its
  result is the feasible iterate (max c <= ctol) of lowest objective. Every evaluation solves the
  scene once (and once more for each constraint with its own ``analysis``); the gradients of the
  objective and every constraint come from one reverse (or forward) pass.
* **Many starts.** ``starts = K`` optimises K designs at once: one compiled step program,
  ``jax.vmap``-ed over the starts, each start with its own memory, line search and stopping
  (a stopped start is carried along unchanged). Laminate problems are multimodal; the best
  converged run is returned, with every run's history.

Every iteration costs one gradient (reverse or forward mode, ``mode``) and the line search's
objective values (one per trial: a forward solve each). The probes of a verification are separate
evaluations of a compiled objective.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import time
from typing import Callable, Mapping, Optional, Sequence, Union

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from .._config import solver_jit
from ..api import solve
from ..scene import Scene
from .gradients import converged as all_converged, gradient_transform, scalar_objective, set_many

__all__ = ["optimize", "Variable", "Constraint", "OptimizeResult", "OptimizeRun", "PLY_ANGLE_PERIOD"]

PLY_ANGLE_PERIOD = 180.0
"""Period of a ply angle in degrees: θ and θ + 180° describe the same ply."""

_PLY_ANGLE_PATH = re.compile(r"^laminates\.[^.]+\.angles$")

# line search and stopping constants (dimensionless, in the scaled variables z)
_C1 = 1e-4          # sufficient-decrease constant of the Armijo test
_CURVATURE = 1e-10  # a pair (s, y) enters the L-BFGS memory only if sᵀy > _CURVATURE ‖s‖ ‖y‖
_DESCENT = 1e-12    # a direction d is a descent direction only if gᵀd < -_DESCENT ‖g‖ ‖d‖
_EXPAND = 4.0       # an accepted first trial whose decrease is >= _EXPAND_RATIO of its linear
_EXPAND_RATIO = 0.9  # prediction is followed by trials _EXPAND times longer while they are lower


@dataclasses.dataclass(frozen=True)
class Variable:
    """How one design variable may move.

    Attributes:
        lower, upper: bounds (scalars or arrays of the variable's shape; None = unbounded side).
        period: the variable's period (its objective is unchanged by adding it), or None.
            "auto" (default): ``PLY_ANGLE_PERIOD`` for ply-angle key paths
            (``laminates.<name>.angles``), else None. A periodic variable whose box spans at least
            one period is unbounded; the box only says where its values are reported.
        scale: the variable's typical range (default: its period, else its box width, else
            ``max(|start|, 1)``); the optimiser works in ``x / scale``.
    """

    lower: Union[float, np.ndarray, None] = None
    upper: Union[float, np.ndarray, None] = None
    period: Union[float, str, None] = "auto"
    scale: Union[float, np.ndarray, None] = None


@dataclasses.dataclass(frozen=True)
class Constraint:
    """An inequality constraint ``lower <= fn(results, scene) <= upper`` (one side given).

    Attributes:
        fn: ``fn(results, scene) -> scalar or array`` (each element constrained), or
            ``fn(results)``; ``scene`` is the scene of the design being evaluated (e.g. for its
            section masses: ``scene.sections()["box"].mass()[0]``).
        upper, lower: the bound (exactly one).
        analysis: None: ``fn`` reads the results of the optimised scene's own solve; a table such
            as ``{"kind": "modal", "modes": 2}`` (or the string "modal"): ``fn`` reads the results
            of the same design solved with this ``[analysis]`` instead (a natural frequency bound
            alongside a static objective).
        scale: the constraint's typical size (default: ``|bound|``, else ``max(|fn| at the start, 1)``);
            the constraint enters the method as ``(fn − upper) / scale`` (or ``(lower − fn) / scale``).
        name: a label for reports (default ``"constraint <i>"``).
    """

    fn: Callable
    upper: Optional[float] = None
    lower: Optional[float] = None
    analysis: Union[Mapping, str, None] = None
    scale: Optional[float] = None
    name: str = ""


class OptimizeRun(eqx.Module):
    """One start's run.

    Attributes:
        x: name -> the best design of this run (numpy): the last accepted iterate without
            constraints; with constraints the feasible iterate of lowest objective (the least
            infeasible one when none is feasible).
        history: (iterations + 1,) objective per accepted iterate, the start first (non-increasing
            without constraints).
        grad_norm: (iterations + 1,) ‖projected gradient‖∞ of the minimised function (the objective,
            or the augmented Lagrangian) in scaled variables per iterate.
        x_history: name -> (iterations + 1, ...) the iterates.
        constraint_history: (iterations + 1, m) the constraints ``g`` per iterate (``g <= 0``
            feasible, in their own units: ``fn − upper`` or ``lower − fn``); m = 0 without.
        converged: whether the run ended at a verified first-order point (with constraints: of the
            augmented Lagrangian, feasible and complementary; see the module docstring).
        message: how it stopped.
        evaluations: objective evaluations (line-search trials and verification probes).
        gradients: gradient evaluations (one per iteration).
        escapes: how many times a stationary point that is not a minimum was left.
        multipliers: (m,) Lagrange multipliers of the scaled constraints at the end.
        best: index of ``x`` in the history.
    """

    x: dict
    history: np.ndarray
    grad_norm: np.ndarray
    x_history: dict
    constraint_history: np.ndarray
    multipliers: np.ndarray
    converged: bool = eqx.field(static=True)
    message: str = eqx.field(static=True)
    evaluations: int = eqx.field(static=True)
    gradients: int = eqx.field(static=True)
    escapes: int = eqx.field(static=True)
    best: int = eqx.field(static=True)


class OptimizeResult(eqx.Module):
    """Outcome of :func:`optimize`: the best run's design and history, and every run.

    Attributes:
        scene: the scene with the best design set (``scene.to_toml()`` writes it out).
        x: name -> the best design (numpy).
        history, grad_norm, x_history: of the best run (see :class:`OptimizeRun`).
        constraints: name -> the constraint's value ``g`` at the best design (``<= 0`` feasible).
        active: name -> whether the constraint is active there (``|g| <= ctol · scale``, or a
            positive multiplier).
        converged: whether the best run converged.
        message: how the best run stopped, with its objective from start to end.
        seconds: wall time (compilation included).
        runs: every start's :class:`OptimizeRun`, in the order of the starts.
        best: index of the best run in ``runs``.
    """

    scene: Scene
    x: dict
    history: np.ndarray
    grad_norm: np.ndarray
    x_history: dict
    runs: tuple
    constraints: dict
    active: dict
    converged: bool = eqx.field(static=True)
    message: str = eqx.field(static=True)
    seconds: float = eqx.field(static=True)
    best: int = eqx.field(static=True)

    def report(self) -> str:
        """The outcome in words: the message, the design, every constraint and whether active."""
        lines = [self.message]
        lines += [f"  {p} = {np.round(np.asarray(v), 6).tolist()}" for p, v in self.x.items()]
        for name, g in self.constraints.items():
            state = "active" if self.active[name] else ("satisfied" if g <= 0 else "VIOLATED")
            lines.append(f"  {name}: g = {g:.6g} ({state})")
        return "\n".join(lines)


@dataclasses.dataclass(frozen=True)
class _Space:
    """The flat, scaled design space: per scalar component (n,) numpy arrays."""

    lower: np.ndarray    # bounds in z (±inf where unbounded or wrapped)
    upper: np.ndarray
    origin: np.ndarray   # start of the reporting interval in z of wrapped components (0 elsewhere)
    period: np.ndarray   # period in z of wrapped components (0 elsewhere)
    scale: np.ndarray    # x = z * scale
    unravel: Callable    # flat x (n,) -> name -> array

    def project(self, z):
        """Clip to the bounds (wrapped components are unbounded)."""
        return jnp.clip(z, self.lower, self.upper)

    def wrap(self, z):
        """Wrapped components into [origin, origin + period); the others unchanged."""
        wrapped = self.origin + jnp.mod(z - self.origin, jnp.where(self.period > 0, self.period, 1.0))
        return jnp.where(self.period > 0, wrapped, z)

    def to_x(self, z):
        return self.unravel(jnp.asarray(z) * self.scale)


def _as_variable(name: str, spec) -> Variable:
    if isinstance(spec, Variable):
        return spec
    if spec is None:
        return Variable()
    try:
        lo, hi = spec
    except (TypeError, ValueError):
        raise ValueError(f"variables[{name!r}]: give (lower, upper), None (unbounded) or "
                         f"beamjax.design.Variable(...); got {spec!r}") from None
    return Variable(lower=lo, upper=hi)


def _space(x0: Mapping[str, jax.Array], variables: Mapping[str, Variable]) -> tuple[_Space, np.ndarray]:
    """The design space of ``variables`` and the scaled start z⁰ (n,) (wrapped and clipped)."""
    flat0, unravel = ravel_pytree({p: jnp.asarray(v, jnp.float64) for p, v in x0.items()})
    parts = {k: {} for k in ("lower", "upper", "origin", "period", "scale")}
    for name, var in variables.items():
        x = np.asarray(x0[name], float)
        shape = x.shape
        lo = np.broadcast_to(np.asarray(-np.inf if var.lower is None else var.lower, float), shape)
        hi = np.broadcast_to(np.asarray(np.inf if var.upper is None else var.upper, float), shape)
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo >= hi):
            raise ValueError(f"variables[{name!r}]: bounds need lower < upper, "
                             f"got ({var.lower}, {var.upper})")
        period = var.period
        if period == "auto":
            period = PLY_ANGLE_PERIOD if _PLY_ANGLE_PATH.match(name) else None
        if period is not None and not (np.isfinite(float(period)) and float(period) > 0):
            raise ValueError(f"variables[{name!r}]: period = {period!r}; need a positive number or None")
        width = hi - lo
        if period is not None:
            period = float(period)
            # a box of at least one period bounds nothing; without any box, report in [-P/2, P/2)
            wrapped = (width >= period * (1 - 1e-12)) | (np.isinf(lo) & np.isinf(hi))
        else:
            wrapped = np.zeros(shape, bool)
        if var.scale is not None:
            scale = np.broadcast_to(np.asarray(var.scale, float), shape)
            if not np.all(np.isfinite(scale) & (scale > 0)):
                raise ValueError(f"variables[{name!r}]: scale = {var.scale!r}; need positive numbers")
        else:
            scale = np.where(np.isfinite(width), width, np.maximum(np.abs(x), 1.0))
            if period is not None:
                scale = np.where(wrapped, period, scale)
        origin = np.where(wrapped, np.where(np.isfinite(lo), lo, -0.5 * (period or 0.0)), 0.0)
        parts["lower"][name] = np.where(wrapped, -np.inf, lo / scale)
        parts["upper"][name] = np.where(wrapped, np.inf, hi / scale)
        parts["origin"][name] = origin / scale
        parts["period"][name] = np.where(wrapped, (period or 0.0) / scale, 0.0)
        parts["scale"][name] = np.asarray(scale, float)
    # flattened in the order of ravel_pytree (a dict's sorted keys), as the iterates are
    cat = {k: np.asarray(ravel_pytree({p: jnp.asarray(a, jnp.float64) for p, a in v.items()})[0])
           for k, v in parts.items()}
    space = _Space(unravel=unravel, **cat)
    z0 = np.asarray(space.wrap(space.project(np.asarray(flat0) / cat["scale"])))
    return space, z0


class _State(eqx.Module):
    """One start's optimiser state (all arrays; vmapped over the starts)."""

    z: jax.Array          # (n,) current iterate (scaled, wrapped)
    s_prev: jax.Array     # (n,) the step that led to z (unwrapped)
    g_prev: jax.Array     # (n,) gradient at the previous iterate
    has_prev: jax.Array   # () bool: s_prev, g_prev hold a step
    S: jax.Array          # (m, n) L-BFGS steps, newest last
    Y: jax.Array          # (m, n) gradient changes
    valid: jax.Array      # (m,) bool
    active: jax.Array     # () bool: this start is still running
    opt_state: object     # state of a user's optax optimiser (None for L-BFGS)


def _two_loop(q, S, Y, valid):
    """H q by the L-BFGS two-loop recursion over the valid pairs (newest last); q if none."""
    sy = jnp.sum(S * Y, axis=1)
    rho = jnp.where(valid, 1.0 / jnp.where(valid, sy, 1.0), 0.0)
    m = S.shape[0]
    alpha = [None] * m
    for i in reversed(range(m)):
        alpha[i] = rho[i] * jnp.dot(S[i], q)
        q = q - alpha[i] * Y[i]
    yy = jnp.sum(Y[-1] * Y[-1])
    gamma = jnp.where(valid[-1], sy[-1] / jnp.where(valid[-1], yy, 1.0), 1.0)
    r = gamma * q
    for i in range(m):
        beta = rho[i] * jnp.dot(Y[i], r)
        r = r + S[i] * (alpha[i] - beta)
    return r


def _make_step(fz: Callable, vgz: Callable, space: _Space, opt, extra_args: bool, initial_step: float,
               max_backtracks: int):
    """The step of one start: merit value and gradient at z, a direction, the projected line search.

    ``fz(z, p)`` is the merit (the objective, or the augmented Lagrangian with parameters p);
    ``vgz(z, p) -> ((F, (f, g)), ∇F)`` adds the objective and constraints at z. Returns
    ``step(state, p) -> (state', info)`` with info: F, ‖P∇F‖∞, f and g at z, the line-search outcome
    (0: quasi-Newton direction accepted, 1: steepest descent accepted, 2: no decrease found) and the
    number of trials.
    """
    lower, upper = jnp.asarray(space.lower), jnp.asarray(space.upper)

    def step(st: _State, p):
        (f, aux), g = vgz(st.z, p)
        # memory update with the step that led here (wrapping does not change s: it is carried)
        y = g - st.g_prev
        sy = jnp.dot(st.s_prev, y)
        good = st.has_prev & (sy > _CURVATURE * jnp.linalg.norm(st.s_prev) * jnp.linalg.norm(y))
        S = jnp.where(good, jnp.concatenate([st.S[1:], st.s_prev[None]]), st.S)
        Y = jnp.where(good, jnp.concatenate([st.Y[1:], y[None]]), st.Y)
        valid = jnp.where(good, jnp.concatenate([st.valid[1:], jnp.ones((1,), bool)]), st.valid)

        held = ((st.z <= lower) & (g > 0)) | ((st.z >= upper) & (g < 0))
        pg = jnp.where(held, 0.0, g)
        pg_inf = jnp.max(jnp.abs(pg))
        d_sd = -pg * (initial_step / jnp.where(pg_inf > 0, pg_inf, 1.0))
        if opt is None:
            d = -jnp.where(held, 0.0, _two_loop(pg, S, Y, valid))
            d = jnp.where(jnp.any(valid), d, d_sd)
            opt_state = st.opt_state
        else:
            x, gx = space.to_x(st.z), space.to_x(g / space.scale ** 2)  # to_x multiplies by scale
            kwargs = dict(value=f, grad=gx, value_fn=lambda xx: fz(ravel_pytree(xx)[0] / space.scale, p)) \
                if extra_args else {}
            updates, opt_state = opt.update(gx, st.opt_state, x, **kwargs)
            d = jnp.where(held, 0.0, ravel_pytree(updates)[0] / space.scale)
        gd = jnp.dot(pg, d)
        qn_ok = gd < -_DESCENT * jnp.linalg.norm(pg) * jnp.linalg.norm(d)
        d = jnp.where(qn_ok, d, d_sd)
        phase0 = jnp.where(qn_ok, 0, 1)

        def trial(alpha, phase):
            direction = jnp.where(phase == 0, d, d_sd)
            zt = space.project(st.z + alpha * direction)
            ft = fz(zt, p)
            predicted = jnp.dot(g, zt - st.z)
            ok = jnp.isfinite(ft) & (ft < f) & (predicted < 0) & (ft <= f + _C1 * predicted)
            # decrease against its linear prediction: near 1 (or above) the step is far too short
            linear = (f - ft) >= _EXPAND_RATIO * (-predicted)
            reach = jnp.max(jnp.abs(_EXPAND * alpha * direction)) <= 1.0
            return zt, ft, ok, linear & reach

        # carry: alpha, phase (0: quasi-Newton, 1: steepest descent, 2: no decrease), tries in the
        # phase, best point and value, found, expanding, finished, trials
        def cond(c):
            return st.active & jnp.isfinite(f) & (pg_inf > 0) & ~c[7] & (c[1] < 2)

        def body(c):
            alpha, phase, tries, zb, fb, found, expanding, _, total = c
            zt, ft, ok, grow = trial(alpha, phase)
            tries = tries + 1
            # backtracking: accept the first trial that passes; expand only from a first trial
            accept = ~found & ok
            exhausted = ~found & ~ok & (tries >= max_backtracks)
            # expanding: keep a longer step while it is lower still
            better = found & ok & (ft < fb)
            take = accept | better
            zb, fb = jnp.where(take, zt, zb), jnp.where(take, ft, fb)
            keep_growing = take & grow & ((tries == 1) | expanding)
            finished = (found & ~better) | (take & ~keep_growing)
            alpha = jnp.where(keep_growing, _EXPAND * alpha,
                              jnp.where(exhausted, 1.0, 0.5 * alpha))
            phase = jnp.where(exhausted, phase + 1, phase)
            tries = jnp.where(exhausted, 0, tries)
            return alpha, phase, tries, zb, fb, found | accept, keep_growing, finished, total + 1

        false = jnp.asarray(False)
        init = (jnp.asarray(1.0, st.z.dtype), phase0, jnp.asarray(0), st.z, f, false, false, false,
                jnp.asarray(0))
        _, phase, _, zt, _, ok, _, _, total = jax.lax.while_loop(cond, body, init)
        outcome = jnp.where(ok, phase, 2)
        reset = ok & (phase == 1)  # the quasi-Newton direction failed: forget the memory
        new = _State(z=jnp.where(ok, space.wrap(zt), st.z), s_prev=zt - st.z, g_prev=g, has_prev=ok,
                     S=jnp.where(reset, 0.0, S), Y=jnp.where(reset, 0.0, Y),
                     valid=jnp.where(reset, False, valid), active=st.active, opt_state=opt_state)
        return new, (f, pg_inf, aux[0], aux[1], outcome, total)

    return step


def _starts(x0: dict, space: _Space, z0: np.ndarray, starts, seed: int) -> np.ndarray:
    """(K, n) scaled start points: the given start first, then random ones, or the given array."""
    if isinstance(starts, Mapping):
        names = list(x0)
        if set(starts) != set(names):
            raise ValueError(f"starts: give start values for exactly the variables {names}; "
                             f"got {list(starts)}")
        arrays = [np.asarray(starts[p], float) for p in names]
        K = arrays[0].shape[0] if arrays[0].ndim else 0
        for p, a in zip(names, arrays):
            if a.shape != (K,) + np.shape(x0[p]) or K < 1:
                dims = "".join(f" {s}," for s in np.shape(x0[p]))
                raise ValueError(f"starts[{p!r}]: need shape (K,{dims}) "
                                 f"with the same K >= 1 for every variable; got {a.shape}")
        flat = np.stack([np.asarray(ravel_pytree({p: jnp.asarray(a[k]) for p, a in zip(names, arrays)})[0])
                         for k in range(K)])
        return np.asarray(jax.vmap(lambda z: space.wrap(space.project(z)))(flat / space.scale))
    if int(starts) != starts or starts < 1:
        raise ValueError(f"starts = {starts!r}: need an integer >= 1 or a mapping of start arrays")
    K = int(starts)
    rng = np.random.default_rng(seed)
    u = rng.uniform(size=(K - 1, z0.size))
    finite = np.isfinite(space.lower) & np.isfinite(space.upper)
    lo = np.where(finite, space.lower, np.where(space.period > 0, space.origin, z0 - 0.5))
    width = np.where(finite, space.upper - space.lower, np.where(space.period > 0, space.period, 1.0))
    return np.concatenate([z0[None], lo + u * width])


def _constraint_scenes(scene: Scene, constraints) -> list:
    """Per constraint: None (the optimised scene's own solve) or the scene with its ``analysis``."""
    from ..scene import load_scene

    out = []
    for i, c in enumerate(constraints):
        if not isinstance(c, Constraint):
            raise ValueError(f"constraints[{i}]: expected a beamjax.design.Constraint, "
                             f"got {type(c).__name__}")
        if (c.upper is None) == (c.lower is None):
            raise ValueError(f"constraints[{i}]: give exactly one of upper and lower")
        if c.scale is not None and not c.scale > 0:
            raise ValueError(f"constraints[{i}]: scale = {c.scale!r}; need a number > 0")
        if c.analysis is None:
            out.append(None)
            continue
        d = scene.to_dict()
        d["analysis"] = {"kind": c.analysis} if isinstance(c.analysis, str) else dict(c.analysis)
        if d["analysis"].get("kind") == "modal":
            d.get("output", {}).pop("failure", None)
        out.append(load_scene(d))
    return out


def _call(fn: Callable, results, scene):
    """``fn(results, scene)``, or ``fn(results)`` for a one-argument function."""
    try:
        n = len([p for p in inspect.signature(fn).parameters.values()
                 if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)])
    except (TypeError, ValueError):
        n = 2
    return fn(results) if n == 1 else fn(results, scene)


def _evaluator(scene: Scene, objective: Callable, constraints, scenes, to_scene: Callable) -> Callable:
    """``x -> (f, gs)``: the objective and, per constraint, its values ``g`` (flattened, ``<= 0``
    feasible) of the design x; all infinite when a solve failed."""
    def evaluate(x):
        values = to_scene(x)
        own = set_many(scene, values)
        results = solve(own, throw=False)
        ok = all_converged(results)
        f = scalar_objective(objective, results)
        gs = []
        for c, csc in zip(constraints, scenes):
            if csc is None:
                r, s = results, own
            else:
                s = set_many(csc, values)
                r = solve(s, throw=False)
                ok = ok & all_converged(r)
            v = jnp.ravel(jnp.asarray(_call(c.fn, r, s), f.dtype))
            gs.append(v - c.upper if c.upper is not None else c.lower - v)
        return jnp.where(ok, f, jnp.inf), tuple(jnp.where(ok, g, jnp.inf) for g in gs)

    return evaluate


def _merit(f, g, lam, mu, f_scale, g_scale):
    """The function minimised: f without constraints; with them the augmented Lagrangian (PHR) of
    the scaled problem, ``f / f_scale + Σ_j (max(0, λ_j + μ c_j)² − λ_j²) / (2μ)``, c = g / g_scale."""
    if g.shape[-1] == 0:
        return f
    c = g / g_scale
    return f / f_scale + jnp.sum((jnp.maximum(0.0, lam + mu * c) ** 2 - lam**2) / (2.0 * mu), axis=-1)


def optimize(scene: Scene, objective: Callable, variables: Mapping[str, object],
             optimizer: Optional[optax.GradientTransformation] = None, max_steps: int = 100,
             rtol: float = 1e-10, gtol: float = 1e-6, callback: Optional[Callable] = None,
             design: Optional[Callable] = None, start: Optional[Mapping] = None,
             mode: str = "reverse", starts: Union[int, Mapping] = 1, seed: int = 0,
             constraints: Sequence[Constraint] = (), ctol: float = 1e-6, max_outer: int = 20,
             memory: int = 10, initial_step: float = 0.1, max_backtracks: int = 30,
             verify: bool = True, probe: float = 1e-3, probe_tol: float = 1e-8,
             max_escapes: int = 3) -> OptimizeResult:
    """Minimise ``objective(solve(scene with x))`` over the design variables ``x``, subject to
    optional inequality constraints.

    The method is stated in the docstring of :mod:`beamjax.design.optimize`: a projected L-BFGS
    with a projected sufficient-decrease line search, periodic variables wrapped (never clipped),
    first-order points verified by probes, K starts optimised at once; constraints by an augmented
    Lagrangian whose bound-constrained subproblems that L-BFGS solves.

    Args:
        scene: the starting design (the variables' current values are the first start).
        objective: ``objective(results) -> scalar`` to minimise (negate it to maximise).
        variables: name -> bounds: ``(lower, upper)`` (None for a side), None (unbounded), or a
            :class:`Variable` (bounds, period, scale). Ply angles are periodic (180°) by default,
            so ``{"laminates.skin.angles": (-90, 90)}`` leaves them free and reports them in
            [-90°, 90°).
        optimizer: None (the projected L-BFGS) or an optax optimiser whose update is used as the
            search direction instead (in the unscaled variables; optimisers whose ``update`` takes
            ``value``, ``grad`` and ``value_fn`` get them); the projected line search and the
            stopping tests are the same.
        max_steps: iteration limit per start (per outer iteration with constraints).
        rtol: a start stops (not converged) when its objective changes by less than
            ``rtol · max(|f|, |f⁰|)`` twice in a row.
        gtol: first-order test ``‖P∇_z F‖∞ ≤ gtol · max(|F|, |F⁰|)`` (z: the scaled variables; F the
            objective, or the augmented Lagrangian).
        callback: optional ``callback(k, values, x)`` after every iteration: ``values`` (K,) the
            starts' objectives, ``x`` name -> (K, ...) their iterates.
        design: optional map from the variables to scene inputs, ``design(x) -> {path: value}``,
            for variables that are not scene inputs themselves (e.g. one angle θ setting the
            lay-ups of several walls). The variable names are then free, and ``start`` gives their
            initial values.
        start: name -> initial value (default: ``scene.get(name)``, for names that are key paths).
        mode: gradients by "reverse" (default) or "forward" mode (see
            :func:`~beamjax.design.value_and_grad`).
        starts: K (the first start plus K − 1 random ones: uniform in the box or over a period,
            else within ±scale/2 of the start; ``seed`` fixes them) or name -> (K, ...) arrays.
        constraints: :class:`Constraint` s, ``lower <= fn(results, scene) <= upper``.
        ctol: feasibility and complementarity tolerance of the scaled constraints.
        max_outer: augmented-Lagrangian (multiplier) updates at most.
        memory: L-BFGS memory (pairs).
        initial_step: the steepest-descent step's largest component, in scaled variables.
        max_backtracks: halvings of the step per search direction.
        verify: verify first-order points by probes (else a first-order point is converged).
        probe: probe step in scaled variables; probe_tol: relative decrease that reveals a
            non-minimum; max_escapes: how many non-minima a start may leave.

    Returns:
        :class:`OptimizeResult` (its ``scene`` has ``design(x)`` of the best design set).
    """
    t0 = time.perf_counter()
    names = list(variables)
    if not names:
        raise ValueError("variables: name at least one numeric key path to optimise, e.g. "
                         "{'laminates.skin.angles': (-90, 90)}")
    for key, value, minimum in (("max_steps", max_steps, 0), ("memory", memory, 1),
                                ("max_outer", max_outer, 1),
                                ("max_backtracks", max_backtracks, 1), ("max_escapes", max_escapes, 0)):
        if int(value) != value or value < minimum:
            raise ValueError(f"{key} = {value!r}: need an integer >= {minimum}")
    for key, value in (("gtol", gtol), ("rtol", rtol), ("probe_tol", probe_tol), ("ctol", ctol)):
        if not value >= 0:
            raise ValueError(f"{key} = {value!r}: need a number >= 0")
    for key, value in (("initial_step", initial_step), ("probe", probe)):
        if not value > 0:
            raise ValueError(f"{key} = {value!r}: need a number > 0")
    constraints = list(constraints)
    scenes = _constraint_scenes(scene, constraints)
    start = {} if start is None else dict(start)
    x0 = {}
    for p in names:
        if p in start:
            x0[p] = jnp.asarray(start[p], jnp.float64)
        elif design is None:
            x0[p] = jnp.asarray(scene.get(p), jnp.float64)
        else:
            raise ValueError(f"start: no initial value for the design variable {p!r} (with a design "
                             f"map, give start={{{p!r}: value}})")
    space, z0 = _space(x0, {p: _as_variable(p, variables[p]) for p in names})
    Z0 = _starts(x0, space, z0, starts, seed)
    K, n = Z0.shape
    to_scene = (lambda x: x) if design is None else design
    evaluate_parts = _evaluator(scene, objective, constraints, scenes, to_scene)
    sizes = [int(np.prod(g.shape)) for g in jax.eval_shape(evaluate_parts, x0)[1]] if constraints else []
    m = sum(sizes)

    def merit_z(z, p):
        """The merit and (f, g) at z; p = (λ (m,), μ, f_scale, g_scale (m,))."""
        f, gs = evaluate_parts(space.to_x(z))
        g = jnp.concatenate(gs) if gs else jnp.zeros((0,), f.dtype)
        return _merit(f, g, *p), (f, g)

    opt = optimizer
    extra_args = isinstance(opt, optax.GradientTransformationExtraArgs)
    merit_and_grad = gradient_transform(merit_z, mode, has_aux=True)
    step = _make_step(lambda z, p: merit_z(z, p)[0], merit_and_grad, space, opt, extra_args, initial_step,
                      int(max_backtracks))
    # one compiled program for everything: iterations, the first evaluation and the probes (an
    # inactive start evaluates its merit, objective and constraints without a line search)
    batched_step = solver_jit(jax.vmap(step), jax.jit)

    opt_state = None
    if opt is not None:
        opt_state = jax.vmap(lambda z: opt.init(space.to_x(z)))(jnp.asarray(Z0))
    state = _State(z=jnp.asarray(Z0), s_prev=jnp.zeros((K, n)), g_prev=jnp.zeros((K, n)),
                   has_prev=jnp.zeros(K, bool), S=jnp.zeros((K, memory, n)), Y=jnp.zeros((K, memory, n)),
                   valid=jnp.zeros((K, memory), bool), active=jnp.ones(K, bool), opt_state=opt_state)

    def parameters(lam, mu, f_scale, g_scale):
        return (jnp.asarray(lam), jnp.asarray(mu), jnp.full(K, f_scale), jnp.broadcast_to(g_scale, (K, m)))

    def merits_at(points, lam, mu):
        """The merit of each point (P, n) for multipliers (lam, mu), K points per call."""
        out = []
        for i in range(0, len(points), K):
            chunk = np.asarray(points[i:i + K])
            z = np.concatenate([chunk, np.repeat(chunk[:1], K - len(chunk), axis=0)])
            probe = eqx.tree_at(lambda s: (s.z, s.active), state, (jnp.asarray(z), jnp.zeros(K, bool)))
            F = np.asarray(batched_step(probe, parameters(np.broadcast_to(lam, (K, m)), np.full(K, mu),
                                                          f_scale, g_scale))[1][0])
            out.extend(F[:len(chunk)])
        return np.asarray(out)

    # scales of the merit, from the first start (the same merit for every start)
    f_scale, g_scale = 1.0, np.ones(m)
    if m:
        first = eqx.tree_at(lambda s: s.active, state, jnp.zeros(K, bool))
        _, (_, _, f0, g0, _, _) = batched_step(first, parameters(np.zeros((K, m)), np.ones(K), 1.0, g_scale))
        f0, g0 = float(np.asarray(f0)[0]), np.asarray(g0)[0]
        bounds = np.concatenate([np.full(k, c.upper if c.upper is not None else c.lower, float)
                                 for k, c in zip(sizes, constraints)])
        given = np.concatenate([np.full(k, np.nan if c.scale is None else c.scale, float)
                                for k, c in zip(sizes, constraints)])
        start_value = g0 + bounds  # fn at the start, either side
        g_scale = np.where(np.isfinite(given), given,
                           np.where(bounds != 0, np.abs(bounds), np.maximum(np.abs(start_value), 1.0)))
        f_scale = max(abs(f0), 1e-300) if np.isfinite(f0) else 1.0
    labels = [c.name or f"constraint {i}" for i, c in enumerate(constraints)]
    lam, mu = np.zeros((K, m)), np.full(K, 10.0)
    rec = {key: [[] for _ in range(K)] for key in ("f", "g", "F", "pg", "z")}
    counts = {key: np.zeros(K, int) for key in ("evals", "grads", "escapes")}
    final = [None] * K  # (converged, message) once a start has finished every outer iteration
    rng = np.random.default_rng(seed + 1)
    prev_violation = np.full(K, np.inf)
    k = 0
    for outer in range(max_outer if m else 1):
        inner = [None] * K
        for j in range(K):
            if final[j] is not None:
                inner[j] = final[j]
        F_start = [None] * K
        quiet = np.zeros(K, int)
        steps = 0
        params = parameters(lam, mu, f_scale, g_scale)
        state = eqx.tree_at(lambda s: s.active, state, jnp.asarray([d is None for d in inner]))
        while any(d is None for d in inner):
            new_state, (F, pg_inf, f, g, outcome, trials) = batched_step(state, params)
            F, pg_inf, f, g, outcome, trials = (np.asarray(a) for a in (F, pg_inf, f, g, outcome, trials))
            z_now = np.asarray(state.z)
            restart = {}
            for j in range(K):
                if inner[j] is not None:
                    continue
                counts["grads"][j] += 1
                counts["evals"][j] += int(trials[j])
                for key, v in (("f", float(f[j])), ("g", g[j]), ("F", float(F[j])), ("pg", float(pg_inf[j])),
                               ("z", z_now[j])):
                    rec[key][j].append(v)
                if F_start[j] is None:
                    F_start[j] = float(F[j])
                ref = max(abs(float(F[j])), abs(F_start[j]))
                if not np.isfinite(F[j]):
                    inner[j] = (False, f"the objective is not finite at iterate {k}: {f[j]} (a failed solve "
                                       f"or an objective that is not finite there)")
                elif pg_inf[j] <= gtol * ref:
                    if not verify:
                        inner[j] = (True, f"first-order point (projected gradient {pg_inf[j]:.3g} <= gtol · "
                                          f"|f|) after {k} iterations")
                        continue
                    zp, Fp, n_probes = _probe(lambda points, j=j: merits_at(points, lam[j], mu[j]), space,
                                              z_now[j], probe, rng)
                    counts["evals"][j] += n_probes
                    if Fp is not None and Fp < F[j] - probe_tol * ref:
                        if counts["escapes"][j] >= max_escapes:
                            inner[j] = (False, f"stationary point that is not a minimum at iterate {k} (a "
                                               f"probe is lower by {F[j] - Fp:.3g}); {max_escapes} escapes "
                                               f"already made")
                        else:
                            counts["escapes"][j] += 1
                            restart[j] = zp  # leave the saddle or maximum from the lowest probe
                        continue
                    inner[j] = (True, f"verified minimum after {k} iterations (projected gradient "
                                      f"{pg_inf[j]:.3g} <= gtol · |f|; no lower probe)"
                                + (f"; left {counts['escapes'][j]} stationary point(s) that were not "
                                   f"minima" if counts["escapes"][j] else ""))
                elif outcome[j] == 2:
                    inner[j] = (False, f"no decrease found along the projected quasi-Newton or steepest-"
                                       f"descent path at iterate {k}, with projected gradient "
                                       f"{pg_inf[j]:.3g} "
                                       f"> gtol · |f| = {gtol * ref:.3g} (the objective may be noisy at this "
                                       f"scale: loosen gtol, or tighten the solver tolerance)")
                else:
                    Fh = rec["F"][j]
                    small = steps > 0 and abs(Fh[-1] - Fh[-2]) <= rtol * ref
                    quiet[j] = quiet[j] + 1 if small else 0
                    if quiet[j] >= 2:
                        inner[j] = (False, f"the objective stalled (two changes below rtol · |f|) at "
                                           f"iterate {k}, projected gradient {pg_inf[j]:.3g} > gtol · |f| = "
                                           f"{gtol * ref:.3g}")
                    elif steps == max_steps:
                        inner[j] = (False, f"stopped after max_steps = {max_steps} iterations, projected "
                                           f"gradient {pg_inf[j]:.3g} > gtol · |f| = {gtol * ref:.3g}")
            if callback is not None:
                callback(k, np.asarray([r[-1] for r in rec["f"]]),
                         {p: np.stack([np.asarray(space.to_x(rec["z"][j][-1])[p]) for j in range(K)])
                          for p in names})
            if all(d is not None for d in inner):
                break
            # the next state: stopped starts keep theirs; escaping starts restart from their probe
            active = np.asarray([d is None for d in inner])
            keep = jax.tree_util.tree_map(
                lambda a, b: jnp.where(jnp.reshape(jnp.asarray(active), (K,) + (1,) * (jnp.ndim(a) - 1)),
                                       a, b),
                new_state, state)
            for j, zp in restart.items():
                keep = eqx.tree_at(lambda s: (s.z, s.has_prev, s.valid), keep,
                                   (keep.z.at[j].set(zp), keep.has_prev.at[j].set(False),
                                    keep.valid.at[j].set(False)))
            state = eqx.tree_at(lambda s: s.active, keep, jnp.asarray(active))
            k += 1
            steps += 1
        if not m:
            final = inner
            break
        # multiplier update of every start still running; the merit changes: forget the memory
        for j in range(K):
            if final[j] is not None:
                continue
            c = rec["g"][j][-1] / g_scale
            violation = float(np.max(np.abs(np.maximum(c, -lam[j] / mu[j]))))
            converged_inner, message = inner[j]
            if converged_inner and violation <= ctol:
                final[j] = (True, f"{message}; constraints satisfied and complementary to ctol after "
                                  f"{outer + 1} "
                                  f"multiplier update(s)")
                continue
            if outer == max_outer - 1 or not np.isfinite(violation):
                final[j] = (False, f"{message}; after {outer + 1} multiplier update(s) the scaled "
                                   f"constraints "
                                   f"are violated or not complementary by {violation:.3g} > ctol = {ctol:g}")
                continue
            lam[j] = np.maximum(0.0, lam[j] + mu[j] * c)
            if violation > 0.25 * prev_violation[j]:
                mu[j] *= 10.0
            prev_violation[j] = violation
        state = eqx.tree_at(lambda s: (s.has_prev, s.valid), state,
                            (jnp.zeros(K, bool), jnp.zeros((K, memory), bool)))
        if all(d is not None for d in final):
            break

    runs = [_run_result(j, rec, counts, final[j], lam[j], g_scale, ctol, space, names, m) for j in range(K)]
    return _result(scene, runs, to_scene, labels, sizes, g_scale, ctol, m, time.perf_counter() - t0)


def _run_result(j, rec, counts, done, lam, g_scale, ctol, space, names, m) -> OptimizeRun:
    converged, message = done if done is not None else (False, "not finished")
    f = np.asarray(rec["f"][j])
    g = np.asarray(rec["g"][j]).reshape(len(f), m)
    if m:
        worst = np.max(g / g_scale, axis=1)
        feasible = worst <= ctol
        best = int(np.argmin(np.where(feasible, f, np.inf))) if feasible.any() else int(np.argmin(worst))
        if not feasible.any():
            converged = False
    else:
        best = int(np.argmin(np.where(np.isfinite(f), f, np.inf)))
        if f[best] > f[0]:  # cannot happen with the acceptance test; kept as a guard
            converged, message = False, message + "; the objective rose above its start"
    xs = [jax.tree_util.tree_map(np.asarray, space.to_x(z)) for z in rec["z"][j]]
    return OptimizeRun(x=xs[best], history=f, grad_norm=np.asarray(rec["pg"][j]),
                       x_history={p: np.stack([x[p] for x in xs]) for p in names}, constraint_history=g,
                       multipliers=np.asarray(lam), converged=converged, message=message,
                       evaluations=int(counts["evals"][j]), gradients=int(counts["grads"][j]),
                       escapes=int(counts["escapes"][j]), best=best)


def _result(scene, runs, to_scene, labels, sizes, g_scale, ctol, m, seconds) -> OptimizeResult:
    K = len(runs)
    value = np.asarray([r.history[r.best] for r in runs])
    feasible = np.asarray([not m or np.max(r.constraint_history[r.best] / g_scale) <= ctol for r in runs])
    order = sorted(range(K), key=lambda j: (not runs[j].converged, not feasible[j],
                                            value[j] if np.isfinite(value[j]) else np.inf, j))
    best = order[0]
    # an unconverged feasible run that is clearly lower than the best converged one is better
    for j in order[1:]:
        if feasible[j] and value[j] < value[best] - 1e-10 * max(abs(value[best]), 1e-300):
            best = j
    run = runs[best]
    final = set_many(scene, {p: np.asarray(v) for p, v in
                             to_scene({p: jnp.asarray(v) for p, v in run.x.items()}).items()})
    g = run.constraint_history[run.best] if m else np.zeros(0)
    values, active, i = {}, {}, 0
    for label, size in zip(labels, sizes):
        part, scale, lam = g[i:i + size], g_scale[i:i + size], run.multipliers[i:i + size]
        values[label] = float(np.max(part))
        active[label] = bool(np.any((np.abs(part) <= ctol * scale) | (lam > 0)))
        i += size
    label = f"start {best + 1} of {K}: " if K > 1 else ""
    tail = f" ({sum(r.converged for r in runs)} of {K} runs converged)" if K > 1 else ""
    return OptimizeResult(scene=final, x=run.x, history=run.history, grad_norm=run.grad_norm,
                          x_history=run.x_history, runs=tuple(runs), constraints=values, active=active,
                          converged=run.converged,
                          message=f"{label}{run.message}; objective {run.history[0]:.6g} -> "
                                  f"{run.history[run.best]:.6g}{tail}",
                          seconds=seconds, best=best)


def _probe(merits: Callable, space: _Space, z: np.ndarray, h: float, rng) -> tuple:
    """The lowest merit of the probes z ± h e_i (every coordinate) and z ± h r (two random unit
    directions r), projected into the box (probes the projection does not move away from z are
    skipped); ``merits(points (P, n)) -> (P,)``. Returns (point, value, number of evaluations),
    (None, None, 0) when every probe was skipped."""
    n = z.size
    directions = [np.eye(n)[i] for i in range(n)]
    for _ in range(2):
        r = rng.normal(size=n)
        directions.append(r / np.linalg.norm(r))
    points = []
    for d in directions:
        for sign in (1.0, -1.0):
            zp = np.asarray(space.project(z + sign * h * d))
            if np.max(np.abs(zp - z)) >= 0.5 * h * np.max(np.abs(d)):
                points.append(zp)
    if not points:
        return None, None, 0
    values = merits(np.stack(points))
    values = np.where(np.isfinite(values), values, np.inf)
    i = int(np.argmin(values))
    if not np.isfinite(values[i]):
        return None, None, len(points)
    return np.asarray(space.wrap(points[i])), float(values[i]), len(points)
