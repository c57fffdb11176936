"""Scenes: parsing, validation (key paths in every message), round trips, Scene.set and its
derivatives. No solves here (fast)."""

import tomllib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import shared

from beamjax.scene import FrozenDict, SceneError, load_scene

# Every table and option of docs/scenes.md once.
FULL_TOML = """
title = "every feature"

[materials.eglass]
kind = "lamina"
E1 = 53.78e9
E2 = 17.93e9
G12 = 8.96e9
G13 = 8.96e9
G23 = 3.45e9
nu12 = 0.25
density = 1968.9

[materials.steel]
kind = "isotropic"
E = 2.1e11
nu = 0.3
density = 7850.0

[laminates.skin]
material = "eglass"
angles = [45, -45, -45, 45]
thickness = 0.025

[laminates.mixed]
materials = ["eglass", "steel", "eglass"]
angles = [0, 90, 0]
thickness = [0.01, 0.02, 0.01]

[sections.box]
shape = "box"
width = 1.0
height = 1.0
laminate = "skin"
torsion = "flow"

[sections.cas]
shape = "box"
width = 1.0
height = 0.5
walls = { top = "skin", right = "mixed", bottom = "skin", left = "mixed" }
torsion = "warping"
hoop = "Nss_Mss"

[sections.pipe]
shape = "tube"
radius = 0.3
laminate = "skin"
n_sides = 16

[sections.ibeam]
shape = "I"
width = 0.4
height = 0.6
flange = "skin"
web = "mixed"

[sections.cee]
shape = "channel"
width = 0.3
height = 0.6
laminate = "mixed"

[sections.tri]
shape = "polygon"
points = [[0.0, 0.5], [0.5, -0.3], [-0.5, -0.3]]
laminates = ["skin", "mixed", "skin"]
closed = true
torsion = "paper"

[sections.bar]
shape = "rectangle"
width = 0.01
height = 0.02
material = "steel"
solid_torsion = "saint_venant"

[sections.given]
shape = "matrix"
classical = { EA = 1e9, GA2 = 4e8, GA3 = 4e8, GJ = 2e8, EI2 = 3e8, EI3 = 3e8 }
mass = 10.0
inertia = [[2.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]

[[beams]]
name = "upper"
points = [[0, 0, 0], [4, 0, 0], [4, 3, 0]]
elements = 14
section = "box"
e2 = [0, 0, 1]

[[beams]]
name = "bend"
points = [[10, 0, 0]]
arc = { center = [10, 5, 0], angle = 45, axis = [0, 0, 1] }
elements = 8
section = "given"

[[supports]]
at = "upper:start"
fix = "all"

[[supports]]
at = "bend:0"
fix = ["ux", "uy", "uz"]
values = [0.0, 0.0, 0.01]

[[joints]]
kind = "hinge"
a = "ground"
b = "bend:start"
axis = [0, 0, 1]
angle = { history = [[0, 0], [1, 0.5]] }

[[joints]]
kind = "universal"
a = "upper:end"
b = "ground"
axis = [1, 0, 0]
axis2 = [0, 1, 0]

[[masses]]
at = "upper:end"
mass = 5.0
inertia = [[1.0, 0, 0], [0, 2.0, 0], [0, 0, 3.0]]

[[loads]]
kind = "force"
at = "upper:end"
value = [0, 0, -1000.0]
follower = true
history = [[0.0, 0.0], [1.0, 1.0]]

[[loads]]
kind = "moment"
at = "bend:-1"
value = [0, 10.0, 0]

[[loads]]
kind = "distributed_force"
beam = "upper"
value = [0, 0, -5.0]

[gravity]
g = [0, 0, -9.81]

[analysis]
kind = "static"
steps = 4
tolerance = 1e-9
max_iterations = 30
max_cuts = 3
precision = "float64"
quadrature = "full"
tangent = "jacfwd"

[output]
every = 2
beams = ["upper"]
"""

EXAMPLE = shared.EXAMPLES / "paper_box.toml"


def full_dict():
    return tomllib.loads(FULL_TOML)


def without_joints():
    d = full_dict()
    del d["joints"]
    return d


def cheap(d):
    """All beams on the given-matrix section (for tests about nodes and references, not sections)."""
    for b in d["beams"]:
        b["section"] = "given"
    return d


leaves_by_path = shared.scene_leaves
assert_scenes_equal = shared.assert_scenes_equal


# ----------------------------------------------------------------------------------------------
# Parsing and round trips
# ----------------------------------------------------------------------------------------------


def test_dict_and_file_give_the_same_scene(tmp_path):
    path = tmp_path / "full.toml"
    path.write_text(FULL_TOML)
    assert_scenes_equal(load_scene(full_dict()), load_scene(path))
    assert_scenes_equal(load_scene(str(path)), load_scene(path))


def test_to_toml_round_trip():
    scene = load_scene(full_dict())
    again = load_scene(tomllib.loads(scene.to_toml()))
    assert_scenes_equal(scene, again)
    # values changed by set() are what to_toml writes
    changed = scene.set("laminates.skin.angles", jnp.array([30.0, -30.0, -30.0, 30.0]))
    back = load_scene(tomllib.loads(changed.to_toml()))
    np.testing.assert_array_equal(back.get("laminates.skin.angles"), [30.0, -30.0, -30.0, 30.0])
    assert_scenes_equal(changed, back)


def test_structure_is_static_and_params_are_the_numeric_leaves():
    scene = load_scene(full_dict())
    assert isinstance(scene.structure, FrozenDict)
    hash(scene.structure)
    leaves = jax.tree_util.tree_leaves(scene)
    assert len(leaves) == len(scene.numeric_paths())
    paths = set(scene.numeric_paths())
    for p in ("materials.eglass.E1", "materials.steel.nu", "laminates.skin.angles",
              "laminates.skin.thickness", "laminates.mixed.thickness", "sections.box.width",
              "sections.tri.points", "sections.given.classical.EA", "sections.given.inertia",
              "beams.0.points", "beams.0.e2", "beams.1.arc.angle", "beams.1.arc.center",
              "supports.1.values", "joints.0.axis", "joints.0.angle.history", "joints.1.axis2",
              "masses.0.mass", "masses.0.inertia", "loads.0.value",
              "loads.0.history", "gravity.g", "analysis.tolerance"):
        assert p in paths, p
    assert scene.get("laminates.skin.thickness").shape == ()
    assert scene.get("laminates.mixed.thickness").shape == (3,)
    assert scene.get("beams.0.points").shape == (3, 3)
    # integers, names and choices are structure, not leaves
    assert "beams.0.elements" not in paths and "analysis.steps" not in paths
    assert scene.structure["beams"][0]["elements"] == 14
    assert scene.structure["sections"]["cas"]["walls"]["right"] == "mixed"


