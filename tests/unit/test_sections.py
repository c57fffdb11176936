"""Tests of beamjax.sections: 𝔻 (F12)-(F14f), mass (F15), solids (§3.2) and given matrices.

Reference values: closed forms (thin-walled moments, Bredt-Batho, G Σ L e³/3, St-Venant torsion of a
rectangle from Timoshenko & Goodier's table), the material sets of docs/formulation.md, and the S8R shell
cantilever of ``tests/data/shell_box_cantilever.json`` (an independent CalculiX shell model, described in
docs/validation.md), compared through an independent linear Timoshenko
beam computation written here.
"""

import json
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import shared

from beamjax import sections as S
from beamjax.laminate import Laminate, reduced_wall_matrix
from beamjax.materials import Isotropic, Lamina

DATA = shared.DATA

# docs/formulation.md §9: candidate A (glass-epoxy) and set B (Scotchply E-glass/epoxy, G23 = 3 GPa).
MAT_A = Lamina(**shared.EGLASS)
MAT_B = Lamina(38.6e9, 8.27e9, 4.14e9, 0.26, 1800.0, G13=4.14e9, G23=3.0e9)
ISO = Isotropic(1.0, 0.3, 1.0)
E_ISO, NU, G_ISO, K_SHEAR = 1.0, 0.3, 1.0 / 2.6, 5.0 / 6.0
D11_OWN = lambda e: E_ISO * e**3 / (12 * (1 - NU**2))  # noqa: E731  own-wall D̄11, hoop="Nss"

MIRROR = np.diag([1.0, 1, 1, -1, -1, -1, 1, 1, 1])  # x -> -x: shear strains γ2, γ3, κ1 are odd


def iso_wall(e):
    return Laminate.from_angles(ISO, [0.0], e)


def lam_B(angles, t=0.025):
    return Laminate.from_angles(MAT_B, angles, t)


def cas(theta=30.0, mat=MAT_B):
    p = Laminate.from_angles(mat, [theta] * 4, 0.025)
    m = Laminate.from_angles(mat, [-theta] * 4, 0.025)
    return S.box(1.0, 1.0, walls=dict(top=p, left=p, bottom=m, right=m))


def cus(theta=30.0, mat=MAT_B):
    return S.box(1.0, 1.0, Laminate.from_angles(mat, [theta] * 4, 0.025))


def check_D(D, rtol=1e-12):
    """𝔻 is symmetric and positive semi-definite."""
    D = np.asarray(D)
    assert D.shape == (9, 9)
    scale = np.max(np.abs(D))
    assert np.max(np.abs(D - D.T)) <= rtol * scale
    assert np.min(np.linalg.eigvalsh(D)) >= -1e-11 * scale
    return D


def rel(a, b):
    return abs(float(a) - float(b)) / abs(float(b))


# ------------------------------------------------------------------------------------------------
# Closed forms, isotropic walls
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("b,h", [(1.0, 1.0), (2.0, 1.0)])
@pytest.mark.parametrize("torsion", ["flow", "warping", "paper"])
def test_isotropic_box_closed_forms(b, h, torsion):
    e = 0.1
    D = check_D(S.box(b, h, iso_wall(e), torsion=torsion).stiffness())
    Ge = G_ISO * e
    assert rel(D[0, 0], E_ISO * e * 2 * (b + h)) < 1e-10
    # EI about E2 (κ2): flanges b at ±h/2, webs h, plus own-wall bending of the flanges
    assert rel(D[1, 1], E_ISO * e * (b * h**2 / 2 + h**3 / 6) + 2 * b * D11_OWN(e)) < 1e-10
    assert rel(D[2, 2], E_ISO * e * (h * b**2 / 2 + b**3 / 6) + 2 * h * D11_OWN(e)) < 1e-10
    L_tot, area = 2 * (b + h), b * h
    if torsion == "paper":
        # ∫(Ā66 r_n² + A^H55 r_t² + D̄66) ds with r_n = -h/2 on flanges, -b/2 on webs
        gj = (Ge * (b * h**2 + h * b**2) / 2 + K_SHEAR * Ge * (b**3 + h**3) / 6
              + L_tot * G_ISO * e**3 / 12)
        assert rel(D[3, 3], Ge * 2 * b + K_SHEAR * Ge * 2 * h) < 1e-10
        assert rel(D[4, 4], Ge * 2 * h + K_SHEAR * Ge * 2 * b) < 1e-10
    else:
        # Bredt-Batho 4 A² G e / L plus the St-Venant wall term G L e³/3
        gj = 4 * area**2 * Ge / L_tot + G_ISO * L_tot * e**3 / 3
        if torsion == "flow":  # shear stiffness M: membrane shear of the walls parallel to γ
            assert rel(D[3, 3], Ge * 2 * b) < 1e-10 and rel(D[4, 4], Ge * 2 * h) < 1e-10
    assert rel(D[5, 5], gj) < 1e-10
    assert rel(S.box(b, h, iso_wall(e), torsion=torsion).effective()["GJ"], gj) < 1e-10


@pytest.mark.parametrize("n", [8, 128])
@pytest.mark.parametrize("torsion", ["flow", "warping", "paper"])
def test_isotropic_tube_closed_forms(n, torsion):
    R, e = 1.3, 0.02
    D = check_D(S.tube(R, iso_wall(e), n_sides=n, torsion=torsion).stiffness())
    L = 2 * R * np.sin(np.pi / n)  # wall length; apothem R_m
    Rm = R * np.cos(np.pi / n)
    P = n * L
    Ge = G_ISO * e
    assert rel(D[0, 0], E_ISO * e * P) < 1e-10
    ei = E_ISO * e * P * (Rm**2 / 2 + L**2 / 24) + P * D11_OWN(e) / 2
    assert rel(D[1, 1], ei) < 1e-10 and rel(D[2, 2], ei) < 1e-10
    assert abs(D[1, 2]) < 1e-12 * ei
    if torsion == "paper":
        gj = P * (Ge * Rm**2 + K_SHEAR * Ge * L**2 / 12 + G_ISO * e**3 / 12)
    else:
        gj = 4 * (P * Rm / 2) ** 2 * Ge / P + P * G_ISO * e**3 / 3
    assert rel(D[5, 5], gj) < 1e-10


@pytest.mark.parametrize("torsion", ["flow", "warping", "paper"])
def test_circular_tube_of_arcs_closed_forms(torsion):
    """The tube of four quarter-circle walls against the circle's closed forms: EA = E e 2πR,
    EI = E e πR³ + πR D̄11, GJ (Bredt–Batho) = 4(πR²)² G e / 2πR + 2πR G e³/3 (the paper's map:
    2πR (G e R² + G e³/12))."""
    R, e = 1.3, 0.02
    D = check_D(S.tube(R, iso_wall(e), torsion=torsion).stiffness())
    P, Ge = 2 * np.pi * R, G_ISO * e
    assert rel(D[0, 0], E_ISO * e * P) < 1e-10
    ei = E_ISO * e * np.pi * R**3 + np.pi * R * D11_OWN(e)
    assert rel(D[1, 1], ei) < 1e-10 and rel(D[2, 2], ei) < 1e-10 and abs(D[1, 2]) < 1e-12 * ei
    gj = P * (Ge * R**2 + G_ISO * e**3 / 12) if torsion == "paper" else \
        4 * (np.pi * R**2) ** 2 * Ge / P + P * G_ISO * e**3 / 3
    assert rel(D[5, 5], gj) < 1e-10
    m, J = S.tube(R, iso_wall(e)).mass()
    assert rel(m, e * P) < 1e-12 and rel(J[0, 0], e * P * R**2 + P * e**3 / 12) < 1e-10


