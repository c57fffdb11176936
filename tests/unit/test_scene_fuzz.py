"""`beamjax check` on thousands of malformed scenes (hypothesis): exit status 2, the offending key
named, no traceback; and its warnings and refusals of what is too large to run.

The scenes are the examples (examples/*.toml) with one mutation each, every one invalid by
construction (decided here, from the schema and the scene, not by the code under test): a required
key deleted; a value replaced by one of a wrong type, NaN or ±inf, a value below its range, an
entry of a list replaced by a string, a vector of the wrong length; a reference to an entry or a
node that does not exist; an unknown key; counts too large for any machine (elements, steps, time
steps, modes above the free degrees of freedom). Two hundred are written as TOML and checked by
the command line in-process (exit status 2, one line on stderr naming the key, no traceback), two
thousand more by `load_scene` (a SceneError naming the key, no other exception). Nothing is built
or compiled for them: every one fails while the scene is parsed.
"""

import copy
import json
import math
import re
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shared

import beamjax.cli as cli
from beamjax.scene import SceneError, load_scene, schema
from beamjax.scene.schema import SCHEMA

EXAMPLES = {p.stem: tomllib.loads(p.read_text()) for p in sorted(shared.EXAMPLES.glob("*.toml"))}
#: hinge 5, spherical 3, ... (beamjax.joints); the examples' joints are hinges
CONSTRAINTS = {"hinge": 5, "spherical": 3, "universal": 4, "weld": 6, "prismatic": 5, "driven_hinge": 6}


# ----------------------------------------------------------------------------------------------
# TOML text of any dict (inline tables, so that any value can stand anywhere)
# ----------------------------------------------------------------------------------------------


def toml_key(k) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"


def toml_text(d: dict) -> str:
    return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in d.items())


def test_toml_text_reads_back():
    for d in EXAMPLES.values():
        assert tomllib.loads(toml_text(d)) == d
    odd = {"a": [1, "x", [2.5]], "b": {"c d": True}, "e": -math.inf}
    assert tomllib.loads(toml_text(odd)) == odd


# ----------------------------------------------------------------------------------------------
# Where a mutation can go: every entry and key of a scene, from the schema
# ----------------------------------------------------------------------------------------------


def entries(d):
    """(location in d, key path, Table, variant) of every entry of scene dict d, inline tables
    included."""
    out = []

    def visit(loc, path, tab, table):
        variant = tab.get(table.tag, table.tag_default) if table.variants else None
        out.append((loc, path, table, variant))
        for key in table.keys_of(variant):
            if key.type == "table" and key.name in tab:
                visit(loc + (key.name,), f"{path}.{key.name}", tab[key.name], key.table)

    for table in SCHEMA:
        value = d.get(table.name)
        if value is None:
            continue
        if table.form == "named":
            for name, tab in value.items():
                visit((table.name, name), f"{table.name}.{name}", tab, table)
        elif table.form == "list":
            for i, tab in enumerate(value):
                visit((table.name, i), f"{table.name}.{i}", tab, table)
        else:
            visit((table.name,), table.name, value, table)
    return out


def at(d, loc):
    for k in loc:
        d = d[k]
    return d


def keys_present(d):
    """(location of the entry, key path, Key) of every non-table key given in scene dict d."""
    out = []
    for loc, path, table, variant in entries(d):
        tab = at(d, loc)
        for key in table.keys_of(variant):
            if key.name in tab and key.type != "table":
                out.append((loc, f"{path}.{key.name}", key))
    return out


def nodes_of(d) -> dict:
    return {b["name"]: b["elements"] + 1 for b in d["beams"]}


def free_dofs(d) -> int:
    """6 per node, less the supported ones and the joints' constraints (all examples' supports fix
    every dof of their node)."""
    n = sum(nodes_of(d).values())
    fixed = sum(6 if s["fix"] == "all" else len(s["fix"]) for s in d.get("supports", []))
    return 6 * n - fixed - sum(CONSTRAINTS[j["kind"]] for j in d.get("joints", []))


