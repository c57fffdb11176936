"""The scene schema: every table and key of a scene, declared once.

:data:`SCHEMA` is a tuple of :class:`Table`; each table holds :class:`Key` entries (or, for a table
whose keys depend on one of its values, such as ``[sections.*] shape``, :class:`Variant` entries
that list the keys of each choice). A key states its type, shape, unit, default, valid range or
choices, whether it is a numeric input (a differentiable leaf of ``Scene.params``, settable by
``Scene.set``) or structure (static), and one sentence of meaning.

The parser (:mod:`beamjax.scene.parse`), the TOML writer (:mod:`beamjax.scene.toml`), the list of
``Scene.set`` paths and the scene reference ``docs/scenes.md`` (:func:`markdown`, written by
``python -m beamjax.scene``) all read this table. Adding a key is one entry here plus its use.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from .. import laminate as _laminate
from .. import materials as _materials
from .. import model as _model
from .. import recovery as _recovery
from .. import sections as _sections
from ..solvers import dynamic as _dynamic
from ..solvers import newton as _newton
from ..solvers import static as _static

__all__ = ["Key", "Variant", "Table", "SCHEMA", "TOP", "TYPES", "MAX_INT", "STEP_WARNING", "table",
           "markdown", "numeric_paths"]

#: The largest value of an integer key: counts index int32 arrays in the solvers.
MAX_INT = 2**31 - 1

# The value types of a key. Each has one checker in beamjax.scene.checks and the words below.
TYPES = {
    "string": "string",
    "choice": "string, one of the choices",
    "bool": "boolean",
    "int": "integer",
    "number": "number",
    "array": "array of numbers",
    "vector": "nonzero 3-vector",
    "history": "table of rows [t, value] with t strictly increasing",
    "per_ply": "one number, or a list with one number per ply",
    "ref": "name of a defined entry",
    "refs": "list of names of defined entries",
    "ref_or_refs": "one name, or a list of names",
    "node": "node reference",
    "node_or_ground": 'node reference or "ground"',
    "dofs": '"all", or a list of dof names',
    "choices": "list of strings, each one of the choices",
    "table": "inline table",
}


@dataclasses.dataclass(frozen=True)
class Key:
    """One key of a table.

    Attributes:
        name: the TOML key.
        type: one of :data:`TYPES`.
        doc: one sentence of meaning.
        unit: unit (any consistent set of units; SI in the examples), "" when none applies.
        shape: shape of a numeric value (``()`` a scalar; None an entry of any length >= 1); a
            string entry names the length (e.g. ``"plies"``).
        default: the value used when the key is absent (documentation text when it is not a plain
            value); None when there is none.
        choices: valid strings of a ``choice`` key (or of the elements of a ``dofs`` list).
        lo, hi, lo_open, hi_open: the valid range of a number (``lo < x`` when lo_open, else
            ``lo <= x``; ``x < hi`` when hi_open, else ``x <= hi``); of an ``int`` key, ``hi`` is
            at most :data:`MAX_INT`.
        numeric: a numeric input (a leaf of ``Scene.params``); otherwise structure.
        ref: the table a ``ref`` / ``refs`` / ``ref_or_refs`` name refers to.
        table: the keys of an inline ``table``.
        needs: the reason given when the key is required but missing (``{kind}``: the variant).
        refused: the message when the key belongs to another variant (``{kind}``, ``{kinds}``).
        unique: a list whose elements must differ from each other.
    """

    name: str
    type: str
    doc: str
    unit: str = ""
    shape: Any = ()
    default: Any = None
    choices: tuple = ()
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    numeric: bool = False
    ref: str = ""
    table: "Table | None" = None
    needs: str = ""
    refused: str = ""
    unique: bool = False

    def __post_init__(self):
        assert self.type in TYPES, self.type


@dataclasses.dataclass(frozen=True)
class Variant:
    """The keys of one choice of a table's tag key (e.g. the keys of ``shape = "box"``)."""

    name: str
    doc: str
    keys: tuple
    required: tuple = ()

    def key(self, name: str) -> Key:
        return next(k for k in self.keys if k.name == name)


@dataclasses.dataclass(frozen=True)
class Table:
    """A table of a scene.

    Attributes:
        name: the top-level key (``"materials"``), or the key of an inline table.
        form: ``"named"`` (``[materials.<name>]``, a table of tables), ``"list"`` (``[[beams]]``),
            ``"single"`` (``[gravity]``), ``"inline"`` (``arc = { ... }``) or ``"top"`` (the
            top-level keys).
        doc: what the table is (a few sentences).
        keys: the keys (when the table has no variants).
        required: names of required keys.
        tag: the key whose value selects a variant (``"kind"``, ``"shape"``).
        tag_doc: the meaning of the tag key.
        tag_default: the variant when the tag key is absent (None: the tag is required).
        variants: the keys of each value of the tag.
        refuse: the message for a key of another variant (``{kind}``, ``{key}``, ``{kinds}``);
            "" gives the unknown-key message.
        example: a short TOML example.
    """

    name: str
    form: str
    doc: str
    keys: tuple = ()
    required: tuple = ()
    tag: str = ""
    tag_doc: str = ""
    tag_default: str | None = None
    variants: tuple = ()
    refuse: str = ""
    example: str = ""

    @property
    def choices(self) -> tuple:
        return tuple(v.name for v in self.variants)

    def variant(self, name: str) -> Variant:
        return next(v for v in self.variants if v.name == name)

    def tag_key(self) -> Key:
        """The tag as a ``choice`` key."""
        return Key(self.tag, "choice", self.tag_doc, choices=self.choices, default=self.tag_default)

    def keys_of(self, variant: str | None = None) -> tuple:
        """The keys valid in an entry (of ``variant``, with the tag key first)."""
        if not self.variants:
            return self.keys
        return (self.tag_key(),) + self.variant(variant).keys

    def required_of(self, variant: str | None = None) -> tuple:
        return self.variant(variant).required if self.variants else self.required

    def all_keys(self) -> dict:
        """Name -> Key over all variants (first declaration of a name)."""
        out = {}
        for k in self.keys + tuple(k for v in self.variants for k in v.keys):
            out.setdefault(k.name, k)
        return out


