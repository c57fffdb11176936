"""Finite rotations parametrized by the total rotation vector (docs/formulation.md §4, §7 (F36)).

Equation labels (F#) and the paper's equation numbers [P#] refer to docs/formulation.md.

Every kernel acts on **one** rotation vector ``theta`` of shape (3,) (dimensionless, radians);
use ``jax.vmap`` for a batch of shape (n, 3). All kernels are pure, work under ``jax.jit``,
``jax.vmap`` and ``jax.grad``, and are *series-safe*: values and first and second derivatives are
finite and accurate at and near ``theta = 0``.

With ``t2 = theta . theta`` and ``t = sqrt(t2)`` (Cardona & Geradin 1988):

* ``Lambda = exp(skew(theta)) = I + c1 S + c2 S^2`` (Rodrigues), ``S = skew(theta)``;
* ``T = I - c2 S + c3 S^2`` with ``delta Theta = T delta theta`` (material spin) and
  ``delta w = T^T delta theta`` (spatial spin), [P30], (F16)-(F17);
* ``T^{-1} = I + S/2 + c4 S^2`` (F16);
* ``Xi(theta; v) = d(T v)/d theta`` (F18).

Coefficients (docs/formulation.md §4 table; ``'`` is ``d/d t2``)::

    c1 = sin t / t              c2 = (1 - cos t) / t2         c3 = (t - sin t) / t^3
    c4 = (1 - (t/2) cot(t/2)) / t2 = -c2' / c2
    c2' = (t sin t - 2 (1 - cos t)) / (2 t^4)
    c3' = (3 sin t - t (2 + cos t)) / (2 t^5)

Each is an entire (c1..c3, c2', c3') or analytic (c4, radius 2 pi) function of ``t2``. Below
``t2 < SERIES_T2`` the Taylor series in ``t2`` (exact rational coefficients, ``SERIES_TERMS`` terms,
truncation < 1e-19) is used; above it the closed forms, written with ``1 - cos t = 2 sin^2(t/2)``.
The threshold is larger than the table's 1e-2 / 0.5 so that the closed forms never cancel badly:
the worst relative error of every coefficient for ``|theta| <= 3.13`` is 7.4e-16 (tested against
80-digit closed forms), and derivatives through the series are as accurate.
``c4`` is evaluated as ``-c2'/c2``, which is exact algebra and free of the cancellation of its
closed form. Both branches use the double-``where`` pattern, so neither produces NaN or Inf in
values or derivatives.
"""

from __future__ import annotations

from fractions import Fraction
from math import factorial

import jax.numpy as jnp
import numpy as np


def _float(x):
    """``x`` as a JAX array, keeping a floating dtype (float32 stays float32), else float64."""
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(float)

__all__ = [
    "SERIES_T2",
    "SERIES_TERMS",
    "coefficients",
    "skew",
    "exp_map",
    "exp_map_minus_identity",
    "tangent",
    "tangent_inv",
    "tangent_derivative",
    "second_coefficients",
    "tangent_derivative_rate",
    "tangent_second_derivative",
    "kinematics",
    "rescale",
    "rescale_rates",
]

#: Below this value of ``t2 = |theta|^2`` the coefficients are evaluated from their series.
SERIES_T2 = 4.0
#: Number of terms of each series in ``t2``; the first neglected term is < 1e-19 at ``t2 = 4``.
SERIES_TERMS = 15


# Taylor coefficients in t2 of (c1, c2, c3, c2', c3') (exact rationals, rounded once to float64),
# as the columns of a (SERIES_TERMS, 5) table.
_SERIES = np.array(
    [
        [
            Fraction((-1) ** k, factorial(2 * k + 1)),
            Fraction((-1) ** k, factorial(2 * k + 2)),
            Fraction((-1) ** k, factorial(2 * k + 3)),
            Fraction((-1) ** (k + 1) * (k + 1), factorial(2 * k + 4)),
            Fraction((-1) ** (k + 1) * (k + 1), factorial(2 * k + 5)),
        ]
        for k in range(SERIES_TERMS)
    ],
    dtype=float,
)
# ... and of (c2'', c3'') (docs/formulation.md §4; the inertia tangents of (F30) need them)
_SERIES2 = np.array(
    [
        [
            Fraction((-1) ** k * (k + 1) * (k + 2), factorial(2 * k + 6)),
            Fraction((-1) ** k * (k + 1) * (k + 2), factorial(2 * k + 7)),
        ]
        for k in range(SERIES_TERMS)
    ],
    dtype=float,
)


