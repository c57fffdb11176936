"""Value checks of scene keys (one per type of :data:`beamjax.scene.schema.TYPES`) and the checks
that relate several keys of one entry (one function per table).

Every check raises :class:`SceneError` with a message that starts with the key path of the
offending value and names the valid values or range.
"""

from __future__ import annotations

import bisect
import dataclasses
import json
import math
import os
import re
from typing import Any, Mapping

import numpy as np

from .. import joints as _joints
from .. import model as _model
from ..solvers import dynamic as _dynamic
from ..solvers import static as _static
from .schema import BOX_WALLS, DEFAULT_MODES, MAX_INT, STEP_WARNING, Key

__all__ = ["SceneError", "FrozenDict", "Context", "check_value", "check_entry_relations", "time_steps",
           "check_time_step", "resolve_node", "quote", "choices_text", "type_name", "Size", "model_size",
           "check_size", "available_memory", "memory_text"]


class SceneError(ValueError):
    """An invalid scene. The message starts with the key path of the offending value."""


# ----------------------------------------------------------------------------------------------
# Static structure: a hashable, ordered, immutable mapping
# ----------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class FrozenDict:
    """An immutable, hashable, insertion-ordered mapping (the static part of a scene).

    Values are str, int, float, bool, None, tuples or FrozenDicts.
    """

    items_: tuple = ()

    @classmethod
    def of(cls, mapping: Mapping) -> "FrozenDict":
        return cls(tuple((k, freeze(v)) for k, v in mapping.items()))

    def __getitem__(self, key):
        for k, v in self.items_:
            if k == key:
                return v
        raise KeyError(key)

    def get(self, key, default=None):
        for k, v in self.items_:
            if k == key:
                return v
        return default

    def __contains__(self, key) -> bool:
        return any(k == key for k, _ in self.items_)

    def __iter__(self):
        return (k for k, _ in self.items_)

    def __len__(self) -> int:
        return len(self.items_)

    def keys(self):
        return [k for k, _ in self.items_]

    def values(self):
        return [v for _, v in self.items_]

    def items(self):
        return list(self.items_)


def freeze(v):
    """Mappings -> FrozenDict, lists -> tuples (recursively)."""
    if isinstance(v, FrozenDict):
        return v
    if isinstance(v, Mapping):
        return FrozenDict.of(v)
    if isinstance(v, (list, tuple)):
        return tuple(freeze(x) for x in v)
    return v


def thaw(v):
    """FrozenDict -> dict, tuples -> lists (recursively)."""
    if isinstance(v, FrozenDict):
        return {k: thaw(x) for k, x in v.items()}
    if isinstance(v, tuple):
        return [thaw(x) for x in v]
    return v


# ----------------------------------------------------------------------------------------------
# Words
# ----------------------------------------------------------------------------------------------


def quote(s) -> str:
    """A value quoted for a message: strings in double quotes, others as repr."""
    return json.dumps(s, ensure_ascii=False) if isinstance(s, str) else repr(s)


def choices_text(options) -> str:
    return ", ".join(quote(o) for o in options)


def type_name(v) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, Mapping):
        return "a table"
    if isinstance(v, (list, tuple)):
        return "a list"
    return type(v).__name__


def _what_is(v) -> str:
    """A value described for an element message: 'the string "0"', 'the boolean true', 'a table'."""
    if isinstance(v, bool):
        return f"the boolean {'true' if v else 'false'}"
    if isinstance(v, str):
        return f"the string {quote(v)}"
    return type_name(v)


def _number_text(x) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


_SINGULAR = {"materials": "material", "laminates": "laminate", "sections": "section", "beams": "beam"}


@dataclasses.dataclass
class Context:
    """What an entry may refer to: the structure parsed so far and beam name -> number of nodes."""

    struct: dict
    beam_nodes: dict = dataclasses.field(default_factory=dict)

    def defined(self, table: str) -> list:
        return list(self.beam_nodes) if table == "beams" else list(self.struct.get(table, {}))


# ----------------------------------------------------------------------------------------------
# Checks of one value
# ----------------------------------------------------------------------------------------------


def string(path: str, v) -> str:
    if not isinstance(v, str):
        raise SceneError(f"{path}: expected a string, got {_what_is(v)}")
    return v


def choice(path: str, v, options) -> str:
    string(path, v)
    if v not in options:
        raise SceneError(f"{path}: {quote(v)} is not valid; choose one of {choices_text(options)}")
    return v


def boolean(path: str, v) -> bool:
    if not isinstance(v, bool):
        raise SceneError(f"{path}: expected true or false, got {_what_is(v)}")
    return v