def _default(settings, name):
    return settings.__dataclass_fields__[name].default


# ----------------------------------------------------------------------------------------------
# Keys shared by several tables or variants
# ----------------------------------------------------------------------------------------------

_LENGTH = dict(type="number", unit="m", numeric=True, lo=0.0, lo_open=True)
_POSITIVE = dict(lo=0.0, lo_open=True)
_NONNEG = dict(lo=0.0)
_PA = dict(type="number", unit="Pa", numeric=True)
_MODULUS = dict(_PA, **_POSITIVE)  # the Poisson ratios' ranges are checked with their entry

_WIDTH = Key("width", doc="Width of the section along E2 (midline dimension of a thin-walled section).",
             **_LENGTH)
_HEIGHT = Key("height", doc="Height of the section along E3 (midline dimension of a thin-walled section).",
              **_LENGTH)
_LAMINATE_ALL = Key("laminate", "ref", "The laminate of every wall (walls named by other keys of the "
                    "section override it).", ref="laminates")
_THIN = (
    Key("torsion", "choice", "Section theory of torsion and warping: free contour warping with a "
        'constant shear flow ("flow"), St-Venant warping of one closed cell ("warping"), or the '
        'rigid unwarped section ("paper").', choices=_sections.TORSION_OPTIONS, default="flow"),
    Key("hoop", "choice", 'Wall hoop assumption: N_ss = 0 ("Nss") or N_ss = M_ss = 0 ("Nss_Mss").',
        choices=_laminate.HOOP_OPTIONS, default="Nss"),
    Key("shear", "choice", 'Transverse shear of the walls: A^H55 ("AH55") or A^H55 - A^H45^2 / '
        'A^H44 with N_sn = 0 ("Nsn").', choices=_laminate.SHEAR_OPTIONS, default="AH55"),
    Key("shear_correction", "number", "Transverse shear correction factor k of the walls (A^H = k "
        "sum of Q_k t_k); absent, the parabolic shear distribution is used.", default="parabolic",
        **_POSITIVE),
)

_CLASSICAL = Table("classical", "inline", "The six classical stiffnesses; the 9x9 stiffness is "
                   "diag(EA, EI2, EI3, GA2, GA3, GJ, 0, 0, 0).", keys=(
                       Key("EA", "number", "Axial stiffness.", unit="N", numeric=True, **_NONNEG),
                       Key("GA2", "number", "Shear stiffness along E2.", unit="N", numeric=True, **_NONNEG),
                       Key("GA3", "number", "Shear stiffness along E3.", unit="N", numeric=True, **_NONNEG),
                       Key("GJ", "number", "Torsional stiffness.", unit="N m^2", numeric=True, **_NONNEG),
                       Key("EI2", "number", "Bending stiffness about E2 (the kappa_2 entry).", unit="N m^2",
                           numeric=True, **_NONNEG),
                       Key("EI3", "number", "Bending stiffness about E3 (the kappa_3 entry).", unit="N m^2",
                           numeric=True, **_NONNEG)),
                   required=("EA", "GA2", "GA3", "GJ", "EI2", "EI3"))

BOX_WALLS = ("top", "right", "bottom", "left")
_WALLS = Table("walls", "inline", "Laminates of single walls of a box; walls not named take "
               "`laminate`.", keys=(
                   Key("top", "ref", "Laminate of the top wall (xi3 = +height/2).", ref="laminates"),
                   Key("right", "ref", "Laminate of the right wall (xi2 = +width/2).", ref="laminates"),
                   Key("bottom", "ref", "Laminate of the bottom wall (xi3 = -height/2).", ref="laminates"),
                   Key("left", "ref", "Laminate of the left wall (xi2 = -width/2).", ref="laminates")))

_ARC = Table("arc", "inline", "A circular arc from the beam's single start point.", keys=(
    Key("center", "array", "Centre of the arc.", unit="m", shape=(3,), numeric=True),
    Key("angle", "number", "Angle swept by the arc, right-handed about `axis`; nonzero.", unit="deg",
        numeric=True),
    Key("axis", "vector", "Axis of the arc's plane.", shape=(3,), default=[0.0, 0.0, 1.0], numeric=True)),
    required=("center", "angle"))

_ANGLE = Table("angle", "inline", "The prescribed rotation of a driven hinge.", keys=(
    Key("history", "history", "Angle of b relative to a about the axis against time, piecewise "
        "linear (radians).", unit="s, rad", shape=(None, 2), numeric=True),),
    required=("history",))

