"""Dynamic and modal analyses through ``beamjax.api.solve``: the streamed file, the [output]
subset, joint forces against a closed form, failures, and natural frequencies against
Euler-Bernoulli.

Compiles: one transient program (the two-link scene below; every dynamic test reuses it, values
changed with ``Scene.set`` do not recompile), and the modal programs of two small beams.
"""

import re

import numpy as np
import pytest

import beamjax
import beamjax.cli as cli
from beamjax.api import SolverError, solve
from beamjax.io.hdf5 import read_results
from beamjax.results import results_from_dynamic
from beamjax.scene import SceneError, load_scene
from beamjax.solvers.dynamic import solve_dynamic

G = 9.81
E, NU, RHO = 2.1e11, 0.3, 7850.0
A_BAR = 0.1 * 0.1  # link section (m^2)
L = 1.0            # link length (m)
MU = 5.0           # point mass at the free end (kg)
DT, T_END = 1e-3, 0.02


def two_link_dict():
    """A double pendulum: two 1 m steel links (0.1 x 0.1 m), one element each, released from the
    horizontal, a ground hinge and a hinge between the links (axes along Y), a point mass at the
    free end; 20 steps of 1 ms, every 2nd stored, in chunks of 2 stored steps."""
    return {
        "title": "two links",
        "materials": {"steel": {"kind": "isotropic", "E": E, "nu": NU, "density": RHO}},
        "sections": {"bar": {"shape": "rectangle", "width": 0.1, "height": 0.1,
                             "material": "steel"}},
        "beams": [
            {"name": "link1", "points": [[0, 0, 0], [L, 0, 0]], "elements": 1, "section": "bar"},
            {"name": "link2", "points": [[L, 0, 0], [2 * L, 0, 0]], "elements": 1,
             "section": "bar"},
        ],
        "joints": [
            {"kind": "hinge", "a": "ground", "b": "link1:start", "axis": [0, 1, 0]},
            {"kind": "hinge", "a": "link1:end", "b": "link2:start", "axis": [0, 1, 0]},
        ],
        "masses": [{"at": "link2:end", "mass": MU,
                    "inertia": [[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.01]]}],
        # a zero force, so that the failure test can make it non-finite after t = 10 ms (through
        # its history, with Scene.set: no recompile)
        "loads": [{"kind": "force", "at": "link2:end", "value": [0, 0, 0],
                   "history": [[0, 1], [0.01, 1], [1, 1]]}],
        "gravity": {"g": [0, 0, -G]},
        # the paper's iteration matrix compiles about a third faster than "full"; the converged
        # steps are the same (docs/formulation.md §7)
        "analysis": {"kind": "dynamic", "t_end": T_END, "dt": DT, "rho_inf": 0.9,
                     "iteration_matrix": "paper", "chunk": 2},
        "output": {"every": 2},
    }


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("dyn") / "two_links.h5"
    scene = beamjax.load_scene(two_link_dict())
    results = beamjax.solve(scene, output=path)
    return scene, results, path


def test_solve_equals_solve_dynamic_on_the_scene_model(run):
    scene, results, _ = run
    model = scene.build_model()
    solution = solve_dynamic(model, scene.dynamic_settings())
    assert solution.status == results.status == "success"
    direct = results_from_dynamic(solution, model)
    assert direct.keys() == results.keys()
    for key in results.keys():
        np.testing.assert_array_equal(results[key], direct[key], err_msg=key)
    first, n = model.beam_range("link2")
    np.testing.assert_array_equal(results["beams/link2/x"],
                                  np.asarray(model.X)[first:first + n] + solution.q[:, first:first + n, :3])
    np.testing.assert_array_equal(results["beams/link2/rotation"], solution.q[:, first:first + n, 3:])
    np.testing.assert_array_equal(results["joints/1/force"], solution.joint_forces[1])
    np.testing.assert_array_equal(results["energy/kinetic"], solution.kinetic)


def test_exported_programs_give_the_same_transient(run, tmp_path):
    """Inside `program_store` (what the command line sets up), the solve stores the initial-state
    program (compiled in a worker thread) and the time-step chunk program, and its results are
    those of the plain compiled programs. A scene that differs only in t_end runs the same two
    programs (the number of steps is data), and its steps are the first ones of the longer run."""
    from beamjax._config import program_store
    from beamjax.io.programs import ProgramStore

    scene, results, _ = run
    with program_store(ProgramStore(tmp_path)):
        again = beamjax.solve(scene)
        assert len(list(tmp_path.glob("*.jaxprog"))) == 2
        d = two_link_dict()
        d["analysis"]["t_end"] = T_END / 2
        shorter = beamjax.solve(beamjax.load_scene(d))
    assert len(list(tmp_path.glob("*.jaxprog"))) == 2
    assert again.keys() == results.keys() == shorter.keys()
    n = round(T_END / 2 / DT) // 2 + 1
    assert shorter.n_steps == n
    for key in results.keys():
        np.testing.assert_allclose(again[key], results[key], rtol=1e-13, atol=1e-13, err_msg=key)
        if key.startswith(("beams/", "energy/", "joints/", "solver/", "time")) and not key.endswith("/X"):
            np.testing.assert_allclose(shorter[key], results[key][:n], rtol=1e-13, atol=1e-13, err_msg=key)


