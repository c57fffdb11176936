"""Inertia kernels: element mass, inertia forces, their tangents, point masses (docs/formulation.md §5).

Equation labels (F#) and the paper's equation numbers [P#] refer to docs/formulation.md.

Pure per-node / per-element kernels; the model ``jax.vmap``s them over nodes and elements.

Rotational inertia of one node (F30), paper [P47], [P57]: with ``T = T(theta)`` (F16),
``Omega = T theta_dot`` (material angular velocity) and ``T_dot theta_dot = Xi(theta; theta_dot)
theta_dot`` (F18),

    f_theta = T^T [ J (T theta_ddot + T_dot theta_dot) + Omega x (J Omega) ]

is the generalized inertia force conjugate to ``delta theta`` (``delta theta . f_theta =
delta Theta . (J Omega_dot + Omega x J Omega)``, ``delta Theta = T delta theta``). ``J`` (3, 3) is the
inertia tensor expressed in the **global reference basis**: for a material (section-frame) tensor
``J_mat`` and the node's reference triad ``E`` (columns ``E_1, E_2, E_3``), ``J = E J_mat E^T``
(:func:`reference_inertia`). It is also the Euler-Lagrange force ``d/dt dK/d theta_dot - dK/d theta``
of the kinetic energy ``K = 1/2 Omega^T J Omega`` (tested).

Element discretisation (docs/formulation.md §5): translational mass consistent
``M^uu_e = m ell/6 [[2, 1], [1, 2]] (x) I_3`` or lumped ``m ell/2 I``; rotational inertia lumped at
the nodes, node ``j`` receiving ``ell/2 f_theta(J_j, theta_j, theta_dot_j, theta_ddot_j)`` with
``J_j = E_j J_mat E_j^T``. The pole is the mass centre, so there is no ``u``-``theta`` coupling.

Iteration mass (paper [P59], the paper's choice): ``M_j = diag(., ell/2 T_j^T J_j T_j)``; the
centrifugal and gyroscopic tangents ``d f/d q`` and ``d f/d q_dot`` are dropped from the iteration
matrix but the forces stay in the residual. The full tangents are available in closed form
(``*_tangents``, equal to ``jax.jacfwd`` of the forces to round-off); ``d f/d theta_ddot``
equals the iteration mass exactly.

Units: ``m`` mass per length (kg/m), ``J`` rotary inertia per length (kg m) for beams; ``mass``
(kg) and ``inertia`` (kg m^2) for a :class:`PointMass`; forces in N (per unit length for the
section-level kernels), moments in N m.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import equinox as eqx

from ._util import is_concrete
from .rotation import (kinematics, second_coefficients, skew, tangent, tangent_derivative,
                       tangent_derivative_rate, tangent_second_derivative)

__all__ = [
    "reference_inertia",
    "translational_mass",
    "translational_kinetic_energy",
    "rotational_inertia_force",
    "rotational_inertia_tangents",
    "rotational_iteration_mass",
    "rotational_kinetic_energy",
    "node_inertia_force",
    "node_inertia_tangents",
    "node_iteration_mass",
    "node_kinetic_energy",
    "element_inertia_force",
    "element_inertia_tangents",
    "element_iteration_mass",
    "element_kinetic_energy",
    "PointMass",
]


def _check_lumped(lumped):
    if not isinstance(lumped, (bool, np.bool_)):
        raise ValueError(f"lumped must be a Python bool (True: lumped, False: consistent), got {lumped!r}")


def _check_shape(name, x, shape):
    if jnp.shape(x) != shape:
        raise ValueError(f"{name} must have shape {shape}, got {jnp.shape(x)}")


# ----------------------------------------------------------------------------------------------
# translational (per element)
# ----------------------------------------------------------------------------------------------


def translational_mass(m, ell, lumped=False):
    """Coefficients ``c`` (2, 2) of the element translational mass ``M^uu_e = c (x) I_3`` (§5, [P84]).

    Consistent: ``c = m ell / 6 [[2, 1], [1, 2]]`` (``int N_a N_b m ds`` with linear ``N``); lumped:
    ``c = m ell / 2 I``. Both give the total mass ``sum(c) = m ell``.

    Args:
        m: () mass per unit length (kg/m).
        ell: () element length (m).
        lumped: static Python bool.

    Returns:
        (2, 2) array (kg).
    """
    _check_lumped(lumped)
    m = jnp.asarray(m, dtype=float)
    ell = jnp.asarray(ell, dtype=float)
    if is_concrete(m) and jnp.ndim(m) == 0 and float(m) < 0:
        raise ValueError(f"m = {float(m)} is invalid: mass per length must be >= 0")
    if is_concrete(ell) and jnp.ndim(ell) == 0 and float(ell) <= 0:
        raise ValueError(f"ell = {float(ell)} is invalid: element length must be > 0")
    pattern = jnp.eye(2) / 2.0 if lumped else jnp.array([[2.0, 1.0], [1.0, 2.0]]) / 6.0
    return m * ell * pattern


def translational_kinetic_energy(m, ell, u_dot_e, lumped=False):
    """``1/2 sum_ab c_ab u_dot_a . u_dot_b`` of one element, ``c`` = :func:`translational_mass`.

    Args:
        m: () mass per length (kg/m); ell: () element length (m).
        u_dot_e: (2, 3) nodal velocities (m/s).
        lumped: static Python bool.

    Returns:
        () kinetic energy (J). Exact (``1/2 int m |u_dot|^2 ds``) for the consistent mass.
    """
    _check_shape("u_dot_e", u_dot_e, (2, 3))
    c = translational_mass(m, ell, lumped)
    return 0.5 * jnp.einsum("ab,ai,bi->", c, u_dot_e, u_dot_e)


# ----------------------------------------------------------------------------------------------
# rotational (per node)
# ----------------------------------------------------------------------------------------------


def reference_inertia(J_mat, E):
    """Inertia tensor in the global reference basis, ``J = E J_mat E^T`` (§5).

    Args:
        J_mat: (3, 3) inertia in the node's reference triad (the section's material frame, F15).
        E: (3, 3) reference triad, columns ``E_1, E_2, E_3``.

    Returns:
        (3, 3) ``J`` for :func:`rotational_inertia_force` and friends.
    """
    return E @ J_mat @ E.T


def rotational_inertia_force(J, theta, theta_dot, theta_ddot):
    """Generalized rotational inertia force conjugate to ``delta theta`` (F30), paper [P57].

    ``f = T^T [J (T theta_ddot + Xi(theta; theta_dot) theta_dot) + Omega x J Omega]``,
    ``Omega = T theta_dot``. Equivalently ``f = T (Lambda (J Omega_dot + Omega x J Omega))``:
    ``T`` applied to the spatial Euler moment (``T^T = Lambda T``).

    Args:
        J: (3, 3) inertia in the global reference basis (``E J_mat E^T``), symmetric PSD.
        theta: (3,) total rotation vector (rad).
        theta_dot: (3,) its time derivative (rad/s).
        theta_ddot: (3,) second time derivative (rad/s^2).

    Returns:
        (3,) force in units of ``J`` / s^2 (N m for kg m^2).
    """
    _, T, coeffs = kinematics(theta)
    omega = _mv(T, theta_dot)
    omega_dot = _mv(T, theta_ddot) + _mv(tangent_derivative(theta, theta_dot, coeffs), theta_dot)
    return _mv(T.T, _mv(J, omega_dot) + jnp.cross(omega, _mv(J, omega)))


def _mv(A, x):
    """``A @ x`` for a 3x3 ``A`` as a product and a sum: under vmap and the jvp of the tangents
    XLA fuses these with their neighbours, where batched dots are one kernel each (fewer kernels
    per time step)."""
    return jnp.sum(A * x[..., None, :], axis=-1)


def rotational_inertia_tangents(J, theta, theta_dot, theta_ddot):
    """Full tangents of :func:`rotational_inertia_force`, in closed form.

    With ``g = J Omega_dot + Omega x J Omega`` (so ``f = T^T g``), ``G = skew(Omega) J -
    skew(J Omega)`` (``d(Omega x J Omega)/d Omega``), ``Xi_v = Xi(theta; theta_dot)`` (F18),
    ``T^T = T(-theta)``:

    * ``C = d f/d theta_dot = T^T [J (Xi_v + X_v) + G T]``, ``X_v`` =
      `beamjax.rotation.tangent_derivative_rate` ``(theta, theta_dot)`` (``d(Xi(theta; v)
      theta_dot)/d v``);
    * ``K = d f/d theta = -Xi(-theta; g) + T^T [J (Xi(theta; theta_ddot) + P) + G Xi_v]``, ``P`` =
      `beamjax.rotation.tangent_second_derivative` ``(theta, theta_dot, theta_dot)``;
    * ``M = d f/d theta_ddot = T^T J T`` (the paper's iteration mass).

    Equal to ``jax.jacfwd`` of the force to round-off (tested), at a fraction of its program: the
    factor path of every time step traces and compiles this per node.

    Args:
        J, theta, theta_dot, theta_ddot: as in :func:`rotational_inertia_force`.

    Returns:
        (K, C, M), each (3, 3): ``K = d f/d theta`` (centrifugal/gyroscopic "stiffness"),
        ``C = d f/d theta_dot`` (gyroscopic "damping"), ``M = d f/d theta_ddot = T^T J T``.
    """
    _, T, coeffs = kinematics(theta)
    xi_v = tangent_derivative(theta, theta_dot, coeffs)
    omega = T @ theta_dot
    omega_dot = T @ theta_ddot + xi_v @ theta_dot
    J_omega = J @ omega
    g = J @ omega_dot + jnp.cross(omega, J_omega)
    G = skew(omega) @ J - skew(J_omega)
    coeffs2 = second_coefficients(theta @ theta, coeffs)
    P = tangent_second_derivative(theta, theta_dot, theta_dot, coeffs, coeffs2)
    C = T.T @ (J @ (xi_v + tangent_derivative_rate(theta, theta_dot, coeffs)) + G @ T)
    K = (-tangent_derivative(-theta, g, coeffs)
         + T.T @ (J @ (tangent_derivative(theta, theta_ddot, coeffs) + P) + G @ xi_v))
    return K, C, T.T @ J @ T


def rotational_iteration_mass(J, theta):
    """The paper's rotational iteration mass ``T^T J T`` (paper [P59]; §5).

    Args:
        J: (3, 3) inertia in the global reference basis; theta: (3,) rotation vector (rad).

    Returns:
        (3, 3) symmetric (PD when ``J`` is PD and ``|theta| != 2 pi k``).
    """
    T = tangent(theta)
    return T.T @ J @ T


def rotational_kinetic_energy(J, theta, theta_dot):
    """``1/2 Omega^T J Omega`` with ``Omega = T(theta) theta_dot`` (F17).

    Args:
        J: (3, 3) inertia in the global reference basis; theta, theta_dot: (3,).

    Returns:
        () kinetic energy (J for kg m^2).
    """
    omega = tangent(theta) @ theta_dot
    return 0.5 * omega @ J @ omega


# ----------------------------------------------------------------------------------------------
# one node: [u, theta] with mass and inertia (point masses, rigid bodies)
# ----------------------------------------------------------------------------------------------


def node_inertia_force(mass, J, q, q_dot, q_ddot):
    """Inertia force of a rigid body attached at a node: ``[mass u_ddot, f_theta]`` (F30).

    Args:
        mass: () (kg); J: (3, 3) inertia in the global reference basis (kg m^2).
        q, q_dot, q_ddot: (6,) nodal ``[u, theta]``, velocities, accelerations.

    Returns:
        (6,) (N, N m).
    """
    return jnp.concatenate(
        [mass * q_ddot[:3], rotational_inertia_force(J, q[3:], q_dot[3:], q_ddot[3:])]
    )


def node_inertia_tangents(mass, J, q, q_dot, q_ddot):
    """Full tangents ``(d f/d q, d f/d q_dot, d f/d q_ddot)`` of :func:`node_inertia_force`, each
    (6, 6): ``blockdiag(0, K)``, ``blockdiag(0, C)``, ``blockdiag(mass I_3, M)`` with (K, C, M) of
    :func:`rotational_inertia_tangents`."""
    K, C, M = rotational_inertia_tangents(J, q[3:], q_dot[3:], q_ddot[3:])
    dtype = K.dtype
    zero = jnp.zeros((6, 6), dtype)
    return (zero.at[3:, 3:].set(K), zero.at[3:, 3:].set(C),
            zero.at[:3, :3].set(mass * jnp.eye(3, dtype=dtype)).at[3:, 3:].set(M))


def node_iteration_mass(mass, J, q):
    """The paper's iteration mass of a node: ``blockdiag(mass I_3, T^T J T)`` (6, 6)."""
    out = jnp.zeros((6, 6), dtype=jnp.result_type(float, J))
    out = out.at[:3, :3].set(mass * jnp.eye(3))
    return out.at[3:, 3:].set(rotational_iteration_mass(J, q[3:]))


def node_kinetic_energy(mass, J, q, q_dot):
    """``1/2 mass |u_dot|^2 + 1/2 Omega^T J Omega`` of a node (J)."""
    return 0.5 * mass * q_dot[:3] @ q_dot[:3] + rotational_kinetic_energy(J, q[3:], q_dot[3:])


# ----------------------------------------------------------------------------------------------
# one beam element (translational consistent/lumped, rotational lumped at the nodes)
# ----------------------------------------------------------------------------------------------


def _element_data(X_e, E_e, q_e, m, J, lumped):
    _check_shape("X_e", X_e, (2, 3))
    _check_shape("E_e", E_e, (2, 3, 3))
    _check_shape("q_e", q_e, (12,))
    _check_shape("J", J, (3, 3))
    ell = jnp.linalg.norm(X_e[1] - X_e[0])
    c = translational_mass(m, ell, lumped)
    J_nodes = jax.vmap(reference_inertia, in_axes=(None, 0))(J, E_e)  # (2, 3, 3)
    return ell, c, J_nodes


def element_inertia_force(X_e, E_e, q_e, v_e, a_e, m, J, lumped=False):
    """Inertia force of one element (F30 with the §5 discretisation), paper [P84].

    Translational part ``(c (x) I_3) u_ddot``; node ``j`` rotational part
    ``ell/2 f_theta(E_j J E_j^T, theta_j, theta_dot_j, theta_ddot_j)``.

    Args:
        X_e: (2, 3) reference node positions (m); ``ell = |X_2 - X_1|``.
        E_e: (2, 3, 3) reference nodal triads (columns ``E_1, E_2, E_3``).
        q_e, v_e, a_e: (12,) ``[u1, th1, u2, th2]``, their velocities and accelerations.
        m: () mass per length (kg/m); J: (3, 3) rotary inertia per length in the material frame
            (F15, kg m).
        lumped: static bool, lumped (True) or consistent (False) translational mass.

    Returns:
        (12,) (N, N m).
    """
    ell, c, J_nodes = _element_data(X_e, E_e, q_e, m, J, lumped)
    q, v, a = (jnp.reshape(x, (2, 6)) for x in (q_e, v_e, a_e))
    f_u = c @ a[:, :3]
    f_th = 0.5 * ell * jax.vmap(rotational_inertia_force)(J_nodes, q[:, 3:], v[:, 3:], a[:, 3:])
    return jnp.concatenate([f_u, f_th], axis=1).reshape(12)


def element_inertia_tangents(X_e, E_e, q_e, v_e, a_e, m, J, lumped=False):
    """Full tangents ``(d f/d q_e, d f/d v_e, d f/d a_e)`` of :func:`element_inertia_force`, each (12, 12).

    From the structure of (F30) with the §5 discretisation: the translational part ``(c ⊗ I_3) ü``
    gives ``d f_u/d ü = c ⊗ I_3`` only; the rotational part of node j depends on
    ``(θ_j, θ̇_j, θ̈_j)`` alone, so each tangent has two 3x3 rotational diagonal blocks,
    ``ell/2 (∂f_θ/∂θ, ∂f_θ/∂θ̇)`` of the node kernel (:func:`rotational_inertia_tangents`, closed
    form) and ``ell/2 TᵀJT`` in ``d f/d a`` (the iteration mass, exact).
    """
    ell, c, J_nodes = _element_data(X_e, E_e, q_e, m, J, lumped)
    q, v, a = (jnp.reshape(x, (2, 6))[:, 3:] for x in (q_e, v_e, a_e))

    # (2, 3, 3) each
    K, C, M = (0.5 * ell * x for x in jax.vmap(rotational_inertia_tangents)(J_nodes, q, v, a))
    dtype = K.dtype

    def blocks(rot, trans=None):
        out = jnp.zeros((2, 6, 2, 6), dtype)
        if trans is not None:
            out = out.at[:, :3, :, :3].set(jnp.einsum("ab,ij->aibj", trans, jnp.eye(3, dtype=dtype)))
        out = out.at[0, 3:, 0, 3:].set(rot[0]).at[1, 3:, 1, 3:].set(rot[1])
        return out.reshape(12, 12)

    return blocks(K), blocks(C), blocks(M, c)


def element_iteration_mass(X_e, E_e, q_e, m, J, lumped=False):
    """The paper's element iteration mass [P59], [P84]: (12, 12).

    ``uu`` blocks ``c_ab I_3`` (:func:`translational_mass`), ``theta_j theta_j`` blocks
    ``ell/2 T_j^T J_j T_j``, no ``u``-``theta`` or inter-node rotational coupling. Equals
    ``d f/d a_e`` of :func:`element_inertia_force` exactly.

    Args: as :func:`element_inertia_force` (no velocities or accelerations).
    """
    ell, c, J_nodes = _element_data(X_e, E_e, q_e, m, J, lumped)
    th = jnp.reshape(q_e, (2, 6))[:, 3:]
    M_th = 0.5 * ell * jax.vmap(rotational_iteration_mass)(J_nodes, th)  # (2, 3, 3)
    out = jnp.zeros((2, 6, 2, 6), dtype=M_th.dtype)
    out = out.at[:, :3, :, :3].set(jnp.einsum("ab,ij->aibj", c, jnp.eye(3)))
    out = out.at[0, 3:, 0, 3:].set(M_th[0]).at[1, 3:, 1, 3:].set(M_th[1])
    return out.reshape(12, 12)


def element_kinetic_energy(X_e, E_e, q_e, v_e, m, J, lumped=False):
    """Kinetic energy of one element with the §5 discretisation (J).

    ``1/2 sum_ab c_ab u_dot_a . u_dot_b + sum_j ell/2 * 1/2 Omega_j^T J_j Omega_j``.
    """
    ell, c, J_nodes = _element_data(X_e, E_e, q_e, m, J, lumped)
    q, v = jnp.reshape(q_e, (2, 6)), jnp.reshape(v_e, (2, 6))
    rot = jax.vmap(rotational_kinetic_energy)(J_nodes, q[:, 3:], v[:, 3:])
    return translational_kinetic_energy(m, ell, v[:, :3], lumped) + 0.5 * ell * jnp.sum(rot)


# ----------------------------------------------------------------------------------------------
# point masses / rigid bodies
# ----------------------------------------------------------------------------------------------


class PointMass(eqx.Module):
    """A rigid body (point mass with rotary inertia) attached at one node.

    Its nodal inertia force is ``mass * u_ddot`` for ``u`` and :func:`rotational_inertia_force`
    for ``theta`` (:func:`node_inertia_force`); the iteration mass is
    ``blockdiag(mass I, T^T inertia T)``. The body's centre of mass is at the node.

    Attributes:
        at: static ``(beam_name, local_node)`` (``-1`` for the beam's last node), resolved by the
            model like :class:`beamjax.model.Support`.
        mass: () mass (kg), >= 0.
        inertia: (3, 3) inertia tensor about the node in the **global reference basis** (kg m^2),
            symmetric positive semi-definite (zero by default: a point mass).
    """

    at: tuple = eqx.field(static=True)
    mass: jax.Array
    inertia: jax.Array

    def __init__(self, at, mass, inertia=None):
        if not (isinstance(at, (tuple, list)) and len(at) == 2):
            raise ValueError(f"at = {at!r} is invalid: need (beam_name, local_node)")
        self.at = (str(at[0]), int(at[1]))
        mass = jnp.asarray(mass, dtype=float)
        if mass.shape != ():
            raise ValueError(f"mass must be a scalar (kg), got shape {mass.shape}")
        if is_concrete(mass) and not (np.isfinite(float(mass)) and float(mass) >= 0.0):
            raise ValueError(f"mass = {float(mass)} is invalid: need a finite value >= 0 (kg)")
        inertia = jnp.zeros((3, 3)) if inertia is None else jnp.asarray(inertia, dtype=float)
        if inertia.shape != (3, 3):
            raise ValueError(f"inertia must have shape (3, 3) (kg m^2), got {inertia.shape}")
        if is_concrete(inertia):
            Jn = np.asarray(inertia)
            scale = max(float(np.max(np.abs(Jn))), np.finfo(float).tiny)
            if not np.all(np.isfinite(Jn)):
                raise ValueError("inertia has non-finite entries")
            if np.max(np.abs(Jn - Jn.T)) > 1e-12 * scale:
                raise ValueError("inertia must be symmetric (a 3x3 inertia tensor), "
                                 "got an unsymmetric matrix")
            lo = float(np.min(np.linalg.eigvalsh(0.5 * (Jn + Jn.T))))
            if lo < -1e-12 * scale:
                raise ValueError(
                    f"inertia must be positive semi-definite; its smallest eigenvalue is {lo:.3e}"
                )
        self.mass = mass
        self.inertia = inertia

    def inertia_force(self, q, q_dot, q_ddot):
        """(6,) nodal inertia force, :func:`node_inertia_force` (F30)."""
        return node_inertia_force(self.mass, self.inertia, q, q_dot, q_ddot)

    def inertia_tangents(self, q, q_dot, q_ddot):
        """Full tangents (K, C, M), each (6, 6), :func:`node_inertia_tangents`."""
        return node_inertia_tangents(self.mass, self.inertia, q, q_dot, q_ddot)

    def iteration_mass(self, q):
        """(6, 6) paper iteration mass, :func:`node_iteration_mass`."""
        return node_iteration_mass(self.mass, self.inertia, q)

    def kinetic_energy(self, q, q_dot):
        """() kinetic energy, :func:`node_kinetic_energy`."""
        return node_kinetic_energy(self.mass, self.inertia, q, q_dot)