_HISTORY = Key("history", "history", "Load factor against time (dynamic) or against the load factor "
               "(static), piecewise linear; the applied load is factor x value.", shape=(None, 2),
               numeric=True, default="the factor equals the time (load factor)")

_STRENGTH = Table("strength", "inline", "Ply strengths for the failure criteria (compressive "
                   "strengths as positive magnitudes).", keys=(
                       Key("Xt", doc="Tensile strength along the fibres (1).", **_PA, **_POSITIVE),
                       Key("Xc", doc="Compressive strength along the fibres (1).", **_PA, **_POSITIVE),
                       Key("Yt", doc="Tensile strength across the fibres (2).", **_PA, **_POSITIVE),
                       Key("Yc", doc="Compressive strength across the fibres (2).", **_PA, **_POSITIVE),
                       Key("S", doc="In-plane shear strength (1-2).", **_PA, **_POSITIVE)),
                   required=_materials.STRENGTH_KEYS)
_MATERIAL_STRENGTH = Key("strength", "table", "Strengths of the material, needed by `[output] failure`.",
                         table=_STRENGTH)

# analysis
_STATIC = _static.StaticSettings
_DYNAMIC = _dynamic.DynamicSettings
DEFAULT_MODES = 6
#: More load or time steps than this draw a warning from ``beamjax check`` (about an hour of
#: solving for a small model at a few milliseconds per step).
STEP_WARNING = 1_000_000
_KIND_DOC = 'The analysis: "static" (load steps from 0 to 1), "dynamic" (generalized-alpha time ' \
            'integration) or "modal" (natural frequencies and mode shapes).'
_COMMON = (
    Key("tolerance", "number", "Newton target of the relative residual ||r|| / (||f_ext|| + "
        "||reactions|| + ||inertia||).", numeric=True,
        default=f"{_default(_STATIC, 'tolerance')!r} (static, modal), "
                f"{_default(_DYNAMIC, 'tolerance')!r} (dynamic)", hi=1.0, hi_open=True, **_POSITIVE),
    Key("max_iterations", "int", "Newton iterations of a step before the step is cut.", lo=1,
        default=f"{_default(_STATIC, 'max_iterations')} (static, modal), "
                f"{_default(_DYNAMIC, 'max_iterations')} (dynamic)"),
    Key("precision", "choice", 'Floating-point type of the numeric inputs ("float32" is accepted by '
        '`beamjax check` but refused by `solve`).', choices=("float64", "float32"), default="float64"),
    Key("quadrature", "choice", 'Integration of the element: one point ("reduced") or two points '
        '("full").', choices=("reduced", "full"), default="reduced"),
    Key("tangent", "choice", 'Element tangent stiffness: the closed form ("analytic") or forward-mode '
        'differentiation of the residual ("jacfwd").', choices=("analytic", "jacfwd"),
        default="analytic"),
)
_STEPS = Key("steps", "int", "Load steps from load factor 0 to 1 (static; the static state of a "
             f"modal analysis about it); more than {STEP_WARNING:,} steps draw a warning from "
             "`beamjax check`.", lo=1, default=_default(_STATIC, "steps"))
_MAX_CUTS = Key("max_cuts", "int", "Consecutive halvings of a failing load or time step before the "
                "run stops.", lo=0,
                default=f"{_default(_STATIC, 'max_cuts')} (static, modal), "
                        f"{_default(_DYNAMIC, 'max_cuts')} (dynamic)")
_CHUNK_DOC = ("{what} per compiled chunk: progress is reported, results are written and the restart "
              "state is kept after each chunk, and a stop (Ctrl-C, SIGTERM) takes effect between chunks.")
_LUMPED = Key("lumped_mass", "bool", "Lumped (true) or consistent (false) translational mass.",
              default=False)

# joints
_JOINT_A = Key("a", "node_or_ground", 'The first node ("ground": the ground).')
_JOINT_B = Key("b", "node_or_ground", 'The second node (not the same node as a; a and b not both '
               '"ground").')
_AXIS = Key("axis", "vector", "The joint axis in the global frame at t = 0 (of a universal joint: its "
            "axis on a).", shape=(3,), numeric=True,
            needs="a {kind} joint needs its axis, a 3-vector in the global frame at t = 0")
_AXIS2 = Key("axis2", "vector", "The universal joint's axis on b, perpendicular to `axis`.",
             shape=(3,), numeric=True,
             needs="a universal joint needs axis2, its axis on b, perpendicular to axis")
_JOINT_ANGLE = Key("angle", "table", "Drive the hinge: its angle against time.", table=_ANGLE,
                   needs="a driven_hinge needs angle = { history = [[t, radians], ...] }",
                   refused='only a "hinge" (or "driven_hinge") can be driven by an angle history; '
                           'this joint is a {kind_q}')

# ----------------------------------------------------------------------------------------------
# The tables
# ----------------------------------------------------------------------------------------------

TOP = Table("", "top", "Top-level keys.", keys=(
    Key("title", "string", "A title, shown by `beamjax check` and stored in results files."),
    Key("units", "choice", 'The unit system of the numbers: "SI" (m, kg, s, N, Pa, J; plot labels '
        'show these units); absent, any consistent set, and plot labels say "scene units".',
        choices=("SI",))))

