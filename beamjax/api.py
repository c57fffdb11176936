"""``solve(scene)``: run a scene's analysis (static, dynamic or modal), streaming the results file.

The public entry point at the edge of the library: it builds the model from the scene, runs the
solver, turns its output into :class:`~beamjax.results.Results` and, with ``output=path``, writes
the HDF5 file as the solve goes (each converged static step, each compiled chunk of time steps), so
that a failed or interrupted run keeps every step it finished. A solver failure becomes a
:class:`SolverError` carrying the finished part (``throw=True``) or is returned with
``status="failed"`` (``throw=False``). The solvers report their outcome with one vocabulary
(`beamjax.solvers.status.RESULTS`); this edge turns a failure into its message.

* static: `beamjax.solvers.static.solve_static`; with joints also ``joints/<i>/force``, written
  when the solve ends (the solver reports the multipliers only then).
* dynamic: `beamjax.solvers.dynamic.solve_dynamic` with the scene's `DynamicSettings` (``[output]
  every`` is passed to the solver, which integrates every step and returns every n-th); step 0 is
  the initial state at rest (its joint forces are the multipliers of the initial accelerations).
* modal: `beamjax.solvers.modal.modal_analysis`. ``about = "undeformed"``: about q = 0 at load
  factor 0. ``about = "static"``: about the static equilibrium at load factor 1 (solved first with
  the scene's static settings, stored as step 0), with the joints' multipliers of that equilibrium
  (λ = joint force / k, k the scaling the static solver used), so their K_λ is included.
* ``precision = "float32"``: the model is cast with ``Model.astype(jnp.float32)`` and every
  kernel keeps float32 (its accuracy is measured in ``tests/unit/test_results.py`` and
  ``benchmarks/statics.py``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import time
from typing import Callable, Optional

import equinox as eqx
import jax
import jax.monitoring
import jax.numpy as jnp
import numpy as np

from .io.hdf5 import ResultsWriter
from ._util import is_concrete
from ._version import __version__
from .results import DynamicRecorder, Results, StaticRecorder, beam_ranges, joint_force_data, stack_steps
from .model import TURN_WARNING, element_turns
from .recovery import beam_failure
from .scene import Scene
from .solvers import dynamic as _dynamic
from .solvers import static as _static
from .solvers.modal import modal_analysis

__all__ = ["solve", "Progress", "SolverError", "is_traced", "RESUME_MAY_CHANGE"]



class SolverError(RuntimeError):
    """A solve that failed. ``.results`` holds the finished steps (status "failed")."""

    def __init__(self, message: str, results: Results):
        super().__init__(message)
        self.results = results


@contextlib.contextmanager
def _compile_timer():
    """Wall time spent in JAX's compile events ("/jax/core/compile/...") inside the block: the
    length of the union of their intervals (a dynamic solve compiles two programs at once, in two
    threads, and tracing, lowering and compiling are separate events), yielded as a one-element
    list filled when the block ends."""
    total, intervals = [0.0], []

    def listener(event, duration, **kwargs):
        if event.startswith("/jax/core/compile/"):
            end = time.perf_counter()  # listeners are called as the event ends
            intervals.append((end - duration, end))

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield total
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
        covered, reach = 0.0, -math.inf
        for a, b in sorted(intervals):
            if b > reach:
                covered += b - max(a, reach)
                reach = b
        total[0] = covered


@dataclasses.dataclass(frozen=True)
class Progress:
    """What a running solve reports to ``solve(..., progress=callback)``: ``callback(p)``.

    Attributes:
        analysis: "static", "dynamic" or "modal".
        phase: "compiling" (once, before the solver programs are traced and compiled, or loaded
            from a program store) or "running" (once when they are ready, then after each static
            load step and after each compiled chunk of time steps).
        done: load steps or time steps finished (those of a resumed run included).
        total: load steps or time steps of the whole run.
        t: load factor (statics) or time (dynamics) reached.
        t_end: 1 (statics) or the end time (dynamics).
        iterations: Newton iterations of this run so far (a resumed run: since it resumed).
        steps: load or time steps of this run so far (``iterations / steps`` per step).
        residual: relative residual of the last step (NaN when there is none).
        elapsed: wall seconds since the solve started.
    """

    analysis: str
    phase: str
    done: int = 0
    total: int = 0
    t: float = 0.0
    t_end: float = 1.0
    iterations: int = 0
    steps: int = 0
    residual: float = math.nan
    elapsed: float = 0.0


class _Reporter:
    """Sends `Progress` events to the user's callback (or nowhere)."""

    def __init__(self, callback, analysis: str, start: float):
        self.callback, self.analysis, self.start = callback, analysis, start
        self.iterations = self.steps = 0

    def __call__(self, phase: str, **fields) -> None:
        if self.callback is not None:
            self.callback(Progress(self.analysis, phase, iterations=self.iterations, steps=self.steps,
                                   elapsed=time.perf_counter() - self.start, **fields))