@eqx.filter_jit
def box_properties(scene):
    """(D (9,9), m, J (3,3)) of the section "box" (jitted: one compile for all tests below)."""
    sec = scene.sections()["box"]
    return (sec.stiffness(),) + tuple(sec.mass())


def test_example_section_matches_formulation_appendix():
    """docs/formulation.md §9, candidate A, [45,-45,-45,45] box b = h = 1, e = 0.1, flow theory."""
    D, m, J = box_properties(load_scene(EXAMPLE))
    np.testing.assert_allclose(D[0, 0], 9.9903e9, rtol=5e-5)
    np.testing.assert_allclose(D[1, 1], 1.6700e9, rtol=5e-5)
    np.testing.assert_allclose(D[3, 3], 3.2040e9, rtol=5e-5)
    np.testing.assert_allclose(D[5, 5], 1.6234e9, rtol=5e-5)
    np.testing.assert_allclose(float(m), 787.56, rtol=1e-5)
    np.testing.assert_allclose(np.diag(np.asarray(J)), [263.18, 131.59, 131.59], rtol=5e-5)


def test_objects_of_every_section_shape():
    """Each [sections.*] table becomes the right object with the right laminates per wall
    (the section numbers themselves are tested in test_sections.py)."""
    from beamjax.sections import MatrixSection, RectangleSection, ThinWalledSection

    scene = load_scene(full_dict())
    lams = scene.laminates()
    secs = scene.sections()
    assert set(secs) == {"box", "cas", "pipe", "ibeam", "cee", "tri", "bar", "given"}

    def same(lam_a, lam_b):
        return np.array_equal(lam_a.thicknesses, lam_b.thicknesses) and np.array_equal(
            lam_a.angles, lam_b.angles)

    thin = {k: v for k, v in secs.items() if k not in ("bar", "given")}
    assert all(isinstance(v, ThinWalledSection) for v in thin.values())
    skin, mixed = lams["skin"], lams["mixed"]
    cas = secs["cas"]  # walls top, right, bottom, left
    assert [same(w, skin) for w in cas.laminates] == [True, False, True, False]
    assert all(same(w, mixed) for w in cas.laminates[1::2])
    assert (cas.torsion, cas.hoop, cas.closed) == ("warping", "Nss_Mss", True)
    np.testing.assert_allclose(np.abs(cas.start), [[0.5, 0.25]] * 4)
    assert secs["pipe"].n_walls == 16 and secs["box"].torsion == "flow"
    ib = secs["ibeam"]  # flange, web, flange
    assert [same(w, skin) for w in ib.laminates] == [True, False, True] and not ib.closed
    assert all(same(w, mixed) for w in secs["cee"].laminates)
    tri = secs["tri"]
    assert tri.closed and tri.torsion == "paper" and tri.n_walls == 3
    assert isinstance(secs["bar"], RectangleSection) and isinstance(secs["given"], MatrixSection)
    assert secs["bar"].solid_torsion == "saint_venant"
    D = np.asarray(secs["given"].stiffness())  # classical -> diag(EA, EI2, EI3, GA2, GA3, GJ)
    np.testing.assert_array_equal(np.diag(D), [1e9, 3e8, 3e8, 4e8, 4e8, 2e8, 0, 0, 0])
    m, J = secs["given"].mass()
    assert float(m) == 10.0 and float(J[0, 0]) == 2.0
    np.testing.assert_allclose(mixed.thicknesses, [0.01, 0.02, 0.01])
    assert type(mixed.materials[1]).__name__ == "Isotropic"


def test_build_model_resolves_beams_supports_loads():
    d = without_joints()
    d["beams"][0]["section"] = "given"  # a cheap section: this test is about nodes and references
    scene = load_scene(d)
    model = scene.build_model()
    assert model.beam_ranges == (("upper", 0, 15), ("bend", 15, 9))
    assert model.quadrature == "full" and model.tangent == "jacfwd"
    X = np.asarray(model.X)
    # polyline: vertices are nodes, 14 elements spread 8 + 6 over lengths 4 and 3
    np.testing.assert_allclose(X[8], [4, 0, 0], atol=1e-14)
    np.testing.assert_allclose(X[14], [4, 3, 0], atol=1e-14)
    # arc: radius 5 about (10, 5, 0), 45 degrees right-handed about +Z from (10, 0, 0)
    arc = X[15:]
    np.testing.assert_allclose(np.linalg.norm(arc - [10, 5, 0], axis=1), 5.0, rtol=1e-12)
    np.testing.assert_allclose(arc[-1], [10 + 5 * np.sin(np.pi / 4), 5 - 5 * np.cos(np.pi / 4), 0],
                               atol=1e-12)
    fixed = np.asarray(model.fixed)
    assert fixed[0].all() and fixed[15, :3].all() and not fixed[15, 3:].any()
    np.testing.assert_allclose(np.asarray(model.support_values)[15], [0, 0, 0.01, 0, 0, 0])
    assert model.load_nodes == (14, 23, 0)  # upper:end, bend:-1, distributed on beam 0
    np.testing.assert_allclose(np.asarray(model.gravity), [0, 0, -9.81])
    settings = scene.static_settings()
    assert (settings.steps, settings.tolerance, settings.max_iterations, settings.max_cuts) == (
        4, 1e-9, 30, 3)
    assert scene.output_every == 2 and scene.output_beams == ("upper",)


def test_float32_precision_and_defaults():
    d = tomllib.loads(EXAMPLE.read_text())
    d["analysis"]["precision"] = "float32"
    scene = load_scene(d)
    assert all(np.asarray(v).dtype == np.float32 for v in jax.tree_util.tree_leaves(scene))
    d = tomllib.loads(EXAMPLE.read_text())
    del d["analysis"]
    scene = load_scene(d)
    assert scene.analysis_kind == "static" and scene.precision == "float64"
    assert scene.static_settings().steps == 10  # the solver's default
    assert scene.output_beams == ("cantilever",) and scene.output_every == 1