SCHEMA = (
    Table("materials", "named", "Materials by name: orthotropic plies (\"lamina\") or isotropic "
          "materials.", tag="kind", tag_doc="Material model.", variants=(
              Variant("lamina", "An orthotropic ply, in its principal axes (1 along the fibres).", keys=(
                  Key("E1", doc="Young's modulus along the fibres.", **_MODULUS),
                  Key("E2", doc="Young's modulus across the fibres.", **_MODULUS),
                  Key("G12", doc="In-plane shear modulus.", **_MODULUS),
                  Key("nu12", "number", "Major Poisson ratio (|nu12| < sqrt(E1/E2)).", numeric=True),
                  Key("density", "number", "Mass density.", unit="kg/m^3", numeric=True, **_POSITIVE),
                  Key("G13", doc="Transverse shear modulus in the 1-3 plane.", default="G12",
                      **_MODULUS),
                  Key("G23", doc="Transverse shear modulus in the 2-3 plane.", default="G13",
                      **_MODULUS),
                  _MATERIAL_STRENGTH),
                  required=("E1", "E2", "G12", "nu12", "density")),
              Variant("isotropic", "An isotropic material (G = E / (2 (1 + nu))).", keys=(
                  Key("E", doc="Young's modulus.", **_MODULUS),
                  Key("nu", "number", "Poisson ratio.", numeric=True, lo=-1.0, lo_open=True, hi=0.5,
                      hi_open=True),
                  Key("density", "number", "Mass density.", unit="kg/m^3", numeric=True, **_POSITIVE),
                  _MATERIAL_STRENGTH),
                  required=("E", "nu", "density"))),
          example='[materials.eglass]\nkind = "lamina"\nE1 = 53.78e9\nE2 = 17.93e9\nG12 = 8.96e9\n'
                  'G23 = 3.45e9\nnu12 = 0.25\ndensity = 1968.9\n\n[materials.steel]\n'
                  'kind = "isotropic"\nE = 2.1e11\nnu = 0.3\ndensity = 7850.0'),
    Table("laminates", "named", "Laminates by name: a stack of plies, the first on the inner face "
          "(n = -e/2) of the wall. Give exactly one of `material` and `materials`.", keys=(
              Key("material", "ref", "The material of every ply.", ref="materials"),
              Key("materials", "refs", "The material of each ply (as many as `angles`).", ref="materials"),
              Key("angles", "array", "Ply angles, inner face first.", unit="deg", shape=(None,),
                  numeric=True),
              Key("thickness", "per_ply", "Ply thickness: one for all plies or one per ply (> 0).",
                  unit="m", shape="plies", numeric=True)),
          required=("angles", "thickness"),
          example='[laminates.skin]\nmaterial = "eglass"\nangles = [45, -45, -45, 45]\n'
                  'thickness = 0.025'),
    Table("sections", "named", "Cross-sections by name. The thin-walled shapes (box, tube, I, channel, "
          "polygon) are built from laminates on their midline; rectangle is a solid isotropic "
          "section; matrix gives the stiffness and inertia directly.", tag="shape",
          tag_doc="The kind of section.", variants=(
              Variant("box", "A closed rectangular box (one cell) of four walls.", keys=(
                  _WIDTH, _HEIGHT, _LAMINATE_ALL,
                  Key("walls", "table", "Laminates of single walls.", table=_WALLS)) + _THIN,
                  required=("width", "height")),
              Variant("tube", "A circular tube: four quarter-circle walls (exact), or a regular polygon "
                      "of flat walls (`n_sides`).", keys=(
                  Key("radius", doc="Midline radius.", **_LENGTH),
                  Key("laminate", "ref", "The laminate of the wall.", ref="laminates"),
                  Key("n_sides", "int", "Number of flat walls of an inscribed regular polygon instead of the "
                      "circle (its stiffnesses converge to the circle's like 1/n²).", lo=3, hi=10_000,
                      default="the circle")) + _THIN,
                  required=("radius", "laminate")),
              Variant("I", "An open I-section: two flanges of `width` and a web of `height`.", keys=(
                  _WIDTH, _HEIGHT, _LAMINATE_ALL,
                  Key("flange", "ref", "Laminate of both flanges.", ref="laminates"),
                  Key("web", "ref", "Laminate of the web.", ref="laminates")) + _THIN,
                  required=("width", "height")),
              Variant("channel", "An open channel (C) section: two flanges of `width` and a web of "
                      "`height`.", keys=(
                  _WIDTH, _HEIGHT, _LAMINATE_ALL,
                  Key("flange", "ref", "Laminate of both flanges.", ref="laminates"),
                  Key("web", "ref", "Laminate of the web.", ref="laminates")) + _THIN,
                  required=("width", "height")),
              Variant("polygon", "Walls between consecutive midline points, flat or circular arcs.", keys=(
                  Key("points", "array", "Midline points [xi2, xi3] of the walls.", unit="m",
                      shape=(None, 2), numeric=True),
                  Key("laminates", "ref_or_refs", "One laminate for all walls or one per wall.",
                      ref="laminates"),
                  Key("closed", "bool", "The last point connects to the first (a repeated closing "
                      "point is dropped).", default=False),
                  Key("sweeps", "array", "Per wall, the angle by which its tangent turns clockwise (E1 "
                      "toward the viewer) from its first point to its second: 0 a flat wall, else a "
                      "circular arc through both (positive bulges outward on a clockwise cell; |sweep| "
                      "< 360).", unit="deg", shape=(None,), numeric=True, default="all flat")) + _THIN,
                  required=("points", "laminates")),
              Variant("rectangle", "A solid isotropic rectangle.", keys=(
                  _WIDTH, _HEIGHT,
                  Key("material", "ref", "An isotropic material.", ref="materials"),
                  Key("solid_torsion", "choice", 'Torsional stiffness: G I_p of the unwarped section '
                      '("polar") or G J of St-Venant torsion ("saint_venant").',
                      choices=_sections.SOLID_TORSION_OPTIONS, default="polar")),
                  required=("width", "height", "material")),
              Variant("matrix", "Stiffness and inertia given directly; exactly one of `stiffness` and "
                      "`classical`.", keys=(
                  Key("stiffness", "array", "The 9x9 section stiffness in the strain order of the "
                      "formulation; symmetric.", shape=(9, 9), numeric=True),
                  Key("classical", "table", "Classical stiffnesses instead of `stiffness`.",
                      table=_CLASSICAL),
                  Key("mass", "number", "Mass per unit length.", unit="kg/m", default=0.0, numeric=True,
                      **_NONNEG),
                  Key("inertia", "array", "Section inertia J per unit length.", unit="kg m",
                      shape=(3, 3), default="zeros", numeric=True)))),
          example='[sections.box]\nshape = "box"\nwidth = 1.0\nheight = 1.0\nlaminate = "skin"\n'
                  'torsion = "flow"\n\n[sections.given]\nshape = "matrix"\n'
                  'classical = { EA = 1e9, GA2 = 4e8, GA3 = 4e8, GJ = 2e8, EI2 = 3e8, EI3 = 3e8 }\n'
                  'mass = 10.0'),
    Table("beams", "list", "Beams: a polyline through `points` (or an arc), meshed with `elements` "
          "two-node elements spread over the segments by length. A scene needs at least one.", keys=(
              Key("name", "string", 'Unique name, non-empty, without ":" and not "ground".'),
              Key("points", "array", "Polyline points, start first; with `arc`, only the start point.",
                  unit="m", shape=(None, 3), numeric=True),
              Key("elements", "int", "Number of elements of the beam (at least one per segment).", lo=1),
              Key("section", "ref", "The cross-section.", ref="sections"),
              Key("arc", "table", "Make the beam a circular arc.", table=_ARC),
              Key("e2", "vector", "Direction of the section axis E2 at the start (not along the beam).",
                  shape=(3,), default="parallel transport of a default normal", numeric=True)),
          required=("name", "points", "elements", "section"),
          example='[[beams]]\nname = "upper"\npoints = [[0, 0, 0], [10, 0, 0]]\nelements = 16\n'
                  'section = "box"\ne2 = [0, 1, 0]\n\n[[beams]]\nname = "bend"\npoints = [[10, 0, 0]]\n'
                  'arc = { center = [10, 5, 0], angle = 45 }\nelements = 8\nsection = "box"'),
    Table("supports", "list", "Rigid supports of single nodes to the ground.", keys=(
        Key("at", "node", "The supported node."),
        Key("fix", "dofs", "The fixed degrees of freedom.", choices=_model.DOF_NAMES, unique=True),
        Key("values", "array", "Prescribed values of the fixed dofs (in the order of `fix`), applied "
            "as load factor x value.", shape="fixed dofs", default="zeros", numeric=True)),
        required=("at", "fix"),
        example='[[supports]]\nat = "upper:start"\nfix = "all"\n\n[[supports]]\nat = "bend:-1"\n'
                'fix = ["ux", "uy", "uz"]\nvalues = [0.0, 0.0, 0.01]'),
    Table("joints", "list", "Joints between two nodes, or a node and the ground, enforced by an "
          "augmented Lagrangian. With b = \"ground\" the joint is stored with the node as b (a "
          "universal joint's axes and a driven hinge's angle change with it, so it means the same).",
          tag="kind", tag_doc="The kind of joint.",
          refuse="a {kind} joint has no {key}; `{key}` is for {kinds}",
          variants=tuple(Variant(kind, doc, keys=(_JOINT_A, _JOINT_B) + extra, required=("a", "b") + req)
                         for kind, doc, extra, req in (
              ("hinge", "Relative rotation only about the axis; with `angle` a driven hinge.",
               (_AXIS, _JOINT_ANGLE), ("axis",)),
              ("spherical", "Positions coincide (or keep their reference offset); rotations free.",
               (), ()),
              ("weld", "Positions and rotations tied.", (), ()),
              ("prismatic", "Sliding along the axis (fixed in a); no relative rotation.", (_AXIS,),
               ("axis",)),
              ("universal", "Rotation about `axis` (on a) and `axis2` (on b) only.", (_AXIS, _AXIS2),
               ("axis", "axis2")),
              ("driven_hinge", "A hinge whose angle follows `angle.history`.", (_AXIS, _JOINT_ANGLE),
               ("axis", "angle")))),
          example='[[joints]]\nkind = "hinge"\na = "ground"\nb = "upper:start"\naxis = [0, 1, 0]\n\n'
                  '[[joints]]\nkind = "hinge"\na = "upper:end"\nb = "lower:start"\naxis = [0, 1, 0]\n'
                  'angle = { history = [[0.0, 0.0], [1.0, 0.5]] }'),
    Table("masses", "list", "Rigid bodies at nodes: they enter the mass matrix, the kinetic energy and "
          "gravity.", keys=(
              Key("at", "node", "The node of the body."),
              Key("mass", "number", "Mass.", unit="kg", numeric=True, **_NONNEG),
              Key("inertia", "array", "Inertia tensor about the node in the global frame at t = 0; "
                  "symmetric positive semi-definite.", unit="kg m^2", shape=(3, 3),
                  default="zeros (a point mass)", numeric=True)),
          required=("at", "mass"),
          example='[[masses]]\nat = "upper:end"\nmass = 5.0\ninertia = [[1, 0, 0], [0, 2, 0], [0, 0, 3]]'),
    Table("loads", "list", "Loads, scaled by the load factor (static) or by `history`.", tag="kind",
          tag_doc="The kind of load.", variants=(
              Variant("force", "A force at a node.", keys=(
                  Key("at", "node", "The loaded node."),
                  Key("value", "array", "The force.", unit="N", shape=(3,), numeric=True),
                  Key("follower", "bool", "The force turns with the node (true) or keeps its global "
                      "direction (false).", default=False),
                  _HISTORY), required=("at", "value")),
              Variant("moment", "A moment at a node.", keys=(
                  Key("at", "node", "The loaded node."),
                  Key("value", "array", "The moment.", unit="N m", shape=(3,), numeric=True),
                  Key("follower", "bool", "The moment turns with the node (true) or keeps its global "
                      "direction (false).", default=False),
                  _HISTORY), required=("at", "value")),
              Variant("distributed_force", "A dead force per unit length along a whole beam.", keys=(
                  Key("beam", "ref", "The loaded beam.", ref="beams"),
                  Key("value", "array", "The force per unit length.", unit="N/m", shape=(3,),
                      numeric=True),
                  Key("follower", "bool", "Must be false: a distributed force is a dead load.",
                      default=False),
                  _HISTORY), required=("beam", "value"))),
          example='[[loads]]\nkind = "force"\nat = "upper:end"\nvalue = [0, 0, -1000.0]\n'
                  'history = [[0.0, 0.0], [1.0, 1.0]]\n\n[[loads]]\nkind = "distributed_force"\n'
                  'beam = "upper"\nvalue = [0, 0, -5.0]'),
    Table("gravity", "single", "Gravity on the beams and the point masses; absent, no gravity.", keys=(
        Key("g", "array", "Acceleration of gravity.", unit="m/s^2", shape=(3,), numeric=True),),
        required=("g",), example="[gravity]\ng = [0, 0, -9.81]"),
    Table("analysis", "single", "The analysis and its solver options; absent, a static analysis with "
          "the solver's defaults.", tag="kind", tag_doc=_KIND_DOC, tag_default="static", variants=(
              Variant("static", "Load steps from load factor 0 to 1.", keys=_COMMON + (
                  _STEPS, _MAX_CUTS, Key("chunk", "int", _CHUNK_DOC.format(what="Load steps"), lo=1,
                                         default=_default(_STATIC, "chunk")))),
              Variant("dynamic", "Time integration from rest at t = 0 to t_end in round(t_end / dt) "
                      "steps of dt.", keys=_COMMON + (
                  Key("t_end", "number", "End time; structure (it fixes the number of steps).", unit="s",
                      needs="a dynamic analysis needs t_end and dt", **_POSITIVE),
                  Key("dt", "number", "Time step (dt <= t_end); more than "
                      f"{STEP_WARNING:,} steps round(t_end / dt) draw a warning from `beamjax check`.",
                      unit="s", numeric=True,
                      needs="a dynamic analysis needs t_end and dt", **_POSITIVE),
                  Key("rho_inf", "number", "Spectral radius at infinite frequency of generalized-alpha "
                      "(numerical damping of the highest frequencies).", numeric=True,
                      default=_default(_DYNAMIC, "rho_inf"), lo=0.0, hi=1.0),
                  Key("iteration_matrix", "choice", 'Newton iteration matrix: complete ("full") or '
                      'without C_t, K_lambda and the inertia part of K_t ("paper"); the converged '
                      'steps are the same.', choices=_dynamic.ITERATION_MATRICES,
                      default=_default(_DYNAMIC, "iteration_matrix")),
                  Key("newton", "choice", 'Newton method: a factored iteration matrix kept while it '
                      'converges ("modified") or factored at every iteration ("full").',
                      choices=_newton.NEWTON_METHODS, default=_default(_DYNAMIC, "newton")),
                  _LUMPED, _MAX_CUTS, Key("chunk", "int", _CHUNK_DOC.format(what="Stored time steps"),
                                          lo=1, default=_default(_DYNAMIC, "chunk"))),
                  required=("t_end", "dt")),
              Variant("modal", "Natural frequencies and mass-normalised mode shapes.", keys=_COMMON + (
                  Key("modes", "int", "Number of modes, at most the free degrees of freedom (6 per "
                      "node, less the supported ones and the joints' constraints); rigid-body modes "
                      "count, at 0 Hz.", lo=1, default=DEFAULT_MODES),
                  Key("about", "choice", 'Modes about the reference state at load factor 0 '
                      '("undeformed") or about the static equilibrium at load factor 1 ("static").',
                      choices=("undeformed", "static"), default="undeformed"),
                  _STEPS, _MAX_CUTS, _LUMPED))),
          example='[analysis]\nkind = "dynamic"\nt_end = 2.0\ndt = 2.0e-3\nrho_inf = 0.9'),
    Table("output", "single", "What is stored.", keys=(
        Key("every", "int", "Store every n-th step (and the last one); in a dynamic analysis n must "
            "divide the number of time steps.", lo=1, default=1),
        Key("beams", "refs", "The beams whose states are stored.", ref="beams", default="all",
            unique=True),
        Key("failure", "choices", "Failure criteria evaluated in every ply of every element of the "
            "stored beams (static and dynamic analyses; their materials need `strength`): "
            "beams/<name>/failure/<criterion> (T, elements), the largest index over the section, "
            "with <criterion>_wall and <criterion>_ply locating it.", choices=_recovery.FAILURE_CRITERIA,
            default=[], unique=True)),
        example='[output]\nevery = 2\nbeams = ["upper"]\nfailure = ["tsai_wu"]'),
)


