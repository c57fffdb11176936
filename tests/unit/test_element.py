"""Tests of beamjax.element (docs/formulation.md §4 (F21)-(F22), §5 (F23)-(F29)).

Independent references: closed forms for extension, torsion and uniform bending (derived in the
test docstrings), scipy's rotation log map for superposed rigid motions, the Green-Lagrange
strain of the 3-D kinematics (paper Eqs. 6-7), central finite differences of the energy, and
40-digit ``decimal`` evaluation of the defining differences (F21) for tiny deformations.
"""

import functools
from decimal import Decimal, localcontext

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from beamjax.element import (
    element_energy,
    element_residual,
    element_residual_and_tangent,
    element_section_forces,
    element_strains,
    element_tangent,
    quadrature_rule,
    reference_translational_stiffness,
)
from beamjax.rotation import exp_map

QUADS = ["reduced", "full"]


# ---------------------------------------------------------------------------------------------
# random elements


def _triad_along(axis, roll):
    """Orthonormal triad (columns E1, E2, E3) with E1 along ``axis``, rolled by ``roll``."""
    e1 = axis / np.linalg.norm(axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(e1[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e2 = np.cross(helper, e1)
    e2 /= np.linalg.norm(e2)
    e3 = np.cross(e1, e2)
    E = np.stack([e1, e2, e3], axis=1)
    return Rotation.from_rotvec(roll * e1).as_matrix() @ E


def _element(rng, curved=True, length=2.0, offset=(0.0, 0.0, 0.0)):
    """(X_e, E_e): a straight element (same triad at both nodes) or a curved, twisted one
    (nodal triads rotated by ~0.3 rad about random axes from the chord triad)."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    X = np.stack([np.asarray(offset), np.asarray(offset) + length * axis])
    E = _triad_along(axis, rng.uniform(0, 2 * np.pi))
    if curved:
        Es = np.stack([Rotation.from_rotvec(0.3 * rng.normal(size=3)).as_matrix() @ E for _ in range(2)])
    else:
        Es = np.stack([E, E])
    return X, Es


def _state(rng, max_rot=3.0, disp=0.3):
    q = np.zeros(12)
    for j in range(2):
        q[6 * j : 6 * j + 3] = disp * rng.normal(size=3)
        d = rng.normal(size=3)
        q[6 * j + 3 : 6 * j + 6] = rng.uniform(0.5, max_rot) * d / np.linalg.norm(d)
    return q


def _spd(rng, scale=None):
    """Random SPD 9x9 with scales like a composite section (EA >> EI ...) when ``scale`` given."""
    A = rng.normal(size=(9, 9))
    D = A @ A.T + 9.0 * np.eye(9)
    if scale is not None:
        s = np.sqrt(np.asarray(scale))
        D = D * np.outer(s, s)
    return D


def _batch(n=6, seed=0):
    rng = np.random.default_rng(seed)
    Xs, Es, qs, Ds = [], [], [], []
    for k in range(n):
        X, E = _element(rng, curved=k % 2 == 1)
        Xs.append(X)
        Es.append(E)
        qs.append(_state(rng))
        Ds.append(_spd(rng, scale=[10, 1, 1, 3, 3, 1, 0.1, 0.1, 0.1]))
    return tuple(jnp.asarray(np.stack(a)) for a in (Xs, Es, qs, Ds))


def _rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b)))


# jitted kernels (compiled once per session); the un-jitted ones are tested for validation
_strains = jax.jit(element_strains)
_energy = jax.jit(element_energy, static_argnames="quadrature")
_residual = jax.jit(element_residual, static_argnames="quadrature")
_tangent = jax.jit(element_tangent, static_argnames=("quadrature", "method"))
_kernel = jax.jit(element_residual_and_tangent, static_argnames=("quadrature", "method"))
_forces = jax.jit(element_section_forces)


# ---------------------------------------------------------------------------------------------
# strains: closed forms


def _straight_x(length=2.0):
    """Element along the global x axis with E = I at both nodes."""
    return np.array([[1.0, 2.0, 3.0], [1.0 + length, 2.0, 3.0]]), np.stack([np.eye(3)] * 2)


@pytest.mark.parametrize("curved", [False, True])
def test_reference_configuration_is_strain_and_force_free(curved):
    X, E = _element(np.random.default_rng(1), curved=curved)
    q = np.zeros(12)
    D = _spd(np.random.default_rng(2))
    for zeta in (0.0, 0.3, 0.5, 1.0):
        np.testing.assert_array_equal(_strains(X, E, q, zeta), np.zeros(9))
    for quad in QUADS:
        np.testing.assert_array_equal(_residual(X, E, q, D, quad), np.zeros(12))
        assert _energy(X, E, q, D, quad) == 0.0


def test_pure_extension():
    """u2 = delta E1: eps = delta/l + (delta/l)^2/2, all other strains 0 (any orientation)."""
    rng = np.random.default_rng(3)
    X, E = _element(rng, curved=False, length=2.5)
    for delta in (1e-3, 0.4, -0.7):
        q = np.zeros(12)
        q[6:9] = delta * E[0][:, 0]
        eps = _strains(X, E, q, 0.5)
        expected = np.zeros(9)
        expected[0] = delta / 2.5 + 0.5 * (delta / 2.5) ** 2
        np.testing.assert_allclose(eps, expected, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("zeta", [0.5, 0.2])
def test_pure_torsion(zeta):
    """theta_j = -+ (alpha/2) E1: k1 = sin(alpha)/l at every zeta (docs/formulation.md §4),
    chi2 = chi3 = 4 sin^2(alpha/2)/l^2, all others 0. (Nodal e2 = (0, cos p, sin p),
    e3 = (0, -sin p, cos p) with p = -+ alpha/2, so e2'.e3 = sin(alpha)/l.)"""
    X, E = _straight_x(2.0)
    for alpha in (1e-3, 0.8, 2.5):
        q = np.zeros(12)
        q[3], q[9] = -alpha / 2, alpha / 2
        eps = _strains(X, E, q, zeta)
        expected = np.zeros(9)
        expected[5] = np.sin(alpha) / 2.0
        expected[6] = expected[7] = 4 * np.sin(alpha / 2) ** 2 / 4.0
        np.testing.assert_allclose(eps, expected, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("zeta", [0.5, 0.5 - 0.5 / np.sqrt(3)])
def test_uniform_bending(zeta):
    """Equal and opposite nodal rotations theta_j = -+ (alpha/2) E3, u = 0: nodal
    e2 = (-+ -s, c, 0) with s = sin(alpha/2), c = cos(alpha/2), so e2' = (-2s/l, 0, 0) and
    e2(zeta) = ((1-2 zeta) s, c, 0): k3 = -2s/l, chi2 = 4s^2/l^2, g2 = (1-2 zeta) s.
    About E2: k2 = 2s/l, chi3 = 4s^2/l^2, g3 = (2 zeta - 1) s."""
    ell = 3.0
    X, E = _straight_x(ell)
    for alpha in (1e-3, 1.3, 2.9):
        s = np.sin(alpha / 2)
        q = np.zeros(12)
        q[5], q[11] = -alpha / 2, alpha / 2
        expected = np.zeros(9)
        expected[2], expected[6], expected[3] = -2 * s / ell, 4 * s**2 / ell**2, (1 - 2 * zeta) * s
        np.testing.assert_allclose(_strains(X, E, q, zeta), expected, rtol=1e-13, atol=1e-15)
        q = np.zeros(12)
        q[4], q[10] = -alpha / 2, alpha / 2
        expected = np.zeros(9)
        expected[1], expected[7], expected[4] = 2 * s / ell, 4 * s**2 / ell**2, (2 * zeta - 1) * s
        np.testing.assert_allclose(_strains(X, E, q, zeta), expected, rtol=1e-13, atol=1e-15)


def test_shear_locking_of_full_quadrature():
    """Bending mode above: Pi_full - Pi_reduced = l GA2 s^2 / 6 exactly (the spurious shear
    g2 = -+ s/sqrt(3) at the two Gauss points). For a linear cantilever (node 1 clamped) under a
    tip moment M about E3, the reduced element is exact (theta = M l/EI, v = M l^2/(2 EI)); the
    full one locks: theta = M l / (EI + GA l^2/12)."""
    ell, EI, GA = 3.0, 2.0, 500.0
    D = np.diag([100.0, 2.0, EI, GA, GA, 1.5, 0.1, 0.1, 0.1])
    X, E = _straight_x(ell)
    alpha = 0.7
    q = np.zeros(12)
    q[5], q[11] = -alpha / 2, alpha / 2
    s = np.sin(alpha / 2)
    diff = _energy(X, E, q, D, "full") - _energy(X, E, q, D, "reduced")
    np.testing.assert_allclose(diff, ell * GA * s**2 / 6, rtol=1e-13)

    M = 0.01
    f = np.array([0, 0, 0, 0, 0, M])
    for quad, theta_exact in (("reduced", M * ell / EI), ("full", M * ell / (EI + GA * ell**2 / 12))):
        k = np.asarray(_tangent(X, E, np.zeros(12), D, quad))
        tip = np.linalg.solve(k[6:, 6:], f)
        np.testing.assert_allclose(tip[5], theta_exact, rtol=1e-13)
        if quad == "reduced":
            np.testing.assert_allclose(tip[1], M * ell**2 / (2 * EI), rtol=1e-13)
    assert theta_exact < 0.01 * M * ell / EI  # the full element is > 100x too stiff here


def test_green_lagrange_strain_is_D_times_eps():
    """[E11, 2E12, 2E13] of the 3-D kinematics x = x0 + xi2 e2 + xi3 e3 (paper Eqs. 6-7)
    equals D8(xi) eps (F21) at the element centre, for random curved states."""
    rng = np.random.default_rng(4)
    for _ in range(4):
        X, E = _element(rng, curved=True)
        q = _state(rng)
        eps = np.asarray(_strains(X, E, q, 0.5))
        ell = np.linalg.norm(X[1] - X[0])
        u = q.reshape(2, 6)[:, :3]
        e = np.stack([np.asarray(exp_map(q[6 * j + 3 : 6 * j + 6])) @ E[j] for j in range(2)])
        Xp, xp = (X[1] - X[0]) / ell, (X[1] + u[1] - X[0] - u[0]) / ell
        Em, Ep, em, ep = E.mean(0), (E[1] - E[0]) / ell, e.mean(0), (e[1] - e[0]) / ell
        for xi2, xi3 in rng.normal(size=(3, 2)) * 0.3:
            X1 = Xp + xi2 * Ep[:, 1] + xi3 * Ep[:, 2]
            x1 = xp + xi2 * ep[:, 1] + xi3 * ep[:, 2]
            gl = np.array(
                [0.5 * (x1 @ x1 - X1 @ X1), x1 @ em[:, 1] - X1 @ Em[:, 1], x1 @ em[:, 2] - X1 @ Em[:, 2]]
            )
            D8 = np.array(
                [
                    [1, xi3, xi2, 0, 0, 0, xi2**2 / 2, xi3**2 / 2, xi2 * xi3],
                    [0, 0, 0, 1, 0, -xi3, 0, 0, 0],
                    [0, 0, 0, 0, 1, xi2, 0, 0, 0],
                ]
            )
            np.testing.assert_allclose(D8 @ eps, gl, atol=1e-13)


def _log(R):
    return Rotation.from_matrix(R).as_rotvec()


@pytest.mark.parametrize("zeta", [0.5, 0.5 + 0.5 / np.sqrt(3)])
def test_strains_invariant_under_rigid_motion(zeta):
    """u -> R (X + u) + c - X, Lambda -> R Lambda (theta from scipy's log map)."""
    rng = np.random.default_rng(5)
    worst = 0.0
    for k in range(4):
        X, E = _element(rng, curved=k % 2 == 0)
        q = _state(rng, max_rot=2.5)
        Rm = Rotation.from_rotvec(rng.uniform(0.5, 3.0) * rng.normal(size=3)).as_matrix()
        c = rng.normal(size=3)
        q2 = np.zeros(12)
        for j in range(2):
            u, th = q[6 * j : 6 * j + 3], q[6 * j + 3 : 6 * j + 6]
            q2[6 * j : 6 * j + 3] = Rm @ (X[j] + u) + c - X[j]
            q2[6 * j + 3 : 6 * j + 6] = _log(Rm @ np.asarray(exp_map(th)))
        a, b = np.asarray(_strains(X, E, q, zeta)), np.asarray(_strains(X, E, q2, zeta))
        worst = max(worst, np.abs(a - b).max() / np.abs(a).max())
    assert worst < 1e-14


# ---------------------------------------------------------------------------------------------
# strains without cancellation


def _dec_exp(theta, prec=40):
    """Lambda = sum S^k/k! in ``prec`` digits (list of lists of Decimal)."""
    with localcontext() as ctx:
        ctx.prec = prec
        t = [Decimal(float(x)) for x in theta]
        S = [[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]
        S = [[Decimal(x) for x in r] for r in S]
        out = [[Decimal(int(i == j)) for j in range(3)] for i in range(3)]
        P = [row[:] for row in out]
        for k in range(1, 30):
            P = [[sum(P[i][m] * S[m][j] for m in range(3)) / k for j in range(3)] for i in range(3)]
            out = [[out[i][j] + P[i][j] for j in range(3)] for i in range(3)]
        return out


def _dec_strains(X, E, q, prec=40):
    """(F21) at zeta = 1/2 as written (differences of O(1) products), in ``prec`` digits."""
    with localcontext() as ctx:
        ctx.prec = prec
        d = lambda a: [Decimal(float(x)) for x in a]  # noqa: E731
        dot = lambda a, b: sum(x * y for x, y in zip(a, b))  # noqa: E731
        Xd = [d(X[j]) for j in range(2)]
        ud = [d(q[6 * j : 6 * j + 3]) for j in range(2)]
        diff = [Xd[1][i] - Xd[0][i] for i in range(3)]
        ell = dot(diff, diff).sqrt()
        Xp = [x / ell for x in diff]
        xp = [(Xd[1][i] + ud[1][i] - Xd[0][i] - ud[0][i]) / ell for i in range(3)]
        Ed = [[d(E[j][:, i]) for i in range(3)] for j in range(2)]  # Ed[j][i] = E_{i+1}^j
        ed = []
        for j in range(2):
            L = _dec_exp(q[6 * j + 3 : 6 * j + 6], prec)
            ed.append([[sum(L[r][m] * Ed[j][i][m] for m in range(3)) for r in range(3)] for i in range(3)])
        mid = lambda F, i: [(F[0][i][r] + F[1][i][r]) / 2 for r in range(3)]  # noqa: E731
        der = lambda F, i: [(F[1][i][r] - F[0][i][r]) / ell for r in range(3)]  # noqa: E731
        E2, E3, E2p, E3p = mid(Ed, 1), mid(Ed, 2), der(Ed, 1), der(Ed, 2)
        e2, e3, e2p, e3p = mid(ed, 1), mid(ed, 2), der(ed, 1), der(ed, 2)
        out = [
            (dot(xp, xp) - dot(Xp, Xp)) / 2,
            dot(xp, e3p) - dot(Xp, E3p),
            dot(xp, e2p) - dot(Xp, E2p),
            dot(xp, e2) - dot(Xp, E2),
            dot(xp, e3) - dot(Xp, E3),
            dot(e2p, e3) - dot(E2p, E3),
            dot(e2p, e2p) - dot(E2p, E2p),
            dot(e3p, e3p) - dot(E3p, E3p),
            dot(e2p, e3p) - dot(E2p, E3p),
        ]
        return np.array([float(x) for x in out])


def _naive_float64_strains(X, E, q):
    """(F21) as written, in float64: the cancelling form the element must avoid."""
    ell = np.linalg.norm(X[1] - X[0])
    u = q.reshape(2, 6)[:, :3]
    e = np.stack([np.asarray(exp_map(q[6 * j + 3 : 6 * j + 6])) @ E[j] for j in range(2)])
    Xp, xp = (X[1] - X[0]) / ell, ((X[1] + u[1]) - (X[0] + u[0])) / ell
    Em, Ep, em, ep = E.mean(0), (E[1] - E[0]) / ell, e.mean(0), (e[1] - e[0]) / ell
    return np.array(
        [
            (xp @ xp - Xp @ Xp) / 2,
            xp @ ep[:, 2] - Xp @ Ep[:, 2],
            xp @ ep[:, 1] - Xp @ Ep[:, 1],
            xp @ em[:, 1] - Xp @ Em[:, 1],
            xp @ em[:, 2] - Xp @ Em[:, 2],
            ep[:, 1] @ em[:, 2] - Ep[:, 1] @ Em[:, 2],
            ep[:, 1] @ ep[:, 1] - Ep[:, 1] @ Ep[:, 1],
            ep[:, 2] @ ep[:, 2] - Ep[:, 2] @ Ep[:, 2],
            ep[:, 1] @ ep[:, 2] - Ep[:, 1] @ Ep[:, 2],
        ]
    )


def test_tiny_deformation_strains_match_40_digit_reference():
    """|q| ~ 1e-9 on a 10-m curved element at positions ~10 m: every strain matches the 40-digit
    evaluation of (F21) to 1e-12 relative (measured 6.5e-16; the issue asks ~1e-6). The
    cancelling float64 form of (F21) is off by 1e-6 relative (1e-16 absolute on O(1) terms)."""
    rng = np.random.default_rng(6)
    X, E = _element(rng, curved=True, length=10.0, offset=(8.0, -9.0, 7.0))
    q = 1e-9 * rng.normal(size=12)
    ref = _dec_strains(X, E, q)
    got = np.asarray(_strains(X, E, q, 0.5))
    rel = np.abs(got - ref) / np.abs(ref)
    naive = np.abs(_naive_float64_strains(X, E, q) - ref) / np.abs(ref)
    assert np.all(np.abs(ref) > 0)
    assert rel.max() < 1e-12, rel
    assert naive.max() > 1e-8  # the test discriminates the two evaluations


# ---------------------------------------------------------------------------------------------
# residual and tangent


@functools.partial(jax.jit, static_argnames="quadrature")
@functools.partial(jax.vmap, in_axes=(0, 0, 0, 0, None))
def _all_paths(X, E, q, D, quadrature):
    r_a, k_a = element_residual_and_tangent(X, E, q, D, quadrature, "analytic")
    r_j, k_j = element_residual_and_tangent(X, E, q, D, quadrature, "jacfwd")
    grad = jax.grad(element_energy, argnums=2)(X, E, q, D, quadrature)
    return r_a, k_a, r_j, k_j, grad


@pytest.mark.parametrize("quadrature", QUADS)
def test_analytic_tangent_matches_jacfwd(quadrature):
    """Random deformed states (|theta| up to 3) of random SPD sections, straight and curved:
    analytic (F26)-(F29) vs jacfwd of (F26); symmetry; r_e = grad of (F23). Together these make
    k_T the Hessian of the energy. Measured: all ~5e-16."""
    X, E, q, D = _batch()
    r_a, k_a, r_j, k_j, grad = _all_paths(X, E, q, D, quadrature)
    for n in range(len(q)):
        assert _rel(k_a[n], k_j[n]) < 1e-12  # the issue asks 1e-8
        assert _rel(k_a[n], k_a[n].T) < 1e-12  # symmetric
        assert _rel(r_a[n], grad[n]) < 1e-12  # r_e = grad Pi_e (F23)
        assert _rel(r_a[n], r_j[n]) < 1e-14


@pytest.mark.parametrize("quadrature", QUADS)
def test_residual_matches_finite_differences_of_energy(quadrature):
    """Central differences of Pi_e with step h = 1e-5 (truncation ~h^2, round-off ~1e-16/h);
    measured 3e-11 relative."""
    X, E, q, D = (np.asarray(a[1]) for a in _batch(2, seed=9))
    h = 1e-5
    fd = np.array(
        [(_energy(X, E, q + h * ei, D, quadrature) - _energy(X, E, q - h * ei, D, quadrature)) / (2 * h)
         for ei in np.eye(12)]
    )  # fmt: skip
    assert _rel(_residual(X, E, q, D, quadrature), fd) < 1e-8


@pytest.mark.parametrize("curved", [False, True])
@pytest.mark.parametrize("quadrature", QUADS)
def test_reference_tangent_has_six_rigid_body_modes(quadrature, curved):
    X, E = _element(np.random.default_rng(10), curved=curved)
    D = _spd(np.random.default_rng(11))
    k = np.asarray(_tangent(X, E, np.zeros(12), D, quadrature))
    w = np.linalg.eigvalsh(k)
    n_zero = int(np.sum(np.abs(w) < 1e-10 * np.abs(w).max()))
    assert n_zero == 6, w
    assert w.min() > -1e-12 * w.max()
    # the rigid modes: translations and infinitesimal rotations (delta u_j = w x X_j, delta theta_j = w)
    for a in np.eye(3):
        np.testing.assert_allclose(k @ np.tile(np.concatenate([a, 0 * a]), 2), 0, atol=1e-12 * w.max())
        rot = np.concatenate([np.cross(a, X[0]), a, np.cross(a, X[1]), a])
        np.testing.assert_allclose(k @ rot, 0, atol=1e-12 * w.max())


@pytest.mark.parametrize("curved", [False, True])
@pytest.mark.parametrize("quadrature", QUADS)
def test_reference_translational_stiffness_is_the_tangent_diagonal(quadrature, curved):
    """The closed-form diagonal (ell sum w N'^2 diag(H0^T D H0)) equals the translational
    diagonal entries of the full tangent at q = 0, straight and curved-twisted elements."""
    rng = np.random.default_rng(7)
    X, E = _element(rng, curved=curved)
    D = _spd(rng)
    k = np.asarray(element_tangent(X, E, np.zeros(12), D, quadrature))
    want = np.diagonal(k).reshape(2, 6)[:, :3]
    got = np.asarray(reference_translational_stiffness(X, E, D, quadrature))
    assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want))


def test_section_forces_and_zeta():
    X, E, q, D = (np.asarray(a[0]) for a in _batch(1, seed=12))
    for zeta in (0.0, 0.5, 0.8):
        S = _forces(X, E, q, D, zeta)
        np.testing.assert_allclose(S, D @ np.asarray(_strains(X, E, q, zeta)), rtol=1e-14)
    zetas, weights = quadrature_rule("full")
    assert np.isclose(sum(weights), 1.0) and np.allclose(zetas, [0.5 - 0.5 / 3**0.5, 0.5 + 0.5 / 3**0.5])
    # the full-quadrature energy is the 2-point Gauss rule of the pointwise energy density
    ell = np.linalg.norm(X[1] - X[0])
    dens = [0.5 * e @ D @ e for e in (np.asarray(_strains(X, E, q, z)) for z in zetas)]
    np.testing.assert_allclose(_energy(X, E, q, D, "full"), ell * 0.5 * sum(dens), rtol=1e-14)


# ---------------------------------------------------------------------------------------------
# transforms


def test_vmap_jit_equal_loop():
    X, E, q, D = _batch(4, seed=13)
    r_b, k_b = jax.jit(jax.vmap(element_residual_and_tangent))(X, E, q, D)
    s_b = jax.jit(jax.vmap(element_section_forces))(X, E, q, D)
    for n in range(4):
        r, k = _kernel(X[n], E[n], q[n], D[n])
        np.testing.assert_allclose(r_b[n], r, rtol=0, atol=1e-14 * np.abs(r).max())
        np.testing.assert_allclose(k_b[n], k, rtol=0, atol=1e-14 * np.abs(k).max())
        np.testing.assert_allclose(s_b[n], _forces(X[n], E[n], q[n], D[n]), rtol=1e-14)


def test_grad_with_respect_to_section_and_geometry():
    """Design sensitivities: d Pi/d D = l eps eps^T / 2 (reduced), and d Pi/d X_e by central
    differences (h = 1e-6)."""
    X, E, q, D = (np.asarray(a[1]) for a in _batch(2, seed=14))
    gD, gX = jax.jit(jax.grad(element_energy, argnums=(3, 0)))(X, E, q, D)
    eps = np.asarray(_strains(X, E, q, 0.5))
    np.testing.assert_allclose(gD, 0.5 * np.linalg.norm(X[1] - X[0]) * np.outer(eps, eps), rtol=1e-13)
    h = 1e-6
    fd = np.zeros((2, 3))
    for j in range(2):
        for i in range(3):
            dX = np.zeros((2, 3))
            dX[j, i] = h
            fd[j, i] = (_energy(X + dX, E, q, D, "reduced") - _energy(X - dX, E, q, D, "reduced")) / (2 * h)
    assert _rel(gX, fd) < 1e-7


def test_analytic_tangent_is_differentiable():
    """jvp of the analytic k_T (through Xi and its coefficients) vs central differences."""
    X, E, q, D = (np.asarray(a[1]) for a in _batch(2, seed=15))
    dq = np.random.default_rng(16).normal(size=12)
    _, dk = jax.jit(lambda q, dq: jax.jvp(lambda q: element_tangent(X, E, q, D), (q,), (dq,)))(q, dq)
    h = 1e-5
    fd = (_tangent(X, E, q + h * dq, D) - _tangent(X, E, q - h * dq, D)) / (2 * h)
    assert _rel(dk, fd) < 1e-7


# ---------------------------------------------------------------------------------------------
# validation


def test_bad_input_raises_value_error():
    X, E = _straight_x()
    q, D = np.zeros(12), np.eye(9)
    with pytest.raises(ValueError, match="quadrature"):
        element_residual(X, E, q, D, quadrature="gauss3")
    with pytest.raises(ValueError, match="method"):
        element_tangent(X, E, q, D, method="fd")
    with pytest.raises(ValueError, match="X_e"):
        element_strains(X[:1], E, q)
    with pytest.raises(ValueError, match="X_e"):
        element_strains(np.zeros((2, 3)), E, q)
    with pytest.raises(ValueError, match="E_e"):
        element_strains(X, 2.0 * E, q)
    with pytest.raises(ValueError, match="q_e"):
        element_strains(X, E, np.zeros(6))
    with pytest.raises(ValueError, match="D"):
        element_energy(X, E, q, np.eye(6))
    with pytest.raises(ValueError, match="D must be symmetric"):
        element_energy(X, E, q, np.triu(np.ones((9, 9))))
    with pytest.raises(ValueError, match="zeta"):
        element_strains(X, E, q, zeta=1.5)
