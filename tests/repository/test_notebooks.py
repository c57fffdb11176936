"""Every notebook under notebooks/ runs (its code cells in order, in one namespace) in its quick mode
(``BEAMJAX_NOTEBOOK_QUICK=1``: small models), its stated answers hold, and the committed file
holds the outputs of a full run (a reader sees them without running anything).

* notebooks/ply_optimisation.ipynb: (a) the CAS-box twist optimum of a dense sweep recovered within
  0.5°, (b) the minimum tip deflection over four ply angles at every ply along the axis (within
  1e-3 relative), (c) the bi-pendulum's lateral excursion lowered by the optimiser (in quick mode
  one forward-mode gradient of it, finite and nonzero).
* notebooks/tailoring.ipynb (examples/tailoring_cas_spar.toml): the constrained optimum of the
  bending–twist coupling (Tsai–Wu <= 1 under the design load, EI2 >= 2e9) equals the dense sweep's
  (2° grid, the edge of the feasible interval by quadratic interpolation) within an eighth of the
  grid spacing, with the strength constraint active and the stiffness constraint not."""

import json

import numpy as np
import pytest

import shared

NOTEBOOKS = sorted((shared.ROOT / "notebooks").glob("*.ipynb"))


@pytest.mark.slow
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

        zero = beamjax.solve(ns["cus"].set("laminates.skin.angles", np.zeros(4)))
        zero = zero["beams/b/x"][-1, -1, 2] * 1e3
        assert abs(ns["res_b"].history[-1] / float(zero) - 1) < 1e-3
        grad = np.asarray(ns["grad_c"]["laminates.skin.angles"])  # quick mode: one gradient of (c)
        assert np.isfinite(float(ns["value_c"])) and np.all(np.isfinite(grad)) and np.max(np.abs(grad)) > 0
    if path.stem == "tailoring":
        out = ns["out"]
        assert out.converged, out.message
        assert abs(ns["theta_opt"] - ns["theta_sweep"]) < 0.25
        assert ns["thetas"][ns["i"]] <= ns["theta_sweep"] <= ns["thetas"][ns["i"] + 1]
        assert out.active["Tsai-Wu"] and not out.active["EI2"]
        assert abs(out.constraints["Tsai-Wu"]) < 1e-5 and out.constraints["EI2"] < 0
        assert not ns["feasible"][np.argmin(ns["twist"])]  # the unconstrained peak is infeasible
        assert out.history[out.runs[out.best].best] <= ns["twist"][ns["i"]] + 1e-9


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_holds_the_outputs_of_a_full_run(path):
    """Every code cell was executed (in order) and the plots are stored as images."""
    cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    counts = [c.get("execution_count") for c in cells]
    assert all(isinstance(n, int) for n in counts) and counts == sorted(counts), counts
    for c in cells:
        assert not any(o.get("output_type") == "error" for o in c["outputs"]), "".join(c["source"])[:80]
        if "plt." in "".join(c["source"]) or "subplots" in "".join(c["source"]):
            assert any("image/png" in o.get("data", {}) for o in c["outputs"]), "".join(c["source"])[:80]