def test_polygonal_tube_tends_to_the_circle_like_one_over_n_squared():
    R, e = 1.0, 0.01
    exact = np.asarray(S.tube(R, iso_wall(e)).stiffness())
    err = {n: np.abs(np.diag(np.asarray(S.tube(R, iso_wall(e), n_sides=n).stiffness()))[[0, 1, 5]]
                     / np.diag(exact)[[0, 1, 5]] - 1) for n in (32, 64, 128)}
    print("\npolygonal tube, relative error of EA, EI, GJ:", {n: e.tolist() for n, e in err.items()})
    for a, b in ((32, 64), (64, 128)):
        assert np.all((1.9 < np.log2(err[a] / err[b])) & (np.log2(err[a] / err[b]) < 2.1))


def test_d_section_of_an_arc_and_a_flat_wall():
    """A half circle (one arc of 180°) closed by its diameter: Bredt–Batho with A = πR²/2 and the
    perimeter (π + 2)R; EA; the polygon builder's orientation handling with arcs (the same walls
    given counter-clockwise, the sweep negated with the reversal)."""
    R, e = 0.8, 0.01
    cw = S.polygon([[-R, 0.0], [R, 0.0]], iso_wall(e), closed=True, sweeps=[180.0, 0.0])  # over the top
    P, A = (np.pi + 2) * R, 0.5 * np.pi * R**2
    D = check_D(cw.stiffness())
    assert rel(D[0, 0], E_ISO * e * P) < 1e-10
    # torsion about the shear centre (the section is not symmetric about E3's normal axis)
    assert rel(cw.effective()["GJ"], 4 * A**2 * G_ISO * e / P + P * G_ISO * e**3 / 3) < 1e-10
    # the centroid of the thin D: (arc πR · 2R/π) / P above the diameter
    assert rel(cw.mass_centre()[1], 2 * R**2 / P) < 1e-12 and abs(cw.mass_centre()[0]) < 1e-14
    ccw = S.polygon([[R, 0.0], [-R, 0.0]], iso_wall(e), closed=True, sweeps=[-180.0, 0.0])  # over the top
    np.testing.assert_allclose(ccw.stiffness(), D, rtol=0, atol=1e-11 * np.max(np.abs(D)))
    with pytest.raises(ValueError, match="below a full turn"):
        S.polygon([[-R, 0.0], [R, 0.0]], iso_wall(e), closed=True, sweeps=[360.0, 0.0])


def test_curved_walls_are_differentiable_in_sweep_radius_and_ply_angles():
    """Gradients of GJ and EI of curved sections against central differences: w.r.t. a wall's
    sweep (through 0: a straight wall), the tube radius, and the ply angles of a composite tube."""
    pts = np.array([[-0.5, 0.3], [0.5, 0.3], [0.5, -0.3], [-0.5, -0.3]])

    def box_with_arc(sw):  # the top wall bulges by sw degrees
        sec = S.polygon(pts, lam_B([30, -30, 0, 90]), closed=True, sweeps=jnp.stack([sw, 0.0, 0.0, 0.0]))
        D = sec.stiffness()
        return jnp.stack([D[5, 5], D[1, 1], D[1, 5]])

    for sw0 in (0.0, 40.0):
        g = np.asarray(jax.jacfwd(box_with_arc)(jnp.asarray(sw0)))
        h = 1e-3
        fd = (np.asarray(box_with_arc(jnp.asarray(sw0 + h)))
              - np.asarray(box_with_arc(jnp.asarray(sw0 - h)))) / (2 * h)
        np.testing.assert_allclose(g, fd, rtol=1e-5)
        assert np.all(np.isfinite(g)) and abs(g[0]) > 0
    straight = np.asarray(S.polygon(pts, lam_B([30, -30, 0, 90]), closed=True).stiffness())
    np.testing.assert_allclose(box_with_arc(jnp.asarray(1e-9))[0], straight[5, 5], rtol=1e-9)

    def tube(x):
        D = S.tube(x[0], Laminate.from_angles(MAT_B, x[1:], 0.01)).stiffness()
        return jnp.stack([D[5, 5], D[0, 5], D[1, 1]])

    x0 = jnp.array([0.7, 20.0, -35.0, 50.0])
    J = np.asarray(jax.jacrev(tube)(x0))
    for i, h in enumerate((1e-6, 1e-3, 1e-3, 1e-3)):
        e = jnp.zeros(4).at[i].set(h)
        fd = (np.asarray(tube(x0 + e)) - np.asarray(tube(x0 - e))) / (2 * h)
        np.testing.assert_allclose(J[:, i], fd, rtol=1e-5, atol=1e-9 * np.max(np.abs(fd)))


def multi_cell_bredt(widths, h, e):
    """Isotropic boxes of cells side by side (widths along E2, height h, walls e): the multi-cell
    Bredt–Batho GJ = 4 Aᵀ Φ⁻¹ A (Φ_ii the cell's perimeter, Φ_i,i+1 = -h the shared web, over
    G e) plus the St-Venant term G e³/3 of every wall, and the total wall length."""
    A = np.array([w * h for w in widths])
    n = len(widths)
    Phi = np.diag([2 * w + 2 * h for w in widths]) - h * (np.eye(n, k=1) + np.eye(n, k=-1))
    total = 2 * sum(widths) + (n + 1) * h
    return 4 * A @ np.linalg.solve(Phi / (G_ISO * e), A) + G_ISO * total * e**3 / 3, total


@pytest.mark.parametrize("torsion", ["flow", "warping"])
def test_two_cell_box_closed_forms(torsion):
    """An isotropic two-cell box (b = 1, h = 0.6, the web off-centre at ξ2 = 0.1): EA, EI2 and the
    multi-cell Bredt–Batho GJ (about the shear centre: `effective`) to 1e-10."""
    b, h, x, e = 1.0, 0.6, 0.1, 0.01
    sec = S.two_cell_box(b, h, x, iso_wall(e), torsion=torsion)
    assert len(sec.cells) == 2 and sec.closed
    D = check_D(sec.stiffness())
    gj, total = multi_cell_bredt([x + b / 2, b / 2 - x], h, e)
    assert rel(D[0, 0], E_ISO * e * total) < 1e-10
    ei2 = E_ISO * e * (2 * b * (h / 2) ** 2 + 3 * h**3 / 12) + 2 * b * D11_OWN(e)
    assert rel(D[1, 1], ei2) < 1e-10
    assert rel(sec.effective()["GJ"], gj) < 1e-10
    # the web carries torsion: the single box of the same outline is 6.6 % less stiff (q1 ≠ q2)
    assert sec.effective()["GJ"] > S.box(b, h, iso_wall(e), torsion=torsion).effective()["GJ"]


def test_three_cells_from_a_graph_of_named_points():
    """Three cells side by side from `cells` (walls in no particular order, webs pointing down or
    up): multi-cell Bredt–Batho GJ with the 3×3 Φ, and EA."""
    h, e, xs = 0.5, 0.02, [-0.6, -0.1, 0.2, 0.6]
    lam = iso_wall(e)
    pts = {**{f"T{i}": (x, h / 2) for i, x in enumerate(xs)},
           **{f"B{i}": (x, -h / 2) for i, x in enumerate(xs)}}
    walls = ([{"from": f"T{i}", "to": f"T{i + 1}", "laminate": lam} for i in range(3)]
             + [{"from": f"B{i + 1}", "to": f"B{i}", "laminate": lam} for i in range(3)]
             + [{"from": "B0", "to": "T0", "laminate": lam}, {"from": "T3", "to": "B3", "laminate": lam},
                {"from": "T1", "to": "B1", "laminate": lam}, {"from": "B2", "to": "T2", "laminate": lam}])
    sec = S.cells(pts, walls[::-1])
    assert len(sec.cells) == 3
    gj, total = multi_cell_bredt(np.diff(xs), h, e)
    assert rel(sec.effective()["GJ"], gj) < 1e-10
    assert rel(sec.stiffness()[0, 0], E_ISO * e * total) < 1e-10


