"""Tests of beamjax.rotation (docs/formulation.md §4 (F16)-(F18), §7 (F36)).

References are independent of the implementation: 50-digit ``decimal`` arithmetic, with
Lambda = sum S^k/k!, T = sum (-S)^k/(k+1)! (the right Jacobian of exp), T^{-1} by the adjugate,
and derivatives by central differences in 50 digits (steps 1e-20 and 1e-12: truncation and
round-off below 1e-24). The coefficients are checked against their closed forms in 80 digits.
"""

import functools
from decimal import Decimal, getcontext, localcontext

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from beamjax.rotation import (
    SERIES_T2,
    coefficients,
    exp_map,
    exp_map_minus_identity,
    rescale,
    rescale_rates,
    second_coefficients,
    skew,
    tangent,
    tangent_derivative,
    tangent_derivative_rate,
    tangent_inv,
    tangent_second_derivative,
)

PREC = 50
MAGNITUDES = [0.0, 1e-8, 1e-4, np.pi / 2, np.pi - 1e-6]
_DIRECTION = np.array([0.48, -0.6, 0.64])  # unit vector, not along an axis


def _theta(mag):
    return mag * _DIRECTION / np.linalg.norm(_DIRECTION)


# ---------------------------------------------------------------------------------------------
# 50-digit reference implementation (matrices as lists of lists of Decimal)


def _d(x):
    return Decimal(float(x))


def _mm(A, B):
    return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _skew_d(a):
    z = Decimal(0)
    return [[z, -a[2], a[1]], [a[2], z, -a[0]], [-a[1], a[0], z]]


def _eye_d():
    return [[Decimal(int(i == j)) for j in range(3)] for i in range(3)]


def _matrix_series(S, coeff):
    """sum_k coeff(k) S^k, summed until the terms fall below the working precision."""
    P, k = _eye_d(), 0
    out = [[coeff(0) * x for x in row] for row in P]
    tiny = Decimal(10) ** -(getcontext().prec + 5)
    while True:
        k += 1
        P = _mm(P, S)
        term = [[coeff(k) * x for x in row] for row in P]
        out = [[a + b for a, b in zip(r1, r2)] for r1, r2 in zip(out, term)]
        if max(abs(x) for row in term for x in row) < tiny and k > 3:
            return out


def _fact(n):
    f = Decimal(1)
    for i in range(2, n + 1):
        f *= i
    return f


def ref_exp(theta):
    return _matrix_series(_skew_d(theta), lambda k: 1 / _fact(k))


def ref_T(theta):
    return _matrix_series(_skew_d(theta), lambda k: (-1) ** k / _fact(k + 1))


def ref_Tinv(theta):
    A = ref_T(theta)
    cof = [
        [
            A[(j + 1) % 3][(i + 1) % 3] * A[(j + 2) % 3][(i + 2) % 3]
            - A[(j + 1) % 3][(i + 2) % 3] * A[(j + 2) % 3][(i + 1) % 3]
            for j in range(3)
        ]
        for i in range(3)
    ]
    det = sum(A[0][k] * cof[k][0] for k in range(3))
    return [[cof[i][j] / det for j in range(3)] for i in range(3)]


def _sin_cos(t):
    s, c, ts, tc = Decimal(0), Decimal(0), t, Decimal(1)
    tiny = Decimal(10) ** -(getcontext().prec + 5)
    k = 0
    while abs(ts) > tiny or abs(tc) > tiny:
        s, c = s + ts, c + tc
        ts = -ts * t * t / ((2 * k + 2) * (2 * k + 3))
        tc = -tc * t * t / ((2 * k + 1) * (2 * k + 2))
        k += 1
    return s, c