def test_file_equals_results_and_layout(run):
    _, results, path = run
    back = read_results(path)
    assert back.keys() == results.keys() == [
        "beams/link1/X", "beams/link1/rotation", "beams/link1/x", "beams/link2/X",
        "beams/link2/rotation", "beams/link2/x", "energy/kinetic", "energy/potential",
        "energy/strain", "joints/0/force", "joints/1/force", "solver/iterations",
        "solver/residual", "time"]
    for key in results.keys():
        np.testing.assert_array_equal(back[key], results[key], err_msg=key)
    assert back.attrs() == results.attrs()
    assert back.analysis == "dynamic" and back.status == "success"
    assert path.with_suffix(".xmf").exists()


def test_every_2_stores_half_the_steps_and_joint_force_shapes(run):
    _, results, _ = run
    n_steps = round(T_END / DT)
    T = n_steps // 2 + 1
    assert results.n_steps == T
    np.testing.assert_allclose(results["time"], 2 * DT * np.arange(T), rtol=1e-12, atol=1e-15)
    # each stored step sums the Newton iterations of its 2 time steps (>= 1 each)
    assert results["solver/iterations"][0] == 0 and np.all(results["solver/iterations"][1:] >= 2)
    assert np.all(results["solver/residual"][1:] < 1e-9)
    assert results["joints/0/force"].shape == results["joints/1/force"].shape == (T, 5)  # hinges
    assert results["beams/link1/x"].shape == (T, 2, 3)


def rigid_release_reactions(M, mu):
    """Upward hinge forces (ground R0, middle R1 on link 2) at the release from rest of a rigid
    double pendulum of two uniform horizontal rods (mass M, length L each) with a tip mass mu.

    Link angles φ1, φ2 (downward): accelerations s φ̈1 on link 1 and L φ̈1 + s φ̈2 on link 2; the
    2x2 mass matrix and the gravity forces of the kinetic energy and potential at φ = φ̇ = 0."""
    Mm = np.array([[M * L**2 / 3 + M * L**2 + mu * L**2, M * L**2 / 2 + mu * L**2],
                   [M * L**2 / 2 + mu * L**2, M * L**2 / 3 + mu * L**2]])
    Q = np.array([M * G * L / 2 + M * G * L + mu * G * L, M * G * L / 2 + mu * G * L])
    p1, p2 = np.linalg.solve(Mm, Q)
    ma2 = M * (L * p1 + L / 2 * p2) + mu * (L * p1 + L * p2)  # Σ m a (down) of link 2 and mu
    R1 = (M + mu) * G - ma2
    R0 = (2 * M + mu) * G - M * L / 2 * p1 - ma2
    return R0, R1


def test_hinge_forces_at_release_match_the_rigid_double_pendulum(run):
    """At t = 0 (rest, horizontal, no strain) a one-element link has exactly the kinematics of a
    rigid rod (its consistent mass integrates the linear velocity field exactly), so the hinge
    forces are those of a rigid double pendulum with the tip mass μ. For one rod alone this is the
    classic R = m g − m (3g/4) = m g / 4; for two rods without μ, R0 = 2/7 and R1 = −1/14 of one
    rod's weight (checked below). The joint's force on its node B is −kλ (position rows), so
    kλ_z = −R."""
    _, results, _ = run
    M = RHO * A_BAR * L
    R0, R1 = rigid_release_reactions(M, 0.0)
    np.testing.assert_allclose([R0 / (M * G), R1 / (M * G)], [2 / 7, -1 / 14], rtol=1e-12)
    R0, R1 = rigid_release_reactions(M, MU)
    f0, f1 = results["joints/0/force"][0], results["joints/1/force"][0]
    print(f"\nt = 0: kλ_z ground hinge {f0[2]:.8f} N (rigid −R0 = {-R0:.8f}), middle hinge "
          f"{f1[2]:.8f} N (rigid −R1 = {-R1:.8f})")
    np.testing.assert_allclose(f0[2], -R0, rtol=1e-8)
    np.testing.assert_allclose(f1[2], -R1, rtol=1e-8)
    np.testing.assert_allclose(f0[[0, 1]], 0.0, atol=1e-8 * R0)  # no horizontal force at rest