def integer(path: str, v, minimum: int, maximum: int = MAX_INT) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        else:
            got = quote(v) if _is_number(v) else _what_is(v)
            raise SceneError(f"{path}: expected an integer >= {minimum}, got {got}")
    text = str(v) if abs(v) < 10**15 else f"an integer of {len(str(abs(v)))} digits"
    if v < minimum:
        raise SceneError(f"{path}: {text} is not valid; need an integer >= {minimum}")
    if v > maximum:
        raise SceneError(f"{path}: {text} is not valid; need an integer <= {maximum}")
    return v


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def real(path: str, v, key: Key | None = None) -> np.ndarray:
    """A finite number in the range of ``key``, as a 0-d float array."""
    if not _is_number(v):
        raise SceneError(f"{path}: expected a number, got {_what_is(v)}")
    x = float(v)
    if not math.isfinite(x):
        raise SceneError(f"{path}: {x} is not valid; need a finite number")
    if key is not None and key.lo is not None:
        lo = key.lo
        if key.hi is not None:
            above = x > lo if key.lo_open else x >= lo
            below = x < key.hi if key.hi_open else x <= key.hi
            if not (above and below):
                raise SceneError(f"{path}: {quote(v)} is not valid; need {_number_text(lo)} "
                                 f"{'<' if key.lo_open else '<='} {key.name} {'<' if key.hi_open else '<='} "
                                 f"{_number_text(key.hi)}")
        elif not (x > lo if key.lo_open else x >= lo):
            raise SceneError(f"{path}: {quote(v)} is not valid; need a number {'>' if key.lo_open else '>='} "
                             f"{_number_text(lo)}")
    return np.asarray(x)


_SHAPE_WORDS = {
    (): "a number",
    (3,): "a 3-vector [x, y, z]",
    (None,): "a list of numbers",
    (None, 3): "a list of 3-vectors [[x, y, z], ...]",
    (None, 2): "a list of 2-D points [[xi2, xi3], ...]",
    (9, 9): "a 9x9 matrix (a list of 9 lists of 9 numbers)",
    (3, 3): "a 3x3 matrix (a list of 3 lists of 3 numbers)",
}


def _non_number(v, index=""):
    """(index text, element) of the first element of nested lists that is neither a number nor a
    list, or None."""
    if _is_number(v):
        return None
    if isinstance(v, (list, tuple)):
        for i, x in enumerate(v):
            bad = _non_number(x, f"{index}[{i}]")
            if bad is not None:
                return bad
        return None
    return index, v


def array(path: str, v, shape: tuple, words: str | None = None) -> np.ndarray:
    """``v`` as a finite float array of ``shape`` (None = any length >= 1)."""
    words = words or _SHAPE_WORDS.get(shape, f"an array of shape {shape}")
    if not isinstance(v, (list, tuple)) and not _is_number(v):
        raise SceneError(f"{path}: expected {words}, got {type_name(v)}")
    bad = _non_number(v)
    if bad is not None:
        raise SceneError(f"{path}{bad[0]} is {_what_is(bad[1])}; expected a number")
    try:
        a = np.array(v, dtype=float)
    except ValueError:  # ragged
        raise SceneError(f"{path}: expected {words}, got rows of different lengths") from None
    if a.ndim != len(shape) or any(s is not None and n != s for n, s in zip(a.shape, shape)):
        got = "a number" if a.ndim == 0 else f"shape {a.shape}"
        raise SceneError(f"{path}: expected {words}, got {got}")
    if a.ndim and min(a.shape) == 0:
        raise SceneError(f"{path}: expected {words}, got an empty list")
    if not np.all(np.isfinite(a)):
        index = "".join(f"[{int(i)}]" for i in np.argwhere(~np.isfinite(a))[0])
        raise SceneError(f"{path}{index} is {float(a[~np.isfinite(a)][0])!r}; expected a finite number")
    return a


def history(path: str, v) -> np.ndarray:
    h = array(path, v, (None, 2), "an (H, 2) list [[t, value], ...]")
    if np.any(np.diff(h[:, 0]) <= 0):
        k = int(np.argmax(np.diff(h[:, 0]) <= 0))
        raise SceneError(f"{path}: t must increase strictly; row {k + 1} has t = {float(h[k + 1, 0])!r} "
                         f"after t = {float(h[k, 0])!r}")
    return h


def nonzero_vector(path: str, v) -> np.ndarray:
    a = array(path, v, (3,))
    if np.linalg.norm(a) == 0:
        raise SceneError(f"{path}: the vector must be nonzero")
    return a


def reference(path: str, v, defined, table: str) -> str:
    string(path, v)
    if v not in defined:
        listing = choices_text(defined) if defined else "none"
        raise SceneError(f"{path}: {quote(v)} is not a defined {_SINGULAR[table]}; defined {table}: "
                         f"{listing}")
    return v


def _unique(path: str, items, what: str, given) -> None:
    if len(set(items)) != len(items):
        raise SceneError(f"{path}: each {what} may appear only once, got {list(given)}")


_NODE_RE = re.compile(r"^(?P<beam>.+):(?P<node>[^:]+)$")


def node_ref(path: str, v, beams: Mapping[str, int], allow_ground=False) -> str:
    """Check a node reference "<beam>:start|end|<index>" (or "ground"); beams: name -> n_nodes."""
    string(path, v)
    if allow_ground and v == "ground":
        return v
    m = _NODE_RE.match(v)
    ground = '"ground" or ' if allow_ground else ""
    if m is None:
        raise SceneError(f'{path}: {quote(v)} is not a node reference; use {ground}"<beam>:start", '
                         f'"<beam>:end" or "<beam>:<node index>"')
    beam, node = m.group("beam"), m.group("node")
    reference(path, beam, list(beams), "beams")
    n = beams[beam]
    if node in ("start", "end"):
        return v
    try:
        i = int(node)
    except ValueError:
        raise SceneError(f'{path}: {quote(v)} is not a node reference; use "{beam}:start", '
                         f'"{beam}:end" or "{beam}:<index>" with index in 0..{n - 1} '
                         f'(or -{n}..-1 from the end)') from None
    if not -n <= i < n:
        raise SceneError(f"{path}: node {i} is out of range for beam {quote(beam)} ({n} nodes); "
                         f"valid indices are 0..{n - 1} (or -{n}..-1 from the end)")
    return v