# wrong types for each value type of the schema (every one refused by its type alone)
WRONG = {
    "string": [1, True, ["x"], {"a": 1}], "choice": [1, True, ["x"]], "bool": ["true", 1, [True]],
    "int": ["8", 2.5, True, [8], {"a": 1}], "number": ["1.0", True, [1.0], {"a": 1}],
    "array": ["x", True, {"a": 1}], "vector": ["x", True, {"a": 1}], "history": ["x", True],
    "per_ply": ["0.025", True, {"a": 1}], "ref": [1, True, ["x"]], "refs": [1, "x", [1]],
    "ref_or_refs": [1, True, []], "node": [1, True, ["x:start"]], "node_or_ground": [1, True],
    "dofs": [1, True, "ux", ["ux", 1], []], "choices": ["tsai_wu", 1, [1]],
}


def _flat(v, index=()):
    """(index, number) of every number in nested lists."""
    if isinstance(v, list):
        return [x for i, e in enumerate(v) for x in _flat(e, index + (i,))]
    return [(index, v)]


def _set_at(v, index, value):
    for i in index[:-1]:
        v = v[i]
    v[index[-1]] = value


# ----------------------------------------------------------------------------------------------
# The mutations: each returns the key path the message must name
# ----------------------------------------------------------------------------------------------


def delete_required(draw, d):
    sites = [(loc, path, name) for loc, path, table, variant in entries(d)
             for name in table.required_of(variant) + ((table.tag,) if table.variants
                                                       and table.tag_default is None else ())
             if name in at(d, loc)]
    loc, path, name = draw(st.sampled_from(sites))
    del at(d, loc)[name]
    return f"{path}.{name}"


def wrong_type(draw, d):
    loc, path, key = draw(st.sampled_from(keys_present(d)))
    at(d, loc)[key.name] = copy.deepcopy(draw(st.sampled_from(WRONG[key.type])))
    return path


def not_finite(draw, d):
    loc, path, key = draw(st.sampled_from(keys_present(d)))
    bad = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    tab = at(d, loc)
    if isinstance(tab[key.name], list) and draw(st.booleans()):
        index, _ = draw(st.sampled_from(_flat(tab[key.name])))  # one entry of an array
        _set_at(tab[key.name], index, bad)
    else:
        tab[key.name] = bad
    return path


def below_range(draw, d):
    sites = [(loc, path, key) for loc, path, key in keys_present(d)
             if key.type in ("number", "int") and key.lo is not None or key.type == "per_ply"]
    loc, path, key = draw(st.sampled_from(sites))
    lo = 0.0 if key.type == "per_ply" else key.lo
    below = draw(st.sampled_from([lo - 1.0, lo - 1e9] + ([lo] if key.lo_open or key.type == "per_ply"
                                                        else [])))
    at(d, loc)[key.name] = int(below) if key.type == "int" else below
    return path


def string_entry(draw, d):
    sites = [s for s in keys_present(d) if isinstance(at(d, s[0])[s[2].name], list)
             and s[2].type in ("array", "vector", "history", "per_ply")]
    loc, path, key = draw(st.sampled_from(sites))
    value = at(d, loc)[key.name]
    index, x = draw(st.sampled_from(_flat(value)))
    _set_at(value, index, draw(st.sampled_from([str(x), "0", "", "nan"])))
    return path


def wrong_length(draw, d):
    sites = [s for s in keys_present(d) if s[2].shape in ((3,), (None, 3)) or s[2].type == "per_ply"]
    loc, path, key = draw(st.sampled_from(sites))
    tab = at(d, loc)
    if key.type == "per_ply":  # a list of thicknesses, not one per ply
        tab[key.name] = [0.01] * (len(tab["angles"]) + draw(st.sampled_from([-1, 1, 5])))
    elif key.shape == (3,):
        tab[key.name] = draw(st.sampled_from([tab[key.name][:2], tab[key.name] + [0.0], []]))
    else:  # one point of a polyline with 2 or 4 coordinates
        i = draw(st.integers(0, len(tab[key.name]) - 1))
        tab[key.name][i] = draw(st.sampled_from([tab[key.name][i][:2], tab[key.name][i] + [1.0]]))
    return path


