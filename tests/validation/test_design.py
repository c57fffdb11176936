"""Gradients through the solvers, optimisation and sweeps: `beamjax.design`.

Every derivative is checked against central finite differences of the same solve (an independent
computation: no derivative code involved). FD steps, chosen where truncation (∝ h²) and round-off
(∝ eps·|f|/h) errors balance for these smooth responses: ply angles h = 1e-3 degrees, ply
thickness h = 1e-6 m (relative 4e-5), loads h = 1e-4 relative.

Compiles: the CAS-box static program (its value, jacrev and jvp) and a sharded sweep in a
subprocess; the transient gradient is its own module (tests/validation/test_design_dynamic.py), the
optimisation examples run in tests/repository/test_notebooks.py.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import shared

import beamjax
from beamjax.design import Variable, grid, optimize, sweep, value_and_grad
from beamjax.design.optimize import _space
from beamjax.scene import SceneError, load_scene

EGLASS = shared.EGLASS_TABLE


def box_scene(walls=True, elements=8, force=(0.0, 0.0, 2.0e5), steps=2):
    """A 10 m composite box cantilever (b = h = 1, four 0.025 m plies per wall) under a tip force.
    ``walls``: CAS lay-up (laminate "plus" on top and left, "minus" on bottom and right), else one
    laminate "skin" on every wall."""
    if walls:
        laminates = {"plus": {"material": "eglass", "angles": [30.0] * 4, "thickness": 0.025},
                     "minus": {"material": "eglass", "angles": [-30.0] * 4, "thickness": 0.025}}
        section = {"shape": "box", "width": 1.0, "height": 1.0,
                   "walls": {"top": "plus", "left": "plus", "bottom": "minus", "right": "minus"}}
    else:
        laminates = {"skin": {"material": "eglass", "angles": [30.0, -20.0, 40.0, -50.0], "thickness": 0.025}}
        section = {"shape": "box", "width": 1.0, "height": 1.0, "laminate": "skin"}
    return load_scene({
        "materials": {"eglass": EGLASS}, "laminates": laminates, "sections": {"box": section},
        "beams": [{"name": "b", "points": [[0, 0, 0], [10, 0, 0]], "elements": elements, "section": "box"}],
        "supports": [{"at": "b:start", "fix": "all"}],
        "loads": [{"kind": "force", "at": "b:end", "value": list(force)}],
        "analysis": {"kind": "static", "steps": steps},
    })


def tip_response(results):
    """(tip deflection u_z, tip twist θ_x) of beam "b"."""
    x = results["beams/b/x"][-1, -1]
    return jnp.stack([x[2], results["beams/b/rotation"][-1, -1, 0]])


@pytest.fixture(scope="module")
def cas():
    scene = box_scene()

    def response(x):  # x: the 8 ply angles, plus then minus
        s = scene.set("laminates.plus.angles", x[:4]).set("laminates.minus.angles", x[4:])
        return tip_response(beamjax.solve(s))

    x0 = jnp.array([30.0, 25.0, 35.0, 30.0, -30.0, -28.0, -33.0, -30.0])
    return scene, jax.jit(response), x0


def central_differences(f, x, h):
    cols = []
    for i in range(x.shape[0]):
        e = jnp.zeros_like(x).at[i].set(h)
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def test_static_gradients_wrt_all_ply_angles_match_finite_differences(cas):
    scene, f, x0 = cas
    J = np.asarray(jax.jit(jax.jacrev(f))(x0))
    fd = central_differences(f, x0, 1e-3)
    # forward mode: a directional derivative
    direction = jnp.linspace(-1.0, 1.0, 8)
    _, jvp = jax.jit(lambda x, d: jax.jvp(f, (x,), (d,)))(x0, direction)
    print("\nCAS box, d(tip u_z, tip twist)/d(ply angles) [per degree]:")
    for name, row, fd_row in zip(("u_z", "twist"), J, fd):
        print(f"  {name:5s} reverse {np.array2string(row, precision=4)}")
        print(f"  {'':5s} FD      {np.array2string(fd_row, precision=4)}")
    err = np.max(np.abs(J - fd), axis=1) / np.max(np.abs(fd), axis=1)
    print(f"  max relative difference per response: {err}")
    assert np.all(err < 1e-5)
    np.testing.assert_allclose(np.asarray(jvp), J @ np.asarray(direction), rtol=1e-10, atol=0)
    # the gradient is not trivially small: the plies matter for both responses
    assert np.all(np.max(np.abs(J), axis=1) > 1e-3 * np.abs(np.asarray(f(x0))))


def test_static_gradient_wrt_load_and_material(cas):
    """d(tip)/d(load magnitude) of a linear-ish response and d/dE1, against FD."""
    scene, _, _ = cas

    def g(p):
        s = scene.set("loads.0.value", jnp.array([0.0, 0.0, p[0]])).set("materials.eglass.E1", p[1])
        return tip_response(beamjax.solve(s))

    p0 = jnp.array([2.0e5, 53.78e9])
    J = np.asarray(jax.jit(jax.jacrev(g))(p0))
    gj = jax.jit(g)
    for i, h in enumerate((20.0, 53.78e9 * 1e-4)):
        e = jnp.zeros(2).at[i].set(h)
        fd = (np.asarray(gj(p0 + e)) - np.asarray(gj(p0 - e))) / (2 * h)
        assert np.max(np.abs(J[:, i] - fd)) < 1e-5 * np.max(np.abs(fd)), (i, J[:, i], fd)


def test_natural_frequency_gradients_wrt_ply_angles(cas):
    """d(first four natural frequencies)/d(all 8 ply angles) of the CAS box (modal analysis about
    the undeformed state): the eigenvalue derivative φᵀ(dK − λ dM)φ through `beamjax.solve`,
    against central FD (h = 1e-3°). The first two (flap and lead-lag bending, 8.758 and 8.774 Hz)
    are distinct, so each is a simple eigenvalue."""
    scene, _, x0 = cas
    d = scene.to_dict()
    d["analysis"], d["loads"] = {"kind": "modal", "modes": 4}, []
    modal = beamjax.load_scene(d)

    def freqs(x):
        s = modal.set("laminates.plus.angles", x[:4]).set("laminates.minus.angles", x[4:])
        return beamjax.solve(s)["modal/frequencies"]

    f = jax.jit(freqs)
    J = np.asarray(jax.jit(jax.jacrev(freqs))(x0))
    fd = central_differences(f, x0, 1e-3)
    err = np.max(np.abs(J - fd), axis=1) / np.max(np.abs(fd), axis=1)
    print(f"\nd(frequencies)/d(ply angles): frequencies {np.asarray(f(x0))} Hz, "
          f"max relative difference to FD per mode {err}")
    assert np.all(err < 1e-5)
    assert np.all(np.max(np.abs(J), axis=1) > 1e-4 * np.asarray(f(x0)))  # per degree: not trivial


def test_gradient_wrt_beam_geometry(cas):
    """d(tip u_z, tip twist)/d(beam length), the end point of the polyline moved along the axis:
    the nodes are differentiable functions of the points (central FD, h = 1e-4 m = 1e-5 L)."""
    scene, _, _ = cas

    def g(L):
        pts = jnp.stack([jnp.zeros(3), jnp.array([1.0, 0.0, 0.0]) * L])
        return tip_response(beamjax.solve(scene.set("beams.0.points", pts)))

    J = np.asarray(jax.jit(jax.jacrev(g))(10.0))
    gj, h = jax.jit(g), 1e-4
    fd = (np.asarray(gj(10.0 + h)) - np.asarray(gj(10.0 - h))) / (2 * h)
    print(f"\nd(tip u_z, twist)/dL: reverse {J}, FD {fd}")
    assert np.all(np.abs(J - fd) < 1e-5 * np.abs(fd))
    assert J[0] > 0  # a longer cantilever deflects more


def test_traced_solve_reports_its_status_and_refuses_a_file(cas, tmp_path):
    scene, _, _ = cas
    res = jax.jit(lambda a: beamjax.solve(scene.set("laminates.plus.angles", a)).data)(jnp.full(4, 30.0))
    assert bool(np.all(res["solver/converged"])) and res["time"].shape == (3,)
    eager = beamjax.solve(scene)
    np.testing.assert_allclose(res["beams/b/x"][-1], eager["beams/b/x"][-1], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="output"):
        jax.jit(lambda a: beamjax.solve(scene.set("laminates.plus.angles", a),
                                        output=tmp_path / "x.h5")["time"])(
            jnp.full(4, 30.0))


# ----------------------------------------------------------------------------------------------
# optimisation and sweeps (the optimisation examples (a)-(c) with known answers run, with their
# assertions, in tests/repository/test_notebooks.py: notebooks/ply_optimisation.ipynb in its quick mode)
# ----------------------------------------------------------------------------------------------

SHARDED_SWEEP = """
import jax, numpy as np, beamjax
from beamjax.design import sweep
assert len(jax.devices()) == 2, jax.devices()
scene = beamjax.load_scene({
    "sections": {"s": {"shape": "matrix", "classical": {"EA": 1e7, "GA2": 1e6, "GA3": 1e6, "GJ": 1e4,
                                                      "EI2": 2e4, "EI3": 3e4}, "mass": 1.0,
                       "inertia": [[2e-3, 0, 0], [0, 1e-3, 0], [0, 0, 1e-3]]}},
    "beams": [{"name": "b", "points": [[0, 0, 0], [2, 0, 0]], "elements": 4, "section": "s"}],
    "supports": [{"at": "b:start", "fix": "all"}],
    "loads": [{"kind": "force", "at": "b:end", "value": [0.0, 0.0, 10.0]}],
    "analysis": {"kind": "static", "steps": 1}})