def test_cells_of_one_loop_equal_box_and_a_vanishing_web_gives_the_single_cell():
    lams = [lam_B([30] * 4), lam_B([-30] * 4), lam_B([45, -45, 0, 0]), lam_B([0, 90, 0, 10], 0.03)]
    ref = S.box(1.2, 0.8, walls=dict(zip(("top", "right", "bottom", "left"), lams)))
    pts = {"a": (-0.6, 0.4), "b": (0.6, 0.4), "c": (0.6, -0.4), "d": (-0.6, -0.4)}
    walls = [{"from": f, "to": t, "laminate": lam} for (f, t), lam in zip(["ab", "bc", "cd", "da"], lams)]
    one = S.cells(pts, [walls[2], walls[0], walls[3], walls[1]])  # clockwise walls, any order
    D = check_D(ref.stiffness())
    np.testing.assert_allclose(one.stiffness(), D, rtol=0, atol=1e-12 * np.max(np.abs(D)))
    # a web of vanishing thickness (1e-6 of the skins): the two-cell box tends to the one-cell one
    thin = S.two_cell_box(1.2, 0.8, 0.2, walls={"top_left": lams[0], "top_right": lams[0], "right": lams[1],
                                                "bottom_right": lams[2], "bottom_left": lams[2],
                                                "left": lams[3], "web": lam_B([0] * 4, 0.025e-6)})
    np.testing.assert_allclose(thin.stiffness()[:6, :6], D[:6, :6], rtol=0, atol=1e-5 * np.max(np.abs(D)))
    # an open branch (a flat stub at the top right corner) adds its own wall: E e L to EA
    iso = [{**w, "laminate": iso_wall(0.01)} for w in walls]
    stub = S.cells({**pts, "s": (0.9, 0.4)}, iso + [{"from": "b", "to": "s", "laminate": iso_wall(0.01)}])
    assert len(stub.cells) == 1
    assert rel(stub.stiffness()[0, 0] - S.cells(pts, iso).stiffness()[0, 0], E_ISO * 0.01 * 0.3) < 1e-10


def test_cells_are_differentiable_in_the_web_position_and_its_plies():
    def f(x):
        sec = S.two_cell_box(1.0, 0.6, x[0], walls={"web": Laminate.from_angles(MAT_B, x[1:], 0.02)},
                             laminate=lam_B([30, -30, 0, 90]))
        D = sec.stiffness()
        return jnp.stack([D[5, 5], D[1, 5], D[2, 2], sec.effective()["GJ"]])

    x0 = jnp.array([0.15, 20.0, -40.0])
    J = np.asarray(jax.jacrev(f)(x0))
    for i, h in enumerate((1e-6, 1e-3, 1e-3)):
        e = jnp.zeros(3).at[i].set(h)
        fd = (np.asarray(f(x0 + e)) - np.asarray(f(x0 - e))) / (2 * h)
        np.testing.assert_allclose(J[:, i], fd, rtol=1e-5, atol=1e-9 * np.max(np.abs(fd)))


def test_cells_refuse_what_is_not_a_section():
    lam = iso_wall(0.01)
    pts = {"a": (0.0, 0.0), "b": (1.0, 0.0), "c": (1.0, 1.0)}
    for walls, match in [
        ([{"from": "a", "to": "x", "laminate": lam}], r"walls\[0\].to = 'x' is not a point"),
        ([{"from": "a", "to": "a", "laminate": lam}], "runs from 'a' to itself"),
        ([{"from": "a", "to": "b"}], "needs 'laminate'"),
        ([{"from": "a", "to": "b", "laminate": lam, "web": 1}], "unknown key"),
    ]:
        with pytest.raises(ValueError, match=match):
            S.cells(pts, walls)
    with pytest.raises(ValueError, match="web_at = 0.6 is invalid"):
        S.two_cell_box(1.0, 0.5, 0.6, lam)


@pytest.mark.parametrize("shape", ["I", "channel"])
@pytest.mark.parametrize("torsion", ["flow", "warping"])
def test_open_sections_closed_forms(shape, torsion):
    w, h, e = 0.8, 1.2, 0.05
    sec = getattr(S, shape)(w, h, iso_wall(e), torsion=torsion)
    D = check_D(sec.stiffness())
    L_tot = 2 * w + h
    gj = G_ISO * L_tot * e**3 / 3  # open section: G Σ L e³/3
    assert rel(sec.effective()["GJ"], gj) < 1e-10
    if shape == "I" or torsion == "warping":  # no shear-centre offset (I) or no coupling (F14)
        assert rel(D[5, 5], gj) < 1e-10
    else:  # channel, flow: the pole-shear-centre coupling h makes the diagonal stiffer
        assert D[5, 5] > gj * (1 + 1e-3) and abs(D[4, 5]) > 0
    assert rel(D[0, 0], E_ISO * e * L_tot) < 1e-10
    ei2 = E_ISO * e * (2 * w * (h / 2) ** 2 + h**3 / 12) + 2 * w * D11_OWN(e)
    assert rel(D[1, 1], ei2) < 1e-10
    if shape == "I":
        ei3 = E_ISO * e * 2 * w**3 / 12 + h * D11_OWN(e)
        np.testing.assert_allclose(sec.mass_centre(), [0.0, 0.0], atol=1e-15)
    else:
        c2 = w**2 / L_tot  # mass centre of the C
        ei3 = E_ISO * e * (2 * (w**3 / 12 + w * (w / 2 - c2) ** 2) + h * c2**2) + h * D11_OWN(e)
        np.testing.assert_allclose(sec.mass_centre(), [c2, 0.0], atol=1e-14)
    assert rel(D[2, 2], ei3) < 1e-10


# ------------------------------------------------------------------------------------------------
# docs/formulation.md (material sets)
# ------------------------------------------------------------------------------------------------


def _assert_entries(D, expected, rtol):
    for (i, j), v in expected.items():
        assert rel(D[i, j], v) < rtol, ((i, j), D[i, j], v)


def test_appendix_isotropic_square_box():
    lam = iso_wall(0.1)
    paper = {
        (0, 0): 0.4, (0, 6): 0.0333333, (0, 7): 0.0333333, (1, 1): 0.0668498, (2, 2): 0.0668498,
        (3, 3): 0.141026, (4, 4): 0.141026, (5, 5): 0.0492735, (6, 6): 0.00379579,
        (7, 7): 0.00379579, (6, 7): 0.00208333, (8, 8): 0.00836386,
    }
    for torsion, changes in [
        ("paper", {}),
        ("warping", {(5, 5): 0.0389744}),
        ("flow", {(5, 5): 0.0389744, (3, 3): 0.0769231, (4, 4): 0.0769231}),
    ]:
        D = check_D(S.box(1.0, 1.0, lam, torsion=torsion).stiffness())
        expected = {**paper, **changes}
        _assert_entries(D, expected, 1e-5)
        # the listed entries are the only nonzero ones
        mask = np.zeros((9, 9), bool)
        for i, j in expected:
            mask[i, j] = mask[j, i] = True
        assert np.max(np.abs(D[~mask])) < 1e-14
    # W: exactly G(4 A_e² e / L + L e³/3)
    D_w = S.box(1.0, 1.0, lam, torsion="warping").stiffness()
    assert rel(D_w[5, 5], G_ISO * (0.1 + 4e-3 / 3)) < 1e-12
    D_mss = S.box(1.0, 1.0, lam, torsion="paper", hoop="Nss_Mss").stiffness()
    assert rel(D_mss[1, 1], 0.0668333) < 1e-5
    assert rel(S.box(2.0, 1.0, lam, torsion="paper").stiffness()[5, 5], 0.163654) < 1e-5
    assert rel(S.box(2.0, 1.0, lam, torsion="warping").stiffness()[5, 5], 0.103333) < 1e-5
    assert rel(S.box(2.0, 1.0, lam, torsion="flow").stiffness()[5, 5], 0.103333) < 1e-5


