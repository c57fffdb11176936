"""Results of static solves: layout, the [output] subset, energies, failures, and the paper box
cantilever against an independent linear Timoshenko computation.

Solves compile the static step once per model structure; the tests share three structures (the
paper-box example, the two-beam scene below and its welded variant), so a run of this file
compiles three times.
"""

import tomllib

import jax
import numpy as np
import pytest

import shared

from beamjax.api import SolverError, solve
from beamjax.io.hdf5 import read_results
from beamjax.results import Results, results_from_static
from beamjax.scene import load_scene
from beamjax.solvers.static import solve_static

EXAMPLE = shared.EXAMPLES / "paper_box.toml"
P_A = 1000.0  # tip force on beam "a" (N, along z)


def two_beam_dict():
    """Two steel cantilevers (0.05 x 0.1 m, 2 m, 4 elements): "a" with a tip force whose history is
    linear in three points (so a test can replace it), "b" with a distributed force; [output]
    keeps every 2nd step of beam "a" only; chunks of 3 load steps. Shared by test_io.py, test_cli.py and
    test_api_resume.py."""
    return {
        "title": "two cantilevers",
        "materials": {"steel": {"kind": "isotropic", "E": 2.1e11, "nu": 0.3, "density": 7850.0}},
        "sections": {"bar": {"shape": "rectangle", "width": 0.05, "height": 0.1,
                             "material": "steel"}},
        "beams": [
            {"name": "a", "points": [[0, 0, 0], [2, 0, 0]], "elements": 4, "section": "bar"},
            {"name": "b", "points": [[0, 1, 0], [2, 1, 0]], "elements": 4, "section": "bar"},
        ],
        "supports": [{"at": "a:start", "fix": "all"}, {"at": "b:start", "fix": "all"}],
        "loads": [
            {"kind": "force", "at": "a:end", "value": [0, 0, P_A],
             "history": [[0, 0], [0.5, 0.5], [1, 1]]},
            {"kind": "distributed_force", "beam": "b", "value": [0, 0, -500.0]},
        ],
        "analysis": {"steps": 10, "chunk": 3},
        "output": {"every": 2, "beams": ["a"]},
    }


def failing_scene():
    """The two-beam scene with a load history that turns non-finite past load factor 0.5: load
    steps 1-4 converge, step 5 fails after the step cuts (values a TOML scene cannot hold; set()
    does not validate)."""
    return load_scene(two_beam_dict()).set(
        "loads.0.history", np.array([[0.0, 0.0], [0.5, 0.5], [1.0, np.nan]]))


def linear_timoshenko_tip(EI, GA, L, n, P):
    """Tip deflection of a cantilever of n two-node Timoshenko elements with one-point (reduced)
    integration of bending and shear, as in beamjax (independent NumPy implementation)."""
    l = L / n
    K = np.zeros((2 * n + 2, 2 * n + 2))
    for e in range(n):
        Bb = np.array([0.0, -1.0 / l, 0.0, 1.0 / l])      # curvature θ'
        Bs = np.array([-1.0 / l, 0.5, 1.0 / l, 0.5])      # shear w' + θ at the midpoint
        K[2 * e:2 * e + 4, 2 * e:2 * e + 4] += l * (EI * np.outer(Bb, Bb) + GA * np.outer(Bs, Bs))
    f = np.zeros(2 * n + 2)
    f[-2] = P
    return np.linalg.solve(K[2:, 2:], f[2:])[-2]


def test_paper_box_cantilever_against_linear_beam_theory():
    scene = load_scene(EXAMPLE)
    results = solve(scene)
    assert results.status == "success"
    D = np.asarray(scene.sections()["box"].stiffness())
    F, M, L, n = 1e5, 1e5, 10.0, 16
    u = results["beams/cantilever/x"][-1, -1] - results["beams/cantilever/X"][-1]
    theta = results["beams/cantilever/rotation"][-1, -1]
    # bending in x-z: EI2 = D_11 (κ2), shear along E3: GA3 = D_44; linear reference 2.02530e-2 m
    w_ref = linear_timoshenko_tip(D[1, 1], D[4, 4], L, n, F)
    np.testing.assert_allclose(w_ref, 2.02530e-2, rtol=1e-5)
    np.testing.assert_allclose(u[2], w_ref, rtol=1e-4)  # geometric nonlinearity ~ (δ/L)^2
    # twist under the tip torque: θ_x = M L / GJ, GJ = D_55 (uncoupled box, one-point rule exact)
    np.testing.assert_allclose(theta[0], M * L / D[5, 5], rtol=1e-4)
    # second-order foreshortening of a cantilever with a cubic deflection: u_x = -(3/5) δ² / L
    np.testing.assert_allclose(u[0], -0.6 * u[2] ** 2 / L, rtol=2e-2)
    # Clapeyron: strain energy = half the work of the loads; potential = -(dead force) · u
    np.testing.assert_allclose(results["energy/strain"][-1], 0.5 * (F * u[2] + M * theta[0]),
                               rtol=1e-4)
    np.testing.assert_allclose(results["energy/potential"][-1], -F * u[2], rtol=1e-12)
    np.testing.assert_allclose(results["time"], np.linspace(0, 1, 6), atol=1e-15)
    np.testing.assert_array_equal(results["solver/iterations"][0], 0)
    assert np.all(results["solver/residual"] <= 1e-10)