def table(name: str) -> Table:
    """The table of ``SCHEMA`` named ``name``."""
    return next(t for t in SCHEMA if t.name == name)


def _path_of(t: Table) -> str:
    return {"named": f"{t.name}.<name>", "list": f"{t.name}.<i>", "single": t.name}[t.form]


def numeric_paths() -> tuple:
    """Patterns of every key path that ``Scene.set`` accepts (``<name>``: an entry's name, ``<i>``:
    the 0-based index of a list entry), in schema order."""
    out = []

    def walk(prefix, keys):
        for k in keys:
            if k.type == "table":
                walk(f"{prefix}.{k.name}", k.table.keys)
            elif k.numeric and f"{prefix}.{k.name}" not in out:
                out.append(f"{prefix}.{k.name}")

    for t in SCHEMA:
        walk(_path_of(t), t.keys + tuple(k for v in t.variants for k in v.keys))
    return tuple(out)


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _value_text(v) -> str:
    if isinstance(v, bool):
        return "`true`" if v else "`false`"
    if isinstance(v, (int, float, list)):
        return f"`{json.dumps(v)}`"
    return str(v)


def _valid_text(k: Key) -> str:
    if k.type in ("choice", "dofs", "choices"):
        return " | ".join(f'`"{c}"`' for c in k.choices)
    if k.type in ("ref", "refs", "ref_or_refs"):
        return f"names of `[{k.ref}.<name>]`" if k.ref != "beams" else "names of `[[beams]]`"
    if k.type in ("node", "node_or_ground"):
        return '`"<beam>:start"`, `"<beam>:end"`, `"<beam>:<index>"`' + (
            ', `"ground"`' if k.type == "node_or_ground" else "")
    if k.lo is not None:
        if k.hi is not None:
            return f"{k.lo:g} {'<' if k.lo_open else '≤'} x {'<' if k.hi_open else '≤'} {k.hi:g}"
        return f"{'>' if k.lo_open else '≥'} {k.lo:g}"
    return ""


