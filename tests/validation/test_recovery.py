"""Ply-level recovery (`beamjax.recovery`): ply strains and stresses against hand computations, the
failure criteria against their formulas, and derivatives against finite differences.

Hand computations are written here independently of the library: the rotated stiffness Q̄ from its
closed form, the stress rotation T_σ, the box's second moment of area, Bredt–Batho's shear flow.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import shared

import beamjax
from beamjax import recovery, sections
from beamjax.laminate import Laminate
from beamjax.materials import Isotropic, Lamina, Strength

STRENGTH = Strength(Xt=1.08e9, Xc=6.2e8, Yt=3.9e7, Yc=1.28e8, S=8.9e7)  # an E-glass/epoxy set
EGLASS = shared.EGLASS


def lamina(strength=STRENGTH):
    return Lamina(**EGLASS, strength=strength)


def hand_Q(E1, E2, G12, nu12):
    d = 1 - nu12**2 * E2 / E1
    return np.array([[E1 / d, nu12 * E2 / d, 0], [nu12 * E2 / d, E2 / d, 0], [0, 0, G12]])


def hand_qbar(Q, theta_deg):
    """Q̄ of a ply at angle θ (Jones, Mechanics of Composite Materials, Eq. 2.85)."""
    m, n = np.cos(np.radians(theta_deg)), np.sin(np.radians(theta_deg))
    q11, q12, q22, q66 = Q[0, 0], Q[0, 1], Q[1, 1], Q[2, 2]
    b11 = q11 * m**4 + 2 * (q12 + 2 * q66) * m**2 * n**2 + q22 * n**4
    b22 = q11 * n**4 + 2 * (q12 + 2 * q66) * m**2 * n**2 + q22 * m**4
    b12 = (q11 + q22 - 4 * q66) * m**2 * n**2 + q12 * (m**4 + n**4)
    b66 = (q11 + q22 - 2 * q12 - 2 * q66) * m**2 * n**2 + q66 * (m**4 + n**4)
    b16 = (q11 - q12 - 2 * q66) * m**3 * n + (q12 - q22 + 2 * q66) * m * n**3
    b26 = (q11 - q12 - 2 * q66) * m * n**3 + (q12 - q22 + 2 * q66) * m**3 * n
    return np.array([[b11, b12, b16], [b12, b22, b26], [b16, b26, b66]])


def hand_to_ply_axes(sigma_xs, theta_deg):
    """Stress rotation [σx, σs, τxs] -> [σ11, σ22, τ12] (T_σ)."""
    m, n = np.cos(np.radians(theta_deg)), np.sin(np.radians(theta_deg))
    T = np.array([[m * m, n * n, 2 * m * n], [n * n, m * m, -2 * m * n], [-m * n, m * n, m * m - n * n]])
    return T @ sigma_xs


def hand_criteria(s, X):
    """(max stress, Tsai–Hill, Tsai–Wu) of [σ11, σ22, τ12] for X = [Xt, Xc, Yt, Yc, S]."""
    Xt, Xc, Yt, Yc, S = X
    ms = max(s[0] / Xt if s[0] > 0 else -s[0] / Xc, s[1] / Yt if s[1] > 0 else -s[1] / Yc, abs(s[2]) / S)
    Xh, Yh = (Xt if s[0] > 0 else Xc), (Yt if s[1] > 0 else Yc)
    th = s[0] ** 2 / Xh**2 - s[0] * s[1] / Xh**2 + s[1] ** 2 / Yh**2 + s[2] ** 2 / S**2
    F11, F22 = 1 / (Xt * Xc), 1 / (Yt * Yc)
    tw = ((1 / Xt - 1 / Xc) * s[0] + (1 / Yt - 1 / Yc) * s[1] + F11 * s[0] ** 2 + F22 * s[1] ** 2
          + s[2] ** 2 / S**2 - np.sqrt(F11 * F22) * s[0] * s[1])
    return ms, th, tw


def assert_gradient_matches_central_differences(f, x0, h, label):
    """jax.grad of the scalar f at x0 against central differences of step h (1e-5 of the largest
    derivative), and not trivially zero."""
    g = np.asarray(jax.jit(jax.grad(f))(x0))
    fj = jax.jit(f)
    fd = np.array([(float(fj(x0.at[i].add(h))) - float(fj(x0.at[i].add(-h)))) / (2 * h)
                   for i in range(x0.size)])
    print(f"\n{label}: grad {g}, FD {fd}")
    assert np.max(np.abs(g - fd)) < 1e-5 * np.max(np.abs(fd))
    assert np.max(np.abs(g)) > 0


def strains_of(section, forces6):
    """Generalized strains (9,) of a section under the section forces [N, M2, M3, Q2, Q3, M1]."""
    D = np.asarray(section.stiffness())
    return jnp.asarray(np.concatenate([np.linalg.solve(D[:6, :6], forces6), np.zeros(3)]))


def test_axial_force_on_a_unidirectional_box_gives_F_over_area():
    """[0]_4 box (b = h = 1, e = 0.1) under N = 1 MN: σ11 = N / (perimeter e) in every ply at
    every face and point (N_ss = 0 with one material: σ22 = τ12 = 0)."""
    box = sections.box(1.0, 1.0, Laminate.from_angles(lamina(), [0.0] * 4, 0.025))
    rec = recovery.recover(box, strains_of(box, [1e6, 0, 0, 0, 0, 0]))
    assert rec.stress.shape == (4, 3, 4, 3, 3)
    np.testing.assert_allclose(rec.stress[..., 0], 1e6 / (4 * 0.1), rtol=1e-12)
    np.testing.assert_allclose(rec.stress[..., 1:], 0.0, atol=1e-9 * 2.5e6)


def test_tip_force_gives_Mc_over_I_at_the_root_through_the_beam_solver():
    """A 10 m [0]_4 box cantilever (16 elements) under a small tip force P along E3: at the root
    element's centre x_c the moment is M = P (L − x_c), and the top and bottom walls' mid-surface
    (the interface of plies 2 and 3) carries σ11 = ∓ M c / I with c = h/2 and the thin-walled
    I = b e h²/2 + e h³/6 + b e³/6 (𝔻_11 / E1 of a [0] box: E1 = Q11 − Q12²/Q22 because N_ss = 0).
    Through the thickness the wall bends as a plate with κ_ss = 0 (hoop = "Nss"), so the outer face
    adds Q11 κ_xx e/2. Element strains from the solved state."""
    P, L, N = 1e3, 10.0, 16
    scene = beamjax.load_scene({
        "materials": {"g": {"kind": "lamina", **EGLASS}},
        "laminates": {"uni": {"material": "g", "angles": [0.0] * 4, "thickness": 0.025}},
        "sections": {"box": {"shape": "box", "width": 1.0, "height": 1.0, "laminate": "uni"}},
        "beams": [{"name": "b", "points": [[0, 0, 0], [L, 0, 0]], "elements": N, "section": "box"}],
        "supports": [{"at": "b:start", "fix": "all"}],
        "loads": [{"kind": "force", "at": "b:end", "value": [0.0, 0.0, P]}],
        "analysis": {"kind": "static", "steps": 1}})
    res = beamjax.solve(scene)
    model = scene.build_model()
    q = jnp.concatenate([res["beams/b/x"][-1] - np.asarray(model.X), res["beams/b/rotation"][-1]], axis=1)
    eps = recovery.element_strains_of(model, q)
    assert eps.shape == (N, 9)
    rec = recovery.recover(scene.sections()["box"], eps[0])
    b = h = 1.0
    e = 0.1
    E1, Q11 = EGLASS["E1"], hand_Q(EGLASS["E1"], EGLASS["E2"], EGLASS["G12"], EGLASS["nu12"])[0, 0]
    I = b * e * h**2 / 2 + e * h**3 / 6 + b * e**3 / 6
    M = P * (L - L / (2 * N))
    sigma = M * (h / 2) / I
    outer = sigma + Q11 * M / (E1 * I) * e / 2
    top, bottom = 0, 2  # walls top, right, bottom, left
    mid = rec.stress[:, 1, 2, 0, 0]  # inner face of ply 3: n = 0
    print(f"\nroot σ11 top mid-surface {float(mid[top]):.6g}, hand -M c / I = {-sigma:.6g}; "
          f"outer face {float(rec.stress[top, 1, -1, 2, 0]):.6g}, hand {-outer:.6g}")
    assert float(mid[top]) == pytest.approx(-sigma, rel=1e-4)  # P up: the top wall in compression
    assert float(mid[bottom]) == pytest.approx(sigma, rel=1e-4)
    assert float(rec.stress[top, 1, -1, 2, 0]) == pytest.approx(-outer, rel=1e-4)
    assert float(rec.stress[bottom, 1, -1, 2, 0]) == pytest.approx(outer, rel=1e-4)


def test_isotropic_tube_in_torsion_carries_the_bredt_shear_flow():
    """A closed isotropic tube (R = 0.5, e = 0.01, the circle of four arcs) under a torque T: the
    mid-plane shear stress is T_B / (2 A_m e) at every recovery point, T_B = T · GJ_B / GJ the part
    carried by the closed cell (Bredt–Batho GJ_B = 4 A_m² G e / perimeter, GJ = GJ_B + perimeter
    G e³ / 3); the faces add ∓ G e κ1."""
    E, nu, R, e, T = 70e9, 0.3, 0.5, 0.01, 1e5
    steel = Isotropic(E, nu, 2700.0)
    tube = sections.tube(R, Laminate.from_angles(steel, [0.0], e))
    A, per = np.pi * R**2, 2 * np.pi * R
    G = E / (2 * (1 + nu))
    GJ_B = 4 * A**2 * G * e / per
    GJ = GJ_B + per * G * e**3 / 3
    assert float(tube.stiffness()[5, 5]) == pytest.approx(GJ, rel=1e-9)
    rec = recovery.recover(tube, strains_of(tube, [0, 0, 0, 0, 0, T]))
    tau = np.asarray(rec.stress[..., 0, :, 2])  # (W, P, faces): the one ply
    expected = T * GJ_B / GJ / (2 * A * e)
    np.testing.assert_allclose(np.abs(tau[..., 1]), expected, rtol=1e-9)
    kappa1 = T / GJ
    np.testing.assert_allclose(np.abs(tau[..., 0] - tau[..., 2]), 2 * G * e * kappa1, rtol=1e-9)


def test_two_cell_box_in_torsion_carries_the_multi_cell_bredt_shear_flows():
    """An isotropic two-cell box (b = 1, h = 0.6, web at ξ2 = 0.1, e = 0.01) under a torque T: each
    cell's walls carry its Bredt shear flow q_i κ1 (Φ q = 2A G e, Φ the cells' perimeters and −h
    for the shared web) and the web the difference of the two; the mid-plane shear stress is the
    flow over e at every recovery point."""
    E, nu, b, h, x, e, T = 70e9, 0.3, 1.0, 0.6, 0.1, 0.01, 1e5
    G = E / (2 * (1 + nu))
    sec = sections.two_cell_box(b, h, x, Laminate.from_angles(Isotropic(E, nu, 2700.0), [0.0], e))
    w = np.array([x + b / 2, b / 2 - x])  # left, right cell
    Phi = np.array([[2 * w[0] + 2 * h, -h], [-h, 2 * w[1] + 2 * h]])
    kappa1 = T / float(sec.effective()["GJ"])
    q = G * e * np.linalg.solve(Phi, 2 * w * h) * kappa1
    tau = np.abs(np.asarray(recovery.recover(sec, strains_of(sec, [0, 0, 0, 0, 0, T])).stress[..., 0, 1, 2]))
    # walls of two_cell_box: top_left, top_right, right, bottom_right, bottom_left, left, web
    expected = np.array([q[0], q[1], q[1], q[1], q[0], q[0], abs(q[0] - q[1])]) / e
    np.testing.assert_allclose(tau, np.broadcast_to(expected[:, None], tau.shape), rtol=1e-9)
    assert abs(q[0] - q[1]) > 0.05 * q[0]  # the web carries a flow of its own


def test_angle_ply_walls_under_axial_strain_match_qbar_by_hand_and_the_criteria():
    """A box of [θ, −θ, −θ, θ] walls (θ = 30°) under an axial strain ε: every wall has ε_xx = ε, the
    hoop strain of N_ss = 0, ε_ss = −A12/A22 ε, and no shear or curvature (balanced, the shear flow
    vanishes); each ply's stresses are Q̄(θ_k) [ε, ε_ss, 0] rotated by T_σ, and its failure
    indices and strength ratios follow the formulas."""
    theta = 30.0
    angles = [theta, -theta, -theta, theta]
    lam = Laminate.from_angles(lamina(), angles, 0.025)
    box = sections.box(1.0, 1.0, lam)
    eps = 1e-3
    rec = recovery.recover(box, jnp.zeros(9).at[0].set(eps))
    Q = hand_Q(EGLASS["E1"], EGLASS["E2"], EGLASS["G12"], EGLASS["nu12"])
    A = sum(0.025 * hand_qbar(Q, a) for a in angles)
    e_ss = -A[0, 1] / A[1, 1] * eps
    np.testing.assert_allclose(rec.wall_strains[..., 0], eps, rtol=1e-12)
    np.testing.assert_allclose(rec.wall_strains[..., 1], e_ss, rtol=1e-10)
    np.testing.assert_allclose(rec.wall_strains[..., 2:], 0.0, atol=1e-12 * eps)
    X = np.asarray(STRENGTH.as_array())
    for k, a in enumerate(angles):
        s = hand_to_ply_axes(hand_qbar(Q, a) @ np.array([eps, e_ss, 0.0]), a)
        np.testing.assert_allclose(rec.stress[:, :, k], np.broadcast_to(s, rec.stress[:, :, k].shape),
                                   rtol=1e-10, atol=1e-10 * np.abs(s).max())
        for criterion, value in zip(recovery.FAILURE_CRITERIA, hand_criteria(s, X)):
            fi = float(recovery.failure_index(jnp.asarray(s), jnp.asarray(X), criterion))
            assert fi == pytest.approx(value, rel=1e-12), criterion
            R = float(recovery.strength_ratio(jnp.asarray(s), jnp.asarray(X), criterion))
            at_failure = float(recovery.failure_index(jnp.asarray(R * s), jnp.asarray(X), criterion))
            assert at_failure == pytest.approx(1.0, rel=1e-12), criterion
    fi, wall, ply = recovery.section_failure(rec, "tsai_wu")
    per_ply = [hand_criteria(hand_to_ply_axes(hand_qbar(Q, a) @ np.array([eps, e_ss, 0.0]), a), X)[2]
               for a in angles]
    assert float(fi) == pytest.approx(max(per_ply), rel=1e-12)
    assert angles[int(ply)] * np.sign(angles[int(np.argmax(per_ply))]) > 0 and 0 <= int(wall) < 4


def test_ply_stresses_equal_qbar_times_laminate_strains_through_the_thickness():
    """Under a general strain state (bending, shear, twist) the ply-axes stresses equal the
    laminate-axes stresses Q̄ [ε_x, ε_s, γ_xs](n) rotated by T_σ at every face (two independent
    routes: the library rotates strains and applies Q)."""
    angles = [45.0, -30.0, 0.0, 90.0, 15.0]
    box = sections.box(1.2, 0.7, Laminate.from_angles(lamina(), angles, 0.02), torsion="warping")
    rec = recovery.recover(box, jnp.array([1e-4, 2e-4, -1e-4, 3e-5, -2e-5, 4e-4, 0, 0, 0]))
    Q = hand_Q(EGLASS["E1"], EGLASS["E2"], EGLASS["G12"], EGLASS["nu12"])
    n = np.asarray(rec.n)
    for w in range(4):
        for p in range(3):
            e0, kap = np.asarray(rec.wall_strains[w, p, :3]), np.asarray(rec.wall_strains[w, p, 3:])
            for k, a in enumerate(angles):
                for f in range(3):
                    s = hand_to_ply_axes(hand_qbar(Q, a) @ (e0 + n[w, k, f] * kap), a)
                    np.testing.assert_allclose(rec.stress[w, p, k, f], s, rtol=1e-9,
                                               atol=1e-9 * np.abs(s).max())
    # the warping theory has transverse shear: γ_xn of the wall, τ13/τ23 parabolic (zero at faces)
    assert np.max(np.abs(rec.transverse_strain[..., 1])) > 0
    np.testing.assert_allclose(rec.transverse_stress[:, :, 0, 0], 0.0, atol=1e-6)
    np.testing.assert_allclose(rec.transverse_stress[:, :, -1, 2], 0.0, atol=1e-6)


def test_failure_index_gradient_wrt_ply_angles_matches_finite_differences():
    """d(largest Tsai–Wu index of a CAS-like box under fixed section forces)/d(ply angles):
    jax.grad against central differences (h = 1e-4 degrees)."""
    forces = np.array([2e6, 4e5, -1e5, 5e4, 2e4, 1e5])

    def worst(angles):
        lam = Laminate.from_angles(lamina(), angles, 0.025)
        box = sections.box(1.0, 1.0, lam)
        D = box.stiffness()
        eps = jnp.concatenate([jnp.linalg.solve(D[:6, :6], jnp.asarray(forces)), jnp.zeros(3)])
        return recovery.section_failure(recovery.recover(box, eps), "tsai_wu")[0]

    assert_gradient_matches_central_differences(worst, jnp.array([40.0, -35.0, 10.0, 60.0]), 1e-4,
                                                "d(Tsai-Wu)/d(angles)")


def test_recovery_needs_a_laminated_section_and_strengths():
    with pytest.raises(ValueError, match="thin-walled"):
        recovery.recover(sections.rectangle(0.1, 0.2, Isotropic(2e11, 0.3, 7850.0)), jnp.zeros(9))
    box = sections.box(1.0, 1.0, Laminate.from_angles(lamina(strength=None), [0.0] * 4, 0.025))
    rec = recovery.recover(box, jnp.zeros(9).at[0].set(1e-4))
    with pytest.raises(Exception, match="strength"):
        jax.block_until_ready(recovery.section_failure(rec, "tsai_wu"))
    with pytest.raises(ValueError, match="Strength.Yc"):
        Strength(1.0, 1.0, 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="criterion"):
        recovery.failure_index(jnp.zeros(3), jnp.ones(5), "hashin")


def failure_scene(angles=(0.0, 0.0, 0.0, 0.0), elements=4, P=1e3):
    return beamjax.load_scene({
        "materials": {"g": {"kind": "lamina", **EGLASS,
                            "strength": dict(zip(("Xt", "Xc", "Yt", "Yc", "S"),
                                                 np.asarray(STRENGTH.as_array())))}},
        "laminates": {"skin": {"material": "g", "angles": list(angles), "thickness": 0.025}},
        "sections": {"box": {"shape": "box", "width": 1.0, "height": 1.0, "laminate": "skin"}},
        "beams": [{"name": "b", "points": [[0, 0, 0], [10.0, 0, 0]], "elements": elements, "section": "box"}],
        "supports": [{"at": "b:start", "fix": "all"}],
        "loads": [{"kind": "force", "at": "b:end", "value": [0.0, 0.0, P]}],
        "analysis": {"kind": "static", "steps": 1},
        "output": {"failure": list(recovery.FAILURE_CRITERIA)}})


def test_failure_output_of_a_solve_is_stored_located_and_differentiable(tmp_path):
    """``[output] failure``: per stored step and element the worst ply of the section. [0]_4 box under
    a tip force: at the root element the maximum-stress index is the compressed top wall's outer
    face, |σ11| / Xc with σ11 = M c / I + the plate term (as in the M c / I test); nothing at step 0.
    The file holds the same arrays; the Tsai–Wu index of the root is differentiable in the ply
    angles through the traced solve (jax.grad against central differences)."""
    import h5py

    P, L, N = 1e3, 10.0, 4
    scene = failure_scene(elements=N, P=P)
    out = tmp_path / "f.h5"
    res = beamjax.solve(scene, output=out)
    fi = res["beams/b/failure/max_stress"]
    assert fi.shape == (2, N) and np.all(fi[0] == 0)
    E1, e = EGLASS["E1"], 0.1
    Q11 = hand_Q(EGLASS["E1"], EGLASS["E2"], EGLASS["G12"], EGLASS["nu12"])[0, 0]
    I = e / 2 + e / 6 + e**3 / 6
    M = P * (L - L / (2 * N))
    sigma = M * 0.5 / I + Q11 * M / (E1 * I) * e / 2
    assert float(fi[1, 0]) == pytest.approx(sigma / float(STRENGTH.Xc), rel=1e-4)
    assert res["beams/b/failure/max_stress_wall"][1, 0] == 0
    assert res["beams/b/failure/max_stress_ply"][1, 0] == 3
    assert np.all(np.diff(fi[1]) < 0)  # the moment falls toward the tip
    with h5py.File(out) as f:
        for c in recovery.FAILURE_CRITERIA:
            for suffix in ("", "_wall", "_ply"):
                key = f"beams/b/failure/{c}{suffix}"
                np.testing.assert_array_equal(f[key][:], res[key])

    def root_tsai_wu(angles):
        return beamjax.solve(scene.set("laminates.skin.angles", angles))["beams/b/failure/tsai_wu"][-1, 0]

    assert_gradient_matches_central_differences(root_tsai_wu, jnp.array([10.0, -20.0, 30.0, 5.0]), 1e-3,
                                                "d(root Tsai-Wu)/d(angles) through the solve")


def test_failure_output_needs_strengths_and_a_loaded_state():
    d = failure_scene().to_dict()
    del d["materials"]["g"]["strength"]
    with pytest.raises(beamjax.scene.SceneError, match="materials.g.strength: missing"):
        beamjax.load_scene(d)
    d = failure_scene().to_dict()
    d["analysis"] = {"kind": "modal"}
    with pytest.raises(beamjax.scene.SceneError, match="output.failure: failure indices need"):
        beamjax.load_scene(d)
    d = failure_scene().to_dict()
    d["output"]["failure"] = ["tsai_wu", "tsai_wu"]
    with pytest.raises(beamjax.scene.SceneError, match="output.failure: each value may appear only once"):
        beamjax.load_scene(d)
    d = failure_scene().to_dict()
    d["materials"]["g"]["strength"]["S"] = 0.0
    with pytest.raises(beamjax.scene.SceneError, match="materials.g.strength.S"):
        beamjax.load_scene(d)