def test_layout_output_subset_and_energies():
    scene = load_scene(two_beam_dict())
    results = solve(scene)
    assert results.keys() == ["beams/a/X", "beams/a/rotation", "beams/a/x", "energy/potential",
                              "energy/strain", "solver/iterations", "solver/residual", "time"]
    assert results.beams == ("a",) and results.n_steps == 6
    np.testing.assert_allclose(results["time"], [0, 0.2, 0.4, 0.6, 0.8, 1.0], atol=1e-15)
    assert results["beams/a/x"].shape == (6, 5, 3) and results["beams/a/X"].shape == (5, 3)
    np.testing.assert_allclose(results["beams/a/X"][:, 0], [0, 0.5, 1, 1.5, 2])
    np.testing.assert_array_equal(results["beams/a/x"][0], results["beams/a/X"])
    # tip deflection of a: linear Timoshenko, 4 elements, solid map EI = E b h^3/12, GA = G b h
    E, G, b, h = 2.1e11, 2.1e11 / 2.6, 0.05, 0.1
    w_ref = linear_timoshenko_tip(E * b * h**3 / 12, G * b * h, 2.0, 4, P_A)
    np.testing.assert_allclose(results["beams/a/x"][-1, -1, 2], w_ref, rtol=1e-4)
    # linear elasticity: U = -V/2 (V includes the distributed load on b) and U ∝ t²
    U, V, t = results["energy/strain"], results["energy/potential"], results["time"]
    np.testing.assert_allclose(U[1:], -0.5 * V[1:], rtol=1e-3)
    np.testing.assert_allclose(U[1:], U[-1] * t[1:] ** 2, rtol=1e-3)
    assert results.status == "success" and "converged in 10 load steps" in results.message
    assert results.analysis == "static" and results.precision == "float64"
    assert results.compile_seconds >= 0 and results.run_seconds > 0
    assert 'name = "a"' in results.scene  # the scene's TOML travels with the results


def test_results_from_static_equals_the_streamed_results():
    scene = load_scene(two_beam_dict())
    model = scene.build_model()
    solution = solve_static(model, scene.static_settings())
    streamed = solve(scene)
    subset = results_from_static(solution, model, beams=["a"], every=2)
    assert subset.keys() == streamed.keys()
    for k in subset.keys():
        np.testing.assert_array_equal(subset[k], streamed[k], err_msg=k)
    full = results_from_static(solution, model)
    assert full.beams == ("a", "b") and full.n_steps == 11
    first, n = model.beam_range("b")
    np.testing.assert_allclose(full["beams/b/x"], np.asarray(model.X)[first:first + n]
                               + solution.q[:, first:first + n, :3], rtol=0, atol=0)
    np.testing.assert_array_equal(full["beams/b/rotation"], solution.q[:, first:first + n, 3:])


def test_solver_failure_keeps_the_converged_steps():
    scene = failing_scene()
    with pytest.raises(SolverError) as info:
        solve(scene)
    msg = str(info.value)
    assert msg.startswith("load step 5 of 10 failed at load factor 0.5")
    assert "residual history" in msg and "3 stored steps up to the failure are kept." in msg
    res = info.value.results
    assert res.status == "failed" and res.n_steps >= 3
    np.testing.assert_allclose(res["time"][:3], [0.0, 0.2, 0.4], atol=1e-15)
    assert np.all(res["time"] < 0.5) and np.all(np.isfinite(res["beams/a/x"]))
    quiet = solve(scene, throw=False)
    assert quiet.status == "failed" and quiet.message == res.message
    np.testing.assert_array_equal(quiet["time"], res["time"])