def _branch_arguments(t2):
    """``(small, series argument, closed-form argument)`` of the double-``where`` pattern: the
    series sees a bounded argument, the closed forms one away from 0."""
    small = t2 < SERIES_T2
    return small, jnp.where(small, t2, 0.0), jnp.where(small, SERIES_T2, t2)


def _horner(table, x):
    """The series with coefficient rows ``table`` (SERIES_TERMS, m) at ``x``, on a trailing axis of
    m: Horner with the rows as literals (two element-wise operations per term, fused by XLA),
    in the dtype of ``x`` (float32 inputs keep float32 coefficients)."""
    rows = table.astype(x.dtype)
    xb = jnp.broadcast_to(x[..., None], x.shape + (rows.shape[1],))
    acc = jnp.broadcast_to(jnp.asarray(rows[-1]), xb.shape)
    for k in range(SERIES_TERMS - 2, -1, -1):
        acc = acc * xb + rows[k]
    return acc


def coefficients(t2):
    """Rotation coefficients ``(c1, c2, c3, c4, c2', c3')`` of docs/formulation.md §4 at ``t2 = |theta|^2``.

    Args:
        t2: scalar (or any shape) ``theta . theta`` >= 0 (rad^2), ``t2 < (2 pi)^2`` for ``c4``.

    Returns:
        tuple of six arrays of the shape of ``t2``: ``c1 = sin t/t``, ``c2 = (1-cos t)/t2``,
        ``c3 = (t-sin t)/t^3``, ``c4 = (1-(t/2)cot(t/2))/t2``, ``c2' = dc2/dt2``,
        ``c3' = dc3/dt2`` (F16), (F18). Series for ``t2 < SERIES_T2``, closed forms above, with the
        double-``where`` pattern: derivatives of every order are finite at ``t2 = 0``.
    """
    t2 = _float(t2)
    small, ts2, tc2 = _branch_arguments(t2)
    tc = jnp.sqrt(tc2)
    s, co, sh = jnp.sin(tc), jnp.cos(tc), jnp.sin(0.5 * tc)
    one_minus_cos = 2.0 * sh * sh
    closed = (
        s / tc,
        one_minus_cos / tc2,
        (tc - s) / (tc * tc2),
        (tc * s - 2.0 * one_minus_cos) / (2.0 * tc2 * tc2),
        (3.0 * s - tc * (2.0 + co)) / (2.0 * tc2 * tc2 * tc),
    )
    # Horner for the five series at once, on a trailing axis of 5, with the table's rows as
    # literals (two element-wise operations per term, which XLA fuses with their neighbours; a
    # contraction over a table of powers halved the operations but split the element kernels
    # and cost ~40 % of a time step)
    acc = _horner(_SERIES, ts2)
    picked = jnp.where(small[..., None], acc, jnp.stack(closed, axis=-1))
    c1, c2, c3, dc2, dc3 = (c[..., 0] for c in jnp.split(picked, 5, axis=-1))
    c4 = -dc2 / c2
    return c1, c2, c3, c4, dc2, dc3


_SKEW_INDEX = np.array([[6, 5, 1], [2, 6, 3], [4, 0, 6]])  # into [a0, a1, a2, -a0, -a1, -a2, 0]


def skew(a):
    """Skew-symmetric matrix ``skew(a) b = a x b`` (docs/formulation.md §0).

    Args:
        a: (3,) vector.

    Returns:
        (3, 3) matrix.
    """
    a = jnp.asarray(a)
    # entries of [a, -a, 0] in the pattern of skew(a): one gather, not nine scalar ops
    return jnp.concatenate([a, -a, jnp.zeros_like(a[:1])])[_SKEW_INDEX]


def _skew_squared(theta, t2):
    # skew(theta) @ skew(theta) = theta theta^T - t2 I
    return jnp.outer(theta, theta) - t2 * jnp.eye(3, dtype=theta.dtype)


