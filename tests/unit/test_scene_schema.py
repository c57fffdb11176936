"""The scene schema: the generated reference, round trips of examples and generated scenes, and
error messages that come from the schema. No solves here (fast)."""

import copy
import re
import tomllib

import numpy as np
import pytest

import shared

from beamjax.scene import SceneError, Scene, load_scene, schema, time_steps
from beamjax.scene.schema import SCHEMA, numeric_paths, table

ROOT = shared.ROOT
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))

_CLASSICAL = {"EA": 1e7, "GA2": 1e6, "GA3": 1e6, "GJ": 1e4, "EI2": 2e4, "EI3": 3e4}
BASE = {
    "title": "generated",
    "materials": {"eglass": {"kind": "lamina", "E1": 53.78e9, "E2": 17.93e9, "G12": 8.96e9, "nu12": 0.25,
                             "density": 1968.9,
                             "strength": {"Xt": 1.08e9, "Xc": 6.2e8, "Yt": 3.9e7, "Yc": 1.28e8, "S": 8.9e7}},
                  "steel": {"kind": "isotropic", "E": 2.1e11, "nu": 0.3, "density": 7850.0,
                            "strength": {"Xt": 4e8, "Xc": 4e8, "Yt": 4e8, "Yc": 4e8, "S": 2.3e8}}},
    "laminates": {"skin": {"material": "eglass", "angles": [45, -45, -45, 45], "thickness": 0.025},
                  "mixed": {"materials": ["eglass", "steel"], "angles": [0, 90], "thickness": [0.01, 0.02]}},
    "sections": {"given": {"shape": "matrix", "classical": _CLASSICAL, "mass": 1.0,
                           "inertia": np.diag([2e-3, 1e-3, 1e-3]).tolist()}},
    "beams": [{"name": "upper", "points": [[0, 0, 0], [2, 0, 0], [2, 1, 0]], "elements": 4,
               "section": "given",
               "e2": [0, 0, 1]},
              {"name": "bend", "points": [[5, 0, 0]], "arc": {"center": [5, 2, 0], "angle": 30.0},
               "elements": 3, "section": "given"}],
    "supports": [{"at": "upper:start", "fix": "all"}],
}

SECTIONS = {
    "box": {"shape": "box", "width": 1.0, "height": 0.5, "laminate": "skin",
            "walls": {"top": "mixed"}, "hoop": "Nss_Mss", "shear": "Nsn", "shear_correction": 0.8},
    "tube": {"shape": "tube", "radius": 0.3, "laminate": "skin", "n_sides": 8, "torsion": "warping"},
    "I": {"shape": "I", "width": 0.4, "height": 0.6, "flange": "skin", "web": "mixed"},
    "channel": {"shape": "channel", "width": 0.3, "height": 0.6, "laminate": "mixed"},
    "polygon": {"shape": "polygon", "points": [[0.0, 0.5], [0.5, -0.3], [-0.5, -0.3]],
                "laminates": ["skin", "mixed", "skin"], "closed": True, "sweeps": [0.0, 30.0, 0.0]},
    "rectangle": {"shape": "rectangle", "width": 0.01, "height": 0.02, "material": "steel",
                  "solid_torsion": "saint_venant"},
    "matrix": {"shape": "matrix", "stiffness": np.diag(np.arange(1.0, 10.0)).tolist()},
}
JOINTS = {
    "hinge": {"a": "ground", "b": "bend:start", "axis": [0, 0, 1], "angle": {"history": [[0, 0], [1, 0.5]]}},
    "spherical": {"a": "upper:end", "b": "bend:start"},
    "weld": {"a": "upper:2", "b": "ground"},
    "prismatic": {"a": "upper:end", "b": "bend:end", "axis": [1, 0, 0]},
    "universal": {"a": "upper:end", "b": "ground", "axis": [1, 0, 0], "axis2": [0, 1, 0]},
    "driven_hinge": {"a": "bend:-1", "b": "ground", "axis": [0, 1, 0],
                     "angle": {"history": [[0, 0], [0.5, 0.1], [1, 0.2]]}},
}
LOADS = [{"kind": "force", "at": "upper:end", "value": [0, 0, -10.0], "follower": True,
          "history": [[0, 0], [1, 1]]},
         {"kind": "moment", "at": "bend:-1", "value": [0, 1.0, 0]},
         {"kind": "distributed_force", "beam": "upper", "value": [0, 0, -5.0]}]