def ref_coefficients(t2f):
    """Closed forms of docs/formulation.md §4 in 80 digits; the limits at t2 = 0."""
    with localcontext() as ctx:
        ctx.prec = 80
        if t2f == 0.0:
            return [Decimal(1), Decimal(1) / 2, Decimal(1) / 6, Decimal(1) / 12,
                    Decimal(-1) / 24, Decimal(-1) / 120]  # fmt: skip
        t2 = _d(t2f)
        t = t2.sqrt()
        s, c = _sin_cos(t)
        sh, ch = _sin_cos(t / 2)
        return [
            s / t,
            (1 - c) / t2,
            (t - s) / (t * t2),
            (1 - (t / 2) * ch / sh) / t2,
            (t * s - 2 * (1 - c)) / (2 * t2 * t2),
            (3 * s - t * (2 + c)) / (2 * t2 * t2 * t),
        ]


def _to_np(M):
    return np.array([[float(x) for x in row] for row in M])


def ref_value(fn, theta):
    with localcontext() as ctx:
        ctx.prec = PREC
        return _to_np(fn([_d(x) for x in theta]))


def ref_jacobian(fn, theta, h="1e-20"):
    """(3, 3, 3) d fn / d theta_k by 50-digit central differences."""
    with localcontext() as ctx:
        ctx.prec = PREC
        h = Decimal(h)
        th = [_d(x) for x in theta]
        out = np.zeros((3, 3, 3))
        for k in range(3):
            p, m = list(th), list(th)
            p[k] += h
            m[k] -= h
            Fp, Fm = fn(p), fn(m)
            out[:, :, k] = [[float((a - b) / (2 * h)) for a, b in zip(rp, rm)]
                            for rp, rm in zip(Fp, Fm)]  # fmt: skip
        return out


def ref_hessian(fn, theta, h="1e-12"):
    """(3, 3, 3, 3) d^2 fn / d theta_k d theta_l by 50-digit central differences."""
    with localcontext() as ctx:
        ctx.prec = PREC
        h = Decimal(h)
        th = [_d(x) for x in theta]

        def at(shift):
            x = list(th)
            for k, s in shift:
                x[k] += s * h
            return fn(x)

        F0 = at([])
        out = np.zeros((3, 3, 3, 3))
        for k in range(3):
            for ll in range(k, 3):
                if k == ll:
                    Fp, Fm = at([(k, 1)]), at([(k, -1)])
                    H = [[(a - 2 * b + c) / (h * h) for a, b, c in zip(r1, r0, r2)]
                         for r1, r0, r2 in zip(Fp, F0, Fm)]  # fmt: skip
                else:
                    Fpp, Fpm = at([(k, 1), (ll, 1)]), at([(k, 1), (ll, -1)])
                    Fmp, Fmm = at([(k, -1), (ll, 1)]), at([(k, -1), (ll, -1)])
                    H = [[(a - b - c + d) / (4 * h * h) for a, b, c, d in zip(*rows)]
                         for rows in zip(Fpp, Fpm, Fmp, Fmm)]  # fmt: skip
                out[:, :, k, ll] = out[:, :, ll, k] = _to_np(H)
        return out


def _rel(a, b):
    return np.linalg.norm(np.asarray(a) - b) / np.linalg.norm(b)


KERNELS = {
    "exp_map": (exp_map, ref_exp),
    "tangent": (tangent, ref_T),
    "tangent_inv": (tangent_inv, ref_Tinv),
}


# ---------------------------------------------------------------------------------------------
# coefficients


def test_coefficients_match_80_digit_closed_forms():
    t2 = np.concatenate(
        [[0.0, 1e-30], np.logspace(-20, np.log10(9.8), 80),
         np.nextafter(SERIES_T2, [0.0, 10.0]), [SERIES_T2, (np.pi - 1e-6) ** 2]]
    )  # fmt: skip
    got = np.asarray(jax.vmap(lambda x: jnp.stack(coefficients(x)))(t2))
    scale = np.array([1, 1 / 2, 1 / 6, 1 / 12, 1 / 24, 1 / 120])  # |c(0)|
    worst = np.zeros(6)
    for i, x in enumerate(t2):
        ref = ref_coefficients(float(x))
        for j in range(6):
            err = abs(float(_d(got[i, j]) - ref[j]))
            # relative error, plus 2e-16 |c(0)| for the conditioning of sin t near t = pi
            worst[j] = max(worst[j], err / (abs(float(ref[j])) + 0.1 * scale[j]))
    # measured: at most 7.4e-16 relative for all six coefficients (|theta| <= 3.13)
    assert np.all(worst < 2e-15), worst
    # far below the reach of the 80-digit closed forms: the t2 -> 0 limits
    lim = np.array([1, 1 / 2, 1 / 6, 1 / 12, -1 / 24, -1 / 120])
    np.testing.assert_allclose(jnp.stack(coefficients(1e-300)), lim, rtol=1e-16, atol=0)