def test_hinges_hold_and_energy_balances(run):
    _, results, _ = run
    x1, x2 = results["beams/link1/x"], results["beams/link2/x"]
    assert np.max(np.abs(x1[:, 0])) < 1e-9 * L                      # ground hinge at the origin
    assert np.max(np.linalg.norm(x1[:, -1] - x2[:, 0], axis=1)) < 1e-9 * L  # links stay joined
    assert np.max(np.abs(x1[:, :, 1])) < 1e-9 * L                   # the swing stays in X-Z
    K = results["energy/kinetic"]
    total = K + results["energy/strain"] + results["energy/potential"]
    assert K[-1] > 0 and results["beams/link2/x"][-1, -1, 2] < 0     # it falls
    assert np.max(np.abs(total - total[0])) < 1e-2 * np.max(K)


def test_failure_keeps_the_finished_steps_in_the_file(tmp_path, capsys, monkeypatch):
    """A load history that turns non-finite after t = 10.5 ms (a value a scene file cannot hold;
    set() does not validate) makes step 11 fail after its step cuts: SolverError, the stored steps
    before it kept in .results and in the file; the CLI exits with status 1."""
    failing = load_scene(two_link_dict()).set(
        "loads.0.history", np.array([[0.0, 1.0], [0.0105, 1.0], [1.0, np.nan]]))
    path = tmp_path / "failed.h5"
    with pytest.raises(SolverError) as info:
        solve(failing, output=path)
    msg = str(info.value)
    assert msg.startswith("the time step after t = 0.01 failed") and str(path) in msg
    back = read_results(path)
    assert back.status == "failed" and back.n_steps == 6  # t = 0, 2, ..., 10 ms
    np.testing.assert_allclose(back["time"], 2 * DT * np.arange(6), atol=1e-15)
    for key in back.keys():
        np.testing.assert_array_equal(back[key], info.value.results[key], err_msg=key)
    monkeypatch.setattr(cli, "load_scene", lambda p: failing)
    assert cli.main(["run", "scene.toml", "-o", str(tmp_path / "cli.h5")]) == 1
    captured = capsys.readouterr()
    # after the progress lines (stderr is not a terminal: the first of each phase, and the last)
    lines = captured.err.splitlines()
    assert lines[0].startswith("compiling the dynamic solver programs")
    assert re.match(r"t = 0.01/0.02 s \[ 50 %\] step 10/20, \S+ steps/s, \S+ Newton it./step, ETA ",
                    lines[-2]), lines
    assert lines[-1].startswith("beamjax run: solver failure: the time step after t = 0.01")
    assert "solve: failed" in captured.out and "Traceback" not in captured.err


def test_dynamic_settings_and_set():
    scene = load_scene(two_link_dict())
    s = scene.dynamic_settings()
    assert (s.end_time, float(s.dt), float(s.rho_inf), s.every, s.n_steps) == (T_END, DT, 0.9, 2, 20)
    s2 = scene.set("analysis.rho_inf", 0.5).set("analysis.dt", 5e-4).dynamic_settings()
    assert (float(s2.rho_inf), float(s2.dt), s2.n_steps) == (0.5, 5e-4, 40)
    with pytest.raises(SceneError, match=r"^analysis.t_end: not a numeric input"):
        scene.set("analysis.t_end", 1.0)
    with pytest.raises(SceneError, match=r"^output.every: 2 does not divide the 25 time steps"):
        scene.set("analysis.dt", 8e-4).dynamic_settings()
    model = scene.set("masses.0.mass", 7.0).set("joints.1.axis", np.array([0.0, 0.0, 1.0])).build_model()
    assert float(model.point_masses[0].mass) == 7.0 and model.point_mass_nodes == (3,)
    assert model.joint_nodes == ((-1, 0), (1, 2))


# ----------------------------------------------------------------------------------------------
# Modal analyses
# ----------------------------------------------------------------------------------------------

B_W, H, L_BAR = 0.02, 0.01, 1.0  # rectangle width (E2), height (E3), length: h / L = 0.01
EI_WEAK, EI_STRONG = E * B_W * H**3 / 12, E * H * B_W**3 / 12
P_EULER = np.pi**2 * EI_WEAK / L_BAR**2


def bar_dict(supports, about):
    """A 1 m steel bar (0.02 x 0.01 m), 32 elements, with an axial tip force P = π² EI / L² (the
    pinned-pinned Euler load); 3 modes. Both modal tests use this one structure (one compile)."""
    return {
        "materials": {"steel": {"kind": "isotropic", "E": E, "nu": NU, "density": RHO}},
        "sections": {"bar": {"shape": "rectangle", "width": B_W, "height": H, "material": "steel"}},
        "beams": [{"name": "bar", "points": [[0, 0, 0], [L_BAR, 0, 0]], "elements": 32,
                   "section": "bar", "e2": [0, 1, 0]}],
        "supports": supports,
        "loads": [{"kind": "force", "at": "bar:end", "value": [P_EULER, 0, 0]}],
        "analysis": {"kind": "modal", "modes": 3, "about": about, "steps": 1},
    }