ANALYSES = [{"kind": "static", "steps": 4, "tolerance": 1e-9, "max_iterations": 30, "max_cuts": 3,
             "quadrature": "full", "tangent": "jacfwd"},
            {"kind": "dynamic", "t_end": 1.0, "dt": 1e-2, "rho_inf": 0.8, "iteration_matrix": "paper",
             "newton": "full", "lumped_mass": True, "max_cuts": 2},
            {"kind": "modal", "modes": 4, "about": "static", "steps": 2, "lumped_mass": False},
            {"kind": "static", "precision": "float32"}]


def generated_scenes():
    """One scene per section shape, joint kind and analysis (all load kinds, masses, gravity,
    output), as dicts."""
    out = []
    for i, (shape, sec) in enumerate(SECTIONS.items()):
        joint_kind = list(JOINTS)[i % len(JOINTS)]
        d = {**BASE, "sections": {**BASE["sections"], shape: sec},
             "joints": [{"kind": joint_kind, **JOINTS[joint_kind]}],
             "masses": [{"at": "upper:end", "mass": 2.0, "inertia": np.diag([1.0, 2.0, 3.0]).tolist()}],
             "loads": LOADS, "gravity": {"g": [0, 0, -9.81]},
             "analysis": ANALYSES[i % len(ANALYSES)], "output": {"every": 2, "beams": ["upper"]}}
        if shape in ("box", "tube", "I", "channel", "polygon") and d["analysis"]["kind"] != "modal":
            d["output"] = {**d["output"], "failure": ["tsai_wu", "max_stress"]}
        d["beams"] = [dict(b) for b in BASE["beams"]]
        d["beams"][0]["section"] = shape
        out.append(d)
    out.append({**BASE, "joints": [{"kind": k, **v} for k, v in JOINTS.items()
                                   if k in ("hinge", "universal")]})
    return out


assert_same = shared.assert_scenes_equal


def round_trip(scene: Scene) -> Scene:
    text = scene.to_toml()
    again = load_scene(tomllib.loads(text))
    assert_same(scene, again)
    assert again.to_toml() == text
    return again


# ----------------------------------------------------------------------------------------------
# The reference is generated
# ----------------------------------------------------------------------------------------------


def test_docs_scenes_md_is_the_generated_reference():
    committed = (ROOT / "docs" / "scenes.md").read_text()
    assert committed == schema.markdown(), (
        "docs/scenes.md differs from the schema; regenerate it with "
        "`.venv/bin/python -m beamjax.scene > docs/scenes.md`")


def test_reference_names_every_table_key_and_choice():
    text = schema.markdown()
    for t in SCHEMA:
        assert t.name in text
        for k in t.keys + tuple(k for v in t.variants for k in v.keys):
            assert f"| `{k.name}` |" in text or f".{k.name}` |" in text, (t.name, k.name)
            for c in k.choices:
                assert f'`"{c}"`' in text, (k.name, c)
        for v in t.variants:
            assert f'`{t.tag} = "{v.name}"`' in text
    for p in numeric_paths():
        assert f"* `{p}`" in text


# ----------------------------------------------------------------------------------------------
# Round trips
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_examples_round_trip(path):
    round_trip(load_scene(path))


@pytest.mark.parametrize("index", range(len(generated_scenes())))
def test_generated_scenes_round_trip(index):
    d = generated_scenes()[index]
    scene = round_trip(load_scene(d))
    # every numeric input changed (keeping the scene valid): to_toml writes the new values
    rng = np.random.default_rng(index)
    for p in scene.numeric_paths():
        if not p.startswith("analysis."):
            old = scene.get(p)
            scene = scene.set(p, old * (1.0 + 1e-3 * rng.uniform()))
    round_trip(scene)


def test_numeric_paths_come_from_the_schema():
    patterns = [re.compile("^" + re.escape(p).replace(re.escape("<name>"), "[^.]+")
                           .replace(re.escape("<i>"), "[0-9]+") + "$") for p in numeric_paths()]
    seen = set()
    for d in generated_scenes():
        for path in load_scene(d).numeric_paths():
            match = [p.pattern for p in patterns if p.match(path)]
            assert len(match) == 1, path
            seen.add(match[0])
    assert len(seen) > 0.9 * len(patterns)


