"""The :class:`Scene` (an equinox Module of numeric params and static structure), the objects built
from it (materials, laminates, sections, beams, the model, solver settings) and :func:`load_scene`.
"""

from __future__ import annotations

from typing import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import inertia as _inertia
from .. import laminate as _laminate
from .. import materials as _materials
from .. import model as _model
from .. import sections as _sections
from ..solvers import dynamic as _dynamic
from ..solvers import static as _static
from .._util import concrete_value, is_concrete
from . import parse as _parse
from . import toml as _toml
from .checks import (FrozenDict, SceneError, check_size, check_time_step, choice, memory_text, model_size,
                     quote, resolve_node)
from .schema import DEFAULT_MODES, table

__all__ = ["Scene", "load_scene"]

_DOF_NAMES = _model.DOF_NAMES
_DEFAULT_RHO_INF = _dynamic.DynamicSettings.__dataclass_fields__["rho_inf"].default
_THIN_OPTIONS = tuple(k.name for k in table("sections").variant("box").keys
                      if k.name in ("torsion", "hoop", "shear", "shear_correction"))


def _join(path: str, key) -> str:
    return f"{path}.{key}" if path else str(key)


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
        params: numeric inputs (a dict of dicts of JAX arrays, addressed by key paths; see
            :mod:`beamjax.scene`). Differentiable leaves.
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
    def output_failure(self) -> tuple[str, ...]:
        """``[output] failure``: the failure criteria stored for the output beams (may be empty)."""
        return self.structure["output"].get("failure", ())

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
        shape = np.shape(value)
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
        return self._beams(self.sections())

    def _beams(self, secs: dict) -> tuple:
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
            dofs = range(6) if s["fix"] == "all" else [_DOF_NAMES.index(d) for d in s["fix"]]
            out.append(_model.Support(at=resolve_node(s["at"], nodes), dofs=tuple(dofs),
                                      values=self.params["supports"][str(i)].get("values")))
        return tuple(out)

    def loads(self) -> tuple:
        nodes = self.beam_nodes
        out = []
        for i, s in enumerate(self.structure["loads"]):
            p = self.params["loads"][str(i)]
            at = resolve_node(s["at"], nodes) if "at" in s else None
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
            out.append(_model.JointSpec(kind, b=resolve_node(b, nodes),
                                        a=None if a == "ground" else resolve_node(a, nodes),
                                        axis=axis, axis2=axis2, angle_history=history))
        return tuple(out)

    def point_masses(self) -> tuple:
        """The ``[[masses]]`` as :class:`~beamjax.inertia.PointMass` (inertia in the global frame)."""
        nodes = self.beam_nodes
        return tuple(_inertia.PointMass(at=resolve_node(s["at"], nodes),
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
        if a.get("kind", "static") == "static" and "chunk" in a:
            kw["chunk"] = a["chunk"]
        return _static.StaticSettings(**kw)

    def dynamic_settings(self, chunk: int | None = None):
        """:class:`~beamjax.solvers.dynamic.DynamicSettings` of a dynamic scene.

        ``t_end``, ``max_iterations``, ``max_cuts``, ``iteration_matrix``, ``newton``, ``tolerance`` and
        ``[output] every`` are static; ``dt`` and ``rho_inf`` are JAX arrays (``Scene.set`` may
        change them without recompiling). Unset keys keep the solver's defaults (ρ∞ = 0.9).
        ``chunk``: stored steps per compiled chunk (default: ``[analysis] chunk``, else the
        solver's).
        """
        if self.analysis_kind != "dynamic":
            raise SceneError(f'analysis.kind: dynamic_settings() needs kind = "dynamic", this scene '
                             f'is {quote(self.analysis_kind)}')
        a, p = self.structure["analysis"], self.params["analysis"]
        dt = p["dt"]
        if not isinstance(dt, jax.core.Tracer):
            check_time_step(a["t_end"], float(dt), self.output_every)
        kw = {k: a[k] for k in ("max_iterations", "max_cuts", "iteration_matrix", "newton") if k in a}
        if "tolerance" in p:
            kw["tolerance"] = float(p["tolerance"])
        if chunk is not None or "chunk" in a:
            kw["chunk"] = chunk if chunk is not None else a["chunk"]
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

    def size(self):
        """:class:`~beamjax.scene.checks.Size`: nodes, unknowns, half-bandwidth, free degrees of
        freedom, steps and the memory estimate of the solve (bytes; the formula is in
        :func:`~beamjax.scene.checks.model_size`)."""
        return model_size(self.structure, self.params)

    def warnings(self, available: int | None = None) -> list[str]:
        """What ``beamjax check`` warns about (each line starts with its key path): more load or
        time steps than :data:`~beamjax.scene.schema.STEP_WARNING`, an estimated memory above
        :data:`~beamjax.scene.checks.MEMORY_WARNING` of ``available`` (bytes; default: this
        machine's), walls too thick for thin-walled theory (e/b above
        :data:`~beamjax.sections.THIN_WALL_LIMIT`), a time step longer than
        1/:data:`~beamjax.model.STEPS_PER_PERIOD` of a beam's first bending period
        (:func:`~beamjax.model.bending_period`). What cannot run was refused by
        :func:`load_scene` already."""
        out = list(check_size(self.structure, self.params, available)[1])
        sections = self.sections()
        if self.analysis_kind == "dynamic" and is_concrete(self.params["analysis"]["dt"]):
            dt = float(self.params["analysis"]["dt"])
            for beam in self._beams(sections):
                X = concrete_value(beam.X)
                if X is None:
                    continue
                length = float(np.sum(np.linalg.norm(np.diff(X, axis=0), axis=-1)))
                period = _model.bending_period(beam.section, length)
                if dt > period / _model.STEPS_PER_PERIOD:
                    out.append(f"analysis.dt: {dt:.4g} s is more than 1/{_model.STEPS_PER_PERIOD} of "
                               f"the period of beam {beam.name}'s first bending mode (about "
                               f"{period:.4g} s, as a cantilever of its length); generalized-α then "
                               f"resolves its flexible motion poorly (a period error of about "
                               f"(ωh)²/12 = {(2 * np.pi * dt / period) ** 2 / 12:.0%} and numerical "
                               f"damping of that mode): a dt of {period / 20:.3g} s or less follows it")
        for name, section in sections.items():
            ratio = _sections.thickness_ratio(section)
            if ratio is not None and ratio[0] > _sections.THIN_WALL_LIMIT:
                r, e, b = ratio
                out.append(f"sections.{name}: walls {e:.4g} thick on a midline {b:.4g} across (e/b = "
                           f"{r:.3g}) are beyond thin-walled theory (e/b <= {_sections.THIN_WALL_LIMIT}): "
                           f"its stiffnesses are then off by more than about 2 % (the bending "
                           f"stiffness of a square box by {1 - (1 + r * r / 4) / (1 + r * r):.1%})")
        return out

    # -- text ------------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """The scene as a TOML-shaped dict of Python values (numbers from the current params);
        ``load_scene(scene.to_dict())`` rebuilds an equal scene."""
        return _toml.scene_dict(self.structure, self.params)

    def to_toml(self) -> str:
        """The scene as TOML text (current numeric values); ``load_scene`` of it gives an equal
        scene. Written into results files and used to save optimised scenes."""
        return _toml.dumps(self.to_dict())

    def describe(self) -> str:
        """A few lines saying what the scene holds (used by ``beamjax check``)."""
        st = self.structure
        beams = ", ".join(f"{b['name']} ({b['elements']} elements, section {b['section']})"
                          for b in st["beams"])
        a = {**dict(st["analysis"].items()),
             **{k: _toml.to_python(v) for k, v in self.params["analysis"].items()}}
        a = {k.name: a[k.name] for k in table("analysis").keys_of(a["kind"]) if k.name in a}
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
        size = self.size()
        lines.append(f"  size: {size.nodes} nodes, {size.dofs} unknowns (half-bandwidth "
                     f"{size.half_bandwidth}), {size.free_dofs} free degrees of freedom; estimated "
                     f"memory {memory_text(size.total)}")
        return "\n".join(lines)


def _material(s: FrozenDict, p: dict):
    cls = _materials.Lamina if s["kind"] == "lamina" else _materials.Isotropic
    p = dict(p)
    if "strength" in p:
        p["strength"] = _materials.Strength(**p["strength"])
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
        return _sections.polygon(p["points"], laminates, s.get("closed", False), sweeps=p.get("sweeps"), **kw)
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
    for group, build in (("materials", lambda n: _material(st["materials"][n], pa["materials"][n])),
                         ("laminates", lambda n: _laminate_of(st["laminates"][n],
                                                              pa["laminates"][n], mats)),
                         ("sections", lambda n: _build_section(st["sections"][n],
                                                               pa["sections"][n], mats, lams))):
        built = {"materials": mats, "laminates": lams, "sections": {}}[group]
        for name in st[group]:
            try:
                built[name] = build(name)
            except SceneError:
                raise
            except ValueError as e:
                raise SceneError(f"{group}.{name}: {e}") from None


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
    data = _parse.read(source)
    precision = "float64"
    ana = data.get("analysis")
    if isinstance(ana, Mapping) and "precision" in ana:
        key = table("analysis").variant("static").key("precision")
        precision = choice("analysis.precision", ana["precision"], key.choices)
    dtype = jnp.float32 if precision == "float32" else jnp.float64
    params, struct = _parse.parse(data)
    params = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=dtype), params)
    scene = Scene(params=params, structure=FrozenDict.of(struct))
    _check_objects(scene)
    return scene
