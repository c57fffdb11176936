"""Scenes: the declarative description of one problem (``shared/design/SCENES.md``).

A scene is written in TOML (or given as the equivalent dict) and parsed by :func:`load_scene` into a
:class:`Scene`, an equinox Module:

* ``Scene.params`` holds every *numeric* input as a pytree of JAX arrays, a dict of dicts addressed
  by key paths: ``params["materials"]["eglass"]["E1"]``, ``params["laminates"]["skin"]["angles"]``,
  ``params["beams"]["0"]["points"]``, ``params["loads"]["1"]["value"]``, ``params["gravity"]["g"]``,
  ``params["analysis"]["tolerance"]`` ... (list entries are keyed by their 0-based index as a string).
* ``Scene.structure`` holds everything else (names, strings, integer counts, flags) as a static,
  hashable :class:`FrozenDict`, so two scenes that differ only in numbers share one compiled program.

:meth:`Scene.set` returns a new scene with one numeric leaf replaced; the value may be a JAX tracer,
so ``jax.grad``/``jax.vmap`` flow from a scene input into anything built from the scene
(``scene.sections()``, ``scene.build_model()``). Everything is validated in :func:`load_scene`,
before anything is compiled; every error is a :class:`SceneError` whose message starts with the key
path (``sections.box.torsion: "flo" is not valid; choose one of "flow", "warping", "paper"``).

Angles in scene files are in degrees (ply angles, arc angles); joint angle histories are in radians.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import tomllib
from typing import Any, Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import inertia as _inertia
from . import joints as _joints
from . import laminate as _laminate
from . import materials as _materials
from . import model as _model
from . import sections as _sections
from .solvers import dynamic as _dynamic
from .solvers import static as _static

__all__ = ["SceneError", "Scene", "FrozenDict", "load_scene"]


class SceneError(ValueError):
    """An invalid scene. The message starts with the key path of the offending value."""


# ----------------------------------------------------------------------------------------------
# The vocabulary of SCENES.md (and its documented extensions, see examples/README.md)
# ----------------------------------------------------------------------------------------------

TOP_KEYS = ("title", "materials", "laminates", "sections", "beams", "supports", "joints", "masses",
            "loads", "gravity", "analysis", "output")
MATERIAL_KEYS = {
    "lamina": (("E1", "E2", "G12", "nu12", "density"), ("G13", "G23")),
    "isotropic": (("E", "nu", "density"), ()),
}
TORSION = _sections.TORSION_OPTIONS
SOLID_TORSION = _sections.SOLID_TORSION_OPTIONS
BOX_WALLS = ("top", "right", "bottom", "left")
CLASSICAL_KEYS = ("EA", "GA2", "GA3", "GJ", "EI2", "EI3")
DOF_NAMES = _model.DOF_NAMES
LOAD_KINDS = _model.LOAD_KINDS
JOINT_KINDS = ("hinge", "spherical", "weld", "prismatic", "universal", "driven_hinge")
assert set(JOINT_KINDS) == set(_joints.JOINT_KINDS)
JOINT_AXIS = ("hinge", "prismatic", "universal", "driven_hinge")  # kinds that need `axis`
ANALYSIS_KINDS = ("static", "dynamic", "modal")
PRECISIONS = ("float64", "float32")
QUADRATURES = ("reduced", "full")
TANGENTS = ("analytic", "jacfwd")
MODAL_ABOUT = ("undeformed", "static")
ITERATION_MATRICES = _dynamic.ITERATION_MATRICES
NEWTON_METHODS = _dynamic.NEWTON_METHODS
ANALYSIS_COMMON = ("kind", "tolerance", "max_iterations", "precision", "quadrature", "tangent")
ANALYSIS_KEYS = {
    "static": ANALYSIS_COMMON + ("steps", "max_cuts"),
    "dynamic": ANALYSIS_COMMON + ("t_end", "dt", "rho_inf", "iteration_matrix", "newton", "lumped_mass",
                                  "max_cuts"),
    "modal": ANALYSIS_COMMON + ("modes", "about", "steps", "max_cuts", "lumped_mass"),
}
DEFAULT_MODES = 6  # [analysis] modes of a modal analysis when not given
_DEFAULT_RHO_INF = _dynamic.DynamicSettings.__dataclass_fields__["rho_inf"].default
# Section shapes: key -> kind, in the order written by Scene.to_toml. Kinds:
#   "length"   positive scalar (numeric leaf)        "points2"  (P, 2) contour points (numeric leaf)
#   "laminate" a laminate name                       "laminates" one laminate name or one per wall
#   "material" an isotropic material name            "walls"    {top, right, bottom, left} laminates
#   "int3"     an integer >= 3                       "bool"     true / false
#   "matrix9" / "matrix3" / "classical" / "mass"     numeric leaves of a given-matrix section
#   "torsion", "solid_torsion", "hoop", "shear" a choice; "factor" a static positive number
_THIN_OPTIONS = {"torsion": "torsion", "hoop": "hoop", "shear": "shear",
                 "shear_correction": "factor"}
SECTION_SHAPES = {
    "box": {"width": "length", "height": "length", "laminate": "laminate", "walls": "walls",
            **_THIN_OPTIONS},
    "tube": {"radius": "length", "laminate": "laminate", "n_sides": "int3", **_THIN_OPTIONS},
    "I": {"width": "length", "height": "length", "laminate": "laminate", "flange": "laminate",
          "web": "laminate", **_THIN_OPTIONS},
    "channel": {"width": "length", "height": "length", "laminate": "laminate",
                "flange": "laminate", "web": "laminate", **_THIN_OPTIONS},
    "polygon": {"points": "points2", "laminates": "laminates", "closed": "bool", **_THIN_OPTIONS},
    "rectangle": {"width": "length", "height": "length", "material": "material",
                  "solid_torsion": "solid_torsion"},
    "matrix": {"stiffness": "matrix9", "classical": "classical", "mass": "mass",
               "inertia": "matrix3"},
}
SECTION_REQUIRED = {
    "box": ("width", "height"),
    "tube": ("radius", "laminate"),
    "I": ("width", "height"),
    "channel": ("width", "height"),
    "polygon": ("points", "laminates"),
    "rectangle": ("width", "height", "material"),
    "matrix": (),
}
_CHOICES = {"torsion": TORSION, "solid_torsion": SOLID_TORSION, "hoop": _laminate.HOOP_OPTIONS,
            "shear": _laminate.SHEAR_OPTIONS}
BEAM_KEYS = ("name", "points", "arc", "elements", "section", "e2")
ARC_KEYS = ("center", "angle", "axis")
SUPPORT_KEYS = ("at", "fix", "values")
JOINT_KEYS = ("kind", "a", "b", "axis", "axis2", "angle")
MASS_KEYS = ("at", "mass", "inertia")
LOAD_KEYS = ("kind", "at", "beam", "value", "follower", "history")
GRAVITY_KEYS = ("g",)
OUTPUT_KEYS = ("every", "beams")


def _q(s) -> str:
    """A value quoted for a message: strings in double quotes, others as repr."""
    return json.dumps(s, ensure_ascii=False) if isinstance(s, str) else repr(s)


def _choices(options) -> str:
    return ", ".join(_q(o) for o in options)


def _join(path: str, key) -> str:
    return f"{path}.{key}" if path else str(key)


# ----------------------------------------------------------------------------------------------
# Static structure: a hashable, ordered, immutable mapping
# ----------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class FrozenDict:
    """An immutable, hashable, insertion-ordered mapping (the static part of a :class:`Scene`).

    Values are str, int, float, bool, None, tuples or FrozenDicts.
    """

    items_: tuple = ()

    @classmethod
    def of(cls, mapping: Mapping) -> "FrozenDict":
        return cls(tuple((k, _freeze(v)) for k, v in mapping.items()))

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


def _freeze(v):
    if isinstance(v, FrozenDict):
        return v
    if isinstance(v, Mapping):
        return FrozenDict.of(v)
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    return v


# ----------------------------------------------------------------------------------------------
# Value checks (concrete TOML values -> Python / NumPy values, or SceneError)
# ----------------------------------------------------------------------------------------------


def _type_name(v) -> str:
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


def _table(path: str, v, required=(), optional=()) -> Mapping:
    """Check that ``v`` is a table with only the given keys and all required keys."""
    if not isinstance(v, Mapping):
        raise SceneError(f"{path or 'scene'}: expected a table, got {_type_name(v)}")
    valid = tuple(required) + tuple(k for k in optional if k not in required)
    for key in v:
        if key not in valid:
            where = f"in [{path}]" if path else "at the top level"
            raise SceneError(f"{_join(path, key)}: unknown key {_q(key)} {where}; valid keys are: "
                             f"{', '.join(valid)}")
    for key in required:
        if key not in v:
            raise SceneError(f"{_join(path, key)}: missing required value")
    return v


def _string(path: str, v) -> str:
    if not isinstance(v, str):
        raise SceneError(f"{path}: expected a string, got {_type_name(v)}")
    return v


def _choice(path: str, v, options) -> str:
    _string(path, v)
    if v not in options:
        raise SceneError(f"{path}: {_q(v)} is not valid; choose one of {_choices(options)}")
    return v


def _bool(path: str, v) -> bool:
    if not isinstance(v, bool):
        raise SceneError(f"{path}: expected true or false, got {_type_name(v)}")
    return v


def _int(path: str, v, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        else:
            raise SceneError(f"{path}: expected an integer >= {minimum}, got {_q(v)}")
    if v < minimum:
        raise SceneError(f"{path}: {v} is not valid; need an integer >= {minimum}")
    return v


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _numbers(v):
    """Nested lists of numbers -> float ndarray, or None if not a (rectangular) array of numbers."""
    def ok(x):
        return _is_number(x) or (isinstance(x, (list, tuple)) and all(ok(y) for y in x))

    if not ok(v):
        return None
    try:
        return np.array(v, dtype=float)
    except ValueError:  # ragged
        return None


_SHAPE_WORDS = {
    (): "a number",
    (3,): "a 3-vector [x, y, z]",
    (None,): "a list of numbers",
    (None, 3): "a list of 3-vectors [[x, y, z], ...]",
    (None, 2): "a list of pairs [[a, b], ...]",
    (9, 9): "a 9x9 matrix (a list of 9 lists of 9 numbers)",
    (3, 3): "a 3x3 matrix (a list of 3 lists of 3 numbers)",
}


def _array(path: str, v, shape: tuple, words: str | None = None) -> np.ndarray:
    """``v`` as a finite float array of ``shape`` (None = any length >= 1)."""
    words = words or _SHAPE_WORDS.get(shape, f"an array of shape {shape}")
    a = _numbers(v)
    if a is None or a.ndim != len(shape) or any(s is not None and n != s
                                                 for n, s in zip(a.shape, shape)):
        got = f"shape {a.shape}" if a is not None else _type_name(v)
        if a is not None and a.ndim == 0:
            got = "a number"
        raise SceneError(f"{path}: expected {words}, got {got}")
    if a.ndim and min(a.shape) == 0:
        raise SceneError(f"{path}: expected {words}, got an empty list")
    if not np.all(np.isfinite(a)):
        raise SceneError(f"{path}: values must be finite")
    return a


def _real(path: str, v, positive=False, nonnegative=False) -> np.ndarray:
    if not _is_number(v):
        raise SceneError(f"{path}: expected a number, got {_type_name(v)}")
    x = float(v)
    if not math.isfinite(x):
        raise SceneError(f"{path}: {x} is not valid; need a finite number")
    if positive and not x > 0:
        raise SceneError(f"{path}: {_q(v)} is not valid; need a number > 0")
    if nonnegative and not x >= 0:
        raise SceneError(f"{path}: {_q(v)} is not valid; need a number >= 0")
    return np.asarray(x)


def _history(path: str, v) -> np.ndarray:
    h = _array(path, v, (None, 2), "an (H, 2) list [[t, value], ...]")
    if np.any(np.diff(h[:, 0]) <= 0):
        k = int(np.argmax(np.diff(h[:, 0]) <= 0))
        raise SceneError(f"{path}: t must increase strictly; row {k + 1} has t = {float(h[k + 1, 0])!r} "
                         f"after t = {float(h[k, 0])!r}")
    return h


def _nonzero_vector(path: str, v) -> np.ndarray:
    a = _array(path, v, (3,))
    if np.linalg.norm(a) == 0:
        raise SceneError(f"{path}: the vector must be nonzero")
    return a


def _ref(path: str, v, defined, what: str) -> str:
    _string(path, v)
    if v not in defined:
        plural = {"material": "materials", "laminate": "laminates", "section": "sections",
                  "beam": "beams"}[what]
        listing = _choices(defined) if defined else "none"
        raise SceneError(f"{path}: {_q(v)} is not a defined {what}; defined {plural}: {listing}")
    return v


_JOINT_ORTHO_TOL = 1e-6  # |cos| between a universal joint's axes (as beamjax.joints checks)

_NODE_RE = re.compile(r"^(?P<beam>.+):(?P<node>[^:]+)$")


def _node_ref(path: str, v, beams: Mapping[str, int], allow_ground=False) -> str:
    """Check a node reference "<beam>:start|end|<index>" (or "ground"); beams: name -> n_nodes."""
    _string(path, v)
    if allow_ground and v == "ground":
        return v
    m = _NODE_RE.match(v)
    ground = '"ground" or ' if allow_ground else ""
    if m is None:
        raise SceneError(f'{path}: {_q(v)} is not a node reference; use {ground}"<beam>:start", '
                         f'"<beam>:end" or "<beam>:<node index>"')
    beam, node = m.group("beam"), m.group("node")
    _ref(path, beam, list(beams), "beam")
    n = beams[beam]
    if node in ("start", "end"):
        return v
    try:
        i = int(node)
    except ValueError:
        raise SceneError(f'{path}: {_q(v)} is not a node reference; use "{beam}:start", '
                         f'"{beam}:end" or "{beam}:<index>" with index in 0..{n - 1} '
                         f'(or -{n}..-1 from the end)') from None
    if not -n <= i < n:
        raise SceneError(f"{path}: node {i} is out of range for beam {_q(beam)} ({n} nodes); "
                         f"valid indices are 0..{n - 1} (or -{n}..-1 from the end)")
    return v


def _resolve_node(ref: str, beams: Mapping[str, int]) -> tuple[str, int]:
    """A validated node reference -> (beam, local node index in 0..n-1)."""
    beam, node = ref.rsplit(":", 1)
    n = beams[beam]
    i = {"start": 0, "end": n - 1}.get(node)
    return beam, (int(node) % n) if i is None else i


# ----------------------------------------------------------------------------------------------
# Parsing: dict -> (params, structure)
# ----------------------------------------------------------------------------------------------


def _parse(data: Mapping) -> tuple[dict, dict]:
    """Validate a scene dict; return (numeric params as NumPy arrays, static structure)."""
    _table("", data, optional=TOP_KEYS)
    params: dict[str, Any] = {k: {} for k in TOP_KEYS if k != "title" and k != "output"}
    struct: dict[str, Any] = {}
    if "title" in data:
        struct["title"] = _string("title", data["title"])

    # materials
    struct["materials"] = {}
    for name, tab in _named_tables("materials", data).items():
        path = f"materials.{name}"
        if "kind" not in tab:
            raise SceneError(f"{path}.kind: missing required value; choose one of "
                             f"{_choices(MATERIAL_KEYS)}")
        kind = _choice(f"{path}.kind", tab["kind"], tuple(MATERIAL_KEYS))
        req, opt = MATERIAL_KEYS[kind]
        _table(path, tab, required=("kind",) + req, optional=opt)
        params["materials"][name] = {k: _real(f"{path}.{k}", tab[k]) for k in req + opt if k in tab}
        struct["materials"][name] = {"kind": kind}

    # laminates
    struct["laminates"] = {}
    for name, tab in _named_tables("laminates", data).items():
        path = f"laminates.{name}"
        _table(path, tab, required=("angles", "thickness"), optional=("material", "materials"))
        angles = _array(f"{path}.angles", tab["angles"], (None,))
        k = angles.shape[0]
        if ("material" in tab) == ("materials" in tab):
            raise SceneError(f"{path}: give exactly one of `material` (one for all plies) or "
                             f"`materials` (a list, one per ply)")
        if "material" in tab:
            ply_mats = _ref(f"{path}.material", tab["material"], list(struct["materials"]),
                            "material")
            entry = {"material": ply_mats}
        else:
            ms = tab["materials"]
            if not isinstance(ms, list):
                raise SceneError(f"{path}.materials: expected a list of material names, got "
                                 f"{_type_name(ms)}")
            if len(ms) != k:
                raise SceneError(f"{path}.materials: {len(ms)} materials for {k} plies; give one "
                                 f"per ply (the length of `angles`)")
            entry = {"materials": tuple(_ref(f"{path}.materials.{i}", m,
                                             list(struct["materials"]), "material")
                                        for i, m in enumerate(ms))}
        t = tab["thickness"]
        if isinstance(t, list):
            thickness = _array(f"{path}.thickness", t, (k,), f"one number or a list of {k} "
                               f"numbers (one per ply)")
        else:
            thickness = _real(f"{path}.thickness", t)
        if np.any(thickness <= 0):
            raise SceneError(f"{path}.thickness: ply thicknesses must be > 0")
        params["laminates"][name] = {"angles": angles, "thickness": thickness}
        struct["laminates"][name] = entry

    # sections
    struct["sections"] = {}
    for name, tab in _named_tables("sections", data).items():
        path = f"sections.{name}"
        if "shape" not in tab:
            raise SceneError(f"{path}.shape: missing required value; choose one of "
                             f"{_choices(SECTION_SHAPES)}")
        shape = _choice(f"{path}.shape", tab["shape"], tuple(SECTION_SHAPES))
        p, s = _parse_section(path, shape, tab, struct)
        params["sections"][name], struct["sections"][name] = p, s

    # beams
    struct["beams"] = []
    beam_nodes: dict[str, int] = {}
    beams = _list_of_tables("beams", data)
    if not beams:
        raise SceneError("beams: a scene needs at least one [[beams]] entry")
    for i, tab in enumerate(beams):
        p, s = _parse_beam(f"beams.{i}", tab, struct, beam_nodes)
        params["beams"][str(i)] = p
        struct["beams"].append(s)
        beam_nodes[s["name"]] = s["elements"] + 1

    # supports
    struct["supports"] = []
    for i, tab in enumerate(_list_of_tables("supports", data)):
        path = f"supports.{i}"
        _table(path, tab, required=("at", "fix"), optional=("values",))
        at = _node_ref(f"{path}.at", tab["at"], beam_nodes)
        fix = tab["fix"]
        if fix == "all":
            dofs = tuple(DOF_NAMES)
        elif isinstance(fix, list) and fix:
            dofs = tuple(_choice(f"{path}.fix.{j}", d, DOF_NAMES) for j, d in enumerate(fix))
            if len(set(dofs)) != len(dofs):
                raise SceneError(f"{path}.fix: each dof may appear only once, got {list(dofs)}")
        else:
            raise SceneError(f'{path}.fix: expected "all" or a list of {_choices(DOF_NAMES)}, '
                             f"got {_q(fix)}")
        p = {}
        if "values" in tab:
            p["values"] = _array(f"{path}.values", tab["values"], (len(dofs),),
                                 f"a list of {len(dofs)} numbers (one per fixed dof)")
        params["supports"][str(i)] = p
        struct["supports"].append({"at": at, "fix": "all" if fix == "all" else dofs})

    # joints
    struct["joints"] = []
    for i, tab in enumerate(_list_of_tables("joints", data)):
        path = f"joints.{i}"
        _table(path, tab, required=("kind", "a", "b"), optional=JOINT_KEYS)
        kind = _choice(f"{path}.kind", tab["kind"], JOINT_KINDS)
        a = _node_ref(f"{path}.a", tab["a"], beam_nodes, allow_ground=True)
        b = _node_ref(f"{path}.b", tab["b"], beam_nodes, allow_ground=True)
        if a == "ground" and b == "ground":
            raise SceneError(f'{path}.b: a joint needs at least one node; both a and b are "ground"')
        if a != "ground" and b != "ground" and _resolve_node(a, beam_nodes) == _resolve_node(
                b, beam_nodes):
            raise SceneError(f"{path}.b: {_q(b)} is the same node as a = {_q(a)}")
        p = {}
        if kind in JOINT_AXIS:
            if "axis" not in tab:
                raise SceneError(f"{path}.axis: missing required value (a {kind} joint needs its "
                                 f"axis, a 3-vector in the global frame at t = 0)")
            p["axis"] = _nonzero_vector(f"{path}.axis", tab["axis"])
        elif "axis" in tab:
            raise SceneError(f"{path}.axis: a {kind} joint has no axis; `axis` is for "
                             f"{_choices(JOINT_AXIS)} joints")
        if kind == "universal":
            if "axis2" not in tab:
                raise SceneError(f"{path}.axis2: missing required value (a universal joint needs "
                                 f"axis2, its axis on b, perpendicular to axis)")
            p["axis2"] = _nonzero_vector(f"{path}.axis2", tab["axis2"])
            cos = abs(np.dot(p["axis"], p["axis2"])) / (np.linalg.norm(p["axis"])
                                                        * np.linalg.norm(p["axis2"]))
            if cos > _JOINT_ORTHO_TOL:
                raise SceneError(f"{path}.axis2: {p['axis2'].tolist()} is not perpendicular to "
                                 f"axis = {p['axis'].tolist()} (|cos| = {cos:.3g}); a universal "
                                 f"joint's two axes must be perpendicular")
        elif "axis2" in tab:
            raise SceneError(f'{path}.axis2: a {kind} joint has no axis2; `axis2` is for a '
                             f'"universal" joint')
        if "angle" in tab:
            if kind not in ("hinge", "driven_hinge"):
                raise SceneError(f'{path}.angle: only a "hinge" (or "driven_hinge") can be driven '
                                 f'by an angle history; this joint is a {_q(kind)}')
            ang = _table(f"{path}.angle", tab["angle"], required=("history",))
            p["angle"] = {"history": _history(f"{path}.angle.history", ang["history"])}
        elif kind == "driven_hinge":
            raise SceneError(f"{path}.angle: missing required value (a driven_hinge needs "
                             f"angle = {{ history = [[t, radians], ...] }})")
        params["joints"][str(i)] = p
        struct["joints"].append({"kind": kind, "a": a, "b": b})

    # point masses (extension)
    struct["masses"] = []
    for i, tab in enumerate(_list_of_tables("masses", data)):
        path = f"masses.{i}"
        _table(path, tab, required=("at", "mass"), optional=MASS_KEYS)
        at = _node_ref(f"{path}.at", tab["at"], beam_nodes)
        p = {"mass": _real(f"{path}.mass", tab["mass"], nonnegative=True)}
        if "inertia" in tab:
            J = _array(f"{path}.inertia", tab["inertia"], (3, 3))
            scale = max(float(np.max(np.abs(J))), np.finfo(float).tiny)
            if np.max(np.abs(J - J.T)) > 1e-12 * scale:
                i_, j_ = np.unravel_index(np.argmax(np.abs(J - J.T)), J.shape)
                raise SceneError(f"{path}.inertia: the inertia tensor must be symmetric; entry "
                                 f"[{i_}][{j_}] = {float(J[i_, j_])!r} but [{j_}][{i_}] = "
                                 f"{float(J[j_, i_])!r}")
            if np.min(np.linalg.eigvalsh(J)) < -1e-12 * scale:
                raise SceneError(f"{path}.inertia: the inertia tensor must be positive "
                                 f"semi-definite; its eigenvalues are "
                                 f"{np.linalg.eigvalsh(J).tolist()}")
            p["inertia"] = J
        params["masses"][str(i)] = p
        struct["masses"].append({"at": at})

    # loads
    struct["loads"] = []
    for i, tab in enumerate(_list_of_tables("loads", data)):
        path = f"loads.{i}"
        if "kind" not in tab:
            raise SceneError(f"{path}.kind: missing required value; choose one of "
                             f"{_choices(LOAD_KINDS)}")
        kind = _choice(f"{path}.kind", tab["kind"], LOAD_KINDS)
        where = "beam" if kind == "distributed_force" else "at"
        _table(path, tab, required=("kind", where, "value"), optional=("follower", "history"))
        s = {"kind": kind}
        if kind == "distributed_force":
            s["beam"] = _ref(f"{path}.beam", tab["beam"], list(beam_nodes), "beam")
        else:
            s["at"] = _node_ref(f"{path}.at", tab["at"], beam_nodes)
        s["follower"] = _bool(f"{path}.follower", tab.get("follower", False))
        if kind == "distributed_force" and s["follower"]:
            raise SceneError(f"{path}.follower: a distributed_force is a dead load; follower = true "
                             f"is not supported")
        p = {"value": _array(f"{path}.value", tab["value"], (3,))}
        if "history" in tab:
            p["history"] = _history(f"{path}.history", tab["history"])
        params["loads"][str(i)] = p
        struct["loads"].append(s)

    # gravity
    if "gravity" in data:
        g = _table("gravity", data["gravity"], required=GRAVITY_KEYS)
        params["gravity"] = {"g": _array("gravity.g", g["g"], (3,))}
    struct["gravity"] = "gravity" in data

    # analysis
    ana = data.get("analysis", {})
    if not isinstance(ana, Mapping):
        raise SceneError(f"analysis: expected a table, got {_type_name(ana)}")
    kind = _choice("analysis.kind", ana.get("kind", "static"), ANALYSIS_KINDS)
    _table("analysis", ana, optional=ANALYSIS_KEYS[kind])
    if kind == "dynamic":
        for key in ("t_end", "dt"):
            if key not in ana:
                raise SceneError(f"analysis.{key}: missing required value (a dynamic analysis "
                                 f"needs t_end and dt)")
    s = {"kind": kind}
    p = {}
    for key in ANALYSIS_KEYS[kind][1:]:
        if key not in ana:
            continue
        path, v = f"analysis.{key}", ana[key]
        if key in ("tolerance", "dt"):
            p[key] = _real(path, v, positive=True)
        elif key == "t_end":  # static: it fixes the number of steps (the shape of the results)
            s[key] = float(_real(path, v, positive=True))
        elif key == "rho_inf":
            p[key] = _real(path, v)
            if not 0.0 <= float(v) <= 1.0:
                raise SceneError(f"{path}: {_q(v)} is not valid; need 0 <= rho_inf <= 1")
        elif key in ("steps", "max_iterations", "modes"):
            s[key] = _int(path, v, 1)
        elif key == "max_cuts":
            s[key] = _int(path, v, 0)
        elif key == "lumped_mass":
            s[key] = _bool(path, v)
        else:
            s[key] = _choice(path, v, {"precision": PRECISIONS, "quadrature": QUADRATURES,
                                       "tangent": TANGENTS, "about": MODAL_ABOUT,
                                       "iteration_matrix": ITERATION_MATRICES, "newton": NEWTON_METHODS}[key])
    if kind == "dynamic" and float(p["dt"]) > s["t_end"]:
        raise SceneError(f"analysis.dt: {float(p['dt'])!r} is not valid; need dt <= t_end = "
                         f"{s['t_end']!r}")
    params["analysis"] = p
    struct["analysis"] = s

    # output
    out = _table("output", data.get("output", {}), optional=OUTPUT_KEYS)
    s = {}
    if "every" in out:
        s["every"] = _int("output.every", out["every"], 1)
    if "beams" in out:
        bs = out["beams"]
        if not isinstance(bs, list) or not bs:
            raise SceneError(f"output.beams: expected a non-empty list of beam names, got {_q(bs)}")
        s["beams"] = tuple(_ref(f"output.beams.{j}", b, list(beam_nodes), "beam")
                           for j, b in enumerate(bs))
        if len(set(s["beams"])) != len(s["beams"]):
            raise SceneError(f"output.beams: each beam may appear only once, got {list(bs)}")
    struct["output"] = s
    if kind == "dynamic":
        _check_every(struct["analysis"]["t_end"], float(params["analysis"]["dt"]), s.get("every", 1))
    return params, struct


def _time_steps(t_end: float, dt: float) -> int:
    """Number of time steps of a dynamic analysis (as `DynamicSettings.n_steps`)."""
    return max(1, int(round(t_end / dt)))


def _check_every(t_end: float, dt: float, every: int) -> None:
    n = _time_steps(t_end, dt)
    if n % every:
        raise SceneError(f"output.every: {every} does not divide the {n} time steps (t_end / dt = "
                         f"{t_end!r} / {dt!r}); the run would stop at t = {n // every * every * dt:.6g}. "
                         f"Choose an `every` that divides {n}, or change dt")


def _named_tables(key: str, data: Mapping) -> Mapping:
    """``[key.<name>]`` tables: a table of tables."""
    v = data.get(key, {})
    if not isinstance(v, Mapping):
        raise SceneError(f"{key}: expected tables [{key}.<name>], got {_type_name(v)}")
    for name, tab in v.items():
        if not isinstance(tab, Mapping):
            raise SceneError(f"{key}.{name}: expected a table, got {_type_name(tab)}")
    return v


def _list_of_tables(key: str, data: Mapping) -> list:
    v = data.get(key, [])
    if not isinstance(v, list) or not all(isinstance(t, Mapping) for t in v):
        raise SceneError(f"{key}: expected a list of tables ([[{key}]]), got {_type_name(v)}")
    return v


def _parse_section(path: str, shape: str, tab: Mapping, struct: dict) -> tuple[dict, dict]:
    keys = SECTION_SHAPES[shape]
    _table(path, tab, required=("shape",) + SECTION_REQUIRED[shape], optional=tuple(keys))
    p, s = {}, {"shape": shape}
    laminates, materials = list(struct["laminates"]), struct["materials"]
    for key, kind in keys.items():
        if key not in tab:
            continue
        kp, v = f"{path}.{key}", tab[key]
        if kind == "length":
            p[key] = _real(kp, v, positive=True)
        elif kind == "points2":
            p[key] = _array(kp, v, (None, 2), "a list of 2-D points [[xi2, xi3], ...]")
        elif kind == "laminate":
            s[key] = _ref(kp, v, laminates, "laminate")
        elif kind == "laminates":
            if isinstance(v, str):
                s[key] = _ref(kp, v, laminates, "laminate")
            elif isinstance(v, list) and v:
                s[key] = tuple(_ref(f"{kp}.{j}", x, laminates, "laminate") for j, x in enumerate(v))
            else:
                raise SceneError(f"{kp}: expected a laminate name or a list of laminate names (one "
                                 f"per wall), got {_q(v)}")
        elif kind == "material":
            s[key] = _ref(kp, v, list(materials), "material")
            if materials[v]["kind"] != "isotropic":
                raise SceneError(f'{kp}: a rectangle needs an isotropic material; {_q(v)} is '
                                 f'kind = {_q(materials[v]["kind"])}')
        elif kind == "walls":
            walls = _table(kp, v, optional=BOX_WALLS)
            s[key] = {w: _ref(f"{kp}.{w}", walls[w], laminates, "laminate")
                      for w in BOX_WALLS if w in walls}
        elif kind in _CHOICES:
            s[key] = _choice(kp, v, _CHOICES[kind])
        elif kind == "factor":
            s[key] = float(_real(kp, v, positive=True))
        elif kind == "int3":
            s[key] = _int(kp, v, 3)
        elif kind == "bool":
            s[key] = _bool(kp, v)
        elif kind == "matrix9":
            D = _array(kp, v, (9, 9))
            if not np.allclose(D, D.T, rtol=1e-10, atol=1e-12 * np.abs(D).max()):
                i, j = np.unravel_index(np.argmax(np.abs(D - D.T)), D.shape)
                raise SceneError(f"{kp}: the stiffness must be symmetric; entry [{i}][{j}] = "
                                 f"{float(D[i, j])!r} but [{j}][{i}] = {float(D[j, i])!r}")
            p[key] = D
        elif kind == "matrix3":
            p[key] = _array(kp, v, (3, 3))
        elif kind == "mass":
            p[key] = _real(kp, v, nonnegative=True)
        elif kind == "classical":
            c = _table(kp, v, required=CLASSICAL_KEYS)
            p[key] = {k: _real(f"{kp}.{k}", c[k], nonnegative=True) for k in CLASSICAL_KEYS}
    if shape == "box":
        missing = [w for w in BOX_WALLS if w not in s.get("walls", {})]
        if missing and "laminate" not in s:
            raise SceneError(f"{path}: no laminate for the {', '.join(missing)} wall(s); give "
                             f"`laminate` (all walls) or `walls = {{ top = .., right = .., "
                             f"bottom = .., left = .. }}`")
    if shape in ("I", "channel"):
        missing = [w for w in ("flange", "web") if w not in s]
        if missing and "laminate" not in s:
            raise SceneError(f"{path}: no laminate for the {' and '.join(missing)}; give "
                             f"`laminate` (all walls) or both `flange` and `web`")
    if shape == "polygon":
        pts = p["points"]
        closed = s.get("closed", False)
        if closed and len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
            pts = pts[:-1]  # a repeated closing point (dropped by sections.polygon)
        n_pts = pts.shape[0]
        n_walls = n_pts if closed else n_pts - 1
        if n_pts < (3 if closed else 2):
            raise SceneError(f"{path}.points: a {'closed' if closed else 'open'} polygon needs at "
                             f"least {3 if closed else 2} points, got {n_pts}")
        if isinstance(s["laminates"], tuple) and len(s["laminates"]) != n_walls:
            raise SceneError(f"{path}.laminates: {len(s['laminates'])} laminates for {n_walls} walls; "
                             f"give one name (all walls) or one per wall")
    if shape == "matrix" and ("stiffness" in tab) == ("classical" in tab):
        raise SceneError(f"{path}: give exactly one of `stiffness` (9x9) or `classical = {{ "
                         f"{', '.join(k + ' = ..' for k in CLASSICAL_KEYS)} }}`")
    return p, s


def _parse_beam(path: str, tab, struct: dict, beam_nodes: Mapping[str, int]) -> tuple[dict, dict]:
    _table(path, tab, required=("name", "points", "elements", "section"), optional=BEAM_KEYS)
    name = _string(f"{path}.name", tab["name"])
    if not name or ":" in name or name == "ground":
        raise SceneError(f'{path}.name: {_q(name)} is not valid; a beam name must be non-empty, '
                         f'without ":", and not "ground"')
    if name in beam_nodes:
        raise SceneError(f"{path}.name: {_q(name)} is already the name of another beam")
    elements = _int(f"{path}.elements", tab["elements"], 1)
    section = _ref(f"{path}.section", tab["section"], list(struct["sections"]), "section")
    points = _array(f"{path}.points", tab["points"], (None, 3))
    p = {"points": points}
    if "arc" in tab:
        arc = _table(f"{path}.arc", tab["arc"], required=("center", "angle"), optional=ARC_KEYS)
        if points.shape[0] != 1:
            raise SceneError(f"{path}.points: with `arc`, give only the start point "
                             f"(points = [[x, y, z]]), got {points.shape[0]} points")
        p["arc"] = {"center": _array(f"{path}.arc.center", arc["center"], (3,)),
                    "angle": _real(f"{path}.arc.angle", arc["angle"])}
        if float(p["arc"]["angle"]) == 0.0:
            raise SceneError(f"{path}.arc.angle: the arc angle (degrees) must be nonzero")
        if "axis" in arc:
            p["arc"]["axis"] = _nonzero_vector(f"{path}.arc.axis", arc["axis"])
        axis = p["arc"].get("axis", np.array([0.0, 0.0, 1.0]))
        r = points[0] - p["arc"]["center"]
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
    if "e2" in tab:
        e2 = _nonzero_vector(f"{path}.e2", tab["e2"])
        t = tangent / np.linalg.norm(tangent)
        if np.linalg.norm(e2 - np.dot(e2, t) * t) < 1e-8 * np.linalg.norm(e2):
            raise SceneError(f"{path}.e2: {e2.tolist()} is parallel to the beam axis at the start; "
                             f"choose a direction normal to the beam")
        p["e2"] = e2
    struct_beam = {"name": name, "elements": elements, "section": section}
    if "arc" not in p:  # the split of the elements over the segments: structure, fixed here
        struct_beam["segments"] = _model.segment_elements(lengths, elements)
    return p, struct_beam


# ----------------------------------------------------------------------------------------------
# TOML output
# ----------------------------------------------------------------------------------------------

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k, ensure_ascii=False)


def _toml_value(v) -> str:
    if isinstance(v, FrozenDict) or isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, (np.ndarray, jax.Array)):
        a = np.asarray(v, dtype=float)
        return _toml_value(a.tolist() if a.ndim else float(a))
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


# ----------------------------------------------------------------------------------------------
# The Scene
# ----------------------------------------------------------------------------------------------


def _leaf_items(tree, prefix=""):
    """(key path, leaf) pairs of a dict of dicts, in insertion order."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaf_items(v, _join(prefix, k))
    else:
        yield prefix, tree


