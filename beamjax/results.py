"""Results: the arrays of a results file, by their path (the layout of the HDF5 file, below).

:class:`Results` is an equinox Module holding a dict ``path -> array`` with the paths of the HDF5
layout and the file's root attributes as static fields. Paths (``T`` = number of *stored* steps,
the ``[output]`` subset; ``n`` = nodes of a beam; ``n_c`` = constraints of a joint):

* every analysis with steps: ``time`` (T,) (load factor for statics, time for dynamics),
  ``beams/<name>/x`` (T, n, 3), ``beams/<name>/rotation`` (T, n, 3), ``energy/strain`` (T,),
  ``energy/potential`` (T,), ``solver/iterations`` (T,), ``solver/residual`` (T,),
  ``joints/<i>/force`` (T, n_c) (scenes with joints; i is the 0-based scene order);
* dynamics also ``energy/kinetic`` (T,);
* with ``[output] failure``: ``beams/<name>/failure/<criterion>`` (T, n − 1), the largest failure
  index over each element's section, and ``<criterion>_wall``, ``<criterion>_ply`` (T, n − 1) int,
  where it is (``beamjax.recovery``);
* modal: ``modal/frequencies`` (m,) Hz and ``modal/shapes`` (m, 6 n_nodes) (all nodes, model order,
  [u, θ] per node), plus the static state as step 0 for ``about = "static"``;
* always ``beams/<name>/X`` (n, 3).

:class:`StaticRecorder` and :class:`DynamicRecorder` turn solver output into these arrays (one step
or one chunk of steps at a time), so the same code fills the in-memory Results and streams the
HDF5 file (``beamjax.io.hdf5``).
"""

from __future__ import annotations

import json
from typing import Iterable, Optional, Sequence

import equinox as eqx
import jax
import numpy as np

__all__ = ["Results", "StaticRecorder", "DynamicRecorder", "results_from_static",
           "results_from_dynamic", "joint_force_data", "stack_steps", "beam_ranges", "RESULTS_VERSION"]

RESULTS_VERSION = "1"  # layout version of the results file


class Results(eqx.Module):
    """The results of one analysis: ``results["beams/upper/x"]``, ``results["time"]``, ...

    Attributes:
        data: path -> array (see the module docstring). Per stored step (leading axis T):
            ``time`` (T,), ``beams/<name>/x`` (T, n, 3) node positions x = X + u in the global
            frame, ``beams/<name>/rotation`` (T, n, 3) total rotation vectors θ,
            ``energy/kinetic`` (T,) (dynamics), ``energy/strain`` (T,) Σ_e Π_e (F23),
            ``energy/potential`` (T,) potential of gravity and dead forces −Σ f·u,
            ``solver/iterations`` (T,) (Newton iterations of the step; for dynamics with
            ``[output] every = k`` the sum over the k time steps), ``solver/residual`` (T,) final
            relative residuals, ``joints/<i>/force`` (T, n_c) the multipliers kλ of joint i (the
            joint's force on its node B is −Bᵀkλ: for the position rows of a hinge or spherical
            joint, −kλ). Per beam: ``beams/<name>/X`` (n, 3) reference positions. Modal:
            ``modal/frequencies`` (m,) Hz, ``modal/shapes`` (m, 6 n_nodes).
        analysis: "static" | "dynamic" | "modal".
        status: "success" | "failed" | "running" (a file whose run ended without closing it) |
            "interrupted".
        message: the solver's summary or failure message.
        precision: dtype of the stored floats, "float64" | "float32".
        version: beamjax version that wrote them; ``jax_version``; ``scene``: the scene as TOML.
        compile_seconds, run_seconds: JAX compile time and the rest of the solve's wall time.
        warnings: what the run found outside the model's range of accuracy (each line starts with
            the key path to change): walls too thick for thin-walled theory, elements turned too
            far for their interpolation, the size warnings of the scene.
    """

    data: dict
    analysis: str = eqx.field(static=True, default="static")
    status: str = eqx.field(static=True, default="success")
    message: str = eqx.field(static=True, default="")
    precision: str = eqx.field(static=True, default="float64")
    version: str = eqx.field(static=True, default="")
    jax_version: str = eqx.field(static=True, default="")
    scene: str = eqx.field(static=True, default="")
    compile_seconds: float = eqx.field(static=True, default=0.0)
    run_seconds: float = eqx.field(static=True, default=0.0)
    warnings: tuple = eqx.field(static=True, default=())

    def __getitem__(self, path: str):
        try:
            return self.data[path]
        except KeyError:
            raise KeyError(f"{path!r} is not in these results; available: "
                           f"{', '.join(self.keys())}") from None

    def __contains__(self, path) -> bool:
        return path in self.data

    def keys(self) -> list[str]:
        """The dataset paths, sorted."""
        return sorted(self.data)

    def items(self):
        return [(k, self.data[k]) for k in self.keys()]

    @property
    def converged(self):
        """Whether the solve succeeded: status "success"; for a traced solve (status "traced"),
        whether every step of ``solver/converged`` converged (a JAX bool)."""
        if self.status == "traced":
            return jax.numpy.all(self.data["solver/converged"]) if "solver/converged" in self.data else True
        return self.status == "success"

    @property
    def beams(self) -> tuple[str, ...]:
        """Names of the beams stored (the ``[output] beams`` subset)."""
        return tuple(sorted({k.split("/")[1] for k in self.data if k.startswith("beams/")}))

    @property
    def n_steps(self) -> int:
        """T, the number of stored steps (0 for a modal analysis about the undeformed state)."""
        return int(np.shape(self.data["time"])[0]) if "time" in self.data else 0

    def attrs(self) -> dict:
        """The root attributes of the results file."""
        return {"beamjax_version": self.version, "jax_version": self.jax_version,
                "scene": self.scene, "analysis": self.analysis, "precision": self.precision,
                "compile_seconds": self.compile_seconds, "run_seconds": self.run_seconds,
                "status": self.status, "message": self.message, "results_version": RESULTS_VERSION,
                "warnings": json.dumps(list(self.warnings))}