class _Sink:
    """The results file of a solve, or nothing (``output=None``); with ``resume`` the file of an
    earlier, stopped run of the same scene, continued from its restart."""

    def __init__(self, output, attrs, resume: bool = False):
        self.output, self.attrs, self.writer, self.restart = output, attrs, None, None
        if resume:
            self.writer, self.restart = ResultsWriter.resume(output, attrs)

    def open(self, static: dict) -> None:
        if self.output is not None and self.writer is None:
            self.writer = ResultsWriter(self.output, static, self.attrs)

    def extend(self, block: dict) -> None:
        if self.writer is not None:
            self.writer.extend(block)

    def add(self, arrays: dict) -> None:
        if self.writer is not None and arrays:
            self.writer.add(arrays)

    def checkpoint(self, restart: dict) -> None:
        if self.writer is not None:
            self.writer.checkpoint(restart)

    def datasets(self) -> dict:
        """Every dataset of the file (a resumed run returns the steps of both runs)."""
        return self.writer.datasets()

    def close(self, status, message, **attrs) -> None:
        if self.writer is not None:
            self.writer.close(status, message, **attrs)


def _as_block(step: dict) -> dict:
    return {k: np.asarray(v)[None] for k, v in step.items()}


def _solve_static(scene, model, sink, report, stop):
    settings = scene.static_settings()
    recorder = StaticRecorder(model, beams=scene.output_beams, every=scene.output_every)
    if sink.restart is None:
        steps = [recorder.reference_step(joint_forces=_no_joint_forces(model))]
        sink.open(recorder.static_arrays())
        sink.extend(_as_block(steps[0]))
    else:
        steps = []
    stored = [sink.restart["stored"] if sink.restart is not None else 1]

    def on_step(k, load_factor, q, iterations, residual, joint_forces):
        step = recorder.step(k, load_factor, q, iterations, residual, joint_forces)
        if step is not None:
            steps.append(step)
            sink.extend(_as_block(step))
            stored[0] += 1
        report.iterations += iterations
        report.steps += 1
        report("running", done=k, total=settings.steps, t=load_factor, residual=residual)

    report("compiling", total=settings.steps)
    _static.start(model, settings)
    done = int(sink.restart["i"]) if sink.restart is not None else 0
    report("running", done=done, total=settings.steps, t=done / settings.steps)
    solution = _static.solve_static(model, settings, on_step=on_step, resume=sink.restart, stop=stop,
                                    on_chunk=lambda r: sink.checkpoint({**r, "stored": stored[0]}))
    data = stack_steps(steps, recorder.static_arrays()) if sink.restart is None else {}
    return data, solution.status, solution.message


def _no_joint_forces(model) -> tuple:
    return tuple(np.zeros(jt.n_constraints, np.asarray(model.X).dtype) for jt in model.joints)


def _initial_block(model, initial, recorder):
    """Step 0 of a transient solve (the state at rest at t = 0, ``initial`` from `start`), as
    `solve_dynamic` stores it."""
    st, k, (kin, strain, pot) = initial
    q, lam = model.split(np.asarray(st.z))
    return recorder.block({
        "t": np.asarray(st.t)[None], "q": q[None], "kinetic": kin[None], "strain": strain[None],
        "potential": pot[None], "iterations": np.zeros(1, np.int32), "residual": np.zeros(1),
        "joint_forces": tuple(np.asarray(k) * lam[None, j, :jt.n_constraints]
                              for j, jt in enumerate(model.joints))})


