"""Cross-sections: the 9x9 section stiffness 𝔻 and the mass per unit length (docs/formulation.md §3).

Equation labels (F#) and the paper's equation numbers [P#] refer to docs/formulation.md.

A section turns wall laminates (or a solid material, or given numbers) into

* ``stiffness()`` -> 𝔻, (9, 9), with ``S = 𝔻 ε`` in the paper's strain order
  ``ε = [ε, κ2, κ3, γ2, γ3, κ1, χ2, χ3, χ23]`` and forces ``S = [N, M2, M3, Q2, Q3, M1, P2, P3,
  P23]`` (docs/formulation.md §0), **about the mass centre** (the pole of §3.2): the contour is shifted
  so that ``∫ρ ξ dA = 0`` before 𝔻 is integrated;
* ``mass()`` -> ``(m, J)``: mass per unit length and the (3, 3) inertia per unit length of (F15) in
  the material frame;
* diagnostics ``mass_centre()`` (in the input coordinates), ``elastic_centroid()``,
  ``principal_axes()`` and ``effective()``.

Coordinates and names
---------------------
Section coordinates ``(ξ2, ξ3)`` lie along ``E2`` (to the right) and ``E3`` (up), seen with the beam
axis ``E1`` pointing at the viewer. By (F11) ``E_xx = ε + ξ3 κ2 + ξ2 κ3 + ...``, so

* ``EI2 = 𝔻[1, 1] = ∫E ξ3² dA`` is the bending stiffness **about the E2 axis** (the ``κ2`` entry;
  bending in the ξ1-ξ3 plane, a beam deflecting along E3), and
* ``EI3 = 𝔻[2, 2] = ∫E ξ2² dA`` is the bending stiffness **about the E3 axis** (``κ3``).
* For a straight beam and small strains ``κ1 ≈ θ1'``, ``κ2 ≈ θ2'`` and ``κ3 ≈ -θ3'`` (docs/formulation.md
  §4), and ``γ2 ≈ u2' - θ3``, ``γ3 ≈ u3' + θ2``.

Thin-walled contours and the ply convention
-------------------------------------------
A :class:`ThinWalledSection` is a list of walls ``P^a_w -> P^b_w`` (F10), each with its own
:class:`~beamjax.laminate.Laminate`, straight or a circular arc that turns the contour tangent
clockwise by its ``sweep``. On a wall, ``t`` is the contour tangent ``s`` (``(P^b - P^a)/L`` on a
straight wall) and ``ν = (-t3, t2)`` the wall normal ``n = x × s``. The laminate's plies run from
``n = -e/2`` to ``n = +e/2`` and its ply angles are measured from ``x`` toward ``s`` (positive
about ``n``), as in :mod:`beamjax.laminate`.

* **Closed cells are traversed clockwise** (seen with E1 toward the viewer, E2 right, E3 up), so
  that ``ν`` points **outward**: the first ply is then the inner face and the angle is positive
  about the outward normal. :func:`polygon` with ``closed=True`` detects a counter-clockwise point
  list and reverses it; the per-wall laminate list is reordered with it, so that **every geometric
  wall keeps the laminate the user gave it** and the laminate is always read in the outward frame.
  ``ThinWalledSection`` itself (the raw constructor) refuses a counter-clockwise cell.
* Several cells (:func:`cells`, :func:`two_cell_box`): a graph of walls between named points; each
  wall's ``s`` runs from its ``from`` point to its ``to`` point and nothing is reversed, so the outer
  walls of a cell listed clockwise have ``ν`` outward. The cells are the graph's independent
  cycles; walls in none are open branches.
* Open contours keep the given direction; ``ν`` is the left normal ``(-t3, t2)`` of the direction of
  travel. :func:`I` and :func:`channel` choose directions such that the flange normals point away
  from the section (documented there).

Section theories (``torsion=``)
-------------------------------
* ``"flow"`` (default, §3.1, (F14a)-(F14g)): free contour warping with a constant shear flow in
  each closed cell, ``N_ss = 0`` and ``N_xn = 0`` per wall, Timoshenko shear kept through the
  ``A66``-weighted mean wall shear. Open sections have no closure (torsion only by ``4 D̂66``).
  All walls parallel (e.g. a single flat strip) make the shear matrix ``M`` singular: use
  ``"warping"`` there.
* ``"warping"`` (F14): the paper's map with St-Venant warping ``ψ`` of the closed cells
  (``ψ = 0`` for open walls), ``r_t -> 0`` and ``κ_xs = -2 κ1``.
* ``"paper"`` (F12): the paper's map exactly (rigid, unwarped section).

``hoop``, ``shear`` and ``shear_correction`` are passed to
:func:`~beamjax.laminate.reduced_wall_matrix` (``"Nss"``/``"Nss_Mss"``, ``"AH55"``/``"Nsn"``).
All integrals along a straight wall are polynomials of degree <= 4 in ``s`` and are evaluated by the
exact 3-point Gauss-Legendre rule of (F13), vectorised over walls. Along an arc the integrands are
smooth functions of the arc length (the tangent turns): a section with an arc integrates every
wall with ``ARC_POINTS`` Gauss-Legendre points, which for arcs of up to a quarter turn is exact to
round-off (an isotropic tube of four quarter arcs matches its closed forms to 1e-13).

Signs of the CAS and CUS couplings ([30]_4 box, flow theory; numbers in docs/validation.md)
-------------------------------------------------------------------------------------------
With ply angles positive about the outward normal and ``s`` clockwise, a ``+θ`` wall has
``Ā16 > 0`` (a ``-θ`` wall ``Ā16 < 0``). A wall free of shear flow shears under its axial strain
by ``γ_xs = -Ā16/Ā66 ε_xx`` along its own ``s``. A twist ``κ1 > 0`` gives ``γ_xs = r_n κ1`` with
``r_n = ξ2 t3 - ξ3 t2 < 0`` on every wall of a clockwise cell (``-b/2`` for a square box), i.e. a
*negative* shear along ``s`` all around the cell. Walls of the box: top ``s = +E2``, right
``s = -E3``, bottom ``s = -E2``, left ``s = +E3``. A coupling entry ``𝔻_ij`` has the opposite sign
of the strain ``j`` that the strain ``i`` induces when ``S_j = 0`` (``e_j = -𝔻_ij/𝔻_jj e_i``).

* **CUS** (``+θ`` on all walls).
  Extension ``ε > 0``: every wall has ``γ_xs < 0`` along its ``s``, like a positive twist, so a
  box pulled free of torque twists right-handed about ``+E1``: ``𝔻_05 = -2bhĀ16 < 0``.
  Bending ``κ2 > 0`` stretches the top and compresses the bottom wall; both shear toward ``-E2`` in
  space (top: ``γ_xs < 0`` along ``+E2``; bottom: ``γ_xs > 0`` along ``-E2``), a free ``γ2 < 0``:
  ``𝔻_13 = bhĀ16 > 0``. Bending ``κ3 > 0`` stretches the right and compresses the left wall; both
  shear toward ``+E3``, a free ``γ3 > 0``: ``𝔻_24 = -bhĀ16 < 0``. No bending-twist.
* **CAS** (``+θ`` top and left, ``-θ`` bottom and right).
  Bending ``κ2 > 0``: the stretched ``+θ`` top and the compressed ``-θ`` bottom both get
  ``γ_xs < 0`` along ``s``, a positive twist: ``𝔻_15 < 0``. Bending ``κ3 > 0``: the stretched wall
  is the ``-θ`` right wall and the compressed one the ``+θ`` left wall, ``γ_xs > 0``, a negative
  twist: ``𝔻_25 = -𝔻_15 > 0``. Extension: top and bottom both shear toward ``-E2``, right and
  left toward ``-E3``: ``𝔻_03 = 2bĀ16 > 0``, ``𝔻_04 = 2hĀ16 > 0``. No extension-twist.

Negating every ply angle (the mirror image ``x -> -x`` of the material) flips exactly the entries of
𝔻 that couple ``{ε, κ2, κ3, χ2, χ3, χ23}`` with ``{γ2, γ3, κ1}``.
"""

from __future__ import annotations

import abc
import functools
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._util import concrete_value
from .laminate import (HOOP_OPTIONS, SHEAR_OPTIONS, Laminate, mass_moments, reduced_wall_matrix,
                       total_thickness)
from .materials import Isotropic

__all__ = [
    "AbstractSection",
    "ThinWalledSection",
    "RectangleSection",
    "MatrixSection",
    "box",
    "tube",
    "I",
    "channel",
    "polygon",
    "cells",
    "two_cell_box",
    "cell_signs",
    "rectangle",
    "matrix",
    "section_stiffness",
    "section_mass",
    "strain_map",
    "flow_wall_matrix",
    "flow_terms",
    "torsion_column",
    "wall_geometry",
    "contour_points",
    "contour_quadrature",
    "ARC_POINTS",
    "TORSION_OPTIONS",
    "SOLID_TORSION_OPTIONS",
    "THIN_WALL_LIMIT",
    "thickness_ratio",
    "CLASSICAL_KEYS",
]

TORSION_OPTIONS = ("flow", "warping", "paper")
SOLID_TORSION_OPTIONS = ("polar", "saint_venant")
#: keys of ``matrix(classical=...)`` and of ``effective()``, with their 𝔻 index.
CLASSICAL_KEYS = {"EA": 0, "EI2": 1, "EI3": 2, "GA2": 3, "GA3": 4, "GJ": 5}

