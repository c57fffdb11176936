"""Nonlinear statics: closed forms, the roll-up, the Bathe–Bolourchi bend, composite boxes.

Every test assembles a model through the public model API and solves it with `solve_static`.
"""

import json

import jax.numpy as jnp
import numpy as np
import pytest

import shared

from beamjax.laminate import Laminate
from beamjax.materials import Isotropic, Lamina
from beamjax.model import BeamGeometry, Load, Support, arc_nodes, build_model, polyline_nodes
from beamjax.sections import box, rectangle
from beamjax.solvers.static import StaticSettings, solve_static

# the S8R shell model of the box cantilever (CalculiX), docs/validation.md
REFERENCE = shared.DATA / "shell_box_cantilever.json"


def cantilever(section, L, n_el, loads, tangent="analytic", quadrature="reduced"):
    X, triads = polyline_nodes([[0, 0, 0], [L, 0, 0]], n_el)
    beam = BeamGeometry("beam", X, triads, section)
    return build_model([beam], [Support(("beam", 0))], loads, tangent=tangent, quadrature=quadrature)


def tip(sol, step=-1):
    return sol.q[step, -1]


# ----------------------------------------------------------------------------------------------
# Linear limit (within 0.1 % at 64 elements)
# ----------------------------------------------------------------------------------------------

STEEL = Isotropic(E=2.1e11, nu=0.3, density=7850.0)


@pytest.fixture(scope="module")
def bar():
    return rectangle(width=0.05, height=0.08, material=STEEL)


def test_linear_cantilever_bending_and_shear(bar):
    D = np.asarray(bar.stiffness())
    L, P = 1.0, 10.0
    for direction, (iEI, iGA) in {2: (1, 4), 1: (2, 3)}.items():  # z-force: EI = D11, GA = D44
        F = np.zeros(3)
        F[direction] = P
        sol = solve_static(cantilever(bar, L, 64, [Load("force", F, at=("beam", -1))]),
                           StaticSettings(steps=1))
        assert sol.status == "success"
        EI, GA = D[iEI, iEI], D[iGA, iGA]
        w_exact = P * L**3 / (3 * EI) + P * L / GA
        w = tip(sol)[direction]
        assert abs(w - w_exact) / w_exact < 1e-3, (direction, w, w_exact)
        rot = tip(sol)[3:]
        rot_exact = P * L**2 / (2 * EI)
        # a z-force turns the tip about −y, a y-force about +z
        r = -rot[1] if direction == 2 else rot[2]
        assert abs(r - rot_exact) / rot_exact < 1e-3


def test_linear_cantilever_axial_and_torsion(bar):
    D = np.asarray(bar.stiffness())
    L = 2.0
    sol = solve_static(cantilever(bar, L, 64, [Load("force", [1e3, 0, 0], at=("beam", -1))]),
                       StaticSettings(steps=1))
    assert abs(tip(sol)[0] - 1e3 * L / D[0, 0]) / (1e3 * L / D[0, 0]) < 1e-3
    T = 10.0
    sol = solve_static(cantilever(bar, L, 64, [Load("moment", [T, 0, 0], at=("beam", -1))]),
                       StaticSettings(steps=1))
    assert abs(tip(sol)[3] - T * L / D[5, 5]) / (T * L / D[5, 5]) < 1e-3


# ----------------------------------------------------------------------------------------------
# Roll-up of a slender cantilever by a tip moment
# ----------------------------------------------------------------------------------------------


def rollup(n_el, fraction, steps, tangent="analytic"):
    """Tip moment M = fraction · 2π EI / L about +y on a cantilever with h / L = 1e-3."""
    L, h = 1.0, 1e-3
    sec = rectangle(width=h, height=h, material=Isotropic(E=1.0e7, nu=0.0, density=1.0))
    EI = float(sec.stiffness()[1, 1])
    M = fraction * 2 * np.pi * EI / L
    model = cantilever(sec, L, n_el, [Load("moment", [0, M, 0], at=("beam", -1))], tangent=tangent)
    sol = solve_static(model, StaticSettings(steps=steps, max_iterations=30))
    assert sol.status == "success", sol.message
    phi = fraction * 2 * np.pi
    R = L / phi
    exact = np.array([R * np.sin(phi), 0.0, -R * (1 - np.cos(phi))])  # +M_y turns x toward −z
    x_tip = np.asarray(model.X[-1]) + tip(sol)[:3]
    return sol, np.linalg.norm(x_tip - exact) / L