# ----------------------------------------------------------------------------------------------
# Validation: every message starts with the key path
# ----------------------------------------------------------------------------------------------


def _set(d, path, value):
    keys = path.split(".")
    for k in keys[:-1]:
        d = d[int(k)] if isinstance(d, list) else d[k]
    if value is _DELETE:
        del d[keys[-1]]
    elif isinstance(d, list):
        d[int(keys[-1])] = value
    else:
        d[keys[-1]] = value


_DELETE = object()

# (path to change, new value, expected start of the message, further expected text)
INVALID = [
    ("foo", 1, "foo: unknown key \"foo\" at the top level; valid keys are: title, ", "materials, laminates"),
    ("sections.box.torsion", "flo",
     'sections.box.torsion: "flo" is not valid; choose one of "flow", "warping", "paper"', ""),
    ("sections.box.widht", 1.0, 'sections.box.widht: unknown key "widht" in [sections.box]; '
     "valid keys are: shape, width, height, laminate, walls, torsion", ""),
    ("sections.box.width", "1", 'sections.box.width: expected a number, got the string "1"', ""),
    ("sections.box.width", -1.0, "sections.box.width: -1.0 is not valid; need a number > 0", ""),
    ("sections.box.shape", "oval", 'sections.box.shape: "oval" is not valid; choose one of "box"',
     '"matrix"'),
    ("sections.box.laminate", _DELETE, "sections.box: no laminate for the top, right, bottom, "
     "left wall(s)", ""),
    ("sections.cas.walls", {"top": "skin", "front": "skin"},
     'sections.cas.walls.front: unknown key "front"', "top, right, bottom, left"),
    ("laminates.skin.material", "carbon",
     'laminates.skin.material: "carbon" is not a defined material; defined materials: "eglass", '
     '"steel"', ""),
    ("laminates.mixed.materials", ["eglass", "steel"], "laminates.mixed.materials: 2 materials for "
     "3 plies", ""),
    ("laminates.mixed.thickness", [0.01, 0.02], "laminates.mixed.thickness: expected one number or "
     "a list of 3 numbers", "shape (2,)"),
    ("laminates.skin.thickness", 0.0, "laminates.skin.thickness: ply thicknesses must be > 0", ""),
    ("materials.eglass.kind", "wood", 'materials.eglass.kind: "wood" is not valid; choose one of '
     '"lamina", "isotropic"', ""),
    ("materials.steel.E1", 1.0, 'materials.steel.E1: unknown key "E1" in [materials.steel]; valid '
     "keys are: kind, E, nu, density", ""),
    ("materials.eglass.E2", _DELETE, "materials.eglass.E2: missing required value", ""),
    ("materials.eglass.E1", -1.0, "materials.eglass.E1: -1.0 is not valid; need a number > 0", ""),
    ("materials.eglass.density", 0.0, "materials.eglass.density: 0.0 is not valid; need a number > 0", ""),
    ("materials.eglass.nu12", 3.0, "materials.eglass.nu12: 3.0 is not valid; need |nu12| < sqrt(E1 / E2) "
     "= 1.732", ""),
    ("materials.steel.nu", 0.5, "materials.steel.nu: 0.5 is not valid; need -1 < nu < 0.5", ""),
    ("materials.eglass.G23", float("nan"), "materials.eglass.G23: nan is not valid; need a finite number",
     ""),
    ("sections.bar.material", "eglass", "sections.bar.material: a rectangle needs an isotropic "
     "material", ""),
    ("sections.given.classical", {"EA": 1.0}, "sections.given.classical.GA2: missing required value",
     ""),
    ("sections.given.classical", _DELETE, "sections.given: give exactly one of `stiffness` (9x9) or "
     "`classical", ""),
    ("sections.given.inertia", [[1, 0], [0, 1]], "sections.given.inertia: expected a 3x3 matrix",
     "shape (2, 2)"),
    ("sections.tri.laminates", ["skin", "skin"], "sections.tri.laminates: 2 laminates for 3 walls",
     ""),
    ("sections.tri.points", [[0, 1, 2]], "sections.tri.points: expected a list of 2-D points", ""),
    ("sections.pipe.n_sides", 2, "sections.pipe.n_sides: 2 is not valid; need an integer >= 3", ""),
    ("beams.0.elements", _DELETE, "beams.0.elements: missing required value", ""),
    ("beams.0.elements", 1, "beams.0.elements: 1 elements for 2 polyline segments", ""),
    ("beams.0.points", [[0, 0], [1, 0]], "beams.0.points: expected a list of 3-vectors", ""),
    ("beams.0.points", [[0, 0, 0], [0, 0, 0]], "beams.0.points: points 0 and 1 coincide", ""),
    ("beams.0.section", "disc", 'beams.0.section: "disc" is not a defined section; defined sections:',
     '"box"'),
    ("beams.0.e2", [4, 0, 0], "beams.0.e2: [4.0, 0.0, 0.0] is parallel to the beam axis", ""),
    ("beams.1.name", "upper", 'beams.1.name: "upper" is already the name of another beam', ""),
    ("beams.1.points", [[10, 0, 0], [11, 0, 0]], "beams.1.points: with `arc`, give only the start "
     "point", ""),
    ("beams.1.arc", {"center": [10, 0, 0], "angle": 45}, "beams.1.arc.center: the start point", ""),
    ("beams.1.arc", {"center": [10, 5, 0], "angle": 45, "radius": 2},
     'beams.1.arc.radius: unknown key "radius"', "center, angle, axis"),
    ("supports.0.at", "upper:middle",
     'supports.0.at: "upper:middle" is not a node reference; use "upper:start", "upper:end" or '
     '"upper:<index>" with index in 0..14', ""),
    ("supports.0.at", "upper:15", 'supports.0.at: node 15 is out of range for beam "upper" (15 '
     "nodes); valid indices are 0..14 (or -15..-1 from the end)", ""),
    ("supports.0.at", "lower:end", 'supports.0.at: "lower" is not a defined beam; defined beams: '
     '"upper", "bend"', ""),
    ("supports.0.at", "upper", 'supports.0.at: "upper" is not a node reference', ""),
    ("supports.1.fix", ["ux", "wz"], 'supports.1.fix.1: "wz" is not valid; choose one of "ux", "uy", '
     '"uz", "rx", "ry", "rz"', ""),
    ("supports.1.fix", "none", 'supports.1.fix: expected "all" or a list of', ""),
    ("supports.1.values", [0.0, 1.0], "supports.1.values: expected a list of 3 numbers", ""),
    ("joints.0.kind", "glue", 'joints.0.kind: "glue" is not valid; choose one of "hinge", '
     '"spherical", "weld", "prismatic", "universal", "driven_hinge"', ""),
    ("joints.0.axis", _DELETE, "joints.0.axis: missing required value (a hinge joint needs its "
     "axis", ""),
    ("joints.0.kind", "spherical", 'joints.0.axis: a spherical joint has no axis; `axis` is for '
     '"hinge", "prismatic", "universal", "driven_hinge" joints', ""),
    ("joints.0.axis2", [1, 0, 0], 'joints.0.axis2: a hinge joint has no axis2; `axis2` is for a '
     '"universal" joint', ""),
    ("joints.1.axis2", _DELETE, "joints.1.axis2: missing required value (a universal joint needs "
     "axis2", ""),
    ("joints.1.axis2", [1, 1, 0], "joints.1.axis2: [1.0, 1.0, 0.0] is not perpendicular to axis = "
     "[1.0, 0.0, 0.0]", "must be perpendicular"),
    ("joints.1.angle", {"history": [[0, 0], [1, 1]]}, 'joints.1.angle: only a "hinge" (or '
     '"driven_hinge") can be driven by an angle history; this joint is a "universal"', ""),
    ("joints.1.b", "ground:2", 'joints.1.b: "ground" is not a defined beam', ""),
    ("joints.1.a", "ground", 'joints.1.b: a joint needs at least one node; both a and b are '
     '"ground"', ""),
    ("joints.0.axis", [0, 0, 0], "joints.0.axis: the vector must be nonzero", ""),
    ("joints.0.a", "bend:start", 'joints.0.b: "bend:start" is the same node', ""),
    ("joints.0.a", "upper:99", "joints.0.a: node 99 is out of range", ""),
    ("joints.0.angle", {"history": [[0, 0], [0, 1]]}, "joints.0.angle.history: t must increase "
     "strictly", ""),
    ("masses.0.mass", -1.0, "masses.0.mass: -1.0 is not valid; need a number >= 0", ""),
    ("masses.0.mass", _DELETE, "masses.0.mass: missing required value", ""),
    ("masses.0.at", "upper:20", "masses.0.at: node 20 is out of range for beam \"upper\"", ""),
    ("masses.0.inertia", [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], "masses.0.inertia: the inertia "
     "tensor must be symmetric; entry [0][1] = 0.5 but [1][0] = 0.0", ""),
    ("masses.0.inertia", [[1, 0, 0], [0, -1, 0], [0, 0, 1]], "masses.0.inertia: the inertia "
     "tensor must be positive semi-definite", ""),
    ("masses.0.offset", [0, 0, 1], 'masses.0.offset: unknown key "offset" in [masses.0]; valid '
     "keys are: at, mass, inertia", ""),
    ("loads.0.kind", "pressure", 'loads.0.kind: "pressure" is not valid; choose one of "force", '
     '"moment", "distributed_force"', ""),
    ("loads.0.value", [1.0, 2.0], "loads.0.value: expected a 3-vector [x, y, z], got shape (2,)",
     ""),
    ("loads.0.value", [1.0, "2", 3.0], 'loads.0.value[1] is the string "2"; expected a number', ""),
    ("loads.0.history", [[0, 0, 1]], "loads.0.history: expected an (H, 2) list [[t, value], ...]",
     "shape (1, 3)"),
    ("loads.0.history", [[0, 0], [1, 1], [0.5, 2]], "loads.0.history: t must increase strictly; "
     "row 2 has t = 0.5 after t = 1.0", ""),
    ("loads.2.at", "upper:end", 'loads.2.at: unknown key "at" in [loads.2]', "beam"),
    ("loads.2.follower", True, "loads.2.follower: a distributed_force is a dead load", ""),
    ("loads.1.beam", "upper", 'loads.1.beam: unknown key "beam"', ""),
    ("gravity.g", [0, -9.81], "gravity.g: expected a 3-vector", ""),
    ("analysis.kind", "transient", 'analysis.kind: "transient" is not valid; choose one of '
     '"static", "dynamic", "modal"', ""),
    ("analysis.precision", "float16", 'analysis.precision: "float16" is not valid; choose one of '
     '"float64", "float32"', ""),
    ("analysis.quadrature", "gauss3", 'analysis.quadrature: "gauss3" is not valid; choose one of '
     '"reduced", "full"', ""),
    ("analysis.tangent", "fd", 'analysis.tangent: "fd" is not valid; choose one of "analytic", '
     '"jacfwd"', ""),
    ("analysis.dt", 1e-3, 'analysis.dt: unknown key "dt" in [analysis]; valid keys are: kind, '
     "tolerance, max_iterations, precision, quadrature, tangent, steps, max_cuts", ""),
    ("analysis.steps", 0, "analysis.steps: 0 is not valid; need an integer >= 1", ""),
    ("analysis.steps", 2.5, "analysis.steps: expected an integer >= 1, got 2.5", ""),
    ("analysis.tolerance", 0.0, "analysis.tolerance: 0.0 is not valid; need 0 < tolerance < 1", ""),
    ("analysis.tolerance", 1.0, "analysis.tolerance: 1.0 is not valid; need 0 < tolerance < 1", ""),
    ("analysis.steps", "10", 'analysis.steps: expected an integer >= 1, got the string "10"', ""),
    ("analysis.steps", 2**31, "analysis.steps: 2147483648 is not valid; need an integer <= 2147483647", ""),
    ("beams.0.elements", 10**40, "beams.0.elements: an integer of 41 digits is not valid; need an integer "
     "<= 2147483647", ""),
    ("sections.pipe.n_sides", 10**6, "sections.pipe.n_sides: 1000000 is not valid; need an integer <= 10000",
     ""),
    ("loads.0.value", [1.0, float("inf"), 3.0], "loads.0.value[1] is inf; expected a finite number", ""),
    ("beams.0.points", [[0, 0, 0], [1, float("nan"), 0]], "beams.0.points[1][1] is nan; expected a finite "
     "number", ""),
    ("loads.0.follower", "yes", 'loads.0.follower: expected true or false, got the string "yes"', ""),
    ("output.every", 0, "output.every: 0 is not valid; need an integer >= 1", ""),
    ("output.beams", ["upper", "tail"], 'output.beams.1: "tail" is not a defined beam', ""),
    ("output.format", "vtk", 'output.format: unknown key "format" in [output]; valid keys are: '
     "every, beams", ""),
]