def unknown_reference(draw, d):
    sites = [s for s in keys_present(d) if s[2].type in ("ref", "node", "node_or_ground")]
    loc, path, key = draw(st.sampled_from(sites))
    if key.type == "ref":
        bad = draw(st.sampled_from(["nope", "", key.ref]))
    else:
        beam, n = draw(st.sampled_from(sorted(nodes_of(d).items())))
        bad = draw(st.sampled_from(["nope:start", f"{beam}:{n}", f"{beam}:{-n - 1}", f"{beam}:middle",
                                    beam, "ground:0", f"{beam}:1.5"]))
    at(d, loc)[key.name] = bad
    return path


def unknown_key(draw, d):
    loc, path, _, _ = draw(st.sampled_from(entries(d)))
    name = draw(st.sampled_from(["bogus", "Width", "e1", "elements_", "x y"]))
    at(d, loc)[name] = draw(st.sampled_from([1, "x", [1.0]]))
    return f"{path}.{name}"


def beam_name(draw, d):
    i = draw(st.integers(0, len(d["beams"]) - 1))
    earlier = [b["name"] for b in d["beams"][:i]]  # a name taken already
    d["beams"][i]["name"] = draw(st.sampled_from(["", "a:b", "ground"] + earlier))
    return f"beams.{i}.name"


def too_large(draw, d):
    """Counts that no machine runs: refused by the size check with the key named."""
    kind = d.get("analysis", {}).get("kind", "static")
    choices = ["elements", "modes"] + (["dt"] if kind == "dynamic" else ["steps"])
    what = draw(st.sampled_from(choices))
    if what == "elements":
        i = draw(st.integers(0, len(d["beams"]) - 1))
        d["beams"][i]["elements"] = draw(st.sampled_from([10**9, 2**31, 10**30]))
        return f"beams.{i}.elements"
    if what == "modes":
        d["analysis"] = {"kind": "modal", "modes": free_dofs(d) + draw(st.sampled_from([1, 7, 10**6]))}
        d.pop("output", None)  # failure indices need a loaded state
        return "analysis.modes"
    if what == "steps":  # 2e9 stored steps: terabytes; 1e12: more than a run counts
        d["analysis"]["steps"] = draw(st.sampled_from([2 * 10**9, 10**12]))
        return "analysis.steps"
    d["analysis"]["dt"] = d["analysis"]["t_end"] / draw(st.sampled_from([1e9, 1e12, 1e300]))
    return "analysis.dt"


def wrong_table(draw, d):
    """A whole table or entry of the wrong kind."""
    name = draw(st.sampled_from([k for k in d if k != "title"]))
    d[name] = draw(st.sampled_from([1, "x", [1], True]))
    return name


MUTATIONS = [delete_required, wrong_type, not_finite, below_range, string_entry, wrong_length,
             unknown_reference, unknown_key, beam_name, too_large, wrong_table]


@st.composite
def malformed(draw):
    name = draw(st.sampled_from(sorted(EXAMPLES)))
    d = copy.deepcopy(EXAMPLES[name])
    mutation = draw(st.sampled_from(MUTATIONS))
    return name, mutation.__name__, d, mutation(draw, d)


def names_the_key(message: str, key: str) -> bool:
    """The key path, or (for a rule between keys of one entry) the entry's path and the key."""
    entry, _, name = key.rpartition(".")
    return key in message or bool(entry and message.startswith(entry) and f"`{name}`" in message)


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz") / "scene.toml"