def _shape_text(k: Key) -> str:
    if k.type == "per_ply" or isinstance(k.shape, str):
        return f"() or (n {k.shape},)" if k.type == "per_ply" else f"(n {k.shape},)"
    if k.type in ("number", "array", "vector", "history"):
        return "(" + ", ".join("n" if n is None else str(n) for n in k.shape) + (",)" if len(k.shape) == 1
                                                                                 else ")")
    return ""


def _key_rows(keys, required, prefix="") -> list:
    rows = []
    for k in keys:
        if k.type == "table":
            rows.append(f"| `{prefix}{k.name}` | inline table | | | "
                        f"{'required' if k.name in required else 'absent'} | see below | | {_cell(k.doc)} |")
            rows += _key_rows(k.table.keys, k.table.required, f"{prefix}{k.name}.")
            continue
        if k.name in required:
            default = "required"
        elif k.default is None:
            default = "absent"
        else:
            default = f'`"{k.default}"`' if k.type == "choice" else _value_text(k.default)
        rows.append(f"| `{prefix}{k.name}` | {TYPES[k.type]} | {_shape_text(k)} | {k.unit} | "
                    f"{_cell(default)} | {_cell(_valid_text(k))} | "
                    f"{'numeric' if k.numeric else 'structure'} | {_cell(k.doc)} |")
    return rows