@pytest.mark.parametrize("path, value, start, extra", INVALID, ids=[c[0] for c in INVALID])
def test_invalid_scene_names_the_key(path, value, start, extra):
    d = full_dict()
    _set(d, path, value)
    with pytest.raises(SceneError) as info:
        load_scene(d)
    msg = str(info.value)
    assert msg.startswith(start), msg
    assert extra in msg, msg
    assert isinstance(info.value, ValueError)


def test_invalid_dynamic_and_modal_keys():
    d = full_dict()
    cases = [
        ({"kind": "dynamic", "dt": 1e-3}, r"^analysis.t_end: missing required value"),
        ({"kind": "dynamic", "t_end": 1.0, "dt": 1e-3, "rho_inf": 1.5},
         r"^analysis.rho_inf: 1.5 is not valid; need 0 <= rho_inf"),
        ({"kind": "dynamic", "t_end": 1.0, "dt": 2.0}, r"^analysis.dt: 2.0 is not valid; need "
                                                        r"dt <= t_end = 1.0"),
        ({"kind": "dynamic", "t_end": 1.0, "dt": 1e-3, "iteration_matrix": "exact"},
         r'^analysis.iteration_matrix: "exact" is not valid; choose one of "full", "paper"'),
        ({"kind": "dynamic", "t_end": 1.0, "dt": 1e-3, "lumped_mass": "yes"},
         r"^analysis.lumped_mass: expected true or false"),
        ({"kind": "dynamic", "t_end": 1.0, "dt": 1e-3, "steps": 3},
         r'^analysis.steps: unknown key "steps" in \[analysis\]; valid keys are: kind, tolerance, '
         r"max_iterations, precision, quadrature, tangent, t_end, dt, rho_inf, iteration_matrix, "
         r"newton, lumped_mass, max_cuts"),
        ({"kind": "dynamic", "t_end": 1.0, "dt": 1e-3, "newton": "quasi"},
         r'^analysis.newton: "quasi" is not valid; choose one of "full", "modified"'),
        ({"kind": "modal", "modes": 6, "about": "deformed"},
         r'^analysis.about: "deformed" is not valid; choose one of "undeformed", "static"'),
        ({"kind": "modal", "modes": 0}, r"^analysis.modes: 0 is not valid; need an integer >= 1"),
        ({"kind": "modal", "dt": 0.1}, r'^analysis.dt: unknown key "dt" in \[analysis\]; valid '
                                       r"keys are: .*modes, about, steps, max_cuts, lumped_mass$"),
    ]
    for analysis, match in cases:
        d["analysis"] = analysis
        with pytest.raises(SceneError, match=match):
            load_scene(d)
    d["analysis"] = {"kind": "dynamic", "t_end": 1.0, "dt": 1e-3}
    d["output"] = {"every": 3}
    with pytest.raises(SceneError, match=r"^output.every: 3 does not divide the 1000 time steps "
                                         r"\(t_end / dt = 1.0 / 0.001\); the run would stop at "
                                         r"t = 0.999"):
        load_scene(d)
    d["output"] = {"every": 4}
    d["analysis"] = {"kind": "dynamic", "t_end": 2.0, "dt": 1e-3, "rho_inf": 0.8,
                     "iteration_matrix": "paper", "newton": "full", "lumped_mass": True, "max_cuts": 2,
                     "tolerance": 1e-8, "max_iterations": 12}
    scene = load_scene(d)
    assert float(scene.get("analysis.rho_inf")) == 0.8 and "analysis.t_end" not in scene.numeric_paths()
    s = scene.dynamic_settings(chunk=50)
    assert (s.end_time, float(s.dt), float(s.rho_inf), s.iteration_matrix, s.newton, s.max_cuts, s.every,
            s.chunk, s.tolerance, s.max_iterations) == (2.0, 1e-3, 0.8, "paper", "full", 2, 4, 50, 1e-8, 12)
    assert "analysis: dynamic (tolerance = 1e-08, max_iterations = 12, t_end = 2.0, dt = 0.001, " \
           "rho_inf = 0.8, iteration_matrix = 'paper', newton = 'full', lumped_mass = True, " \
           "max_cuts = 2)" in scene.describe()
    d["analysis"] = {"kind": "dynamic", "t_end": 1.0, "dt": 1e-3}
    s = load_scene(d).dynamic_settings()  # solver defaults; rho_inf an array (no recompiles)
    assert (float(s.rho_inf), s.iteration_matrix, s.newton, s.every) == (0.9, "full", "modified", 4)
    assert isinstance(s.rho_inf, jax.Array) and isinstance(s.dt, jax.Array)
    with pytest.raises(SceneError, match=r'^analysis.kind: dynamic_settings\(\) needs kind = '
                                         r'"dynamic", this scene is "static"'):
        load_scene(full_dict()).dynamic_settings()
    d["analysis"] = {"kind": "modal", "about": "static"}
    scene = load_scene(d)
    assert (scene.modes, scene.modal_about) == (6, "static")
    assert load_scene(tomllib.loads(scene.to_toml())).structure == scene.structure