def test_rollup_full_circle_convergence():
    rows = []
    for n in (16, 32, 64, 128):
        sol, err = rollup(n, 1.0, steps=max(16, n // 4))
        alpha = 2 * np.pi / n
        rows.append((n, err, alpha**2 / 6))
        # rotation vectors were rescaled: |θ| ≤ π at every node of every step
        assert np.all(np.linalg.norm(sol.q[:, :, 3:], axis=-1) <= np.pi + 1e-9)
    print("\nroll-up to a full circle: n, tip error / L, α²/6, observed order")
    for k, (n, err, pred) in enumerate(rows):
        order = np.log2(rows[k - 1][1] / err) if k else float("nan")
        print(f"  {n:4d}  {err:.3e}  {pred:.3e}  {order:.2f}")
    errs = {n: e for n, e, _ in rows}
    assert errs[64] < 2e-3 and errs[128] < 5e-4
    order = np.log2(errs[64] / errs[128])
    assert 1.8 < order < 2.2
    # the error is the element's α²/6 · L to within 30 %
    assert 0.7 < errs[64] / ((2 * np.pi / 64) ** 2 / 6) < 1.3


def test_rollup_half_circle():
    _, err = rollup(64, 0.5, steps=8)
    assert err < 0.5 * (np.pi / 64) ** 2  # α²/6-type error for α = π/64, with margin


def test_rollup_jacfwd_tangent_same_path():
    sa, ea = rollup(16, 0.5, steps=8)
    sj, ej = rollup(16, 0.5, steps=8, tangent="jacfwd")
    np.testing.assert_allclose(sa.q, sj.q, atol=1e-9)
    # the same Newton path, up to ±1 iteration where a step ends at the round-off floor
    assert len(sa.iterations) == len(sj.iterations)
    assert np.max(np.abs(sa.iterations - sj.iterations)) <= 1


# ----------------------------------------------------------------------------------------------
# Bathe & Bolourchi (1979) 45° bend; Simo & Vu-Quoc (1986)
# ----------------------------------------------------------------------------------------------

# Tip positions (x along the initial tangent, y toward the centre of the bend, z out of plane).
# Bathe, K.-J., Bolourchi, S. (1979) Large displacement analysis of three-dimensional beam
# structures, IJNME 14, 961–986: P = 300: (59.2, 22.5, 39.5); P = 600: (47.2, 15.9, 53.4).
# Simo, J.C., Vu-Quoc, L. (1986) A three-dimensional finite-strain rod model. Part II, CMAME 58,
# 79–116, 8 elements: P = 300: (58.84, 22.33, 40.08); P = 600: (47.23, 15.79, 53.37).
BEND_REFERENCES = {
    300.0: {"Bathe-Bolourchi": (59.2, 22.5, 39.5), "Simo-Vu-Quoc": (58.84, 22.33, 40.08)},
    600.0: {"Bathe-Bolourchi": (47.2, 15.9, 53.4), "Simo-Vu-Quoc": (47.23, 15.79, 53.37)},
}


@pytest.mark.parametrize("n_el", [8, 32])
def test_bathe_bolourchi_bend(n_el):
    R = 100.0
    sec = rectangle(width=1.0, height=1.0, material=Isotropic(E=1e7, nu=0.0, density=1.0))
    X, triads = arc_nodes([0, 0, 0], [0, R, 0], 45.0, n_el)
    beam = BeamGeometry("bend", X, triads, sec)
    for P, refs in BEND_REFERENCES.items():
        model = build_model([beam], [Support(("bend", 0))], [Load("force", [0, 0, P], at=("bend", -1))])
        sol = solve_static(model, StaticSettings(steps=10))
        assert sol.status == "success", sol.message
        x_tip = np.asarray(X[-1]) + tip(sol)[:3]
        print(f"\n45° bend, {n_el} elements, P = {P}: tip = {np.round(x_tip, 2)}")
        for name, ref in refs.items():
            # every coordinate within 1 % of the bend radius
            assert np.all(np.abs(x_tip - np.array(ref)) < 0.01 * R), (name, x_tip, ref)


# ----------------------------------------------------------------------------------------------
# Composite boxes
# ----------------------------------------------------------------------------------------------

EGLASS = Lamina(E1=38.6e9, E2=8.27e9, G12=4.14e9, G13=4.14e9, G23=3.0e9, nu12=0.26, density=1800.0)


def composite_box(kind):
    plus = Laminate.from_angles(EGLASS, [30.0] * 4, 0.025)
    minus = Laminate.from_angles(EGLASS, [-30.0] * 4, 0.025)
    if kind == "CAS":
        walls = {"top": plus, "left": plus, "bottom": minus, "right": minus}
    else:
        walls = {"top": plus, "left": plus, "bottom": plus, "right": plus}
    return box(1.0, 1.0, walls=walls)


def linear_beam_tip(D6, L, F, M, n=4001):
    """Independent linear Timoshenko cantilever: tip (u, θ) under a tip force F and moment M.

    Section forces at x: n = F, m = M + (L − x) E1 × F; S6 = [n1, m2, −m3, n2, n3, m1] (κ3 ≈ −k3);
    ε6 = D6⁻¹ S6; θ' = [κ1, κ2, −κ3], u' = [ε, γ2 + θ3, γ3 − θ2]; integrated by the trapezoid rule.
    """
    C = np.linalg.inv(D6)
    x = np.linspace(0.0, L, n)
    F, M = np.asarray(F, float), np.asarray(M, float)
    m = M[None, :] + np.cross((L - x)[:, None] * np.array([1.0, 0, 0]), F[None, :])
    S = np.stack([np.full_like(x, F[0]), m[:, 1], -m[:, 2],
                  np.full_like(x, F[1]), np.full_like(x, F[2]), m[:, 0]], 1)
    e = S @ C.T
    dtheta = np.stack([e[:, 5], e[:, 1], -e[:, 2]], 1)
    theta = np.concatenate([np.zeros((1, 3)),
                            np.cumsum(0.5 * (dtheta[1:] + dtheta[:-1]) * np.diff(x)[:, None], 0)])
    du = np.stack([e[:, 0], e[:, 3] + theta[:, 2], e[:, 4] - theta[:, 1]], 1)
    u = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (du[1:] + du[:-1]) * np.diff(x)[:, None], 0)])
    return u[-1], theta[-1]


