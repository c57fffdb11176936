"""Tests of beamjax.joints (docs/formulation.md §8, paper §6.2 [P85]–[P91]).

Independent references: ``jax.jacfwd`` of Phi for the closed-form B; scipy's rotations
(``Rotation.from_rotvec`` / ``as_rotvec``, an implementation independent of beamjax.rotation) to
build admissible and forbidden relative motions; closed forms (``sin alpha``) for the constraint
values of forbidden motions; central finite differences for the Hessian term.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from beamjax import joints as J
from beamjax.rotation import exp_map

RNG = np.random.default_rng(20110101)
E_REF = Rotation.from_rotvec([0.3, -0.8, 0.5]).as_matrix()  # a generic reference triad
XA = np.array([1.0, 2.0, -0.5])
ARM = np.array([0.4, -0.3, 0.7])  # XB - XA: joints with a rigid arm
AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
AXIS2 = np.cross(AXIS, [1.0, 0.0, 0.0])
AXIS2 /= np.linalg.norm(AXIS2)
HISTORY = np.array([[0.0, 0.0], [1.0, 0.3], [2.0, 1.2], [3.0, 2.5]])

KW = {
    "spherical": {},
    "hinge": {"axis": AXIS},
    "universal": {"axis": AXIS, "axis2": AXIS2},
    "weld": {},
    "prismatic": {"axis": AXIS},
    "driven_hinge": {"axis": AXIS, "angle_history": HISTORY},
}
N_C = {"spherical": 3, "hinge": 5, "universal": 4, "weld": 6, "prismatic": 5, "driven_hinge": 6}
CASES = [(k, g) for k in J.JOINT_KINDS for g in (False, True)]


def joint(kind, grounded=False):
    return J.make_joint(kind, XA, XA + ARM, E_REF, E_REF, grounded=grounded, **KW[kind])


def rotvec(R):
    """Rotation vector of a rotation matrix (scipy, independent of beamjax.rotation)."""
    return Rotation.from_matrix(np.asarray(R)).as_rotvec()


def R_axis(n, angle):
    return Rotation.from_rotvec(angle * np.asarray(n) / np.linalg.norm(n)).as_matrix()


def random_state(theta_max=2.5):
    th = RNG.normal(size=3)
    th *= RNG.uniform(0.0, theta_max) / np.linalg.norm(th)
    return np.concatenate([RNG.normal(size=3), th])


def states_B_rigid(qA, L_B, arm=ARM, extra_u=np.zeros(3)):
    """qB with rotation L_B and the joint point carried by A: u_B = u_A + (Lambda_A - I) arm + extra."""
    LA = np.asarray(exp_map(qA[3:]))
    uB = qA[:3] + (LA - np.eye(3)) @ arm + extra_u
    return np.concatenate([uB, rotvec(L_B)])


# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind,grounded", CASES)
def test_reference_configuration_and_closed_form_jacobian(kind, grounded):
    """Phi = 0 at the reference; B equals jacfwd of Phi at random states with |theta| <= 2.5."""
    j = joint(kind, grounded)
    assert j.kind == kind and j.n_constraints == N_C[kind] and j.grounded == grounded
    states = [(np.zeros(6), np.zeros(6), 0.0), (random_state(1e-4), random_state(1e-4), 0.5)]
    states += [(random_state(), random_state(), t) for t in RNG.uniform(0.0, 3.5, size=6)]
    states += [(random_state(), np.concatenate([RNG.normal(size=3), [0.0, 2.5, 0.0]]), 2.0)]
    qA, qB, t = (np.stack(x) for x in zip(*states))

    def phi_and_jacfwd(a, b, s):
        f = lambda a, b: (j.constraint(a, b, s),) * 2
        (dA, dB), phi = jax.jacfwd(f, argnums=(0, 1), has_aux=True)(a, b)
        return phi, jnp.concatenate([dA, dB], axis=1)

    phi, B_ad, B = jax.jit(lambda *x: jax.vmap(phi_and_jacfwd)(*x) + (jax.vmap(j.jacobian)(*x),))(qA, qB, t)
    assert phi.shape == (len(states), N_C[kind]) and B.shape == (len(states), N_C[kind], 12)
    np.testing.assert_array_equal(phi[0], 0.0)
    np.testing.assert_allclose(B, B_ad, rtol=0, atol=1e-12)
    if grounded:
        np.testing.assert_array_equal(B[:, :, :6], 0.0)
        np.testing.assert_allclose(phi[3], j.constraint(None, qB[3], t[3]), rtol=0, atol=1e-15)


@pytest.mark.parametrize("grounded", [False, True])
def test_hinge_admissible_and_forbidden_rotations(grounded):
    j = joint("hinge", grounded)
    qA = np.zeros(6) if grounded else random_state()
    LA = np.asarray(exp_map(qA[3:]))
    a_A, b1_A, b2_A = LA @ AXIS, LA @ np.asarray(j.b0[0]), LA @ np.asarray(j.b0[1])
    for alpha in (0.4, -1.7, 2.9, 3.1):  # finite rotations about the current axis: Phi = 0
        qB = states_B_rigid(qA, R_axis(a_A, alpha) @ LA)
        assert np.max(np.abs(j.constraint(qA, qB, 0.0))) < 1e-14
    for alpha in (0.2, 1.3, 2.7):  # about b1_A: a.b2_B = sin(alpha); about b2_A: a.b1_B = -sin(alpha)
        qB = states_B_rigid(qA, R_axis(b1_A, alpha) @ LA)
        np.testing.assert_allclose(j.constraint(qA, qB, 0.0), [0, 0, 0, 0, np.sin(alpha)], atol=1e-14)
        qB = states_B_rigid(qA, R_axis(b2_A, alpha) @ LA)
        np.testing.assert_allclose(j.constraint(qA, qB, 0.0), [0, 0, 0, -np.sin(alpha), 0], atol=1e-14)
    du = np.array([0.01, -0.02, 0.03])  # a translation of the joint point is forbidden
    qB = states_B_rigid(qA, LA, extra_u=du)
    np.testing.assert_allclose(j.constraint(qA, qB, 0.0), np.r_[du, 0, 0], atol=1e-14)


@pytest.mark.parametrize("grounded", [False, True])
def test_spherical_allows_all_rotations(grounded):
    j = joint("spherical", grounded)
    for _ in range(4):
        qA = np.zeros(6) if grounded else random_state()
        qB = states_B_rigid(qA, Rotation.from_rotvec(random_state()[3:]).as_matrix())
        assert np.max(np.abs(j.constraint(qA, qB, 0.0))) < 1e-14
    qB = states_B_rigid(qA, np.eye(3), extra_u=[0.0, 0.05, 0.0])
    np.testing.assert_allclose(j.constraint(qA, qB, 0.0), [0.0, 0.05, 0.0], atol=1e-14)
    qA, qB = random_state(), random_state()  # coincident nodes: Phi = x_B - x_A = u_B - u_A (§8, [P88])
    np.testing.assert_array_equal(J.Spherical(XA, XA, grounded).constraint(qA, qB),
                                  qB[:3] - (0.0 if grounded else qA[:3]))


def test_weld_rows_have_full_rank_for_any_pair_of_triads():
    # B and A meet at 90 degrees (triad_B = triad_A turned about E3). The weld uses one frame, so its
    # B has rank 6; the rows e_i^A . e_j^B - E_i^A . E_j^B with each node's own triad (the literal
    # table of docs/formulation.md §8) would linearize to (E_j^B x E_i^A) . psi, here of rank 1.
    E_B = E_REF @ R_axis([0, 0, 1], np.pi / 2)
    j = J.make_joint("weld", XA, XA, E_REF, E_B)
    assert np.linalg.matrix_rank(np.asarray(j.jacobian(np.zeros(6), np.zeros(6), 0.0))) == 6
    literal = np.stack([np.cross(E_B[:, j], E_REF[:, i]) for i, j in ((1, 2), (2, 0), (0, 1))])
    assert np.linalg.matrix_rank(literal) == 1


@pytest.mark.parametrize("grounded", [False, True])
def test_weld_allows_no_relative_rotation(grounded):
    j = joint("weld", grounded)
    qA = np.zeros(6) if grounded else random_state()
    LA = np.asarray(exp_map(qA[3:]))
    assert np.max(np.abs(j.constraint(qA, states_B_rigid(qA, LA), 0.0))) < 1e-14  # rigid motion
    for i in range(3):  # about e_i of A by alpha: row 3 + i is -sin(alpha), the others 0
        for alpha in (0.3, 2.0):
            qB = states_B_rigid(qA, R_axis(LA @ E_REF[:, i], alpha) @ LA)
            expected = np.zeros(6)
            expected[3 + i] = -np.sin(alpha)
            np.testing.assert_allclose(j.constraint(qA, qB, 0.0), expected, atol=1e-14)
    qB = states_B_rigid(qA, LA, extra_u=[0.02, 0.0, -0.01])
    np.testing.assert_allclose(j.constraint(qA, qB, 0.0), [0.02, 0, -0.01, 0, 0, 0], atol=1e-14)


@pytest.mark.parametrize("grounded", [False, True])
def test_prismatic_allows_sliding_along_its_axis_only(grounded):
    j = joint("prismatic", grounded)
    qA = np.zeros(6) if grounded else random_state()
    LA = np.asarray(exp_map(qA[3:]))
    a_A, b1_A = LA @ AXIS, LA @ np.asarray(j.b0[0])
    for s in (-0.7, 0.05, 2.0):  # slide along the current axis, no relative rotation: Phi = 0
        qB = states_B_rigid(qA, LA, extra_u=s * a_A)
        assert np.max(np.abs(j.constraint(qA, qB, 0.0))) < 1e-14
    qB = states_B_rigid(qA, LA, extra_u=0.3 * a_A + 0.1 * b1_A)  # sideways: row 4 = 0.1
    np.testing.assert_allclose(j.constraint(qA, qB, 0.0), [0, 0, 0, 0.1, 0], atol=1e-14)
    # turning about the axis is forbidden: the weld rows are E2.R E3, E3.R E1, E1.R E2 of the
    # relative rotation R = Lambda_A^T Lambda_B = R(a0, 0.5) (Rodrigues, in numpy)
    qB = states_B_rigid(qA, R_axis(a_A, 0.5) @ LA)
    a = AXIS
    R = (np.cos(0.5) * np.eye(3) + (1 - np.cos(0.5)) * np.outer(a, a)
         + np.sin(0.5) * np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]))
    E1, E2, E3 = E_REF.T
    np.testing.assert_allclose(j.constraint(qA, qB, 0.0),
                               [E2 @ R @ E3, E3 @ R @ E1, E1 @ R @ E2, 0, 0], atol=1e-14)


@pytest.mark.parametrize("grounded", [False, True])
def test_universal_allows_two_rotations(grounded):
    j = joint("universal", grounded)
    qA = np.zeros(6) if grounded else random_state()
    LA = np.asarray(exp_map(qA[3:]))
    a_A = LA @ AXIS
    for alpha, beta in ((0.4, -1.1), (2.5, 1.9)):  # about a_A and about B's own axis b: Phi = 0
        qB = states_B_rigid(qA, R_axis(a_A, alpha) @ LA @ R_axis(AXIS2, beta))
        assert np.max(np.abs(j.constraint(qA, qB, 0.0))) < 1e-14
    n = np.cross(a_A, LA @ AXIS2)  # the blocked rotation: a_A . b_B = -sin(gamma)
    for gamma in (0.3, 1.4):
        qB = states_B_rigid(qA, R_axis(n, gamma) @ LA)
        np.testing.assert_allclose(j.constraint(qA, qB, 0.0), [0, 0, 0, -np.sin(gamma)], atol=1e-14)


@pytest.mark.parametrize("grounded", [False, True])
def test_driven_hinge_follows_its_angle(grounded):
    j = joint("driven_hinge", grounded)
    assert isinstance(J.make_joint("hinge", XA, XA, E_REF, E_REF, axis=AXIS, angle_history=HISTORY),
                      J.DrivenHinge)
    np.testing.assert_allclose([j.angle(t) for t in (0.0, 1.0, 1.5, 2.0, 3.0, 4.0)],
                               [0.0, 0.3, 0.75, 1.2, 2.5, 2.5], atol=1e-15)
    qA = np.zeros(6) if grounded else random_state()
    LA = np.asarray(exp_map(qA[3:]))
    a_A = LA @ AXIS
    for t, phi in ((1.0, 0.3), (2.0, 1.2), (3.0, 2.5)):
        for dphi in (0.0, 0.4, -0.4, 1.5, -2.0):
            qB = states_B_rigid(qA, R_axis(a_A, phi + dphi) @ LA)
            c = np.asarray(j.constraint(qA, qB, t))
            assert np.max(np.abs(c[:5])) < 1e-14  # the hinge rows hold
            assert c[5] == pytest.approx(np.sin(dphi), abs=1e-14)  # = sin(phi_act - phi)
            assert (np.max(np.abs(c)) < 1e-14) == (dphi == 0.0)


@pytest.mark.parametrize("kind,grounded", CASES)
def test_closed_form_hessian_term_equals_autodiff(kind, grounded):
    """hessian_term (closed form, per row kind) equals jax.hessian of w^T Phi, with a rigid arm,
    at the reference, at small and at large rotations; grounded: zero node-A rows/columns."""
    j = joint(kind, grounded)
    states = [(np.zeros(6), np.zeros(6), 0.0), (random_state(1e-4), random_state(1e-4), 0.5)]
    states += [(random_state(), random_state(), t) for t in RNG.uniform(0.0, 3.5, size=4)]
    qA, qB, t = (np.stack(x) for x in zip(*states))
    w = RNG.normal(size=(len(states), N_C[kind]))

    @jax.jit
    @jax.vmap
    def both(a, b, s, ww):
        a_used = jnp.zeros(6) if grounded else a
        ref = jax.hessian(lambda q: ww @ j.constraint(q[:6], q[6:], s))(jnp.concatenate([a_used, b]))
        if grounded:
            ref = ref.at[:6, :].set(0.0).at[:, :6].set(0.0)
        return j.hessian_term(a, b, s, ww), ref

    H, ref = (np.asarray(x) for x in both(qA, qB, t, w))
    for i in range(len(states)):
        np.testing.assert_allclose(H[i], ref[i], rtol=0, atol=1e-13 * max(1.0, np.abs(ref[i]).max()))
        np.testing.assert_allclose(H[i], H[i].T, rtol=0, atol=0)
    if kind == "spherical" and grounded:  # Phi = u_B - const: linear
        assert np.all(H == 0.0)
    else:
        assert np.abs(ref[2:]).max() > 0.1  # not a vacuous comparison


def test_hessian_term_and_full_stiffness_match_finite_differences():
    # hessian_term (closed form): checked on the driven hinge, which has spherical, dot and drive
    # rows, against jax.hessian of w^T Phi and central differences
    j = joint("driven_hinge")
    qA, qB, t = random_state(), random_state(), 1.7
    w = RNG.normal(size=6)
    k, p = 3.0, 2.0
    lam = (w - p * np.asarray(j.constraint(qA, qB, t))) / k  # so that k lambda + p Phi = w

    @jax.jit
    def hessians(jt, a, b):
        return jt.hessian_term(a, b, t, w), J.augmented_lagrangian_terms(jt, a, b, t, lam, k, p, full=True)

    H, (_, K_full, _, B) = hessians(j, qA, qB)
    H, K_full, B = np.asarray(H), np.asarray(K_full), np.asarray(B)
    np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-14)
    H_ad = np.asarray(jax.jit(jax.hessian(lambda q: w @ j.constraint(q[:6], q[6:], t)))(
        np.concatenate([qA, qB])))
    np.testing.assert_allclose(H, H_ad, rtol=0, atol=1e-13 * max(1.0, np.abs(H).max()))
    # central differences of the weighted jacobian B^T w (fixed w)
    q = np.concatenate([qA, qB])
    h = 1e-6
    dq = np.concatenate([h * np.eye(12), -h * np.eye(12)])
    gw = jax.jit(jax.vmap(lambda d: j.jacobian((q + d)[:6], (q + d)[6:], t).T @ w))(dq)
    fd = np.asarray((gw[:12] - gw[12:]) / (2 * h)).T
    np.testing.assert_allclose(H, fd, rtol=0, atol=2e-8 * max(1.0, np.abs(H).max()))
    # the "full" stiffness of (F35): p B^T B + K_lambda with K_lambda = hessian_term(k lambda + p Phi)
    np.testing.assert_allclose(K_full - p * B.T @ B, H, rtol=0, atol=1e-14 * np.abs(K_full).max())
    assert np.abs(H).max() > 1e-2 * np.abs(K_full).max()  # the dropped term is not small here


@pytest.mark.parametrize("kind,grounded", [("spherical", True), ("weld", False)])
def test_augmented_lagrangian_terms_are_derivatives_of_L_c(kind, grounded):
    j = joint(kind, grounded)
    qA, qB, t = random_state(), random_state(), 2.4
    lam = RNG.normal(size=N_C[kind])
    k, p = 3.0e4, 2.0e4

    @jax.jit
    def terms_and_grad(jt, a, b):
        def L_c(q):  # k lambda^T Phi + p/2 Phi^T Phi (F35)
            c = jt.constraint(q[:6], q[6:], t)
            return k * lam @ c + 0.5 * p * c @ c

        return (J.augmented_lagrangian_terms(jt, a, b, t, lam, k, p), jax.grad(L_c)(jnp.concatenate([a, b])),
                jt.constraint(a, b, t))

    (force, K, eq, B), grad_L, phi = jax.tree.map(np.asarray, terms_and_grad(j, qA, qB))
    np.testing.assert_allclose(force, grad_L, rtol=0, atol=1e-10)
    np.testing.assert_allclose(K, p * B.T @ B, rtol=0, atol=1e-14 * np.abs(K).max())
    np.testing.assert_allclose(eq, k * phi, rtol=1e-15, atol=0)
    np.testing.assert_allclose(B, j.jacobian(qA, qB, t), rtol=0, atol=1e-14)


def test_jit_and_vmap_over_states_and_over_stacked_joints():
    qA = np.stack([random_state() for _ in range(5)])
    qB = np.stack([random_state() for _ in range(5)])
    t = np.linspace(0.0, 3.0, 5)
    lam = RNG.normal(size=(5, 6))
    j = joint("driven_hinge")
    kern = jax.jit(jax.vmap(J.augmented_lagrangian_terms, in_axes=(None, 0, 0, 0, 0, None, None)))
    out = kern(j, qA, qB, t, lam, 10.0, 5.0)
    for i in range(5):
        ref = J.augmented_lagrangian_terms(j, qA[i], qB[i], t[i], lam[i], 10.0, 5.0)
        for a, b in zip(out, ref):
            np.testing.assert_allclose(a[i], b, rtol=1e-13, atol=1e-12)
    # a stack of hinges (different axes, arms, grounded=False) vmapped as one pytree
    hinges = [J.Hinge(XA, XA + ARM * s, axis=[s, 1.0, -s]) for s in (0.5, 1.0, 2.0)]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *hinges)
    B = jax.jit(jax.vmap(lambda jt, a, b: jt.jacobian(a, b, 0.0)))(stacked, qA[:3], qB[:3])
    for i, h in enumerate(hinges):
        np.testing.assert_allclose(B[i], h.jacobian(qA[i], qB[i], 0.0), rtol=1e-13, atol=1e-13)

    @eqx.debug.assert_max_traces(max_traces=1)
    def phi(jt, a, b):
        return jt.constraint(a, b, 0.0)

    phi_jit = jax.jit(phi)
    for h in hinges:  # new reference data of one type: no retrace
        np.testing.assert_allclose(phi_jit(h, qA[0], qB[0]), h.constraint(qA[0], qB[0]), atol=1e-14)


def test_grad_through_reference_data_and_history():
    qA, qB = random_state(), random_state()
    # d Phi_sph / d XB = -(Lambda_A - I) (the rigid arm r0 = XB - XA)
    dphi = jax.jacfwd(lambda X: J.Spherical(XA, X).constraint(qA, qB))(jnp.asarray(XA + ARM))
    np.testing.assert_allclose(dphi, np.eye(3) - np.asarray(exp_map(qA[3:])), atol=1e-14)
    # driven row: d Phi_6 / d history angles = -cos(phi_act - phi) * interpolation weights
    j = joint("driven_hinge")
    LA = np.asarray(exp_map(qA[3:]))
    qB = states_B_rigid(qA, R_axis(LA @ AXIS, 1.0) @ LA)
    g = jax.grad(lambda v: J.DrivenHinge(XA, XA + ARM, AXIS, jnp.stack([HISTORY[:, 0], v], 1))
                 .constraint(qA, qB, 1.5)[5])(jnp.asarray(HISTORY[:, 1]))
    np.testing.assert_allclose(g, -np.cos(1.0 - 0.75) * np.array([0, 0.5, 0.5, 0]), atol=1e-13)
    # d Phi_6 / dt = -cos(phi_act - phi) dphi/dt (slope 0.9 rad/s between t = 1 and 2)
    dt = jax.grad(lambda t: j.constraint(qA, qB, t)[5])(1.5)
    assert float(dt) == pytest.approx(-np.cos(0.25) * 0.9, rel=1e-12)


def test_scaling():
    assert float(J.scaling(2.0e9)) == 2.0e9
    assert float(J.scaling(2.0e9, m_node_mean=10.0, beta_prime=4.0e4)) == pytest.approx(2.0004e9, rel=1e-15)
    s = jax.jit(lambda k, m, b: J.scaling(k, m, b))(1.0e3, 2.0, 5.0)  # traced: no value checks
    assert float(s) == 1.01e3
    assert float(jax.grad(lambda b: J.scaling(1.0e3, 2.0, b))(5.0)) == 2.0


ERRORS = [
    (dict(kind="slider"), "kind: expected one of spherical, hinge"),
    (dict(kind="hinge"), "axis: missing"),
    (dict(kind="weld", axis=AXIS), "axis: a weld joint has no axis"),
    (dict(kind="spherical", axis=AXIS), "axis: a spherical joint has no axis"),
    (dict(kind="hinge", axis=[0.0, 0.0, 0.0]), "axis: the axis must be a nonzero vector"),
    (dict(kind="prismatic", axis=[1.0, 0.0]), r"axis: expected .* shape \(3,\)"),
    (dict(kind="hinge", axis=[np.nan, 0.0, 1.0]), "axis: expected finite numbers"),
    (dict(kind="universal", axis=AXIS), "axis2: missing"),
    (dict(kind="universal", axis=AXIS, axis2=AXIS + AXIS2), "axis2: a universal joint needs axis2 "
                                                            "perpendicular"),
    (dict(kind="universal", axis=AXIS, axis2=[0.0, 0.0, 0.0]), "axis2: the axis must be a nonzero"),
    (dict(kind="hinge", axis=AXIS, axis2=AXIS2), "axis2: a hinge joint has no axis2"),
    (dict(kind="driven_hinge", axis=AXIS), "angle_history: missing"),
    (dict(kind="weld", angle_history=HISTORY), "angle_history: a weld joint is not driven"),
    (dict(kind="driven_hinge", axis=AXIS, angle_history=[0.0, 1.0]), r"angle_history: expected a "
                                                                     r"history of shape \(H, 2\)"),
    (dict(kind="driven_hinge", axis=AXIS, angle_history=[[0.0, 0.0], [0.0, 1.0]]),
     "angle_history: the times .* strictly increasing"),
    (dict(kind="weld", triad_A=np.diag([1.0, 1.0, 2.0])), "frame: expected an orthonormal"),
    (dict(kind="weld", triad_A=np.diag([1.0, 1.0, -1.0])), "frame: expected an orthonormal right-handed"),
    (dict(kind="prismatic", axis=AXIS, triad_A=np.eye(2)), r"frame: expected .* shape \(3, 3\)"),
    (dict(kind="weld", triad_A=None), "frame: missing"),
    (dict(kind="spherical", XB=[0.0, 1.0]), r"XB: expected .* shape \(3,\)"),
    (dict(kind="spherical", XA=None), "XA: missing"),
    (dict(kind="spherical", XA=[0.0, np.inf, 0.0]), "XA: expected finite numbers"),
    (dict(kind="spherical", grounded=1), "grounded: expected True or False"),
]


@pytest.mark.parametrize("kwargs,match", ERRORS)
def test_make_joint_errors(kwargs, match):
    args = dict(kind="weld", XA=XA, XB=XA, triad_A=E_REF, triad_B=E_REF) | kwargs
    with pytest.raises(ValueError, match=match):
        J.make_joint(**args)


def test_grounded_joint_needs_no_node_A_data_and_other_errors():
    j = J.make_joint("weld", None, XA, None, E_REF, grounded=True)  # frame from triad_B
    np.testing.assert_array_equal(j.frame, E_REF)
    np.testing.assert_array_equal(j.constraint(None, np.zeros(6), 0.0), 0.0)
    with pytest.raises(ValueError, match=r"weights: expected shape \(6,\)"):
        j.hessian_term(None, np.zeros(6), 0.0, np.ones(5))
    with pytest.raises(ValueError, match=r"lam: expected shape \(6,\)"):
        J.augmented_lagrangian_terms(j, None, np.zeros(6), 0.0, np.ones(3), 1.0, 1.0)
    with pytest.raises(ValueError, match=r"qA, qB: expected nodal states of shape \(6,\)"):
        j.constraint(None, np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="m_node_mean, beta_prime: give both"):
        J.scaling(1.0, m_node_mean=1.0)
    with pytest.raises(ValueError, match="K_diag_mean_translational: expected a finite number > 0"):
        J.scaling(0.0)
    with pytest.raises(ValueError, match="m_node_mean: expected a finite number >= 0"):
        J.scaling(1.0, m_node_mean=-1.0, beta_prime=1.0)
    with pytest.raises(ValueError, match="beta_prime: expected a finite number > 0"):
        J.scaling(1.0, m_node_mean=1.0, beta_prime=np.nan)
    with pytest.raises(ValueError, match=r"K_diag_mean_translational: expected a scalar"):
        J.scaling(np.ones(2))