def resolve_node(ref: str, beams: Mapping[str, int]) -> tuple[str, int]:
    """A validated node reference -> (beam, local node index in 0..n-1)."""
    beam, node = ref.rsplit(":", 1)
    n = beams[beam]
    i = {"start": 0, "end": n - 1}.get(node)
    return beam, (int(node) % n) if i is None else i


# Lengths named by a key's shape, from the values of its entry checked before it.
_LENGTHS = {
    "plies": lambda e: e["angles"].shape[0],
    "fixed dofs": lambda e: len(_model.DOF_NAMES) if e["fix"] == "all" else len(e["fix"]),
}


def check_value(path: str, v, key: Key, ctx: Context, entry: Mapping) -> Any:
    """The checked value of ``key`` (NumPy arrays for numbers, Python values otherwise).
    ``entry``: the values of the same entry checked so far (keys declared earlier)."""
    t = key.type
    if t == "string":
        return string(path, v)
    if t == "choice":
        return choice(path, v, key.choices)
    if t == "bool":
        return boolean(path, v)
    if t == "int":
        return integer(path, v, int(key.lo), MAX_INT if key.hi is None else int(key.hi))
    if t == "number":
        x = real(path, v, key)
        return x if key.numeric else float(x)
    if t == "array":
        if isinstance(key.shape, str):
            n = _LENGTHS[key.shape](entry)
            return array(path, v, (n,), f"a list of {n} numbers (one per {key.shape[:-1]})")
        return array(path, v, key.shape)
    if t == "vector":
        return nonzero_vector(path, v)
    if t == "history":
        return history(path, v)
    if t == "per_ply":
        if isinstance(v, list):
            k = _LENGTHS[key.shape](entry)
            a = array(path, v, (k,), f"one number or a list of {k} numbers (one per ply)")
        else:
            a = real(path, v)
        if np.any(a <= 0):
            raise SceneError(f"{path}: ply thicknesses must be > 0")
        return a
    if t == "ref":
        return reference(path, v, ctx.defined(key.ref), key.ref)
    if t in ("refs", "ref_or_refs"):
        what = _SINGULAR[key.ref]
        if t == "ref_or_refs" and isinstance(v, str):
            return reference(path, v, ctx.defined(key.ref), key.ref)
        if not isinstance(v, list) or not v:
            one = f"a {what} name or " if t == "ref_or_refs" else "a non-empty "
            raise SceneError(f"{path}: expected {one}list of {what} names, got {quote(v)}")
        names = tuple(reference(f"{path}.{j}", x, ctx.defined(key.ref), key.ref) for j, x in enumerate(v))
        if key.unique:
            _unique(path, names, what, v)
        return names
    if t in ("node", "node_or_ground"):
        return node_ref(path, v, ctx.beam_nodes, allow_ground=t == "node_or_ground")
    if t == "dofs":
        if v == "all":
            return "all"
        if not isinstance(v, list) or not v:
            raise SceneError(f'{path}: expected "all" or a list of {choices_text(key.choices)}, '
                             f"got {quote(v)}")
        dofs = tuple(choice(f"{path}.{j}", d, key.choices) for j, d in enumerate(v))
        if key.unique:
            _unique(path, dofs, "dof", dofs)
        return dofs
    if t == "choices":
        if not isinstance(v, list):
            raise SceneError(f"{path}: expected a list of {choices_text(key.choices)}, got {quote(v)}")
        names = tuple(choice(f"{path}[{j}]", x, key.choices) for j, x in enumerate(v))
        if key.unique:
            _unique(path, names, "value", v)
        return names
    raise AssertionError(t)  # "table" keys are entries of their own (beamjax.scene.parse)


# ----------------------------------------------------------------------------------------------
# Checks that relate several keys of one entry: fn(path, variant, values, params, struct, ctx)
# ----------------------------------------------------------------------------------------------

_JOINT_ORTHO_TOL = 1e-6  # |cos| between a universal joint's axes (as beamjax.joints checks)


def _symmetric(path: str, J: np.ndarray, what: str, rtol: float) -> None:
    scale = max(float(np.max(np.abs(J))), np.finfo(float).tiny)
    if np.max(np.abs(J - J.T)) > rtol * scale:
        i, j = np.unravel_index(np.argmax(np.abs(J - J.T)), J.shape)
        raise SceneError(f"{path}: the {what} must be symmetric; entry [{i}][{j}] = {float(J[i, j])!r} "
                         f"but [{j}][{i}] = {float(J[j, i])!r}")


def _material(path, kind, e, p, s, ctx):
    if kind == "lamina":
        bound = math.sqrt(float(e["E1"]) / float(e["E2"]))
        if not abs(float(e["nu12"])) < bound:
            raise SceneError(f"{path}.nu12: {quote(float(e['nu12']))} is not valid; need |nu12| < "
                             f"sqrt(E1 / E2) = {bound:.4g} (a positive-definite ply compliance)")