def euler_bernoulli(beta_L, EI):
    """f = (βL)² √(EI / (ρ A L⁴)) / (2π) (Hz)."""
    return beta_L**2 * np.sqrt(EI / (RHO * B_W * H * L_BAR**4)) / (2 * np.pi)


def test_cantilever_frequencies_match_euler_bernoulli(tmp_path):
    """Clamped cantilever, modes about the undeformed state (the tip load does not enter)."""
    scene = load_scene(bar_dict([{"at": "bar:start", "fix": "all"}], "undeformed"))
    path = tmp_path / "modal.h5"
    results = solve(scene, output=path)
    f = results["modal/frequencies"]
    ref = np.array([euler_bernoulli(1.8751, EI_WEAK), euler_bernoulli(1.8751, EI_STRONG),
                    euler_bernoulli(4.6941, EI_WEAK)])
    print(f"\ncantilever, 32 elements: {f} Hz; Euler-Bernoulli {ref} Hz; ratio {f / ref}")
    np.testing.assert_allclose(f, ref, rtol=1e-2)  # measured: 5e-5, 2e-4, 2e-3
    np.testing.assert_allclose(f[0], ref[0], rtol=5e-4)
    # the first mode bends about E2: it moves along z, not y; the clamped node does not move
    assert results["modal/shapes"].shape == (3, 6 * 33)
    phi = results["modal/shapes"][0].reshape(-1, 6)
    assert np.max(np.abs(phi[:, 1])) < 1e-8 * np.max(np.abs(phi[:, 2]))
    np.testing.assert_array_equal(phi[0], 0.0)
    back = read_results(path)
    assert back.keys() == ["beams/bar/X", "modal/frequencies", "modal/shapes"] and back.n_steps == 0
    np.testing.assert_array_equal(back["modal/frequencies"], f)
    np.testing.assert_array_equal(back["modal/shapes"], results["modal/shapes"])
    assert back.status == "success" and "3 modes about the undeformed state" in back.message


def test_modes_about_a_tensioned_static_state():
    """Pinned-pinned bar under an axial tension P equal to its Euler load π² EI / L²: about that
    static state ω₁² = (π/L)⁴ EI/(ρA) + (π/L)² P/(ρA) = 2 (π/L)⁴ EI/(ρA), so f₁ = √2 times the
    unloaded Euler-Bernoulli value (the static stretch P/EA ~ 8e-4 makes the small difference)."""
    supports = [{"at": "bar:start", "fix": ["ux", "uy", "uz", "rx"]},
                {"at": "bar:end", "fix": ["uy", "uz"]}]
    results = solve(load_scene(bar_dict(supports, "static")))
    f0 = euler_bernoulli(np.pi, EI_WEAK)
    f = float(results["modal/frequencies"][0])
    print(f"\npinned-pinned under P = P_Euler: f1 = {f:.5f} Hz, sqrt(2) f_EB = {np.sqrt(2) * f0:.5f} Hz")
    np.testing.assert_allclose(f, np.sqrt(2) * f0, rtol=2e-3)  # measured 7e-4
    # the static state is step 0: stretched by P L / EA
    assert results.n_steps == 1 and results["time"][0] == 1.0
    u_end = results["beams/bar/x"][0, -1, 0] - L_BAR
    np.testing.assert_allclose(u_end, P_EULER * L_BAR / (E * B_W * H), rtol=1e-3)


def test_compile_time_counts_overlapping_events_once():
    """The reported compile time is wall time: overlapping compile events (two programs compiled
    at once in two threads, or nested phases) count once, other events not at all."""
    import time

    import jax.monitoring

    from beamjax.api import _compile_timer

    with _compile_timer() as seconds:
        time.sleep(0.2)
        jax.monitoring.record_event_duration_secs("/jax/core/compile/backend_compile_duration", 0.2)
        jax.monitoring.record_event_duration_secs("/jax/core/compile/jaxpr_trace_duration", 0.1)  # inside it
        time.sleep(0.1)
        jax.monitoring.record_event_duration_secs("/jax/core/compile/backend_compile_duration", 0.05)
        jax.monitoring.record_event_duration_secs("/jax/some/other/event", 5.0)
    assert seconds[0] == pytest.approx(0.25, abs=0.02)  # the sum of the compile events is 0.35
