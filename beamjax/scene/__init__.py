"""Scenes: the declarative description of one problem.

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

Every table and key is declared once, in :data:`beamjax.scene.schema.SCHEMA`: the parser
(:mod:`~beamjax.scene.parse`, with the value checks of :mod:`~beamjax.scene.checks`), the TOML
writer (:mod:`~beamjax.scene.toml`), the numeric paths and the reference ``docs/scenes.md``
(``python -m beamjax.scene``) come from it. The builders are in :mod:`~beamjax.scene.build`.

Angles in scene files are in degrees (ply angles, arc angles); joint angle histories are in radians.
"""

from . import schema
from .build import Scene, load_scene
from .checks import FrozenDict, SceneError, time_steps
from .schema import SCHEMA, markdown, table

__all__ = ["SceneError", "Scene", "FrozenDict", "load_scene", "time_steps", "SCHEMA", "markdown"]

# The vocabulary, from the schema
TOP_KEYS = tuple(k.name for k in schema.TOP.keys) + tuple(t.name for t in SCHEMA)
ANALYSIS_KINDS = table("analysis").choices
JOINT_KINDS = table("joints").choices
LOAD_KINDS = table("loads").choices
SECTION_SHAPES = table("sections").choices
MATERIAL_KINDS = table("materials").choices
DEFAULT_MODES = schema.DEFAULT_MODES