_HEAD = ["| key | type | shape | unit | default | valid values | input | meaning |",
         "|---|---|---|---|---|---|---|---|"]

_INTRO = """\
# Scene reference

<!-- Generated from beamjax/scene/schema.py by `python -m beamjax.scene > docs/scenes.md`;
     tests/unit/test_scene_schema.py fails when this file differs from the generated text. -->

A *scene* describes one problem: materials, laminates, cross-sections, beams, supports, joints,
point masses, loads, gravity, one analysis and what to store. It is a TOML file (or the same
structure as a Python dict) read by `beamjax.load_scene`, which checks every value before anything
is compiled; an invalid scene raises `SceneError` with a message that starts with the key path of
the offending value and names the valid values (`beamjax check SCENE.toml` prints it).

* **Units**: any consistent set (SI in the examples and below). Ply angles and arc angles are in
  degrees; a driven hinge's angle history is in radians.
* **Input**: a *numeric* key is a differentiable input: its value is a JAX array in `Scene.params`,
  `scene.set("laminates.skin.angles", x)` replaces it (x may be a JAX tracer, so `jax.grad` and
  `jax.vmap` flow through) and scenes that differ only in numeric inputs share one compiled
  program. A *structure* key (names, choices, counts, flags) is static; changing it means a new
  scene.
* **Defaults**: "required" keys must be given; "absent" means the key has no default and is left
  out (e.g. no `e2` for a beam); otherwise the value used when the key is not given.
* **Node references** (`at`, `a`, `b`): `"<beam>:start"`, `"<beam>:end"` or `"<beam>:<index>"`,
  where a beam with n nodes (`elements + 1`) has indices 0..n−1 from its start, or −n..−1 from its
  end (`"upper:-1"` is `"upper:end"`).
* **Names**: `[materials.<name>]`, `[laminates.<name>]` and `[sections.<name>]` are tables of
  named entries; `[[beams]]`, `[[supports]]`, `[[joints]]`, `[[masses]]` and `[[loads]]` are lists
  whose entries are addressed by their 0-based index (`loads.0.value`).
* `scene.to_toml()` writes a scene back (with its current numeric values); loading the text gives
  the same scene.
""" + f"""\
* **Size**: `load_scene` (so `beamjax check` and `beamjax run`, before anything is built or
  compiled) also refuses what cannot run: `[analysis] modes` above the free degrees of freedom (6
  per node, less the supported dofs and the joints' constraints), a count above {MAX_INT}, and a
  model whose estimated memory exceeds what the machine has available (`MemAvailable` of
  /proc/meminfo). The estimate (`Scene.size()`; its formula in `beamjax.scene.checks.model_size`)
  adds the stored results, the states the solver keeps, the banded matrices and the modal subspace;
  the message gives each term with the keys that set it. `beamjax check` warns (on stderr, exit
  status 0) about more than {STEP_WARNING:,} load or time steps and about an estimate above half of
  the available memory.
"""