def test_appendix_128gon_tube():
    lam = iso_wall(0.02)
    Dp = check_D(S.tube(1.0, lam, n_sides=128, torsion="paper").stiffness())
    Df = check_D(S.tube(1.0, lam, n_sides=128).stiffness())
    assert rel(Dp[1, 1], 0.062803) < 1e-5 and rel(Df[1, 1], 0.062803) < 1e-5
    # the appendix GJ 0.048308 is the paper map's; flow/W give Bredt + St-Venant = 0.048305
    assert rel(Dp[5, 5], 0.048308) < 1e-5
    assert rel(Df[5, 5], 0.0483047) < 1e-5
    for D in (Dp, Df):  # the circular limits πR³eE and 2πR³eG
        assert rel(D[1, 1], np.pi * 0.02) < 1e-3 and rel(D[5, 5], 2 * np.pi * 0.02 * G_ISO) < 1e-3


def test_appendix_candidate_A_box_and_mass():
    lam = Laminate.from_angles(MAT_A, [45, -45, -45, 45], 0.025)
    assert rel(reduced_wall_matrix(lam)[0, 0], 2.49757e9) < 1e-5
    common = {
        (0, 0): 9.9903e9, (1, 1): 1.6700e9, (2, 2): 1.6700e9, (0, 6): 8.3252e8, (0, 7): 8.3252e8,
        (6, 6): 9.4890e7, (7, 7): 9.4890e7, (6, 7): 5.2033e7, (8, 8): 2.0895e8,
    }
    Dp = check_D(S.box(1.0, 1.0, lam, torsion="paper").stiffness())
    _assert_entries(Dp, {**common, (3, 3): 4.2382e9, (4, 4): 4.2382e9, (5, 5): 1.7797e9,
                         (5, 6): -5.7208e5, (5, 7): -5.7208e5}, 1e-4)
    Dw = check_D(S.box(1.0, 1.0, lam, torsion="warping").stiffness())
    _assert_entries(Dw, {**common, (3, 3): 4.2382e9, (5, 5): 1.6234e9, (5, 6): -1.1442e6,
                         (5, 7): -1.1442e6}, 1e-4)
    sec = S.box(1.0, 1.0, lam)
    Df = check_D(sec.stiffness())
    _assert_entries(Df, {**common, (3, 3): 3.2040e9, (4, 4): 3.2040e9, (5, 5): 1.6234e9,
                         (5, 6): -1.1442e6, (5, 7): -1.1442e6}, 1e-4)
    C = np.asarray(reduced_wall_matrix(lam))  # Bredt-Batho 4A²Ā66/L (1.6020e9) + 4 D̄66 L
    assert rel(Df[5, 5], C[1, 1] + 16 * C[4, 4]) < 1e-12
    m, J = sec.mass()
    assert rel(m, 787.56) < 1e-6
    np.testing.assert_allclose(np.diag(J), [263.18, 131.59, 131.59], rtol=2e-5)
    assert np.max(np.abs(J - np.diag(np.diag(J)))) < 1e-12


def test_appendix_set_B_flow_boxes():
    # [30]_4 wall and the flow-theory wall matrix (F14b)
    C = reduced_wall_matrix(lam_B([30] * 4))
    c_hat, c, a66 = S.flow_wall_matrix(C)
    _assert_entries(np.asarray(C), {(0, 0): 2.18366e9, (0, 1): 7.10103e8, (1, 1): 7.84600e8,
                                    (3, 3): 2.20660e6, (3, 4): 7.95541e5, (4, 4): 7.61175e5}, 1e-5)
    assert rel(c_hat[0, 0], 1.54098e9) < 1e-5
    assert rel(a66, 7.84600e8) < 1e-5 and rel(c[0], 7.10103e8) < 1e-5

    D = check_D(S.box(1.0, 1.0, lam_B([45, -45, -45, 45])).stiffness())
    _assert_entries(D, {(0, 0): 5.0222e9, (1, 1): 8.3989e8, (2, 2): 8.3989e8, (3, 3): 2.1598e9,
                        (4, 4): 2.1598e9, (5, 5): 1.0943e9, (0, 6): 4.1852e8, (0, 7): 4.1852e8,
                        (5, 6): -9.6174e5, (5, 7): -9.6174e5}, 1e-4)
    D6 = D[:6, :6]
    assert np.max(np.abs(D6 - np.diag(np.diag(D6)))) < 1e-8 * np.max(D6)  # no linear coupling

    sec = cas()
    D = check_D(sec.stiffness())
    _assert_entries(D, {(0, 0): 8.7346e9, (1, 1): 1.1924e9, (2, 2): 1.1924e9, (1, 2): -1.6067e8,
                        (3, 3): 1.5692e9, (4, 4): 1.5692e9, (5, 5): 7.9678e8, (0, 3): 1.4202e9,
                        (0, 4): 1.4202e9, (1, 5): -3.5823e8, (2, 5): 3.5823e8, (0, 6): 7.2789e8,
                        (0, 7): 7.2789e8}, 1e-4)
    eff = sec.effective()
    _assert_entries({(0, 0): eff["EA"], (1, 1): eff["EI2"], (2, 2): eff["EI3"], (5, 5): eff["GJ"]},
                    {(0, 0): 6.1639e9, (1, 1): 1.0313e9, (2, 2): 1.0313e9, (5, 5): 6.0709e8}, 1e-4)

    sec = cus()
    D = check_D(sec.stiffness())
    _assert_entries(D, {(0, 0): 8.7346e9, (1, 1): 1.3531e9, (2, 2): 1.3531e9, (3, 3): 1.5692e9,
                        (4, 4): 1.5692e9, (5, 5): 7.9678e8, (0, 5): -1.4202e9, (1, 3): 7.1010e8,
                        (2, 4): -7.1010e8, (5, 6): -1.1994e8, (5, 7): -1.1994e8}, 1e-4)
    eff = sec.effective()
    _assert_entries({(0, 0): eff["EA"], (1, 1): eff["EI2"], (5, 5): eff["GJ"]},
                    {(0, 0): 6.2032e9, (1, 1): 1.0317e9, (5, 5): 5.6586e8}, 1e-4)
    diag = sec.effective(mode="diagonal")
    assert float(diag["EA"]) == float(D[0, 0]) and float(diag["GA3"]) == float(D[4, 4])


def test_cas_cus_coupling_signs():
    """Signs explained in the module docstring; CAS ↔ bending-twist, CUS ↔ extension-twist."""
    Dc, Du = np.asarray(cas().stiffness()), np.asarray(cus().stiffness())
    s = np.max(np.abs(Dc[:6, :6]))
    # CUS: extension-twist and bending-shear, no bending-twist or extension-shear
    assert Du[0, 5] < 0 and Du[1, 3] > 0 and Du[2, 4] < 0
    assert max(abs(Du[1, 5]), abs(Du[2, 5]), abs(Du[0, 3]), abs(Du[0, 4])) < 1e-12 * s
    # CAS: bending-twist and extension-shear, no extension-twist
    assert Dc[1, 5] < 0 and Dc[2, 5] > 0 and Dc[0, 3] > 0 and Dc[0, 4] > 0
    assert abs(Dc[0, 5]) < 1e-12 * s
    # a CUS box pulled free of torque twists positively (right-handed about +E1)
    e6 = np.linalg.solve(Du[:6, :6], np.eye(6)[0])
    assert e6[5] > 0
    # closed forms of §3.1 for the [30]_4 box (b = h = 1)
    C = np.asarray(reduced_wall_matrix(lam_B([30] * 4)))
    a16 = C[0, 1]
    assert rel(Du[0, 5], -2 * a16) < 1e-12 and rel(Du[1, 3], a16) < 1e-12
    assert rel(Dc[0, 3], 2 * a16) < 1e-12
    assert rel(Dc[1, 5], -a16 / 2 - 4 * C[3, 4]) < 1e-12