#: The largest wall thickness over midline size, e/b, within thin-walled theory's range (checked by
#: `thickness_ratio`, a warning of ``beamjax check`` and ``run``). The theory integrates each wall's
#: laminate on its midline: the bending stiffness of an isotropic square box of midline width b is
#: then (1 + r²/4)/(1 + r²) of the solid walls' (r = e/b), 1.6 % low at 0.15 and 6 % at 0.3, and
#: its torsion constant (4/3) r² above Bredt's thin-walled one (3 % at 0.15).
THIN_WALL_LIMIT = 0.15

# 3-point Gauss-Legendre rule on [-1, 1] (exact to degree 5).
_GAUSS_Z = np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)])
_GAUSS_W = np.array([5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0])
#: Gauss-Legendre points per wall of a section with a curved wall.
ARC_POINTS = 16
_ARC_Z, _ARC_W = np.polynomial.legendre.leggauss(ARC_POINTS)

# ------------------------------------------------------------------------------------------------
# Validation helpers (concrete values only; tracers pass)
# ------------------------------------------------------------------------------------------------


def _check_positive(where: str, name: str, x) -> None:
    v = concrete_value(x)
    if v is not None and (v.ndim != 0 or not np.isfinite(v) or v <= 0):
        raise ValueError(f"{where}: {name} = {x!r} is invalid: need a finite scalar > 0")


def _check_option(where: str, name: str, value, options) -> None:
    if value not in options:
        raise ValueError(
            f"{where}: {name} = {value!r} is invalid; valid values: "
            + ", ".join(repr(o) for o in options)
        )


def _check_laminate(where: str, name: str, lam) -> None:
    if not isinstance(lam, Laminate):
        raise ValueError(
            f"{where}: {name} must be a beamjax.laminate.Laminate, got {type(lam).__name__}"
        )


def _symmetric_psd(where: str, name: str, A: np.ndarray, rtol: float = 1e-9) -> None:
    scale = max(float(np.max(np.abs(A))), np.finfo(float).tiny)
    asym = float(np.max(np.abs(A - A.T)))
    if asym > rtol * scale:
        raise ValueError(
            f"{where}: {name} is not symmetric (max |A - A^T| = {asym:.3g}, max |A| = {scale:.3g});"
            " need a symmetric positive semi-definite matrix"
        )
    lo = float(np.min(np.linalg.eigvalsh(0.5 * (A + A.T))))
    if lo < -rtol * scale:
        raise ValueError(
            f"{where}: {name} is not positive semi-definite (smallest eigenvalue {lo:.3g}); need a "
            "symmetric positive semi-definite matrix"
        )


