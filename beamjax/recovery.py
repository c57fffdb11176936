"""Ply-level recovery: wall strains, ply strains and stresses, failure indices (docs/formulation.md §12).

From the beam's generalized strains ε (9,) at a point of the axis (an element's integration point),
through the wall strain map of the section's theory, to every ply of every wall:

1. **Wall strains** at recovery points of each wall (its start, midpoint and end), in the
   section's own theory: ``"paper"`` and ``"warping"``: ``[ε_xx, γ_xs, γ_xn, κ_xx, κ_xs] = 𝒯 ε``
   (F12)/(F14); ``"flow"``: ``o = (ε_xx, κ_xx, κ_xs) = Ψ ε`` and the shear flow
   ``N_xs = q + Ā66 t·μ`` of (F14c)-(F14d), ``γ_xs = (N_xs − c·o)/Ā66``, ``γ_xn = 0`` (the theory
   sets ``N_xn = 0``).
2. **The hoop strains** that the wall reduction (F7)-(F8) eliminated: ``N_ss = 0`` (and ``κ_ss = 0``)
   for ``hoop = "Nss"``, ``N_ss = M_ss = 0`` for ``"Nss_Mss"``: ``x_r = −F_rr⁻¹ F_rk x_k`` on the
   laminate's ABD matrix F, so that the wall carries the membrane/bending state
   ``[ε_xx, ε_ss, γ_xs, κ_xx, κ_ss, κ_xs]``.
3. **Ply strains and stresses** at the inner face, mid-plane and outer face of each ply:
   ``[ε_x, ε_s, γ_xs](n) = e⁰ + n κ``, rotated into the ply axes (1 along the fibre, at the ply
   angle from x toward s) and ``σ = Q ε`` with the ply's plane-stress Q (F1). Transverse shear
   (``"paper"``/``"warping"`` only): ``[τ_sn, τ_xn](n) = Q̄_s [γ_sn, γ_xn] f(n)``, f the shear profile
   of (F5) (``5/4 (1 − 4n²/e²)``, or the constant ``shear_correction``), rotated to ``τ13, τ23``.
4. **Failure indices** of every ply point from its in-plane ply stresses and the ply material's
   :class:`~beamjax.materials.Strength` ``(Xt, Xc, Yt, Yc, S)``: maximum stress, Tsai–Hill and
   Tsai–Wu (plane stress; the transverse shears are reported, not used), each 1 at first-ply
   failure, and the **strength ratio** R: the factor by which the stresses may be scaled before the
   criterion reaches 1.

Every function is pure JAX: jit, vmap and grad (in ply angles, thicknesses, material constants,
contour points and the strains) apply. Walls with different ply counts are padded to the largest
count; ``ply_mask`` marks the real plies (padded entries are zero and never the maximum).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .element import element_strains
from .laminate import Laminate, abd, ply_interfaces, qbar_shear, total_thickness
from .sections import (ThinWalledSection, cell_signs, contour_points, contour_quadrature, flow_terms,
                       flow_wall_matrix, strain_map, torsion_column)

__all__ = ["PlyRecovery", "FAILURE_CRITERIA", "recover", "failure_index", "strength_ratio",
           "section_failure", "element_strains_of", "RECOVERY_POINTS"]

#: positions of the recovery points along each wall, as fractions of its length.
RECOVERY_POINTS = (0.0, 0.5, 1.0)
#: the failure criteria, in the order of the results' ``criterion`` axis.
FAILURE_CRITERIA = ("max_stress", "tsai_hill", "tsai_wu")
#: the Tsai–Wu interaction coefficient F12 = TSAI_WU_F12 · sqrt(F11 F22) (Tsai and Hahn's −1/2).
TSAI_WU_F12 = -0.5


class PlyRecovery(eqx.Module):
    """The ply-level state of one section under one strain state.

    Shapes: W walls, P = 3 recovery points per wall (``RECOVERY_POINTS``), K plies (the most of any
    wall), 3 faces per ply (inner, mid-plane, outer).

    Attributes:
        points: (W, P, 2) recovery points ``(ξ2, ξ3)`` in the section's input coordinates.
        wall_strains: (W, P, 6) ``[ε_xx, ε_ss, γ_xs, κ_xx, κ_ss, κ_xs]`` (mid-surface strains,
            1/length for curvatures).
        transverse_strain: (W, P, 2) ``[γ_sn, γ_xn]`` (zero for the flow theory).
        n: (W, K, 3) through-thickness position of each face (−e/2 inner face … +e/2 outer face).
        strain: (W, P, K, 3, 3) ply-axes strains ``[ε11, ε22, γ12]``.
        stress: (W, P, K, 3, 3) ply-axes stresses ``[σ11, σ22, τ12]`` (force/area).
        transverse_stress: (W, P, K, 3, 2) ``[τ13, τ23]``.
        strength: (W, K, 5) ply strengths ``[Xt, Xc, Yt, Yc, S]`` (NaN where a ply's material has
            none; 1 for padded plies).
        ply_mask: (W, K) bool, the real plies.
    """

    points: jax.Array
    wall_strains: jax.Array
    transverse_strain: jax.Array
    n: jax.Array
    strain: jax.Array
    stress: jax.Array
    transverse_stress: jax.Array
    strength: jax.Array
    ply_mask: jax.Array


def _wall_frames(section: ThinWalledSection):
    """The contour relative to the mass centre (the pole of 𝔻; `contour_quadrature`), the recovery
    points and their tangents (W, P, 2) and the mass centre."""
    c = section.mass_centre()
    start, end = section.start - c, section.end - c
    xi, t, _ = contour_points(start, end, section.sweep, jnp.asarray(RECOVERY_POINTS, start.dtype))
    return contour_quadrature(start, end, section.sweep, section.curved), t, xi, c


def _membrane_state(section: ThinWalledSection, eps):
    """(W, P, 4) kept wall strains ``[ε_xx, γ_xs, κ_xx, κ_xs]`` and (W, P) ``γ_xn``."""
    geo, t, xi, _ = _wall_frames(section)
    C = section.wall_matrices()
    col = torsion_column(xi, t, C, geo, section.cells, section.torsion)
    e5 = strain_map(xi, t, col) @ eps  # (W,P,5)
    if section.torsion != "flow":  # [ε_xx, γ_xs, γ_xn, κ_xx, κ_xs] = 𝒯 ε
        return e5[..., jnp.array([0, 1, 3, 4])], e5[..., 2]
    o = e5[..., jnp.array([0, 3, 4])]  # rows 0, 3, 4 are o = Ψ ε
    _, c, a66 = flow_wall_matrix(C)
    flow = flow_terms(geo, C, section.cells)
    q = 0.0  # the cells' shear flows on each wall
    if section.cells:
        S = cell_signs(section.cells, section.n_walls)
        q = (S.T @ jnp.linalg.solve(flow["phi"], flow["a"] @ eps))[:, None]
    mu = flow["M_inv"] @ (flow["G"] @ eps)
    n_xs = q + a66[:, None] * (t @ mu)  # (W, P): constant along each straight wall
    g_xs = (n_xs - jnp.einsum("wa,wpa->wp", c, o)) / a66[:, None]
    kept = jnp.stack([o[..., 0], g_xs, o[..., 1], o[..., 2]], axis=-1)
    return kept, jnp.zeros_like(g_xs)


def _full_wall_state(lam: Laminate, kept, hoop: str):
    """(P, 6) ``[ε_xx, ε_ss, γ_xs, κ_xx, κ_ss, κ_xs]`` from the kept strains (P, 4) of one wall:
    the eliminated hoop strains from ``N_ss = 0`` (and ``M_ss = 0``), (F7)-(F8)."""
    A, B, D = abd(lam)
    F = jnp.block([[A, B], [B, D]])
    keep = np.array([0, 2, 3, 5])
    red = np.array([1]) if hoop == "Nss" else np.array([1, 4])
    x_r = -jnp.linalg.solve(F[np.ix_(red, red)], F[np.ix_(red, keep)] @ kept.T).T  # (P, r)
    full = jnp.zeros(kept.shape[:-1] + (6,), kept.dtype).at[..., keep].set(kept)
    return full.at[..., red].set(x_r)


def _rotation(angles_deg):
    """Per ply (K, 3, 3) strain rotation to ply axes: ``[ε11, ε22, γ12] = R [ε_x, ε_s, γ_xs]``."""
    rad = jnp.deg2rad(angles_deg)
    m, l = jnp.cos(rad), jnp.sin(rad)
    return jnp.stack([
        jnp.stack([m * m, l * l, m * l], -1),
        jnp.stack([l * l, m * m, -m * l], -1),
        jnp.stack([-2 * m * l, 2 * m * l, m * m - l * l], -1),
    ], -2)


def _shear_profile(lam: Laminate, n, shear_correction):
    """Transverse shear profile f(n) of (F5): ``5/4 (1 − 4 n²/e²)`` or the constant correction."""
    if shear_correction is None:
        e = total_thickness(lam)
        return 1.25 * (1.0 - 4.0 * n * n / (e * e))
    return jnp.full_like(n, shear_correction)


def _wall_plies(lam: Laminate, full, g_xn, shear: str, shear_correction):
    """Ply-axes strains, stresses (P, K, 3, 3), transverse stresses (P, K, 3, 2), face positions
    (K, 3) and transverse strains ``[γ_sn, γ_xn]`` (P, 2) of one wall."""
    nk = ply_interfaces(lam)
    n = jnp.stack([nk[:-1], 0.5 * (nk[:-1] + nk[1:]), nk[1:]], axis=-1)  # (K, 3)
    e0, kap = full[..., :3], full[..., 3:]  # (P, 3)
    lam_strain = e0[:, None, None, :] + n[None, :, :, None] * kap[:, None, None, :]  # (P,K,3,3)
    R = _rotation(lam.angles)  # (K,3,3)
    strain = jnp.einsum("kab,pkfb->pkfa", R, lam_strain)
    Q = jnp.stack([mat.Q() for mat in lam.materials])  # (K,3,3)
    stress = jnp.einsum("kab,pkfb->pkfa", Q, strain)
    # transverse shear [γ_sn, γ_xn] -> [τ_sn, τ_xn] -> ply axes [τ13, τ23]
    Qs = qbar_shear(lam)  # (K,2,2), order (sn, xn)
    if shear == "AH55":
        g_sn = jnp.zeros_like(g_xn)
    else:  # N_sn = 0 with the wall's (unweighted) transverse shear stiffness
        AH = jnp.einsum("kij,k->ij", Qs, lam.thicknesses)
        g_sn = -AH[0, 1] / AH[0, 0] * g_xn
    gam = jnp.stack([g_sn, g_xn], axis=-1)  # (P,2)
    f = _shear_profile(lam, n, shear_correction)  # (K,3)
    tau = jnp.einsum("kab,pb,kf->pkfa", Qs, gam, f)  # (P,K,3,2) [τ_sn, τ_xn]
    rad = jnp.deg2rad(lam.angles)
    m, l = jnp.cos(rad)[None, :, None], jnp.sin(rad)[None, :, None]
    t13 = m * tau[..., 1] + l * tau[..., 0]
    t23 = -l * tau[..., 1] + m * tau[..., 0]
    return strain, stress, jnp.stack([t13, t23], axis=-1), n, gam


def _ply_strengths(lam: Laminate):
    """(K, 5) ``[Xt, Xc, Yt, Yc, S]`` per ply, NaN where the ply's material has no strength."""
    rows = []
    for mat in lam.materials:
        s = getattr(mat, "strength", None)
        rows.append(jnp.full((5,), jnp.nan, lam.angles.dtype) if s is None else s.as_array())
    return jnp.stack(rows)