# ------------------------------------------------------------------------------------------------
# Shell model: linear Timoshenko cantilever from 𝔻_6
# ------------------------------------------------------------------------------------------------


def _tip_flexibility(D6, L):
    """(6,6) tip flexibility of a clamped-free beam: [u; θ](L) = F_tip [F; M].

    Unit-load method: section forces S6(x) = [N, M2, M3, Q2, Q3, M1] = B(x) P from the tip load
    P = [Fx, Fy, Fz, Mx, My, Mz] (moment about x: m = M + (L-x) E1 × F; M2 = m2, M3 = -m3 because
    κ3 ≈ -θ3'), and the tip displacement is ∫ Bᵀ 𝔻_6⁻¹ B dx (quadratic in x: 2-point Gauss).
    """
    C6 = np.linalg.inv(D6)

    def B(x):
        a = L - x
        Bm = np.zeros((6, 6))
        Bm[0, 0] = Bm[3, 1] = Bm[4, 2] = Bm[5, 3] = 1.0
        Bm[1, 4], Bm[1, 2] = 1.0, -a  # M2 = My - a Fz
        Bm[2, 5], Bm[2, 1] = -1.0, -a  # M3 = -(Mz + a Fy)
        return Bm

    xg = 0.5 * L * (1 + np.array([-1.0, 1.0]) / np.sqrt(3))
    return sum(0.5 * L * B(x).T @ C6 @ B(x) for x in xg)


def test_tip_flexibility_helper_isotropic():
    """The helper itself: Timoshenko closed forms FL³/3EI + FL/GA, ML/EI, TL/GJ."""
    D6 = np.diag([2.0, 3.0, 5.0, 7.0, 11.0, 13.0])
    Fl = _tip_flexibility(D6, 4.0)
    assert np.isclose(Fl[2, 2], 64 / 9 + 4 / 11) and np.isclose(Fl[1, 1], 64 / 15 + 4 / 7)
    assert np.isclose(Fl[4, 4], 4 / 3) and np.isclose(Fl[3, 3], 4 / 13) and np.isclose(Fl[0, 0], 2)
    assert np.isclose(Fl[4, 2], -16 / 6) and np.isclose(Fl[5, 1], 16 / 10)  # θy(Fz) < 0, θz(Fy) > 0


@pytest.mark.parametrize("case", ["CAS_30", "CUS_30"])
def test_shell_box_cantilever(case):
    ref = json.loads((DATA / "shell_box_cantilever.json").read_text())
    geo, mat = ref["geometry"], ref["lamina"]
    lamina = Lamina(mat["E1"], mat["E2"], mat["G12"], mat["nu12"], mat["density"],
                    G13=mat["G13"], G23=mat["G23"])
    t = geo["ply_thickness"]
    sec = (cas if case.startswith("CAS") else cus)(30.0, mat=lamina)
    assert geo["midline_width_b_along_E2"] == 1.0 and geo["midline_height_h_along_E3"] == 1.0
    assert t * geo["plies_per_wall"] == geo["wall_thickness"] == 0.1
    Fl = _tip_flexibility(np.asarray(check_D(sec.stiffness()))[:6, :6], geo["length_L"])
    n_checked = 0
    for name, r in ref["cases"][case]["tip_response_per_load"].items():
        P = np.asarray(r["load_[Fx,Fy,Fz,Mx,My,Mz]"], float)
        beam = Fl @ P
        shell = np.asarray(r["tip_displacement"] + r["tip_rotation"])
        k = int(np.argmax(np.abs(P)))
        if k < 3:  # tip deflection: every displacement component >= 1 % of the largest
            disp = np.abs(shell[:3])
            idx = [i for i in range(3) if disp[i] >= 0.01 * disp.max()]
        else:  # rotation about the moment axis
            idx = [k]
        rot = np.abs(shell[3:])
        if rot[0] >= 0.01 * rot.max():  # twist
            idx.append(3)
        for i in sorted(set(idx)):
            assert abs(beam[i] / shell[i] - 1) < 0.03, (case, name, i, beam[i], shell[i])
            n_checked += 1
        # responses the shell gives as zero (symmetry) are zero in the beam as well
        for i in np.flatnonzero(np.abs(shell) < 1e-10 * np.abs(shell).max()):
            assert abs(beam[i]) < 1e-10 * np.abs(beam).max(), (case, name, i)
    assert n_checked >= 7


# ------------------------------------------------------------------------------------------------
# Invariance
# ------------------------------------------------------------------------------------------------

# A section rotated by +90° about E1: new ξ' = (-ξ3, ξ2), so E2' = -E3, E3' = E2 and
# ε' = P ε with κ2' = κ3, κ3' = -κ2, γ2' = -γ3, γ3' = γ2, χ2' = χ3, χ3' = χ2, χ23' = -χ23.
ROT90 = np.zeros((9, 9))
_ROT90_MAP = [(0, 1), (2, 1), (1, -1), (4, -1), (3, 1), (5, 1), (7, 1), (6, 1), (8, -1)]
for _i, (_j, _s) in enumerate(_ROT90_MAP):
    ROT90[_i, _j] = _s


@pytest.mark.parametrize("torsion", ["flow", "warping", "paper"])
def test_rotation_by_90_degrees(torsion):
    walls = {
        "top": lam_B([30, -20, 10, 45]),
        "right": lam_B([0, 60, 60, 0], 0.02),
        "bottom": lam_B([-30, 15, 0, 5], 0.02),
        "left": lam_B([90, 45, -45, 15]),
    }
    b, h = 1.0, 0.6
    sec = S.box(b, h, walls=walls, torsion=torsion)
    D = check_D(sec.stiffness())
    # rotated by +90°: old top -> new left, old right -> new top, old bottom -> new right, ...
    rot = S.box(h, b, walls={"left": walls["top"], "top": walls["right"],
                             "right": walls["bottom"], "bottom": walls["left"]}, torsion=torsion)
    Dr = check_D(rot.stiffness())
    np.testing.assert_allclose(Dr, ROT90 @ D @ ROT90.T, rtol=0, atol=1e-10 * np.max(np.abs(D)))
    # the same from polygon(): the box corners rotated by +90°
    R = np.array([[0.0, -1.0], [1.0, 0.0]])
    pts = np.asarray(sec.start) @ R.T
    lams = [walls[k] for k in ("top", "right", "bottom", "left")]
    Dp = S.polygon(pts, lams, closed=True, torsion=torsion).stiffness()
    np.testing.assert_allclose(Dp, Dr, rtol=0, atol=1e-10 * np.max(np.abs(D)))
    # bending about E2 and E3 exchanged (these entries are not equal in the unrotated section)
    assert abs(D[1, 1] - D[2, 2]) > 1e-3 * D[1, 1]
    assert np.isclose(Dr[1, 1], D[2, 2], rtol=1e-12) and np.isclose(Dr[3, 3], D[4, 4], rtol=1e-12)
    assert np.isclose(Dr[1, 5], D[2, 5], rtol=1e-12) and np.isclose(Dr[2, 5], -D[1, 5], rtol=1e-12)
    assert np.isclose(Dr[0, 3], -D[0, 4], rtol=1e-12, atol=1e-12 * D[0, 0])