@eqx.filter_jit
def _energies(model, q, t):
    """(strain energy, load potential) of state q (n, 6) at load factor t; both scalars."""
    return model.strain_energy(q), model.load_potential(q, t)


def beam_ranges(model, beams):
    """(name, first node, n_nodes) of the beams to store (all, in model order, by default)."""
    names = [b for b, _, _ in model.beam_ranges]
    beams = names if beams is None else list(beams)
    for b in beams:
        if b not in names:
            raise ValueError(f"output beams: {b!r} is not a beam of the model; beams: {names}")
    return [(b, f, n) for b, f, n in model.beam_ranges if b in beams]


class _Recorder:
    """The stored beams of a model: their node ranges and reference positions."""

    def __init__(self, model, beams: Optional[Sequence[str]] = None):
        self.model = model
        self.ranges = beam_ranges(model, beams)
        self.X = np.asarray(model.X)
        self.dtype = self.X.dtype

    def static_arrays(self) -> dict:
        """Arrays without a step axis: ``beams/<name>/X`` (n, 3)."""
        return {f"beams/{b}/X": self.X[f:f + n] for b, f, n in self.ranges}


class StaticRecorder(_Recorder):
    """Converts converged static steps into results arrays, keeping the ``[output]`` subset.

    A step k (0 = the reference state) is stored when ``k % every == 0`` or when it reaches the
    final load factor 1 (so the end state is always stored).

    Args:
        model: the :class:`~beamjax.model.Model` that was solved.
        beams: names of the beams to store (default: all, in model order).
        every: store every n-th step (>= 1).
    """

    def __init__(self, model, beams: Optional[Sequence[str]] = None, every: int = 1):
        if int(every) != every or every < 1:
            raise ValueError(f"output every = {every!r} is invalid: need an integer >= 1")
        super().__init__(model, beams)
        self.every = int(every)

    def reference_step(self, joint_forces=None) -> dict:
        """The arrays of the reference state (load factor 0, q = 0; ``joint_forces`` as in
        :meth:`step`)."""
        return self.step(0, 0.0, np.zeros((self.X.shape[0], 6), self.dtype), 0, 0.0, joint_forces)

    def joint_forces(self, solution) -> dict:
        """``joints/<i>/force`` (T, n_c) of the stored steps of a `StaticSolution`."""
        keep = [self.stores(k, float(t)) for k, t in enumerate(solution.load_factors)]
        return joint_force_data(solution.joint_forces, keep, self.dtype)

    def stores(self, k: int, load_factor: float) -> bool:
        return k % self.every == 0 or bool(np.isclose(load_factor, 1.0, rtol=0.0, atol=1e-12))

    def step(self, k: int, load_factor: float, q, iterations: int, residual: float,
             joint_forces=None) -> Optional[dict]:
        """Arrays of one converged step (no step axis), or None if step k is not stored.

        q: (n_nodes, 6) [u, θ] per node; joint_forces: optional tuple of (n_c,) kλ per joint, stored
        as ``joints/<i>/force``.
        """
        if not self.stores(k, load_factor):
            return None
        q = np.asarray(q)
        strain, potential = _energies(self.model, jax.numpy.asarray(q),
                                      jax.numpy.asarray(load_factor, self.dtype))
        out = {"time": np.asarray(load_factor, self.dtype)}
        for b, f, n in self.ranges:
            out[f"beams/{b}/x"] = self.X[f:f + n] + q[f:f + n, :3]
            out[f"beams/{b}/rotation"] = q[f:f + n, 3:]
        out["energy/strain"] = np.asarray(strain, self.dtype)
        out["energy/potential"] = np.asarray(potential, self.dtype)
        out["solver/iterations"] = np.asarray(iterations, np.int32)
        out["solver/residual"] = np.asarray(residual, self.dtype)
        for i, f in enumerate(joint_forces or ()):
            out[f"joints/{i}/force"] = np.asarray(f, self.dtype)
        return out