def exp_map_minus_identity(theta):
    """``Lambda(theta) - I = c1 skew(theta) + c2 skew(theta)^2`` (F16), free of cancellation.

    Used for director changes ``e_i - E_i = (Lambda - I) E_i`` so that strains at small rotations
    are evaluated without subtracting O(1) terms (docs/formulation.md §4).

    Args:
        theta: (3,) total rotation vector (rad).

    Returns:
        (3, 3) matrix.
    """
    return kinematics(theta)[0]


def exp_map(theta):
    """Rotation tensor ``Lambda = exp(skew(theta))`` by Rodrigues' formula (F16), paper Eq. (1).

    Args:
        theta: (3,) total rotation vector (rad).

    Returns:
        (3, 3) proper orthogonal matrix; ``e_i = Lambda E_i``.
    """
    theta = _float(theta)
    return jnp.eye(3, dtype=theta.dtype) + exp_map_minus_identity(theta)


def tangent(theta):
    """Tangent operator ``T = I - c2 skew(theta) + c3 skew(theta)^2`` (F16), paper Eq. (30).

    ``delta Theta = T delta theta`` (material spin), ``delta w = T^T delta theta`` (spatial),
    ``T^T = Lambda T``, ``T theta = theta``, ``det T = 2 (1 - cos t) / t^2`` (F17).

    Args:
        theta: (3,) total rotation vector (rad).

    Returns:
        (3, 3) matrix, singular only at ``|theta| = 2 pi k``, ``k >= 1``.
    """
    return kinematics(theta)[1]


def tangent_inv(theta, coeffs=None):
    """Inverse tangent ``T^{-1} = I + skew(theta)/2 + c4 skew(theta)^2`` (F16).

    Args:
        theta: (3,) total rotation vector (rad), ``|theta| < 2 pi``.
        coeffs: optional precomputed ``coefficients(theta . theta)``.

    Returns:
        (3, 3) matrix.
    """
    theta = _float(theta)
    t2 = theta @ theta
    c4 = (coefficients(t2) if coeffs is None else coeffs)[3]
    return jnp.eye(3, dtype=theta.dtype) + 0.5 * skew(theta) + c4 * _skew_squared(theta, t2)


def kinematics(theta):
    """``(Lambda - I, T, coefficients)`` of one rotation vector, sharing the coefficients.

    The element computes these once per node; ``coefficients`` is the tuple of
    :func:`coefficients` at ``t2 = theta . theta``, to pass to :func:`tangent_derivative`.

    Args:
        theta: (3,) total rotation vector (rad).

    Returns:
        ((3, 3) ``Lambda - I`` (F16), (3, 3) ``T`` (F16), tuple of six scalars).
    """
    theta = _float(theta)
    t2 = theta @ theta
    coeffs = coefficients(t2)
    c1, c2, c3 = coeffs[:3]
    S, S2 = skew(theta), _skew_squared(theta, t2)
    return c1 * S + c2 * S2, jnp.eye(3, dtype=S.dtype) - c2 * S + c3 * S2, coeffs


def tangent_derivative(theta, v, coeffs=None):
    """``Xi(theta; v) = d(T(theta) v)/d theta`` at fixed ``v`` (F18).

    ``Xi = c2 skew(v) - 2 c2' (theta x v) theta^T + c3 [(theta.v) I + theta v^T - 2 v theta^T]
    + 2 c3' [(theta.v) theta - t2 v] theta^T``; ``Xi(0; v) = skew(v)/2``. Linear in ``v``. Used
    in the geometric stiffness (F29) and in ``T_dot theta_dot = Xi(theta; theta_dot) theta_dot``
    (F30).

    Args:
        theta: (3,) total rotation vector (rad).
        v: (3,) vector (any units).
        coeffs: optional precomputed ``coefficients(theta . theta)`` (see :func:`kinematics`).

    Returns:
        (3, 3) matrix, units of ``v`` per radian.
    """
    theta = _float(theta)
    v = _float(v)
    t2 = theta @ theta
    _, c2, c3, _, dc2, dc3 = coefficients(t2) if coeffs is None else coeffs
    tv = theta @ v
    eye = jnp.eye(3, dtype=v.dtype)
    return (
        c2 * skew(v)
        - 2.0 * dc2 * jnp.outer(jnp.cross(theta, v), theta)
        + c3 * (tv * eye + jnp.outer(theta, v) - 2.0 * jnp.outer(v, theta))
        + 2.0 * dc3 * jnp.outer(tv * theta - t2 * v, theta)
    )