LOAD_CASES = {"Fx": 0, "Fy": 1, "Fz": 2, "Mx": 3, "My": 4, "Mz": 5}


@pytest.mark.parametrize("kind", ["CAS", "CUS"])
def test_composite_box_cantilever(kind):
    ref = json.loads(REFERENCE.read_text())["cases"][f"{kind}_30"]["tip_response_per_load"]
    sec = composite_box(kind)
    D6 = np.asarray(sec.stiffness())[:6, :6]
    L = 10.0
    for case, k in LOAD_CASES.items():
        load = np.zeros(6)
        load[k] = 1000.0
        loads = []
        if k < 3:
            loads.append(Load("force", load[:3], at=("beam", -1)))
        else:
            loads.append(Load("moment", load[3:], at=("beam", -1)))
        sol = solve_static(cantilever(sec, L, 32, loads), StaticSettings(steps=1))
        assert sol.status == "success"
        u, th = tip(sol)[:3], tip(sol)[3:]
        # the nonlinear solver at this small load equals linear beam theory from the 6x6 block
        u_lin, th_lin = linear_beam_tip(D6, L, load[:3], load[3:])
        scale_u = max(np.max(np.abs(u_lin)), L * np.max(np.abs(th_lin)))
        scale_t = scale_u / L
        np.testing.assert_allclose(u, u_lin, atol=2e-3 * scale_u)
        np.testing.assert_allclose(th, th_lin, atol=2e-3 * scale_t)
        # shell model: the tip deflection along the load (force cases) or the rotation about the
        # load axis (moment cases), and the twist where the layup couples it, within 3 %
        u_ref = np.array(ref[case]["tip_displacement"])
        t_ref = np.array(ref[case]["tip_rotation"])
        got = u[k] if k < 3 else th[k - 3]
        want = u_ref[k] if k < 3 else t_ref[k - 3]
        assert abs(got - want) < 0.03 * abs(want), (kind, case, got, want)
        if abs(t_ref[0]) > 1e-3 * np.max(np.abs(t_ref)):
            assert abs(th[0] - t_ref[0]) < 0.03 * abs(t_ref[0]), (kind, case, "twist", th[0], t_ref[0])


