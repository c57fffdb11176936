"""The 2-node geometrically exact composite beam element (docs/formulation.md §4-§5, paper §5).

Equation labels (F#) and the paper's equation numbers [P#] refer to docs/formulation.md.

Element data (one element; ``jax.vmap`` over a stack of them):

* ``X_e`` (2, 3): reference node positions (length units, e.g. m).
* ``E_e`` (2, 3, 3): reference nodal triads, ``E_e[j][:, i]`` is ``E_{i+1}`` at node ``j``
  (orthonormal, right-handed; ``E_1`` along the beam axis). A straight element has the same triad
  at both nodes; a curved or twisted beam has different ones.
* ``q_e`` (12,) = ``[u1, theta1, u2, theta2]``: total nodal displacements (length) and total
  rotation vectors (rad), docs/formulation.md §0.
* ``D`` (9, 9): section stiffness ``D_section`` (symmetric PSD) in strain order
  ``[eps, k2, k3, g2, g3, k1, chi2, chi3, chi23]`` (F21), units of ``S = D eps``.

Interpolation (F22): ``N = [1 - zeta, zeta]``, ``N' = [-1, 1]/ell``, ``ell = |X2 - X1|`` (chord);
positions are interpolated from the nodes and the Gauss-point directors are *interpolated nodal
directors* ``e_i = sum_j N_j Lambda(theta_j) E_i^j`` (objective, path independent).

Quadrature: ``"reduced"`` (the paper's one point at ``zeta = 1/2``, weight ``ell``; free of
shear locking) or ``"full"`` (two Gauss points ``zeta = 1/2 -+ 1/(2 sqrt 3)``, weight ``ell/2``;
locks in shear for slender elements).

The strains are evaluated from the displacement and director *changes* (``e_i - E_i =
(Lambda - I) E_i`` with the series-safe ``Lambda - I = c1 S + c2 S^2`` of
:func:`beamjax.rotation.kinematics`) so that no O(1) terms cancel (docs/formulation.md §4,
"Evaluation without cancellation").
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ._util import is_concrete
from .rotation import kinematics, skew, tangent_derivative


def _float(x):
    """``x`` as a JAX array, keeping a floating dtype (float32 stays float32), else float64."""
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(float)

__all__ = [
    "QUADRATURES",
    "TANGENT_METHODS",
    "quadrature_rule",
    "element_strains",
    "element_energy",
    "element_residual",
    "element_tangent",
    "element_residual_and_tangent",
    "element_section_forces",
    "reference_translational_stiffness",
]

QUADRATURES = ("reduced", "full")
TANGENT_METHODS = ("analytic", "jacfwd")

_GAUSS2 = 0.5 / math.sqrt(3.0)


def quadrature_rule(quadrature: str = "reduced"):
    """Gauss points and weights on ``zeta in [0, 1]`` (weights per unit reference length).

    Args:
        quadrature: ``"reduced"`` (1 point, the paper's) or ``"full"`` (2 points).

    Returns:
        (zetas, weights): tuples of Python floats; the element integral is
        ``ell * sum_g weights[g] f(zetas[g])``.
    """
    if quadrature == "reduced":
        return (0.5,), (1.0,)
    if quadrature == "full":
        return (0.5 - _GAUSS2, 0.5 + _GAUSS2), (0.5, 0.5)
    raise ValueError(f"quadrature must be one of {QUADRATURES}, got {quadrature!r}")


def _check_element(X_e, E_e, q_e, D=None):
    """Shape checks (static) and, for concrete inputs, value checks; raise ValueError."""
    for name, x, shape in (("X_e", X_e, (2, 3)), ("E_e", E_e, (2, 3, 3)), ("q_e", q_e, (12,))):
        if jnp.shape(x) != shape:
            raise ValueError(f"{name} must have shape {shape} (one element), got {jnp.shape(x)}")
    if D is not None and jnp.shape(D) != (9, 9):
        raise ValueError(f"D must be the (9, 9) section stiffness, got shape {jnp.shape(D)}")
    if is_concrete(X_e):
        X = np.asarray(X_e, dtype=float)
        if not np.linalg.norm(X[1] - X[0]) > 0.0:
            raise ValueError("X_e: the two reference nodes coincide; element length must be > 0")
    if is_concrete(E_e):
        E = np.asarray(E_e, dtype=float)
        err = np.abs(np.einsum("jki,jkl->jil", E, E) - np.eye(3)).max()
        if not err < 1e-8:
            raise ValueError(
                f"E_e: each nodal triad E_e[j] must be orthonormal (E^T E = I), error {err:.2e}"
            )
    if D is not None and is_concrete(D):
        Dn = np.asarray(D, dtype=float)
        asym = np.abs(Dn - Dn.T).max()
        if not asym <= 1e-10 * max(np.abs(Dn).max(), 1e-300):
            raise ValueError(f"D must be symmetric, max |D - D^T| = {asym:.3e}")


def _check_zeta(zeta):
    if is_concrete(zeta):
        z = float(zeta)
        if not 0.0 <= z <= 1.0:
            raise ValueError(f"zeta must lie in [0, 1] (element parameter), got {z}")


def _check_method(method):
    if method not in TANGENT_METHODS:
        raise ValueError(f"method must be one of {TANGENT_METHODS}, got {method!r}")


# ----------------------------------------------------------------------------------------------
# kinematics


def _nodes(X_e, E_e, q_e):
    """Per-node quantities shared by all Gauss points.

    Returns a dict with ``ell``; ``X0p`` (3,) ``X0' = (X2 - X1)/ell``; ``u`` (2,3);
    ``theta`` (2,3); ``E`` (2,3,3) reference triads; ``dE`` (2,3,3) director changes
    ``(Lambda_j - I) E^j`` (columns i); ``e`` (2,3,3) current nodal directors ``Lambda_j E^j``;
    ``T`` (2,3,3) tangents ``T(theta_j)``; ``coeffs`` the rotation coefficients of each node
    (for ``Xi``).
    """
    X_e = _float(X_e)
    E_e = _float(E_e)
    q = _float(q_e).reshape(2, 6)
    u, theta = q[:, :3], q[:, 3:]
    chord = X_e[1] - X_e[0]
    ell = jnp.sqrt(chord @ chord)
    lam_minus_i, T, coeffs = jax.vmap(kinematics)(theta)
    dE = lam_minus_i @ E_e
    return dict(
        ell=ell,
        X0p=chord / ell,
        u=u,
        theta=theta,
        E=E_e,
        dE=dE,
        e=E_e + dE,
        T=T,
        coeffs=coeffs,
    )


def _diff_dot(A, dA, B, dB):
    """``(A + dA).(B + dB) - A.B`` without forming the O(1) products."""
    return A @ dB + dA @ (B + dB)


def _gauss_point(nodes, zeta):
    """Interpolated fields (F22) and strains (F21) at parameter ``zeta``."""
    ell = nodes["ell"]
    N = jnp.array([1.0 - zeta, zeta], dtype=ell.dtype)
    dN = jnp.array([-1.0, 1.0], dtype=ell.dtype) / ell
    X0p = nodes["X0p"]
    u0p = dN @ nodes["u"]
    x0p = X0p + u0p
    # reference and change of directors and of their derivatives, columns i = E1, E2, E3
    E = jnp.einsum("j,jki->ki", N, nodes["E"])
    Ep = jnp.einsum("j,jki->ki", dN, nodes["E"])
    dE = jnp.einsum("j,jki->ki", N, nodes["dE"])
    dEp = jnp.einsum("j,jki->ki", dN, nodes["dE"])
    E2, E3, E2p, E3p = E[:, 1], E[:, 2], Ep[:, 1], Ep[:, 2]
    d2, d3, d2p, d3p = dE[:, 1], dE[:, 2], dEp[:, 1], dEp[:, 2]
    strains = jnp.stack(
        [
            X0p @ u0p + 0.5 * (u0p @ u0p),  # eps   = (x0'.x0' - X0'.X0')/2
            _diff_dot(X0p, u0p, E3p, d3p),  # k2    = x0'.e3' - X0'.E3'
            _diff_dot(X0p, u0p, E2p, d2p),  # k3    = x0'.e2' - X0'.E2'
            _diff_dot(X0p, u0p, E2, d2),  # g2    = x0'.e2 - X0'.E2
            _diff_dot(X0p, u0p, E3, d3),  # g3    = x0'.e3 - X0'.E3
            _diff_dot(E2p, d2p, E3, d3),  # k1    = e2'.e3 - E2'.E3
            _diff_dot(E2p, d2p, E2p, d2p),  # chi2  = e2'.e2' - E2'.E2'
            _diff_dot(E3p, d3p, E3p, d3p),  # chi3  = e3'.e3' - E3'.E3'
            _diff_dot(E2p, d2p, E3p, d3p),  # chi23 = e2'.e3' - E2'.E3'
        ]
    )
    fields = dict(
        N=N, dN=dN, x0p=x0p, e2=E2 + d2, e3=E3 + d3, e2p=E2p + d2p, e3p=E3p + d3p
    )
    return strains, fields


def element_strains(X_e, E_e, q_e, zeta=0.5):
    """Generalized strains (F21) with the interpolation (F22), paper Eq. (8).

    Args:
        X_e: (2, 3) reference node positions; E_e: (2, 3, 3) reference triads;
        q_e: (12,) ``[u1, theta1, u2, theta2]``; zeta: parameter in [0, 1] (0.5: element centre).

    Returns:
        (9,) ``[eps, k2, k3, g2, g3, k1, chi2, chi3, chi23]`` (dimensionless, 1/length,
        1/length^2 as in (F21)).
    """
    _check_element(X_e, E_e, q_e)
    _check_zeta(zeta)
    return _gauss_point(_nodes(X_e, E_e, q_e), zeta)[0]


def element_section_forces(X_e, E_e, q_e, D, zeta=0.5):
    """Beam forces ``S = D eps`` = ``[N, M2, M3, Q2, Q3, M1, P2, P3, P23]`` at ``zeta`` (paper Eq. 23).

    Args:
        as :func:`element_strains`, plus D: (9, 9) section stiffness.

    Returns:
        (9,) section forces (units of ``D`` times strain).
    """
    _check_element(X_e, E_e, q_e, D)
    _check_zeta(zeta)
    return _float(D) @ _gauss_point(_nodes(X_e, E_e, q_e), zeta)[0]


def element_energy(X_e, E_e, q_e, D, quadrature="reduced"):
    """Strain energy ``Pi_e = ell sum_g w_g eps_g^T D eps_g / 2`` (F23).

    Args:
        X_e (2, 3), E_e (2, 3, 3), q_e (12,), D (9, 9): see the module docstring;
        quadrature: ``"reduced"`` (1 point) or ``"full"`` (2 points).

    Returns:
        scalar energy (units of ``D`` times strain^2 times length).
    """
    _check_element(X_e, E_e, q_e, D)
    zetas, weights = quadrature_rule(quadrature)
    D = _float(D)
    nodes = _nodes(X_e, E_e, q_e)
    energy = 0.0
    for zeta, w in zip(zetas, weights):
        eps = _gauss_point(nodes, zeta)[0]
        energy = energy + 0.5 * w * (eps @ D @ eps)
    return nodes["ell"] * energy


# ----------------------------------------------------------------------------------------------
# residual and tangent (F24)-(F29)


# H of (F24) as an index table into V = [0, x0', e2, e3, e2', e3', 2 e2', 2 e3']: row r, slot s
# of delta phi = [delta x0', delta e2, delta e3, delta e2', delta e3'].
_H_INDEX = np.array(
    [
        [1, 0, 0, 0, 0],  # eps   = x0'.x0' / 2
        [5, 0, 0, 0, 1],  # k2    = x0'.e3'
        [4, 0, 0, 1, 0],  # k3    = x0'.e2'
        [2, 1, 0, 0, 0],  # g2    = x0'.e2
        [3, 0, 1, 0, 0],  # g3    = x0'.e3
        [0, 0, 4, 3, 0],  # k1    = e2'.e3
        [0, 0, 0, 6, 0],  # chi2  = e2'.e2'
        [0, 0, 0, 0, 7],  # chi3  = e3'.e3'
        [0, 0, 0, 5, 4],  # chi23 = e2'.e3'
    ]
)
# G of (F28) as an index table into g = [0, N, Q2, Q3, M3, M2, M1, 2 P2, 2 P3, P23].
_G_INDEX = np.array(
    [
        [1, 2, 3, 4, 5],
        [2, 0, 0, 0, 0],
        [3, 0, 0, 6, 0],
        [4, 0, 6, 7, 9],
        [5, 0, 0, 9, 8],
    ]
)


def _H(f):
    """``H`` of (F24) as (9 strains, 5 slots, 3): ``delta eps = H delta phi``."""
    z = jnp.zeros(3, f["x0p"].dtype)
    x0p, e2, e3, e2p, e3p = f["x0p"], f["e2"], f["e3"], f["e2p"], f["e3p"]
    return jnp.stack([z, x0p, e2, e3, e2p, e3p, 2.0 * e2p, 2.0 * e3p])[_H_INDEX]


def _G_slots(S):
    """The 5x5 slot matrix of ``G`` (F28); ``G = kron(G_slots, I3)`` (symmetric)."""
    Nf, M2, M3, Q2, Q3, M1, P2, P3, P23 = S
    g = jnp.stack([jnp.zeros_like(Nf), Nf, Q2, Q3, M3, M2, M1, 2.0 * P2, 2.0 * P3, P23])
    return g[_G_INDEX]


def _slot_loads(f, S):
    """``H^T S`` (5, 3): the vectors conjugate to ``delta x0', delta e2, delta e3, delta e2',
    delta e3'`` in ``S . delta eps``; the last four are ``(a2, a3, b2, b3)`` of (F29)."""
    Nf, M2, M3, Q2, Q3, M1, P2, P3, P23 = S
    x0p, e2, e3, e2p, e3p = f["x0p"], f["e2"], f["e3"], f["e2p"], f["e3p"]
    return jnp.stack(
        [
            Nf * x0p + M2 * e3p + M3 * e2p + Q2 * e2 + Q3 * e3,
            Q2 * x0p,
            Q3 * x0p + M1 * e2p,
            M3 * x0p + M1 * e3 + 2.0 * P2 * e2p + P23 * e3p,
            M2 * x0p + 2.0 * P3 * e3p + P23 * e2p,
        ]
    )


def _point_forces(nodes, f, S):
    """``B^T H^T S`` (12,) of (F26) at one Gauss point, without forming ``B``.

    With the slot loads ``H^T S = [n, a2, a3, b2, b3]`` and ``c_i^j = N_j a_i + N_j' b_i``
    (F29), ``S . delta eps = sum_j [N_j' n . delta u_j + sum_i c_i^j . delta e_i^j]`` and
    ``c . delta e_i^j = delta theta_j . T_j (e_i^j x c)`` (F25). So ``f_u_j = N_j' n`` and
    ``f_theta_j = T_j m_j`` with ``m_j = sum_i e_i^j x c_i^j``, the argument of ``Xi`` in (F29).

    Returns:
        (r (12,), m (2, 3), (c_2, c_3) each (2, 3)).
    """
    loads = _slot_loads(f, S)
    e_hat = nodes["e"]
    c2 = f["N"][:, None] * loads[1] + f["dN"][:, None] * loads[3]
    c3 = f["N"][:, None] * loads[2] + f["dN"][:, None] * loads[4]
    m = jnp.cross(e_hat[:, :, 1], c2) + jnp.cross(e_hat[:, :, 2], c3)
    f_u = f["dN"][:, None] * loads[0]
    f_t = jnp.einsum("jab,jb->ja", nodes["T"], m)
    return jnp.concatenate([f_u, f_t], axis=1).reshape(12), m, (c2, c3)


def _B_split(f, e_hat, T):
    """``B`` of (F25) split by its nonzero blocks: ``Bu`` (3, 6), the ``delta x0'`` slot on
    ``[u1, u2]``; ``Bt`` (4, 3, 6), the slots ``delta e2, delta e3, delta e2', delta e3'`` on
    ``[theta1, theta2]``: ``[N_j W_2j, N_j W_3j, N_j' W_2j, N_j' W_3j]`` with
    ``W_ij = -skew(e_i^j) T_j^T`` (``delta e_i^j = W_ij delta theta_j``)."""
    N, dN = f["N"], f["dN"]
    skews = jax.vmap(jax.vmap(skew, in_axes=1))(e_hat[:, :, 1:])  # (2 nodes, 2 dirs, 3, 3)
    W = -jnp.einsum("jiab,jcb->jiac", skews, T)
    Bt = jnp.concatenate([N[:, None, None, None] * W, dN[:, None, None, None] * W], axis=1)
    Bt = jnp.concatenate([Bt[0], Bt[1]], axis=2)  # (4, 3, 6)
    eye = jnp.eye(3, dtype=dN.dtype)
    Bu = jnp.concatenate([dN[0] * eye, dN[1] * eye], axis=1)
    return Bu, Bt


def _unsplit(k):
    """(12, 12) from the split ordering [u1, u2, theta1, theta2] to [u1, theta1, u2, theta2]."""
    k = k.reshape(2, 2, 3, 2, 2, 3).transpose(1, 0, 2, 4, 3, 5)
    return k.reshape(12, 12)


def _residual(X_e, E_e, q_e, D, quadrature):
    """(F26) ``r_e = ell sum_g w_g B^T H^T S``."""
    zetas, weights = quadrature_rule(quadrature)
    D = _float(D)
    nodes = _nodes(X_e, E_e, q_e)
    r = jnp.zeros(12, D.dtype)
    for zeta, w in zip(zetas, weights):
        eps, f = _gauss_point(nodes, zeta)
        r = r + w * _point_forces(nodes, f, D @ eps)[0]
    return nodes["ell"] * r


def _analytic(X_e, E_e, q_e, D, quadrature):
    """Residual (F26) and analytic tangent ``k_M + k_G`` (F26)-(F29), sharing all work."""
    zetas, weights = quadrature_rule(quadrature)
    D = _float(D)
    nodes = _nodes(X_e, E_e, q_e)
    ell, e_hat, T = nodes["ell"], nodes["e"], nodes["T"]
    r = jnp.zeros(12, D.dtype)
    k = jnp.zeros((12, 12), D.dtype)
    # (F29) is linear in c, so it is summed over Gauss points and directors first:
    # xi_arg[j] = sum w_g ell e_i^j x c_i^j (= m_j), spin[j] = sum w_g ell skew(c) skew(e_i^j)
    # with skew(c) skew(e) = e c^T - (c . e) I.
    xi_arg = jnp.zeros((2, 3), D.dtype)
    spin = jnp.zeros((2, 3, 3), D.dtype)
    for zeta, w in zip(zetas, weights):
        wl = w * ell
        eps, f = _gauss_point(nodes, zeta)
        S = D @ eps
        r_g, m, cs = _point_forces(nodes, f, S)
        r = r + wl * r_g
        xi_arg = xi_arg + wl * m
        for i, c in zip((1, 2), cs):
            e = e_hat[:, :, i]
            cross_term = (jnp.einsum("ja,jb->jab", e, c)
                          - jnp.sum(c * e, 1)[:, None, None] * jnp.eye(3, dtype=e.dtype))
            spin = spin + wl * cross_term
        # k_M (F26) and ell B^T G B (F27) in the split ordering [u1, u2, theta1, theta2]
        Bu, Bt = _B_split(f, e_hat, T)
        H = _H(f)
        HB = jnp.concatenate([H[:, 0] @ Bu, H[:, 1:].reshape(9, 12) @ Bt.reshape(12, 6)], 1)
        G = _G_slots(S)
        k_uu = jnp.kron(G[0, 0] * jnp.outer(f["dN"], f["dN"]), jnp.eye(3, dtype=D.dtype))
        k_ut = Bu.T @ jnp.einsum("b,bil->il", G[0, 1:], Bt)
        k_tt = Bt.reshape(12, 6).T @ jnp.einsum("ab,bil->ail", G[1:, 1:], Bt).reshape(12, 6)
        k_G = jnp.block([[k_uu, k_ut], [k_ut.T, k_tt]])
        k = k + wl * (HB.T @ D @ HB + k_G)
    k_node = jax.vmap(tangent_derivative)(nodes["theta"], xi_arg, nodes["coeffs"])
    k_node = k_node + T @ spin @ jnp.swapaxes(T, 1, 2)  # K_theta_theta^(j) (F29)
    k = k.at[6:9, 6:9].add(k_node[0]).at[9:12, 9:12].add(k_node[1])
    return r, _unsplit(k)


def element_residual(X_e, E_e, q_e, D, quadrature="reduced"):
    """Internal force vector ``r_e = ell sum_g w_g B^T H^T S`` (F26), paper Eq. (50), (74).

    Equal to ``jax.grad(element_energy)`` with respect to ``q_e`` (F23); the rotational entries
    are conjugate to the total rotation vector increments (``delta w = T^T delta theta``).

    Args:
        X_e (2, 3), E_e (2, 3, 3), q_e (12,), D (9, 9): see the module docstring;
        quadrature: ``"reduced"`` or ``"full"``.

    Returns:
        (12,) ``[f_u1, f_theta1, f_u2, f_theta2]`` (force, moment units).
    """
    _check_element(X_e, E_e, q_e, D)
    quadrature_rule(quadrature)
    return _residual(X_e, E_e, q_e, D, quadrature)


def element_residual_and_tangent(X_e, E_e, q_e, D, quadrature="reduced", method="analytic"):
    """Residual (F26) and tangent stiffness of one element: the kernel vmapped over elements.

    Args:
        X_e (2, 3), E_e (2, 3, 3), q_e (12,), D (9, 9): see the module docstring;
        quadrature: ``"reduced"`` or ``"full"``;
        method: ``"analytic"`` — the paper's ``k_T = k_M + k_G`` (Eqs. 78-81, corrected as
        (F26)-(F29)), with the Gauss-point quantities computed once for both outputs; or
        ``"jacfwd"`` — ``jax.jacfwd`` of the explicit residual (F26).

    Returns:
        (r_e (12,), k_T (12, 12)); ``k_T`` is symmetric (the Hessian of (F23)).
    """
    _check_element(X_e, E_e, q_e, D)
    quadrature_rule(quadrature)
    _check_method(method)
    if method == "analytic":
        return _analytic(X_e, E_e, q_e, D, quadrature)

    def res(q):
        r = _residual(X_e, E_e, q, D, quadrature)
        return r, r

    k, r = jax.jacfwd(res, has_aux=True)(_float(q_e))
    return r, k


def element_tangent(X_e, E_e, q_e, D, quadrature="reduced", method="analytic"):
    """Tangent stiffness ``k_T = d r_e / d q_e`` (12, 12); see :func:`element_residual_and_tangent`.

    ``method="analytic"``: ``k_M + k_G`` (F26)-(F29); ``method="jacfwd"``: ``jax.jacfwd`` of
    (F26). Both agree to round-off.
    """
    return element_residual_and_tangent(X_e, E_e, q_e, D, quadrature, method)[1]


def reference_translational_stiffness(X_e, E_e, D, quadrature="reduced"):
    """Diagonal of the translational blocks of ``k_T`` at the reference state (q = 0), (2, 3).

    At q = 0 the section forces vanish, so ``k_T = k_M`` (F26) and its ``u_a u_a`` block is
    ``ell sum_g w_g N_a'^2 H_0^T D H_0`` with ``H_0`` (9, 3) the ``delta x0'`` column of ``H``
    (F24): the diagonal costs one 9x9 quadratic form per Gauss point, not a 12x12 tangent (the
    scaling of the augmented Lagrangian, docs/formulation.md §8, needs only this).

    Args:
        X_e (2, 3), E_e (2, 3, 3), D (9, 9): see the module docstring; quadrature as
        :func:`element_residual`.

    Returns:
        (2, 3): ``k_T[u_a, u_a]`` diagonal entries per node (force/length).
    """
    zetas, weights = quadrature_rule(quadrature)
    D = _float(D)
    nodes = _nodes(X_e, E_e, jnp.zeros(12, D.dtype))
    out = jnp.zeros((2, 3), D.dtype)
    for zeta, w in zip(zetas, weights):
        _, f = _gauss_point(nodes, zeta)
        H0 = _H(f)[:, 0]  # (9, 3)
        quad = jnp.sum(H0 * (D @ H0), axis=0)  # diag(H0^T D H0)
        out = out + w * nodes["ell"] * (f["dN"] ** 2)[:, None] * quad[None, :]
    return out
