"""Inertia kernels (beamjax/inertia.py): docs/formulation.md §5 (F30), paper [P47], [P57], [P59], [P84]."""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from beamjax import inertia as ine
from beamjax.rotation import exp_map, tangent

RNG = np.random.default_rng(7)


def _spd(rng, scale=1.0):
    A = rng.normal(size=(3, 3))
    return scale * (A @ A.T + np.eye(3))


def _rotation_matrix(rng):
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


J_RAND = jnp.asarray(_spd(RNG))
# jitted kernels: one compilation per kernel instead of op-by-op dispatch
force = jax.jit(ine.rotational_inertia_force)
tangents = jax.jit(ine.rotational_inertia_tangents)
STATES = [
    tuple(jnp.asarray(RNG.normal(size=3) * s) for s in (scale, 1.3, 0.7))
    for scale in (0.0, 1e-4, 0.6, 1.7, 2.9)  # |theta| = 0, 3e-4, 0.33, 1.8 (series), 5.1 (closed form)
]


# ---------------------------------------------------------------------------------------------
# translational mass
# ---------------------------------------------------------------------------------------------


def test_translational_mass_numbers():
    c = ine.translational_mass(3.0, 2.0)
    np.testing.assert_allclose(c, [[2.0, 1.0], [1.0, 2.0]], rtol=0, atol=1e-15)  # m ell/6 = 1
    cl = ine.translational_mass(3.0, 2.0, lumped=True)
    np.testing.assert_allclose(cl, [[3.0, 0.0], [0.0, 3.0]], rtol=0, atol=1e-15)


def test_translational_mass_is_shape_function_integral():
    # consistent c_ab = int_0^ell m N_a N_b ds, N = [1 - s/ell, s/ell], by 2-point Gauss (exact)
    m, ell = 1.7, 0.35
    g = 0.5 + np.array([-1, 1]) / (2 * np.sqrt(3))
    N = np.stack([1 - g, g])  # (2, 2): N[a, gauss point]
    ref = m * ell * 0.5 * N @ N.T
    np.testing.assert_allclose(ine.translational_mass(m, ell), ref, rtol=1e-14)


def test_translational_kinetic_energy_exact_for_linear_velocity():
    m, ell = 2.3, 0.8
    v = RNG.normal(size=(2, 3))
    # exact 1/2 int m |v(s)|^2 ds with v(s) linear: Simpson's rule is exact for quadratics
    mid = 0.5 * (v[0] + v[1])
    exact = 0.5 * m * ell / 6 * (v[0] @ v[0] + 4 * mid @ mid + v[1] @ v[1])
    np.testing.assert_allclose(ine.translational_kinetic_energy(m, ell, jnp.asarray(v)), exact, rtol=1e-14)
    # a rigid translation: both variants give 1/2 m ell |v|^2
    vr = jnp.asarray(np.tile(v[0], (2, 1)))
    for lumped in (False, True):
        np.testing.assert_allclose(
            ine.translational_kinetic_energy(m, ell, vr, lumped), 0.5 * m * ell * v[0] @ v[0], rtol=1e-14
        )


def test_translational_mass_validation():
    with pytest.raises(ValueError, match="lumped"):
        ine.translational_mass(1.0, 1.0, lumped="yes")
    with pytest.raises(ValueError, match="m = "):
        ine.translational_mass(-1.0, 1.0)
    with pytest.raises(ValueError, match="ell = "):
        ine.translational_mass(1.0, 0.0)


# ---------------------------------------------------------------------------------------------
# rotational inertia force (F30)
# ---------------------------------------------------------------------------------------------