@pytest.mark.parametrize("torsion", ["flow", "warping", "paper"])
def test_mirrored_layup_flips_shear_couplings(torsion):
    angles = [[30, -20, 10, 45], [0, 60, 75, 0], [-30, 15, 20, -50], [90, 45, -45, 15]]
    names = ("top", "right", "bottom", "left")

    def build(sign):
        return S.box(1.0, 0.7, walls={k: lam_B(sign * np.array(a)) for k, a in zip(names, angles)},
                     torsion=torsion)

    D, Dm = check_D(build(1).stiffness()), check_D(build(-1).stiffness())
    np.testing.assert_allclose(Dm, MIRROR @ D @ MIRROR, rtol=0, atol=1e-11 * np.max(np.abs(D)))
    # the flipping entries are exactly the {ε,κ2,κ3,χ} x {γ2,γ3,κ1} couplings, and they are present
    flips = np.outer(np.diag(MIRROR), np.diag(MIRROR)) < 0
    scale = np.sqrt(np.outer(np.diag(D), np.diag(D)))
    changed = np.abs(Dm - D) > 1e-8 * scale
    assert not np.any(changed & ~flips)
    for i, j in [(0, 3), (0, 4), (0, 5), (1, 3), (1, 5), (2, 4), (2, 5)]:
        assert changed[i, j] and np.isclose(Dm[i, j], -D[i, j], rtol=1e-10), (i, j)


def test_polygon_orientation_translation_and_wall_order():
    lams = [lam_B([30] * 4), lam_B([-30] * 4), lam_B([45, -45, 0, 0]), lam_B([0, 90, 0, 10], 0.03)]
    ref = S.box(1.2, 0.8, walls=dict(zip(("top", "right", "bottom", "left"), lams)))
    D = check_D(ref.stiffness())
    cw = np.array([[-0.6, 0.4], [0.6, 0.4], [0.6, -0.4], [-0.6, -0.4]])
    shift = np.array([3.0, -2.0])
    # the same walls given counter-clockwise, from another start, translated: the wall between
    # points i and i+1 keeps laminates[i]
    ccw = cw[[1, 0, 3, 2]] + shift  # walls: top (reversed), left, bottom, right, closing wall
    lams_ccw = [lams[0], lams[3], lams[2], lams[1]]
    sec = S.polygon(ccw, lams_ccw, closed=True)
    np.testing.assert_allclose(sec.stiffness(), D, rtol=0, atol=1e-10 * np.max(np.abs(D)))
    np.testing.assert_allclose(sec.mass_centre(), ref.mass_centre() + shift, atol=1e-12)
    J = np.asarray(ref.mass()[1])
    np.testing.assert_allclose(sec.mass()[1], J, rtol=1e-12, atol=1e-14 * np.max(np.abs(J)))
    # a repeated closing point is accepted; the raw constructor refuses a counter-clockwise cell
    sec2 = S.polygon(np.vstack([ccw, ccw[:1]]), lams_ccw, closed=True)
    np.testing.assert_allclose(sec2.stiffness(), D, rtol=0, atol=1e-10 * np.max(np.abs(D)))
    with pytest.raises(ValueError, match="counter-clockwise"):
        S.ThinWalledSection(ccw, np.roll(ccw, -1, axis=0), lams_ccw, closed=True)


def test_mass_centre_and_elastic_centroid():
    # unequal walls: thick top; a two-material stack on the right (μ1 ≠ 0: the ν term of (F15))
    heavy = Isotropic(2.0, 0.3, 5.0)
    right = Laminate((ISO, heavy), [0.0, 0.0], [0.05, 0.05])
    walls = dict(top=iso_wall(0.2), right=right, bottom=iso_wall(0.1), left=iso_wall(0.1))
    b, h = 1.0, 0.5
    sec = S.box(b, h, walls=walls)
    D = check_D(sec.stiffness())
    # independent: wall masses at their midpoints, plus the offset of the right wall's mass
    mu0 = np.array([0.2, 0.05 + 0.25, 0.1, 0.1])
    mid = np.array([[0, h / 2], [b / 2, 0], [0, -h / 2], [-b / 2, 0]])
    L = np.array([b, h, b, h])
    mu1_right = 1.0 * 0.05 * (-0.025) + 5.0 * 0.05 * 0.025  # Σ ρ t n̄ (normal +E2)
    s = (L * mu0) @ mid + np.array([h * mu1_right, 0.0])
    c = s / np.sum(L * mu0)
    np.testing.assert_allclose(sec.mass_centre(), c, rtol=1e-12)
    assert abs(c[0]) > 1e-3 and abs(c[1]) > 1e-3
    # 𝔻 about the mass centre: the first moments ∫ρ ξ vanish; the modulus-weighted centroid
    # differs because the heavy ply is also stiffer (ρ/E differs between walls)
    E_mid = np.array([0.2, 0.05 + 0.1, 0.1, 0.1])  # Ā11 = E e per wall
    e_right = 1.0 * 0.05 * (-0.025) + 2.0 * 0.05 * 0.025
    ec = ((L * E_mid) @ mid + np.array([h * e_right, 0.0])) / np.sum(L * E_mid)
    np.testing.assert_allclose(sec.elastic_centroid(), ec, rtol=1e-9)
    np.testing.assert_allclose([D[0, 2], D[0, 1]], (ec - c) * D[0, 0], rtol=1e-9)
    m, J = sec.mass()
    assert rel(m, np.sum(L * mu0)) < 1e-12
    assert np.isclose(J[0, 0], J[1, 1] + J[2, 2], rtol=1e-14)


def test_principal_axes_of_rotated_I():
    lam = iso_wall(0.04)
    ref = S.I(0.5, 1.0, lam, torsion="warping")
    D = ref.stiffness()
    for alpha in (np.deg2rad(30.0), np.deg2rad(-20.0)):
        R = np.array([[np.cos(alpha), -np.sin(alpha)], [np.sin(alpha), np.cos(alpha)]])
        sec = S.ThinWalledSection(np.asarray(ref.start) @ R.T, np.asarray(ref.end) @ R.T,
                                  ref.laminates, torsion="warping")
        a, ei2, ei3 = sec.principal_axes()
        assert np.isclose(a, alpha, atol=1e-12)
        assert rel(ei2, D[1, 1]) < 1e-12 and rel(ei3, D[2, 2]) < 1e-12
        assert abs(sec.stiffness()[1, 2]) > 1e-3 * D[1, 1]
    a, ei2, ei3 = ref.principal_axes()
    assert abs(float(a)) < 1e-12 and rel(ei2, D[1, 1]) < 1e-12


# ------------------------------------------------------------------------------------------------
# Solid rectangle and given matrices
# ------------------------------------------------------------------------------------------------


def test_rectangle_section():
    mat = Isotropic(200e9, 0.25, 7800.0)
    E, G, rho = 200e9, 200e9 / 2.5, 7800.0
    b, h = 0.03, 0.05
    D = check_D(S.rectangle(b, h, mat).stiffness())
    A = b * h
    i2, i3 = b * h**3 / 12, h * b**3 / 12  # ∫ξ3², ∫ξ2²
    expected = {
        (0, 0): E * A, (1, 1): E * i2, (2, 2): E * i3, (3, 3): G * A, (4, 4): G * A,
        (5, 5): G * (i2 + i3), (0, 6): E * i3 / 2, (0, 7): E * i2 / 2,
        (6, 6): E * h * b**5 / 320, (7, 7): E * b * h**5 / 320, (6, 7): E * b**3 * h**3 / 576,
        (8, 8): E * b**3 * h**3 / 144,
    }
    _assert_entries(D, expected, 1e-12)
    mask = np.zeros((9, 9), bool)
    for i, j in expected:
        mask[i, j] = mask[j, i] = True
    assert np.max(np.abs(D[~mask])) < 1e-12 * E * A
    m, J = S.rectangle(b, h, mat).mass()
    assert rel(m, rho * A) < 1e-14
    np.testing.assert_allclose(J, np.diag([rho * (i2 + i3), rho * i2, rho * i3]), rtol=1e-14)
    # St-Venant torsion (Timoshenko & Goodier, J = β a c³ for a/c = 1, 1.5, 2, 3, 5, 10)
    table = [(1, 0.1406), (1.5, 0.1958), (2, 0.2287), (3, 0.2633), (5, 0.2913), (10, 0.3123)]
    for ratio, beta in table:
        J_sv = S.saint_venant_rectangle(ratio * 0.01, 0.01)
        assert rel(J_sv, beta * ratio * 1e-8) < 5e-4
        assert rel(S.saint_venant_rectangle(0.01, ratio * 0.01), J_sv) < 1e-14
    D_sv = check_D(S.rectangle(b, b, mat, solid_torsion="saint_venant").stiffness())
    assert rel(D_sv[5, 5], G * 0.1406 * b**4) < 5e-4
    assert rel(S.rectangle(b, b, mat).stiffness()[5, 5], G * b**4 / 6) < 1e-12  # polar
    D_polar = np.asarray(S.rectangle(b, b, mat).stiffness())
    keep = np.array([0, 1, 2, 3, 4, 6, 7, 8])  # only 𝔻_55 differs
    np.testing.assert_allclose(D_sv[np.ix_(keep, keep)], D_polar[np.ix_(keep, keep)])
    assert np.all(D_sv[5, keep] == D_polar[5, keep])