def _solve_dynamic(scene, model, sink, report, stop):
    settings = scene.dynamic_settings()
    recorder = DynamicRecorder(model, beams=scene.output_beams)
    total = settings.n_steps // settings.every * settings.every
    report("compiling", total=total, t_end=settings.end_time)
    initial = _dynamic.start(model, settings)
    done = [(sink.restart["stored"] - 1) * settings.every if sink.restart is not None else 0]
    report("running", done=done[0], total=total, t=float(sink.restart["t"]) if sink.restart else 0.0,
           t_end=settings.end_time)
    if sink.restart is None:
        sink.open(recorder.static_arrays())
        sink.extend(_initial_block(model, initial, recorder))
        sink.checkpoint({**{f: np.asarray(getattr(initial[0], f)) for f in _dynamic.RESTART_FIELDS},
                         "stored": 1, "iterations": 0, "factorizations": 0})


    def on_chunk(out):
        sink.extend(recorder.block(out))
        if out["restart"] is not None:
            sink.checkpoint(out["restart"])
        report.iterations += int(np.sum(out["iterations"]))
        report.steps += len(out["t"]) * settings.every
        done[0] += len(out["t"]) * settings.every
        report("running", done=done[0], total=total, t=float(out["t"][-1]), t_end=settings.end_time,
               residual=float(out["residual"][-1]))

    solution = _dynamic.solve_dynamic(model, settings, on_chunk=on_chunk, initial=initial,
                                      resume=sink.restart, stop=stop)
    data = ({**recorder.static_arrays(), **recorder.solution_block(solution)} if sink.restart is None
            else {})
    return data, solution.status, solution.message


def _solve_modal(scene, model, sink, report, stop):
    about, n_modes = scene.modal_about, scene.modes
    recorder = StaticRecorder(model, beams=scene.output_beams)
    static = recorder.static_arrays()
    dtype = model.X.dtype
    steps = {}  # about = "static": the static state, as step 0
    # z and t as arrays: both kinds of state share one compiled modal program
    z, t = model.merge(jnp.zeros((model.n_nodes, 6), dtype)), jnp.asarray(0.0, dtype)
    k = _static.stiffness_scale(model) if model.n_joints else None  # the static solver's k
    if about == "static":
        sol = _static.solve_static(model, scene.static_settings())
        step = recorder.step(len(sol.load_factors) - 1, float(sol.load_factors[-1]), sol.q[-1],
                             int(sol.iterations[-1]), float(sol.residual[-1]))
        steps = {**stack_steps([step], {}),
                 **joint_force_data(tuple(f[-1:] for f in sol.joint_forces), dtype=dtype)}
        if sol.status != "success":
            sink.open(static)
            sink.extend(steps)
            return {**static, **steps}, "failed", (f"the static state for the modal analysis "
                                                   f"failed: {sol.message}")
        lam = jnp.zeros((model.n_joints, 6), dtype)
        for j, (jt, f) in enumerate(zip(model.joints, sol.joint_forces)):
            lam = lam.at[j, :jt.n_constraints].set(jnp.asarray(f[-1], dtype) / k)
        z, t = model.merge(jnp.asarray(sol.q[-1], dtype), lam), jnp.asarray(1.0, dtype)
    report("compiling")
    modes = modal_analysis(model, n_modes, z=z, t=t, k=k)
    freqs = np.asarray(modes.frequencies)
    modal = {"modal/frequencies": freqs,
             "modal/shapes": np.asarray(modes.shapes).reshape(n_modes, -1)}
    sink.open({**static, **modal})
    sink.extend(steps)
    data = {**static, **modal, **steps}
    listing = ", ".join(f"{f:.6g}" + (" (rigid-body)" if rigid else "")
                        for f, rigid in zip(freqs, np.asarray(modes.rigid_body)))
    if not bool(modes.converged) or not np.all(np.isfinite(freqs)):
        return data, "failed", (f"the eigen-solver did not converge for all {n_modes} modes about "
                                f"the {about} state (frequencies so far: {listing} Hz); try fewer "
                                f"modes or check the supports (a free structure has rigid-body "
                                f"modes)")
    return data, "success", f"{n_modes} modes about the {about} state: {listing} Hz"