def _table_section(t: Table) -> list:
    header = {"named": f"[{t.name}.<name>]", "list": f"[[{t.name}]]", "single": f"[{t.name}]"}[t.form]
    out = ["", f"## `{header}`", "", t.doc]
    if t.example:
        out += ["", "```toml", t.example, "```"]
    if not t.variants:
        out += [""] + _HEAD + _key_rows(t.keys, t.required)
        return out
    tag = t.tag_key()
    default = f', default `"{t.tag_default}"`' if t.tag_default else ", required"
    out += ["", f"`{t.tag}` (structure{default}): {t.tag_doc} One of "
            + ", ".join(f'`"{v.name}"`' for v in t.variants) + "; the other keys depend on it."]
    for v in t.variants:
        out += ["", f"### `{tag.name} = \"{v.name}\"`", "", v.doc, ""] + _HEAD + _key_rows(v.keys, v.required)
    return out


def markdown() -> str:
    """The scene reference (``docs/scenes.md``): every table and key of :data:`SCHEMA`."""
    out = [_INTRO.rstrip("\n"), "", "## Top level", "", "Keys outside any table.", ""]
    out += _HEAD + _key_rows(TOP.keys, TOP.required)
    out += ["", "A table absent from a scene is empty: no entries, no gravity, a static analysis with "
            "the solver's defaults, every step of every beam stored."]
    for t in SCHEMA:
        out += _table_section(t)
    out += ["", "## Types", "", "| type | value |", "|---|---|"]
    out += [f"| {TYPES[t]} | {_cell(_TYPE_EXAMPLES[t])} |" for t in TYPES]
    out += ["", "## Numeric inputs", "",
            "Every key path accepted by `Scene.set` and `Scene.get` (and `beamjax sweep --set`, "
            "`beamjax optimize --vary`); `scene.numeric_paths()` lists those of one scene.", ""]
    out += [f"* `{p}`" for p in numeric_paths()]
    return "\n".join(out) + "\n"


_TYPE_EXAMPLES = {
    "string": '`"upper"`',
    "choice": '`"flow"`',
    "bool": "`true`, `false`",
    "int": "`16`",
    "number": "`1.0`, `53.78e9`",
    "array": "`[45, -45, -45, 45]`, `[[0, 0, 0], [10, 0, 0]]`",
    "vector": "`[0, 1, 0]`",
    "history": "`[[0.0, 0.0], [1.0, 1.0]]`",
    "per_ply": "`0.025`, `[0.01, 0.02, 0.01]`",
    "ref": '`"skin"`',
    "refs": '`["eglass", "steel", "eglass"]`',
    "ref_or_refs": '`"skin"`, `["skin", "core", "skin"]`',
    "node": '`"upper:end"`, `"upper:3"`, `"upper:-1"`',
    "node_or_ground": '`"ground"`, `"upper:start"`',
    "dofs": '`"all"`, `["ux", "uy", "uz"]`',
    "choices": '`["tsai_wu", "max_stress"]`',
    "table": "`{ center = [10, 5, 0], angle = 45 }`",
}
