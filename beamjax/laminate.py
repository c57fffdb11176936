"""Classical lamination theory for one wall: Q-bar, A/B/D, A^H and the reduced 5x5 wall matrix C.

docs/formulation.md §1–2, equations (F2)–(F9); laminate mass moments from §3.2.
Equation labels (F#) and the paper's equation numbers [P#] refer to docs/formulation.md.

Conventions (used throughout this module):

* Every wall has a right-handed local frame (x, s, n): x is the beam axis, s the contour tangent and
  n = x × s the outward wall normal.
* The **ply angle** (degrees) is measured **from the beam axis x towards the contour tangent s**,
  i.e. it is positive about the outward normal +n. ``m = cos(angle)``, ``l = sin(angle)``. Any
  finite angle is allowed; angle and angle + 180 give identical matrices.
* **Plies are listed from n = -e/2 (inner face) to n = +e/2 (outer face)**: ply k occupies
  ``[n_{k-1}, n_k]`` with ``n_0 = -e/2``, ``n_K = +e/2`` and mid-plane ``nbar_k``.
* In-plane indices 1 = x, 2 = s, 6 = xs (matrices in order [1, 2, 6]); transverse shear indices
  4 = sn, 5 = xn (matrices ``[[44, 45], [45, 55]]``).
* Shell strains of the reduced wall law (F9): ``[eps_xx, gamma_xs, gamma_xn, kappa_xx, kappa_xs]``.

:class:`Laminate` is data (an :class:`equinox.Module` whose angles and thicknesses are
differentiable leaves); everything else is a pure function of it that works under ``jax.jit``,
``jax.vmap`` (e.g. ``jax.vmap(lambda a: abd(Laminate(mats, a, t)))`` over a batch of angle arrays)
and ``jax.grad`` with respect to angles, thicknesses and material constants. The public kernels are
``jax.jit``-compiled (one compilation per laminate structure: number of plies and material types;
option strings are static), so eager calls are cheap after the first.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._util import concrete_value
from .materials import AbstractMaterial

__all__ = [
    "HOOP_OPTIONS",
    "SHEAR_OPTIONS",
    "Laminate",
    "qbar",
    "qbar_shear",
    "ply_interfaces",
    "total_thickness",
    "abd",
    "transverse_shear",
    "reduced_wall_matrix",
    "mass_moments",
]

HOOP_OPTIONS = ("Nss", "Nss_Mss")  # valid ``hoop`` options of reduced_wall_matrix
SHEAR_OPTIONS = ("AH55", "Nsn")  # valid ``shear`` options of reduced_wall_matrix


def _check_material(k: int, mat) -> None:
    if not isinstance(mat, AbstractMaterial):
        raise ValueError(
            f"Laminate ply {k}: material must be an Isotropic or Lamina, got {type(mat).__name__}"
        )


class Laminate(eqx.Module):
    """A stack of K plies, listed from n = -e/2 (inner face) to n = +e/2 (outer face).

    Args:
        materials: tuple of K materials (:class:`~beamjax.materials.Lamina` or
            :class:`~beamjax.materials.Isotropic`), one per ply. A single material is used for
            every ply.
        angles: (K,) ply angles in degrees, from x towards s (positive about +n).
        thicknesses: (K,) ply thicknesses (> 0), e.g. m.

    Validation (when values are concrete; skipped for tracers): at least one ply, one material,
    angle and thickness per ply, finite angles, finite thicknesses > 0. Errors name the ply index.

    See also :meth:`from_angles` and :meth:`from_plies`.
    """

    materials: tuple
    angles: jax.Array
    thicknesses: jax.Array

    def __init__(self, materials, angles, thicknesses):
        angles = jnp.asarray(angles, dtype=float)
        thicknesses = jnp.asarray(thicknesses, dtype=float)
        if angles.ndim > 1:
            raise ValueError(f"Laminate.angles must be a 1-D array (K,), got shape {angles.shape}")
        if thicknesses.ndim > 1:
            raise ValueError(
                f"Laminate.thicknesses must be a 1-D array (K,), got shape {thicknesses.shape}"
            )
        angles = jnp.atleast_1d(angles)
        thicknesses = jnp.atleast_1d(thicknesses)
        if isinstance(materials, AbstractMaterial):
            materials = (materials,) * angles.shape[0]
        else:
            materials = tuple(materials)
        n_m, n_a, n_t = len(materials), angles.shape[0], thicknesses.shape[0]
        if min(n_m, n_a, n_t) == 0:
            raise ValueError(
                f"a laminate needs at least one ply (got {n_m} materials, {n_a} angles, "
                f"{n_t} thicknesses)"
            )
        if not n_m == n_a == n_t:
            raise ValueError(
                f"Laminate: the ply lists have different lengths: {n_m} materials, {n_a} angles, "
                f"{n_t} thicknesses; need one material, angle and thickness per ply"
            )
        for k, mat in enumerate(materials):
            _check_material(k, mat)
        a = concrete_value(angles)
        if a is not None:
            for k in np.flatnonzero(~np.isfinite(a)):
                raise ValueError(
                    f"Laminate ply {k}: angle = {a[k]!r} is invalid: need a finite angle in degrees"
                )
        t = concrete_value(thicknesses)
        if t is not None:
            for k in np.flatnonzero(~(np.isfinite(t) & (t > 0))):
                raise ValueError(
                    f"Laminate ply {k}: thickness = {float(t[k])!r} is invalid: need a finite "
                    "thickness > 0"
                )
        self.materials = materials
        self.angles = angles
        self.thicknesses = thicknesses

    @property
    def n_plies(self) -> int:
        """Number of plies K (static)."""
        return len(self.materials)

    @classmethod
    def from_angles(cls, material, angles, ply_thickness) -> "Laminate":
        """Laminate from a list of angles (deg).

        Args:
            material: one material for every ply, or a sequence of K materials.
            angles: (K,) ply angles in degrees, inner face first.
            ply_thickness: a scalar (every ply) or (K,) thicknesses, one per ply.
        """
        angles = jnp.atleast_1d(jnp.asarray(angles, dtype=float))
        k = angles.shape[0] if angles.ndim == 1 else 0
        t = jnp.asarray(ply_thickness, dtype=float)
        if t.ndim == 0 and angles.ndim == 1:
            t = jnp.broadcast_to(t, (k,))
        if isinstance(material, AbstractMaterial):
            material = (material,) * k
        return cls(material, angles, t)

    @classmethod
    def from_plies(cls, plies: Sequence) -> "Laminate":
        """Laminate from ``[(material, angle_deg, thickness), ...]``, inner face first."""
        plies = list(plies)
        for k, p in enumerate(plies):
            if len(p) != 3:
                raise ValueError(
                    f"Laminate ply {k}: expected (material, angle_deg, thickness), got {len(p)} "
                    "values"
                )
        if not plies:
            raise ValueError("a laminate needs at least one ply (got an empty ply list)")
        mats = tuple(p[0] for p in plies)
        angles = jnp.stack([jnp.asarray(p[1], dtype=float) for p in plies])
        t = jnp.stack([jnp.asarray(p[2], dtype=float) for p in plies])
        return cls(mats, angles, t)


# --------------------------------------------------------------------------------------------
# Ply stiffnesses
# --------------------------------------------------------------------------------------------


def _trig(lam: Laminate):
    rad = jnp.deg2rad(lam.angles)
    return jnp.cos(rad), jnp.sin(rad)


@jax.jit
def qbar(lam: Laminate) -> jax.Array:
    """Rotated plane-stress stiffness of every ply, (K, 3, 3) in order [1, 2, 6] = [x, s, xs].

    (F2) (Barbero's Q-bar, the tensor rotation ``T_sigma^-1 Q R T_sigma R^-1`` written out), with
    ``m = cos(angle)``, ``l = sin(angle)`` and the ply's (F1) ``Q11, Q22, Q12, Q66``::

        Qb11 = Q11 m^4 + 2 (Q12 + 2 Q66) m^2 l^2 + Q22 l^4
        Qb22 = Q11 l^4 + 2 (Q12 + 2 Q66) m^2 l^2 + Q22 m^4
        Qb12 = (Q11 + Q22 - 4 Q66) m^2 l^2 + Q12 (m^4 + l^4)
        Qb66 = (Q11 + Q22 - 2 Q12 - 2 Q66) m^2 l^2 + Q66 (m^4 + l^4)
        Qb16 = (Q11 - Q12 - 2 Q66) m^3 l + (Q12 - Q22 + 2 Q66) m l^3
        Qb26 = (Q11 - Q12 - 2 Q66) m l^3 + (Q12 - Q22 + 2 Q66) m^3 l
    """
    Q = jnp.stack([mat.Q() for mat in lam.materials])  # (K,3,3)
    q11, q22, q12, q66 = Q[:, 0, 0], Q[:, 1, 1], Q[:, 0, 1], Q[:, 2, 2]
    m, l = _trig(lam)
    m2, l2 = m * m, l * l
    m4, l4, m2l2 = m2 * m2, l2 * l2, m2 * l2
    m3l, ml3 = m2 * m * l, m * l * l2
    b11 = q11 * m4 + 2.0 * (q12 + 2.0 * q66) * m2l2 + q22 * l4
    b22 = q11 * l4 + 2.0 * (q12 + 2.0 * q66) * m2l2 + q22 * m4
    b12 = (q11 + q22 - 4.0 * q66) * m2l2 + q12 * (m4 + l4)
    b66 = (q11 + q22 - 2.0 * q12 - 2.0 * q66) * m2l2 + q66 * (m4 + l4)
    b16 = (q11 - q12 - 2.0 * q66) * m3l + (q12 - q22 + 2.0 * q66) * ml3
    b26 = (q11 - q12 - 2.0 * q66) * ml3 + (q12 - q22 + 2.0 * q66) * m3l
    rows = [
        jnp.stack([b11, b12, b16], axis=-1),
        jnp.stack([b12, b22, b26], axis=-1),
        jnp.stack([b16, b26, b66], axis=-1),
    ]
    return jnp.stack(rows, axis=-2)


@jax.jit
def qbar_shear(lam: Laminate) -> jax.Array:
    """Rotated transverse shear stiffness of every ply, (K, 2, 2) ``[[Qb44, Qb45], [Qb45, Qb55]]``.

    (F3): ``Qb44 = Q44 m^2 + Q55 l^2``, ``Qb55 = Q55 m^2 + Q44 l^2``, ``Qb45 = (Q55 - Q44) m l``,
    with 4 = sn, 5 = xn and the ply's ``Q44 = G23``, ``Q55 = G13``.
    """
    Qs = jnp.stack([mat.Q_shear() for mat in lam.materials])  # (K,2,2)
    q44, q55 = Qs[:, 0, 0], Qs[:, 1, 1]
    m, l = _trig(lam)
    b44 = q44 * m * m + q55 * l * l
    b55 = q55 * m * m + q44 * l * l
    b45 = (q55 - q44) * m * l
    return jnp.stack(
        [jnp.stack([b44, b45], axis=-1), jnp.stack([b45, b55], axis=-1)], axis=-2
    )


# --------------------------------------------------------------------------------------------
# Geometry of the stack
# --------------------------------------------------------------------------------------------


@jax.jit
def total_thickness(lam: Laminate) -> jax.Array:
    """Wall thickness ``e = sum_k t_k`` (scalar)."""
    return jnp.sum(lam.thicknesses)


@jax.jit
def ply_interfaces(lam: Laminate) -> jax.Array:
    """Ply interfaces ``n_k``, (K+1,), from ``n_0 = -e/2`` (inner face) to ``n_K = +e/2``."""
    c = jnp.concatenate([jnp.zeros((1,), lam.thicknesses.dtype), jnp.cumsum(lam.thicknesses)])
    return c - 0.5 * c[-1]


def _ply_mid(lam: Laminate):
    """(t_k, nbar_k), each (K,): thicknesses and ply mid-planes."""
    n = ply_interfaces(lam)
    return lam.thicknesses, 0.5 * (n[:-1] + n[1:])


# --------------------------------------------------------------------------------------------
# Laminate stiffnesses
# --------------------------------------------------------------------------------------------


@jax.jit
def abd(lam: Laminate):
    """Extension, coupling and bending stiffnesses ``(A, B, D)``, each (3, 3) in order [1, 2, 6].

    (F4): ``A = sum_k Qb_k (n_k - n_{k-1})``, ``B = 1/2 sum_k Qb_k (n_k^2 - n_{k-1}^2)``,
    ``D = 1/3 sum_k Qb_k (n_k^3 - n_{k-1}^3)``, evaluated in the exact, better-conditioned form
    ``B = sum Qb t nbar``, ``D = sum Qb (t nbar^2 + t^3/12)``.
    Units: A [force/length], B [force], D [force x length].
    """
    Qb = qbar(lam)
    t, nb = _ply_mid(lam)
    A = jnp.einsum("k,kij->ij", t, Qb)
    B = jnp.einsum("k,kij->ij", t * nb, Qb)
    D = jnp.einsum("k,kij->ij", t * nb * nb + t**3 / 12.0, Qb)
    return A, B, D


def _check_shear_correction(shear_correction) -> None:
    if shear_correction is None:
        return
    try:
        kc = concrete_value(shear_correction)
    except (TypeError, ValueError):
        kc = np.array([np.nan])
    if kc is not None and (kc.ndim != 0 or not np.isfinite(kc) or kc <= 0):
        raise ValueError(
            f"shear_correction = {shear_correction!r} is invalid: need None (parabolic "
            "profile, F5) or a finite float > 0"
        )


@jax.jit
def _transverse_shear(lam: Laminate, shear_correction) -> jax.Array:
    Qs = qbar_shear(lam)
    t, nb = _ply_mid(lam)
    if shear_correction is None:
        e = total_thickness(lam)
        w = 1.25 * (t - 4.0 / e**2 * (t * nb * nb + t**3 / 12.0))
    else:
        w = jnp.asarray(shear_correction, dtype=float) * t
    return jnp.einsum("k,kij->ij", w, Qs)


def transverse_shear(lam: Laminate, shear_correction=None) -> jax.Array:
    """Transverse shear stiffness ``A^H``, (2, 2) ``[[A44, A45], [A45, A55]]`` (4 = sn, 5 = xn).

    Default, (F5): the parabolic shear profile ``5/4 (1 - 4 n^2/e^2)``,
    ``A^H_ij = 5/4 sum_k Qb_ij [t_k - 4/e^2 (t_k nbar_k^2 + t_k^3/12)]`` (one homogeneous layer:
    ``5/6 G e``).

    With a float ``shear_correction = k`` (> 0): ``A^H = k sum_k Qb_k t_k``.
    """
    _check_shear_correction(shear_correction)
    return _transverse_shear(lam, shear_correction)


def reduced_wall_matrix(
    lam: Laminate, hoop: str = "Nss", shear: str = "AH55", shear_correction=None
) -> jax.Array:
    """Reduced wall stiffness ``C``, (5, 5), for ``[eps_xx, gamma_xs, gamma_xn, kappa_xx, kappa_xs]``.

    (F9): ``N_s = [N_xx, N_xs, N_xn, M_xx, M_xs] = C eps_s``. Built as the Schur complement
    ``F_kk - F_kr F_rr^-1 F_rk`` (F7)–(F8) of the 6x6 ABD matrix on
    ``[eps_xx, eps_ss, gamma_xs, kappa_xx, kappa_ss, kappa_xs]``, with
    ``k = {eps_xx, gamma_xs, kappa_xx, kappa_xs}``:

    * ``hoop="Nss"`` (default): ``N_ss = 0`` and ``kappa_ss = 0`` (rigid section), ``r = {eps_ss}``;
      ``Abar_ij = A_ij - A_i2 A_2j / A22`` etc. Note ``Bbar16 = B16 - A12 B26/A22`` (entry C[0,4])
      differs from ``Bbar61 = B16 - A26 B12/A22`` (entry C[1,3]) in general.
    * ``hoop="Nss_Mss"``: ``N_ss = M_ss = 0``, ``r = {eps_ss, kappa_ss}``.

    The transverse shear entry ``C[2,2]`` is ``A^H55`` (``shear="AH55"``, default) or
    ``A^H55 - A^H45^2 / A^H44`` (``shear="Nsn"``, N_sn = 0); ``A^H`` from
    :func:`transverse_shear` with ``shear_correction``. ``C`` is symmetric.
    """
    if hoop not in HOOP_OPTIONS:
        raise ValueError(
            f"reduced_wall_matrix: hoop = {hoop!r} is invalid; valid options: "
            + ", ".join(repr(o) for o in HOOP_OPTIONS)
        )
    if shear not in SHEAR_OPTIONS:
        raise ValueError(
            f"reduced_wall_matrix: shear = {shear!r} is invalid; valid options: "
            + ", ".join(repr(o) for o in SHEAR_OPTIONS)
        )
    _check_shear_correction(shear_correction)
    return _reduced_wall_matrix(lam, hoop, shear, shear_correction)


@functools.partial(jax.jit, static_argnames=("hoop", "shear"))
def _reduced_wall_matrix(lam: Laminate, hoop: str, shear: str, shear_correction) -> jax.Array:
    A, B, D = abd(lam)
    F = jnp.block([[A, B], [B, D]])  # [exx, ess, gxs, kxx, kss, kxs]
    keep = np.array([0, 2, 3, 5])
    red = np.array([1]) if hoop == "Nss" else np.array([1, 4])
    Fkk = F[np.ix_(keep, keep)]
    Fkr = F[np.ix_(keep, red)]
    Frr = F[np.ix_(red, red)]
    Cb = Fkk - Fkr @ jnp.linalg.solve(Frr, Fkr.T)
    Cb = 0.5 * (Cb + Cb.T)
    AH = _transverse_shear(lam, shear_correction)
    if shear == "AH55":
        h55 = AH[1, 1]
    else:
        h55 = AH[1, 1] - AH[0, 1] ** 2 / AH[0, 0]
    idx = np.array([0, 1, 3, 4])
    C = jnp.zeros((5, 5), dtype=Cb.dtype)
    C = C.at[np.ix_(idx, idx)].set(Cb)
    return C.at[2, 2].set(h55)


@jax.jit
def mass_moments(lam: Laminate):
    """Laminate mass moments ``(mu0, mu1, mu2)`` (scalars), docs/formulation.md §3.2.

    ``mu0 = sum rho_k t_k`` [mass/area], ``mu1 = 1/2 sum rho_k (n_k^2 - n_{k-1}^2)``,
    ``mu2 = 1/3 sum rho_k (n_k^3 - n_{k-1}^3)`` (about the mid-surface n = 0), evaluated as
    ``sum rho t nbar`` and ``sum rho (t nbar^2 + t^3/12)``.
    """
    rho = jnp.stack([mat.density for mat in lam.materials])
    t, nb = _ply_mid(lam)
    mu0 = jnp.sum(rho * t)
    mu1 = jnp.sum(rho * t * nb)
    mu2 = jnp.sum(rho * (t * nb * nb + t**3 / 12.0))
    return mu0, mu1, mu2