_SOLVERS = {"static": _solve_static, "dynamic": _solve_dynamic, "modal": _solve_modal}


# ----------------------------------------------------------------------------------------------
# traced solves: under jax.grad / jvp / vmap / jit
# ----------------------------------------------------------------------------------------------


def is_traced(scene: Scene) -> bool:
    """Whether any numeric input of ``scene`` is a JAX tracer (the solve is being transformed)."""
    return not is_concrete(scene.params)


def _state_arrays(model, ranges, q):
    """``beams/<name>/x`` and ``rotation`` of states q (T, n_nodes, 6) (jnp, differentiable)."""
    X = model.X
    out = {}
    for b, f, n in ranges:
        out[f"beams/{b}/x"] = X[f:f + n] + q[:, f:f + n, :3]
        out[f"beams/{b}/rotation"] = q[:, f:f + n, 3:]
    return out


def _joint_force_arrays(model, k, lam):
    """``joints/<i>/force`` (T, n_c) = k λ of multipliers lam (T, n_joints, 6) (jnp)."""
    return {f"joints/{j}/force": k * lam[:, j, :jt.n_constraints] for j, jt in enumerate(model.joints)}


def _traced_static(scene, model):
    path = _static.static_path(model, scene.static_settings())
    T, every = path.load_factors.shape[0], scene.output_every
    keep = np.asarray([k for k in range(T) if k % every == 0 or k == T - 1])
    q, lam = model.split(path.z[keep])
    t = path.load_factors[keep]
    strain = jax.vmap(model.strain_energy)(q)
    pot = jax.vmap(lambda qq, tt: model.load_potential(qq, tt))(q, t)
    data = {"time": t, **_state_arrays(model, beam_ranges(model, scene.output_beams), q),
            "energy/strain": strain, "energy/potential": pot,
            "solver/iterations": path.iterations[keep], "solver/residual": path.residual[keep],
            "solver/converged": path.converged[keep]}
    data.update(_joint_force_arrays(model, path.k, lam))
    ok = jnp.all(path.converged)
    message = ("a load step failed: the Newton solve did not converge after analysis.max_cuts step cuts "
               "(traced solve; solver/converged marks the converged steps). Try more load steps or a "
               "larger max_iterations")
    return data, ok, message


def _traced_dynamic(scene, model):
    traj = _dynamic.dynamic_trajectory(model, scene.dynamic_settings())
    q, lam = model.split(traj.z)
    data = {"time": traj.t, **_state_arrays(model, beam_ranges(model, scene.output_beams), q),
            "energy/kinetic": traj.kinetic, "energy/strain": traj.strain, "energy/potential": traj.potential,
            "solver/iterations": traj.iterations, "solver/residual": traj.residual,
            "solver/converged": traj.converged}
    data.update(_joint_force_arrays(model, traj.k, lam))
    message = ("a time step failed to converge (a traced solve does not cut steps; solver/converged "
               "marks the good steps): try a smaller analysis.dt or a smaller rho_inf")
    return data, jnp.all(traj.converged), message


def _traced_modal(scene, model):
    dtype = model.X.dtype
    z, t, k = model.merge(jnp.zeros((model.n_nodes, 6), dtype)), jnp.asarray(0.0, dtype), None
    data, ok = {}, jnp.asarray(True)
    if model.n_joints:
        k = jax.lax.stop_gradient(model.translational_stiffness_scale())
    if scene.modal_about == "static":
        path = _static.static_path(model, scene.static_settings())
        z, t, k = path.z[-1], jnp.asarray(1.0, dtype), path.k
        q, lam = model.split(z[None])
        data.update({"time": t[None], **_state_arrays(model, beam_ranges(model, scene.output_beams), q),
                     "solver/converged": path.converged[-1:]})
        ok = jnp.all(path.converged)
    modes = modal_analysis(model, scene.modes, z=z, t=t, k=k)
    data["modal/frequencies"] = modes.frequencies
    data["modal/shapes"] = modes.shapes.reshape(scene.modes, -1)
    ok = ok & modes.converged & jnp.all(jnp.isfinite(modes.frequencies))
    return data, ok, (f"the eigen-solver did not converge for all {scene.modes} modes, or the "
                      f"static state failed (traced solve)")