def test_coefficient_derivatives_are_c2p_c3p():
    """d c2/d t2 = c2', d c3/d t2 = c3' (autodiff through both branches), incl. t2 = 0."""
    t2 = jnp.array([0.0, 1e-12, 1e-3, 0.7, 3.9999, 4.0, 4.5, 9.0])

    @jax.jit
    @jax.vmap
    def derivs(x):
        c = coefficients(x)
        g2, g3 = jax.grad(lambda y: coefficients(y)[1])(x), jax.grad(lambda y: coefficients(y)[2])(x)
        gg2 = jax.grad(jax.grad(lambda y: coefficients(y)[1]))(x)
        return c[4], c[5], g2, g3, gg2

    dc2, dc3, g2, g3, gg2 = derivs(t2)
    np.testing.assert_allclose(g2, dc2, rtol=1e-13, atol=0)
    np.testing.assert_allclose(g3, dc3, rtol=1e-13, atol=0)
    # second derivative at 0 from the series: d^2 c2/d t2^2 = 2/720
    assert abs(gg2[0] - 2 / 720) < 1e-17


# ---------------------------------------------------------------------------------------------
# values and derivatives against the 50-digit references

THETAS = jnp.asarray(np.stack([_theta(m) for m in MAGNITUDES]))


@functools.lru_cache(maxsize=None)
def _jax_at_magnitudes(name):
    """value, jacfwd, hessian (= jacfwd of jacrev) of a kernel at all MAGNITUDES (one compilation)."""
    fn = KERNELS[name][0]

    @jax.jit
    @jax.vmap
    def all_orders(t):
        return fn(t), jax.jacfwd(fn)(t), jax.hessian(fn)(t)

    return [np.asarray(x) for x in all_orders(THETAS)]


@pytest.mark.parametrize("i", range(len(MAGNITUDES)), ids=[f"{m:.3g}" for m in MAGNITUDES])
@pytest.mark.parametrize("name", list(KERNELS))
def test_values_and_jacobians_match_reference(name, i):
    th = np.asarray(THETAS[i])
    val, jac, _ = (x[i] for x in _jax_at_magnitudes(name))
    assert _rel(val, ref_value(KERNELS[name][1], th)) < 1e-15
    assert _rel(jac, ref_jacobian(KERNELS[name][1], th)) < 1e-14


@pytest.mark.parametrize("i", range(len(MAGNITUDES)), ids=[f"{m:.3g}" for m in MAGNITUDES])
@pytest.mark.parametrize("name", list(KERNELS))
def test_hessian_matches_reference(name, i):
    got = _jax_at_magnitudes(name)[2][i]
    assert np.all(np.isfinite(got))
    assert _rel(got, ref_hessian(KERNELS[name][1], np.asarray(THETAS[i]))) < 1e-13


def test_exp_map_minus_identity_relative_accuracy():
    """Lambda - I is accurate *relative to its own size* (~|theta|), also at |theta| = 1e-8."""
    got = np.asarray(jax.jit(jax.vmap(exp_map_minus_identity))(THETAS))
    assert np.all(got[0] == 0.0)
    for i in range(1, len(MAGNITUDES)):
        with localcontext() as ctx:
            ctx.prec = PREC
            R = ref_exp([_d(x) for x in THETAS[i]])
            R = _to_np([[R[r][c] - int(r == c) for c in range(3)] for r in range(3)])
        assert _rel(got[i], R) < 2e-15, MAGNITUDES[i]