def _laminate(path, variant, e, p, s, ctx):
    if ("material" in e) == ("materials" in e):
        raise SceneError(f"{path}: give exactly one of `material` (one for all plies) or "
                         f"`materials` (a list, one per ply)")
    k = e["angles"].shape[0]
    if "materials" in e and len(e["materials"]) != k:
        raise SceneError(f"{path}.materials: {len(e['materials'])} materials for {k} plies; give one "
                         f"per ply (the length of `angles`)")


def _section(path, shape, e, p, s, ctx):
    if shape == "box":
        missing = [w for w in BOX_WALLS if w not in e.get("walls", {})]
        if missing and "laminate" not in e:
            raise SceneError(f"{path}: no laminate for the {', '.join(missing)} wall(s); give "
                             f"`laminate` (all walls) or `walls = {{ top = .., right = .., "
                             f"bottom = .., left = .. }}`")
    elif shape in ("I", "channel"):
        missing = [w for w in ("flange", "web") if w not in e]
        if missing and "laminate" not in e:
            raise SceneError(f"{path}: no laminate for the {' and '.join(missing)}; give "
                             f"`laminate` (all walls) or both `flange` and `web`")
    elif shape == "polygon":
        pts, closed = e["points"], e.get("closed", False)
        if closed and len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
            pts = pts[:-1]  # a repeated closing point (dropped by sections.polygon)
        n_pts = pts.shape[0]
        n_walls = n_pts if closed else n_pts - 1
        if n_pts < (3 if closed else 2):
            raise SceneError(f"{path}.points: a {'closed' if closed else 'open'} polygon needs at "
                             f"least {3 if closed else 2} points, got {n_pts}")
        if isinstance(e["laminates"], tuple) and len(e["laminates"]) != n_walls:
            raise SceneError(f"{path}.laminates: {len(e['laminates'])} laminates for {n_walls} walls; "
                             f"give one name (all walls) or one per wall")
        ends = np.roll(pts, -1, axis=0) if closed else pts[1:]
        walls = ends - pts[:n_walls]
        lengths = np.linalg.norm(walls, axis=1)
        size = max(float(np.max(np.abs(pts))), float(np.max(lengths)))
        if np.any(lengths <= 1e-12 * size):
            k = int(np.argmin(lengths))
            raise SceneError(f"{path}.points: points {k} and {(k + 1) % n_pts} coincide; every wall needs "
                             f"two distinct end points")
        if closed:
            area = 0.5 * float(np.sum(pts[:, 0] * ends[:, 1] - pts[:, 1] * ends[:, 0]))
            if abs(area) <= 1e-12 * size**2:
                raise SceneError(f"{path}.points: the closed polygon encloses no area (its points lie on "
                                 f"one line); give points around a cell, or closed = false")
        t = walls / lengths[:, None]
        if e.get("torsion", "flow") == "flow" and np.linalg.matrix_rank(t.T @ t, tol=1e-10) < 2:
            raise SceneError(f'{path}.torsion: "flow" needs walls in at least two directions (its shear '
                             f'matrix is singular when all walls are parallel); choose "warping" or '
                             f'"paper", or give points off one line')
    elif shape == "rectangle":
        kind = ctx.struct["materials"][e["material"]]["kind"]
        if kind != "isotropic":
            raise SceneError(f'{path}.material: a rectangle needs an isotropic material; '
                             f'{quote(e["material"])} is kind = {quote(kind)}')
    elif shape == "matrix":
        if ("stiffness" in e) == ("classical" in e):
            names = ", ".join(k + " = .." for k in ("EA", "GA2", "GA3", "GJ", "EI2", "EI3"))
            raise SceneError(f"{path}: give exactly one of `stiffness` (9x9) or `classical = {{ "
                             f"{names} }}`")
        if "stiffness" in e:
            D = e["stiffness"]
            if not np.allclose(D, D.T, rtol=1e-10, atol=1e-12 * np.abs(D).max()):
                _symmetric(f"{path}.stiffness", D, "stiffness", 0.0)