_TRACED = {"static": _traced_static, "dynamic": _traced_dynamic, "modal": _traced_modal}


def _failure_arrays(scene, model, data) -> dict:
    """``beams/<name>/failure/<criterion>`` (T, n_el) and its ``_wall`` and ``_ply`` locations for
    the ``[output] failure`` criteria, from the stored states in ``data`` (numpy or traced)."""
    criteria = scene.output_failure
    if not criteria:
        return {}
    sections = scene.sections()
    section_of = {b["name"]: b["section"] for b in scene.structure["beams"]}
    xp = np if isinstance(next(iter(data.values())), np.ndarray) else jnp
    out = {}
    for b, f, n in beam_ranges(model, scene.output_beams):
        section = sections[section_of[b]]
        X = jnp.asarray(model.X[f:f + n], jnp.float64)
        triads = jnp.asarray(model.triads[f:f + n], jnp.float64)
        fails = _failure_program(section, X, triads, jnp.asarray(data[f"beams/{b}/x"], jnp.float64),
                                 jnp.asarray(data[f"beams/{b}/rotation"], jnp.float64), criteria)
        for c, (index, wall, ply) in fails.items():
            out[f"beams/{b}/failure/{c}"] = xp.asarray(index)
            out[f"beams/{b}/failure/{c}_wall"] = xp.asarray(wall, xp.int32)
            out[f"beams/{b}/failure/{c}_ply"] = xp.asarray(ply, xp.int32)
    return out


_failure_program = eqx.filter_jit(beam_failure)


def _solve_traced(scene, model, throw):
    data, ok, message = _TRACED[scene.analysis_kind](scene, model)
    data.update(_failure_arrays(scene, model, data))
    data.update({f"beams/{b}/X": model.X[f:f + n] for b, f, n in beam_ranges(model, scene.output_beams)})
    if throw:
        data = {key: eqx.error_if(a, ~ok, message) if jnp.issubdtype(a.dtype, jnp.inexact) else a
                for key, a in data.items()}
    return Results(data=data, analysis=scene.analysis_kind, status="traced",
                   message="a traced solve: solver/converged holds the status of every step",
                   precision=str(model.X.dtype), version=__version__, jax_version=jax.__version__,
                   scene="")