def joint_force_data(joint_forces, keep=None, dtype=None) -> dict:
    """``{"joints/<i>/force": (T, n_c)}`` from a tuple of per-joint (T_all, n_c) arrays, keeping
    the steps where ``keep`` (a (T_all,) bool sequence) is true (all by default)."""
    out = {}
    for i, f in enumerate(joint_forces):
        f = np.asarray(f) if dtype is None else np.asarray(f, dtype)
        out[f"joints/{i}/force"] = f if keep is None else f[np.asarray(keep, bool)]
    return out


class DynamicRecorder(_Recorder):
    """Converts the stored steps of a transient solve into results arrays (``[output] beams``).

    Works on blocks of steps with a leading axis T, as `solve_dynamic` passes them to its
    ``on_chunk`` callback (keys t, q (T, n, 6), joint_forces, iterations, residual, kinetic,
    strain, potential); the ``every`` subset is done by the solver.

    Args:
        model: the :class:`~beamjax.model.Model` that is solved.
        beams: names of the beams to store (default: all, in model order).
    """

    def block(self, out: dict) -> dict:
        """Results arrays (leading axis T) of one block of stored steps."""
        q = np.asarray(out["q"])
        data = {"time": np.asarray(out["t"], self.dtype)}
        for b, f, n in self.ranges:
            data[f"beams/{b}/x"] = self.X[f:f + n] + q[:, f:f + n, :3]
            data[f"beams/{b}/rotation"] = q[:, f:f + n, 3:]
        for key in ("kinetic", "strain", "potential"):
            data[f"energy/{key}"] = np.asarray(out[key], self.dtype)
        data["solver/iterations"] = np.asarray(out["iterations"], np.int32)
        data["solver/residual"] = np.asarray(out["residual"], self.dtype)
        data.update(joint_force_data(out["joint_forces"], dtype=self.dtype))
        return data

    def solution_block(self, solution) -> dict:
        """Results arrays of every stored step of a `DynamicSolution`."""
        return self.block({"t": solution.time, "q": solution.q,
                           "joint_forces": solution.joint_forces,
                           "iterations": solution.iterations, "residual": solution.residual,
                           "kinetic": solution.kinetic, "strain": solution.strain,
                           "potential": solution.potential})


def results_from_dynamic(solution, model, *, beams=None, **attrs) -> Results:
    """:class:`Results` of a :class:`~beamjax.solvers.dynamic.DynamicSolution` (its stored steps,
    the ``[output] beams`` subset ``beams``); ``attrs``: further static fields of Results."""
    rec = DynamicRecorder(model, beams)
    data = {**rec.static_arrays(), **rec.solution_block(solution)}
    attrs.setdefault("precision", str(rec.dtype))
    attrs.setdefault("compile_seconds", float(solution.compile_seconds))
    attrs.setdefault("run_seconds", float(solution.run_seconds))
    return Results(data=data, analysis="dynamic", status=solution.status,
                   message=solution.message, **attrs)


def stack_steps(steps: Iterable[dict], static: dict) -> dict:
    """Stack per-step dicts along a new leading axis T and add the static arrays."""
    steps = list(steps)
    data = {k: np.asarray(v) for k, v in static.items()}
    if steps:
        for key in steps[0]:
            data[key] = np.stack([s[key] for s in steps])
    return data


def results_from_static(solution, model, *, beams=None, every: int = 1, **attrs) -> Results:
    """:class:`Results` of a :class:`~beamjax.solvers.static.StaticSolution`.

    Args:
        solution: the solution (load_factors (T,), q (T, n_nodes, 6), iterations, residual).
        model: the model that was solved (reference positions, energies).
        beams, every: the ``[output]`` subset (see :class:`StaticRecorder`).
        attrs: further static fields of :class:`Results` (version, scene, timings, ...).
    """
    rec = StaticRecorder(model, beams, every)
    steps = [rec.step(k, float(t), q, int(i), float(r)) for k, (t, q, i, r) in enumerate(
        zip(solution.load_factors, solution.q, solution.iterations, solution.residual))]
    data = stack_steps([s for s in steps if s is not None], rec.static_arrays())
    data.update(rec.joint_forces(solution))
    attrs.setdefault("precision", str(rec.dtype))
    return Results(data=data, analysis="static", status=solution.status, message=solution.message,
                   **attrs)