def test_time_steps_is_the_solvers_count():
    d = {**BASE, "analysis": {"kind": "dynamic", "t_end": 1.0, "dt": 3e-3}}
    s = load_scene(d).dynamic_settings()
    assert time_steps(1.0, 3e-3) == s.n_steps == 333


# ----------------------------------------------------------------------------------------------
# Messages from the schema
# ----------------------------------------------------------------------------------------------

TYPE_ERRORS = [
    (("laminates", "skin", "angles"), [0, "0", 0, 0], 'laminates.skin.angles[1] is the string "0"; '
                                                     "expected a number"),
    (("laminates", "skin", "angles"), ["0"], 'laminates.skin.angles[0] is the string "0"; expected a number'),
    (("laminates", "skin", "angles"), ["0", 90], 'laminates.skin.angles[0] is the string "0"; expected a '
                                                 "number"),
    (("laminates", "skin", "angles"), [0, float("nan")], "laminates.skin.angles[1] is nan; expected a "
                                                         "finite number"),
    (("beams", 0, "elements"), "4", 'beams.0.elements: expected an integer >= 1, got the string "4"'),
    (("beams", 0, "name"), 7, "beams.0.name: expected a string, got a number"),
    (("beams", 0, "points"), [[0, 0, 0], [1, 0, True]], "beams.0.points[1][2] is the boolean true; "
                                                       "expected a number"),
    (("sections", "given", "inertia"), [[1, 0, 0], [0, {"a": 1}, 0], [0, 0, 1]],
     "sections.given.inertia[1][1] is a table; expected a number"),
    (("beams", 0, "points"), [[0, 0, 0], [1, 0]], "beams.0.points: expected a list of 3-vectors "
                                                  "[[x, y, z], ...], got rows of different lengths"),
    (("laminates", "skin", "angles"), "45",
     "laminates.skin.angles: expected a list of numbers, got a string"),
    (("gravity",), 1.0, "gravity: expected a table, got a number"),
    (("analysis",), {"dt": 1e-3}, 'analysis.dt: unknown key "dt" in [analysis]; valid keys are: kind, '
                               "tolerance, max_iterations, precision, quadrature, tangent, steps, max_cuts"),
    (("sections", "given", "shape"), 3, "sections.given.shape: expected a string, got a number"),
    (("joints",), [{"kind": "weld", "a": "upper:end", "b": "ground", "axis": [1, 0, 0]}],
     'joints.0.axis: a weld joint has no axis; `axis` is for "hinge", "prismatic", "universal", '
     '"driven_hinge" joints'),
    (("joints",), [{"a": "upper:end", "b": "ground"}],
     'joints.0.kind: missing required value; choose one of "hinge", "spherical", "weld", "prismatic", '
     '"universal", "driven_hinge"'),
    (("analysis",), {"kind": "modal", "modes": 2.5}, "analysis.modes: expected an integer >= 1, got 2.5"),
    (("analysis",), {"kind": "dynamic", "t_end": 1.0, "dt": 0.0}, "analysis.dt: 0.0 is not valid; "
                                                                  "need a number > 0"),
    (("output",), {"beams": []}, "output.beams: expected a non-empty list of beam names, got []"),
    (("output",), {"beams": ["upper", "upper"]}, 'output.beams: each beam may appear only once, got '
                                                 "['upper', 'upper']"),
    (("supports", 0, "fix"), ["ux", "ux"], "supports.0.fix: each dof may appear only once"),
]


@pytest.mark.parametrize("where, value, message", TYPE_ERRORS,
                         ids=[".".join(map(str, c[0])) for c in TYPE_ERRORS])
def test_messages_name_the_offending_element(where, value, message):
    d = copy.deepcopy(BASE)
    node = d
    for k in where[:-1]:
        node = node[k]
    node[where[-1]] = value
    with pytest.raises(SceneError) as info:
        load_scene(d)
    assert str(info.value).startswith(message), str(info.value)


def test_valid_key_lists_are_the_schemas():
    for t in SCHEMA:
        for v in t.variants or (None,):
            names = [k.name for k in t.keys_of(v.name if v else None)]
            assert len(names) == len(set(names)), (t.name, v)
    assert [k.name for k in table("analysis").keys_of("dynamic")][:7] == [
        "kind", "tolerance", "max_iterations", "precision", "quadrature", "tangent", "t_end"]
