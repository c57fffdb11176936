"""Plots and animations of results and sweep files (matplotlib, Agg canvas; no pyplot, no global
backend switch).

* :func:`plot_tip_displacements`: the displacement u = x − X of each beam's end node (its last node,
  ``"<beam>:end"``; for a chain of links the free end of the last one) against time (dynamics) or
  load factor (statics), global components x, y and z in three panels (the paper's Figure 2, tip
  displacements of the bi-pendulum versus time), and for a dynamic run a fourth panel with the
  kinetic, strain and potential energies and their sum.
* :func:`plot_modes`: the mode shapes of a modal analysis along each beam, in the beam's material
  frame: displacements u_1 (axial), u_2, u_3 and rotations θ_1 (twist), θ_2, θ_3, one row per mode
  titled with its dominant motion (:func:`mode_motions`) and frequency.
* :func:`plot_sweep`: a chosen output of a sweep file (``beamjax sweep -o``) against the swept values.
* :func:`animate`: the deformed beams in 3-D over the stored steps, with the outline of each
  section carried along by the node rotations; a GIF (or an MP4 where ffmpeg is installed).
* :func:`plot`: the plot that suits the file (``beamjax plot FILE -o out.png``).

The ``*_figure`` functions return the matplotlib :class:`~matplotlib.figure.Figure` (for tests and
for further editing); the ``plot_*`` functions write it as a PNG and return the path.

**Units.** Axis labels name the quantity and its unit. A scene with ``units = "SI"`` gives m, s, J,
rad and Hz; otherwise the numbers are in the scene's own consistent units and the labels say
"scene units" (angles are always rad or deg, load factors and normalised shapes have none).

**Round-off.** A curve whose largest magnitude is at most :data:`ROUND_OFF` times that of the
largest curve it is compared with (every tip displacement component of every drawn beam; every
energy; every component of one mode) is round-off, not a result: it is drawn as a dotted zero line
and its legend entry says "round-off" with its actual size, instead of filling a panel with noise.
"""

from __future__ import annotations

import functools
import os
import re
import tomllib
from typing import NamedTuple, Optional

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .io.hdf5 import is_sweep_file, read_results, read_sweep
from .results import Results

__all__ = ["plot", "plot_tip_displacements", "plot_modes", "plot_sweep", "animate",
           "tip_displacements_figure", "modes_figure", "sweep_figure", "deformed_figure",
           "mode_motions", "is_round_off", "ROUND_OFF", "MOTIONS"]

# curves at most this fraction of the largest compared curve are round-off (float64 results: the
# round-off of an exactly zero component is ~1e-12 of the others; a real effect is far above 1e-6)
ROUND_OFF = 1e-6
# the motions a mode is named by (see mode_motions)
MOTIONS = ("axial", "bending y", "bending z", "torsion")
_GLOBAL = ("x", "y", "z")
_SI = {"length": "m", "time": "s", "energy": "J", "frequency": "Hz", "force": "N, N m"}
_FIXED_UNITS = ("", "rad", "deg")  # units that do not depend on the scene's unit system


# ------------------------------------------------------------------------------------------------
# helpers: files, scenes, units, curves
# ------------------------------------------------------------------------------------------------


def _results(results_or_path) -> Results:
    if isinstance(results_or_path, Results):
        return results_or_path
    return read_results(results_or_path)


def _scene_dict(text: str) -> dict:
    try:
        return tomllib.loads(text) if text else {}
    except tomllib.TOMLDecodeError:
        return {}


def _unit(kind: str, system: Optional[str]) -> str:
    """The unit of a quantity of ``kind`` ("length", "time", ..., or a fixed unit like "rad")."""
    if kind in _FIXED_UNITS:
        return kind
    if system == "SI":
        return _SI.get(kind, kind)
    return "scene units"


def _label(quantity: str, kind: str, system: Optional[str]) -> str:
    unit = _unit(kind, system)
    return f"{quantity} ({unit})" if unit else quantity


def _frequency_text(f: float, system: Optional[str]) -> str:
    return f"{f:.4g} Hz" if system == "SI" else f"{f:.4g} cycles per time unit (scene units)"


def _title(scene: dict, what: str) -> str:
    """``"<scene title>: <what>"``, on two lines when it would not fit a figure's width."""
    title = scene.get("title", "")
    text = f"{title}: {what}" if title else what
    return f"{title}:\n{what}" if len(text) > _TITLE_CHARS else text


_TITLE_CHARS = 80  # characters of a one-line title (a 12 pt title across a 7-inch figure)


def _save(fig: Figure, out_png) -> str:
    out_png = os.fspath(out_png)
    FigureCanvasAgg(fig)
    fig.savefig(out_png, dpi=120)
    return out_png


def _peak(arrays) -> float:
    return max((float(np.max(np.abs(a))) for a in arrays if np.size(a)), default=0.0)