def second_coefficients(t2, coeffs=None):
    """``(c2'', c3'')``, the second derivatives in ``t2`` of ``c2`` and ``c3`` (docs/formulation.md §4).

    From ``c1' = (c3 - c2)/2``, ``c2' = (c1 - 2 c2)/(2 t2)``, ``c3' = (c2 - 3 c3)/(2 t2)``:
    ``c2'' = (c1' - 4 c2')/(2 t2)`` and ``c3'' = (c2' - 5 c3')/(2 t2)``, used for
    ``t2 >= SERIES_T2``; below, their Taylor series (``c2''(0) = 1/360``, ``c3''(0) = 1/2520``).
    Needed by :func:`tangent_second_derivative` only.

    Args:
        t2: ``theta . theta`` (any shape).
        coeffs: optional precomputed ``coefficients(t2)``.

    Returns:
        two arrays of the shape of ``t2``.
    """
    t2 = _float(t2)
    _, c2, c3, _, dc2, dc3 = coefficients(t2) if coeffs is None else coeffs
    small, ts2, tc2 = _branch_arguments(t2)
    acc = _horner(_SERIES2, ts2)
    closed2 = (0.5 * (c3 - c2) - 4.0 * dc2) / (2.0 * tc2)
    closed3 = (dc2 - 5.0 * dc3) / (2.0 * tc2)
    return jnp.where(small, acc[..., 0], closed2), jnp.where(small, acc[..., 1], closed3)


def tangent_derivative_rate(theta, w, coeffs=None):
    """``d(Xi(theta; v) w)/d v`` at fixed ``theta`` and ``w`` (3, 3): with ``r = theta . w``,
    ``-c2 skew(w) - 2 c2' r skew(theta) + c3 (w theta^T + theta w^T - 2 r I)
    + 2 c3' r (theta theta^T - t2 I)`` (the derivative of (F18), linear in ``v``).

    With ``v = w = theta_dot``: ``d(T_dot theta_dot)/d theta_dot = Xi(theta; theta_dot) +
    tangent_derivative_rate(theta, theta_dot)``: the gyroscopic tangent of (F30).

    Args:
        theta: (3,) rotation vector (rad); w: (3,); coeffs: optional ``coefficients(t2)``.

    Returns:
        (3, 3), units of ``w`` per radian.
    """
    theta = _float(theta)
    w = _float(w)
    t2 = theta @ theta
    _, c2, c3, _, dc2, dc3 = coefficients(t2) if coeffs is None else coeffs
    r = theta @ w
    eye = jnp.eye(3, dtype=w.dtype)
    return (-c2 * skew(w) - 2.0 * dc2 * r * skew(theta)
            + c3 * (jnp.outer(w, theta) + jnp.outer(theta, w) - 2.0 * r * eye)
            + 2.0 * dc3 * r * _skew_squared(theta, t2))


def tangent_second_derivative(theta, v, w, coeffs=None, coeffs2=None):
    """``d(Xi(theta; v) w)/d theta`` at fixed ``v`` and ``w`` (3, 3): the second derivative of
    ``T(theta) v`` contracted with ``w`` (from (F18) with ``d c/d theta = 2 c' theta^T``).

    With ``s = theta . v``, ``r = theta . w``, ``n = theta x v``:
    ``2 c2' (v x w) theta^T - 4 c2'' r n theta^T + 2 c2' r skew(v) - 2 c2' n w^T
    + 2 c3' (s w + (v.w) theta - 2 r v) theta^T + c3 (w v^T + (v.w) I - 2 v w^T)
    + 2 r [2 c3'' (s theta - t2 v) theta^T + c3' (theta v^T + s I - 2 v theta^T)]
    + 2 c3' (s theta - t2 v) w^T``.

    Args:
        theta: (3,) rotation vector (rad); v, w: (3,).
        coeffs, coeffs2: optional ``coefficients(t2)`` and ``second_coefficients(t2)``.

    Returns:
        (3, 3), units of ``v w`` per radian^2.
    """
    theta, v, w = _float(theta), _float(v), _float(w)
    t2 = theta @ theta
    coeffs = coefficients(t2) if coeffs is None else coeffs
    _, c2, c3, _, dc2, dc3 = coeffs
    d2c2, d2c3 = second_coefficients(t2, coeffs) if coeffs2 is None else coeffs2
    s, r, vw = theta @ v, theta @ w, v @ w
    n = jnp.cross(theta, v)
    p = s * theta - t2 * v
    eye = jnp.eye(3, dtype=v.dtype)
    col = (2.0 * dc2 * jnp.cross(v, w) - 4.0 * d2c2 * r * n
           + 2.0 * dc3 * (s * w + vw * theta - 2.0 * r * v) + 4.0 * d2c3 * r * p)  # the "... theta^T" terms
    return (jnp.outer(col, theta)
            + 2.0 * dc2 * r * skew(v) + jnp.outer(2.0 * dc3 * p - 2.0 * dc2 * n, w)
            + c3 * (jnp.outer(w, v) + vw * eye - 2.0 * jnp.outer(v, w))
            + 2.0 * r * dc3 * (jnp.outer(theta, v) + s * eye - 2.0 * jnp.outer(v, theta)))