def _beam(path, variant, e, p, s, ctx):
    name, elements, points = e["name"], e["elements"], e["points"]
    if not name or ":" in name or name == "ground":
        raise SceneError(f'{path}.name: {quote(name)} is not valid; a beam name must be non-empty, '
                         f'without ":", and not "ground"')
    if name in ctx.beam_nodes:
        raise SceneError(f"{path}.name: {quote(name)} is already the name of another beam")
    if "arc" in e:
        arc = e["arc"]
        if points.shape[0] != 1:
            raise SceneError(f"{path}.points: with `arc`, give only the start point "
                             f"(points = [[x, y, z]]), got {points.shape[0]} points")
        if float(arc["angle"]) == 0.0:
            raise SceneError(f"{path}.arc.angle: the arc angle (degrees) must be nonzero")
        axis = arc.get("axis", np.array([0.0, 0.0, 1.0]))
        r = points[0] - arc["center"]
        if np.linalg.norm(np.cross(r, axis / np.linalg.norm(axis))) == 0.0:
            raise SceneError(f"{path}.arc.center: the start point {points[0].tolist()} lies on the "
                             f"arc axis through the center; the arc radius must be > 0")
        tangent = np.cross(axis, r)
    else:
        if points.shape[0] < 2:
            raise SceneError(f"{path}.points: a polyline needs at least two points (or give "
                             f"`arc = {{ center = [..], angle = .. }}` with the start point)")
        seg = np.diff(points, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        if np.any(lengths == 0):
            k = int(np.argmin(lengths))
            raise SceneError(f"{path}.points: points {k} and {k + 1} coincide; every segment needs "
                             f"a positive length")
        k = _model.turn_back_point(points)
        if k is not None:
            raise SceneError(f"{path}.points: the polyline turns back on itself at point {k} (a "
                             f"180° turn has no tangent); insert an intermediate point")
        if elements < len(seg):
            raise SceneError(f"{path}.elements: {elements} elements for {len(seg)} polyline "
                             f"segments; need at least one element per segment")
        tangent = seg[0]
        # the split of the elements over the segments: structure, fixed here
        s["segments"] = _model.segment_elements(lengths, elements)
    if "e2" in e:
        e2 = e["e2"]
        t = tangent / np.linalg.norm(tangent)
        if np.linalg.norm(e2 - np.dot(e2, t) * t) < 1e-8 * np.linalg.norm(e2):
            raise SceneError(f"{path}.e2: {e2.tolist()} is parallel to the beam axis at the start; "
                             f"choose a direction normal to the beam")
    ctx.beam_nodes[name] = elements + 1


def _joint(path, kind, e, p, s, ctx):
    a, b = e["a"], e["b"]
    if a == "ground" and b == "ground":
        raise SceneError(f'{path}.b: a joint needs at least one node; both a and b are "ground"')
    if a != "ground" and b != "ground" and resolve_node(a, ctx.beam_nodes) == resolve_node(b, ctx.beam_nodes):
        raise SceneError(f"{path}.b: {quote(b)} is the same node as a = {quote(a)}")
    if kind == "universal":
        ax, ax2 = e["axis"], e["axis2"]
        cos = abs(np.dot(ax, ax2)) / (np.linalg.norm(ax) * np.linalg.norm(ax2))
        if cos > _JOINT_ORTHO_TOL:
            raise SceneError(f"{path}.axis2: {ax2.tolist()} is not perpendicular to axis = "
                             f"{ax.tolist()} (|cos| = {cos:.3g}); a universal joint's two axes must "
                             f"be perpendicular")


def _mass(path, variant, e, p, s, ctx):
    if "inertia" in e:
        J = e["inertia"]
        _symmetric(f"{path}.inertia", J, "inertia tensor", 1e-12)
        scale = max(float(np.max(np.abs(J))), np.finfo(float).tiny)
        if np.min(np.linalg.eigvalsh(J)) < -1e-12 * scale:
            raise SceneError(f"{path}.inertia: the inertia tensor must be positive semi-definite; its "
                             f"eigenvalues are {np.linalg.eigvalsh(J).tolist()}")


def _load(path, kind, e, p, s, ctx):
    s.setdefault("follower", False)
    if kind == "distributed_force" and s["follower"]:
        raise SceneError(f"{path}.follower: a distributed_force is a dead load; follower = true "
                         f"is not supported")


_RELATIONS = {"materials": _material, "laminates": _laminate, "sections": _section, "beams": _beam,
              "joints": _joint, "masses": _mass, "loads": _load}


def check_entry_relations(table: str, path: str, variant, values, params, struct, ctx) -> None:
    """The checks of ``table`` that relate several keys of one entry (after each key's own check)."""
    fn = _RELATIONS.get(table)
    if fn is not None:
        fn(path, variant, values, params, struct, ctx)


_LAMINATED_SHAPES = ("box", "tube", "I", "channel", "polygon")


def check_failure_output(struct: Mapping, params: Mapping) -> None:
    """``[output] failure`` needs a static or dynamic analysis, stored beams of laminated
    (thin-walled) sections and a ``strength`` for every material of their plies."""
    criteria = struct["output"].get("failure", ())
    if not criteria:
        return
    kind = struct["analysis"]["kind"]
    if kind == "modal":
        raise SceneError("output.failure: failure indices need stresses of a loaded state (a static or "
                         "dynamic analysis); a modal analysis has none (its mode shapes have no scale)")
    beams = struct["output"].get("beams", tuple(b["name"] for b in struct["beams"]))
    laminates, sections = struct["laminates"], struct["sections"]
    for b in struct["beams"]:
        if b["name"] not in beams:
            continue
        name = b["section"]
        sec = sections[name]
        if sec["shape"] not in _LAMINATED_SHAPES:
            raise SceneError(f"output.failure: beam {quote(b['name'])} has section {quote(name)} of shape "
                             f"{quote(sec['shape'])}; failure indices need a laminated section "
                             f"({choices_text(_LAMINATED_SHAPES)}), or leave the beam out of output.beams")
        used = set()
        for v in sec.values():
            items = v.values() if isinstance(v, Mapping) else v if isinstance(v, tuple) else (v,)
            used.update(x for x in items if isinstance(x, str) and x in laminates)
        for lam in sorted(used):
            mats = laminates[lam].get("materials") or (laminates[lam]["material"],)
            for m in dict.fromkeys(mats):
                if "strength" not in params["materials"][m]:
                    raise SceneError(f"materials.{m}.strength: missing, and output.failure = "
                                     f"{list(criteria)} needs it (laminate {quote(lam)} of section "
                                     f"{quote(name)}); give strength = {{ Xt = ..., Xc = ..., Yt = ..., "
                                     f"Yc = ..., S = ... }}")


# ----------------------------------------------------------------------------------------------
# Time steps of a dynamic analysis
# ----------------------------------------------------------------------------------------------


def time_steps(t_end: float, dt: float) -> int:
    """Number of time steps of a dynamic analysis, round(t_end / dt) (the solver's count,
    :attr:`~beamjax.solvers.dynamic.DynamicSettings.n_steps`); at most ``MAX_INT``."""
    ratio = t_end / dt
    if not ratio < MAX_INT:  # also inf
        raise SceneError(f"analysis.dt: t_end / dt = {t_end!r} / {dt!r} = {ratio:.4g} time steps, more "
                         f"than the {MAX_INT} that a run can count; need dt >= t_end / {MAX_INT}")
    return _dynamic.DynamicSettings(t_end=t_end, dt=dt).n_steps


def check_time_step(t_end: float, dt: float, every: int) -> int:
    """Check ``dt`` (> 0 from its key) against ``t_end`` and ``[output] every``; the number of steps."""
    if dt > t_end:
        raise SceneError(f"analysis.dt: {dt!r} is not valid; need dt <= t_end = {t_end!r}")
    n = time_steps(t_end, dt)
    if n % every:
        raise SceneError(f"output.every: {every} does not divide the {n} time steps (t_end / dt = "
                         f"{t_end!r} / {dt!r}); the run would stop at t = {n // every * every * dt:.6g}. "
                         f"Choose an `every` that divides {n}, or change dt")
    return n


# ----------------------------------------------------------------------------------------------
# The size of the model against the machine
# ----------------------------------------------------------------------------------------------

#: Constraints of each joint kind (a hinge with an angle history is a driven hinge).
JOINT_CONSTRAINTS = {cls.kind: cls.n_constraints for cls in (
    _joints.Spherical, _joints.Hinge, _joints.Universal, _joints.Weld, _joints.Prismatic,
    _joints.DrivenHinge)}
#: ``beamjax check`` warns when the estimated memory exceeds this fraction of the available memory.
MEMORY_WARNING = 0.5
#: Working copies of one banded system matrix that a solve holds at its peak: the tangent, the
#: mass, their LU factors and XLA's temporaries of assembling them (the element tangents and
#: section matrices), counted in units of one band; measured (docs/performance.md, "Memory").
BAND_COPIES = 12
#: (chunk, B, 6) arrays that a compiled chunk of time steps holds at its peak (its stored states,
#: velocities and accelerations, the loop's buffers, their copies on the way to the host); its
#: length is ``[analysis] chunk`` whatever the number of steps; measured as BAND_COPIES.
CHUNK_COPIES = 18
#: (p, dofs) blocks that the modal subspace iteration holds at once (its iterates, their products
#: with M and the shift-inverted operator, the Gram-Schmidt and Ritz copies, the mode shapes).
SUBSPACE_COPIES = 12


@dataclasses.dataclass(frozen=True)
class Size:
    """Size of a scene's model and the memory its solve needs (an estimate, in bytes).

    Attributes:
        nodes, elements, joints: of the model (N, E, J).
        blocks: B = N + J blocks of 6 unknowns (one per node, one per joint's multipliers).
        half_bandwidth: w, block half-bandwidth of the system matrices.
        free_dofs: 6 N less the supported dofs and the joints' constraints.
        steps: load or time steps the solver runs (0 for a modal analysis about the undeformed
            state); stored: T, the steps kept in the results; stored_nodes: n, the nodes of the
            ``[output]`` beams.
        modes: m (modal analysis; else 0); subspace: p = min(max(2m, m + 8), 6B).
        itemsize: f, bytes of a float (8; 4 with ``precision = "float32"``).
        results, history, matrices, modal: the terms of the estimate (:func:`model_size`).
    """

    nodes: int
    elements: int
    joints: int
    blocks: int
    half_bandwidth: int
    free_dofs: int
    steps: int
    stored: int
    stored_nodes: int
    modes: int
    subspace: int
    itemsize: int
    results: int
    history: int
    matrices: int
    modal: int

    @property
    def dofs(self) -> int:
        """Unknowns of the system, 6 B (multipliers included)."""
        return 6 * self.blocks

    @property
    def band(self) -> int:
        """Bytes of one block-banded system matrix, B (2w + 1) 36 f."""
        return self.blocks * (2 * self.half_bandwidth + 1) * 36 * self.itemsize

    @property
    def total(self) -> int:
        return self.results + self.history + self.matrices + self.modal


def _global_nodes(beams) -> dict:
    """Beam name -> (first global node, number of nodes), nodes numbered beam after beam."""
    out, first = {}, 0
    for b in beams:
        out[b["name"]] = (first, b["elements"] + 1)
        first += b["elements"] + 1
    return out


def _half_bandwidth(beams, joint_nodes) -> int:
    """The block half-bandwidth w of :func:`beamjax.model.build_model`, in O(J log J): each joint's
    block follows the last node it couples (``joint_nodes``: (a or -1, b) global nodes)."""
    last = [max(a, b) for a, b in joint_nodes]
    order = sorted(last)
    counts: dict = {}
    rank = []
    for m in last:
        rank.append(counts.get(m, 0))
        counts[m] = counts.get(m, 0) + 1

    def node_block(i):
        return i + bisect.bisect_left(order, i)

    ends = set()
    first = 0
    for b in beams:
        first += b["elements"] + 1
        ends.add(first - 1)
    w = 1
    for m, c in counts.items():  # the element (m, m + 1) spans the joint blocks after node m
        if m not in ends:
            w = max(w, 1 + c)
    for (a, b), m, r in zip(joint_nodes, last, rank):
        low = min(a, b) if a >= 0 else b
        w = max(w, node_block(m) + 1 + r - node_block(low))
    return w


def model_size(struct: Mapping, params: Mapping) -> Size:
    """The size of the model of a parsed scene and the memory estimate of its solve.

    With N nodes, J joints, B = N + J blocks, w the half-bandwidth, f the float size, n the nodes
    and E_o the elements of the stored beams, T the stored steps, S the solver's steps, C the
    joints' constraints (sum of n_c), m modes, p = min(max(2m, m + 8), 6B), and 4 bytes per
    int32 (bytes):

    * results (the arrays of :class:`~beamjax.results.Results`): T (f (6n + s + C) + 4) + 3 f n,
      s = 4 scalars per step (time, strain and potential energy, residual; 5 with the kinetic
      energy of a dynamic analysis); + 16 T E_o per ``[output] failure`` criterion (a float64
      index, an int32 wall and ply); modal: + f m (1 + 6N) (frequencies, shapes);
    * history (the states the solver keeps before they become results, with their stacked copy):
      2 f (S + 1) 6 (N + J) for statics (every converged step) plus its stored steps before they
      are stacked (the first term of results again), 2 f T (6B + 6N) for dynamics (the state and
      velocity of every stored step); plus a chunk of outputs, 2 f 6B min(chunk, S) for statics
      and ``CHUNK_COPIES`` f 6B chunk for dynamics (its compiled length);
    * matrices: ``BAND_COPIES`` f B (2w + 1) 36, the working set of the banded tangent, mass and
      their factors;
    * modal: ``SUBSPACE_COPIES`` f p 6B + 4 f p² (the subspace iteration).
    """
    a, out = struct["analysis"], struct["output"]
    kind = a["kind"]
    f = 4 if a.get("precision", "float64") == "float32" else 8
    beams = struct["beams"]
    where = _global_nodes(beams)
    N = sum(n for _, n in where.values())
    E = sum(b["elements"] for b in beams)
    nodes = {name: n for name, (_, n) in where.items()}

    def node(ref):
        beam, i = resolve_node(ref, nodes)
        return where[beam][0] + i

    joint_nodes, C = [], 0
    for i, j in enumerate(struct["joints"]):
        driven = j["kind"] == "driven_hinge" or "angle" in params["joints"].get(str(i), {})
        C += JOINT_CONSTRAINTS["driven_hinge" if driven else j["kind"]]
        ends = [-1 if r == "ground" else node(r) for r in (j["a"], j["b"])]
        joint_nodes.append((min(ends), max(ends)) if -1 in ends else tuple(ends))
    J = len(joint_nodes)
    B = N + J
    fixed: dict = {}
    for s in struct["supports"]:
        dofs = _model.DOF_NAMES if s["fix"] == "all" else s["fix"]
        fixed.setdefault(node(s["at"]), set()).update(dofs)
    free = 6 * N - sum(len(d) for d in fixed.values()) - C
    w = _half_bandwidth(beams, joint_nodes)

    stored_beams = out.get("beams", tuple(b["name"] for b in beams))
    n_out = sum(nodes[b] for b in stored_beams)
    e_out = sum(nodes[b] - 1 for b in stored_beams)
    every = out.get("every", 1)
    steps = a.get("steps", _static.StaticSettings.__dataclass_fields__["steps"].default)
    chunk_default = (_dynamic.DynamicSettings if kind == "dynamic" else _static.StaticSettings
                     ).__dataclass_fields__["chunk"].default
    chunk = a.get("chunk", chunk_default)
    m = p = 0
    if kind == "static":
        S, T = steps, steps // every + 1 + (steps % every != 0)
        history = 2 * f * (S + 1) * 6 * (N + J)
    elif kind == "dynamic":
        S = time_steps(a["t_end"], float(params["analysis"]["dt"]))
        T = S // every + 1
        history = 2 * f * T * (6 * B + 6 * N)
    else:
        m = a.get("modes", DEFAULT_MODES)
        p = min(max(2 * m, m + 8), 6 * B)
        S = steps if a.get("about", "undeformed") == "static" else 0
        T = 1 if S else 0
        history = 2 * f * (S + 1) * 6 * (N + J) if S else 0
    if kind == "dynamic":
        history += CHUNK_COPIES * f * 6 * B * chunk
    else:
        history += 2 * f * 6 * B * min(chunk, S)
    scalars = 5 if kind == "dynamic" else 4
    per_step = f * (6 * n_out + scalars + C) + 4
    if kind == "static":
        history += T * per_step  # the stored steps one by one, before they are stacked
    results = T * per_step + 3 * f * n_out
    results += 16 * T * e_out * len(out.get("failure", ()))
    if kind == "modal":
        results += f * m * (1 + 6 * N)
    band = B * (2 * w + 1) * 36 * f
    modal = SUBSPACE_COPIES * f * p * 6 * B + 4 * f * p * p if kind == "modal" else 0
    return Size(nodes=N, elements=E, joints=J, blocks=B, half_bandwidth=w, free_dofs=free, steps=S,
                stored=T, stored_nodes=n_out, modes=m, subspace=p, itemsize=f, results=results,
                history=history, matrices=BAND_COPIES * band, modal=modal)


def available_memory() -> int | None:
    """Bytes of memory available to a new process: ``MemAvailable`` of /proc/meminfo where there
    is one, else the physical memory (``os.sysconf``); None when neither is known."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def memory_text(n: float) -> str:
    """Bytes in words: "512 B", "3.2 MB", "1.5 GB", "2.1 TB" (powers of 1000)."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} B"


def _largest_beam(struct: Mapping) -> int:
    return max(range(len(struct["beams"])), key=lambda k: struct["beams"][k]["elements"])


def _size_terms(struct: Mapping, params: Mapping, size: Size) -> str:
    """The terms of the estimate, each with the keys that set it."""
    a = struct["analysis"]
    i = _largest_beam(struct)
    largest = f"beams.{i}.elements = {struct['beams'][i]['elements']}"
    if a["kind"] == "dynamic":
        steps = f"analysis.dt = {float(params['analysis']['dt'])!r}, t_end = {a['t_end']!r}"
    else:
        steps = f"analysis.steps = {size.steps}"
    terms = [f"stored results {memory_text(size.results)} ({size.stored:,} steps x "
             f"{size.stored_nodes:,} nodes)",
             f"solver states {memory_text(size.history)} ({size.steps:,} steps: {steps})",
             f"matrices {memory_text(size.matrices)} ({size.dofs:,} unknowns, half-bandwidth "
             f"{size.half_bandwidth}; the largest beam: {largest})"]
    if size.modal:
        terms.append(f"subspace iteration {memory_text(size.modal)} ({size.subspace:,} vectors for "
                     f"analysis.modes = {size.modes})")
    return ", ".join(terms)


def _memory_key(struct: Mapping, size: Size) -> tuple[str, str]:
    """(key path, advice) of the term that dominates the memory estimate."""
    kind = struct["analysis"]["kind"]
    steps_key = "analysis.dt" if kind == "dynamic" else "analysis.steps"
    by_term = {"steps": size.results + size.history, "elements": size.matrices, "modes": size.modal}
    term = max(by_term, key=by_term.get)
    if term == "modes":
        return "analysis.modes", "ask for fewer modes"
    if term == "steps":
        return steps_key, ("store fewer steps (a larger [output] every) or fewer beams ([output] "
                           "beams), or take fewer steps" + (" (a larger dt)" if kind == "dynamic" else ""))
    return f"beams.{_largest_beam(struct)}.elements", "use fewer elements (beams.<i>.elements)"


def check_size(struct: Mapping, params: Mapping, available: int | None = None) -> tuple[Size, list]:
    """Refuse what cannot run; return (:class:`Size`, warnings).

    Refused (:class:`SceneError`): ``modes`` above the free degrees of freedom; an estimated
    memory (:func:`model_size`) above ``available`` (default :func:`available_memory`).
    Warnings (strings, each starting with its key path): more than
    :data:`~beamjax.scene.schema.STEP_WARNING` load or time steps; an estimate above
    :data:`MEMORY_WARNING` of the available memory.
    """
    size = model_size(struct, params)
    a = struct["analysis"]
    if a["kind"] == "modal" and size.modes > size.free_dofs:
        fixed = 6 * size.nodes - size.free_dofs
        valid = (f"need 1 <= modes <= {size.free_dofs}" if size.free_dofs >= 1 else
                 "the model has no free degree of freedom left to vibrate")
        raise SceneError(f"analysis.modes: {size.modes} is more than the {size.free_dofs} free degrees of "
                         f"freedom of this model ({size.nodes} nodes x 6 = {6 * size.nodes}, less "
                         f"{fixed} supported or constrained by joints); {valid}")
    available = available_memory() if available is None else available
    warnings = []
    if available is not None and size.total > MEMORY_WARNING * available:
        key, advice = _memory_key(struct, size)
        need = (f"{key}: the solve needs an estimated {memory_text(size.total)} of memory "
                f"({_size_terms(struct, params, size)}), more than")
        if size.total > available:
            raise SceneError(f"{need} the {memory_text(available)} available on this machine; {advice}")
        warnings.append(f"{need} {MEMORY_WARNING:.0%} of the {memory_text(available)} available on this "
                        f"machine; {advice}")
    if size.steps > STEP_WARNING:
        if a["kind"] == "dynamic":
            warnings.append(f"analysis.dt: {size.steps:,} time steps (t_end / dt = {a['t_end']!r} / "
                            f"{float(params['analysis']['dt'])!r}), more than {STEP_WARNING:,}: the "
                            f"run will be long; a larger dt or a shorter t_end shortens it")
        else:
            warnings.append(f"analysis.steps: {size.steps:,} load steps, more than {STEP_WARNING:,}: "
                            f"the run will be long; fewer steps shorten it")
    return size, warnings