def is_round_off(amplitude: float, largest: float) -> bool:
    """Whether a curve of largest magnitude ``amplitude`` is round-off next to one of ``largest``."""
    return largest > 0 and amplitude <= ROUND_OFF * largest


def _curve(ax, x, y, largest, label, unit, **style):
    """Draw y(x), or a dotted zero line marked round-off when |y| is round-off next to ``largest``."""
    amplitude = float(np.max(np.abs(y))) if np.size(y) else 0.0
    if is_round_off(amplitude, largest):
        style = {**style, "linestyle": ":", "linewidth": 1.0}
        ax.plot(x, np.zeros_like(np.asarray(x, float)), label=f"{label}: round-off (max {amplitude:.1e}"
                f"{' ' + unit if unit else ''}), drawn as 0", **style)
        return False
    ax.plot(x, y, label=label, **style)
    return True


def _check_beams(results: Results, beams):
    stored = results.beams
    beams = stored if beams is None else tuple(beams)
    for b in beams:
        if b not in stored:
            raise ValueError(f"beams: {b!r} is not in these results; stored beams: "
                             f"{', '.join(stored) or 'none'}")
    return beams


# ------------------------------------------------------------------------------------------------
# tip displacements and energies
# ------------------------------------------------------------------------------------------------


def tip_displacements_figure(results_or_path, beams=None) -> Figure:
    """The figure of :func:`plot_tip_displacements`: panels u_x, u_y, u_z (and, for a dynamic
    run, the energies), x axis time t or the load factor."""
    results = _results(results_or_path)
    beams = _check_beams(results, beams)
    if results.n_steps == 0:
        raise ValueError("results: no stored steps to plot (a modal analysis about the undeformed "
                         "state has none; use plot_modes)")
    scene = _scene_dict(results.scene)
    system = scene.get("units")
    t = np.asarray(results["time"])
    u = {b: np.asarray(results[f"beams/{b}/x"])[:, -1] - np.asarray(results[f"beams/{b}/X"])[-1]
         for b in beams}
    energy = results.analysis == "dynamic" and "energy/kinetic" in results
    n = 3 + energy
    fig = Figure(figsize=(7.0, 2.3 * n + 0.6), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True)
    largest = _peak(u.values())
    length = _unit("length", system)
    for c in range(3):
        ax = axes[c]
        drawn = [_curve(ax, t, u[b][:, c], largest, b, length, color=f"C{i}") for i, b in enumerate(beams)]
        if largest > 0 and not any(drawn):
            ax.set_ylim(-largest, largest)  # on the scale of the largest component
        ax.set_ylabel(_label(f"tip u_{_GLOBAL[c]}", "length", system))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    if energy:
        K = np.asarray(results["energy/kinetic"])
        U = np.asarray(results["energy/strain"])
        V = np.asarray(results["energy/potential"])
        curves = (("kinetic", K), ("strain", U), ("potential (gravity, dead loads)", V),
                  ("total E", K + U + V))
        largest_e = _peak([c for _, c in curves])
        unit = _unit("energy", system)
        ax = axes[3]
        for i, (name, y) in enumerate(curves):
            _curve(ax, t, y, largest_e, name, unit, color="k" if name == "total E" else f"C{i + 3}")
        ax.set_ylabel(_label("energy", "energy", system))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    axes[-1].set_xlabel(_label("time t", "time", system) if results.analysis == "dynamic"
                        else "load factor")
    fig.suptitle(_title(scene, "tip displacements" + (" and energies" if energy else "")))
    return fig


def plot_tip_displacements(results_or_path, out_png, beams=None) -> str:
    """Tip displacement components (x, y, z) of each beam's end node against time or load factor;
    for a dynamic run also the energies. Round-off components are marked (module docstring).

    Args:
        results_or_path: :class:`~beamjax.results.Results` or a results file path (.h5).
        out_png: the PNG file to write.
        beams: names of the beams to draw (default: every stored beam).

    Returns:
        the PNG path.
    """
    return _save(tip_displacements_figure(results_or_path, beams), out_png)


# ------------------------------------------------------------------------------------------------
# beam geometry: layout, material frames, section mass and outline
# ------------------------------------------------------------------------------------------------


class _Beam(NamedTuple):
    name: str
    first: int  # first node in the model
    n: int  # nodes
    X: np.ndarray  # (n, 3) reference positions
    triads: np.ndarray  # (n, 3, 3) reference frames, columns E1 (axis), E2, E3
    m: Optional[float]  # mass per length
    J: Optional[np.ndarray]  # (3, 3) inertia per length in the material frame
    outline: Optional[list]  # polylines (k, 2) of the section midline, (ξ2, ξ3) about the mass centre