def test_matrix_section():
    cl = {"EA": 5.0, "GA2": 2.0, "GA3": 3.0, "GJ": 1.5, "EI2": 0.7, "EI3": 0.9}
    sec = S.matrix(classical=cl, mass=2.5, inertia=np.diag([1.0, 0.4, 0.6]))
    D = check_D(sec.stiffness())
    np.testing.assert_array_equal(np.diag(D), [5.0, 0.7, 0.9, 2.0, 3.0, 1.5, 0, 0, 0])
    for mode in ("free", "diagonal"):
        eff = sec.effective(mode=mode)
        assert {k: pytest.approx(float(v), rel=1e-14) for k, v in eff.items()} == cl
    m, J = sec.mass()
    assert float(m) == 2.5 and np.array_equal(np.asarray(J), np.diag([1.0, 0.4, 0.6]))
    # a given 𝔻 is returned as is (with couplings) and read back by effective()
    Dfull = np.asarray(cus().stiffness())
    given = S.matrix(stiffness=Dfull, mass=1.0)
    np.testing.assert_array_equal(given.stiffness(), Dfull)
    np.testing.assert_array_equal(S.section_stiffness(given), Dfull)
    assert float(S.section_mass(given)[0]) == 1.0
    assert rel(given.effective()["GJ"], 5.6586e8) < 1e-4
    np.testing.assert_array_equal(given.mass_centre(), [0.0, 0.0])
    # full-9x9 inversion would be meaningless (docs/formulation.md §3): the 6x6 block is what is used
    assert rel(1 / np.linalg.inv(Dfull)[0, 0], given.effective()["EA"]) > 0.1


# ------------------------------------------------------------------------------------------------
# Validation
# ------------------------------------------------------------------------------------------------


def test_validation_errors():
    lam = iso_wall(0.1)
    cases = [
        (lambda: S.box(0.0, 1.0, lam), "width"),
        (lambda: S.box(1.0, -1.0, lam), "height"),
        (lambda: S.box(1.0, 1.0), "laminate"),
        (lambda: S.box(1.0, 1.0, lam, walls={"front": lam}), "valid names"),
        (lambda: S.box(1.0, 1.0, lam, torsion="vlasov"), "torsion.*'flow', 'warping', 'paper'"),
        (lambda: S.box(1.0, 1.0, lam, hoop="none"), "hoop"),
        (lambda: S.box(1.0, 1.0, lam, shear="xx"), "shear"),
        (lambda: S.box(1.0, 1.0, lam, twist=1), "unknown option"),
        (lambda: S.box(1.0, 1.0, lam, shear_correction=-1.0), "shear_correction"),
        (lambda: S.tube(-1.0, lam), "radius"),
        (lambda: S.tube(1.0, lam, n_sides=2), "n_sides"),
        (lambda: S.tube(1.0, "lam"), "Laminate"),
        (lambda: S.I(1.0, 0.0, lam), "height"),
        (lambda: S.channel(1.0, 1.0), "laminate"),
        (lambda: S.polygon([[0, 0], [0, 0], [1, 0]], lam), "zero length"),
        (lambda: S.polygon([[0, 0]], lam), "at least 2"),
        (lambda: S.polygon([[0, 0], [1, 0]], lam, closed=True), "closed.*at least 3"),
        (lambda: S.polygon([[0, 0], [1, 0], [2, 0]], lam, closed=True), "no area"),
        (lambda: S.polygon([[0, 0], [1, 0], [1, 1]], [lam, lam, lam]), "3 entries for 2 walls"),
        (lambda: S.polygon([[0, 0], [1, 0], [1, 1]], [lam], closed=True), "1 entries for 3 walls"),
        (lambda: S.polygon([[0, 0], [1, 0], [2, 0]], lam), "torsion='flow'.*parallel"),
        (lambda: S.polygon(np.zeros((3, 3)), lam), "points"),
        (lambda: S.ThinWalledSection([[0, 0], [1, 0], [1, 1]], [[1, 0], [1, 1], [0, 2]], lam,
                                     closed=True), "end\\[w\\] == start\\[w\\+1\\]"),
        (lambda: S.ThinWalledSection([[0, 0]], [[1, 0], [2, 0]], lam), "end must have the shape"),
        (lambda: S.rectangle(0.0, 1.0, ISO), "width"),
        (lambda: S.rectangle(1.0, 1.0, MAT_B), "Isotropic"),
        (lambda: S.rectangle(1.0, 1.0, ISO, solid_torsion="exact"), "solid_torsion.*'polar'"),
        (lambda: S.matrix(stiffness=np.triu(np.ones((9, 9)))), "not symmetric"),
        (lambda: S.matrix(stiffness=-np.eye(9)), "positive semi-definite"),
        (lambda: S.matrix(stiffness=np.eye(6)), "shape \\(9, 9\\)"),
        (lambda: S.matrix(stiffness=np.eye(9), mass=-1.0), "mass"),
        (lambda: S.matrix(stiffness=np.eye(9), inertia=-np.eye(3)), "inertia"),
        (lambda: S.matrix(), "exactly one"),
        (lambda: S.matrix(classical={"EA": 1.0}), "missing"),
        (lambda: S.matrix(classical={k: 1.0 for k in (*S.CLASSICAL_KEYS, "EI")}),
         "unknown"),
        (lambda: S.matrix(classical={"EA": -1.0, "GA2": 1, "GA3": 1, "GJ": 1, "EI2": 1, "EI3": 1}),
         "EA"),
        (lambda: cus().effective(mode="inverse"), "mode"),
        (lambda: Laminate.from_angles(MAT_B, [0.0], 0.0), "thickness"),
    ]
    for make, pattern in cases:
        with pytest.raises(ValueError, match=pattern):
            make()
    # open two-point contours are valid with the warping or paper theory
    D = check_D(S.polygon([[0, 0], [1, 0]], lam, torsion="warping").stiffness())
    assert rel(D[5, 5], G_ISO * 1e-3 / 3) < 1e-12


# ------------------------------------------------------------------------------------------------
# Transforms: jit, vmap, grad
# ------------------------------------------------------------------------------------------------

ANGLES0 = np.array(
    [[30, -20, 10, 45], [0, 60, 75, 5], [-30, 15, 20, -50], [90, 45, -45, 15]], dtype=float
)
THICK0 = np.array([[0.02, 0.03, 0.025, 0.025], [0.03] * 4, [0.02] * 4, [0.025, 0.02, 0.03, 0.025]])


def _quantities(angles, thick, torsion):
    lams = [Laminate.from_angles(MAT_B, angles[i], thick[i]) for i in range(4)]
    walls = dict(zip(("top", "right", "bottom", "left"), lams))
    sec = S.box(1.0, 0.8, walls=walls, torsion=torsion)
    D = sec.stiffness()
    eff = sec.effective()
    m, J = sec.mass()
    return jnp.stack([D[0, 0], D[0, 5], D[1, 5], D[1, 3], D[5, 5], D[2, 6], D[5, 7],
                      eff["EI2"], eff["EI3"], eff["GJ"], m, J[0, 0]])


