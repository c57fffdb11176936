"""Every scene in examples/ validates (`beamjax check`) and solves (new examples are picked up
automatically). Dynamic examples run as a shortened copy (t_end = 0.05) through the README command
`beamjax run SCENE -o R.h5 --plot R.png`, to keep the test fast."""

import tomllib

import numpy as np
import pytest

import shared

import beamjax.cli as cli
from beamjax.api import solve
from beamjax.io.hdf5 import read_results
from beamjax.scene import load_scene

EXAMPLES = sorted(shared.EXAMPLES.glob("*.toml"))
SHORT_T_END = 0.05


def test_there_are_examples():
    names = {p.name for p in EXAMPLES}
    assert {"paper_box.toml", "bipendulum.toml"} <= names


def shortened(path) -> dict:
    """A dynamic example with t_end = SHORT_T_END and the paper's iteration matrix (it compiles
    about a third faster; the converged steps are the same, docs/formulation.md §7)."""
    d = tomllib.loads(path.read_text())
    d["analysis"]["t_end"] = SHORT_T_END
    d["analysis"]["iteration_matrix"] = "paper"
    return d


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_checks_and_solves(path, capsys, tmp_path):
    assert cli.main(["check", str(path)]) == 0
    assert capsys.readouterr().out.startswith("OK\n")
    if load_scene(path).analysis_kind != "dynamic":
        results = solve(load_scene(path))
    else:
        scene = load_scene(shortened(path))
        short = tmp_path / path.name
        short.write_text(scene.to_toml())
        h5, png = tmp_path / "r.h5", tmp_path / "r.png"
        assert cli.main(["run", str(short), "-o", str(h5), "--plot", str(png)]) == 0
        out = capsys.readouterr().out
        n = round(SHORT_T_END / float(scene.get("analysis.dt")))
        assert f"solve: success: integrated {n} steps" in out and "energy balance" in out
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        results = read_results(h5)
        assert results.n_steps == n // scene.output_every + 1
        model = scene.build_model()
        for (a, b), joint in zip(model.joint_nodes, scene.structure["joints"]):
            # every joint of the examples joins coincident nodes (or a node to its ground point)
            X = np.asarray(model.X)
            xb = _node_positions(results, model, b)
            xa = X[b] if a < 0 else _node_positions(results, model, a)
            assert np.max(np.abs(xa - xb)) < 1e-8 * np.max(np.abs(X)), joint
        K = results["energy/kinetic"]
        E = K + results["energy/strain"] + results["energy/potential"]
        assert K[-1] > 0 and np.max(np.abs(E - E[0])) < 1e-2 * np.max(K)
    assert results.status == "success", results.message
    for key in results.keys():
        assert np.all(np.isfinite(results[key])), key


def _node_positions(results, model, node):
    """(T, 3) positions of a global node from the per-beam datasets."""
    for name, first, n in model.beam_ranges:
        if first <= node < first + n:
            return results[f"beams/{name}/x"][:, node - first]
    raise AssertionError(node)