def _unit_rows(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _axis_triads(X: np.ndarray, e2=None) -> np.ndarray:
    """(n, 3, 3) frames of a node line X (n, 3): E1 the bisector of the adjacent element directions
    (the model's tangent at polyline vertices and on arcs), E2 from ``e2`` (default as the model's)
    carried along by parallel transport."""
    from .model import triads_from_tangents

    d = _unit_rows(np.diff(X, axis=0))
    tangents = np.concatenate([d[:1], _unit_rows(d[:-1] + d[1:]), d[-1:]])
    return np.asarray(triads_from_tangents(tangents, e2))


def _outline(section) -> Optional[list]:
    """Midline polylines (k, 2) of a section about its mass centre (None for a matrix section)."""
    from .sections import RectangleSection, ThinWalledSection

    if isinstance(section, RectangleSection):
        w, h = float(section.width) / 2, float(section.height) / 2
        return [np.array([[w, h], [w, -h], [-w, -h], [-w, h], [w, h]])]
    if not isinstance(section, ThinWalledSection):
        return None
    from .sections import contour_points

    c = np.asarray(section.mass_centre(), float)
    a, b = np.asarray(section.start, float) - c, np.asarray(section.end, float) - c
    u = np.linspace(0.0, 1.0, 17 if section.curved else 2)  # arcs drawn through 17 points
    pts = np.asarray(contour_points(a, b, np.asarray(section.sweep, float), u)[0])  # (W, P, 2)
    lines, current = [], list(pts[0])
    for w in range(1, len(a)):  # chain walls that continue each other
        if np.allclose(a[w], current[-1], atol=1e-9 * (1.0 + np.abs(a).max())):
            current.extend(pts[w, 1:])
        else:
            lines.append(np.array(current))
            current = list(pts[w])
    lines.append(np.array(current))
    return lines


@functools.lru_cache(maxsize=8)
def _built_beams(scene_text: str) -> Optional[tuple]:
    """The beams of a stored scene as :class:`_Beam` (scene order), or None when it does not build."""
    from .scene import load_scene

    try:
        built = load_scene(_scene_dict(scene_text)).beams()
    except Exception:  # noqa: BLE001 — any scene that does not build: the caller's fallback
        return None
    out, first = [], 0
    for g in built:
        m, J = g.section.mass()
        X = np.asarray(g.X, float)
        out.append(_Beam(g.name, first, len(X), X, np.asarray(g.triads, float), float(m),
                         np.asarray(J, float), _outline(g.section)))
        first += len(X)
    return tuple(out)


def _geometry(results: Results) -> list:
    """Every beam of the model (scene order) as :class:`_Beam`. From the scene stored in the
    results when it builds (exact frames, section mass, inertia and outline); otherwise from the
    stored node positions and the scene's ``elements`` and ``e2`` (no mass, inertia or outline)."""
    built = _built_beams(results.scene) if results.scene else None
    if built is not None:
        return list(built)
    scene = _scene_dict(results.scene)
    out, first = [], 0
    for b in scene.get("beams", []):
        n = int(b["elements"]) + 1
        key = f"beams/{b['name']}/X"
        X = np.asarray(results[key], float) if key in results else None
        triads = _axis_triads(X, b.get("e2")) if X is not None else None
        out.append(_Beam(b["name"], first, n, X, triads, None, None, None))
        first += n
    return out


def _arc_length(X: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))])


def _node_lengths(X: np.ndarray) -> np.ndarray:
    """(n,) length of beam that each node stands for: half of each adjacent element."""
    le = np.linalg.norm(np.diff(X, axis=0), axis=1)
    return np.concatenate([le, [0.0]]) / 2 + np.concatenate([[0.0], le]) / 2


# ------------------------------------------------------------------------------------------------
# mode shapes
# ------------------------------------------------------------------------------------------------


def _local_shape(shape, beam: _Beam):
    """(u, θ) (n, 3) each: a mode's node displacements and rotations in the material frame."""
    phi = np.asarray(shape).reshape(-1, 6)[beam.first:beam.first + beam.n]
    return (np.einsum("nji,nj->ni", beam.triads, phi[:, :3]),
            np.einsum("nji,nj->ni", beam.triads, phi[:, 3:]))


def _weighted(beams) -> bool:
    return all(b.m is not None and b.m > 0 and np.all(np.diag(b.J) > 0) for b in beams)


def _component_amplitudes(shape, beams) -> np.ndarray:
    """(6,) kinetic-energy amplitudes sqrt(Σ_nodes ℓ m u_i²), sqrt(Σ ℓ J_ii θ_i²) of a mode,
    summed over ``beams`` (ℓ the length a node stands for)."""
    e = np.zeros(6)
    for b in beams:
        u, th = _local_shape(shape, b)
        ell = _node_lengths(b.X)[:, None]
        e[:3] += np.sum(ell * b.m * u ** 2, axis=0)
        e[3:] += np.sum(ell * np.diag(b.J) * th ** 2, axis=0)
    return np.sqrt(e)