def _leaf_paths(tree, prefix="") -> list[str]:
    return [path for path, _ in _leaf_items(tree, prefix)]


def _fmt_shape(shape) -> str:
    return "a scalar ()" if shape == () else f"shape {tuple(shape)}"


class Scene(eqx.Module):
    """One problem: materials, laminates, sections, beams, supports, joints, loads, analysis.

    Build with :func:`load_scene`. Attributes:
        params: numeric inputs (a dict of dicts of JAX arrays, addressed by key paths; see the
            module docstring). Differentiable leaves.
        structure: the static rest of the scene (names, choices, counts, flags), a
            :class:`FrozenDict` mirroring the TOML tables.
    """

    params: dict
    structure: FrozenDict = eqx.field(static=True)

    # -- access ----------------------------------------------------------------------------------

    @property
    def title(self) -> str | None:
        return self.structure.get("title")

    @property
    def analysis_kind(self) -> str:
        return self.structure["analysis"]["kind"]

    @property
    def precision(self) -> str:
        return self.structure["analysis"].get("precision", "float64")

    @property
    def beam_names(self) -> tuple[str, ...]:
        return tuple(b["name"] for b in self.structure["beams"])

    @property
    def beam_nodes(self) -> dict[str, int]:
        """Beam name -> number of nodes (elements + 1)."""
        return {b["name"]: b["elements"] + 1 for b in self.structure["beams"]}

    @property
    def output_every(self) -> int:
        return self.structure["output"].get("every", 1)

    @property
    def output_beams(self) -> tuple[str, ...]:
        return self.structure["output"].get("beams", self.beam_names)

    @property
    def has_joints(self) -> bool:
        return len(self.structure["joints"]) > 0

    def numeric_paths(self) -> list[str]:
        """Every key path accepted by :meth:`set` / :meth:`get`, e.g. "laminates.skin.angles"."""
        return _leaf_paths(self.params)

    def _locate(self, path: str):
        if not isinstance(path, str):
            raise SceneError(f"{path!r}: a key path is a string such as \"laminates.skin.angles\"")
        keys = path.split(".")
        node = self.params
        for k in keys:
            if not isinstance(node, dict) or k not in node:
                raise SceneError(f"{path}: not a numeric input of this scene; valid paths are: "
                                 f"{', '.join(self.numeric_paths())}")
            node = node[k]
        if isinstance(node, dict):
            raise SceneError(f"{path}: not a numeric input of this scene (it is a table); valid "
                             f"paths are: {', '.join(self.numeric_paths())}")
        return keys, node

    def get(self, path: str) -> jax.Array:
        """The numeric input at ``path`` (a JAX array)."""
        return self._locate(path)[1]

    def set(self, path: str, value) -> "Scene":
        """A new Scene with the numeric input at ``path`` replaced by ``value`` (same shape).

        ``value`` may be a JAX tracer (so ``jax.grad``/``jax.vmap`` flow through). Values set here are
        not re-validated (a tracer has no value to check); the constructors of materials, laminates
        and sections check concrete values when the objects are built.
        """
        keys, old = self._locate(path)
        shape = jnp.shape(value)
        if tuple(shape) != tuple(old.shape):
            raise SceneError(f"{path}: expected {_fmt_shape(old.shape)}, got {_fmt_shape(shape)}")
        new = jnp.asarray(value, dtype=old.dtype)

        def where(s):
            node = s.params
            for k in keys:
                node = node[k]
            return node

        return eqx.tree_at(where, self, new)

    # -- objects -----------------------------------------------------------------------------------

    def materials(self) -> dict:
        """Material name -> :class:`~beamjax.materials.Lamina` / :class:`~beamjax.materials.Isotropic`."""
        return {name: _material(s, self.params["materials"][name])
                for name, s in self.structure["materials"].items()}

    def laminates(self, materials: dict | None = None) -> dict:
        """Laminate name -> :class:`~beamjax.laminate.Laminate` (plies inner face first)."""
        mats = self.materials() if materials is None else materials
        return {name: _laminate_of(s, self.params["laminates"][name], mats)
                for name, s in self.structure["laminates"].items()}

    def sections(self) -> dict:
        """Section name -> section object (``.stiffness()`` (9,9), ``.mass()``, ``.effective()``)."""
        mats = self.materials()
        lams = self.laminates(mats)
        return {name: _build_section(s, self.params["sections"][name], mats, lams)
                for name, s in self.structure["sections"].items()}

    def beams(self) -> tuple:
        """The beams as :class:`~beamjax.model.BeamGeometry` (nodes from the reference geometry).

        Points, arcs and e2 may be tracers (the nodes and triads are differentiable functions of
        them). The split of a polyline's elements over its segments is structure: proportional to
        the segment lengths when the scene was parsed, kept by :meth:`set`.
        """
        secs = self.sections()
        out = []
        for i, s in enumerate(self.structure["beams"]):
            p = self.params["beams"][str(i)]
            e2 = p.get("e2")
            if "arc" in p:
                arc = p["arc"]
                X, triads = _model.arc_nodes(p["points"][0], arc["center"], arc["angle"],
                                             s["elements"], axis=arc.get("axis"), e2=e2)
            else:
                X, triads = _model.polyline_nodes(p["points"], s["elements"], e2=e2,
                                                  counts=s["segments"])
            out.append(_model.BeamGeometry(s["name"], X, triads, secs[s["section"]]))
        return tuple(out)

    def supports(self) -> tuple:
        nodes = self.beam_nodes
        out = []
        for i, s in enumerate(self.structure["supports"]):
            dofs = range(6) if s["fix"] == "all" else [DOF_NAMES.index(d) for d in s["fix"]]
            out.append(_model.Support(at=_resolve_node(s["at"], nodes), dofs=tuple(dofs),
                                      values=self.params["supports"][str(i)].get("values")))
        return tuple(out)

    def loads(self) -> tuple:
        nodes = self.beam_nodes
        out = []
        for i, s in enumerate(self.structure["loads"]):
            p = self.params["loads"][str(i)]
            at = _resolve_node(s["at"], nodes) if "at" in s else None
            out.append(_model.Load(s["kind"], p["value"], at=at, beam=s.get("beam"),
                                   follower=s["follower"], history=p.get("history")))
        return tuple(out)

    def joints(self) -> tuple:
        """The joints as :class:`~beamjax.model.JointSpec` (scene order).

        A joint with ``b = "ground"`` is swapped so that its node is B and the ground is A; so that
        it means the same, a universal joint's ``axis`` and ``axis2`` swap with it (``axis`` stays
        on the node it was given for) and a driven hinge's angle history changes sign (the angle of
        B relative to A). A ``"hinge"`` with ``angle`` is a driven hinge.
        """
        nodes = self.beam_nodes
        out = []
        for i, s in enumerate(self.structure["joints"]):
            p = self.params["joints"][str(i)]
            a, b = s["a"], s["b"]
            axis, axis2 = p.get("axis"), p.get("axis2")
            history = p["angle"]["history"] if "angle" in p else None
            if b == "ground":
                a, b = b, a
                axis, axis2 = (axis2, axis) if s["kind"] == "universal" else (axis, axis2)
                if history is not None:
                    history = history.at[:, 1].multiply(-1.0)
            kind = "driven_hinge" if history is not None else s["kind"]
            out.append(_model.JointSpec(kind, b=_resolve_node(b, nodes),
                                        a=None if a == "ground" else _resolve_node(a, nodes),
                                        axis=axis, axis2=axis2, angle_history=history))
        return tuple(out)

    def point_masses(self) -> tuple:
        """The ``[[masses]]`` as :class:`~beamjax.inertia.PointMass` (inertia in the global frame)."""
        nodes = self.beam_nodes
        return tuple(_inertia.PointMass(at=_resolve_node(s["at"], nodes),
                                        mass=self.params["masses"][str(i)]["mass"],
                                        inertia=self.params["masses"][str(i)].get("inertia"))
                     for i, s in enumerate(self.structure["masses"]))

    def build_model(self):
        """The :class:`~beamjax.model.Model` of this scene: beams, supports, loads, gravity, joints,
        point masses, and the ``[analysis]`` options quadrature, tangent and lumped_mass."""
        a = self.structure["analysis"]
        g = self.params["gravity"].get("g") if self.structure["gravity"] else None
        return _model.build_model(self.beams(), self.supports(), self.loads(), g, self.joints(),
                                  self.point_masses(),
                                  quadrature=a.get("quadrature", "reduced"),
                                  tangent=a.get("tangent", "analytic"),
                                  lumped_mass=a.get("lumped_mass", False))

    def static_settings(self):
        """:class:`~beamjax.solvers.static.StaticSettings` from ``[analysis]`` (unset keys keep the
        solver's defaults); also used for the static state of ``about = "static"`` modal analyses."""
        a = self.structure["analysis"]
        kw = {k: a[k] for k in ("steps", "max_iterations", "max_cuts") if k in a}
        if "tolerance" in self.params["analysis"]:
            kw["tolerance"] = float(self.params["analysis"]["tolerance"])
        return _static.StaticSettings(**kw)

    def dynamic_settings(self, chunk: int | None = None):
        """:class:`~beamjax.solvers.dynamic.DynamicSettings` of a dynamic scene.

        ``t_end``, ``max_iterations``, ``max_cuts``, ``iteration_matrix``, ``newton``, ``tolerance`` and
        ``[output] every`` are static; ``dt`` and ``rho_inf`` are JAX arrays (``Scene.set`` may
        change them without recompiling). Unset keys keep the solver's defaults (ρ∞ = 0.9).
        ``chunk``: stored steps per compiled chunk (default: the solver's).
        """
        if self.analysis_kind != "dynamic":
            raise SceneError(f'analysis.kind: dynamic_settings() needs kind = "dynamic", this scene '
                             f'is {_q(self.analysis_kind)}')
        a, p = self.structure["analysis"], self.params["analysis"]
        dt = p["dt"]
        if not isinstance(dt, jax.core.Tracer):
            _check_every(a["t_end"], float(dt), self.output_every)
        kw = {k: a[k] for k in ("max_iterations", "max_cuts", "iteration_matrix", "newton") if k in a}
        if "tolerance" in p:
            kw["tolerance"] = float(p["tolerance"])
        if chunk is not None:
            kw["chunk"] = chunk
        rho = p["rho_inf"] if "rho_inf" in p else jnp.asarray(_DEFAULT_RHO_INF, dt.dtype)
        return _dynamic.DynamicSettings(t_end=a["t_end"], dt=dt, rho_inf=rho,
                                        every=self.output_every, **kw)

    @property
    def modes(self) -> int:
        """Number of modes of a modal analysis (``[analysis] modes``, default 6)."""
        return self.structure["analysis"].get("modes", DEFAULT_MODES)

    @property
    def modal_about(self) -> str:
        """``[analysis] about`` of a modal analysis: "undeformed" (default) or "static"."""
        return self.structure["analysis"].get("about", "undeformed")

    # -- text ------------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """The scene as a TOML-shaped dict of Python values (numbers from the current params);
        ``load_scene(scene.to_dict())`` rebuilds an equal scene."""
        st, pa = self.structure, self.params

        def merged(s, p):
            d = {k: _thaw(v) for k, v in s.items()}
            for k, v in p.items():
                d[k] = merged({}, v) if isinstance(v, dict) else _to_python(v)
            return d

        def ordered(d, order):
            return {k: d[k] for k in order if k in d}

        out: dict[str, Any] = {}
        if "title" in st:
            out["title"] = st["title"]
        out["materials"] = {}
        for name, s in st["materials"].items():
            req, opt = MATERIAL_KEYS[s["kind"]]
            out["materials"][name] = ordered(merged(s, pa["materials"][name]), ("kind",) + req + opt)
        out["laminates"] = {n: ordered(merged(s, pa["laminates"][n]),
                                       ("material", "materials", "angles", "thickness"))
                            for n, s in st["laminates"].items()}
        out["sections"] = {n: ordered(merged(s, pa["sections"][n]),
                                      ("shape",) + tuple(SECTION_SHAPES[s["shape"]]))
                           for n, s in st["sections"].items()}
        for key, order in (("beams", BEAM_KEYS), ("supports", SUPPORT_KEYS),
                           ("joints", JOINT_KEYS), ("masses", MASS_KEYS), ("loads", LOAD_KEYS)):
            out[key] = [ordered(merged(s, pa[key][str(i)]), order) for i, s in enumerate(st[key])]
            for d in out[key]:
                if "arc" in d:
                    d["arc"] = ordered(d["arc"], ARC_KEYS)
        if st["gravity"]:
            out["gravity"] = merged({}, pa["gravity"])
        a = merged(st["analysis"], pa["analysis"])
        out["analysis"] = ordered(a, ANALYSIS_KEYS[a["kind"]])
        if st["output"]:
            out["output"] = ordered(merged(st["output"], {}), OUTPUT_KEYS)
        return {k: v for k, v in out.items() if v != {} and v != []}

    def to_toml(self) -> str:
        """The scene as TOML text (current numeric values); ``load_scene`` of it gives an equal
        scene. Written into results files and used to save optimised scenes."""
        d = self.to_dict()
        lines = []
        if "title" in d:
            lines.append(f"title = {_toml_value(d['title'])}")
        for table in ("materials", "laminates", "sections"):
            for name, entry in d.get(table, {}).items():
                lines += ["", f"[{table}.{_toml_key(name)}]"]
                lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in entry.items()]
        for table in ("beams", "supports", "joints", "masses", "loads"):
            for entry in d.get(table, []):
                lines += ["", f"[[{table}]]"]
                lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in entry.items()]
        for table in ("gravity", "analysis", "output"):
            if table in d:
                lines += ["", f"[{table}]"]
                lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in d[table].items()]
        return "\n".join(lines).lstrip("\n") + "\n"

    def describe(self) -> str:
        """A few lines saying what the scene holds (used by ``beamjax check``)."""
        st = self.structure
        beams = ", ".join(f"{b['name']} ({b['elements']} elements, section {b['section']})"
                          for b in st["beams"])
        a = {**dict(st["analysis"].items()),
             **{k: _to_python(v) for k, v in self.params["analysis"].items()}}
        a = {k: a[k] for k in ANALYSIS_KEYS[a["kind"]] if k in a}
        extra = ", ".join(f"{k} = {v!r}" for k, v in a.items() if k != "kind")
        lines = [
            f"scene: {st.get('title', '(untitled)')}",
            f"  {len(st['materials'])} materials, {len(st['laminates'])} laminates, "
            f"{len(st['sections'])} sections ({', '.join(st['sections'].keys())})",
            f"  beams: {beams}",
            f"  {len(st['supports'])} supports, {len(st['joints'])} joints"
            + (f" ({', '.join(j['kind'] for j in st['joints'])})" if st["joints"] else "")
            + f", {len(st['masses'])} point masses, {len(st['loads'])} loads, gravity "
              f"{'on' if st['gravity'] else 'off'}",
            f"  analysis: {a['kind']}" + (f" ({extra})" if extra else ""),
        ]
        return "\n".join(lines)


def _thaw(v):
    if isinstance(v, FrozenDict):
        return {k: _thaw(x) for k, x in v.items()}
    if isinstance(v, tuple):
        return [_thaw(x) for x in v]
    return v


def _to_python(a):
    a = np.asarray(a)
    return a.tolist() if a.ndim else float(a)


def _material(s: FrozenDict, p: dict):
    cls = _materials.Lamina if s["kind"] == "lamina" else _materials.Isotropic
    return cls(**p)


def _laminate_of(s: FrozenDict, p: dict, mats: dict):
    m = mats[s["material"]] if "material" in s else [mats[k] for k in s["materials"]]
    return _laminate.Laminate.from_angles(m, p["angles"], p["thickness"])


def _build_section(s: FrozenDict, p: dict, mats: dict, lams: dict):
    """Construct the section object of one ``[sections.<name>]`` entry."""
    shape = s["shape"]
    kw = {k: s[k] for k in _THIN_OPTIONS if k in s}
    if shape == "box":
        walls = {w: lams[n] for w, n in s.get("walls", {}).items()}
        lam = lams[s["laminate"]] if "laminate" in s else None
        return _sections.box(p["width"], p["height"], laminate=lam, walls=walls, **kw)
    if shape == "tube":
        if "n_sides" in s:
            kw["n_sides"] = s["n_sides"]
        return _sections.tube(p["radius"], lams[s["laminate"]], **kw)
    if shape in ("I", "channel"):
        fn = _sections.I if shape == "I" else _sections.channel
        for key in ("laminate", "flange", "web"):
            if key in s:
                kw[key] = lams[s[key]]
        return fn(p["width"], p["height"], **kw)
    if shape == "polygon":
        names = s["laminates"]
        laminates = lams[names] if isinstance(names, str) else [lams[n] for n in names]
        return _sections.polygon(p["points"], laminates, s.get("closed", False), **kw)
    if shape == "rectangle":
        kw = {"solid_torsion": s["solid_torsion"]} if "solid_torsion" in s else {}
        return _sections.rectangle(p["width"], p["height"], mats[s["material"]], **kw)
    kw = {k: p[k] for k in ("stiffness", "mass", "inertia") if k in p}  # shape == "matrix"
    if "classical" in p:
        kw["classical"] = dict(p["classical"])
    return _sections.matrix(**kw)


def _check_objects(scene: Scene) -> None:
    """Build materials, laminates and sections once, re-raising constructor errors (ValueError)
    as SceneError prefixed with the key path."""
    st, pa = scene.structure, scene.params
    mats, lams = {}, {}
    for table, build in (("materials", lambda n: _material(st["materials"][n], pa["materials"][n])),
                         ("laminates", lambda n: _laminate_of(st["laminates"][n],
                                                              pa["laminates"][n], mats)),
                         ("sections", lambda n: _build_section(st["sections"][n],
                                                               pa["sections"][n], mats, lams))):
        built = {"materials": mats, "laminates": lams, "sections": {}}[table]
        for name in st[table]:
            try:
                built[name] = build(name)
            except SceneError:
                raise
            except ValueError as e:
                raise SceneError(f"{table}.{name}: {e}") from None


# ----------------------------------------------------------------------------------------------
# Entry point
# ----------------------------------------------------------------------------------------------


def load_scene(source) -> Scene:
    """Parse and validate a scene.

    Args:
        source: a path to a TOML file (str or os.PathLike), or a dict of the same structure (as
            ``tomllib.load`` returns).

    Returns:
        :class:`Scene`. Numeric inputs are float64 arrays (float32 with
        ``analysis.precision = "float32"``).

    Raises:
        SceneError: the first problem found, its message starting with the key path.
    """
    if isinstance(source, (str, os.PathLike)):
        try:
            with open(source, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise SceneError(f"{os.fspath(source)}: no such scene file") from None
        except tomllib.TOMLDecodeError as e:
            raise SceneError(f"{os.fspath(source)}: not valid TOML: {e}") from None
    elif isinstance(source, Mapping):
        data = source
    else:
        raise SceneError(f"scene: expected a path to a TOML file or a dict, got "
                         f"{type(source).__name__}")
    precision = "float64"
    ana = data.get("analysis")
    if isinstance(ana, Mapping) and "precision" in ana:
        precision = _choice("analysis.precision", ana["precision"], PRECISIONS)
    dtype = jnp.float32 if precision == "float32" else jnp.float64
    params, struct = _parse(data)
    params = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=dtype), params)
    scene = Scene(params=params, structure=FrozenDict.of(struct))
    _check_objects(scene)
    return scene