def test_torque_free_gyroscopic_closed_form():
    # J = diag(1,2,3), Omega = (0.1, 0, 2) at theta = 0: T = I, f = Omega x J Omega = (0, -0.4, 0)
    J = jnp.diag(jnp.array([1.0, 2.0, 3.0]))
    om = jnp.array([0.1, 0.0, 2.0])
    f = ine.rotational_inertia_force(J, jnp.zeros(3), om, jnp.zeros(3))
    np.testing.assert_allclose(f, [0.0, 2 * 0.1 - 0.1 * 6.0, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(f, jnp.cross(om, J @ om), atol=1e-15)
    # the torque-free Euler equations give Omega_dot = -J^-1 (Omega x J Omega) = (0, 0.2, 0):
    # with that acceleration (theta_ddot = Omega_dot at theta = 0) the inertia force vanishes
    f0 = ine.rotational_inertia_force(J, jnp.zeros(3), om, jnp.array([0.0, 0.2, 0.0]))
    np.testing.assert_allclose(f0, 0.0, atol=1e-15)


@pytest.mark.parametrize("k", [0, 1, 2])
@pytest.mark.parametrize("angle", [0.0, 0.4, 2.5, 5.0])
def test_steady_spin_about_principal_axis_has_zero_inertia_force(k, angle):
    # a rigid body (PointMass) spinning at constant rate about a principal axis n: theta = angle n,
    # theta_dot = w n, theta_ddot = 0; then T n = n, Omega = w n, J Omega || n => f = 0
    R = _rotation_matrix(np.random.default_rng(k))
    J = jnp.asarray(R @ np.diag([1.0, 2.0, 3.0]) @ R.T)
    n = jnp.asarray(R[:, k])
    w = 3.7
    body = ine.PointMass(("beam", 0), 2.5, J)
    q = jnp.concatenate([jnp.array([0.3, -0.2, 0.1]), angle * n])
    v = jnp.concatenate([jnp.array([1.0, 2.0, 3.0]), w * n])  # constant translational velocity
    f = body.inertia_force(q, v, jnp.zeros(6))
    np.testing.assert_allclose(f, 0.0, atol=1e-13)
    # a spin about a non-principal axis is not force free
    m = jnp.asarray((R[:, 0] + R[:, 1]) / np.sqrt(2))
    f = ine.rotational_inertia_force(J, angle * m, w * m, jnp.zeros(3))
    assert jnp.linalg.norm(f) > 1.0


@jax.jit
def _spatial_euler_moment(th0, td, tdd):
    """omega, omega_dot from d/dt of Lambda(theta(t)); m = J_s omega_dot + omega x J_s omega."""

    def Lam(t):
        return exp_map(th0 + td * t + 0.5 * tdd * t * t)

    def omega(t):  # spatial angular velocity: skew(omega) = Lambda_dot Lambda^T
        L, Ld = jax.jvp(Lam, (t,), (1.0,))
        W = Ld @ L.T
        return jnp.array([W[2, 1], W[0, 2], W[1, 0]])

    w, w_dot = jax.jvp(omega, (0.0,), (1.0,))
    L0 = exp_map(th0)
    Js = L0 @ J_RAND @ L0.T  # spatial inertia
    return Js @ w_dot + jnp.cross(w, Js @ w)


@pytest.mark.parametrize("state", range(len(STATES)))
def test_force_equals_spatial_euler_equation(state):
    """Independent route (no Xi): f = T m_spatial, from delta theta . f = delta w . m_spatial."""
    th0, td, tdd = STATES[state]
    m_spatial = _spatial_euler_moment(th0, td, tdd)
    f = force(J_RAND, th0, td, tdd)
    np.testing.assert_allclose(f, tangent(th0) @ m_spatial, rtol=1e-12, atol=1e-12)
    # virtual work with delta w = T^T delta theta for a random delta theta
    dtheta = jnp.asarray(RNG.normal(size=3))
    np.testing.assert_allclose(dtheta @ f, (tangent(th0).T @ dtheta) @ m_spatial, rtol=1e-12, atol=1e-12)


@jax.jit
def _lagrange_rot(th, td, tdd):
    K = lambda a, b: ine.rotational_kinetic_energy(J_RAND, a, b)
    p = jax.grad(K, 1)
    lagrange = jax.jacfwd(p, 0)(th, td) @ td + jax.jacfwd(p, 1)(th, td) @ tdd - jax.grad(K, 0)(th, td)
    return lagrange, jax.grad(K, 0)(th, td) @ td + p(th, td) @ tdd


@pytest.mark.parametrize("state", range(len(STATES)))
def test_force_is_euler_lagrange_of_kinetic_energy(state):
    # f = d/dt dK/d theta_dot - dK/d theta, K = 1/2 Omega^T J Omega
    th, td, tdd = STATES[state]
    lagrange, dK = _lagrange_rot(th, td, tdd)
    f = force(J_RAND, th, td, tdd)
    np.testing.assert_allclose(f, lagrange, rtol=1e-11, atol=1e-12)
    # power balance: dK/dt = theta_dot . f
    np.testing.assert_allclose(td @ f, dK, rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("state", range(len(STATES)))
def test_full_tangents_match_central_differences(state):
    th, td, tdd = STATES[state]
    K, C, M = tangents(J_RAND, th, td, tdd)
    h = 1e-6
    args = [th, td, tdd]
    for which, tan in enumerate((K, C, M)):
        fd = np.zeros((3, 3))
        for i in range(3):
            e = jnp.zeros(3).at[i].set(h)
            plus, minus = list(args), list(args)
            plus[which] = args[which] + e
            minus[which] = args[which] - e
            fd[:, i] = (force(J_RAND, *plus) - force(J_RAND, *minus)) / (2 * h)
        np.testing.assert_allclose(tan, fd, rtol=1e-7, atol=1e-7 * float(jnp.max(jnp.abs(tan))))
    # d f / d theta_ddot is exactly the paper's iteration mass T^T J T
    np.testing.assert_allclose(M, ine.rotational_iteration_mass(J_RAND, th), rtol=1e-14, atol=1e-14)


_JACFWD_TANGENTS = jax.jit(jax.jacfwd(ine.rotational_inertia_force, argnums=(1, 2, 3)))


@pytest.mark.parametrize("state", range(len(STATES)))
def test_closed_form_tangents_equal_jacfwd(state):
    """The closed-form K, C, M equal jax.jacfwd of the force to round-off (an independent route:
    autodiff through T, Xi and the coefficients' series / closed forms)."""
    th, td, tdd = STATES[state]
    for mine, ref in zip(tangents(J_RAND, th, td, tdd), _JACFWD_TANGENTS(J_RAND, th, td, tdd)):
        np.testing.assert_allclose(mine, ref, rtol=0, atol=1e-13 * float(jnp.max(jnp.abs(ref))))


@pytest.mark.parametrize("state", range(len(STATES)))
def test_iteration_mass_symmetric_positive_definite(state):
    th = STATES[state][0]
    M = np.asarray(ine.rotational_iteration_mass(J_RAND, th))
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * np.abs(M).max())
    T = np.asarray(tangent(th))
    ev = np.linalg.eigvalsh(M)
    # PD, and bounded below by lambda_min(J) sigma_min(T)^2
    assert ev.min() >= 0.999 * np.linalg.eigvalsh(J_RAND).min() * np.linalg.svd(T)[1].min() ** 2 > 0


@pytest.mark.parametrize("alpha", [0.0, 0.3, 1.9, 3.0, -4.5])
def test_kinetic_energy_fixed_axis(alpha):
    # rotation about a fixed axis n: theta = alpha n, theta_dot = w n => T n = n, K = 1/2 w^2 n^T J n
    n = jnp.asarray(RNG.normal(size=3))
    n = n / jnp.linalg.norm(n)
    w = 2.2
    np.testing.assert_allclose(tangent(alpha * n) @ n, n, rtol=1e-14, atol=1e-15)
    K = ine.rotational_kinetic_energy(J_RAND, alpha * n, w * n)
    np.testing.assert_allclose(K, 0.5 * w**2 * n @ J_RAND @ n, rtol=1e-13)


def test_reference_inertia_is_material_inertia_rotated():
    # J_ref = E J_mat E^T: 1/2 Omega^T J_ref Omega with Omega along E_1 gives 1/2 w^2 J_mat[0,0]
    E = jnp.asarray(_rotation_matrix(RNG))
    J_mat = jnp.diag(jnp.array([263.18, 131.59, 131.59]))  # docs/formulation.md (material sets) box, kg m
    J_ref = ine.reference_inertia(J_mat, E)
    np.testing.assert_allclose(E[:, 0] @ J_ref @ E[:, 0], 263.18, rtol=1e-14)
    np.testing.assert_allclose(E[:, 1] @ J_ref @ E[:, 2], 0.0, atol=1e-12)


def test_rotational_kernels_jit_vmap_grad():
    ths, tds, tdds = (jnp.stack(x) for x in zip(*STATES))
    f_batch = jax.jit(jax.vmap(ine.rotational_inertia_force, in_axes=(None, 0, 0, 0)))(J_RAND, ths, tds, tdds)
    M_batch = jax.jit(jax.vmap(ine.rotational_iteration_mass, in_axes=(None, 0)))(J_RAND, ths)
    for i, (th, td, tdd) in enumerate(STATES):
        np.testing.assert_allclose(f_batch[i], force(J_RAND, th, td, tdd), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(M_batch[i], tangents(J_RAND, th, td, tdd)[2], rtol=1e-13)

    @jax.jit
    def grads(J, th, td, tdd):
        gJ = jax.grad(ine.rotational_kinetic_energy)(J, th, td)
        gth = jax.grad(lambda t: ine.rotational_inertia_force(J, t, td, tdd)[1])(th)
        return gJ, gth

    th, td, tdd = STATES[3]
    gJ, gth = grads(J_RAND, th, td, tdd)
    om = tangent(th) @ td
    np.testing.assert_allclose(gJ, 0.5 * jnp.outer(om, om), rtol=1e-13)  # dK/dJ = 1/2 Omega Omega^T
    np.testing.assert_allclose(gth, tangents(J_RAND, th, td, tdd)[0][1], rtol=1e-12)  # row of K


# ---------------------------------------------------------------------------------------------
# nodes, point masses
# ---------------------------------------------------------------------------------------------


@jax.jit
def _body_kernels(body, q, v, a):
    return (
        body.inertia_force(q, v, a),
        body.inertia_force(q, v, jnp.zeros(6)),
        body.iteration_mass(q),
        body.inertia_tangents(q, v, a),
        body.kinetic_energy(q, v),
    )


def test_point_mass_force_mass_and_energy():
    J = jnp.asarray(_spd(RNG, 0.5))
    body = ine.PointMass(("arm", -1), 4.0, J)
    q, v, a = (jnp.asarray(RNG.normal(size=6)) for _ in range(3))
    f, f_gyr, M, (Kt, Ct, Mt), T = _body_kernels(body, q, v, a)
    np.testing.assert_allclose(f[:3], 4.0 * a[:3], rtol=1e-15)
    np.testing.assert_allclose(f[3:], force(J, q[3:], v[3:], a[3:]), rtol=1e-14)
    np.testing.assert_allclose(Mt, M, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(M[:3, :3], 4.0 * np.eye(3), atol=0)
    np.testing.assert_allclose(Kt[:, :3], 0.0, atol=0)  # nothing depends on u
    np.testing.assert_allclose(Ct[:, :3], 0.0, atol=0)  # nor on u_dot
    for mine, ref in zip((Kt, Ct, Mt),
                         jax.jacfwd(ine.node_inertia_force, argnums=(2, 3, 4))(4.0, J, q, v, a)):
        np.testing.assert_allclose(mine, ref, rtol=0, atol=1e-13 * float(jnp.max(jnp.abs(ref))))
    # f = M a + f_gyr(a = 0): the inertia force is affine in the acceleration
    np.testing.assert_allclose(f, M @ a + f_gyr, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(T, 2.0 * v[:3] @ v[:3] + ine.rotational_kinetic_energy(J, q[3:], v[3:]),
                               rtol=1e-14)
    assert body.at == ("arm", -1)
    point = ine.PointMass(("arm", -1), 1.5)  # same static fields: no recompilation
    f_point = _body_kernels(point, q, v, a)[0]
    np.testing.assert_allclose(f_point, jnp.concatenate([1.5 * a[:3], jnp.zeros(3)]), atol=0)


def test_point_mass_validation():
    with pytest.raises(ValueError, match="mass"):
        ine.PointMass(("b", 0), -1.0)
    with pytest.raises(ValueError, match="mass must be a scalar"):
        ine.PointMass(("b", 0), [1.0, 2.0])
    with pytest.raises(ValueError, match="inertia must have shape"):
        ine.PointMass(("b", 0), 1.0, jnp.eye(2))
    with pytest.raises(ValueError, match="inertia must be symmetric"):
        ine.PointMass(("b", 0), 1.0, jnp.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]]))
    with pytest.raises(ValueError, match="inertia must be positive semi-definite"):
        ine.PointMass(("b", 0), 1.0, jnp.diag(jnp.array([1.0, -1.0, 1.0])))
    with pytest.raises(ValueError, match="at = "):
        ine.PointMass("b", 1.0)


def test_point_mass_is_a_differentiable_pytree():
    J = jnp.asarray(_spd(RNG))
    q, v = jnp.asarray(RNG.normal(size=6)), jnp.asarray(RNG.normal(size=6))

    @jax.jit
    def energy(body):
        return body.kinetic_energy(q, v)

    body = ine.PointMass(("b", 0), 2.0, J)
    g = jax.grad(energy)(body)
    np.testing.assert_allclose(g.mass, 0.5 * v[:3] @ v[:3], rtol=1e-14)
    om = tangent(q[3:]) @ v[3:]
    np.testing.assert_allclose(g.inertia, 0.5 * jnp.outer(om, om), rtol=1e-13)
    # vmap over a stack of bodies (traced fields skip the value checks)
    bodies = jax.vmap(lambda m: ine.PointMass(("b", 0), m, J))(jnp.array([1.0, 2.0]))
    e = jax.vmap(energy)(bodies)
    np.testing.assert_allclose(e[1] - e[0], 0.5 * v[:3] @ v[:3], rtol=1e-13)


# ---------------------------------------------------------------------------------------------
# elements
# ---------------------------------------------------------------------------------------------


def _element(rng):
    X_e = jnp.asarray([[0.2, -0.1, 0.3], [1.1, 0.5, 0.7]])
    E0 = _rotation_matrix(rng)
    E_e = jnp.asarray(np.stack([E0, _rotation_matrix(rng)]))
    q, v, a = (jnp.asarray(rng.normal(size=12)) for _ in range(3))
    return X_e, E_e, q, v, a


@partial(jax.jit, static_argnums=7)
def _element_kernels(X_e, E_e, q, v, a, m, J, lumped):
    return (
        ine.element_inertia_force(X_e, E_e, q, v, a, m, J, lumped),
        ine.element_inertia_force(X_e, E_e, q, v, jnp.zeros(12), m, J, lumped),
        ine.element_iteration_mass(X_e, E_e, q, m, J, lumped),
    )


@jax.jit
def _element_derivatives(X_e, E_e, q, v, a, m, J):
    T = lambda qq, vv: ine.element_kinetic_energy(X_e, E_e, qq, vv, m, J)
    p = jax.grad(T, 1)
    lagrange = jax.jacfwd(p, 0)(q, v) @ v + jax.jacfwd(p, 1)(q, v) @ a - jax.grad(T, 0)(q, v)
    vt = jnp.concatenate([v[:3], jnp.zeros(3), v[:3], jnp.zeros(3)])  # rigid translation
    return ine.element_inertia_tangents(X_e, E_e, q, v, a, m, J), lagrange, T(q, vt)


@pytest.mark.parametrize("lumped", [False, True])
def test_element_inertia_force_assembles_node_kernels(lumped):
    rng = np.random.default_rng(3)
    X_e, E_e, q, v, a = _element(rng)
    m, J = 787.56, jnp.diag(jnp.array([263.18, 131.59, 131.59]))
    ell = float(jnp.linalg.norm(X_e[1] - X_e[0]))
    f, f_gyr, M = _element_kernels(X_e, E_e, q, v, a, m, J, lumped)
    c = np.asarray(ine.translational_mass(m, ell, lumped))
    np.testing.assert_allclose(f[0:3], c[0, 0] * a[0:3] + c[0, 1] * a[6:9], rtol=1e-13)
    np.testing.assert_allclose(f[6:9], c[1, 0] * a[0:3] + c[1, 1] * a[6:9], rtol=1e-13)
    for j in range(2):
        Jj = E_e[j] @ J @ E_e[j].T
        s = slice(6 * j + 3, 6 * j + 6)
        np.testing.assert_allclose(f[s], 0.5 * ell * force(Jj, q[s], v[s], a[s]), rtol=1e-12)
    # iteration mass symmetric PD; f affine in a
    scale = float(jnp.max(jnp.abs(M)))
    np.testing.assert_allclose(M, M.T, atol=1e-12 * scale)
    np.testing.assert_allclose(f, M @ a + f_gyr, rtol=1e-11, atol=1e-11 * scale)
    assert np.all(np.linalg.eigvalsh(np.asarray(M)) > 0)
    np.testing.assert_allclose(np.asarray(M)[np.ix_([0, 6], [0, 6])].sum(), m * ell, rtol=1e-14)  # total mass
    assert np.all(np.asarray(M)[:3, 3:6] == 0) and np.all(np.asarray(M)[3:6, 9:12] == 0)
    if not lumped:
        (Kt, Ct, Mt), lagrange, T_rigid = _element_derivatives(X_e, E_e, q, v, a, m, J)
        np.testing.assert_allclose(Mt, M, rtol=1e-12, atol=1e-12 * scale)  # M = d f / d a exactly
        # the structured tangents equal jax.jacfwd of the whole element inertia force
        full = jax.jacfwd(ine.element_inertia_force, argnums=(2, 3, 4))(X_e, E_e, q, v, a, m, J)
        for mine, ref in zip((Kt, Ct, Mt), full):
            np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-12 * float(jnp.max(jnp.abs(ref))))
        assert float(jnp.max(jnp.abs(Kt))) > 1.0 and float(jnp.max(jnp.abs(Ct))) > 1.0  # dropped by the paper
        # Lagrange's equations of the element kinetic energy reproduce the element inertia force
        np.testing.assert_allclose(f, lagrange, rtol=1e-10, atol=1e-10 * scale)
        np.testing.assert_allclose(T_rigid, 0.5 * m * ell * v[:3] @ v[:3], rtol=1e-13)


def test_element_kernels_vmap_jit_and_shape_errors():
    rng = np.random.default_rng(5)
    els = [_element(rng) for _ in range(3)]
    stack = [jnp.stack(x) for x in zip(*els)]
    m = jnp.array([1.0, 2.0, 3.0])
    J = jnp.asarray(np.stack([_spd(rng) for _ in range(3)]))
    fb = jax.jit(jax.vmap(ine.element_inertia_force))(*stack, m, J)
    Mb = jax.jit(jax.vmap(ine.element_iteration_mass))(stack[0], stack[1], stack[2], m, J)
    f1, M1 = jax.jit(ine.element_inertia_force), jax.jit(ine.element_iteration_mass)
    for i in range(3):
        X_e, E_e, q, v, a = els[i]
        np.testing.assert_allclose(fb[i], f1(X_e, E_e, q, v, a, m[i], J[i]), rtol=1e-13)
        np.testing.assert_allclose(Mb[i], M1(X_e, E_e, q, m[i], J[i]), rtol=1e-13)
    X_e, E_e, q, v, a = els[0]
    with pytest.raises(ValueError, match="q_e must have shape"):
        ine.element_inertia_force(X_e, E_e, q[:6], v, a, 1.0, J[0])
    with pytest.raises(ValueError, match="J must have shape"):
        ine.element_iteration_mass(X_e, E_e, q, 1.0, jnp.eye(2))
    # gradient of the kinetic energy with respect to the mass per length: T_u / m
    g = jax.jit(jax.grad(lambda mm: ine.element_kinetic_energy(X_e, E_e, q, v, mm, J[0])))(2.0)
    ell = jnp.linalg.norm(X_e[1] - X_e[0])
    np.testing.assert_allclose(
        g, ine.translational_kinetic_energy(1.0, ell, jnp.stack([v[:3], v[6:9]])), rtol=1e-13
    )