def mode_motions(results_or_path) -> list:
    """The dominant motion of each mode of a modal analysis.

    Rule: each mode's kinetic energy is split by the components of its displacements u and
    rotations θ in the material frame of every beam (E1 the axis, E2 and E3 the section axes),
    with each node standing for half of each adjacent element (length ℓ), the section's mass per
    length m and the diagonal of its inertia J: "axial" Σ ℓ m u_1², "bending y" (deflection along
    E2) Σ ℓ (m u_2² + J_33 θ_3²), "bending z" (deflection along E3) Σ ℓ (m u_3² + J_22 θ_2²),
    "torsion" Σ ℓ J_11 θ_1², summed over all beams. The mode is named by the largest share.

    Returns:
        one ``(motion, shares)`` per mode: ``motion`` one of :data:`MOTIONS` (or None when the
        sections' mass and inertia are unknown: a scene that does not build or a section without
        mass or rotary inertia), ``shares`` a dict motion -> fraction of the kinetic energy (empty
        when None).
    """
    results = _results(results_or_path)
    if "modal/shapes" not in results:
        raise ValueError(f"results: not a modal analysis (analysis = {results.analysis!r})")
    beams = _geometry(results)
    shapes = np.asarray(results["modal/shapes"])
    if not beams or not _weighted(beams):
        return [(None, {}) for _ in shapes]
    out = []
    for shape in shapes:
        a2 = _component_amplitudes(shape, beams) ** 2
        groups = np.array([a2[0], a2[1] + a2[5], a2[2] + a2[4], a2[3]])
        shares = groups / groups.sum() if groups.sum() > 0 else groups
        out.append((MOTIONS[int(np.argmax(shares))], dict(zip(MOTIONS, (float(s) for s in shares)))))
    return out


def _motion_text(motion, shares) -> str:
    if motion is None:
        return "motion not named (section mass and inertia unknown)"
    text = f"{motion} {shares[motion]:.0%}"
    others = sorted(((s, m) for m, s in shares.items() if m != motion and s >= 0.1), reverse=True)
    return text + "".join(f", {m} {s:.0%}" for s, m in others)


def modes_figure(results_or_path, modes=None) -> Figure:
    """The figure of :func:`plot_modes`: one row per mode, displacements (left) and rotations
    (right) in the material frame against arc length."""
    results = _results(results_or_path)
    if "modal/frequencies" not in results:
        raise ValueError(f"results: not a modal analysis (analysis = {results.analysis!r}); use "
                         f"plot_tip_displacements")
    scene = _scene_dict(results.scene)
    system = scene.get("units")
    freqs = np.asarray(results["modal/frequencies"])
    shapes = np.asarray(results["modal/shapes"])
    modes = list(range(min(len(freqs), 8))) if modes is None else list(modes)
    for k in modes:
        if not 0 <= k < len(freqs):
            raise ValueError(f"modes: {k} is not a mode of these results (0 to {len(freqs) - 1})")
    every = _geometry(results)
    if not every:
        raise ValueError("results: the stored scene has no [[beams]]: the mode shapes cannot be placed")
    stored = [b for b in every if b.name in results.beams and b.X is not None]
    motions = mode_motions(results)
    weighted = _weighted(every)
    fig = Figure(figsize=(11.0, 2.4 * len(modes) + 0.8), layout="constrained")
    axes = fig.subplots(len(modes), 2, squeeze=False)
    styles = ("-", "--", ":", "-.")
    names = (("u_1 axial", "u_2", "u_3"), ("θ_1 twist", "θ_2", "θ_3"))
    for row, k in zip(axes, modes):
        local = [_local_shape(shapes[k], b) for b in stored]
        u_max = _peak([u for u, _ in local])
        th_max = _peak([th for _, th in local])
        if weighted:  # components compared by their share of the kinetic energy (mode_motions)
            amp = _component_amplitudes(shapes[k], every)
            largest = [amp.max()] * 2
            comp_amp = [amp[:3], amp[3:]]
        else:  # displacements and rotations compared among themselves
            largest = [u_max, th_max]
            comp_amp = [np.array([_peak([u[:, c] for u, _ in local]) for c in range(3)]),
                        np.array([_peak([th[:, c] for _, th in local]) for c in range(3)])]
        peaks = []  # the largest |u| and |θ| of the components that are not round-off
        for col, ax in enumerate(row):
            real = [c for c in range(3) if not is_round_off(comp_amp[col][c], largest[col])]
            peaks.append(_peak([part[col][:, c] for part in local for c in real]))
            scale = peaks[-1] or 1.0
            for ib, (b, part) in enumerate(zip(stored, local)):
                s = _arc_length(b.X)
                for c in range(3):
                    label = f"{b.name}: {names[col][c]}" if len(stored) > 1 else names[col][c]
                    style = dict(color=f"C{c + 3 * col}", linestyle=styles[ib % len(styles)])
                    if c in real:
                        ax.plot(s, part[col][:, c] / scale, label=label, **style)
                    else:
                        ax.plot(s, np.zeros_like(s), label=f"{label}: round-off, drawn as 0",
                                **{**style, "linestyle": ":", "linewidth": 1.0})
            ax.set_ylim(-1.1, 1.1)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize="x-small")
        row[0].set_ylabel("u_i / max|u|")
        row[1].set_ylabel("θ_i / max|θ|")
        motion, shares = motions[k]
        row[0].set_title(f"mode {k + 1}: {_motion_text(motion, shares)}; f = "
                         f"{_frequency_text(freqs[k], system)}", fontsize="medium", loc="left")
        per = "m" if system == "SI" else "length unit (scene units)"
        if peaks[0] > 0:
            ratio = f"max|θ| / max|u| = {peaks[1] / peaks[0]:.3g} rad per {per}"
        else:
            ratio = "displacements round-off" if u_max > 0 else "displacements zero"
        row[1].set_title(ratio, fontsize="small", loc="right")
    for ax in axes[-1]:
        ax.set_xlabel(_label("arc length s along the beam", "length", system))
    fig.suptitle(_title(scene, "mode shapes in the beam frame (E1 axis, E2, E3 section axes)"))
    return fig