# The command line (argument parsing, the compilation cache set-up) costs about 10 ms a call here,
# the parse about 1 ms: the command line on 200 scenes, the parser on 2000.
@settings(max_examples=200, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(case=malformed())
def test_check_refuses_malformed_scenes_naming_the_key(case, scene_file, capsys):
    example, mutation, d, key = case
    scene_file.write_text(toml_text(d))
    status = cli.main(["check", str(scene_file)])  # any other exception fails the test here
    out = capsys.readouterr()
    where = f"{example} / {mutation}: {key}"
    assert status == 2, f"{where}: exit status {status}\n{out.out}{out.err}"
    assert out.out == "" and "Traceback" not in out.err, where
    assert out.err.startswith("beamjax check: invalid scene: ") and out.err.count("\n") == 1, out.err
    assert names_the_key(out.err.removeprefix("beamjax check: invalid scene: "), key), f"{where}: {out.err}"


@settings(max_examples=2000, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(case=malformed())
def test_load_scene_refuses_malformed_scenes_naming_the_key(case):
    example, mutation, d, key = case
    with pytest.raises(SceneError) as info:  # any other exception fails the test here
        load_scene(d)
    assert names_the_key(str(info.value), key), f"{example} / {mutation}: {key}: {info.value}"


# ----------------------------------------------------------------------------------------------
# Warnings and refusals with their numbers
# ----------------------------------------------------------------------------------------------


def _check(tmp_path, capsys, d):
    path = tmp_path / "scene.toml"
    path.write_text(toml_text(d))
    status = cli.main(["check", str(path)])
    return status, capsys.readouterr()


def test_check_warns_about_many_time_steps_and_refuses_too_many(tmp_path, capsys):
    d = copy.deepcopy(EXAMPLES["bipendulum"])
    d["analysis"]["dt"] = 1e-6  # 2,000,000 steps, stored every 1,000,000th: runs, but long
    d["output"] = {"every": 1_000_000}
    status, out = _check(tmp_path, capsys, d)
    assert status == 0 and out.out.startswith("OK\n")
    assert out.err == ("beamjax check: warning: analysis.dt: 2,000,000 time steps (t_end / dt = 2.0 / "
                       f"1e-06), more than {schema.STEP_WARNING:,}: the run will be long; a larger dt "
                       "or a shorter t_end shortens it\n")
    d["analysis"]["dt"] = 1e-9  # 2e9 steps, every one stored: terabytes
    del d["output"]
    status, out = _check(tmp_path, capsys, d)
    assert status == 2 and out.out == ""
    assert re.match(r"beamjax check: invalid scene: analysis\.dt: the solve needs an estimated "
                    r"[\d.]+ TB of memory \(stored results [\d.]+ TB \(2,000,000,001 steps x 18 nodes\), "
                    r"solver states [\d.]+ TB \(2,000,000,000 steps: analysis\.dt = 1e-09, t_end = 2\.0\), "
                    r"matrices [\d.]+ kB \(120 unknowns, half-bandwidth 2; the largest beam: "
                    r"beams\.0\.elements = 8\)\), more than the [\d.]+ [kMGT]?B available on this machine; "
                    r"store fewer steps", out.err), out.err


def test_modes_above_the_free_dofs_are_refused_by_check_and_run(tmp_path, capsys):
    d = copy.deepcopy(EXAMPLES["bipendulum"])
    d["analysis"] = {"kind": "modal", "modes": 1000}
    assert free_dofs(d) == 98  # 18 nodes x 6 less two hinges of 5 constraints
    for command in ("check", "run"):
        path = tmp_path / "scene.toml"
        path.write_text(toml_text(d))
        assert cli.main([command, str(path)]) == 2
        out = capsys.readouterr()
        assert out.out == "" and out.err == (
            f"beamjax {command}: invalid scene: analysis.modes: 1000 is more than the 98 free degrees "
            "of freedom of this model (18 nodes x 6 = 108, less 10 supported or constrained by "
            "joints); need 1 <= modes <= 98\n")