def _pad(x, K, axis, value=0.0):
    pad = [(0, 0)] * x.ndim
    pad[axis] = (0, K - x.shape[axis])
    return jnp.pad(x, pad, constant_values=value)


@eqx.filter_jit
def recover(section: ThinWalledSection, eps) -> PlyRecovery:
    """The ply-level state of ``section`` under the generalized strains ``eps`` (9,).

    Args:
        section: a thin-walled section.
        eps: (9,) ``[ε, κ2, κ3, γ2, γ3, κ1, χ2, χ3, χ23]`` at one point of the axis.

    Returns:
        :class:`PlyRecovery` (shapes there).
    """
    if not isinstance(section, ThinWalledSection):
        raise ValueError(f"recover: ply recovery needs a thin-walled section (laminated walls); got "
                         f"{type(section).__name__}")
    eps = jnp.asarray(eps, dtype=section.start.dtype)
    if eps.shape != (9,):
        raise ValueError(f"recover: eps must have shape (9,), got {eps.shape}")
    kept, g_xn = _membrane_state(section, eps)
    K = max(lam.n_plies for lam in section.laminates)
    walls = []
    for w, lam in enumerate(section.laminates):
        full = _full_wall_state(lam, kept[w], section.hoop)
        strain, stress, trans, n, gam = _wall_plies(lam, full, g_xn[w], section.shear,
                                                    section.shear_correction)
        strength = _ply_strengths(lam)
        walls.append((full, gam, _pad(n, K, 0), _pad(strain, K, 1), _pad(stress, K, 1), _pad(trans, K, 1),
                      _pad(strength, K, 0, 1.0), jnp.arange(K) < lam.n_plies))
    full, gam, n, strain, stress, trans, strength, mask = (jnp.stack(parts) for parts in zip(*walls))
    _, _, xi, c = _wall_frames(section)
    return PlyRecovery(points=xi + c, wall_strains=full, transverse_strain=gam, n=n, strain=strain,
                       stress=stress, transverse_stress=trans, strength=strength, ply_mask=mask)