def solve(scene: Scene, output=None, throw: bool = True, progress: Optional[Callable] = None,
          stop: Optional[Callable] = None, resume: bool = False) -> Results:
    """Solve ``scene`` (``[analysis] kind = "static" | "dynamic" | "modal"``).

    Args:
        scene: a :class:`~beamjax.scene.Scene` (from :func:`~beamjax.scene.load_scene`).
        output: optional path of an HDF5 results file, written incrementally (static: each
            converged step; dynamic: each compiled chunk of steps; each write flushed), plus its
            XDMF sidecar (``.xmf``) when the run ends. With it, a static or dynamic run also keeps
            in ``/restart`` the state after its last finished chunk (what ``resume`` needs).
        throw: on solver failure, raise :class:`SolverError` (True) or return the finished part
            with ``status="failed"`` (False).
        progress: optional ``progress(p)`` with a :class:`Progress` ``p``: once before the
            programs compile, then after every converged static load step and after each compiled
            chunk of time steps.
        stop: optional ``stop() -> bool``, asked before each chunk of load or time steps (a
            static chunk is ``[analysis] chunk`` load steps, a dynamic one ``chunk`` stored
            steps): True ends the run there, returning (never raising) the steps so far with
            status "interrupted"; the file is closed with that status and can be resumed.
        resume: continue the stopped or failed run in ``output`` (a static or dynamic analysis):
            its steps after its restart are dropped, the run goes on from there and the file ends
            as that of an uninterrupted run (the same steps, to round-off). The scene must be the
            one the file holds, up to the Newton controls ``RESUME_MAY_CHANGE``; otherwise
            `~beamjax.scene.SceneError` names what differs.

    Returns:
        :class:`~beamjax.results.Results` of the ``[output]`` subset of steps and beams.

    Raises:
        SolverError: the solver failed and ``throw=True``.

    **Traced solves** (``jax.grad``, ``jax.jacrev``, ``jax.jvp``, ``jax.vmap``, ``jax.jit`` of a
    function of ``solve(scene.set(path, x))``): when any numeric input of the scene is a tracer,
    the solve runs as one traced program (`~beamjax.solvers.static.static_path`,
    `~beamjax.solvers.dynamic.dynamic_trajectory`, the modal eigen-solver) and is differentiated
    implicitly (one banded solve with the converged tangent per stored static step or per time
    step; reverse mode an adjoint sweep; a transient keeps every step's residual up to
    200 stored steps and checkpoints ⌈√n⌉ segments beyond, memory ~ √steps). Its Results
    hold JAX arrays, ``status = "traced"`` and ``solver/converged`` (T,) per step; with
    ``throw=True`` a failed step raises at run time (``equinox.error_if``), with ``throw=False``
    ``solver/converged`` reports it. Differences from the eager solve: statics stores the
    scheduled load steps only (cut sub-steps are not stored), a transient never cuts a time step
    (a failed step ends the run), no file is written (``output`` must be None), ``dt`` and the
    number of steps must be concrete. Beam geometry (points, arcs, e2) is differentiable; the
    split of a polyline's elements over its segments stays the one parsed from the scene.
    """

    kind = scene.analysis_kind
    model = scene.build_model()
    if scene.precision == "float32":
        model = model.astype(jnp.float32)
    if is_traced(scene):
        if output is not None:
            raise ValueError("output: a traced solve (under jax.grad, jax.vmap, jax.jit, ...) cannot "
                             "write a results file; call solve(scene) without output, or use "
                             "beamjax.sweep to store many designs")
        return _solve_traced(scene, model, throw)
    attrs = {"beamjax_version": __version__, "jax_version": jax.__version__,
             "scene": scene.to_toml(), "analysis": kind,
             "precision": str(np.asarray(model.X).dtype)}
    if resume:
        _check_resumable(scene, output)
    start = time.perf_counter()
    sink = _Sink(output, attrs, resume)
    try:
        with _compile_timer() as compile_seconds:
            data, status, message = _SOLVERS[kind](scene, model, sink, _Reporter(progress, kind, start), stop)
            if resume:
                data = {**data, **sink.datasets()}
            failure = _failure_arrays(scene, model, data)
            sink.add(failure)
            data.update(failure)
    except BaseException as e:
        if sink.writer is not None:
            sink.writer.close("interrupted", f"{type(e).__name__}: {e}")
        raise
    wall = time.perf_counter() - start
    timings = {"compile_seconds": compile_seconds[0],
               "run_seconds": max(wall - compile_seconds[0], 0.0)}
    warnings, message = _applicability(scene, model, data, status, message)
    sink.close(status, message, warnings=json.dumps(warnings), **timings)
    results = Results(data=data, analysis=kind, status=status, message=message,
                      precision=attrs["precision"], version=__version__,
                      jax_version=jax.__version__, scene=attrs["scene"], warnings=tuple(warnings),
                      **timings)
    if status == "failed" and throw:
        kept = f"{results.n_steps} stored steps up to the failure are kept" if results.n_steps else \
            "the partial results are kept"
        kept += f" in {output}" if output is not None else ""
        raise SolverError(f"{message.rstrip('.')}. {kept[0].upper()}{kept[1:]}.", results)
    return results


#: A static solve that fails with elements turned by more than this (rad) at its last stored
#: step fails for want of elements, not of load steps: the 2-node element's director
#: interpolation cannot follow much more (a 4-element roll-up stops at 79° per element).
TURN_LIMIT = math.radians(60.0)