def test_results_container():
    data = {"time": np.zeros(2), "beams/a/x": np.zeros((2, 3, 3)), "beams/a/X": np.zeros((3, 3))}
    r = Results(data=data, status="success", message="ok")
    assert r.keys() == ["beams/a/X", "beams/a/x", "time"] and "time" in r and r.n_steps == 2
    with pytest.raises(KeyError, match="'beams/b/x' is not in these results; available: beams/a/X"):
        r["beams/b/x"]
    assert len(jax.tree_util.tree_leaves(r)) == 3  # arrays are leaves, attributes are static
    doubled = jax.tree_util.tree_map(lambda a: a + 1, r)
    assert doubled.status == "success" and float(doubled["time"][0]) == 1.0
    assert r.attrs()["status"] == "success"


def welded_dict(P=P_A):
    """One 2 m steel cantilever (0.05 x 0.1 m) made of two 1 m beams of 4 elements joined by a weld
    at coincident nodes, clamped at the start, a tip force P along z."""
    d = two_beam_dict()
    d["beams"] = [
        {"name": "a", "points": [[0, 0, 0], [1, 0, 0]], "elements": 4, "section": "bar"},
        {"name": "b", "points": [[1, 0, 0], [2, 0, 0]], "elements": 4, "section": "bar"},
    ]
    d["supports"] = [{"at": "a:start", "fix": "all"}]
    d["joints"] = [{"kind": "weld", "a": "a:end", "b": "b:start"}]
    d["loads"] = [{"kind": "force", "at": "b:end", "value": [0, 0, P]}]
    d["analysis"] = {"steps": 2}
    del d["output"]
    return d


def test_static_weld_transmits_the_tip_load(tmp_path):
    """The welded pair bends like one cantilever of 8 elements, and the weld carries the shear P
    and the bending moment P · 1 m (its multipliers: position rows kλ = the force on beam b's
    start reversed, −Bᵀkλ being the joint's force on node B)."""
    path = tmp_path / "weld.h5"
    results = solve(load_scene(welded_dict()), output=path)
    E, G, b, h = 2.1e11, 2.1e11 / 2.6, 0.05, 0.1
    w_ref = linear_timoshenko_tip(E * b * h**3 / 12, G * b * h, 2.0, 8, P_A)
    np.testing.assert_allclose(results["beams/b/x"][-1, -1, 2], w_ref, rtol=1e-4)
    np.testing.assert_allclose(results["beams/a/x"][:, -1], results["beams/b/x"][:, 0],
                               rtol=0, atol=1e-12)
    f = results["joints/0/force"]
    assert f.shape == (3, 6)  # reference state + 2 load steps; 3 position + 3 rotation rows
    np.testing.assert_array_equal(f[0], 0.0)
    # position rows: the shear P (z) at full load, P/2 at half; no axial force (to (δ/L)^2)
    np.testing.assert_allclose(f[1:, 2], [P_A / 2, P_A], rtol=1e-6)
    assert np.max(np.abs(f[1:, :2])) < 1e-3 * P_A
    # rotation rows (e2·e3, e3·e1, e1·e2): the bending moment about y, P times the 1 m arm
    np.testing.assert_allclose(np.abs(f[-1, 4]), P_A * 1.0, rtol=1e-3)
    assert abs(f[-1, 3]) < 1e-6 * P_A and abs(f[-1, 5]) < 1e-6 * P_A
    back = read_results(path)
    np.testing.assert_array_equal(back["joints/0/force"], f)
    assert back.keys() == results.keys()


@pytest.mark.filterwarnings("ignore::FutureWarning")  # jax: float64 scattered into float32
def test_float32_static_solve_agrees_with_float64():
    d = tomllib.loads(EXAMPLE.read_text())
    d["analysis"]["precision"] = "float32"
    r32 = solve(load_scene(d))
    r64 = solve(load_scene(EXAMPLE))
    assert r32.precision == "float32" and r32["beams/cantilever/x"].dtype == np.float32
    u32 = r32["beams/cantilever/x"][-1, -1] - r32["beams/cantilever/X"][-1]
    u64 = r64["beams/cantilever/x"][-1, -1] - r64["beams/cantilever/X"][-1]
    np.testing.assert_allclose(u32[2], u64[2], rtol=1e-4)