def test_polygon_section_errors_name_the_key():
    d = full_dict()
    d["sections"]["strip"] = {"shape": "polygon", "points": [[0, 0], [1, 0]], "laminates": "skin"}
    with pytest.raises(SceneError, match=r'^sections.strip.torsion: "flow" needs walls in at least two '
                                         r'directions .*; choose "warping" or "paper"'):
        load_scene(d)
    d["sections"]["strip"]["torsion"] = "warping"
    assert "strip" in load_scene(d).sections()
    d["sections"]["strip"]["points"] = [[0, 0], [1, 0], [1, 0]]
    with pytest.raises(SceneError, match=r"^sections.strip.points: points 1 and 2 coincide"):
        load_scene(d)
    d["sections"]["strip"] = {"shape": "polygon", "points": [[0, 0], [1, 0], [2, 0]], "laminates": "skin",
                              "closed": True}
    with pytest.raises(SceneError, match=r"^sections.strip.points: the closed polygon encloses no area"):
        load_scene(d)
    d["sections"]["strip"]["points"] = [[0, 0], [1, 0], [0, 1]]  # counter-clockwise: reversed, valid
    assert "strip" in load_scene(d).sections()


def test_matrix_stiffness_checks():
    d = full_dict()
    D = np.diag(np.arange(1.0, 10.0))
    D[0, 1] = 0.5
    d["sections"]["given"] = {"shape": "matrix", "stiffness": D.tolist()}
    with pytest.raises(SceneError, match=r"^sections.given.stiffness: the stiffness must be "
                                         r"symmetric; entry \[0\]\[1\] = 0.5 but \[1\]\[0\] = 0.0"):
        load_scene(d)
    d["sections"]["given"]["stiffness"] = np.eye(8).tolist()
    with pytest.raises(SceneError, match=r"^sections.given.stiffness: expected a 9x9 matrix .*, got "
                                         r"shape \(8, 8\)"):
        load_scene(d)
    d["sections"]["given"]["stiffness"] = np.eye(9).tolist()
    np.testing.assert_array_equal(load_scene(d).sections()["given"].stiffness(), np.eye(9))