def plot_modes(results_or_path, out_png, modes=None) -> str:
    """Mode shapes of a modal analysis: for every stored beam, against the arc length from its
    start, the displacements u_1 (axial), u_2, u_3 (normalised by the mode's largest |u|) and the
    rotations θ_1 (twist), θ_2, θ_3 (by its largest |θ|) in the beam's material frame (E1 along
    the axis, E2 and E3 the section axes). Each mode is titled with its dominant motion and the
    shares of the others (:func:`mode_motions`) and its frequency; components whose kinetic-energy
    amplitude is round-off next to the mode's largest are drawn as zero lines marked round-off.

    Args:
        results_or_path: modal :class:`~beamjax.results.Results` or a results file path.
        out_png: the PNG file to write.
        modes: 0-based mode indices to draw (default: all, at most 8).

    Returns:
        the PNG path.
    """
    return _save(modes_figure(results_or_path, modes), out_png)


# ------------------------------------------------------------------------------------------------
# sweeps
# ------------------------------------------------------------------------------------------------

_OUTPUT = re.compile(r"\s*([\w/.-]+)\s*(\[[-\d,\s]*\])?\s*")


def _input_unit(path: str) -> str:
    """The schema unit of a numeric key path (e.g. "laminates.skin.angles" -> "deg")."""
    from .scene.schema import SCHEMA

    parts = path.split(".")
    table = next((t for t in SCHEMA if t.name == parts[0]), None)
    if table is None:
        return ""
    keys = table.all_keys()
    for name in parts[1:] if table.form == "single" else parts[2:]:
        key = keys.get(name)
        if key is None:
            return ""
        if key.table is None:
            return key.unit
        keys = key.table.all_keys()
    return ""


def _input_label(name: str, system, path: str) -> str:
    unit = _input_unit(path)
    if unit not in _FIXED_UNITS and system != "SI":
        unit = "scene units"
    return f"{name} ({unit})" if unit else name


def _dataset_kind(key: str) -> tuple:
    """(quantity, unit kind) of a results dataset."""
    if key == "modal/frequencies":
        return "natural frequency", "frequency"
    if key.startswith("beams/") and key.endswith(("/x", "/X")):
        return "position", "length"
    if key.endswith("/rotation"):
        return "rotation vector", "rad"
    if key.startswith("energy/"):
        return f"{key.split('/')[-1]} energy", "energy"
    if key.startswith("joints/"):
        return "joint force kλ", "force"
    if "/failure/" in key and not key.endswith(("_wall", "_ply")):
        return "failure index", ""
    return key, ""


def _sweep_coordinates(values: dict, B: int) -> dict:
    """Swept path -> (name, (B,) one number per design, or None). A vector input is one number per
    design when the entries that vary over the designs vary together: all of them (named by the
    path, e.g. every ply angle) or one (named with its index, ``loads.0.value[2]``); None when
    entries vary differently."""
    out = {}
    for p, v in values.items():
        v = np.asarray(v, float)
        flat = v.reshape(B, -1)
        cols = [i for i in range(flat.shape[1]) if np.ptp(flat[:, i]) > 0]
        if not cols:
            out[p] = (p, flat[:, 0])
        elif not all(np.array_equal(flat[:, i], flat[:, cols[0]]) for i in cols):
            out[p] = (p, None)
        elif len(cols) == flat.shape[1] or v.ndim == 1:
            out[p] = (p, flat[:, cols[0]])
        else:
            index = [", ".join(str(int(j)) for j in np.unravel_index(i, v.shape[1:])) for i in cols]
            out[p] = (p + "".join(f"[{i}]" for i in index[:1]) + (f" (and {', '.join(index[1:])})"
                                                                  if len(index) > 1 else ""),
                      flat[:, cols[0]])
    return out