TWO_CELL = shared.DATA / "two_cell_box_cantilever.json"
_TWO_CELL_WALLS = {"top_left": "TOPL", "top_right": "TOPR", "right": "RIGHT", "bottom_right": "BOTR",
                   "bottom_left": "BOTL", "left": "LEFT", "web": "WEB"}


def test_two_cell_composite_box_cantilever_against_a_shell_model():
    """The two-cell CAS-like [±30]4 box with a [0]4 web (2 m x 1 m midline, e = 0.1, L = 10 m) of
    tests/data/two_cell_box_cantilever.json (CalculiX S8R shells, 182k dofs), solved by the beam
    solver (32 elements, small tip loads): the tip flexibility along each load and the
    bending–twist couplings within 3 % (the lead-lag force's deflection within 4 %: it is 3.8 %
    high, the flow theory's uniform-shear stiffness of the walls, docs/formulation.md §3.1)."""
    ref = json.loads(TWO_CELL.read_text())
    angles = ref["layup_local_angles_inner_to_outer"]
    mat = Lamina(38.6e9, 8.27e9, 4.14e9, 0.26, 1800.0, G13=4.14e9, G23=3.0e9)
    from beamjax.sections import two_cell_box

    sec = two_cell_box(2.0, 1.0, 0.0, walls={k: Laminate.from_angles(mat, angles[v], 0.025)
                                             for k, v in _TWO_CELL_WALLS.items()})
    shell = np.array(ref["tip_flexibility_per_unit_load"]["matrix"])
    ours = np.zeros((6, 6))
    for k in range(6):
        load = np.zeros(6)
        load[k] = 1000.0
        kind, value = ("force", load[:3]) if k < 3 else ("moment", load[3:])
        sol = solve_static(cantilever(sec, 10.0, 32, [Load(kind, value, at=("beam", -1))]),
                           StaticSettings(steps=1))
        assert sol.status == "success"
        ours[:, k] = np.asarray(tip(sol)) / 1000.0
    ratio = ours / shell
    print("\ntwo-cell box, beam / shell tip flexibility (rows u, θ; columns F, M):")
    print(np.array2string(ratio, precision=3))
    diagonal = np.diag(ratio)
    assert np.all(np.abs(diagonal[[0, 2, 3, 4, 5]] - 1) < 0.03) and abs(diagonal[1] - 1) < 0.04
    # bending–twist (θx under Fz, Fy; the bending rotations under Mx) and lead-lag–twist couplings
    for i, j in [(3, 2), (3, 1), (4, 3), (5, 3), (2, 3), (1, 3), (4, 2), (2, 4), (5, 1), (1, 5)]:
        assert abs(ratio[i, j] - 1) < 0.03, (i, j, ratio[i, j])


def test_coupling_signs():
    """CAS: a tip force +z twists the tip negatively (bending–twist); CUS: +x force twists it
    positively (extension–twist); signs from the layups (docs/formulation.md §1, appendix)."""
    L = 10.0
    cas = solve_static(cantilever(composite_box("CAS"), L, 16, [Load("force", [0, 0, 1e3], at=("beam", -1))]),
                       StaticSettings(steps=1))
    assert tip(cas)[3] < 0
    cus = solve_static(cantilever(composite_box("CUS"), L, 16, [Load("force", [1e3, 0, 0], at=("beam", -1))]),
                       StaticSettings(steps=1))
    assert tip(cus)[3] > 0
    # no bending–twist in CUS (linear theory: exactly zero)
    cus_z = solve_static(cantilever(composite_box("CUS"), L, 16,
                                    [Load("force", [0, 0, 1e3], at=("beam", -1))]),
                         StaticSettings(steps=1))
    assert abs(tip(cus_z)[3]) < 1e-4 * abs(tip(cas)[3])  # zero in linear theory; 2nd order only


