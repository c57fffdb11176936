"""Every notebook under notebooks/ runs (its code cells in order, in one namespace) in its quick mode
(``BEAMJAX_NOTEBOOK_QUICK=1``: small models), and its stated answers hold.

notebooks/ply_optimisation.ipynb holds the optimisation examples of issue 5 with known answers:
(a) the CAS-box twist optimum of a dense sweep recovered within 0.5°, (b) the minimum tip
deflection over four ply angles at every ply along the axis (within 1e-3 relative), (c) the
bi-pendulum's lateral excursion lowered by the optimiser."""

import json
import pathlib

import numpy as np
import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, monkeypatch):
    monkeypatch.setenv("BEAMJAX_NOTEBOOK_QUICK", "1")
    cells = json.loads(path.read_text())["cells"]
    ns = {"__name__": "__main__"}
    for cell in cells:
        if cell["cell_type"] == "code":
            exec(compile("".join(cell["source"]), f"{path.name}", "exec"), ns)
    if path.stem == "ply_optimisation":
        assert abs(float(ns["res_a"].x["theta"]) - ns["theta_sweep"]) < 0.5
        assert np.max(np.abs(ns["res_b"].x["laminates.skin.angles"])) < 2.0
        import beamjax

        zero = beamjax.solve(ns["cus"].set("laminates.skin.angles", np.zeros(4)))["beams/b/x"][-1, -1, 2] * 1e3
        assert abs(ns["res_b"].history[-1] / float(zero) - 1) < 1e-3
        assert ns["res_c"].history[-1] <= ns["res_c"].history[0]