def _stack_trees(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _map_walls(fn, laminates):
    """``fn`` of every wall laminate, stacked on a leading wall axis.

    vmapped over the stacked laminates when all walls have the same structure (same ply count and
    material types); otherwise a Python loop at trace time (the number of walls is static).
    """
    ref_def = jax.tree.structure(laminates[0])
    ref_shapes = [jnp.shape(x) for x in jax.tree.leaves(laminates[0])]
    same = all(
        jax.tree.structure(lam) == ref_def
        and [jnp.shape(x) for x in jax.tree.leaves(lam)] == ref_shapes
        for lam in laminates[1:]
    )
    if same:
        return jax.vmap(fn)(_stack_trees(laminates))
    return _stack_trees([fn(lam) for lam in laminates])


# ------------------------------------------------------------------------------------------------
# Kernels
# ------------------------------------------------------------------------------------------------


# (F12) as a sum of constant matrices: 𝒯 = Σ_k f_k B_k with the 14 fields f_k of _strain_fields.
_T_BASIS = np.zeros((14, 5, 9))
for _k, _entries in enumerate(
    [
        [(0, 0, 1)],  # 1
        [(0, 1, 1)],  # ξ3
        [(0, 2, 1)],  # ξ2
        [(0, 6, 1)],  # ξ2²/2
        [(0, 7, 1)],  # ξ3²/2
        [(0, 8, 1)],  # ξ2 ξ3
        [(1, 3, 1), (2, 4, 1), (3, 1, 1)],  # t2
        [(1, 4, 1), (2, 3, -1), (3, 2, -1)],  # t3
        [(3, 6, 1)],  # -ξ2 t3
        [(3, 7, 1)],  # ξ3 t2
        [(3, 8, 1)],  # ξ2 t2 - ξ3 t3
        [(1, 5, 1)],  # 𝒯_15
        [(2, 5, 1)],  # 𝒯_25
        [(4, 5, 1)],  # 𝒯_45
    ]
):
    for _r, _c, _v in _entries:
        _T_BASIS[_k, _r, _c] = _v
# selection of o = (ε_xx, κ_xx, κ_xs) among the five shell strains (flow theory)
_SEL_O = np.eye(5)[[0, 3, 4]]
_PSI_BASIS = np.einsum("ra,kaj->krj", _SEL_O, _T_BASIS)  # rows 0, 3, 4 of 𝒯
_T1_BASIS = _T_BASIS[:, 1, :]  # the γ_xs row
_E_KAPPA1 = np.eye(9)[5]


def _strain_fields(xi, t, torsion_column) -> jax.Array:
    """The 14 scalar fields of (F12) (broadcast over leading axes) -> (..., 14)."""
    x2, x3, t2, t3 = xi[..., 0], xi[..., 1], t[..., 0], t[..., 1]
    k15, k25, k45 = torsion_column[..., 0], torsion_column[..., 1], torsion_column[..., 2]
    fields = [
        jnp.ones_like(x2), x3, x2, 0.5 * x2**2, 0.5 * x3**2, x2 * x3, t2, t3, -x2 * t3,
        x3 * t2, x2 * t2 - x3 * t3, k15, k25, k45,
    ]
    return jnp.stack(jnp.broadcast_arrays(*fields), axis=-1)


def strain_map(xi, t, torsion_column) -> jax.Array:
    """Map ``𝒯`` (5, 9) from beam strains to wall strains at one contour point, (F12).

    Args:
        xi: (2,) midline point ``(ξ̄2, ξ̄3)`` relative to the pole.
        t: (2,) unit contour tangent ``(ξ̄2', ξ̄3')``.
        torsion_column: (3,) entries ``(𝒯_15, 𝒯_25, 𝒯_45)`` of the ``κ1`` column: ``(r_n, r_t, -1)``
            for the paper's map (F12), ``(ψ, 0, -2)`` for (F14).

    Returns:
        (5, 9) ``𝒯`` with ``[ε_xx, γ_xs, γ_xn, κ_xx, κ_xs] = 𝒯 ε``::

            [1, ξ3, ξ2,   0,   0,  𝒯_05=0, ξ2²/2,  ξ3²/2,  ξ2ξ3        ]
            [0,  0,  0,  t2,  t3,  𝒯_15,   0,      0,      0           ]
            [0,  0,  0, -t3,  t2,  𝒯_25,   0,      0,      0           ]
            [0, t2, -t3,  0,   0,  0,     -ξ2t3,   ξ3t2,   ξ2t2 - ξ3t3 ]
            [0,  0,  0,   0,   0,  𝒯_45,   0,      0,      0           ]

        Leading axes of the arguments broadcast.
    """
    xi, t, col = (jnp.asarray(a, dtype=float) for a in (xi, t, torsion_column))
    return jnp.einsum("...k,kij->...ij", _strain_fields(xi, t, col), _T_BASIS)


def flow_wall_matrix(C) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Wall quantities of the flow theory (F14b) from a (5, 5) wall matrix ``C`` of (F9).

    Returns:
        ``(C_hat (3,3), c (3,), A66)``: ``Ĉ = C_oo - c cᵀ/Ā66`` on ``o = (ε_xx, κ_xx, κ_xs)``, the
        ``N_xs`` row ``c = [Ā16, B̄61, B̄66]`` and ``Ā66``. The ``γ_xn`` row of ``C`` is dropped
        (``N_xn = 0``). Broadcasts over leading axes of ``C``.
    """
    a66 = C[..., 1, 1]
    c = jnp.einsum("...a,ra->...r", C[..., 1, :], _SEL_O)
    c_oo = jnp.einsum("ra,...ab,sb->...rs", _SEL_O, C, _SEL_O)
    c_hat = c_oo - c[..., :, None] * c[..., None, :] / a66[..., None, None]
    return c_hat, c, a66


def wall_geometry(start, end):
    """Per wall: length L (W,), tangent t (W,2), normal ν (W,2), midpoint (W,2) (F10)."""
    d = end - start
    L = jnp.sqrt(jnp.sum(d * d, axis=-1))
    t = d / L[:, None]
    nu = jnp.stack([-t[:, 1], t[:, 0]], axis=-1)
    return L, t, nu, 0.5 * (start + end)


def contour_points(start, end, sweep, u):
    """Points and tangents at the parameters ``u`` along every wall of a contour.

    A wall runs from ``start`` to ``end`` along a circular arc whose tangent turns clockwise (seen
    with E1 toward the viewer) by ``sweep`` (rad; 0: a straight wall; |sweep| < 2π), so that the
    arcs of a clockwise cell with positive sweeps bulge outward. With the chord ``c = end - start``
    at angle α, the tangent angle is ``φ(u) = α + sweep/2 - sweep·u`` and the arc length
    ``L = |c| / sinc(sweep/2)``; ``ξ(u) = start + L u sinc(sweep·u/2) (cos, sin)(α + sweep/2 -
    sweep·u/2)``, which is smooth in the sweep through 0 (``sinc(x) = sin(x)/x``).

    Args:
        start, end: (W, 2) wall end points; sweep: (W,) turning angles (rad); u: (P,) in [0, 1].

    Returns:
        ``(xi (W,P,2), t (W,P,2), L (W,))``: points, unit tangents and arc lengths.
    """
    c = end - start
    alpha = jnp.arctan2(c[:, 1], c[:, 0])
    L = jnp.sqrt(jnp.sum(c * c, axis=-1)) / jnp.sinc(0.5 * sweep / jnp.pi)
    bu = sweep[:, None] * jnp.asarray(u, start.dtype)[None, :]  # (W, P)
    phi0 = (alpha + 0.5 * sweep)[:, None]
    mean = phi0 - 0.5 * bu
    arm = L[:, None] * jnp.asarray(u, start.dtype)[None, :] * jnp.sinc(0.5 * bu / jnp.pi)
    xi = start[:, None, :] + arm[..., None] * jnp.stack([jnp.cos(mean), jnp.sin(mean)], axis=-1)
    t = jnp.stack([jnp.cos(phi0 - bu), jnp.sin(phi0 - bu)], axis=-1)
    return xi, t, L


def contour_quadrature(start, end, sweep, curved: bool) -> dict:
    """The quadrature of a contour: Gauss points ``xi`` (W,P,2), tangents ``t`` and normals ``nu``
    (W,P,2), weights ``w`` (W,P) (ds), arc lengths ``L`` (W,) and the signed enclosed area
    ``area = ½ ∮ r_n ds`` (negative when clockwise; meaningful for a closed contour). Straight
    walls (``curved`` False, static): the exact 3-point rule; else ``ARC_POINTS`` on every wall."""
    if curved:
        xi, t, L = contour_points(start, end, sweep, 0.5 * (1.0 + _ARC_Z))
        w = 0.5 * L[:, None] * _ARC_W[None, :]
    else:
        L, t1, _, _ = wall_geometry(start, end)
        xi = start[:, None, :] + (0.5 * L[:, None] * (1.0 + _GAUSS_Z[None, :]))[..., None] * t1[:, None, :]
        t = jnp.broadcast_to(t1[:, None, :], xi.shape)
        w = 0.5 * L[:, None] * _GAUSS_W[None, :]
    nu = jnp.stack([-t[..., 1], t[..., 0]], axis=-1)
    r_n = xi[..., 0] * t[..., 1] - xi[..., 1] * t[..., 0]
    return {"xi": xi, "t": t, "nu": nu, "w": w, "L": L, "r_n": r_n, "area": 0.5 * jnp.sum(w * r_n)}


def _thin_mass(geo, mu):
    """(m, s (2,), I about the input origin (2,2)) of a thin-walled contour (F15), mu (W,3):
    ``∫ μ0 ds``, ``∫ (μ0 ξ + μ1 ν) ds``, ``∫ (μ0 ξξ + μ1 (ξν + νξ) + μ2 νν) ds``."""
    xi, nu, w = geo["xi"], geo["nu"], geo["w"]
    mu0, mu1, mu2 = (mu[:, k, None] * w for k in range(3))  # (W, P) each
    m = jnp.sum(mu0)
    s = jnp.einsum("wp,wpa->a", mu0, xi) + jnp.einsum("wp,wpa->a", mu1, nu)
    second_moment = (jnp.einsum("wp,wpa,wpb->ab", mu0, xi, xi)
                     + jnp.einsum("wp,wpa,wpb->ab", mu1, xi, nu) + jnp.einsum("wp,wpa,wpb->ab", mu1, nu, xi)
                     + jnp.einsum("wp,wpa,wpb->ab", mu2, nu, nu))
    return m, s, second_moment


def _inertia_tensor(second_moment) -> jax.Array:
    """(F15) ``J`` (3,3) from ``I_ab = ∫ρ ξ_a ξ_b dA`` (2,2) about the mass centre."""
    i22, i33, i23 = second_moment[0, 0], second_moment[1, 1], second_moment[0, 1]
    z = jnp.zeros_like(i22)
    return jnp.stack(
        [jnp.stack([i22 + i33, z, z]), jnp.stack([z, i33, -i23]), jnp.stack([z, -i23, i22])]
    )


def cell_signs(cells, n_walls: int) -> np.ndarray:
    """(C, W) the signs ``σ_cw`` of the walls in each cell: +1 where the cell runs along the wall's
    direction (start to end), -1 against it, 0 where the wall is not part of the cell; ``cells`` a
    tuple of cells, each a tuple of ``(wall, ±1)``."""
    S = np.zeros((len(cells), n_walls))
    for i, cell in enumerate(cells):
        for w, sign in cell:
            S[i, w] = sign
    return S


def _closure(geo, C, cells):
    """``(S (C,W), Φ (C,C), A (C,))`` of the cells: signs, ``Φ_ij = ∮ σ_i σ_j ds/Ā66`` and the
    signed areas ``A_i = ½ ∮ σ_i r_n ds`` (negative for a cell that runs clockwise)."""
    S = cell_signs(cells, C.shape[0])
    phi = (S * (geo["L"] / C[:, 1, 1])) @ S.T
    return S, phi, 0.5 * S @ jnp.sum(geo["w"] * geo["r_n"], axis=1)


def torsion_column(xi, t, C, geo, cells, torsion: str) -> jax.Array:
    """The ``κ1`` column ``(𝒯_15, 𝒯_25, 𝒯_45)`` of the strain map (F12) at points ``xi`` with
    tangents ``t`` (W, P, 2) on the walls of a contour whose pole is the origin, (W, P, 3):
    ``(r_n, r_t, -1)`` for ``torsion="paper"``; ``(ψ, 0, -2)`` with (F14)'s ψ of the closed cells
    for ``"warping"`` (ψ = Bredt's shear flow of the cells per unit κ1 over Ā66: ``Σ_i σ_i q_i /
    Ā66`` with ``Φ q = 2A``; 0 for walls in no cell); ``(r_n, 0, -2)`` for ``"flow"``, which keeps
    r_n in the γ_xs row (F14a). ``r_n = ξ2 t3 - ξ3 t2`` (constant along a straight wall); ``geo``
    is the contour's `contour_quadrature`, ``cells`` its cells (`ThinWalledSection`)."""
    r_n = xi[..., 0] * t[..., 1] - xi[..., 1] * t[..., 0]
    ones = jnp.ones(xi.shape[:2], xi.dtype)
    if torsion == "paper":
        return jnp.stack([r_n, jnp.sum(xi * t, axis=-1), -ones], axis=-1)
    if torsion == "flow":
        k15 = r_n
    elif cells:
        S, phi, area = _closure(geo, C, cells)
        k15 = (S.T @ jnp.linalg.solve(phi, 2.0 * area) / C[:, 1, 1])[:, None] * ones
    else:
        k15 = 0.0 * ones
    return jnp.stack([k15, 0.0 * ones, -2.0 * ones], axis=-1)


def _thin_stiffness(geo, C, cells, torsion: str) -> jax.Array:
    """𝔻 (9,9) of a thin-walled contour whose pole is the origin (``geo``: `contour_quadrature`);
    C (W,5,5) per wall.

    ``torsion="paper"``: (F12)-(F13); ``"warping"``: (F14); ``"flow"``: (F14a)-(F14e).
    """
    xi, t, wts = geo["xi"], geo["t"], geo["w"]
    if torsion != "flow":
        col = torsion_column(xi, t, C, geo, cells, torsion)
        T = jnp.einsum("wgk,kij->wgij", _strain_fields(xi, t, col), _T_BASIS)  # (W,P,5,9)
        D = jnp.einsum("wg,wgai,wab,wgbj->ij", wts, T, C, T)
        return 0.5 * (D + D.T)

    flow = flow_terms(geo, C, cells)
    D = jnp.einsum("wg,wgai,wab,wgbj->ij", wts, flow["Psi"], flow_wall_matrix(C)[0], flow["Psi"])
    D = D + flow["G"].T @ flow["M_inv"] @ flow["G"]
    if cells:
        D = D + flow["a"].T @ jnp.linalg.solve(flow["phi"], flow["a"])
    return 0.5 * (D + D.T)


def flow_terms(geo, C, cells) -> dict:
    """The shear-flow operators of the flow theory (F14c)-(F14d) of a contour whose pole is the
    origin (``geo`` from `contour_quadrature`) and whose closed cells are ``cells``: ``a`` (C, 9)
    and ``phi`` (C, C) (closure: the cells' shear flows ``q = Φ⁻¹ a ε``; C = 0 for an open
    contour), ``G`` (2, 9) and ``M_inv`` (2, 2) (``μ = M⁻¹ G ε``), so that the shear flow of wall w
    at a point with tangent t is ``N_xs = Σ_i σ_iw q_i + Ā66_w t · μ`` (`cell_signs`); and
    ``Psi`` (W, P, 3, 9), the map to ``o`` at the walls' Gauss points."""
    xi, t, wts = geo["xi"], geo["t"], geo["w"]
    F = _strain_fields(xi, t, torsion_column(xi, t, C, geo, cells, "flow"))  # (W,P,14)
    _, c, a66 = flow_wall_matrix(C)
    Psi = jnp.einsum("wgk,kij->wgij", F, _PSI_BASIS)  # (W,P,3,9)
    T1 = jnp.einsum("wgk,kj->wgj", F, _T1_BASIS)  # (W,P,9) γ_xs row: [0,0,0,t2,t3,r_n,0,0,0]
    M = jnp.einsum("wg,w,wga,wgb->ab", wts, a66, t, t)
    flux = a66[:, None, None] * T1 + jnp.einsum("wa,wgaj->wgj", c, Psi)  # (W,P,9)
    G = jnp.einsum("wg,wgk,wgj->kj", wts, t, flux)  # (2,9)
    M_inv = jnp.stack([jnp.stack([M[1, 1], -M[0, 1]]), jnp.stack([-M[0, 1], M[0, 0]])]) / (
        M[0, 0] * M[1, 1] - M[0, 1] ** 2)
    if cells:
        S, phi, area = _closure(geo, C, cells)
        per_wall = jnp.einsum("wg,wgai,wa->wi", wts, Psi, c / a66[:, None])  # (W, 9)
        a = S @ per_wall + 2.0 * area[:, None] * _E_KAPPA1
    else:
        a, phi = jnp.zeros((0, 9), C.dtype), jnp.zeros((0, 0), C.dtype)
    return {"a": a, "phi": phi, "G": G, "M_inv": M_inv, "Psi": Psi}


# The kernels below are jitted in two independent pieces so that eager calls run compiled programs
# (not op-by-op dispatch) and share them: the wall data depend only on the laminates and wall
# options, the geometry kernel only on the number of walls and the theory. Under an outer
# jit/vmap/grad they are inlined.


@functools.partial(jax.jit, static_argnums=(1, 2, 3))
def _wall_data(laminates: tuple, hoop: str, shear: str, shear_correction):
    """Per wall: C (W,5,5) of (F9) and the mass moments (W,3) ``(μ0, μ1, μ2)``."""
    C = _map_walls(
        lambda lam: reduced_wall_matrix(
            lam, hoop=hoop, shear=shear, shear_correction=shear_correction
        ),
        laminates,
    )
    mu = _map_walls(lambda lam: jnp.stack(mass_moments(lam)), laminates)
    return C, mu


@functools.partial(jax.jit, static_argnums=(5, 6, 7))
def _thin_properties(start, end, sweep, C, mu, cells: tuple, torsion: str, curved: bool) -> dict:
    """𝔻, m, J about the mass centre and the mass centre (input coordinates) of a contour."""
    m, s, I0 = _thin_mass(contour_quadrature(start, end, sweep, curved), mu)
    c = s / m
    D = _thin_stiffness(contour_quadrature(start - c, end - c, sweep, curved), C, cells, torsion)
    # parallel-axis shift of I_ab = ∫ρ ξa ξb to the mass centre
    J = _inertia_tensor(I0 - m * jnp.outer(c, c))
    return {"stiffness": D, "mass": m, "inertia": J, "mass_centre": c}


@jax.jit
def _rectangle_properties(section: "RectangleSection") -> dict:
    return section._properties()


def section_stiffness(section: "AbstractSection") -> jax.Array:
    """𝔻_section (9,9) of any section about its mass centre (F13/F14e); ``section.stiffness()``."""
    return section.stiffness()


def section_mass(section: "AbstractSection"):
    """``(m, J (3,3))`` per unit length of any section (F15); ``section.mass()``."""
    return section.mass()


# ------------------------------------------------------------------------------------------------
# Sections
# ------------------------------------------------------------------------------------------------


class AbstractSection(eqx.Module):
    """Interface of a beam cross-section.

    Subclasses provide ``stiffness()`` (9,9), ``mass()`` -> ``(m, J (3,3))`` and
    ``mass_centre()`` (2,). The diagnostics below are derived from them.
    """

    @abc.abstractmethod
    def stiffness(self) -> jax.Array:
        """𝔻 (9,9) about the mass centre, strain order (ε, κ2, κ3, γ2, γ3, κ1, χ2, χ3, χ23)."""

    @abc.abstractmethod
    def mass(self):
        """``(m, J)``: mass per unit length (scalar) and (3,3) inertia per unit length (F15)."""

    @abc.abstractmethod
    def mass_centre(self) -> jax.Array:
        """(2,) mass centre ``(ξ2, ξ3)`` in the input coordinates of the section."""

    def elastic_centroid(self) -> jax.Array:
        """(2,) modulus-weighted centroid in the input coordinates.

        The pole shift that makes the extension-bending couplings ``𝔻_01, 𝔻_02`` vanish:
        ``mass_centre() + (𝔻_02, 𝔻_01) / 𝔻_00`` (``E_xx = ε + ξ3 κ2 + ξ2 κ3``). For a
        homogeneous section it is the mass centre.
        """
        D = self.stiffness()
        return self.mass_centre() + jnp.stack([D[0, 2], D[0, 1]]) / D[0, 0]

    def principal_axes(self):
        """Principal bending axes of the bending block ``[[𝔻_11, 𝔻_12], [𝔻_12, 𝔻_22]]``.

        Returns:
            ``(alpha, EI2p, EI3p)``: the angle (rad) from ``E2`` to the principal axis ``E2'``
            nearest to ``E2``, positive about ``E1``, in ``(-π/4, π/4]``, and the bending
            stiffnesses about ``E2'`` and ``E3'``. With ``ξ2' = c ξ2 + s ξ3`` and
            ``ξ3' = -s ξ2 + c ξ3``: ``tan 2α = -2 𝔻_12 / (𝔻_11 - 𝔻_22)``.
        """
        D = self.stiffness()
        i2, i3, i23 = D[1, 1], D[2, 2], D[1, 2]
        num, den = -2.0 * i23, i2 - i3
        degenerate = (num == 0.0) & (den == 0.0)
        alpha = 0.5 * jnp.arctan2(
            jnp.where(degenerate, 0.0, num), jnp.where(degenerate, 1.0, den)
        )
        alpha = jnp.where(alpha <= -0.25 * jnp.pi, alpha + 0.5 * jnp.pi, alpha)
        alpha = jnp.where(alpha > 0.25 * jnp.pi, alpha - 0.5 * jnp.pi, alpha)
        c, s = jnp.cos(alpha), jnp.sin(alpha)
        ei2 = c * c * i2 + s * s * i3 - 2.0 * s * c * i23
        ei3 = s * s * i2 + c * c * i3 + 2.0 * s * c * i23
        return alpha, ei2, ei3

    def effective(self, mode: str = "free") -> dict:
        """Effective stiffnesses from the 6x6 linear block ``𝔻_6`` (indices 0-5; never the 9x9).

        Args:
            mode: ``"free"`` (default): ``1/(𝔻_6^{-1})_ii``, all other section forces zero (e.g. a
                cantilever free to shear and twist); ``"diagonal"``: ``(𝔻_6)_ii``, all other strains
                zero.

        Returns:
            dict with ``EA`` (0), ``EI2`` (1, about E2), ``EI3`` (2, about E3), ``GA2`` (3),
            ``GA3`` (4), ``GJ`` (5).
        """
        _check_option("effective", "mode", mode, ("free", "diagonal"))
        D6 = self.stiffness()[:6, :6]
        vals = 1.0 / jnp.diag(jnp.linalg.inv(D6)) if mode == "free" else jnp.diag(D6)
        return {k: vals[i] for k, i in CLASSICAL_KEYS.items()}


class ThinWalledSection(AbstractSection):
    """Thin-walled section of W walls, straight or circular arcs, each with its own laminate
    (docs/formulation.md §3).

    Args:
        start: (W, 2) wall start points ``P^a_w`` (input coordinates, e.g. m; midline).
        end: (W, 2) wall end points ``P^b_w``.
        laminates: tuple of W :class:`~beamjax.laminate.Laminate`, one per wall (read in the wall
            frame: plies from ``n = -e/2``, angle from ``x`` toward ``s``, ``n = ν = (-t3, t2)``).
        closed: ``True`` for one closed cell: ``end[w] == start[w+1]`` and ``end[-1] == start[0]``,
            traversed clockwise (seen with E1 toward the viewer). Use :func:`polygon` to have a
            counter-clockwise list reversed for you.
        cells: instead of ``closed``, the closed cells of a graph of walls (:func:`cells`): a
            tuple of cells, each a tuple of ``(wall, ±1)`` pairs (+1: the cell runs from the wall's
            start to its end), any basis of the graph's cycles; walls in no cell are open
            branches. The flow theory gives every cell its own shear flow, fixed by the closure of
            the warping around it.
        torsion: ``"flow"`` (default, §3.1), ``"warping"`` (F14) or ``"paper"`` (F12).
        hoop, shear, shear_correction: options of :func:`~beamjax.laminate.reduced_wall_matrix`.
        sweep: optional (W,) angle (rad) by which each wall's tangent turns clockwise from start
            to end: 0 a straight wall (default), otherwise a circular arc (`contour_points`;
            |sweep| < 2π).

    The points and sweeps are differentiable leaves; the options are static, and so is whether
    any wall is curved (``curved``: a traced sweep counts as curved). 𝔻 and the inertia are computed
    about the mass centre (the contour is shifted by :meth:`mass_centre`).
    """

    start: jax.Array
    end: jax.Array
    sweep: jax.Array
    laminates: tuple
    cells: tuple = eqx.field(static=True)
    curved: bool = eqx.field(static=True)
    torsion: str = eqx.field(static=True)
    hoop: str = eqx.field(static=True)
    shear: str = eqx.field(static=True)
    shear_correction: float | None = eqx.field(static=True)

    def __init__(
        self,
        start,
        end,
        laminates,
        closed: bool = False,
        torsion: str = "flow",
        hoop: str = "Nss",
        shear: str = "AH55",
        shear_correction=None,
        sweep=None,
        cells=None,
    ):
        where = "ThinWalledSection"
        start = jnp.asarray(start, dtype=float)
        end = jnp.asarray(end, dtype=float)
        if start.ndim != 2 or start.shape[-1] != 2 or start.shape[0] < 1:
            raise ValueError(
                f"{where}: start must have shape (W, 2) with W >= 1, got {start.shape}"
            )
        if end.shape != start.shape:
            raise ValueError(
                f"{where}: end must have the shape of start {start.shape}, got {end.shape}"
            )
        W = start.shape[0]
        sweep = jnp.zeros(W, start.dtype) if sweep is None else jnp.asarray(sweep, dtype=float)
        if sweep.shape != (W,):
            raise ValueError(f"{where}: sweep must have one angle per wall, shape ({W},), got {sweep.shape}")
        sw = concrete_value(sweep)
        if sw is not None and not np.all(np.abs(sw) < 2 * np.pi):
            raise ValueError(f"{where}: sweep {sw.tolist()} is invalid: each wall's turn must be finite "
                             "and below a full turn, |sweep| < 2π rad")
        if isinstance(laminates, Laminate):
            laminates = (laminates,) * W
        laminates = tuple(laminates)
        if len(laminates) != W:
            raise ValueError(
                f"{where}: laminates has {len(laminates)} entries for {W} walls; need one laminate "
                "per wall (or a single Laminate for all walls)"
            )
        for w, lam in enumerate(laminates):
            _check_laminate(where, f"laminates[{w}]", lam)
        _check_option(where, "torsion", torsion, TORSION_OPTIONS)
        _check_option(where, "hoop", hoop, HOOP_OPTIONS)
        _check_option(where, "shear", shear, SHEAR_OPTIONS)
        if shear_correction is not None:
            _check_positive(where, "shear_correction", shear_correction)
            shear_correction = float(shear_correction)
        curved = sw is None or bool(np.any(sw != 0))
        a, b = concrete_value(start), concrete_value(end)
        if cells is None:
            cells = (tuple((w, 1) for w in range(W)),) if closed else ()
            if a is not None and b is not None and sw is not None:
                _check_contour(where, a, b, sw, bool(closed), torsion)
        else:
            cells = tuple(tuple((int(w), int(sg)) for w, sg in cell) for cell in cells)
            if a is not None and b is not None and sw is not None:
                _check_cells(where, a, b, sw, cells, torsion)
        self.start = start
        self.end = end
        self.sweep = sweep
        self.curved = curved
        self.laminates = laminates
        self.cells = cells
        self.torsion = torsion
        self.hoop = hoop
        self.shear = shear
        self.shear_correction = shear_correction

    @property
    def n_walls(self) -> int:
        """Number of walls W (static)."""
        return self.start.shape[0]

    @property
    def closed(self) -> bool:
        """Whether the section has a closed cell."""
        return bool(self.cells)

    def wall_matrices(self) -> jax.Array:
        """(W, 5, 5) reduced wall matrices ``C_w`` (F9) with this section's wall options."""
        return self._wall_data()[0]

    def _wall_data(self):
        return _wall_data(self.laminates, self.hoop, self.shear, self.shear_correction)

    def _properties(self) -> dict:
        C, mu = self._wall_data()
        return _thin_properties(self.start, self.end, self.sweep, C, mu, self.cells, self.torsion,
                                self.curved)

    def mass_centre(self) -> jax.Array:
        """(2,) mass centre ``s/m`` of (F15), input coordinates (includes the ``μ1 ν`` term)."""
        return self._properties()["mass_centre"]

    def stiffness(self) -> jax.Array:
        """𝔻 (9,9) about the mass centre: (F13) ``"paper"``/``"warping"``, (F14e) ``"flow"``."""
        return self._properties()["stiffness"]

    def mass(self):
        """``(m, J (3,3))`` per unit length about the mass centre (F15)."""
        p = self._properties()
        return p["mass"], p["inertia"]


def thickness_ratio(section) -> tuple[float, float, float] | None:
    """``(e/b, e, b)`` of a concrete thin-walled section: ``e`` the thickest wall's laminate
    thickness, ``b`` the smaller side of the midline's bounding box (the longest wall for a
    straight contour, whose box has no height); None for other sections. Thin-walled theory holds
    for ``e/b`` up to about `THIN_WALL_LIMIT`."""
    if not isinstance(section, ThinWalledSection):
        return None
    start, end = concrete_value(section.start), concrete_value(section.end)
    thick = [concrete_value(total_thickness(lam)) for lam in section.laminates]
    if start is None or end is None or any(t is None for t in thick):
        return None  # traced: checked where the section is concrete
    sides = np.ptp(np.concatenate([start, end]), axis=0)
    walls = np.linalg.norm(end - start, axis=-1)
    b = float(np.min(sides)) if np.min(sides) > 1e-9 * np.max(sides) else float(np.max(walls))
    e = float(max(np.max(t) for t in thick))
    return e / b, e, b


def _check_contour(where: str, a: np.ndarray, b: np.ndarray, sweep: np.ndarray, closed: bool,
                   torsion: str) -> None:
    """Validate concrete wall end points (W,2) and sweeps (W,)."""
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError(f"{where}: wall end points must be finite")
    L = np.linalg.norm(b - a, axis=-1)
    size = max(float(np.max(np.abs(np.concatenate([a, b])))), float(np.max(L)))
    for w in np.flatnonzero(L <= 1e-12 * max(size, 1e-300)):
        raise ValueError(
            f"{where}: wall {w} from {a[w].tolist()} to {b[w].tolist()} has zero length; every "
            "wall needs two distinct end points"
        )
    W = a.shape[0]
    geo = contour_quadrature(jnp.asarray(a), jnp.asarray(b), jnp.asarray(sweep), bool(np.any(sweep)))
    if closed:
        if W < (2 if np.any(sweep) else 3):
            raise ValueError(
                f"{where}: closed=True needs a cell of at least 3 walls (3 distinct points), or 2 "
                f"when a wall is an arc, got {W} wall(s); use closed=False for an open contour"
            )
        gap = np.linalg.norm(b - np.roll(a, -1, axis=0), axis=-1)
        for w in np.flatnonzero(gap > 1e-9 * size):
            raise ValueError(
                f"{where}: closed=True but wall {w} ends at {b[w].tolist()} and the next wall "
                f"starts at {a[(w + 1) % W].tolist()}; a closed cell needs end[w] == start[w+1] "
                "and end[-1] == start[0] (or use closed=False)"
            )
        area = float(geo["area"])
        if abs(area) <= 1e-12 * size**2:
            raise ValueError(f"{where}: closed=True but the cell encloses no area")
        if area > 0:
            raise ValueError(
                f"{where}: the closed cell is counter-clockwise (seen with E1 toward the viewer, "
                "E2 right, E3 up); closed cells must be clockwise so that the wall normal points "
                "outward. Reverse the walls, or build it with polygon(), which does that"
            )
    if torsion == "flow":
        t = np.asarray(geo["t"]).reshape(-1, 2)
        if np.linalg.matrix_rank(t.T @ t / len(t), tol=1e-10) < 2:
            raise ValueError(
                f"{where}: torsion='flow' needs walls in at least two directions (its shear matrix "
                "M is singular when all walls are parallel); use torsion='warping' or 'paper'"
            )


def _check_cells(where: str, a, b, sweep, cells, torsion: str) -> None:
    """Validate the cells of a graph of walls: every cell closes and encloses an area, the cells
    are independent, and the flow theory's shear matrix is regular."""
    W = a.shape[0]
    L = np.linalg.norm(b - a, axis=-1)
    size = max(float(np.max(np.abs(np.concatenate([a, b])))), float(np.max(L)))
    for w in np.flatnonzero(L <= 1e-12 * max(size, 1e-300)):
        raise ValueError(f"{where}: wall {w} from {a[w].tolist()} to {b[w].tolist()} has zero length")
    S = cell_signs(cells, W)
    if np.any(np.abs(S @ (b - a)) > 1e-9 * size):
        raise ValueError(f"{where}: a cell does not close: the walls of each cell must form a loop")
    if cells and np.linalg.matrix_rank(S) < len(cells):
        raise ValueError(f"{where}: the cells are not independent (one is a combination of others)")
    geo = contour_quadrature(jnp.asarray(a), jnp.asarray(b), jnp.asarray(sweep), bool(np.any(sweep)))
    area = 0.5 * S @ np.asarray(jnp.sum(geo["w"] * geo["r_n"], axis=1))
    for i in np.flatnonzero(np.abs(area) <= 1e-12 * size**2):
        raise ValueError(f"{where}: cell {i} encloses no area")
    if torsion == "flow":
        t = np.asarray(geo["t"]).reshape(-1, 2)
        if np.linalg.matrix_rank(t.T @ t / len(t), tol=1e-10) < 2:
            raise ValueError(f"{where}: torsion='flow' needs walls in at least two directions; use "
                             "torsion='warping' or 'paper'")


_THIN_OPTIONS = ("torsion", "hoop", "shear", "shear_correction")


def _thin_options(where: str, options: dict) -> dict:
    bad = sorted(set(options) - set(_THIN_OPTIONS))
    if bad:
        raise ValueError(
            f"{where}: unknown option(s) {bad}; valid options: " + ", ".join(_THIN_OPTIONS)
        )
    return options


def polygon(points, laminates, closed: bool = False, sweeps=None, **options) -> ThinWalledSection:
    """Thin-walled section of walls through ``points``, straight or circular arcs.

    Args:
        points: (N, 2) midline points ``(ξ2, ξ3)``. Open (``closed=False``): N-1 walls
            ``points[i] -> points[i+1]`` (N >= 2). Closed: N walls, the last from ``points[-1]``
            back to ``points[0]`` (N >= 3; a repeated closing point is dropped).
        laminates: one :class:`~beamjax.laminate.Laminate` for all walls, or a sequence with one per
            wall, in the order of the walls above.
        closed: one closed cell. **A counter-clockwise closed point list is reversed** (closed
            cells are traversed clockwise, §3), and the laminate list with it, so that each wall
            keeps the laminate given for it; laminates are always read with ``n`` outward.
            Orientation is only detected for concrete points (traced points must be clockwise).
        sweeps: optional angle (degrees) per wall by which the wall's tangent turns clockwise
            from its first point to its second (seen with E1 toward the viewer): 0 a straight
            wall, otherwise a circular arc through both points (positive sweeps bulge outward on
            a clockwise cell). Reversing a counter-clockwise cell reverses and negates them.
        **options: ``torsion``, ``hoop``, ``shear``, ``shear_correction`` (see
            :class:`ThinWalledSection`).
    """
    where = "polygon"
    options = _thin_options(where, options)
    pts = jnp.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[-1] != 2:
        raise ValueError(f"{where}: points must have shape (N, 2), got {pts.shape}")
    p = concrete_value(pts)
    if closed and p is not None and pts.shape[0] > 1 and np.array_equal(p[0], p[-1]):
        pts, p = pts[:-1], p[:-1]
    n = pts.shape[0]
    given = None if sweeps is None else concrete_value(sweeps)
    if given is not None and not np.all(np.abs(given) < 360.0):
        raise ValueError(f"{where}: sweeps {given.tolist()} is invalid: each wall's turn must be finite "
                         "and below a full turn, |sweep| < 360 degrees")
    curved = sweeps is not None and (given is None or bool(np.any(given != 0)))
    need = (2 if curved else 3) if closed else 2  # two points close a cell when a wall is an arc
    if n < need:
        raise ValueError(
            f"{where}: points has {n} point(s); {'a closed' if closed else 'an open'} "
            f"contour needs at least {need}"
            + ("; two points make an open contour (closed=False)" if closed else "")
        )
    W = n if closed else n - 1
    if isinstance(laminates, Laminate):
        laminates = (laminates,) * W
    elif isinstance(laminates, Sequence):
        laminates = tuple(laminates)
    else:
        raise ValueError(
            f"{where}: laminates must be a Laminate or a sequence of {W} Laminates, got "
            f"{type(laminates).__name__}"
        )
    if len(laminates) != W:
        raise ValueError(
            f"{where}: laminates has {len(laminates)} entries for {W} walls; need 1 or {W}"
        )
    sweep = jnp.zeros(W) if sweeps is None else jnp.deg2rad(jnp.asarray(sweeps, dtype=float))
    if sweep.shape != (W,):
        raise ValueError(f"{where}: sweeps must have one angle per wall ({W}), got shape {sweep.shape}")
    if closed:
        sw = concrete_value(sweep)
        if p is not None and sw is not None:
            q = np.roll(p, -1, axis=0)
            area = float(contour_quadrature(jnp.asarray(p), jnp.asarray(q), jnp.asarray(sw),
                                            bool(np.any(sw)))["area"])
            if area > 0:  # counter-clockwise: reverse; wall i (p_i -> p_i+1) becomes p_i+1 -> p_i
                pts = pts[::-1]
                laminates = laminates[-2::-1] + laminates[-1:]
                sweep = -jnp.concatenate([sweep[-2::-1], sweep[-1:]])
        start, end = pts, jnp.roll(pts, -1, axis=0)
    else:
        start, end = pts[:-1], pts[1:]
    return ThinWalledSection(start, end, laminates, closed=closed, sweep=sweep, **options)


def _cycle_basis(n_nodes: int, edges) -> tuple:
    """Independent cycles of a graph (nodes 0..n-1, ``edges`` (u, v) per wall): one per edge that
    closes a loop of a breadth-first spanning forest, each as ``((wall, ±1), ...)`` in the order of
    the loop (+1 where the loop runs from the wall's u to its v)."""
    parent = [None] * n_nodes  # node -> (parent node, wall, sign from the node up to the parent)
    depth = [-1] * n_nodes
    tree = set()
    for root in range(n_nodes):
        if depth[root] >= 0:
            continue
        depth[root], queue = 0, [root]
        while queue:
            x = queue.pop(0)
            for w, (u, v) in enumerate(edges):
                if w in tree or x not in (u, v):
                    continue
                y = v if x == u else u
                if depth[y] < 0:
                    depth[y] = depth[x] + 1
                    parent[y] = (x, w, 1 if (y, x) == (u, v) else -1)
                    tree.add(w)
                    queue.append(y)

    def up(x):  # the walls from x up to the root
        out = []
        while parent[x] is not None:
            p, w, sign = parent[x]
            out.append((x, w, sign))
            x = p
        return out

    cycles = []
    for w, (u, v) in enumerate(edges):
        if w in tree:
            continue
        # the loop u -> v along wall w, then from v back to u through the tree
        from_v, from_u = up(v), up(u)
        on_u = {x for x, _, _ in from_u} | {u}
        rise, lca = [], v
        for x, ww, sign in from_v:
            if x in on_u:
                break
            rise.append((ww, sign))
            lca = parent[x][0]
        if v in on_u:
            lca, rise = v, []
        fall = []
        for x, ww, sign in from_u:
            if x == lca:
                break
            fall.append((ww, -sign))
        cycles.append(((w, 1),) + tuple(rise) + tuple(reversed(fall)))
    return tuple(cycles)


_CELL_WALL_KEYS = ("from", "to", "laminate", "sweep")


def cells(points: Mapping, walls: Sequence[Mapping], **options) -> ThinWalledSection:
    """Thin-walled section of walls between named points: one or several closed cells (spar webs)
    and open branches (a flap, a stiffener), found from the graph of the walls.

    Args:
        points: ``{name: (ξ2, ξ3)}`` midline points (differentiable).
        walls: one mapping per wall: ``"from"``, ``"to"`` (point names), ``"laminate"`` (a
            :class:`~beamjax.laminate.Laminate`) and optionally ``"sweep"`` (degrees: the wall is
            a circular arc whose tangent turns clockwise by it, as in :func:`polygon`). The wall's
            contour tangent ``s`` runs from ``from`` to ``to``, ``n = E1 × s``, its plies from the
            ``-n`` face to the ``+n`` face, angles from E1 toward ``s``: the outer walls of a cell
            listed clockwise have ``n`` outward, as in :func:`box`.
        **options: ``torsion``, ``hoop``, ``shear``, ``shear_correction``.

    The cells are the independent cycles of the graph (each wall that closes a loop of a spanning
    tree gives one); in the flow theory each carries its own constant shear flow, fixed by the
    closure of the warping around it, so that torsion follows the multi-cell Bredt–Batho formula
    (docs/formulation.md §3.1). Any basis of the cycles gives the same 𝔻.
    """
    where = "cells"
    options = _thin_options(where, options)
    if not isinstance(points, Mapping) or not points:
        raise ValueError(f"{where}: points must be a non-empty mapping {{name: (xi2, xi3)}}")
    names = list(points)
    index = {name: i for i, name in enumerate(names)}
    coords = {name: jnp.asarray(points[name], dtype=float) for name in names}
    for name, x in coords.items():
        if x.shape != (2,):
            raise ValueError(f"{where}: points[{name!r}] must be (xi2, xi3), got shape {x.shape}")
    if isinstance(walls, Mapping) or not isinstance(walls, Sequence) or not walls:
        raise ValueError(f"{where}: walls must be a non-empty list of {{from, to, laminate}} mappings")
    starts, ends, lams, sweeps, edges = [], [], [], [], []
    for i, wall in enumerate(walls):
        bad = sorted(set(wall) - set(_CELL_WALL_KEYS))
        if bad:
            raise ValueError(f"{where}: walls[{i}] has unknown key(s) {bad}; valid keys: "
                             + ", ".join(_CELL_WALL_KEYS))
        for key in ("from", "to", "laminate"):
            if key not in wall:
                raise ValueError(f"{where}: walls[{i}] needs {key!r}")
        for key in ("from", "to"):
            if wall[key] not in index:
                raise ValueError(f"{where}: walls[{i}].{key} = {wall[key]!r} is not a point; points: "
                                 + ", ".join(map(repr, names)))
        if wall["from"] == wall["to"]:
            raise ValueError(f"{where}: walls[{i}] runs from {wall['from']!r} to itself")
        _check_laminate(where, f"walls[{i}].laminate", wall["laminate"])
        starts.append(coords[wall["from"]])
        ends.append(coords[wall["to"]])
        lams.append(wall["laminate"])
        sweeps.append(jnp.asarray(wall.get("sweep", 0.0), dtype=float))
        edges.append((index[wall["from"]], index[wall["to"]]))
    return ThinWalledSection(jnp.stack(starts), jnp.stack(ends), tuple(lams),
                             sweep=jnp.deg2rad(jnp.stack(sweeps)), cells=_cycle_basis(len(names), edges),
                             **options)


_TWO_CELL_WALLS = ("top_left", "top_right", "right", "bottom_right", "bottom_left", "left", "web")


def two_cell_box(width, height, web_at, laminate=None, walls: Mapping | None = None,
                 **options) -> ThinWalledSection:
    """Rectangular box of two cells: a :func:`box` with a vertical spar web at ``ξ2 = web_at``.

    Args:
        width, height: midline width ``b`` (E2) and height ``h`` (E3), > 0.
        web_at: ``ξ2`` of the web's midline, ``-b/2 < web_at < b/2``.
        laminate: one Laminate for every wall (and the default for walls missing from ``walls``).
        walls: laminates by wall name: ``top_left``, ``top_right`` (the top skin left and right of
            the web), ``right``, ``bottom_right``, ``bottom_left``, ``left`` (clockwise, ``n``
            outward, as in :func:`box`) and ``web`` (from top to bottom: ``s = -E3``, ``n = +E2``,
            toward the right cell).
        **options: ``torsion``, ``hoop``, ``shear``, ``shear_correction``.
    """
    where = "two_cell_box"
    _check_positive(where, "width", width)
    _check_positive(where, "height", height)
    walls = dict(walls or {})
    bad = sorted(set(walls) - set(_TWO_CELL_WALLS))
    if bad:
        raise ValueError(f"{where}: unknown wall name(s) {bad} in walls; valid names: {_TWO_CELL_WALLS}")
    b2, h2 = 0.5 * jnp.asarray(width, dtype=float), 0.5 * jnp.asarray(height, dtype=float)
    x = jnp.asarray(web_at, dtype=float)
    xv, bv = concrete_value(x), concrete_value(b2)
    if xv is not None and bv is not None and not -bv < xv < bv:
        raise ValueError(f"{where}: web_at = {float(xv)!r} is invalid: need -width/2 < web_at < width/2")
    pts = {"TL": jnp.stack([-b2, h2]), "TW": jnp.stack([x, h2]), "TR": jnp.stack([b2, h2]),
           "BR": jnp.stack([b2, -h2]), "BW": jnp.stack([x, -h2]), "BL": jnp.stack([-b2, -h2])}
    ends = dict(zip(_TWO_CELL_WALLS, [("TL", "TW"), ("TW", "TR"), ("TR", "BR"), ("BR", "BW"),
                                      ("BW", "BL"), ("BL", "TL"), ("TW", "BW")]))
    out = []
    for name in _TWO_CELL_WALLS:
        lam = walls.get(name, laminate)
        if lam is None:
            raise ValueError(f"{where}: no laminate for the {name} wall; give laminate= or walls['{name}']")
        out.append({"from": ends[name][0], "to": ends[name][1], "laminate": lam})
    return cells(pts, out, **options)


def box(width, height, laminate=None, walls: Mapping | None = None, **options) -> ThinWalledSection:
    """Single-cell rectangular box (midline dimensions), walls top, right, bottom, left (F10).

    Args:
        width: midline width ``b`` along E2 (> 0).
        height: midline height ``h`` along E3 (> 0).
        laminate: one Laminate for every wall (and the default for walls missing from ``walls``).
        walls: ``{"top": lam, "right": lam, "bottom": lam, "left": lam}``; top at ``ξ3 = +h/2``,
            bottom at ``ξ3 = -h/2``, right at ``ξ2 = +b/2``, left at ``ξ2 = -b/2``. E.g. CAS
            ``[θ]_K``: ``+θ`` top and left, ``-θ`` bottom and right; CUS: ``+θ`` everywhere.
        **options: ``torsion``, ``hoop``, ``shear``, ``shear_correction``.

    The cell is traversed clockwise from ``(-b/2, h/2)``: top ``t = +E2``, right ``t = -E3``,
    bottom ``t = -E2``, left ``t = +E3``; every wall normal points outward.
    """
    where = "box"
    options = _thin_options(where, options)
    _check_positive(where, "width", width)
    _check_positive(where, "height", height)
    names = ("top", "right", "bottom", "left")
    walls = dict(walls or {})
    bad = sorted(set(walls) - set(names))
    if bad:
        raise ValueError(f"{where}: unknown wall name(s) {bad} in walls; valid names: {names}")
    lams = []
    for name in names:
        lam = walls.get(name, laminate)
        if lam is None:
            raise ValueError(
                f"{where}: no laminate for the {name} wall; give laminate= or walls['{name}']"
            )
        _check_laminate(where, f"walls['{name}']" if name in walls else "laminate", lam)
        lams.append(lam)
    b2 = 0.5 * jnp.asarray(width, dtype=float)
    h2 = 0.5 * jnp.asarray(height, dtype=float)
    pts = jnp.stack(
        [jnp.stack([-b2, h2]), jnp.stack([b2, h2]), jnp.stack([b2, -h2]), jnp.stack([-b2, -h2])]
    )
    return ThinWalledSection(pts, jnp.roll(pts, -1, axis=0), tuple(lams), closed=True, **options)


def tube(radius, laminate, n_sides: int | None = None, **options) -> ThinWalledSection:
    """Circular tube of midline radius ``R``: four quarter-circle walls (exact), or a regular
    polygon of ``n_sides`` straight walls.

    Args:
        radius: midline radius ``R`` (> 0); the polygon's vertices lie on the midline circle.
        laminate: Laminate of every wall.
        n_sides: None (default): the circle itself; an integer >= 3: the inscribed regular polygon
            (for comparison: its stiffnesses converge to the circle's like 1/n²).
        **options: ``torsion``, ``hoop``, ``shear``, ``shear_correction``.

    The walls start at ``R (cos φ_k, sin φ_k)``, ``φ_k = π/2 - 2πk/n`` (clockwise from the top;
    n = 4 for the circle).
    """
    where = "tube"
    options = _thin_options(where, options)
    _check_positive(where, "radius", radius)
    if n_sides is not None and (isinstance(n_sides, bool) or not isinstance(n_sides, (int, np.integer))
                                or n_sides < 3):
        raise ValueError(f"{where}: n_sides = {n_sides!r} is invalid: need an integer >= 3, or none for "
                         "the circle")
    _check_laminate(where, "laminate", laminate)
    n = 4 if n_sides is None else int(n_sides)
    phi = 0.5 * np.pi - 2.0 * np.pi * np.arange(n) / n
    R = jnp.asarray(radius, dtype=float)
    pts = R * jnp.asarray(np.stack([np.cos(phi), np.sin(phi)], axis=-1))
    sweep = None if n_sides is not None else jnp.full(4, 0.5 * np.pi)
    return ThinWalledSection(pts, jnp.roll(pts, -1, axis=0), laminate, closed=True, sweep=sweep, **options)


def _open_laminates(where, laminate, flange, web):
    flange = laminate if flange is None else flange
    web = laminate if web is None else web
    for name, lam in (("flange", flange), ("web", web)):
        if lam is None:
            raise ValueError(f"{where}: no laminate for the {name}; give laminate= or {name}=")
        _check_laminate(where, name, lam)
    return flange, web


def I(  # noqa: E743
    width, height, laminate=None, flange=None, web=None, **options
) -> ThinWalledSection:
    """Open I-section (midline dimensions): two flanges of width ``width`` and a web of ``height``.

    Args:
        width: flange width along E2 (> 0).
        height: distance between the flange midlines along E3 (> 0).
        laminate: one Laminate for all walls (default for ``flange``/``web``).
        flange: Laminate of both flanges; web: Laminate of the web.
        **options: ``torsion``, ``hoop``, ``shear``, ``shear_correction``.

    Walls: top flange ``(-w/2, h/2) -> (w/2, h/2)`` (normal +E3), web ``(0, h/2) -> (0, -h/2)``
    (normal +E2), bottom flange ``(w/2, -h/2) -> (-w/2, -h/2)`` (normal -E3).
    """
    where = "I"
    options = _thin_options(where, options)
    _check_positive(where, "width", width)
    _check_positive(where, "height", height)
    flange, web = _open_laminates(where, laminate, flange, web)
    w2 = 0.5 * jnp.asarray(width, dtype=float)
    h2 = 0.5 * jnp.asarray(height, dtype=float)
    z = jnp.zeros_like(w2 * h2)
    start = jnp.stack([jnp.stack([-w2, h2]), jnp.stack([z, h2]), jnp.stack([w2, -h2])])
    end = jnp.stack([jnp.stack([w2, h2]), jnp.stack([z, -h2]), jnp.stack([-w2, -h2])])
    return ThinWalledSection(start, end, (flange, web, flange), closed=False, **options)


def channel(width, height, laminate=None, flange=None, web=None, **options) -> ThinWalledSection:
    """Open channel (C) section, midline dimensions, web at ``ξ2 = 0``, flanges toward ``+E2``.

    Args:
        width: flange length along E2 (> 0).
        height: web height (distance between the flange midlines) along E3 (> 0).
        laminate: one Laminate for all walls (default for ``flange``/``web``).
        flange: Laminate of both flanges; web: Laminate of the web.
        **options: ``torsion``, ``hoop``, ``shear``, ``shear_correction``.

    Contour ``(w, -h/2) -> (0, -h/2) -> (0, h/2) -> (w, h/2)`` (clockwise about the open side:
    normals -E3, -E2, +E3, pointing away from the channel). The mass centre lies at
    ``ξ2 > 0``; 𝔻 is about it.
    """
    where = "channel"
    options = _thin_options(where, options)
    _check_positive(where, "width", width)
    _check_positive(where, "height", height)
    flange, web = _open_laminates(where, laminate, flange, web)
    w = jnp.asarray(width, dtype=float)
    h2 = 0.5 * jnp.asarray(height, dtype=float)
    z = jnp.zeros_like(w * h2)
    pts = jnp.stack(
        [jnp.stack([w, -h2]), jnp.stack([z, -h2]), jnp.stack([z, h2]), jnp.stack([w, h2])]
    )
    return ThinWalledSection(pts[:-1], pts[1:], (flange, web, flange), closed=False, **options)


# ------------------------------------------------------------------------------------------------
# Solid rectangle
# ------------------------------------------------------------------------------------------------


def saint_venant_rectangle(width, height, n_terms: int = 50) -> jax.Array:
    """St-Venant torsion constant ``J`` of a solid ``width x height`` rectangle (series).

    ``J = a c³ [1/3 - (64/π⁵)(c/a) Σ_{n=1,3,5,...} tanh(nπa/(2c))/n⁵]`` with ``a = max``,
    ``c = min`` of the sides (``J = 0.1406 b⁴`` for a square). ``n_terms`` odd terms (the
    truncation error is below ``1e-9`` relative with the default).
    """
    a = jnp.maximum(width, height)
    c = jnp.minimum(width, height)
    n = 2.0 * np.arange(n_terms) + 1.0
    series = jnp.sum(jnp.tanh(n * jnp.pi * a / (2.0 * c)) / n**5)
    return a * c**3 * (1.0 / 3.0 - 64.0 / jnp.pi**5 * (c / a) * series)


def _solid_strain_map(x2, x3) -> jax.Array:
    """``D_8`` (3,9) of [P7]-[P8]: ``[E11, 2E12, 2E13] = D_8 ε`` at the point ``(ξ2, ξ3)``."""
    z = jnp.zeros_like(x2 * x3)
    one = z + 1.0
    return jnp.stack(
        [
            jnp.stack([one, x3 + z, x2 + z, z, z, z, 0.5 * x2**2 + z, 0.5 * x3**2 + z, x2 * x3]),
            jnp.stack([z, z, z, one, z, -x3 + z, z, z, z]),
            jnp.stack([z, z, z, z, one, x2 + z, z, z, z]),
        ]
    )


class RectangleSection(AbstractSection):
    """Solid isotropic rectangle, centred on the pole (docs/formulation.md §3.2; verification shape).

    Args:
        width: side along E2 (> 0).
        height: side along E3 (> 0).
        material: :class:`~beamjax.materials.Isotropic`.
        solid_torsion: ``"polar"`` (default): ``𝔻_55 = G I_p = G(bh³ + hb³)/12`` from the strain
            map (no warping); ``"saint_venant"``: ``𝔻_55 = G J`` with the series of
            :func:`saint_venant_rectangle`.

    ``𝔻 = ∫_A D_8ᵀ diag(E, G, G) D_8 dA`` (exact 3x3 Gauss rule): ``𝔻_00 = EA``,
    ``𝔻_11 = E b h³/12`` (about E2), ``𝔻_22 = E h b³/12``, ``𝔻_33 = 𝔻_44 = GA`` (no shear factor).
    """

    width: jax.Array
    height: jax.Array
    material: Isotropic
    solid_torsion: str = eqx.field(static=True)

    def __init__(self, width, height, material, solid_torsion: str = "polar"):
        where = "RectangleSection"
        _check_positive(where, "width", width)
        _check_positive(where, "height", height)
        if not isinstance(material, Isotropic):
            raise ValueError(
                f"{where}: material must be a beamjax.materials.Isotropic, got "
                f"{type(material).__name__}"
            )
        _check_option(where, "solid_torsion", solid_torsion, SOLID_TORSION_OPTIONS)
        self.width = jnp.asarray(width, dtype=float)
        self.height = jnp.asarray(height, dtype=float)
        self.material = material
        self.solid_torsion = solid_torsion

    def mass_centre(self) -> jax.Array:
        """(2,) zeros: the rectangle is centred on the pole."""
        return jnp.zeros(2, dtype=self.width.dtype)

    def stiffness(self) -> jax.Array:
        """𝔻 (9,9) by integrating the paper's strain map over the area (§3.2)."""
        return _rectangle_properties(self)["stiffness"]

    def _properties(self) -> dict:
        b, h = self.width, self.height
        E, G = self.material.E, self.material.G
        x2 = 0.5 * b * _GAUSS_Z
        x3 = 0.5 * h * _GAUSS_Z
        w = 0.25 * b * h * np.outer(_GAUSS_W, _GAUSS_W)
        X2, X3 = jnp.meshgrid(x2, x3, indexing="ij")
        D8 = jax.vmap(jax.vmap(_solid_strain_map))(X2, X3)  # (3,3,3,9)
        mod = jnp.stack([E, G, G])
        D = jnp.einsum("pq,pqai,a,pqaj->ij", w, D8, mod, D8)
        if self.solid_torsion == "saint_venant":
            D = D.at[5, 5].set(G * saint_venant_rectangle(b, h))
        rho = self.material.density
        second_moment = jnp.diag(jnp.stack([rho * h * b**3 / 12.0, rho * b * h**3 / 12.0]))
        return {
            "stiffness": 0.5 * (D + D.T),
            "mass": rho * b * h,
            "inertia": _inertia_tensor(second_moment),
        }

    def mass(self):
        """``(m, J)``: ``m = ρbh``, ``I22 = ρhb³/12``, ``I33 = ρbh³/12`` in (F15)."""
        p = _rectangle_properties(self)
        return p["mass"], p["inertia"]


def rectangle(width, height, material, solid_torsion: str = "polar") -> RectangleSection:
    """Solid isotropic rectangle, ``width`` along E2 and ``height`` along E3 (see
    :class:`RectangleSection`)."""
    return RectangleSection(width, height, material, solid_torsion=solid_torsion)


# ------------------------------------------------------------------------------------------------
# Given matrices
# ------------------------------------------------------------------------------------------------


class MatrixSection(AbstractSection):
    """Section given by its numbers, about the mass centre (the pole).

    Args:
        stiffness: (9, 9) 𝔻, symmetric positive semi-definite, paper's strain order.
        mass: mass per unit length (>= 0).
        inertia: (3, 3) ``J`` of (F15) per unit length, symmetric positive semi-definite
            (default zeros).

    Fields: ``D_section`` (9,9), ``m`` (), ``J`` (3,3), all differentiable leaves.
    """

    D_section: jax.Array
    m: jax.Array
    J: jax.Array

    def __init__(self, stiffness, mass=0.0, inertia=None):
        where = "MatrixSection"
        D = jnp.asarray(stiffness, dtype=float)
        if D.shape != (9, 9):
            raise ValueError(f"{where}: stiffness must have shape (9, 9), got {D.shape}")
        J = jnp.zeros((3, 3)) if inertia is None else jnp.asarray(inertia, dtype=float)
        if J.shape != (3, 3):
            raise ValueError(f"{where}: inertia must have shape (3, 3), got {J.shape}")
        m = jnp.asarray(mass, dtype=float)
        if m.ndim != 0:
            raise ValueError(f"{where}: mass must be a scalar, got shape {m.shape}")
        for name, v in (("stiffness", concrete_value(D)), ("inertia", concrete_value(J))):
            if v is not None:
                if not np.all(np.isfinite(v)):
                    raise ValueError(f"{where}: {name} must be finite")
                _symmetric_psd(where, name, v)
        mv = concrete_value(m)
        if mv is not None and (not np.isfinite(mv) or mv < 0):
            raise ValueError(f"{where}: mass = {float(mv)!r} is invalid: need a finite value >= 0")
        self.D_section = D
        self.m = m
        self.J = J

    def stiffness(self) -> jax.Array:
        """The given 𝔻 (9,9)."""
        return self.D_section

    def mass(self):
        """The given ``(m, J)``."""
        return self.m, self.J

    def mass_centre(self) -> jax.Array:
        """(2,) zeros: the given numbers are about the mass centre."""
        return jnp.zeros(2, dtype=self.D_section.dtype)


def matrix(
    stiffness=None, classical: Mapping | None = None, mass=0.0, inertia=None
) -> MatrixSection:
    """A :class:`MatrixSection` from a 9x9 𝔻 or from classical stiffnesses.

    Args:
        stiffness: (9, 9) 𝔻 in the paper's strain order; or
        classical: ``{"EA", "GA2", "GA3", "GJ", "EI2", "EI3"}`` (all six, each >= 0) ->
            ``𝔻 = diag(EA, EI2, EI3, GA2, GA3, GJ, 0, 0, 0)``. ``EI2 = 𝔻_11`` is the bending
            stiffness about the **E2** axis (``∫E ξ3² dA``, the ``κ2`` entry) and ``EI3 = 𝔻_22``
            about E3. The ``χ`` rows are zero (no Wagner-type terms).
        mass: mass per unit length (>= 0).
        inertia: (3, 3) J of (F15) (default zeros).

    Exactly one of ``stiffness`` and ``classical`` must be given.
    """
    where = "matrix"
    if (stiffness is None) == (classical is None):
        raise ValueError(f"{where}: give exactly one of stiffness= (9x9) and classical= (dict)")
    if classical is not None:
        keys = set(classical)
        valid = set(CLASSICAL_KEYS)
        if keys != valid:
            raise ValueError(
                f"{where}: classical has keys {sorted(keys)}; need exactly {sorted(valid)}"
                + (f" (missing {sorted(valid - keys)})" if valid - keys else "")
                + (f" (unknown {sorted(keys - valid)})" if keys - valid else "")
            )
        vals = [jnp.asarray(classical[k], dtype=float) for k in CLASSICAL_KEYS]
        for k, v in zip(CLASSICAL_KEYS, vals):
            c = concrete_value(v)
            if c is not None and (c.ndim != 0 or not np.isfinite(c) or c < 0):
                raise ValueError(
                    f"{where}: classical['{k}'] = {classical[k]!r} is invalid: need a finite "
                    "scalar >= 0"
                )
        diag = jnp.zeros(9).at[np.array(list(CLASSICAL_KEYS.values()))].set(jnp.stack(vals))
        stiffness = jnp.diag(diag)
    return MatrixSection(stiffness, mass=mass, inertia=inertia)