def failure_index(stress, strength, criterion: str):
    """Failure index of ply stresses: 1 at first-ply failure, below 1 safe.

    Args:
        stress: (..., 3) ply-axes ``[σ11, σ22, τ12]``.
        strength: (..., 5) ``[Xt, Xc, Yt, Yc, S]`` (compressive strengths as positive magnitudes),
            broadcast against ``stress[..., 0]``.
        criterion: ``"max_stress"``: ``max(σ11/X, σ22/Y, |τ12|/S)`` with X = Xt or Xc, Y = Yt or
            Yc by the sign of the stress; ``"tsai_hill"``: ``σ11²/X² − σ11σ22/X² + σ22²/Y² +
            τ12²/S²``; ``"tsai_wu"``: ``F1σ11 + F2σ22 + F11σ11² + F22σ22² + F66τ12² + 2F12σ11σ22``
            with ``F1 = 1/Xt − 1/Xc``, ``F11 = 1/(Xt Xc)`` (likewise 2), ``F66 = 1/S²`` and
            ``F12 = TSAI_WU_F12 · sqrt(F11 F22)``.

    Returns:
        (...) the index (dimensionless).
    """
    s1, s2, t = stress[..., 0], stress[..., 1], stress[..., 2]
    Xt, Xc, Yt, Yc, S = (strength[..., i] for i in range(5))
    if criterion == "max_stress":
        return jnp.maximum(jnp.maximum(jnp.where(s1 >= 0, s1 / Xt, -s1 / Xc),
                                       jnp.where(s2 >= 0, s2 / Yt, -s2 / Yc)), jnp.abs(t) / S)
    if criterion == "tsai_hill":
        X = jnp.where(s1 >= 0, Xt, Xc)
        Y = jnp.where(s2 >= 0, Yt, Yc)
        return (s1 / X) ** 2 - s1 * s2 / X**2 + (s2 / Y) ** 2 + (t / S) ** 2
    if criterion == "tsai_wu":
        lin, quad = _tsai_wu_parts(stress, strength)
        return lin + quad
    raise ValueError(f"criterion = {criterion!r}; valid: {', '.join(FAILURE_CRITERIA)}")