def _sweep_curves(data: dict, y, system):
    """(curves [(label, (B,) values)], y label, unit) of the output ``y`` of a sweep."""
    if y is None:
        if "modal/frequencies" in data:
            f = np.asarray(data["modal/frequencies"])
            return ([(f"mode {i + 1}", f[:, i]) for i in range(f.shape[1])],
                    _label("natural frequency f", "frequency", system), _unit("frequency", system))
        beams = sorted({k.split("/")[1] for k in data if k.startswith("beams/") and k.endswith("/x")})
        if not beams:
            raise ValueError("sweep: no stored beam positions to plot; choose an output with "
                             f"y = DATASET[INDEX]; datasets: {', '.join(sorted(data))}")
        curves = []
        for b in beams:
            u = np.asarray(data[f"beams/{b}/x"])[:, -1, -1] - np.asarray(data[f"beams/{b}/X"])[:, -1]
            curves += [(f"{b}: u_{_GLOBAL[c]}", u[:, c]) for c in range(3)]
        return (curves, _label("tip displacement u at the last stored step", "length", system),
                _unit("length", system))
    m = _OUTPUT.fullmatch(y)
    if m is None:
        raise ValueError(f"y {y!r}: expected DATASET or DATASET[INDEX], e.g. "
                         f"\"beams/b/rotation[-1,-1,0]\" or \"modal/frequencies[0]\"")
    key, index = m.group(1), m.group(2)
    if key not in data:
        raise ValueError(f"y {y!r}: {key!r} is not a dataset of this sweep; datasets: "
                         f"{', '.join(sorted(k for k in data if k != 'time'))}")
    idx = tuple(int(i) for i in index.strip("[]").split(",") if i.strip()) if index else ()
    arr = np.asarray(data[key])
    try:
        v = arr[(slice(None),) + idx]
    except IndexError:
        raise ValueError(f"y {y!r}: index {list(idx)} is out of range for {key} of shape "
                         f"{arr.shape[1:]} per design") from None
    if v.ndim > 2:
        example = ", ".join(["-1"] * (v.ndim - 1))
        raise ValueError(f"y {y!r}: {key}{index or ''} is an array of shape {v.shape[1:]} per design; "
                         f"index it down to one number or one row, e.g. {key}[{example}]")
    quantity, kind = _dataset_kind(key)
    label = _label(f"{quantity}: {key}{index or ''}", kind, system)
    if v.ndim == 1:
        return [(f"{key}{index or ''}", v)], label, _unit(kind, system)
    return [(f"{key}{index or ''}[{i}]", v[:, i]) for i in range(v.shape[1])], label, _unit(kind, system)


def sweep_figure(path, y=None) -> Figure:
    """The figure of :func:`plot_sweep`."""
    values, data, attrs = read_sweep(path)
    scene = _scene_dict(attrs.get("scene", ""))
    system = scene.get("units")
    B = int(attrs.get("n_designs", len(next(iter(values.values())))))
    curves, ylabel, unit = _sweep_curves(data, y, system)
    ok = np.ones(B, bool)
    if "solver/converged" in data:
        ok = np.asarray(data["solver/converged"]).reshape(B, -1).all(axis=1)
    coords = _sweep_coordinates(values, B)
    varying = [p for p, (_, c) in coords.items() if c is None or np.ptp(c) > 0]
    fig = Figure(figsize=(7.5, 5.0), layout="constrained")
    ax = fig.add_subplot()
    if varying and coords[varying[-1]][1] is not None:
        xpath = varying[-1]  # the fastest varying path of an outer product (beamjax.design.grid)
        name, x = coords[xpath]
        ax.set_xlabel(_input_label(name, system, xpath))
        others = varying[:-1]
    else:
        x = np.arange(B, dtype=float)
        ax.set_xlabel("design" + (f" (the entries of {varying[-1]} vary differently)" if varying else ""))
        others = []
    if any(coords[p][1] is None for p in others):
        raise ValueError(f"sweep: the entries of {', '.join(p for p in others if coords[p][1] is None)} "
                         f"vary differently from design to design; only the last swept input may do "
                         f"so (it is plotted against the design number)")
    keys = [tuple(coords[p][1][i] for p in others) for i in range(B)]
    groups = sorted(set(keys))
    largest = _peak([np.where(ok, c, 0.0) for _, c in curves])
    style = 0
    for name, values_ in curves:
        for g in groups:
            sel = np.array([k == g for k in keys]) & ok
            label = name + "".join(f", {coords[p][0]} = {v:.4g}" for p, v in zip(others, g))
            order = np.argsort(x[sel])
            _curve(ax, x[sel][order], np.asarray(values_, float)[sel][order], largest, label, unit,
                   color=f"C{style % 10}", marker="o", markersize=3)
            style += 1
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="x-small")
    failed = int((~ok).sum())
    what = f"sweep of {B} designs" + (f" ({failed} not converged, not drawn)" if failed else "")
    fig.suptitle(_title(scene, what))
    return fig