# ----------------------------------------------------------------------------------------------
# Solver behaviour: failure report, round-off floor, follower loads
# ----------------------------------------------------------------------------------------------


def test_failed_step_keeps_converged_steps(bar):
    """A load history that jumps at t = 0.5 cannot be reached with 1 Newton iteration and no cuts."""
    history = [[0.0, 0.0], [0.5, 1e-6], [0.50001, 1.0], [1.0, 1.0]]
    loads = [Load("force", [0, 0, 5e6], at=("beam", -1), history=history)]
    model = cantilever(bar, 1.0, 8, loads)
    sol = solve_static(model, StaticSettings(steps=4, max_iterations=2, max_cuts=2))
    assert sol.status == "failed"
    assert "load step 3 of 4" in sol.message and "residual history" in sol.message
    assert len(sol.load_factors) == 3  # reference + 2 converged steps
    np.testing.assert_allclose(sol.load_factors, [0, 0.25, 0.5])


def test_chunks_of_load_steps_give_the_path_of_one_program(bar):
    """`solve_static` runs compiled chunks of `StaticSettings.chunk` load steps: chunks of 2 steps
    (the last one partial) and one chunk of all 5 steps give the same converged steps, stream them
    to ``on_step`` in order, and a failure inside a chunk keeps the steps before it."""
    loads = [Load("force", [0, 0, 2e5], at=("beam", -1), follower=True)]
    model = cantilever(bar, 1.0, 8, loads)
    runs, streamed = {}, {}
    for chunk in (2, 64):
        calls = []
        runs[chunk] = solve_static(model, StaticSettings(steps=5, chunk=chunk),
                                   on_step=lambda k, t, q, it, r, f, calls=calls: calls.append((k, t, it)))
        streamed[chunk] = calls
    ref = runs[64]
    assert ref.converged and [c[0] for c in streamed[64]] == [1, 2, 3, 4, 5]
    np.testing.assert_allclose([c[1] for c in streamed[64]], [0.2, 0.4, 0.6, 0.8, 1.0], rtol=1e-14)
    for chunk in (2,):
        sol = runs[chunk]
        assert sol.converged and streamed[chunk] == streamed[64]
        np.testing.assert_array_equal(sol.q, ref.q)
        np.testing.assert_array_equal(sol.iterations, ref.iterations)
        np.testing.assert_array_equal(sol.residual, ref.residual)
    # the failure of test_failed_step_keeps_converged_steps (load step 3), inside its one chunk
    history = [[0.0, 0.0], [0.5, 1e-6], [0.50001, 1.0], [1.0, 1.0]]
    jump = cantilever(bar, 1.0, 8, [Load("force", [0, 0, 5e6], at=("beam", -1), history=history)])
    calls = []
    sol = solve_static(jump, StaticSettings(steps=4, max_iterations=2, max_cuts=2),
                       on_step=lambda k, t, q, it, r, f: calls.append(k))
    assert sol.status == "failed" and "load step 3 of 4" in sol.message
    np.testing.assert_allclose(sol.load_factors, [0, 0.25, 0.5])
    assert calls == [1, 2]


def test_roundoff_floor_is_accepted():
    sec = composite_box("CAS")
    model = cantilever(sec, 10.0, 16, [Load("force", [0, 0, 1e5], at=("beam", -1))])
    sol = solve_static(model, StaticSettings(steps=2, tolerance=1e-18))
    assert sol.status == "success"
    assert "round-off" in sol.message
    assert np.all(sol.residual[1:] < 1e-11)


