"""Tests of beamjax.laminate: (F2)-(F9), the numbers of docs/formulation.md §9, transforms, errors."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import shared

from beamjax.laminate import (
    Laminate,
    abd,
    mass_moments,
    ply_interfaces,
    qbar,
    qbar_shear,
    reduced_wall_matrix,
    total_thickness,
    transverse_shear,
)
from beamjax.materials import Isotropic, Lamina

# docs/formulation.md §9: candidate A and set B.
MAT_A = Lamina(**shared.EGLASS)
MAT_B = Lamina(E1=38.6e9, E2=8.27e9, G12=4.14e9, nu12=0.26, density=1800.0, G13=4.14e9, G23=3.0e9)
RTOL = 2e-5  # appendix numbers are printed to 6 significant digits


def close(actual, expected, rtol=RTOL):
    np.testing.assert_allclose(float(actual), expected, rtol=rtol)


def unsymmetric():
    """An unsymmetric, anisotropic, mixed-material laminate [30, -60, 0], unequal plies."""
    iso = Isotropic(70e9, 0.33, 2700.0)
    return Laminate((MAT_A, MAT_B, iso), jnp.array([30.0, -60.0, 0.0]), jnp.array([0.02, 0.03, 0.015]))


# ---------------------------------------------------------------------------------------------
# Appendix numbers
# ---------------------------------------------------------------------------------------------


def test_candidate_A_example_laminate():
    lam = Laminate.from_angles(MAT_A, [45, -45, -45, 45], 0.025)
    A, B, D = abd(lam)
    close(A[0, 0], 2.95580e9)
    close(A[1, 1], 2.95580e9)
    close(A[0, 1], 1.16380e9)
    close(A[2, 2], 1.60201e9)
    scaleA = float(A[0, 0])
    assert abs(float(A[0, 2])) < 1e-14 * scaleA and abs(float(A[1, 2])) < 1e-14 * scaleA
    assert float(jnp.max(jnp.abs(B))) < 1e-14 * scaleA * 0.1
    close(D[0, 0], 2.46316e6)
    close(D[1, 1], 2.46316e6)
    close(D[0, 1], 9.69829e5)
    close(D[0, 2], 5.72077e5)
    close(D[1, 2], 5.72077e5)
    close(D[2, 2], 1.33501e6)
    AH = transverse_shear(lam)
    close(AH[0, 0], 5.17083e8)
    close(AH[1, 1], 5.17083e8)
    close(AH[0, 1], -8.60938e7)  # inner -45 plies weigh more in (F5): negative
    close(AH[1, 0], -8.60938e7)
    C = reduced_wall_matrix(lam)
    close(C[0, 0], 2.49757e9)
    close(C[2, 2], 5.17083e8)
    close(C[3, 3], 2.46316e6)  # B = 0, so Dbar = D
    close(C[3, 4], 5.72077e5)
    close(C[4, 4], 1.33501e6)
    # mass: 4 walls of length 1 give m = 787.56 kg/m (appendix)
    mu0, mu1, mu2 = mass_moments(lam)
    close(4 * mu0, 787.56)
    assert abs(float(mu1)) < 1e-12
    close(mu2, 1968.9 * 0.1**3 / 12, rtol=1e-13)


def test_set_B_30_wall_and_sign_flip():
    lam = Laminate.from_angles(MAT_B, [30] * 4, 0.025)
    C = reduced_wall_matrix(lam)
    close(C[0, 0], 2.18366e9)
    close(C[0, 1], 7.10103e8)
    close(C[1, 1], 7.84600e8)
    close(C[3, 3], 2.20660e6)
    close(C[3, 4], 7.95541e5)
    close(C[4, 4], 7.61175e5)
    # the flow-theory axial stiffness of the appendix, Ahat11 = Abar11 - Abar16^2/Abar66 (F14b)
    close(C[0, 0] - C[0, 1] ** 2 / C[1, 1], 1.54098e9)
    Cm = reduced_wall_matrix(Laminate.from_angles(MAT_B, [-30] * 4, 0.025))
    flip = np.ones((5, 5))
    flip[0, 1] = flip[1, 0] = flip[3, 4] = flip[4, 3] = -1
    np.testing.assert_allclose(np.asarray(Cm), np.asarray(C) * flip, rtol=1e-13, atol=1e-6)
    close(Cm[0, 1], -7.10103e8)
    close(Cm[3, 4], -7.95541e5)


def test_isotropic_wall():
    E, nu, e = 1.0, 0.3, 0.1
    G = E / (2 * (1 + nu))
    lam = Laminate.from_angles(Isotropic(E, nu, 1.0), [0.0], e)
    C = np.asarray(reduced_wall_matrix(lam))
    np.testing.assert_allclose(C[0, 0], E * e, rtol=1e-14)  # not E e/(1-nu^2)
    np.testing.assert_allclose(C[1, 1], G * e, rtol=1e-14)
    np.testing.assert_allclose(C[2, 2], 5 / 6 * G * e, rtol=1e-14)
    np.testing.assert_allclose(C[3, 3], E * e**3 / (12 * (1 - nu**2)), rtol=1e-14)
    np.testing.assert_allclose(C[4, 4], G * e**3 / 12, rtol=1e-14)
    off = C - np.diag(np.diag(C))
    assert np.max(np.abs(off)) < 1e-18
    C2 = np.asarray(reduced_wall_matrix(lam, hoop="Nss_Mss"))
    np.testing.assert_allclose(C2[3, 3], E * e**3 / 12, rtol=1e-14)
    np.testing.assert_allclose(C2[0, 0], E * e, rtol=1e-14)
    # the same wall split into plies at arbitrary angles is still isotropic
    lam4 = Laminate.from_angles(Isotropic(E, nu, 1.0), [10.0, -70.0, 33.0, 90.0], [0.01, 0.04, 0.03, 0.02])
    np.testing.assert_allclose(np.asarray(reduced_wall_matrix(lam4)), C, rtol=1e-12, atol=1e-17)


# ---------------------------------------------------------------------------------------------
# Q-bar: (F2)/(F3) against an independent tensor rotation; symmetries of the angle
# ---------------------------------------------------------------------------------------------


def qbar_tensor_rotation(Q, deg):
    """Qbar = T_sigma^-1 Q R T_sigma R^-1 with R = diag(1, 1, 2) (engineering shear strain)."""
    m, l = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    T = np.array([[m * m, l * l, 2 * m * l], [l * l, m * m, -2 * m * l], [-m * l, m * l, m * m - l * l]])
    R = np.diag([1.0, 1.0, 2.0])
    return np.linalg.inv(T) @ Q @ R @ T @ np.linalg.inv(R)


def qbar_shear_rotation(Qs, deg):
    """[gamma_23, gamma_13] = Rt [gamma_sn, gamma_xn]: fibre axis 1 at angle deg from x towards s."""
    m, l = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    Rt = np.array([[m, -l], [l, m]])
    return Rt.T @ Qs @ Rt


def test_qbar_F2_matches_tensor_rotation():
    rng = np.random.default_rng(0)
    angles = np.concatenate([[0, 15, 30, 45, 60, 90, -45, -30, 135, 200, -270], rng.uniform(-400, 400, 9)])
    for mat in (MAT_A, MAT_B):
        lam = Laminate.from_angles(mat, angles, 0.01)
        Qb = np.asarray(qbar(lam))
        Qsb = np.asarray(qbar_shear(lam))
        Q, Qs = np.asarray(mat.Q()), np.asarray(mat.Q_shear())
        for k, a in enumerate(angles):
            np.testing.assert_allclose(Qb[k], qbar_tensor_rotation(Q, a), rtol=1e-12, atol=1e-12 * Q[0, 0])
            np.testing.assert_allclose(Qsb[k], qbar_shear_rotation(Qs, a), rtol=1e-12, atol=1e-12 * Qs[1, 1])
            np.testing.assert_array_equal(Qb[k], Qb[k].T)


def test_qbar_positive_45_has_positive_Qb16():
    """Sign convention: the angle runs from x towards s, so a +45 ply couples N_xx with +gamma_xs."""
    Qb = np.asarray(qbar(Laminate.from_angles(MAT_A, [45.0], 0.01)))[0]
    Q = np.asarray(MAT_A.Q())
    np.testing.assert_allclose(Qb[0, 2], (Q[0, 0] - Q[1, 1]) / 4, rtol=1e-12)


def test_qbar_zero_and_ninety():
    lam = Laminate.from_angles(MAT_A, [0.0, 90.0, -90.0], 0.01)
    Qb, Qsb = np.asarray(qbar(lam)), np.asarray(qbar_shear(lam))
    Q, Qs = np.asarray(MAT_A.Q()), np.asarray(MAT_A.Q_shear())
    np.testing.assert_array_equal(Qb[0], Q)
    np.testing.assert_array_equal(Qsb[0], Qs)
    swap = np.array([[Q[1, 1], Q[0, 1], 0], [Q[0, 1], Q[0, 0], 0], [0, 0, Q[2, 2]]])
    sswap = np.array([[Qs[1, 1], 0], [0, Qs[0, 0]]])
    for k in (1, 2):
        np.testing.assert_allclose(Qb[k], swap, rtol=1e-14, atol=1e-14 * Q[0, 0])
        np.testing.assert_allclose(Qsb[k], sswap, rtol=1e-14, atol=1e-14 * Qs[1, 1])


def test_theta_plus_180_identical():
    rng = np.random.default_rng(1)
    a = rng.uniform(-90, 90, 6)
    t = rng.uniform(0.01, 0.03, 6)
    mats = (MAT_A, MAT_B, MAT_A, Isotropic(70e9, 0.3, 2700.0), MAT_B, MAT_A)
    base = Laminate(mats, a, t)
    for shift in (180.0, -180.0, 360.0, 540.0):
        other = Laminate(mats, a + shift, t)
        for f in (qbar, qbar_shear, transverse_shear, reduced_wall_matrix):
            np.testing.assert_allclose(np.asarray(f(other)), np.asarray(f(base)), rtol=1e-11, atol=1e-3)
        for x, y in zip(abd(other), abd(base)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-11, atol=1e-3)


# ---------------------------------------------------------------------------------------------
# A, B, D, A^H, C
# ---------------------------------------------------------------------------------------------


def test_abd_and_AH_against_difference_formulas():
    """(F4), (F5) as printed (differences of powers of n_k) against the implementation."""
    lam = unsymmetric()
    n = np.asarray(ply_interfaces(lam))
    assert n.shape == (4,)
    e = 0.065
    np.testing.assert_allclose(n, [-e / 2, -e / 2 + 0.02, -e / 2 + 0.05, e / 2], rtol=1e-14, atol=1e-17)
    np.testing.assert_allclose(float(total_thickness(lam)), e, rtol=1e-15)
    Qb = np.asarray(qbar(lam))
    A = sum(Qb[k] * (n[k + 1] - n[k]) for k in range(3))
    B = sum(Qb[k] * (n[k + 1] ** 2 - n[k] ** 2) / 2 for k in range(3))
    D = sum(Qb[k] * (n[k + 1] ** 3 - n[k] ** 3) / 3 for k in range(3))
    for got, want in zip(abd(lam), (A, B, D)):
        np.testing.assert_allclose(np.asarray(got), want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))
    # (F5) by numerical integration of 5/4 (1 - 4 n^2/e^2) Qbar_s(n) over the stack
    Qs = np.asarray(qbar_shear(lam))
    AH = np.zeros((2, 2))
    xg, wg = np.polynomial.legendre.leggauss(4)
    for k in range(3):
        a, b = n[k], n[k + 1]
        z = 0.5 * (b - a) * xg + 0.5 * (a + b)
        AH += Qs[k] * np.sum(0.5 * (b - a) * wg * 1.25 * (1 - 4 * z**2 / e**2))
    np.testing.assert_allclose(np.asarray(transverse_shear(lam)), AH, rtol=1e-12)
    # shear_correction = k: k sum Qbar t
    AHk = sum(Qs[k] * (n[k + 1] - n[k]) for k in range(3)) * (5 / 6)
    np.testing.assert_allclose(np.asarray(transverse_shear(lam, shear_correction=5 / 6)), AHk, rtol=1e-13)


def test_one_layer_shear_correction_equals_parabolic():
    lam = Laminate.from_angles(MAT_A, [0.0], 0.1)
    np.testing.assert_allclose(
        np.asarray(transverse_shear(lam)), np.asarray(transverse_shear(lam, shear_correction=5 / 6)),
        rtol=1e-14
    )


def test_symmetric_balanced_unsymmetric():
    lam = Laminate.from_angles(MAT_B, [0, 30, 90, 90, 30, 0], 0.01)  # symmetric, not balanced
    A, B, D = abd(lam)
    assert float(jnp.max(jnp.abs(B))) < 1e-14 * float(A[0, 0])
    assert abs(float(A[0, 2])) > 1e6
    lam = Laminate.from_angles(MAT_B, [30, -30, 60, 0, -60], [0.01, 0.01, 0.02, 0.005, 0.02])  # balanced
    A, B, D = abd(lam)
    assert abs(float(A[0, 2])) < 1e-12 * float(A[0, 0]) and abs(float(A[1, 2])) < 1e-12 * float(A[0, 0])
    lam = Laminate.from_angles(MAT_B, [0, 90], 0.05)  # unsymmetric cross-ply
    A, B, D = abd(lam)
    Q = np.asarray(MAT_B.Q())
    t = 0.05
    # ply 0 on [-t, 0], ply 1 on [0, t]: B11 = (Q22 - Q11) t^2/2, B22 = -B11
    np.testing.assert_allclose(float(B[0, 0]), (Q[1, 1] - Q[0, 0]) * t**2 / 2, rtol=1e-12)
    np.testing.assert_allclose(float(B[1, 1]), -(Q[1, 1] - Q[0, 0]) * t**2 / 2, rtol=1e-12)


def test_C_symmetric_and_B16_differs_from_B61():
    lam = unsymmetric()
    A, B, D = (np.asarray(x) for x in abd(lam))
    assert np.max(np.abs(B)) > 1e5
    for hoop in ("Nss", "Nss_Mss"):
        for shear in ("AH55", "Nsn"):
            C = np.asarray(reduced_wall_matrix(lam, hoop=hoop, shear=shear))
            np.testing.assert_array_equal(C, C.T)
            assert np.all(np.linalg.eigvalsh(C) > 0)
            assert np.all(C[2, [0, 1, 3, 4]] == 0)
    C = np.asarray(reduced_wall_matrix(lam))
    # (F8) written out, i, j in {1, 6} -> indices {0, 2}
    a22 = A[1, 1]
    Ab = lambda i, j: A[i, j] - A[i, 1] * A[1, j] / a22  # noqa: E731
    Bb = lambda i, j: B[i, j] - A[i, 1] * B[1, j] / a22  # noqa: E731
    Db = lambda i, j: D[i, j] - B[i, 1] * B[1, j] / a22  # noqa: E731
    expect = np.array(
        [
            [Ab(0, 0), Ab(0, 2), Bb(0, 0), Bb(0, 2)],
            [Ab(2, 0), Ab(2, 2), Bb(2, 0), Bb(2, 2)],
            [Bb(0, 0), Bb(2, 0), Db(0, 0), Db(0, 2)],
            [Bb(0, 2), Bb(2, 2), Db(2, 0), Db(2, 2)],
        ]
    )
    idx = [0, 1, 3, 4]
    np.testing.assert_allclose(C[np.ix_(idx, idx)], expect, rtol=1e-12, atol=1e-12 * np.max(np.abs(expect)))
    B16bar, B61bar = C[0, 4], C[1, 3]
    np.testing.assert_allclose(B16bar, B[0, 2] - A[0, 1] * B[1, 2] / a22, rtol=1e-12)
    np.testing.assert_allclose(B61bar, B[0, 2] - A[1, 2] * B[0, 1] / a22, rtol=1e-12)
    assert abs(B16bar - B61bar) > 1e-3 * max(abs(B16bar), abs(B61bar))
    AH = np.asarray(transverse_shear(lam))
    np.testing.assert_allclose(C[2, 2], AH[1, 1], rtol=1e-15)
    Cn = np.asarray(reduced_wall_matrix(lam, shear="Nsn"))
    np.testing.assert_allclose(Cn[2, 2], AH[1, 1] - AH[0, 1] ** 2 / AH[0, 0], rtol=1e-14)
    assert Cn[2, 2] < C[2, 2]
    Cs = np.asarray(reduced_wall_matrix(lam, shear_correction=5 / 6))
    np.testing.assert_allclose(Cs[2, 2], np.asarray(transverse_shear(lam, 5 / 6))[1, 1], rtol=1e-15)


def test_hoop_Nss_Mss_is_schur_complement():
    lam = unsymmetric()
    A, B, D = (np.asarray(x) for x in abd(lam))
    F = np.block([[A, B], [B, D]])
    k, r = [0, 2, 3, 5], [1, 4]
    S = F[np.ix_(k, k)] - F[np.ix_(k, r)] @ np.linalg.inv(F[np.ix_(r, r)]) @ F[np.ix_(r, k)]
    C = np.asarray(reduced_wall_matrix(lam, hoop="Nss_Mss"))
    idx = [0, 1, 3, 4]
    np.testing.assert_allclose(C[np.ix_(idx, idx)], S, rtol=1e-11, atol=1e-11 * np.max(np.abs(S)))
    # condensing more is softer: C(Nss) - C(Nss_Mss) is positive semi-definite
    diff = np.asarray(reduced_wall_matrix(lam)) - C
    assert np.min(np.linalg.eigvalsh(diff)) > -1e-9 * np.max(np.abs(C))


def test_mass_moments_unsymmetric():
    lam = unsymmetric()
    n = np.asarray(ply_interfaces(lam))
    rho = np.array([1968.9, 1800.0, 2700.0])
    mu0, mu1, mu2 = (float(x) for x in mass_moments(lam))
    np.testing.assert_allclose(mu0, np.sum(rho * np.diff(n)), rtol=1e-14)
    np.testing.assert_allclose(mu1, np.sum(rho * (n[1:] ** 2 - n[:-1] ** 2)) / 2, rtol=1e-12)
    np.testing.assert_allclose(mu2, np.sum(rho * (n[1:] ** 3 - n[:-1] ** 3)) / 3, rtol=1e-12)
    assert abs(mu1) > 1e-3


# ---------------------------------------------------------------------------------------------
# Constructors
# ---------------------------------------------------------------------------------------------


def test_constructors_agree():
    mats = (MAT_A, MAT_B, MAT_A)
    a = [10.0, -20.0, 75.0]
    t = [0.01, 0.02, 0.015]
    l1 = Laminate(mats, jnp.array(a), jnp.array(t))
    l2 = Laminate.from_angles(list(mats), a, t)
    l3 = Laminate.from_plies(list(zip(mats, a, t)))
    for lam in (l2, l3):
        np.testing.assert_array_equal(np.asarray(reduced_wall_matrix(lam)),
                                      np.asarray(reduced_wall_matrix(l1)))
        assert lam.n_plies == 3 and lam.angles.dtype == jnp.float64 and lam.thicknesses.shape == (3,)
    l4 = Laminate.from_angles(MAT_B, [30, 30], 0.02)
    np.testing.assert_array_equal(np.asarray(l4.thicknesses), [0.02, 0.02])
    assert l4.materials == (MAT_B, MAT_B)


# ---------------------------------------------------------------------------------------------
# Transforms: grad (vs central differences), vmap, jit
# ---------------------------------------------------------------------------------------------


A0 = np.array([30.0, -60.0, 0.0])
T0 = np.array([0.02, 0.03, 0.015])


@pytest.mark.parametrize("hoop", ["Nss", "Nss_Mss"])
def test_grad_C_vs_central_differences(hoop):
    """Jacobians of all 25 entries of C w.r.t. angles (step 1e-3 deg) and thicknesses (step 1e-7 m)."""

    @jax.jit
    def f(a, t):
        lam = Laminate((MAT_A, MAT_B, Isotropic(70e9, 0.33, 2700.0)), a, t)
        e = total_thickness(lam)
        s = jnp.array([1.0, 1.0, 1.0, e, e])
        return reduced_wall_matrix(lam, hoop=hoop, shear="Nsn") / jnp.outer(s, s) / 1e9

    a0, t0 = jnp.asarray(A0), jnp.asarray(T0)
    Ja, Jt = jax.jacrev(f, argnums=(0, 1))(a0, t0)
    Ja_f = jax.jacfwd(f, argnums=0)(a0, t0)
    np.testing.assert_allclose(np.asarray(Ja), np.asarray(Ja_f), rtol=1e-12, atol=1e-15)
    for J, x0, h, argnum in ((Ja, A0, 1e-3, 0), (Jt, T0, 1e-7, 1)):
        J = np.asarray(J)
        assert np.all(np.isfinite(J))
        for k in range(3):
            dx = np.zeros(3)
            dx[k] = h
            args_p = [A0, T0]
            args_m = [A0, T0]
            args_p[argnum] = x0 + dx
            args_m[argnum] = x0 - dx
            fd = (np.asarray(f(*map(jnp.asarray, args_p)))
                  - np.asarray(f(*map(jnp.asarray, args_m)))) / (2 * h)
            np.testing.assert_allclose(J[..., k], fd, rtol=1e-6, atol=1e-7 * np.max(np.abs(J)))
        assert np.max(np.abs(J)) > 0


def test_grad_other_kernels_vs_central_differences():
    @jax.jit
    def g(a, t):
        lam = Laminate((MAT_A, MAT_B, Isotropic(70e9, 0.33, 2700.0)), a, t)
        A, B, D = abd(lam)
        mu0, mu1, mu2 = mass_moments(lam)
        AH = transverse_shear(lam)
        return jnp.concatenate(
            [A.ravel() / 1e9, B.ravel() / 1e7, D.ravel() / 1e5, AH.ravel() / 1e8,
             jnp.stack([mu0 / 100, mu1, mu2 * 10])]
        )

    Ja, Jt = jax.jacrev(g, argnums=(0, 1))(jnp.asarray(A0), jnp.asarray(T0))
    for J, h, argnum in ((np.asarray(Ja), 1e-3, 0), (np.asarray(Jt), 1e-7, 1)):
        for k in range(3):
            dx = np.zeros(3)
            dx[k] = h
            xs = [A0.copy(), T0.copy()]
            xp, xm = list(xs), list(xs)
            xp[argnum] = xs[argnum] + dx
            xm[argnum] = xs[argnum] - dx
            fd = (np.asarray(g(*map(jnp.asarray, xp))) - np.asarray(g(*map(jnp.asarray, xm)))) / (2 * h)
            np.testing.assert_allclose(J[:, k], fd, rtol=1e-6, atol=1e-7 * np.max(np.abs(J)))


def test_grad_no_nan_at_special_layups():
    """Angles at 0/90/±45 and equal plies (symmetric, zero B): gradients finite."""
    for a in ([0.0, 0.0], [0.0, 90.0], [45.0, -45.0], [90.0, 90.0]):
        f = lambda a, t: jnp.sum(reduced_wall_matrix(Laminate.from_angles(MAT_A, a, t)))  # noqa: E731
        ga, gt = jax.grad(f, argnums=(0, 1))(jnp.array(a), jnp.array([0.05, 0.05]))
        assert np.all(np.isfinite(np.asarray(ga))) and np.all(np.isfinite(np.asarray(gt)))
    g = jax.grad(
        lambda t: jnp.sum(reduced_wall_matrix(Laminate.from_angles(Isotropic(1.0, 0.3, 1.0), [0.0], t))))
    assert np.isfinite(float(g(0.1)))


def test_grad_wrt_material_constants_through_laminate():
    def f(E1):
        mat = Lamina(E1, 17.93e9, 8.96e9, 0.25, 1968.9, G23=3.45e9)
        return reduced_wall_matrix(Laminate.from_angles(mat, [45, -45, -45, 45], 0.025))[0, 0]

    h = 1e3
    fd = (f(53.78e9 + h) - f(53.78e9 - h)) / (2 * h)
    np.testing.assert_allclose(float(jax.grad(f)(53.78e9)), float(fd), rtol=1e-6)


def test_vmap_over_layups_equals_loop():
    rng = np.random.default_rng(2)
    batch = jnp.asarray(rng.uniform(-90, 90, (7, 3)))
    t = jnp.asarray(T0)
    mats = (MAT_A, MAT_B, MAT_A)

    def kernels(a):
        lam = Laminate(mats, a, t)
        A, B, D = abd(lam)
        return A, B, D, transverse_shear(lam), reduced_wall_matrix(lam), qbar(lam), mass_moments(lam)[2]

    out_v = jax.vmap(kernels)(batch)
    for i in range(batch.shape[0]):
        out_i = kernels(batch[i])
        for xv, xi in zip(out_v, out_i):
            np.testing.assert_allclose(np.asarray(xv[i]), np.asarray(xi), rtol=1e-13, atol=1e-9)
    # and vmap of the brief's form, over abd
    A_v = jax.vmap(lambda a: abd(Laminate(mats, a, t)))(batch)[0]
    assert A_v.shape == (7, 3, 3)
    # a stacked Laminate pytree can be vmapped directly too
    lams = jax.tree.map(lambda *x: jnp.stack(x), *[Laminate(mats, batch[i], t) for i in range(7)])
    C_v = jax.vmap(reduced_wall_matrix)(lams)
    np.testing.assert_allclose(np.asarray(C_v), np.asarray(out_v[4]), rtol=1e-14, atol=1e-9)


def test_jit_equals_eager():
    """The kernels are jit-compiled; compare with a truly eager run under ``jax.disable_jit``."""
    lam = unsymmetric()

    def eager(f, *args):
        with jax.disable_jit():
            return f(*args)

    for f in (
        lambda l: reduced_wall_matrix(l, hoop="Nss_Mss", shear="Nsn"),
        lambda l: jnp.concatenate([x.ravel() for x in abd(l)] + [jnp.stack(mass_moments(l))]),
        lambda l: transverse_shear(l, 0.8),
    ):
        np.testing.assert_allclose(np.asarray(f(lam)), np.asarray(eager(f, lam)), rtol=1e-13, atol=1e-9)
        np.testing.assert_allclose(np.asarray(jax.jit(f)(lam)), np.asarray(f(lam)), rtol=1e-14, atol=1e-9)
    # building the Laminate inside jit (traced angles/thicknesses skip value validation)
    f = jax.jit(lambda a, t: reduced_wall_matrix(Laminate((MAT_A, MAT_B, MAT_A), a, t)))
    np.testing.assert_allclose(
        np.asarray(f(jnp.asarray(A0), jnp.asarray(T0))),
        np.asarray(reduced_wall_matrix(Laminate((MAT_A, MAT_B, MAT_A), A0, T0))),
        rtol=1e-14,
        atol=1e-9,
    )


# ---------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------


def test_needs_one_ply():
    with pytest.raises(ValueError, match="a laminate needs at least one ply"):
        Laminate.from_angles(MAT_A, [], 0.01)
    with pytest.raises(ValueError, match="a laminate needs at least one ply"):
        Laminate.from_plies([])
    with pytest.raises(ValueError, match="a laminate needs at least one ply"):
        Laminate((), jnp.zeros(0), jnp.zeros(0))


def test_length_mismatch_names_lengths():
    with pytest.raises(ValueError, match=r"3 materials, 4 angles, 4 thicknesses"):
        Laminate((MAT_A,) * 3, [0, 0, 0, 0], [0.01] * 4)
    with pytest.raises(ValueError, match=r"4 materials, 4 angles, 2 thicknesses"):
        Laminate.from_angles(MAT_A, [0, 0, 0, 0], [0.01, 0.01])
    with pytest.raises(ValueError, match=r"2 materials, 3 angles, 3 thicknesses"):
        Laminate.from_angles([MAT_A, MAT_B], [0, 0, 0], 0.01)
    with pytest.raises(ValueError, match=r"Laminate\.angles must be a 1-D array"):
        Laminate(MAT_A, jnp.zeros((2, 2)), jnp.ones(2))
    with pytest.raises(ValueError, match=r"Laminate\.thicknesses must be a 1-D array"):
        Laminate((MAT_A, MAT_A), jnp.zeros(2), jnp.ones((2, 1)))


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf")])
def test_bad_thickness_names_ply(bad):
    with pytest.raises(ValueError,
                       match=r"Laminate ply 2: thickness = .* is invalid: need a finite thickness > 0"):
        Laminate.from_angles(MAT_A, [0, 45, 90], [0.01, 0.01, bad])
    with pytest.raises(ValueError, match=r"Laminate ply 0: thickness"):
        Laminate.from_angles(MAT_A, [0, 45, 90], bad)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_bad_angle_names_ply(bad):
    with pytest.raises(ValueError, match=r"Laminate ply 1: angle = .* is invalid: need a finite angle"):
        Laminate.from_plies([(MAT_A, 0.0, 0.01), (MAT_A, bad, 0.01)])


def test_angles_outside_range_are_legal():
    Laminate.from_angles(MAT_A, [-720.0, 135.0, 270.0, 1e4], 0.01)


def test_bad_material_and_ply_tuple():
    with pytest.raises(ValueError, match=r"Laminate ply 1: material must be an Isotropic or Lamina, got str"):
        Laminate((MAT_A, "steel"), [0, 0], [0.01, 0.01])
    with pytest.raises(ValueError, match=r"Laminate ply 0: expected \(material, angle_deg, thickness\)"):
        Laminate.from_plies([(MAT_A, 0.0)])


def test_bad_options_list_valid_ones():
    lam = Laminate.from_angles(MAT_A, [0.0], 0.01)
    with pytest.raises(ValueError,
                       match=re.escape("hoop = 'Mss' is invalid; valid options: 'Nss', 'Nss_Mss'")):
        reduced_wall_matrix(lam, hoop="Mss")
    with pytest.raises(ValueError, match=re.escape("shear = 'A55' is invalid; valid options: 'AH55', 'Nsn'")):
        reduced_wall_matrix(lam, shear="A55")
    for k in (0.0, -1.0, float("nan"), [0.8, 0.9], "five-sixths"):
        with pytest.raises(ValueError,
                           match=r"shear_correction = .* is invalid: need None .* or a finite float > 0"):
            transverse_shear(lam, shear_correction=k)


def test_traced_values_skip_validation():
    """Inside jit the values are tracers: no ValueError (the caller validates concrete inputs)."""
    f = jax.jit(lambda t: total_thickness(Laminate.from_angles(MAT_A, [0.0, 0.0], t)))
    assert float(f(jnp.array([-0.01, 0.02]))) == pytest.approx(0.01)