def test_reverse_mode_at_zero():
    """jax.grad (reverse mode) through every kernel at theta = 0 gives the known limits."""
    z = jnp.zeros(3)
    a, b = jnp.array([1.0, 2.0, -0.5]), jnp.array([0.3, -1.0, 2.0])

    @jax.jit
    def grads(t):
        return (
            jax.grad(lambda t: a @ exp_map(t) @ b)(t),
            jax.grad(lambda t: a @ tangent(t) @ b)(t),
            jax.grad(lambda t: a @ tangent_inv(t) @ b)(t),
        )

    g_lam, g_t, g_ti = grads(z)
    # d(a.Lambda b)/d theta at 0 = b x a ; d(a.T b) = -(b x a)/2 ; d(a.T^-1 b) = (b x a)/2
    np.testing.assert_allclose(g_lam, np.cross(b, a), atol=1e-16)
    np.testing.assert_allclose(g_t, -np.cross(b, a) / 2, atol=1e-16)
    np.testing.assert_allclose(g_ti, np.cross(b, a) / 2, atol=1e-16)


def test_tangent_derivative_derivative():
    """d Xi / d theta (needed to differentiate k_G) equals the Hessian of T(theta) v, which is
    checked against the 50-digit reference above; finite at theta = 0."""
    v = jnp.array([0.2, -1.0, 0.7])

    @jax.jit
    @jax.vmap
    def both(t):
        return jax.jacfwd(tangent_derivative)(t, v), jax.hessian(lambda s: tangent(s) @ v)(t)

    dxi, ref = both(THETAS)
    assert np.all(np.isfinite(dxi))
    np.testing.assert_allclose(dxi, ref, atol=2e-15)


# ---------------------------------------------------------------------------------------------
# identities (F17), (F18)


def _random_thetas(n=8, seed=1):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    mags = np.concatenate([MAGNITUDES, rng.uniform(0, np.pi, n - len(MAGNITUDES))])
    return jnp.asarray(d * mags[:, None])


def test_identities():
    th = _random_thetas(12)
    Lam, T, Ti = (jax.jit(jax.vmap(f))(th) for f in (exp_map, tangent, tangent_inv))
    eye = np.broadcast_to(np.eye(3), Lam.shape)
    np.testing.assert_allclose(np.swapaxes(Lam, 1, 2) @ Lam, eye, atol=1e-15)
    np.testing.assert_allclose(jnp.linalg.det(Lam), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.swapaxes(T, 1, 2), Lam @ T, atol=1e-15)  # T^T = Lambda T
    np.testing.assert_allclose(jnp.einsum("nij,nj->ni", T, th), th, atol=1e-15)  # T theta = theta
    np.testing.assert_allclose(T @ Ti, eye, atol=2e-15)
    t = np.linalg.norm(th, axis=1)
    det_ref = np.sinc(t / (2 * np.pi)) ** 2  # 2 (1 - cos t)/t^2 = (sin(t/2)/(t/2))^2
    np.testing.assert_allclose(jnp.linalg.det(T), det_ref, rtol=1e-14)


def test_lambda_derivative_is_spatial_spin():
    """d Lambda / d theta_k = skew(T^T e_k) Lambda (delta w = T^T delta theta, (F17))."""
    th = _random_thetas(6, seed=2)
    J = jax.jit(jax.vmap(jax.jacfwd(exp_map)))(th)
    Lam, T = jax.jit(jax.vmap(exp_map))(th), jax.jit(jax.vmap(tangent))(th)
    for n in range(len(th)):
        for k in range(3):
            np.testing.assert_allclose(J[n, :, :, k], skew(T[n].T[:, k]) @ Lam[n], atol=2e-15)


def test_tangent_derivative_is_jacobian_of_T_v():
    th = _random_thetas(8, seed=4)
    v = jnp.asarray(np.random.default_rng(3).normal(size=(8, 3)))
    ref = jax.jit(jax.vmap(jax.jacfwd(lambda t, w: tangent(t) @ w)))(th, v)
    got = jax.jit(jax.vmap(tangent_derivative))(th, v)
    np.testing.assert_allclose(got, ref, atol=4e-15)
    v = jnp.array([0.2, -1.0, 0.7])
    np.testing.assert_allclose(tangent_derivative(jnp.zeros(3), v), 0.5 * skew(v), atol=0)