def _rescaled(theta):
    """(needs_rescale, theta*) with theta* = theta (1 - 2 pi k / |theta|), k = ceil((t - pi)/2pi)."""
    t2 = theta @ theta
    big = t2 > jnp.pi**2
    t = jnp.sqrt(jnp.where(big, t2, 1.0))
    k = jnp.ceil((t - jnp.pi) / (2.0 * jnp.pi))
    return big, jnp.where(big, theta * (1.0 - 2.0 * jnp.pi * k / t), theta)


def rescale(theta):
    """Rescaled rotation vector of (F36): the same rotation with ``|theta*| <= pi``.

    Where ``|theta| > pi``, ``theta* = theta (1 - 2 pi / |theta|)`` (F36); ``Lambda(theta*) =
    Lambda(theta)``. For ``|theta| > 3 pi`` (beyond F36) the multiple of ``2 pi`` is chosen so
    that ``|theta*| <= pi`` still holds: ``theta* = theta (1 - 2 pi k/|theta|)``,
    ``k = ceil((|theta| - pi) / (2 pi))``. Otherwise ``theta`` is returned unchanged.
    Double-``where``: differentiable (almost everywhere) and NaN-free at ``theta = 0``.

    Args:
        theta: (3,) total rotation vector (rad).

    Returns:
        (3,) rotation vector with ``|theta*| <= pi``.
    """
    return _rescaled(_float(theta))[1]


def rescale_rates(theta, theta_dot, theta_ddot, *more_ddots):
    """Rescale a rotation vector and its first two time derivatives (F36).

    ``theta*`` as in :func:`rescale`;
    ``theta_dot* = T(theta*)^{-1} T(theta) theta_dot`` and
    ``theta_ddot* = T(theta*)^{-1} [T(theta) theta_ddot + T_dot theta_dot - T_dot* theta_dot*]``
    with ``T_dot theta_dot = Xi(theta; theta_dot) theta_dot`` (F18). This keeps the angular
    velocity ``Omega = T theta_dot`` and acceleration ``Omega_dot`` (material) unchanged: the
    rates are the exact time derivatives of ``rescale(theta(t))``. Where no rescale happens the
    inputs are returned unchanged.

    Args:
        theta: (3,) rotation vector (rad); theta_dot: (3,) (rad/s); theta_ddot: (3,) (rad/s^2);
        more_ddots: further (3,) second-derivative-like vectors rescaled by the same rule (the
            generalized-α acceleration variable), sharing the rotation operators.

    Returns:
        (theta*, theta_dot*, theta_ddot*, *more_ddots*), each (3,).
    """
    theta = _float(theta)
    theta_dot = _float(theta_dot)
    big, theta_s = _rescaled(theta)
    _, T, coeffs = kinematics(theta)
    coeffs_s = coefficients(theta_s @ theta_s)
    t_inv_s = tangent_inv(theta_s, coeffs_s)
    td_s = t_inv_s @ (T @ theta_dot)
    # T_dot theta_dot - T_dot* theta_dot*, common to every second derivative
    gyro = (tangent_derivative(theta, theta_dot, coeffs) @ theta_dot
            - tangent_derivative(theta_s, td_s, coeffs_s) @ td_s)
    ddots = []
    for dd in (theta_ddot,) + more_ddots:
        dd = _float(dd)
        ddots.append(jnp.where(big, t_inv_s @ (T @ dd + gyro), dd))
    return (theta_s, jnp.where(big, td_s, theta_dot), *ddots)