def test_grad_matches_central_differences(torsion="flow"):
    """Exact derivatives (jacfwd) of 𝔻 entries, EI2, EI3, GJ, m, J11 vs central differences."""
    f = lambda a, t: _quantities(a, t, torsion)  # noqa: E731  eager: reuses the compiled kernels
    ja, jt = jax.jacfwd(f, argnums=(0, 1))(ANGLES0, THICK0)
    q0 = np.asarray(f(ANGLES0, THICK0))
    scale = np.abs(q0)[:, None]
    for x0, jac, h, arg in ((ANGLES0, ja, 1e-3, 0), (THICK0, jt, 1e-7, 1)):
        jac = np.asarray(jac).reshape(len(q0), -1)
        fd = np.zeros_like(jac)
        for k in range(x0.size):
            dx = np.zeros(x0.size)
            dx[k] = h
            dx = dx.reshape(x0.shape)
            args_p = (x0 + dx, THICK0) if arg == 0 else (ANGLES0, x0 + dx)
            args_m = (x0 - dx, THICK0) if arg == 0 else (ANGLES0, x0 - dx)
            fd[:, k] = (np.asarray(f(*args_p)) - np.asarray(f(*args_m))) / (2 * h)
        # per quantity, relative to its size per unit parameter
        tol = 2e-7 * scale * (1.0 if arg == 0 else 1.0 / THICK0.mean())
        err = np.abs(jac - fd)
        assert np.all(err <= tol + 1e-6 * np.abs(fd)), np.max(err / tol)
        assert np.max(np.abs(jac)) > 0


def test_vmap_over_layups_equals_loop_and_jit():
    rng = np.random.default_rng(0)
    batch = rng.uniform(-90, 90, size=(100, 4, 4))

    def props(angles):
        lams = [Laminate.from_angles(MAT_B, angles[i], 0.025) for i in range(4)]
        sec = S.box(1.0, 1.0, walls=dict(zip(("top", "right", "bottom", "left"), lams)))
        return sec.stiffness(), sec.mass()[1], sec.effective()["GJ"]

    Dv, Jv, GJv = (np.asarray(x) for x in jax.jit(jax.vmap(props))(batch))
    loop = [props(a) for a in batch]  # eager loop
    Dl = np.stack([np.asarray(x[0]) for x in loop])
    np.testing.assert_allclose(Dv, Dl, rtol=1e-12, atol=1e-12 * np.max(np.abs(Dl)))
    Jl = np.stack([x[1] for x in loop])
    np.testing.assert_allclose(Jv, Jl, rtol=1e-12, atol=1e-14 * np.max(np.abs(Jl)))
    np.testing.assert_allclose(GJv, [float(x[2]) for x in loop], rtol=1e-11)
    for D in Dv[:10]:
        check_D(D, rtol=1e-11)
    # jit with a section pytree as the argument (static options in the treedef)
    for sec in (S.polygon([[0, 0], [1, 0]], iso_wall(0.1), torsion="warping"),
                S.rectangle(0.01, 0.02, ISO, solid_torsion="saint_venant")):
        Dj, (mj, Jj), gj = jax.jit(lambda s: (s.stiffness(), s.mass(), s.effective()["GJ"]))(sec)
        np.testing.assert_allclose(Dj, sec.stiffness(), rtol=1e-13, atol=1e-13 * float(Dj[0, 0]))
        assert np.isclose(mj, sec.mass()[0]) and np.allclose(Jj, sec.mass()[1], rtol=1e-13)
        assert float(gj) == pytest.approx(float(sec.effective()["GJ"]), rel=1e-12)
    # a rectangle and a matrix section under grad
    def gj_sv(b):
        return S.rectangle(b, 0.02, ISO, solid_torsion="saint_venant").stiffness()[5, 5]

    h = 1e-7
    g, fd = jax.grad(gj_sv)(0.01), (gj_sv(0.01 + h) - gj_sv(0.01 - h)) / (2 * h)
    assert rel(g, fd) < 1e-6
    gm = jax.grad(lambda ea: S.matrix(classical={"EA": ea, "GA2": 1.0, "GA3": 1.0, "GJ": 1.0,
                                                  "EI2": 1.0, "EI3": 1.0}).stiffness()[0, 0])(3.0)
    assert float(gm) == 1.0


def test_stacked_and_looped_walls_agree():
    """vmap over walls (same ply count) and the per-wall loop (mixed counts) give the same 𝔻."""
    a = S.box(1.0, 0.5, lam_B([30] * 4))
    mixed = {"top": lam_B([30, 30], 0.05), "right": lam_B([30] * 4), "bottom": lam_B([30], 0.1),
             "left": lam_B([30] * 4)}
    b = S.box(1.0, 0.5, walls=mixed)
    Da = np.asarray(a.stiffness())
    np.testing.assert_allclose(b.stiffness(), Da, rtol=1e-12, atol=1e-12 * Da[0, 0])
    np.testing.assert_allclose(b.mass()[1], a.mass()[1], rtol=1e-12)


def test_error_messages_name_the_argument():
    with pytest.raises(ValueError) as err:
        S.box(1.0, 1.0, iso_wall(0.1), torsion="Flow")
    assert re.search(r"torsion = 'Flow'", str(err.value))


def test_strain_map_against_F11():
    """𝒯 (F12) from the curvilinear strains (F11) at ξ = ξ̄ + nν, independently."""
    rng = np.random.default_rng(3)
    eps = rng.normal(size=9)
    e, g2, g3 = eps[0], eps[3], eps[4]
    k2, k3, k1, c2, c3, c23 = eps[1], eps[2], eps[5], eps[6], eps[7], eps[8]
    for _ in range(3):
        xi_bar = rng.normal(size=2)
        phi = rng.uniform(0, 2 * np.pi)
        t = np.array([np.cos(phi), np.sin(phi)])
        nu = np.array([-t[1], t[0]])

        def f11(n):
            x2, x3 = xi_bar + n * nu
            exx = e + x3 * k2 + x2 * k3 + 0.5 * x2**2 * c2 + 0.5 * x3**2 * c3 + x2 * x3 * c23
            exs = t[0] * g2 + t[1] * g3 + (x2 * t[1] - x3 * t[0]) * k1
            exn = -t[1] * g2 + t[0] * g3 + (x2 * t[0] + x3 * t[1]) * k1
            return np.array([exx, exs, exn])

        d = 1e-3  # the central difference removes the dropped n² terms exactly
        e0, dn = f11(0.0), (f11(d) - f11(-d)) / (2 * d)
        expected = np.array([e0[0], e0[1], e0[2], dn[0], dn[1]])
        r_n = xi_bar[0] * t[1] - xi_bar[1] * t[0]
        r_t = xi_bar @ t
        T = np.asarray(S.strain_map(xi_bar, t, [r_n, r_t, -1.0]))
        np.testing.assert_allclose(T @ eps, expected, rtol=1e-9, atol=1e-9)
        assert abs(dn[2]) < 1e-9  # no thickness term in γ_xn


def test_grad_with_respect_to_geometry():
    """d𝔻/d(width) of an isotropic box: d(EA)/db = 2Ee, d(GJ)/db from Bredt-Batho + wall term."""
    e, h = 0.1, 1.0

    def q(b):
        D = S.box(b, h, iso_wall(e)).stiffness()
        return jnp.stack([D[0, 0], D[5, 5]])

    b = 1.5
    jac = jax.jvp(q, (b,), (1.0,))[1]
    L = 2 * (b + h)
    dgj = G_ISO * e * (8 * b * h**2 / L - 8 * b**2 * h**2 / L**2) + 2 * G_ISO * e**3 / 3
    np.testing.assert_allclose(jac, [2 * E_ISO * e, dgj], rtol=1e-10)