def _tsai_wu_parts(stress, strength):
    """(linear, quadratic) parts of the Tsai–Wu polynomial."""
    s1, s2, t = stress[..., 0], stress[..., 1], stress[..., 2]
    Xt, Xc, Yt, Yc, S = (strength[..., i] for i in range(5))
    F1, F2 = 1 / Xt - 1 / Xc, 1 / Yt - 1 / Yc
    F11, F22, F66 = 1 / (Xt * Xc), 1 / (Yt * Yc), 1 / S**2
    F12 = TSAI_WU_F12 * jnp.sqrt(F11 * F22)
    return F1 * s1 + F2 * s2, F11 * s1**2 + F22 * s2**2 + F66 * t**2 + 2 * F12 * s1 * s2


def strength_ratio(stress, strength, criterion: str):
    """Strength ratio R: the criterion reaches 1 at the stresses ``R · stress`` (load factor to
    first-ply failure of a linear response). Max stress: ``1/index``; Tsai–Hill: ``1/sqrt(index)``;
    Tsai–Wu: the positive root of ``a R² + b R = 1`` (a, b its quadratic and linear parts).
    ``inf`` where the stresses vanish (or never reach the envelope)."""
    if criterion == "tsai_wu":
        b, a = _tsai_wu_parts(stress, strength)
        disc = jnp.sqrt(b * b + 4 * a)
        # the positive root written without cancellation: 2 / (b + sqrt(b² + 4a))
        den = b + disc
        return jnp.where(den > 0, 2.0 / jnp.where(den > 0, den, 1.0), jnp.inf)
    fi = failure_index(stress, strength, criterion)
    fi = jnp.sqrt(fi) if criterion == "tsai_hill" else fi
    return jnp.where(fi > 0, 1.0 / jnp.where(fi > 0, fi, 1.0), jnp.inf)