def test_follower_force_keeps_direction_in_the_material_frame(bar):
    """A follower tip force F along the material E3 stays normal to the tip section: the tip
    section's E3 in the deformed state is parallel to the applied force, so the residual force
    balance holds in the rotated frame (checked against a dead-load solve: they differ)."""
    P = 2e5
    dead = solve_static(cantilever(bar, 1.0, 16, [Load("force", [0, 0, P], at=("beam", -1))]),
                        StaticSettings(steps=8))
    foll = solve_static(
        cantilever(bar, 1.0, 16, [Load("force", [0, 0, P], at=("beam", -1), follower=True)]),
        StaticSettings(steps=8)
    )
    assert foll.status == "success" and dead.status == "success"
    # clamp reaction equals the follower force rotated by the tip rotation
    from beamjax.rotation import exp_map

    model = cantilever(bar, 1.0, 16, [Load("force", [0, 0, P], at=("beam", -1), follower=True)])
    q = jnp.asarray(foll.q[-1])
    reaction = np.asarray(model.reactions(q, 1.0))[0, :3]
    applied = np.asarray(exp_map(q[-1, 3:]) @ jnp.array([0, 0, P]))
    np.testing.assert_allclose(-reaction, applied, rtol=1e-8, atol=1e-6 * P)
    assert abs(tip(foll)[0] - tip(dead)[0]) > 1e-3 * abs(tip(dead)[0])


# ----------------------------------------------------------------------------------------------
# One algorithm, two drivers: the traced path and the eager host loop; one status vocabulary
# ----------------------------------------------------------------------------------------------


def test_static_path_and_solve_static_agree(bar):
    """`static_path` (a scan of `advance`) and `solve_static` (a host loop of the compiled
    `advance`) give the same states, iterations and statuses."""
    from beamjax.solvers.static import static_path
    from beamjax.solvers.status import RESULTS

    model = cantilever(bar, 1.0, 8, [Load("force", [0, 0, 2e5], at=("beam", -1), follower=True)])
    settings = StaticSettings(steps=3)
    sol = solve_static(model, settings)
    path = static_path(model, settings)
    assert sol.converged and bool(np.all(path.converged)) and path.message == "converged"
    np.testing.assert_allclose(np.asarray(model.split(path.z)[0]), sol.q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(path.iterations), sol.iterations)
    np.testing.assert_array_equal(np.asarray(path.factorizations), sol.factorizations)
    assert isinstance(path.status, RESULTS) and np.shape(path.converged) == (4,)
    assert float(path.failed_at) == np.inf


def test_static_path_reports_the_failed_step(bar):
    """The failing scheduled step carries the Newton status, the steps after it `step_failed`,
    and they repeat the last converged state; the eager solve names the same step."""
    from beamjax.solvers.static import static_path
    from beamjax.solvers.status import RESULTS, code

    history = [[0.0, 0.0], [0.5, 1e-6], [0.50001, 1.0], [1.0, 1.0]]
    model = cantilever(bar, 1.0, 8, [Load("force", [0, 0, 5e6], at=("beam", -1), history=history)])
    settings = StaticSettings(steps=4, max_iterations=2, max_cuts=2)
    path = static_path(model, settings)
    codes = np.asarray(code(path.status))
    np.testing.assert_array_equal(np.asarray(path.converged), [True, True, True, False, False])
    assert codes[3] in (int(code(RESULTS.max_iterations)), int(code(RESULTS.nonfinite)))
    assert codes[4] == int(code(RESULTS.step_failed))
    assert path.message in ("did not converge within max_iterations", RESULTS[RESULTS.nonfinite])
    np.testing.assert_array_equal(np.asarray(path.z[3]), np.asarray(path.z[2]))
    assert 0.5 <= float(path.failed_at) < 0.75
    sol = solve_static(model, settings)
    assert not sol.converged and "load step 3 of 4" in sol.message and path.message in sol.message


def test_adjoint_is_checked(bar):
    from beamjax.solvers.static import static_path

    model = cantilever(bar, 1.0, 4, [Load("force", [0, 0, 1e3], at=("beam", -1))])
    with pytest.raises(ValueError, match="adjoint = 'unrolled' is invalid"):
        static_path(model, StaticSettings(steps=1), adjoint="unrolled")
    const = static_path(model, StaticSettings(steps=1), adjoint=None)
    assert bool(np.all(const.converged))