def plot_sweep(path, out_png, y=None) -> str:
    """One output of a sweep file against the swept values.

    The x axis is the swept input that varies fastest (the last ``--set`` of an outer product); the
    other swept inputs give one curve per value. A vector input with one value in every entry
    (``start:stop:num`` on ply angles) is plotted by that value; one whose entries differ is plotted
    against the design number. Designs that did not converge are left out (the title says how many).

    Args:
        path: a sweep file (``beamjax sweep -o``; :func:`~beamjax.io.hdf5.write_sweep`).
        out_png: the PNG file to write.
        y: the output, ``"DATASET"`` or ``"DATASET[INDEX]"`` (a numpy-style index of one design's
            array, which must leave a number or a row, e.g. ``"beams/b/rotation[-1,-1,0]"``).
            Default: the natural frequencies of a modal sweep, else the tip displacement of each
            stored beam at the last stored step.

    Returns:
        the PNG path.
    """
    return _save(sweep_figure(path, y), out_png)


# ------------------------------------------------------------------------------------------------
# 3-D views and animation
# ------------------------------------------------------------------------------------------------


def _rotation_matrices(theta: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors -> (..., 3, 3) rotation matrices (Rodrigues' formula)."""
    a = np.linalg.norm(theta, axis=-1)[..., None, None]
    K = np.zeros(theta.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -theta[..., 2], theta[..., 1], -theta[..., 0]
    K = K - np.swapaxes(K, -1, -2)
    small = a < 1e-6
    safe = np.where(small, 1.0, a)
    s = np.where(small, 1.0 - a ** 2 / 6.0, np.sin(safe) / safe)
    c = np.where(small, 0.5 - a ** 2 / 24.0, (1.0 - np.cos(safe)) / safe ** 2)
    return np.eye(3) + s * K + c * (K @ K)


class _Scene3D:
    """The deformed beams of a results file drawn in 3-D; :meth:`draw` moves them to a step."""

    def __init__(self, results: Results, fig: Figure, steps):
        from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3-D projection)

        self.results = results
        self.scene = _scene_dict(results.scene)
        self.system = self.scene.get("units")
        self.beams = [b for b in _geometry(results) if b.name in results.beams]
        if not self.beams:
            self.beams = [_Beam(b, 0, 0, np.asarray(results[f"beams/{b}/X"], float),
                                _axis_triads(np.asarray(results[f"beams/{b}/X"], float)), None, None, None)
                          for b in results.beams]
        self.ax = fig.add_subplot(projection="3d", proj_type="ortho")  # parallel lines stay parallel
        fig.subplots_adjust(left=0.0, right=0.92, bottom=0.1, top=0.92)  # room for the axis labels
        self.lines = []
        for i, b in enumerate(self.beams):
            axis, = self.ax.plot([], [], [], color=f"C{i}", linewidth=2.0, label=b.name,
                                 gid=f"{b.name}:axis")
            rings = [self.ax.plot([], [], [], color=f"C{i}", linewidth=0.6, gid=f"{b.name}:section")[0]
                     for _ in self._ring_nodes(b) for _ in (b.outline or [])]
            strings = [self.ax.plot([], [], [], color=f"C{i}", linewidth=0.4, alpha=0.7,
                                    gid=f"{b.name}:along")[0]
                       for line in (b.outline or []) for _ in self._string_points(line)]
            self.lines.append((axis, rings, strings))
        self._limits(steps)
        length = _unit("length", self.system)
        self.ax.set_xlabel(f"x ({length})")
        self.ax.set_ylabel(f"y ({length})")
        self.ax.set_zlabel(f"z ({length})")
        outlines = all(b.outline is not None for b in self.beams)
        self.ax.legend(loc="upper left", fontsize="x-small",
                       title=None if outlines else "no section outline (matrix section or scene "
                                                   "not loadable)", title_fontsize="x-small")
        self.time_text = fig.suptitle("")

    @staticmethod
    def _ring_nodes(b: _Beam):
        """The nodes that show the section outline: every node, or about 25 along a long beam."""
        n = len(b.X)
        return sorted(set(range(0, n, max(1, (n - 1) // 24))) | {n - 1})

    @staticmethod
    def _string_points(line):
        """The outline points joined along the beam: at most about 16 (a closed outline's repeated
        first point once)."""
        k = len(line) - 1 if len(line) > 2 and np.allclose(line[0], line[-1]) else len(line)
        return range(0, k, max(1, k // 16))

    def _state(self, b: _Beam, step: int):
        """(axis (n, 3), sections (n, k, 3) per outline polyline) at a stored step."""
        x = np.asarray(self.results[f"beams/{b.name}/x"])[step]
        key = f"beams/{b.name}/rotation"
        theta = np.asarray(self.results[key])[step] if key in self.results else np.zeros_like(x)
        frames = _rotation_matrices(theta) @ b.triads  # current e_i = Λ(θ) E_i (columns)
        sections = [x[:, None, :] + line[None, :, 0, None] * frames[:, None, :, 1]
                    + line[None, :, 1, None] * frames[:, None, :, 2] for line in (b.outline or [])]
        return x, sections

    def _limits(self, steps):
        pts = []
        for step in steps:
            for b in self.beams:
                x, sections = self._state(b, step)
                pts += [x.reshape(-1, 3)] + [s.reshape(-1, 3) for s in sections]
        pts = np.concatenate(pts)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        span = max(float(np.max(hi - lo)), 1e-12)
        ranges = np.maximum(hi - lo, 0.25 * span)  # a flat scene keeps a readable depth
        mid = (lo + hi) / 2
        self.ax.set_xlim(mid[0] - ranges[0] / 2, mid[0] + ranges[0] / 2)
        self.ax.set_ylim(mid[1] - ranges[1] / 2, mid[1] + ranges[1] / 2)
        self.ax.set_zlim(mid[2] - ranges[2] / 2, mid[2] + ranges[2] / 2)
        self.ax.set_box_aspect(ranges)
        for name, r in zip("xyz", ranges):  # fewer ticks on a short axis
            self.ax.locator_params(axis=name, nbins=max(2, min(6, int(round(6 * r / ranges.max())))))

    def draw(self, step: int) -> None:
        for b, (axis, rings, strings) in zip(self.beams, self.lines):
            x, sections = self._state(b, step)
            axis.set_data_3d(x[:, 0], x[:, 1], x[:, 2])
            ring_iter = iter(rings)
            for j in self._ring_nodes(b):
                for s in sections:
                    next(ring_iter).set_data_3d(s[j, :, 0], s[j, :, 1], s[j, :, 2])
            string_iter = iter(strings)
            for line, s in zip(b.outline or [], sections):
                for p in self._string_points(line):
                    next(string_iter).set_data_3d(s[:, p, 0], s[:, p, 1], s[:, p, 2])
        t = float(np.asarray(self.results["time"])[step])
        when = (f"t = {t:.4g} {_unit('time', self.system)}" if self.results.analysis == "dynamic"
                else f"load factor {t:.4g}")
        self.time_text.set_text(_title(self.scene, f"deformed beams, {when}"))


def _steps_of(results: Results) -> int:
    if results.n_steps == 0:
        raise ValueError("results: no stored steps to draw (a modal analysis about the undeformed "
                         "state has none; use plot_modes)")
    return results.n_steps


def deformed_figure(results_or_path, step: int = -1) -> Figure:
    """A 3-D view of the deformed beams at one stored step (default: the last), the outline of
    each section drawn at the nodes in the current frame e_i = Λ(θ) E_i and joined along the beam
    (the frames of :func:`animate`)."""
    results = _results(results_or_path)
    T = _steps_of(results)
    step = step % T
    fig = Figure(figsize=(7.0, 6.0))
    view = _Scene3D(results, fig, [step])
    view.draw(step)
    return fig


def animate(results_or_path, out, frames: int = 60, fps: float = 15.0) -> str:
    """Animate the deformed beams in 3-D over the stored steps (:func:`deformed_figure` per frame).

    Args:
        results_or_path: :class:`~beamjax.results.Results` (static or dynamic) or a results file.
        out: the file to write: ``.gif`` (Pillow, which comes with matplotlib) or ``.mp4`` (needs
            ffmpeg on the PATH).
        frames: at most this many frames, at stored steps spread evenly from the first to the last.
        fps: frames per second.

    Returns:
        the path written.
    """
    from matplotlib import animation

    results = _results(results_or_path)
    out = os.fspath(out)
    suffix = os.path.splitext(out)[1].lower()
    if suffix == ".gif":
        writer = animation.PillowWriter(fps=fps)
    elif suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ValueError(f"{out}: an .mp4 needs ffmpeg, which is not installed; write a .gif")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        raise ValueError(f"{out}: the animation is written as .gif or .mp4, not {suffix or 'no suffix'!r}")
    if int(frames) != frames or frames < 1:
        raise ValueError(f"frames = {frames!r}: need an integer >= 1")
    T = _steps_of(results)
    steps = np.unique(np.round(np.linspace(0, T - 1, min(int(frames), T))).astype(int))
    fig = Figure(figsize=(6.4, 5.2))
    FigureCanvasAgg(fig)
    view = _Scene3D(results, fig, steps)
    with writer.saving(fig, out, dpi=90):
        for step in steps:
            view.draw(int(step))
            writer.grab_frame()
    return out


# ------------------------------------------------------------------------------------------------
# dispatch
# ------------------------------------------------------------------------------------------------


def plot(results_or_path, out_png, y=None) -> str:
    """:func:`plot_sweep` for a sweep file, :func:`plot_modes` for a modal analysis,
    :func:`plot_tip_displacements` otherwise; ``y`` (a sweep's output) only for sweep files."""
    if not isinstance(results_or_path, Results) and is_sweep_file(results_or_path):
        return plot_sweep(results_or_path, out_png, y)
    if y is not None:
        raise ValueError(f"y = {y!r}: a chosen output is plotted from sweep files only (beamjax sweep "
                         f"-o); this is a results file")
    results = _results(results_or_path)
    if results.analysis == "modal":
        return plot_modes(results, out_png)
    return plot_tip_displacements(results, out_png)