def _element_turns(scene, model, data) -> list:
    """Per stored beam of a static or dynamic solve: (name, elements, largest turn per element
    (rad, `beamjax.model.element_turns`), the stored step where it is, the largest turn at the
    last stored step)."""
    out = []
    for b, f, n in beam_ranges(model, scene.output_beams):
        theta = np.asarray(data.get(f"beams/{b}/rotation", np.zeros((0, n, 3))))
        if n < 2 or theta.shape[0] == 0:
            continue
        turns = np.asarray(element_turns(np.asarray(model.triads[f:f + n]), theta)).max(axis=1)  # (T,)
        k = int(np.argmax(turns))
        out.append((b, n - 1, float(turns[k]), k, float(turns[-1])))
    return out


def _applicability(scene, model, data, status, message):
    """(warnings, message) of an eager solve: the scene's warnings (`Scene.warnings`: size, thick
    walls) and elements turned beyond `beamjax.model.TURN_WARNING`, whose error (≈ α²/6) then
    exceeds 1 %; a static failure with elements beyond `TURN_LIMIT` says that more elements, not
    more load steps, are what it needs."""
    warnings = list(scene.warnings())
    if scene.analysis_kind == "modal":
        return warnings, message
    time_of = np.asarray(data.get("time", np.zeros(0)))
    what = "load factor" if scene.analysis_kind == "static" else "t ="
    for b, n_el, turn, k, last in _element_turns(scene, model, data):
        if turn > TURN_WARNING:
            need = math.ceil(n_el * turn / TURN_WARNING)
            warnings.append(
                f"beams.{b}.elements: its {n_el} elements turn by up to {math.degrees(turn):.1f}° each "
                f"({what} {time_of[k]:.4g}); the 2-node element's error grows like α²/6, about "
                f"{turn * turn / 6:.1%} of the response here; about {need} elements keep it below 1 %")
        if status == "failed" and scene.analysis_kind == "static" and last > TURN_LIMIT:
            lf = float(time_of[-1])
            need = math.ceil(n_el * last / max(lf, 1e-12) / TURN_WARNING)
            head = message.rsplit(" Try ", 1)[0] if " Try " in message else message  # not its advice
            message = (f"{head.rstrip('.')}. The elements of beam {b} had turned by up to "
                       f"{math.degrees(last):.0f}° each at load factor {lf:.4g}: the 2-node element "
                       f"cannot follow much more than this, so more load steps do not help; about "
                       f"{need} elements (beams.{b}.elements) would carry the full load at "
                       f"{math.degrees(TURN_WARNING):.0f}° per element or less.")
    return warnings, message


#: the ``[analysis]`` keys a resumed run may change: Newton's controls, which decide how a step
#: is found, not the answer it converges to (a failed run goes on with more cuts or iterations)
RESUME_MAY_CHANGE = ("tolerance", "max_iterations", "max_cuts", "newton")


def _check_resumable(scene, output) -> None:
    """Refuse (`SceneError`, naming what differs) a resume whose file is not a stopped run of this
    scene."""
    from .io.hdf5 import read_attrs
    from .scene import SceneError
    from .scene.toml import differences

    if scene.analysis_kind == "modal":
        raise SceneError("resume: a modal analysis is one solve; run it again instead")
    if output is None:
        raise SceneError("resume: give the results file of the run to continue (output / -o)")
    try:
        stored = read_attrs(output)
    except OSError as e:
        raise SceneError(f"resume: {output}: cannot read a results file ({e})") from None
    if "scene" not in stored:
        raise SceneError(f"resume: {output} holds no run to continue (no scene in it)")
    if stored.get("status") == "success":
        raise SceneError(f"resume: {output} holds a finished run (status success): nothing to continue")
    if not stored.get("restart"):
        raise SceneError(f"resume: {output} has no restart state (written by a beamjax older than "
                         f"this one, or by a run stopped before its first step)")
    differ = [d for d in differences(stored["scene"], scene.to_toml())
              if not (d.startswith("analysis.") and d.split(".", 1)[1] in RESUME_MAY_CHANGE)]
    if differ:
        raise SceneError(f"resume: the scene differs from the one of the run in {output} at "
                         f"{', '.join(differ)}; only analysis.{', analysis.'.join(RESUME_MAY_CHANGE)} "
                         f"may change (run without resume to start again)")
