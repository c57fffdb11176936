"""Joints as elements, imposed by the augmented Lagrangian (docs/formulation.md §8; paper §6.2, [P85]–[P91]).

Equation labels (F#) and the paper's equation numbers [P#] refer to docs/formulation.md.

A joint connects node A and node B (or the ground and node B). It is a pure function of the two
nodal states ``qA, qB`` (each (6,) = ``[u, theta]``: total displacement (length) and total rotation
vector (rad), docs/formulation.md §0) and of the time ``t`` (driven joints). Everything that describes the
reference configuration (node positions, axes, frames, angle histories) is a field of the joint,
set once at construction, so a joint is a pytree that ``jax.jit``, ``jax.vmap`` (also over a stack
of joints of one type) and ``jax.grad`` pass through.

Notation (docs/formulation.md §4, §8). ``Lambda = exp(skew(theta))``; a vector fixed in A is
``a_A = Lambda_A a0``, one fixed in B is ``b_B = Lambda_B b0``, with ``a0, b0`` their global
reference values. Variations go through ``delta w = T^T delta theta`` (F17), so that

    delta(a_A . b_B) = (a_A x b_B)^T T_A^T delta theta_A + (b_B x a_A)^T T_B^T delta theta_B.

``B = dPhi/d[qA, qB]`` is (n_c, 12) with columns ``[u_A, theta_A, u_B, theta_B]``.

Constraints (rows of Phi, in this order; ``r0 = XB - XA``):

* spherical (3):  ``x_B - x_A - Lambda_A r0 + r0 = u_B - u_A - (Lambda_A - I) r0``. The joint
  point is the reference position of B, carried by A on a rigid arm ``r0``; for coincident nodes
  (the usual case, and the table of §8 / [P88]) this is ``x_B - x_A = u_B - u_A``.
  B rows ``[-I, skew(Lambda_A r0) T_A^T, I, 0]``.
* dot rows (rotational): ``a_A . b_B - a0 . b0``, evaluated as
  ``a0.(Lambda_B - I)b0 + ((Lambda_A - I)a0).b0 + ((Lambda_A - I)a0).((Lambda_B - I)b0)`` (no
  cancellation at small rotations, exactly 0 at the reference). B rows
  ``[0, (a_A x b_B)^T T_A^T, 0, (b_B x a_A)^T T_B^T]``.
* hinge (5) [P88]–[P90]: spherical; ``a_A . b_{1,B}``, ``a_A . b_{2,B}`` with ``a0`` the axis and
  ``b0_1, b0_2`` perpendicular to it (``b0_1 x b0_2 = a0``).
* universal (4): spherical; ``a_A . b_B`` (``a0`` on A, ``b0`` on B, ``a0 perp b0``).
* weld (6): spherical; ``e2_A.e3_B``, ``e3_A.e1_B``, ``e1_A.e2_B`` (each minus its reference value),
  where ``e_iA = Lambda_A E_i`` and ``e_iB = Lambda_B E_i`` with **one** joint frame ``E``.
* prismatic (5): the 3 weld rotation rows; ``d . b_{k,A} - d0 . b0_k`` (k = 1, 2) with
  ``d = x_B - x_A``, ``b0_k perp`` the axis ``a0`` (fixed in A). B rows
  ``[-b_kA^T, (b_kA x d)^T T_A^T, b_kA^T, 0]``.
* driven hinge (6): hinge; ``(b_{1,B} . b_{2,A}) cos phi - (b_{1,B} . b_{1,A}) sin phi
  = sin(phi_act - phi(t))`` with ``b_{k,A} = Lambda_A b0_k``, ``phi(t)`` piecewise linear.

The dot rows have spurious roots at relative rotations of pi (e.g. a hinge whose axis is flipped),
harmless in practice (docs/formulation.md §8).

A **grounded** joint (a support to the ground) has no node A: ``qA`` is ignored (it may be
``None``) and taken as zero, i.e. the ground point, axes and frame stay at their reference values,
and the columns of B for node A are zero.

The augmented Lagrangian of a joint is ``L_c = k lambda^T Phi + (p/2) Phi^T Phi`` (F35), [P85]–[P91]:
see :func:`augmented_lagrangian_terms` and, for ``k = p = s``, :func:`scaling`.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._util import is_concrete
from ._small import mm as _mm
from .rotation import kinematics, skew, tangent_derivative

__all__ = [
    "JOINT_KINDS",
    "AbstractJoint",
    "Spherical",
    "Hinge",
    "Universal",
    "Weld",
    "Prismatic",
    "DrivenHinge",
    "make_joint",
    "augmented_lagrangian_terms",
    "scaling",
]

#: Joint kinds accepted by :func:`make_joint`.
JOINT_KINDS = ("spherical", "hinge", "universal", "weld", "prismatic", "driven_hinge")

#: Tolerance of the orthonormality checks (triads, universal axes), on cosines / matrix entries.
_ORTHO_TOL = 1e-6


# --------------------------------------------------------------------------------------------
# validation of concrete inputs (skipped for tracers)


def _array(name, value, shape, what):
    if value is None:
        raise ValueError(f"{name}: missing; expected {what}")
    try:
        arr = jnp.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: expected {what}, got {value!r}") from err
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name}: expected {what} of shape {shape}, got shape {arr.shape}")
    if is_concrete(arr) and not np.all(np.isfinite(np.asarray(arr))):
        raise ValueError(f"{name}: expected finite numbers ({what}), got {np.asarray(arr)}")
    return arr


def _point(name, value):
    return _array(name, value, (3,), "a reference position [x, y, z] (length)")


def _unit(name, value):
    """A nonzero 3-vector, normalized."""
    v = _array(name, value, (3,), "a nonzero direction [x, y, z] in the global frame at t = 0")
    n = jnp.linalg.norm(v)
    if is_concrete(n) and not float(n) > 0.0:
        raise ValueError(f"{name}: the axis must be a nonzero vector, got {np.asarray(v).tolist()}")
    return v / n


def _triad(name, value):
    E = _array(name, value, (3, 3), "a reference triad (columns E1, E2, E3, orthonormal, right-handed)")
    if is_concrete(E):
        En = np.asarray(E)
        err = np.max(np.abs(En.T @ En - np.eye(3)))
        if err > _ORTHO_TOL or np.linalg.det(En) < 0.0:
            raise ValueError(f"{name}: expected an orthonormal right-handed triad (columns E1, E2, E3; "
                             f"|E^T E - I| <= {_ORTHO_TOL:g}, det E = +1), got |E^T E - I| = {err:.3g}, "
                             f"det E = {np.linalg.det(En):.6g}")
    return E


def _history(name, value):
    H = _array(name, value, None, "a piecewise-linear history [[t0, angle0], [t1, angle1], ...] "
                                  "(time, radians)")
    if H.ndim != 2 or H.shape[1] != 2 or H.shape[0] < 1:
        raise ValueError(f"{name}: expected a history of shape (H, 2), H >= 1, rows [t, angle_rad], "
                         f"got shape {H.shape}")
    if is_concrete(H) and not np.all(np.diff(np.asarray(H)[:, 0]) > 0.0):
        raise ValueError(f"{name}: the times (first column) must be strictly increasing, got "
                         f"{np.asarray(H)[:, 0].tolist()}")
    return H


def _grounded(value) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"grounded: expected True or False, got {value!r}")
    return bool(value)


def _reference_points(XA, XB, grounded):
    XB = _point("XB", XB)
    if grounded and XA is None:
        return XB, XB
    return _point("XA", XA), XB


def _perpendicular_pair(a):
    """(2,3) ``[b1, b2]``: unit vectors with ``b1 x b2 = a`` for a unit ``a`` (traceable)."""
    e = jnp.eye(3)[jnp.argmin(jnp.abs(a))]
    b1 = e - (e @ a) * a
    b1 = b1 / jnp.linalg.norm(b1)
    return jnp.stack([b1, jnp.cross(a, b1)])


def _weld_pairs(E):
    """Vectors (fixed in A, fixed in B) of the weld rows ``e2.e3, e3.e1, e1.e2`` of frame ``E``."""
    return E[:, jnp.array([1, 2, 0])].T, E[:, jnp.array([2, 0, 1])].T


# --------------------------------------------------------------------------------------------
# row kernels (pure functions of the node kinematics)


def _spherical_phi(uA, dLA, uB, r0):
    """(3,) ``u_B - u_A - (Lambda_A - I) r0``."""
    return uB - uA - _mm(dLA, r0)


def _spherical_jac(dLA, TAt, r0):
    """(3,12) ``[-I, skew(Lambda_A r0) T_A^T, I, 0]``."""
    eye, zero = jnp.eye(3), jnp.zeros((3, 3))
    return jnp.concatenate([-eye, _mm(skew(r0 + _mm(dLA, r0)), TAt), eye, zero], axis=1)


def _dot_phi(a0, b0, dLA, dLB):
    """(m,) ``a_i . b_i - a0_i . b0_i``; ``a0, b0`` (m,3) fixed in A and B, without cancellation."""
    da, db = _mm(a0, dLA.T), _mm(b0, dLB.T)
    return jnp.sum(a0 * db + da * b0 + da * db, axis=-1)


def _dot_jac(a0, b0, dLA, dLB, TAt, TBt):
    """(m,12) rows ``[0, (a x b)^T T_A^T, 0, (b x a)^T T_B^T]`` of the dot rows."""
    c = jnp.cross(a0 + _mm(a0, dLA.T), b0 + _mm(b0, dLB.T))
    zero = jnp.zeros_like(c)
    return jnp.concatenate([zero, _mm(c, TAt), zero, -_mm(c, TBt)], axis=1)


def _slide_phi(uA, dLA, uB, r0, b0):
    """(2,) ``d . b_kA - d0 . b0_k = (u_B - u_A) . b_kA + d0 . (Lambda_A - I) b0_k``."""
    bA = b0 + _mm(b0, dLA.T)
    return _mm(bA, uB - uA) + _mm(b0, _mm(dLA.T, r0))


def _slide_jac(uA, dLA, uB, r0, b0, TAt):
    """(2,12) rows ``[-b_kA^T, (b_kA x d)^T T_A^T, b_kA^T, 0]``, ``d = x_B - x_A``."""
    bA = b0 + _mm(b0, dLA.T)
    d = r0 + uB - uA
    return jnp.concatenate([-bA, _mm(jnp.cross(bA, d), TAt), bA, jnp.zeros_like(bA)], axis=1)


def _rotated_hessian(theta, coeffs, T, a, y):
    """(3,3) ``d^2 (y . Lambda(theta) v)/d theta^2`` at ``a = Lambda v``, ``y`` fixed:
    ``Xi(theta; a x y) + T skew(y) skew(a) T^T`` (from ``d a = -skew(a) T^T d theta``, F17, F18)."""
    eye = jnp.eye(3, dtype=a.dtype)
    return (tangent_derivative(theta, jnp.cross(a, y), coeffs)
            + _mm(_mm(T, jnp.outer(a, y) - _mm(a, y) * eye), T.T))


def _dot_hessian(kin, a0, b0, w):
    """θ-blocks ``(AA, AB, BB)`` of ``sum_i w_i d^2(a_i . b_i)`` for dot rows ``a_i = Lambda_A a0_i``,
    ``b_i = Lambda_B b0_i`` (``a0, b0`` (m,3), ``w`` (m,)): with ``c = sum w_i a_i x b_i`` and
    ``S = sum w_i (a_i b_i^T - (a_i . b_i) I)`` (= ``sum w_i skew(b_i) skew(a_i)``),
    ``AA = Xi_A(c) + T_A S T_A^T``, ``BB = Xi_B(-c) + T_B S^T T_B^T``, ``AB = -T_A S^T T_B^T``."""
    thA, thB, dLA, dLB, TA, TB, cA, cB = kin
    a, b = a0 + _mm(a0, dLA.T), b0 + _mm(b0, dLB.T)
    c = jnp.sum(w[:, None] * jnp.cross(a, b), axis=0)
    S = _mm((w[:, None] * a).T, b) - jnp.sum(w * jnp.sum(a * b, axis=1)) * jnp.eye(3, dtype=a.dtype)
    AA = tangent_derivative(thA, c, cA) + _mm(_mm(TA, S), TA.T)
    BB = tangent_derivative(thB, -c, cB) + _mm(_mm(TB, S.T), TB.T)
    return AA, -_mm(_mm(TA, S.T), TB.T), BB


def _assemble_hessian(AA, AB=None, BB=None, PA=None, PB=None):
    """(12,12) from the blocks of ``[u_A, theta_A, u_B, theta_B]``: θ_Aθ_A ``AA``, θ_Aθ_B ``AB``,
    θ_Bθ_B ``BB``, and θ_A-u_A ``PA``, θ_A-u_B ``PB`` (rows θ_A), each (3,3) or None (zero)."""
    z = jnp.zeros_like(AA)
    AB, BB, PA, PB = (z if x is None else x for x in (AB, BB, PA, PB))
    return jnp.block([[z, PA.T, z, z], [PA, AA, PB, AB], [z, PB.T, z, z], [z, AB.T, z, BB]])


# --------------------------------------------------------------------------------------------
# the joints


class AbstractJoint(eqx.Module):
    """Interface of a joint element between node A (or the ground) and node B (docs/formulation.md §8).

    Class attributes: ``kind`` (str) and ``n_constraints`` (int, n_c <= 6). Fields: ``XA``, ``XB``
    (3,) reference positions (length), the reference data of the type, and the static flag
    ``grounded`` (node A is the ground: ``qA`` is ignored and its B columns are zero).

    Methods (``qA, qB`` (6,) nodal states ``[u, theta]``, ``t`` time):

    * ``constraint(qA, qB, t)`` -> (n_c,) Phi (length for translational rows, dimensionless for
      rotational rows); Phi = 0 at the reference configuration.
    * ``jacobian(qA, qB, t)`` -> (n_c, 12) B = dPhi/d[qA, qB] in closed form (F17), §8 table.
    * ``hessian_term(qA, qB, t, weights)`` -> (12, 12) ``sum_i w_i d^2 Phi_i / dq^2``.

    Each takes an optional ``kin``, the `node_kinematics` of ``(qA, qB)``, so that a caller that
    needs several of them (`augmented_lagrangian_terms`) evaluates the rotations once.
    """

    kind: eqx.AbstractClassVar[str]
    n_constraints: eqx.AbstractClassVar[int]
    XA: eqx.AbstractVar[jax.Array]
    XB: eqx.AbstractVar[jax.Array]
    grounded: eqx.AbstractVar[bool]

    @abc.abstractmethod
    def constraint(self, qA, qB, t=0.0, kin=None):
        """(n_c,) constraint values Phi(qA, qB, t)."""

    @abc.abstractmethod
    def jacobian(self, qA, qB, t=0.0, kin=None):
        """(n_c, 12) constraint gradient B = dPhi/d[qA, qB]."""

    def hessian_term(self, qA, qB, t, weights, kin=None):
        """``K_lambda = sum_i w_i d^2 Phi_i / d[qA, qB]^2`` (12, 12), in closed form.

        Every row of Phi is a spherical, dot, slide or drive row (module docstring), each a
        function of ``u`` and of vectors ``Lambda v`` carried by the nodes, whose weighted second
        derivative is ``Xi(theta; a x y) + T skew(y) skew(a) T^T`` (`_rotated_hessian`) plus, for
        the products of two such vectors (dot rows) or of one with ``u`` (slide rows), the products
        of their first derivatives. Equal to ``jax.hessian`` of ``w^T Phi`` to round-off (tested for
        every kind), at a fraction of the program of ``jax.jacfwd`` of ``B^T w``.

        With ``w = k lambda + p Phi`` this is the "full" option of (F35) (docs/formulation.md §7): the
        geometric stiffness of the constraint forces, which the paper drops ([P87]: it assumes
        ``p B^T B >> d(k B^T lambda)/dq``). Symmetric. For a grounded joint the A rows/columns are
        zero.

        Args:
            qA, qB: (6,) nodal states; t: time; weights: (n_c,) ``w`` (force units).
        """
        qA, qB = self._states(qA, qB)
        w = jnp.asarray(weights, dtype=float)
        if w.shape != (self.n_constraints,):
            raise ValueError(f"weights: expected shape ({self.n_constraints},) for a {self.kind} joint, "
                             f"got {w.shape}")
        H = self._hessian(self.node_kinematics(qA, qB) if kin is None else kin, qA[:3], qB[:3], t, w)
        H = 0.5 * (H + H.T)  # symmetric to round-off already; exactly symmetric for the band
        if self.grounded:
            H = H.at[:6, :].set(0.0).at[:, :6].set(0.0)
        return H

    @abc.abstractmethod
    def _hessian(self, kin, uA, uB, t, w):
        """(12,12) ``sum_i w_i d^2 Phi_i`` from ``kin = (theta_A, theta_B, Lambda_A - I,
        Lambda_B - I, T_A, T_B, coefficients_A, coefficients_B)``."""

    def _spherical_hessian(self, kin, w):
        """θ_Aθ_A block of ``w . Phi_spherical = w . (u_B - u_A) - w . Lambda_A r0 + const``."""
        thA, _, dLA, _, TA, _, cA, _ = kin
        r0 = self.offset
        return -_rotated_hessian(thA, cA, TA, r0 + _mm(dLA, r0), w)

    # -- helpers shared by the final classes (not overridden) --

    def _states(self, qA, qB):
        """(qA, qB) as float (6,) arrays; ``qA`` is zero (the reference) for a grounded joint."""
        qB = jnp.asarray(qB, dtype=float)
        qA = jnp.zeros(6, dtype=qB.dtype) if self.grounded else jnp.asarray(qA, dtype=float)
        if qA.shape != (6,) or qB.shape != (6,):
            raise ValueError(f"qA, qB: expected nodal states of shape (6,) [u, theta], got {qA.shape}, "
                             f"{qB.shape}")
        return qA, qB

    def node_kinematics(self, qA, qB):
        """``(theta_A, theta_B, Lambda_A - I, Lambda_B - I, T_A, T_B, coefficients_A,
        coefficients_B)`` of the two nodes (`beamjax.rotation.kinematics`, one call for both), the
        ``kin`` that `constraint`, `jacobian` and `hessian_term` may share."""
        qA, qB = self._states(qA, qB)
        dL, T, c = jax.vmap(kinematics)(jnp.stack([qA[3:], qB[3:]]))
        return qA[3:], qB[3:], dL[0], dL[1], T[0], T[1], tuple(x[0] for x in c), tuple(x[1] for x in c)

    def _kinematics(self, qA, qB, tangents=False, kin=None):
        """``(u_A, Lambda_A - I, u_B, Lambda_B - I)`` of the two nodes, ``+ (T_A^T, T_B^T)`` (F16);
        ``kin``: their `node_kinematics`, if the caller has them."""
        qA, qB = self._states(qA, qB)
        _, _, dLA, dLB, TA, TB, _, _ = self.node_kinematics(qA, qB) if kin is None else kin
        out = (qA[:3], dLA, qB[:3], dLB)
        return out + (TA.T, TB.T) if tangents else out

    def _finish(self, B):
        """Zero the node-A columns of a grounded joint."""
        return B.at[:, :6].set(0.0) if self.grounded else B

    @property
    def offset(self):
        """(3,) ``r0 = XB - XA``: the rigid arm from node A to the joint point (zero if grounded)."""
        return jnp.zeros(3) if self.grounded else self.XB - self.XA


class Spherical(AbstractJoint):
    """Spherical joint (ball): the points coincide, all relative rotations are free. n_c = 3.

    ``Phi = u_B - u_A - (Lambda_A - I) r0`` (= ``x_B - x_A`` for coincident nodes), §8 table.

    Args:
        XA, XB: (3,) reference positions of nodes A and B (length); ``XA`` may be ``None`` if
            grounded. The joint point is ``XB``.
        grounded: node A is the ground.
    """

    kind: ClassVar[str] = "spherical"
    n_constraints: ClassVar[int] = 3
    XA: jax.Array
    XB: jax.Array
    grounded: bool = eqx.field(static=True)

    def __init__(self, XA, XB, grounded=False):
        self.grounded = _grounded(grounded)
        self.XA, self.XB = _reference_points(XA, XB, self.grounded)

    def constraint(self, qA, qB, t=0.0, kin=None):
        uA, dLA, uB, _ = self._kinematics(qA, qB, kin=kin)
        return _spherical_phi(uA, dLA, uB, self.offset)

    def jacobian(self, qA, qB, t=0.0, kin=None):
        _, dLA, _, _, TAt, _ = self._kinematics(qA, qB, tangents=True, kin=kin)
        return self._finish(_spherical_jac(dLA, TAt, self.offset))

    def _hessian(self, kin, uA, uB, t, w):
        return _assemble_hessian(self._spherical_hessian(kin, w))


class Hinge(AbstractJoint):
    """Revolute joint about an axis fixed in A, [P88]–[P90]. n_c = 5.

    ``Phi = [spherical (3); a_A . b_{1,B}; a_A . b_{2,B}]`` with ``a0`` the axis and ``b0_1, b0_2``
    unit vectors perpendicular to it (``b0_1 x b0_2 = a0``, field ``b0`` (2,3)). Any relative
    rotation about ``a_A`` keeps Phi = 0. (The paper's hinge is ``a_A = e1_A``, ``b_k = e2_B, e3_B``.)

    Args:
        XA, XB: (3,) reference positions (length); ``XA`` may be ``None`` if grounded.
        axis: (3,) hinge axis in the global frame at t = 0 (normalized here).
        grounded: node A is the ground (the axis is then fixed in space).
    """

    kind: ClassVar[str] = "hinge"
    n_constraints: ClassVar[int] = 5
    XA: jax.Array
    XB: jax.Array
    a0: jax.Array
    b0: jax.Array
    grounded: bool = eqx.field(static=True)

    def __init__(self, XA, XB, axis, grounded=False):
        self.grounded = _grounded(grounded)
        self.XA, self.XB = _reference_points(XA, XB, self.grounded)
        self.a0 = _unit("axis", axis)
        self.b0 = _perpendicular_pair(self.a0)

    def constraint(self, qA, qB, t=0.0, kin=None):
        uA, dLA, uB, dLB = self._kinematics(qA, qB, kin=kin)
        a0 = jnp.stack([self.a0, self.a0])
        return jnp.concatenate([_spherical_phi(uA, dLA, uB, self.offset),
                                _dot_phi(a0, self.b0, dLA, dLB)])

    def jacobian(self, qA, qB, t=0.0, kin=None):
        _, dLA, _, dLB, TAt, TBt = self._kinematics(qA, qB, tangents=True, kin=kin)
        a0 = jnp.stack([self.a0, self.a0])
        return self._finish(jnp.concatenate([_spherical_jac(dLA, TAt, self.offset),
                                             _dot_jac(a0, self.b0, dLA, dLB, TAt, TBt)]))

    def _hessian(self, kin, uA, uB, t, w):
        AA, AB, BB = _dot_hessian(kin, jnp.stack([self.a0, self.a0]), self.b0, w[3:])
        return _assemble_hessian(AA + self._spherical_hessian(kin, w[:3]), AB, BB)


class Universal(AbstractJoint):
    """Universal (Cardan) joint: axis ``a0`` on A, axis ``b0`` on B, kept perpendicular. n_c = 4.

    ``Phi = [spherical (3); a_A . b_B]``, §8 table. Rotations of B about ``a_A`` and about ``b_B``
    are free; the rotation about ``a_A x b_B`` is blocked.

    Args:
        XA, XB: (3,) reference positions (length); ``XA`` may be ``None`` if grounded.
        axis: (3,) the axis fixed in A (global frame, t = 0); axis2: (3,) the axis fixed in B,
            perpendicular to ``axis`` (|cos| <= 1e-6; it is then orthogonalized exactly).
        grounded: node A is the ground.
    """

    kind: ClassVar[str] = "universal"
    n_constraints: ClassVar[int] = 4
    XA: jax.Array
    XB: jax.Array
    a0: jax.Array
    b0: jax.Array
    grounded: bool = eqx.field(static=True)

    def __init__(self, XA, XB, axis, axis2, grounded=False):
        self.grounded = _grounded(grounded)
        self.XA, self.XB = _reference_points(XA, XB, self.grounded)
        a = _unit("axis", axis)
        b = _unit("axis2", axis2)
        cos = a @ b
        if is_concrete(cos) and abs(float(cos)) > _ORTHO_TOL:
            raise ValueError(f"axis2: a universal joint needs axis2 perpendicular to axis "
                             f"(|cos| <= {_ORTHO_TOL:g}), got cos = {float(cos):.6g}")
        b = b - cos * a
        self.a0, self.b0 = a, b / jnp.linalg.norm(b)

    def constraint(self, qA, qB, t=0.0, kin=None):
        uA, dLA, uB, dLB = self._kinematics(qA, qB, kin=kin)
        return jnp.concatenate([_spherical_phi(uA, dLA, uB, self.offset),
                                _dot_phi(self.a0[None], self.b0[None], dLA, dLB)])

    def jacobian(self, qA, qB, t=0.0, kin=None):
        _, dLA, _, dLB, TAt, TBt = self._kinematics(qA, qB, tangents=True, kin=kin)
        return self._finish(jnp.concatenate([
            _spherical_jac(dLA, TAt, self.offset),
            _dot_jac(self.a0[None], self.b0[None], dLA, dLB, TAt, TBt)]))

    def _hessian(self, kin, uA, uB, t, w):
        AA, AB, BB = _dot_hessian(kin, self.a0[None], self.b0[None], w[3:])
        return _assemble_hessian(AA + self._spherical_hessian(kin, w[:3]), AB, BB)


class Weld(AbstractJoint):
    """Weld / clamp: no relative motion. n_c = 6.

    ``Phi = [spherical (3); e2_A.e3_B; e3_A.e1_B; e1_A.e2_B]`` (rotational rows minus their reference
    values, §8 table) with ``e_iA = Lambda_A E_i``, ``e_iB = Lambda_B E_i`` and one joint frame
    ``E`` (field ``frame``), so that the rows linearize to ``-E^T psi`` for a small relative rotation
    ``psi``: full rank for any frame. For a relative rotation by ``alpha`` about ``E_i`` row ``3+i``
    is ``-sin(alpha)`` and the others vanish.

    Args:
        XA, XB: (3,) reference positions (length); ``XA`` may be ``None`` if grounded.
        frame: (3,3) orthonormal right-handed joint frame, columns E1, E2, E3 (the reference triad
            of node A; of node B when grounded).
        grounded: node A is the ground (a rigid support).
    """

    kind: ClassVar[str] = "weld"
    n_constraints: ClassVar[int] = 6
    XA: jax.Array
    XB: jax.Array
    frame: jax.Array
    grounded: bool = eqx.field(static=True)

    def __init__(self, XA, XB, frame, grounded=False):
        self.grounded = _grounded(grounded)
        self.XA, self.XB = _reference_points(XA, XB, self.grounded)
        self.frame = _triad("frame", frame)

    def constraint(self, qA, qB, t=0.0, kin=None):
        uA, dLA, uB, dLB = self._kinematics(qA, qB, kin=kin)
        return jnp.concatenate([_spherical_phi(uA, dLA, uB, self.offset),
                                _dot_phi(*_weld_pairs(self.frame), dLA, dLB)])

    def jacobian(self, qA, qB, t=0.0, kin=None):
        _, dLA, _, dLB, TAt, TBt = self._kinematics(qA, qB, tangents=True, kin=kin)
        return self._finish(jnp.concatenate([
            _spherical_jac(dLA, TAt, self.offset),
            _dot_jac(*_weld_pairs(self.frame), dLA, dLB, TAt, TBt)]))

    def _hessian(self, kin, uA, uB, t, w):
        AA, AB, BB = _dot_hessian(kin, *_weld_pairs(self.frame), w[3:])
        return _assemble_hessian(AA + self._spherical_hessian(kin, w[:3]), AB, BB)


class Prismatic(AbstractJoint):
    """Prismatic (slider) joint: B slides along an axis fixed in A, no relative rotation. n_c = 5.

    ``Phi = [e2_A.e3_B; e3_A.e1_B; e1_A.e2_B (weld rows, frame E); d.b_{1,A} - d0.b0_1;
    d.b_{2,A} - d0.b0_2]`` with ``d = x_B - x_A``, ``d0 = XB - XA`` and ``b0_1, b0_2`` perpendicular
    to the axis ``a0`` (field ``b0`` (2,3)), §8 table.

    Args:
        XA, XB: (3,) reference positions (length); ``XA`` may be ``None`` if grounded.
        axis: (3,) sliding axis fixed in A (global frame, t = 0).
        frame: (3,3) joint frame of the rotation rows (as :class:`Weld`).
        grounded: node A is the ground (the axis is fixed in space).
    """

    kind: ClassVar[str] = "prismatic"
    n_constraints: ClassVar[int] = 5
    XA: jax.Array
    XB: jax.Array
    a0: jax.Array
    b0: jax.Array
    frame: jax.Array
    grounded: bool = eqx.field(static=True)

    def __init__(self, XA, XB, axis, frame, grounded=False):
        self.grounded = _grounded(grounded)
        self.XA, self.XB = _reference_points(XA, XB, self.grounded)
        self.a0 = _unit("axis", axis)
        self.b0 = _perpendicular_pair(self.a0)
        self.frame = _triad("frame", frame)

    def constraint(self, qA, qB, t=0.0, kin=None):
        uA, dLA, uB, dLB = self._kinematics(qA, qB, kin=kin)
        return jnp.concatenate([_dot_phi(*_weld_pairs(self.frame), dLA, dLB),
                                _slide_phi(uA, dLA, uB, self.offset, self.b0)])

    def jacobian(self, qA, qB, t=0.0, kin=None):
        uA, dLA, uB, dLB, TAt, TBt = self._kinematics(qA, qB, tangents=True, kin=kin)
        return self._finish(jnp.concatenate([
            _dot_jac(*_weld_pairs(self.frame), dLA, dLB, TAt, TBt),
            _slide_jac(uA, dLA, uB, self.offset, self.b0, TAt)]))

    def _hessian(self, kin, uA, uB, t, w):
        thA, _, dLA, _, TA, _, cA, _ = kin
        AA, AB, BB = _dot_hessian(kin, *_weld_pairs(self.frame), w[:3])
        # slide rows b_kA . d: beta = sum w_k b_kA, d = r0 + u_B - u_A
        beta = _mm(w[3:], self.b0 + _mm(self.b0, dLA.T))
        d = self.offset + uB - uA
        AA = AA + _rotated_hessian(thA, cA, TA, beta, d)
        PB = _mm(TA, skew(beta))  # d^2/(d theta_A d u_B) of beta . d
        return _assemble_hessian(AA, AB, BB, -PB, PB)


class DrivenHinge(AbstractJoint):
    """Hinge whose relative rotation angle follows a history phi(t) (spin-up problems). n_c = 6.

    ``Phi = [hinge (5); (b_{1,B}.b_{2,A}) cos phi - (b_{1,B}.b_{1,A}) sin phi]`` with
    ``b_{k,A} = Lambda_A b0_k`` and ``b_{k,B} = Lambda_B b0_k`` (§8 table). When the hinge rows
    hold and B is turned by ``phi_act`` about ``a_A`` (right-handed), the last row is
    ``sin(phi_act - phi(t))``: zero at ``phi_act = phi`` (and at the spurious root ``phi + pi``,
    like the dot rows of §8; start within pi/2 of the history). ``phi(t)`` is the
    piecewise-linear interpolation of the history (``jnp.interp``: constant outside its time range).
    The history is a differentiable field.

    Args:
        XA, XB: (3,) reference positions (length); ``XA`` may be ``None`` if grounded.
        axis: (3,) hinge axis in the global frame at t = 0.
        angle_history: (H,2) rows ``[t, angle_rad]``, times strictly increasing. For Phi = 0 at the
            reference configuration, ``phi(t0) = 0``.
        grounded: node A is the ground (a motor on a fixed axis).
    """

    kind: ClassVar[str] = "driven_hinge"
    n_constraints: ClassVar[int] = 6
    XA: jax.Array
    XB: jax.Array
    a0: jax.Array
    b0: jax.Array
    angle_history: jax.Array
    grounded: bool = eqx.field(static=True)

    def __init__(self, XA, XB, axis, angle_history, grounded=False):
        self.grounded = _grounded(grounded)
        self.XA, self.XB = _reference_points(XA, XB, self.grounded)
        self.a0 = _unit("axis", axis)
        self.b0 = _perpendicular_pair(self.a0)
        self.angle_history = _history("angle_history", angle_history)

    def angle(self, t):
        """Prescribed relative angle phi(t) (rad), piecewise linear in the history."""
        return jnp.interp(t, self.angle_history[:, 0], self.angle_history[:, 1])

    def _drive_pairs(self):
        # rows (b0_2 in A . b0_1 in B) and (b0_1 in A . b0_1 in B)
        return jnp.stack([self.b0[1], self.b0[0]]), jnp.stack([self.b0[0], self.b0[0]])

    def constraint(self, qA, qB, t=0.0, kin=None):
        uA, dLA, uB, dLB = self._kinematics(qA, qB, kin=kin)
        a0 = jnp.stack([self.a0, self.a0])
        pa, pb = self._drive_pairs()
        dots = _dot_phi(pa, pb, dLA, dLB) + jnp.array([0.0, 1.0])  # b0 orthonormal: b0_2.b0_1 = 0
        phi = self.angle(t)
        drive = dots[0] * jnp.cos(phi) - dots[1] * jnp.sin(phi)
        return jnp.concatenate([_spherical_phi(uA, dLA, uB, self.offset),
                                _dot_phi(a0, self.b0, dLA, dLB), drive[None]])

    def jacobian(self, qA, qB, t=0.0, kin=None):
        _, dLA, _, dLB, TAt, TBt = self._kinematics(qA, qB, tangents=True, kin=kin)
        a0 = jnp.stack([self.a0, self.a0])
        pa, pb = self._drive_pairs()
        rows = _dot_jac(pa, pb, dLA, dLB, TAt, TBt)
        phi = self.angle(t)
        drive = rows[0] * jnp.cos(phi) - rows[1] * jnp.sin(phi)
        return self._finish(jnp.concatenate([_spherical_jac(dLA, TAt, self.offset),
                                             _dot_jac(a0, self.b0, dLA, dLB, TAt, TBt),
                                             drive[None]]))

    def _hessian(self, kin, uA, uB, t, w):
        pa, pb = self._drive_pairs()
        phi = self.angle(t)
        drive_w = w[5] * jnp.stack([jnp.cos(phi), -jnp.sin(phi)])
        AA, AB, BB = _dot_hessian(kin, jnp.concatenate([jnp.stack([self.a0, self.a0]), pa]),
                                  jnp.concatenate([self.b0, pb]), jnp.concatenate([w[3:5], drive_w]))
        return _assemble_hessian(AA + self._spherical_hessian(kin, w[:3]), AB, BB)


# --------------------------------------------------------------------------------------------
# construction, element kernel, scaling


def make_joint(kind, XA, XB, triad_A, triad_B, axis=None, axis2=None, angle_history=None,
               grounded=False):
    """Build a joint from the reference configuration (used by the model).

    Args:
        kind: one of :data:`JOINT_KINDS`. ``"hinge"`` with an ``angle_history`` gives a
            :class:`DrivenHinge` (the scene's driven hinge).
        XA, XB: (3,) reference positions of nodes A and B (length); ``XA`` may be ``None`` when
            ``grounded``.
        triad_A, triad_B: (3,3) reference triads of the nodes (columns E1, E2, E3). Used by
            ``"weld"`` and ``"prismatic"`` as the joint frame: ``triad_A``, or ``triad_B`` when
            grounded (``triad_A`` may then be ``None``). Ignored by the other kinds.
        axis: (3,) axis in the global frame at t = 0: required by hinge, driven_hinge, prismatic
            (fixed in A) and universal (the axis on A); not allowed for spherical and weld.
        axis2: (3,) universal only: the axis on B, perpendicular to ``axis``.
        angle_history: (H,2) ``[[t, angle_rad], ...]``, driven_hinge (or hinge) only.
        grounded: node A is the ground (a support).

    Returns:
        an :class:`AbstractJoint`.

    Raises:
        ValueError naming the argument: unknown kind; a missing, superfluous, zero or
        non-perpendicular axis; a bad triad, position or history.
    """
    if kind not in JOINT_KINDS:
        raise ValueError(f"kind: expected one of {', '.join(JOINT_KINDS)}; got {kind!r}")
    if kind == "hinge" and angle_history is not None:
        kind = "driven_hinge"
    uses_axis = ("hinge", "universal", "prismatic", "driven_hinge")
    if kind in uses_axis and axis is None:
        raise ValueError(f"axis: missing; a {kind} joint needs its axis (a nonzero 3-vector)")
    if kind not in uses_axis and axis is not None:
        raise ValueError(f"axis: a {kind} joint has no axis; axis is for {', '.join(uses_axis)}")
    if kind == "universal" and axis2 is None:
        raise ValueError("axis2: missing; a universal joint needs axis2 (the axis on B, perpendicular "
                         "to axis)")
    if kind != "universal" and axis2 is not None:
        raise ValueError(f"axis2: a {kind} joint has no axis2; axis2 is for universal")
    if kind == "driven_hinge" and angle_history is None:
        raise ValueError("angle_history: missing; a driven_hinge needs [[t, angle_rad], ...]")
    if kind != "driven_hinge" and angle_history is not None:
        raise ValueError(f"angle_history: a {kind} joint is not driven; angle_history is for "
                         f"driven_hinge (or hinge)")
    grounded = _grounded(grounded)
    frame = triad_B if grounded else triad_A
    if kind == "spherical":
        return Spherical(XA, XB, grounded)
    if kind == "hinge":
        return Hinge(XA, XB, axis, grounded)
    if kind == "universal":
        return Universal(XA, XB, axis, axis2, grounded)
    if kind == "weld":
        return Weld(XA, XB, frame, grounded)
    if kind == "prismatic":
        return Prismatic(XA, XB, axis, frame, grounded)
    return DrivenHinge(XA, XB, axis, angle_history, grounded)


def augmented_lagrangian_terms(joint, qA, qB, t, lam, k, p, full=False):
    """Per-joint element kernel of the augmented Lagrangian (F35), [P85]–[P91].

    ``L_c = k lambda^T Phi + (p/2) Phi^T Phi``; its gradient is the joint force, and the iteration
    matrix of the joint is ``[[p B^T B (+ K_lambda), k B^T], [k B, 0]]`` against ``[dq; dlambda]``
    with right-hand side ``[-force; -equation]`` ([P91]). The force enters the residual like an
    internal force (``r = f_ext - f_int - force``).

    Args:
        joint: an :class:`AbstractJoint`; qA, qB: (6,) nodal states (``qA`` ignored if grounded);
        t: time; lam: (n_c,) multipliers lambda; k: scaling factor; p: penalty (both force/length
        units for translational rows, see :func:`scaling`);
        full: add ``K_lambda = sum_i (k lambda_i + p Phi_i) d^2 Phi_i`` (:meth:`hessian_term`) to
        the stiffness (the "full" option of §7; the paper drops it).

    Returns:
        ``(force (12,) = B^T (k lambda + p Phi), stiffness (12,12) = p B^T B [+ K_lambda],
        equation (n_c,) = k Phi, B (n_c,12))``.
    """
    lam = jnp.asarray(lam, dtype=float)
    if lam.shape != (joint.n_constraints,):
        raise ValueError(f"lam: expected shape ({joint.n_constraints},) for a {joint.kind} joint, "
                         f"got {lam.shape}")
    kin = joint.node_kinematics(qA, qB)  # once for Φ, B and K_λ
    phi = joint.constraint(qA, qB, t, kin=kin)
    B = joint.jacobian(qA, qB, t, kin=kin)
    w = k * lam + p * phi
    stiffness = p * _mm(B.T, B)
    if full:
        stiffness = stiffness + joint.hessian_term(qA, qB, t, w, kin=kin)
    return _mm(B.T, w), stiffness, k * phi, B


def scaling(K_diag_mean_translational, m_node_mean=None, beta_prime=None):
    """Scaling ``s`` of the augmented Lagrangian, used as ``k = p = s`` (docs/formulation.md §8).

    Rule: ``s`` is the mean ``|diag|`` of the unconstrained iteration matrix ``S_t`` over the
    translational DOFs, computed once at ``t0``. In statics ``S_t = K_t`` and
    ``s = K_diag_mean_translational``; in dynamics (``S_t = beta' M + K_t``, (F35))
    ``s = beta' * m_node_mean + K_diag_mean_translational``, whose ``1/(beta h^2)`` factor gives
    ``h``-independent conditioning (Bottasso, Bauchau & Cardona 2007). Converged results do not
    depend on ``k, p``; keep ``p <= s`` (the penalty only regularizes).

    Args:
        K_diag_mean_translational: mean ``|K_t[i, i]|`` over translational DOFs (force/length), > 0.
        m_node_mean: mean nodal (lumped, translational) mass (mass), >= 0; with ``beta_prime``.
        beta_prime: ``beta' = (1 - alpha_m) / (beta h^2 (1 - alpha_f))`` (1/time^2), > 0.

    Returns:
        scalar ``s`` (force/length).
    """
    if (m_node_mean is None) != (beta_prime is None):
        raise ValueError("m_node_mean, beta_prime: give both (dynamics: s = beta' m + k) or neither "
                         "(statics: s = k)")
    s = _positive("K_diag_mean_translational", K_diag_mean_translational, strict=True)
    if m_node_mean is None:
        return s
    return s + _positive("beta_prime", beta_prime, strict=True) * _positive("m_node_mean",
                                                                            m_node_mean, strict=False)


def _positive(name, value, strict):
    x = jnp.asarray(value, dtype=float)
    if x.shape != ():
        raise ValueError(f"{name}: expected a scalar, got shape {x.shape}")
    if is_concrete(x):
        v = float(x)
        if not np.isfinite(v) or v < 0.0 or (strict and v == 0.0):
            raise ValueError(f"{name}: expected a finite number {'> 0' if strict else '>= 0'}, got {v}")
    return x