P = np.linspace(1.0, 50.0, 7)
out = sweep(scene, {"loads.0.value": np.stack([0 * P, 0 * P, P], 1)})
assert out.devices == 2 and out.n_designs == 7, (out.devices, out.n_designs)
w = out.data["beams/b/x"][:, -1, -1, 2]
one = beamjax.solve(scene.set("loads.0.value", [0.0, 0.0, 50.0]))["beams/b/x"][-1, -1, 2]
assert abs(w[-1] - one) < 1e-12 * abs(one), (w[-1], one)
# the 2-node element with one-point integration, N = 4: PL^3/3EI (1 - 1/4N^2) + PL/GA, exactly
lin = P * 8 / (3 * 2e4) * (1 - 1 / 64) + P * 2 / 1e6
assert np.all(np.abs(w / lin - 1) < 5e-5), w / lin
# each device's 4 designs in groups of at most 3: two groups of 2, one after the other
grouped = sweep(scene, {"loads.0.value": np.stack([0 * P, 0 * P, P], 1)}, vector_batch=3)
for k, v in out.data.items():
    assert np.array_equal(grouped.data[k], v), k
print("SWEEP-OK", out.devices, w.tolist())
"""


def test_sweep_sharded_over_two_cpu_devices():
    """A sweep of 7 designs sharded over 2 CPU devices (a subprocess with
    --xla_force_host_platform_device_count=2; 7 is padded to 8) equals single solves, and the
    small-load tips follow the discrete closed form PL³/3EI (1 − 1/4N²) + PL/GA of the
    one-point-integrated 2-node element (N = 4 elements); solving each device's designs in
    groups (``vector_batch``) gives the same arrays."""
    import os
    import subprocess
    import sys

    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    env = dict(os.environ, XLA_FLAGS=flags)
    p = subprocess.run([sys.executable, "-c", SHARDED_SWEEP], env=env, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0 and "SWEEP-OK 2" in p.stdout, p.stdout + p.stderr


def test_value_and_grad_and_bad_inputs(cas):
    scene, f, x0 = cas
    vg = value_and_grad(scene, lambda r: r["beams/b/x"][-1, -1, 2], ["laminates.plus.angles"])
    v, g = vg({"laminates.plus.angles": x0[:4]})
    assert g["laminates.plus.angles"].shape == (4,)
    vf, gf = value_and_grad(scene, lambda r: r["beams/b/x"][-1, -1, 2], ["laminates.plus.angles"],
                            mode="forward")({"laminates.plus.angles": x0[:4]})
    np.testing.assert_allclose(gf["laminates.plus.angles"], g["laminates.plus.angles"], rtol=1e-10)
    assert float(vf) == pytest.approx(float(v), rel=1e-14)
    with pytest.raises(SceneError, match="laminates.nope.angles"):
        value_and_grad(scene, lambda r: 0.0, ["laminates.nope.angles"])
    with pytest.raises(SceneError, match="laminates.plus.angles"):
        sweep(scene, {"laminates.plus.angles": np.zeros((3, 5))})
    with pytest.raises(ValueError, match="vector_batch = 0"):
        sweep(scene, {"laminates.plus.angles": np.zeros((3, 4))}, vector_batch=0)
    with pytest.raises(ValueError, match="start"):
        optimize(scene, lambda r: 0.0, {"theta": (0, 1)}, design=lambda x: {})


def test_grid_is_an_outer_product():
    g = grid({"a": [1.0, 2.0], "b": [[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]})
    assert g["a"].shape == (6,) and g["b"].shape == (6, 2)
    np.testing.assert_array_equal(g["a"], [1, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(g["b"][:3, 0], [0, 2, 4])


# ----------------------------------------------------------------------------------------------
# the bounded optimiser: every accepted iterate feasible and better, periodic ply angles
# ----------------------------------------------------------------------------------------------

def paper_box(elements=4):
    """The box of examples/paper_box.toml (plies [45, -45, -45, 45]) with ``elements`` elements,
    under its tip force alone, one load step."""
    import tomllib

    data = tomllib.loads((shared.EXAMPLES / "paper_box.toml").read_text())
    data["beams"][0]["elements"] = elements
    data["loads"] = [ld for ld in data["loads"] if ld["kind"] == "force"]
    data["analysis"]["steps"] = 1
    return load_scene(data)


def tip_deflection(results):
    return results["beams/cantilever/x"][-1, -1, 2]


def test_ply_angles_are_periodic_and_a_box_of_one_period_bounds_nothing():
    x0 = {"laminates.skin.angles": jnp.array([90.0, -90.0, 45.0, 0.0]), "t": jnp.array(2.0),
          "laminates.core.angles": jnp.array([30.0])}
    space, z0 = _space(x0, {"laminates.skin.angles": Variable(-90, 90), "t": Variable(1.0, 5.0),
                            "laminates.core.angles": Variable(20.0, 60.0)})
    # flat order: the sorted names (core, skin, t). Ply angles over (-90, 90): unbounded,
    # period 1 in scaled units, reported in [-90, 90)
    np.testing.assert_array_equal(space.period, [0, 1, 1, 1, 1, 0])
    assert np.all(np.isinf(space.lower[1:5])) and np.all(np.isinf(space.upper[1:5]))
    x = space.to_x(z0)
    np.testing.assert_array_equal(x["laminates.skin.angles"], [-90.0, -90.0, 45.0, 0.0])
    np.testing.assert_allclose(space.to_x(space.wrap(z0 + 0.75))["laminates.skin.angles"], [45, 45, 0, -45])
    # a box narrower than the period is a real bound; a plain variable is scaled by its box
    np.testing.assert_allclose(space.lower[[0, 5]] * space.scale[[0, 5]], [20.0, 1.0])
    np.testing.assert_allclose(space.upper[[0, 5]] * space.scale[[0, 5]], [60.0, 5.0])
    with pytest.raises(ValueError, match="variables\\['t'\\]: bounds need lower < upper"):
        _space(x0, {"laminates.skin.angles": Variable(), "t": Variable(3.0, 1.0),
                    "laminates.core.angles": Variable()})
    with pytest.raises(ValueError, match="period"):
        _space(x0, {"laminates.skin.angles": Variable(period=-1.0), "t": Variable(),
                    "laminates.core.angles": Variable()})


def test_optimizer_never_worsens_and_finds_the_axial_layup_from_every_start():
    """Minimum tip deflection of the paper's box under a tip force over its four ply angles, box
    [-90, 90]: five starts at once — the balanced [45, -45, -45, 45] (on which a clipped L-BFGS
    returned [90, -90, -90, 90], 40 % worse than its start, as converged), a start on the bounds, the
    all-90° maximum and two random ones. Every accepted iterate lowers the objective; every run ends
    converged at the all-axial lay-up (mod 180°, within 0.1°) with the objective of that lay-up
    solved directly; the maximum is left (an escape) and still ends at the minimum."""
    scene = paper_box()
    rng = np.random.default_rng(7)
    starts = np.concatenate([[[45.0, -45.0, -45.0, 45.0], [90.0, 0.0, -90.0, 45.0], [90.0] * 4],
                             rng.uniform(-90, 90, size=(2, 4))])
    out = optimize(scene, tip_deflection, {"laminates.skin.angles": (-90, 90)},
                   starts={"laminates.skin.angles": starts})
    axial = float(tip_deflection(beamjax.solve(scene.set("laminates.skin.angles", np.zeros(4)))))
    print(f"\noptimum {axial:.8g} (all-axial lay-up, solved directly); {out.message}")
    assert len(out.runs) == 5
    for k, run in enumerate(out.runs):
        angles = run.x["laminates.skin.angles"]
        print(f"  start {np.round(starts[k], 2)}: {len(run.history) - 1} iterations, {run.evaluations} "
              f"evaluations, {run.escapes} escapes -> {np.round(angles, 5)}; {run.message}")
        assert np.all(np.diff(run.history) < 0), run.history
        assert run.converged, run.message
        assert np.all((angles >= -90) & (angles < 90))
        assert np.max(np.abs((angles + 90) % 180 - 90)) < 0.1
        assert run.history[-1] == pytest.approx(axial, rel=1e-9)
    assert out.runs[2].history[0] > out.runs[0].history[0] and out.runs[2].escapes >= 1
    assert out.converged and out.history[-1] == min(r.history[-1] for r in out.runs)
    np.testing.assert_array_equal(out.scene.get("laminates.skin.angles"), out.x["laminates.skin.angles"])


def test_optimizer_reports_a_maximum_it_may_not_leave():
    """From the all-90° maximum (unbounded angles) with no escape allowed, the run reports a
    stationary point that is not a minimum, not converged, and keeps its start (a real bound held
    exactly is tested through the CLI, tests/unit/test_cli.py)."""
    top = paper_box(elements=2).set("laminates.skin.angles", np.full(4, 90.0))
    stuck = optimize(top, tip_deflection, {"laminates.skin.angles": None}, max_escapes=0)
    assert not stuck.converged and "not a minimum" in stuck.message, stuck.message
    assert len(stuck.history) == 1
    np.testing.assert_array_equal(stuck.x["laminates.skin.angles"], [-90.0] * 4)


def test_optimizer_rejects_bad_settings():
    scene = paper_box(elements=2)
    for kwargs, match in (({"starts": 0}, "starts"), ({"max_steps": -1}, "max_steps"),
                          ({"gtol": -1.0}, "gtol"),
                          ({"starts": {"laminates.skin.angles": np.zeros((2, 3))}}, "starts"),
                          ({"initial_step": 0.0}, "initial_step")):
        with pytest.raises(ValueError, match=match):
            optimize(scene, tip_deflection, {"laminates.skin.angles": (-90, 90)}, **kwargs)
    with pytest.raises(ValueError, match="variables"):
        optimize(scene, tip_deflection, {"laminates.skin.angles": (-90,)})
    from beamjax.design import Constraint

    for bad, match in ((Constraint(tip_deflection), r"constraints\[0\]: give exactly one of upper and lower"),
                       (Constraint(tip_deflection, upper=1.0, lower=0.0), "exactly one of upper and lower"),
                       (Constraint(tip_deflection, upper=1.0, scale=0.0), r"constraints\[0\]: scale"),
                       (lambda r: 0.0, r"constraints\[0\]: expected a beamjax.design.Constraint")):
        with pytest.raises(ValueError, match=match):
            optimize(scene, tip_deflection, {"laminates.skin.angles": (-90, 90)}, constraints=[bad])


def test_frequency_constraint_through_a_modal_solve_of_the_same_design():
    """Maximise a cantilever's static tip deflection over EI2 in [1e4, 5e4] subject to a lowest
    natural frequency >= f_min, read from a modal solve of the same design (Constraint(analysis=
    "modal")): the optimum is the softest design whose first frequency equals f_min (f ∝ sqrt(EI2)
    almost: here f_min is the frequency at EI2 = 2e4 times sqrt(1.2)). The result is checked by
    solving the modal scene at the optimum."""
    from beamjax.design import Constraint

    base = {"sections": {"s": {"shape": "matrix", "classical": {"EA": 1e7, "GA2": 1e6, "GA3": 1e6, "GJ": 1e4,
                                                              "EI2": 2e4, "EI3": 3e4}, "mass": 1.0,
                               "inertia": [[2e-3, 0, 0], [0, 1e-3, 0], [0, 0, 1e-3]]}},
            "beams": [{"name": "b", "points": [[0, 0, 0], [2, 0, 0]], "elements": 4, "section": "s"}],
            "supports": [{"at": "b:start", "fix": "all"}],
            "loads": [{"kind": "force", "at": "b:end", "value": [0.0, 0.0, 10.0]}],
            "analysis": {"kind": "static", "steps": 1}}
    scene = load_scene(base)
    modal = load_scene({**base, "analysis": {"kind": "modal", "modes": 2}})
    f_min = float(beamjax.solve(modal)["modal/frequencies"][0]) * np.sqrt(1.2)
    out = optimize(scene, lambda r: -r["beams/b/x"][-1, -1, 2], {"sections.s.classical.EI2": (1e4, 5e4)},
                   constraints=[Constraint(lambda r: r["modal/frequencies"][0], lower=f_min,
                                           analysis={"kind": "modal", "modes": 2}, name="f1")],
                   mode="forward")
    EI = float(out.x["sections.s.classical.EI2"])
    f1 = float(beamjax.solve(modal.set("sections.s.classical.EI2", EI))["modal/frequencies"][0])
    print(f"\nEI2* = {EI:.6g} (f1 = {f1:.8g} Hz, f_min = {f_min:.8g} Hz); {out.report()}")
    assert out.converged and out.active["f1"]
    assert f1 == pytest.approx(f_min, rel=1e-6)
    # sqrt(EI2) scaling up to the shear flexibility (EI2 / (GA3 L²) = 0.005 shifts it by 0.5 %)
    assert EI == pytest.approx(2.4e4, rel=1e-2)