def test_second_derivative_kernels_match_jacfwd():
    """second_coefficients = d(c2', c3')/d t2 (autodiff through both branches); the closed-form
    derivatives of Xi(theta; v) w with respect to theta and v equal jax.jacfwd of it, on both
    sides of SERIES_T2 and at theta = 0."""
    t2 = jnp.array([0.0, 1e-12, 1e-3, 0.7, 3.9999, 4.0, 4.5, 9.0, 30.0])
    got = jax.jit(jax.vmap(lambda x: jnp.stack(second_coefficients(x))))(t2)
    ref = jax.jit(jax.vmap(
        lambda x: jnp.stack([jax.grad(lambda y: coefficients(y)[i])(x) for i in (4, 5)])))(t2)
    np.testing.assert_allclose(got, ref, rtol=4e-15, atol=0)
    np.testing.assert_allclose(got[0], [1 / 360, 1 / 2520], rtol=1e-15)
    th = jnp.concatenate([_random_thetas(8, seed=5), jnp.array([[0.0, 0.0, 0.0], [2.5, -1.0, 0.3]])])
    rng = np.random.default_rng(6)
    v, w = (jnp.asarray(rng.normal(size=(10, 3))) for _ in range(2))
    X = lambda t, a, b: tangent_derivative(t, a) @ b
    ref_t, ref_v = jax.jit(jax.vmap(jax.jacfwd(X, argnums=(0, 1))))(th, v, w)
    got_t = jax.jit(jax.vmap(tangent_second_derivative))(th, v, w)
    got_v = jax.jit(jax.vmap(tangent_derivative_rate))(th, w)
    for got, ref in ((got_t, ref_t), (got_v, ref_v)):
        np.testing.assert_allclose(got, ref, atol=1e-14 * float(jnp.max(jnp.abs(ref))))
    assert float(jnp.max(jnp.abs(ref_t))) > 0.1  # not a vacuous comparison


def test_skew():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.7, -1.1])
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b), atol=1e-16)
    np.testing.assert_array_equal(skew(a), -skew(a).T)


# ---------------------------------------------------------------------------------------------
# rescale (F36)


def test_rescale_values():
    d = _DIRECTION / np.linalg.norm(_DIRECTION)
    for mag in [0.0, 1e-8, 1.0, np.pi - 1e-12]:  # unchanged, bit for bit
        np.testing.assert_array_equal(rescale(jnp.asarray(mag * d)), mag * d)
    # at |theta| = pi (to round-off) either theta or its antipode -theta: the same rotation
    th = jnp.asarray(np.pi * d)
    np.testing.assert_allclose(exp_map(rescale(th)), exp_map(th), atol=4e-15)
    for mag in [np.pi + 1e-9, 4.0, 2 * np.pi - 1e-3, 2 * np.pi, 5.5, 3 * np.pi - 1e-9]:  # F36 proper
        th = jnp.asarray(mag * d)
        ts = rescale(th)
        np.testing.assert_allclose(ts, mag * d * (1 - 2 * np.pi / mag), atol=1e-15)
        assert np.linalg.norm(ts) <= np.pi + 1e-12
        np.testing.assert_allclose(exp_map(ts), exp_map(th), atol=4e-15)
    for mag in [3 * np.pi + 0.1, 7.5 * np.pi]:  # beyond F36: still |theta*| <= pi, same Lambda
        th = jnp.asarray(mag * d)
        ts = rescale(th)
        assert np.linalg.norm(ts) <= np.pi + 1e-12
        np.testing.assert_allclose(exp_map(ts), exp_map(th), atol=1e-14)
    # near 2 pi, T(theta) is singular; T(theta*) is the identity to O(1e-3)
    th = jnp.asarray((2 * np.pi - 1e-3) * d)
    assert abs(jnp.linalg.det(tangent(th))) < 1e-7
    assert abs(jnp.linalg.det(tangent(rescale(th))) - 1.0) < 1e-6