def section_failure(rec: PlyRecovery, criterion: str):
    """The largest failure index over a section's walls, points, plies and faces, and where.

    Returns:
        ``(index, wall, ply)``: scalars (index dimensionless; wall and ply int indices). A ply
        without a strength raises: its material needs ``strength`` for this criterion.
    """
    fi = failure_index(rec.stress, rec.strength[:, None, :, None, :], criterion)  # (W,P,K,3)
    fi = jnp.where(rec.ply_mask[:, None, :, None], fi, -jnp.inf)
    fi = eqx.error_if(fi, jnp.any(jnp.isnan(fi)),
                      "failure: a ply of this section has no strength; give strength = {Xt, Xc, Yt, Yc, S} "
                      "to its material")
    W, P, K, F = fi.shape
    flat = jnp.argmax(fi.reshape(-1))
    wall, rest = jnp.divmod(flat, P * K * F)
    ply = (rest // F) % K
    return fi.reshape(-1)[flat], wall, ply


def element_strains_of(model, q):
    """(n_el, 9) generalized strains at every element's centre (its one-point integration point)
    of the state ``q`` (n, 6) of ``model`` (F21)."""
    conn = model.connectivity.array
    X_e, E_e = model.X[conn], model.triads[conn]
    q_e = q[conn].reshape(conn.shape[0], 12)
    return jax.vmap(element_strains)(X_e, E_e, q_e)



def beam_failure(section: ThinWalledSection, X, triads, x, rotation, criteria) -> dict:
    """The worst ply of every element of one beam over stored steps.

    Args:
        section: the beam's thin-walled section (its plies' materials with a strength).
        X: (n, 3) reference node positions; triads: (n, 3, 3) reference triads of the beam.
        x: (T, n, 3) node positions; rotation: (T, n, 3) total rotation vectors, of T states.
        criteria: names of :data:`FAILURE_CRITERIA`.

    Returns:
        criterion -> ``(index, wall, ply)``, each (T, n − 1): the largest failure index over the
        section at each element's centre, and the wall and ply where it is.
    """
    for c in criteria:
        if c not in FAILURE_CRITERIA:
            raise ValueError(f"criteria: {c!r} is not a criterion; valid: {', '.join(FAILURE_CRITERIA)}")
    q = jnp.concatenate([x - X[None], rotation], axis=-1)  # (T, n, 6)
    X_e = jnp.stack([X[:-1], X[1:]], axis=1)
    E_e = jnp.stack([triads[:-1], triads[1:]], axis=1)

    def element(xe, ee, qe):
        rec = recover(section, element_strains(xe, ee, qe))
        return tuple(section_failure(rec, c) for c in criteria)

    def state(qs):
        q_e = jnp.concatenate([qs[:-1], qs[1:]], axis=-1)  # (n - 1, 12)
        return jax.vmap(element)(X_e, E_e, q_e)

    out = jax.vmap(state)(q)
    return dict(zip(criteria, out))