def test_file_errors(tmp_path):
    with pytest.raises(SceneError, match="no such scene file"):
        load_scene(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[materials.eglass\nkind = 1\n")
    with pytest.raises(SceneError, match=r"bad.toml: not valid TOML"):
        load_scene(bad)
    d = full_dict()
    d["beams"] = []
    with pytest.raises(SceneError, match=r"^beams: a scene needs at least one \[\[beams\]\] entry"):
        load_scene(d)


def test_joints_and_point_masses_in_the_model():
    """Joints and [[masses]] reach the model: kinds, nodes (b = "ground" swapped to the ground as
    A, with a universal joint's axes swapped along), axes, histories, the point mass and options."""
    d = cheap(full_dict())
    d["analysis"]["lumped_mass"] = True
    with pytest.raises(SceneError, match=r'^analysis.lumped_mass: unknown key'):
        load_scene(d)  # a static analysis has no mass
    d["analysis"] = {"kind": "modal", "lumped_mass": True}
    scene = load_scene(d)
    specs = scene.joints()
    assert [j.kind for j in specs] == ["driven_hinge", "universal"]
    assert specs[0].a is None and specs[0].b == ("bend", 0)
    np.testing.assert_array_equal(specs[0].angle_history, [[0, 0], [1, 0.5]])
    assert specs[1].a is None and specs[1].b == ("upper", 14)  # a = "upper:end", b = "ground"
    np.testing.assert_array_equal(specs[1].axis, [0, 1, 0])   # axis2 was given for the ground
    np.testing.assert_array_equal(specs[1].axis2, [1, 0, 0])  # axis stays on the node
    model = scene.build_model()
    assert model.n_joints == 2 and model.joint_nodes == ((-1, 15), (-1, 14))
    assert [type(j).__name__ for j in model.joints] == ["DrivenHinge", "Universal"]
    assert model.lumped_mass and model.point_mass_nodes == (14,)
    pm = model.point_masses[0]
    assert float(pm.mass) == 5.0
    np.testing.assert_array_equal(pm.inertia, np.diag([1.0, 2.0, 3.0]))
    # a driven hinge given with the node as a and b = "ground": the angle of B relative to A
    # changes sign with the swap; "driven_hinge" is the same as a hinge with an angle
    d["joints"][0].update(a="bend:start", b="ground", kind="driven_hinge")
    spec = load_scene(d).joints()[0]
    assert spec.kind == "driven_hinge" and spec.a is None and spec.b == ("bend", 0)
    np.testing.assert_array_equal(spec.angle_history, [[0, 0], [1, -0.5]])
    del d["joints"][0]["angle"]
    with pytest.raises(SceneError, match=r"^joints.0.angle: missing required value \(a "
                                         r"driven_hinge needs angle"):
        load_scene(d)


def test_set_reaches_joint_axes_and_masses():
    scene = load_scene(cheap(full_dict()))
    new = scene.set("joints.1.axis", jnp.array([0.0, 0.0, 2.0])).set("masses.0.mass", 8.0)
    model = new.build_model()
    assert float(model.point_masses[0].mass) == 8.0
    np.testing.assert_allclose(new.joints()[1].axis2, [0.0, 0.0, 2.0])  # swapped onto the node

    def total_mass(m):  # a tracer flows from the scene into the model's point mass
        return scene.set("masses.0.mass", m).point_masses()[0].mass * 2.0

    assert float(jax.grad(total_mass)(jnp.asarray(5.0))) == 2.0


# ----------------------------------------------------------------------------------------------
# Scene.set, jit / grad / vmap through it
# ----------------------------------------------------------------------------------------------


def test_set_replaces_exactly_one_leaf():
    scene = load_scene(full_dict())
    before = leaves_by_path(scene)
    for path, value in (("laminates.skin.angles", [10.0, -10.0, 20.0, 0.0]),
                        ("materials.eglass.E1", 40e9), ("sections.box.width", 2.0),
                        ("loads.0.value", [1.0, 2.0, 3.0]), ("beams.0.points", np.ones((3, 3))),
                        ("gravity.g", [0.0, -1.0, 0.0]), ("analysis.tolerance", 1e-6),
                        ("sections.given.classical.GJ", 1.0)):
        new = scene.set(path, jnp.asarray(value))
        assert new is not scene and new.structure == scene.structure
        after = leaves_by_path(new)
        changed = [p for p in before if not np.array_equal(before[p], after[p])]
        assert changed == [path]
        np.testing.assert_array_equal(after[path], value)
        np.testing.assert_array_equal(leaves_by_path(scene)[path], before[path])  # not mutated


def test_set_errors_name_paths_and_shapes():
    scene = load_scene(EXAMPLE)
    with pytest.raises(SceneError, match=r"^laminates.skn.angles: not a numeric input of this scene; "
                                         r"valid paths are: .*laminates.skin.angles"):
        scene.set("laminates.skn.angles", jnp.zeros(4))
    with pytest.raises(SceneError, match=r"^laminates.skin: not a numeric input .*\(it is a table\)"):
        scene.set("laminates.skin", jnp.zeros(4))
    with pytest.raises(SceneError, match=r"^laminates.skin.angles: expected shape \(4,\), got "
                                         r"shape \(3,\)"):
        scene.set("laminates.skin.angles", jnp.zeros(3))
    with pytest.raises(SceneError, match=r"^sections.box.width: expected a scalar \(\), got "
                                         r"shape \(1,\)"):
        scene.set("sections.box.width", jnp.ones(1))
    with pytest.raises(SceneError, match=r"^beams.0.elements: not a numeric input"):
        scene.set("beams.0.elements", 4)


def test_grad_through_set_matches_finite_differences():
    """d D_11 / d (ply angles) of the paper box, through scene.set -> sections() -> stiffness()."""
    scene = load_scene(EXAMPLE)

    def f(a):
        return scene.set("laminates.skin.angles", a).sections()["box"].stiffness()[1, 1]

    a0 = jnp.array([45.0, -45.0, -30.0, 20.0])  # unbalanced: the gradient is not zero by symmetry
    g = jax.jit(jax.grad(f))(a0)
    h = 1e-4
    shifted = jnp.concatenate([a0 + h * jnp.eye(4), a0 - h * jnp.eye(4)])
    vals = np.asarray(jax.jit(jax.vmap(f))(shifted))
    fd = (vals[:4] - vals[4:]) / (2 * h)
    assert np.max(np.abs(fd)) > 1e6  # N m^2 per degree: a real dependence
    np.testing.assert_allclose(np.asarray(g), fd, rtol=1e-6)


def test_vmap_and_jit_through_set():
    scene = load_scene(EXAMPLE)

    def D00(b):
        return box_properties(scene.set("sections.box.width", b))[0][0, 0]

    # flow theory, balanced symmetric walls: D_00 = 2 (b + h) Abar_11, Abar_11 = 2.49757e9 (appendix)
    widths = jnp.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(jax.vmap(D00)(widths), 2 * (widths + 1.0) * 2.49757e9, rtol=2e-6)

    @eqx.filter_jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def total_thickness(s):
        return jnp.sum(s.laminates()["skin"].thicknesses)

    # numbers are leaves, names and counts are static: a changed number does not retrace
    assert float(total_thickness(scene)) == pytest.approx(0.1)
    assert float(total_thickness(scene.set("laminates.skin.thickness", 0.03))) == pytest.approx(0.12)


def test_describe():
    text = load_scene(full_dict()).describe()
    assert text.splitlines()[0] == "scene: every feature"
    assert "upper (14 elements, section box)" in text
    assert "2 supports, 2 joints (hinge, universal), 1 point masses, 3 loads, gravity on" in text


def _polyline_and_arc_scene():
    return load_scene({
        "sections": {"tube": {"shape": "matrix", "mass": 1.0, "inertia": np.diag([2e-3, 1e-3, 1e-3]).tolist(),
                              "classical": {"EA": 1e7, "GA2": 1e6, "GA3": 1e6, "GJ": 1e4,
                                            "EI2": 2e4, "EI3": 3e4}}},
        "beams": [{"name": "bent", "points": [[0, 0, 0], [3, 0, 0], [5, 2, 1], [6, 2, 4]],
                   "elements": 6, "section": "tube", "e2": [0, 0, 1]},
                  {"name": "curved", "points": [[0, 0, 2]], "arc": {"center": [0, 5, 2], "angle": 60.0},
                   "elements": 3, "section": "tube"}],
        "supports": [{"at": "bent:start", "fix": "all"}, {"at": "curved:start", "fix": "all"}],
        "analysis": {"kind": "static"}})


def test_polyline_turning_back_is_refused_with_its_key():
    d = {"sections": {"s": {"shape": "matrix", "mass": 1.0, "inertia": np.diag([2e-3, 1e-3, 1e-3]).tolist(),
                            "classical": {"EA": 1e7, "GA2": 1e6, "GA3": 1e6, "GJ": 1e4,
                                          "EI2": 2e4, "EI3": 3e4}}},
         "beams": [{"name": "b", "points": [[0, 0, 0], [2, 0, 0], [1, 0, 0]], "elements": 4, "section": "s"}],
         "supports": [{"at": "b:start", "fix": "all"}], "analysis": {"kind": "static"}}
    with pytest.raises(SceneError, match=r"^beams.0.points: the polyline turns back on itself at point 1"):
        load_scene(d)


def test_traced_beam_geometry_equals_the_eager_one_and_has_derivatives():
    """Points, arc centre and angle, and e2 are differentiable inputs: traced nodes and triads equal
    the NumPy ones, the split of the elements over the segments is the parsed one, and the
    derivatives are the exact ones (a node moves with its segment's end points; an arc's end node
    with its angle)."""
    scene = _polyline_and_arc_scene()
    assert scene.structure["beams"][0]["segments"] == (2, 2, 2)
    eager = scene.build_model()
    traced = jax.jit(lambda s: s.build_model())(scene)
    np.testing.assert_allclose(traced.X, eager.X, rtol=0, atol=1e-14)
    np.testing.assert_allclose(traced.triads, eager.triads, rtol=0, atol=1e-14)
    triads = np.asarray(eager.triads)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", triads, triads),
                               np.broadcast_to(np.eye(3), triads.shape), atol=1e-14)  # orthonormal
    P = scene.get("beams.0.points")
    # node 1 = P0 + (P1 - P0)/2: dX1/dP1 = dX1/dP0 = I/2
    dX1 = jax.jit(jax.jacfwd(lambda p: scene.set("beams.0.points", p).build_model().X[1]))(P)
    np.testing.assert_allclose(dX1[:, 1], np.eye(3) / 2, atol=1e-15)
    np.testing.assert_allclose(dX1[:, 0], np.eye(3) / 2, atol=1e-15)
    # arc end node (x, y) = (R sin a, R - R cos a) about its centre: d/da = R (cos a, sin a) π/180
    end = scene.beam_nodes["bent"] + scene.beam_nodes["curved"] - 1
    d = jax.jit(jax.grad(lambda a: scene.set("beams.1.arc.angle", a).build_model().X[end, 0]))(60.0)
    assert float(d) == pytest.approx(5 * np.cos(np.pi / 3) * np.pi / 180, rel=1e-12)
    # triads are smooth in e2 (finite derivatives through the parallel transport)
    g = jax.jit(jax.jacfwd(lambda e: scene.set("beams.0.e2", e).build_model().triads))(
        jnp.array([0.0, 0.0, 1.0]))
    assert np.all(np.isfinite(g)) and np.max(np.abs(g)) > 0


# ----------------------------------------------------------------------------------------------
# The size of the model: what cannot run is refused before anything is built
# ----------------------------------------------------------------------------------------------


def test_size_is_the_built_models():
    """Nodes, blocks, half-bandwidth, free dofs and the band of the parsed scene are those of the
    model it builds, with joints of every kind and one between far nodes (a wide band)."""
    d = cheap(full_dict())
    d["joints"] += [{"kind": "spherical", "a": "upper:start", "b": "bend:end"},
                    {"kind": "weld", "a": "upper:3", "b": "ground"},
                    {"kind": "prismatic", "a": "upper:5", "b": "bend:2", "axis": [1, 0, 0]},
                    {"kind": "hinge", "a": "upper:7", "b": "upper:8", "axis": [0, 1, 0]}]
    scene = load_scene(d)
    size = scene.size()
    model = jax.eval_shape(scene.build_model)  # its layout and shapes, nothing computed
    assert (size.nodes, size.elements, size.joints, size.blocks, size.half_bandwidth) == (
        model.n_nodes, model.n_elements, model.n_joints, model.n_blocks, model.w)
    assert model.w > 10  # upper:start and bend:end are 23 nodes apart
    first = {name: start for name, start, _ in model.beam_ranges}
    fixed = {(first[s.at[0]] + s.at[1], dof) for s in scene.supports() for dof in s.dofs}
    constraints = sum(j.n_constraints for j in model.joints)
    assert size.free_dofs == 6 * model.n_nodes - len(fixed) - constraints
    band = jax.eval_shape(lambda sc: sc.build_model().mass_band(jnp.zeros((model.n_nodes, 6))), scene)
    assert size.band == band.size * band.dtype.itemsize


def size_warnings(scene):
    """The size warnings of ``scene`` (the walls of these test sections are thick for thin-walled
    theory: their warnings are tested in tests/validation/test_applicability.py)."""
    return [w for w in scene.warnings() if not w.startswith("sections.")]


def test_memory_estimate_refuses_and_warns_with_the_numbers(monkeypatch):
    from beamjax.scene import checks

    d = cheap(full_dict())
    size = load_scene(d).size()
    # by hand: 24 nodes (15 + 9), 2 joints (a driven hinge, 6 constraints; a universal, 4): 26
    # blocks, half-bandwidth 2 (the element after node 15 spans the hinge's block); 3 of the 5
    # load-factor states stored (every 2), the 15 nodes of "upper"
    assert (size.nodes, size.blocks, size.half_bandwidth, size.free_dofs) == (24, 26, 2, 144 - 9 - 10)
    assert size.results == 3 * (8 * (6 * 15 + 4 + 10) + 4) + 3 * 8 * 15 == 2868
    # the solver's 5 states of 26 blocks, twice (kept, stacked), a chunk of 4 outputs, the stored steps
    assert size.history == 2 * 8 * 5 * 6 * 26 + 12 * 8 * 26 * 4 + 2508 == 24972
    assert size.matrices == checks.BAND_COPIES * 26 * 5 * 36 * 8
    assert size.total == 2868 + 24972 + checks.BAND_COPIES * 37440
    terms = (f"stored results 2.87 kB (3 steps x 15 nodes), solver states 25 kB (4 steps: "
             f"analysis.steps = 4), matrices {checks.memory_text(size.matrices)} (156 unknowns, "
             f"half-bandwidth 2; the largest beam: beams.0.elements = 14)")
    monkeypatch.setattr(checks, "available_memory", lambda: size.total - 1)
    with pytest.raises(SceneError) as info:
        load_scene(d)
    assert str(info.value) == (f"beams.0.elements: the solve needs an estimated "
                               f"{checks.memory_text(size.total)} of memory ({terms}), more than the "
                               f"{checks.memory_text(size.total - 1)} available on this machine; use "
                               f"fewer elements (beams.<i>.elements)")
    monkeypatch.setattr(checks, "available_memory", lambda: int(1.5 * size.total))
    assert size_warnings(load_scene(d)) == [
        f"beams.0.elements: the solve needs an estimated {checks.memory_text(size.total)} of memory "
        f"({terms}), more than 50% of the {checks.memory_text(1.5 * size.total)} available on this "
        f"machine; use fewer elements (beams.<i>.elements)"]
    monkeypatch.setattr(checks, "available_memory", lambda: 3 * size.total)
    assert size_warnings(load_scene(d)) == []
    assert checks.memory_text(999) == "999 B" and checks.memory_text(2.5e9) == "2.5 GB"


def test_too_many_steps_and_modes_are_refused_before_anything_is_built():
    d = cheap(full_dict())
    d["analysis"] = {"kind": "modal", "modes": 126}
    with pytest.raises(SceneError, match=r"^analysis.modes: 126 is more than the 125 free degrees of "
                                         r"freedom of this model \(24 nodes x 6 = 144, less 19 supported "
                                         r"or constrained by joints\); need 1 <= modes <= 125$"):
        load_scene(d)
    d["analysis"]["modes"] = 125
    assert load_scene(d).modes == 125
    d["analysis"] = {"kind": "dynamic", "t_end": 1e300, "dt": 1e-300}
    d["output"] = {}
    with pytest.raises(SceneError, match=r"^analysis.dt: t_end / dt = 1e\+300 / 1e-300 = inf time steps, "
                                         r"more than the 2147483647 that a run can count"):
        load_scene(d)
    d["analysis"] = {"kind": "dynamic", "t_end": 2.0, "dt": 1e-9}  # 2e9 stored steps of 24 nodes
    with pytest.raises(SceneError, match=r"^analysis.dt: the solve needs an estimated [\d.]+ TB of memory "
                                         r"\(stored results [\d.]+ TB \(2,000,000,001 steps x 24 nodes\), "
                                         r"solver states [\d.]+ TB \(2,000,000,000 steps: analysis.dt = "
                                         r"1e-09, t_end = 2.0\)"):
        load_scene(d)
    d["analysis"] = {"kind": "static", "steps": 10}
    d["beams"][0]["elements"] = 10**9
    with pytest.raises(SceneError, match=r"^beams.0.elements: the solve needs an estimated [\d.]+ TB of "
                                         r"memory .*1,000,000,010 nodes"):
        load_scene(d)
    d["beams"][0]["elements"] = 14
    d["analysis"] = {"kind": "static", "steps": 2_000_000}
    d["output"] = {"every": 1_000_000}
    assert size_warnings(load_scene(d)) == [
        "analysis.steps: 2,000,000 load steps, more than 1,000,000: the run will be long; fewer steps "
        "shorten it"]