def test_rescale_jit_vmap_grad():
    th = jnp.asarray(_random_thetas(6) * 1.9)  # some above pi, some below
    np.testing.assert_array_equal(jax.jit(jax.vmap(rescale))(th), np.stack([rescale(t) for t in th]))
    assert np.all(np.isfinite(jax.jacfwd(rescale)(jnp.zeros(3))))
    np.testing.assert_array_equal(jax.jacfwd(rescale)(jnp.zeros(3)), np.eye(3))


def _curve(t, th0, a, b):
    return th0 + t * a + 0.5 * t * t * b


@jax.jit
def _rates_check(th0, a, b):
    def path(t):
        return rescale(_curve(t, th0, a, b))

    def vel(t):
        return jax.jvp(path, (t,), (1.0,))[1]

    ts, tds, tdds = rescale_rates(th0, a, b)
    # Omega = T theta_dot, Omega_dot = T theta_ddot + Xi(theta; theta_dot) theta_dot
    om, om_s = tangent(th0) @ a, tangent(ts) @ tds
    od = tangent(th0) @ b + tangent_derivative(th0, a) @ a
    od_s = tangent(ts) @ tdds + tangent_derivative(ts, tds) @ tds
    exact = (path(0.0), vel(0.0), jax.jvp(vel, (0.0,), (1.0,))[1])
    return (ts, tds, tdds), exact, (om, om_s, od, od_s)


@pytest.mark.parametrize("mag", [4.0, 2 * np.pi - 0.05, 5.0])
def test_rescale_rates_are_time_derivatives(mag):
    """theta_dot*, theta_ddot* are the exact derivatives of rescale(theta(t)) (F36), and the
    material angular velocity and acceleration are preserved."""
    rng = np.random.default_rng(5)
    d = rng.normal(size=3)
    th0 = jnp.asarray(mag * d / np.linalg.norm(d))
    a, b = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.normal(size=3))

    (ts, tds, tdds), (p0, v0, a0), (om, om_s, od, od_s) = _rates_check(th0, a, b)
    assert np.linalg.norm(ts) <= np.pi
    np.testing.assert_allclose(ts, p0, atol=1e-15)
    np.testing.assert_allclose(tds, v0, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(tdds, a0, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(om_s, om, atol=1e-13)
    np.testing.assert_allclose(od_s, od, atol=1e-12)


def test_rescale_rates_unchanged_below_pi_and_fixed_axis():
    th, td, tdd = jnp.array([0.5, -1.0, 0.2]), jnp.array([1.0, 2.0, 3.0]), jnp.array([-1.0, 0.5, 4.0])
    out = rescale_rates(th, td, tdd)
    for x, y in zip(out, (th, td, tdd)):
        np.testing.assert_array_equal(x, y)
    # rotation about a fixed axis n: the rates are unchanged (T n = n)
    n = jnp.array([0.0, 0.6, 0.8])
    ts, tds, tdds = rescale_rates(4.0 * n, 2.0 * n, -3.0 * n)
    np.testing.assert_allclose(ts, (4.0 - 2 * np.pi) * n, atol=1e-15)
    np.testing.assert_allclose(tds, 2.0 * n, atol=1e-14)
    np.testing.assert_allclose(tdds, -3.0 * n, atol=1e-14)


# ---------------------------------------------------------------------------------------------
# transforms


def test_vmap_jit_equal_loop():
    th = _random_thetas(10, seed=7) * 1.5  # some rescaled
    v = jnp.asarray(np.random.default_rng(8).normal(size=(10, 3)))

    def everything(t, w):
        return (exp_map(t), exp_map_minus_identity(t), tangent(t), tangent_inv(t), skew(t),
                rescale(t), tangent_derivative(t, w), *rescale_rates(t, w, -w))  # fmt: skip

    batched = jax.jit(jax.vmap(everything))(th, v)
    one = jax.jit(everything)
    loop = [one(t, w) for t, w in zip(th, v)]
    for k, out in enumerate(batched):
        np.testing.assert_allclose(out, np.stack([o[k] for o in loop]), rtol=0, atol=1e-14)
