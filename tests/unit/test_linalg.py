"""Tests of beamjax.linalg: block-banded storage, assembly, block LU, solves and their derivatives.

Reference values are independent dense computations (numpy.linalg.solve, a numpy assembly loop,
jnp.linalg.solve gradients) and central finite differences. All systems use n_blocks = 12 so that
the jitted checks compile once per (w, b).
"""

import zlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from beamjax import linalg as la

N_BLOCKS = 12  # every grid system: compiled once per (w, b)
W_G, B_G, N_G = 2, 3, 6  # derivative / transform tests: 18 unknowns


# ----------------------------------------------------------------------------------------------
# test matrices (numpy, dense)
# ----------------------------------------------------------------------------------------------


def _band_mask(n_blocks, b, w):
    I = np.arange(n_blocks * b) // b
    return np.abs(I[:, None] - I[None, :]) <= w


def diag_dominant(rng, n_blocks, b, w):
    """Unsymmetric, strictly row diagonally dominant, block half-bandwidth w."""
    A = rng.normal(size=(n_blocks * b,) * 2) * _band_mask(n_blocks, b, w)
    A += np.diag(np.abs(A).sum(axis=1) + 1.0)
    return A


def spd(rng, n_blocks, b, w):
    """SPD C C^T + 0.1 I with C block lower triangular of lower bandwidth w (not dominant)."""
    I = np.arange(n_blocks * b) // b
    lower = (I[:, None] - I[None, :] >= 0) & (I[:, None] - I[None, :] <= w)
    C = (rng.normal(size=(n_blocks * b,) * 2) + 2.0 * np.eye(n_blocks * b)) * lower
    return C @ C.T + 0.1 * np.eye(n_blocks * b)


# Orders of saddle-point systems [[K, B^T], [B, 0]], blocks in global order: ("n", i) is node i;
# ("m", nodes) a multiplier block coupling those nodes, placed after them. The chain stiffness is
# free-free (every element matrix has the null vector (v, v)), except for w = 1 where K is SPD and
# one multiplier block constrains the last node.
SADDLE_ORDERS = {
    1: [("n", i) for i in range(11)] + [("m", (10,))],
    2: [("n", 0), ("m", (0,)), ("n", 1), ("n", 2), ("m", (1, 2)), ("n", 3), ("n", 4), ("n", 5),
        ("m", (4, 5)), ("n", 6), ("n", 7), ("n", 8)],
    3: [("n", 0), ("m", (0,)), ("n", 1), ("n", 2), ("m", (1, 2)), ("m", (2,)), ("n", 3), ("n", 4),
        ("n", 5), ("n", 6), ("m", (5, 6)), ("n", 7)],
}


def saddle(rng, b, w, order=None):
    """Saddle-point matrix with zero multiplier diagonal blocks, in the interleaved order."""
    order = SADDLE_ORDERS[w] if order is None else order
    pos = {tag: p for p, tag in enumerate(order)}
    n_nodes = sum(1 for kind, _ in order if kind == "n")
    A = np.zeros((len(order) * b,) * 2)
    sl = lambda p: slice(p * b, (p + 1) * b)  # noqa: E731
    for e in range(n_nodes - 1):  # chain elements: C^T C with C = [Ce, -Ce] (w>1) or SPD (w=1)
        Ce = rng.normal(size=(b, b)) + 5.0 * np.eye(b)
        C = np.hstack([Ce, -Ce]) if w > 1 else np.hstack([Ce, 0.5 * rng.normal(size=(b, b))])
        Ke = C.T @ C + (0 if w > 1 else np.eye(2 * b))
        ids = [pos[("n", e)], pos[("n", e + 1)]]
        for a in range(2):
            for c in range(2):
                A[sl(ids[a]), sl(ids[c])] += Ke[a * b:(a + 1) * b, c * b:(c + 1) * b]
    for kind, nodes in order:
        if kind != "m":
            continue
        p = pos[(kind, nodes)]
        for s, node in enumerate(nodes):  # a joint-like constraint [B1, B2] or a support B1
            Bc = (rng.normal(size=(b, b)) + 5.0 * np.eye(b)) * (1 if s == 0 else -1)
            if len(nodes) == 2 and b > 1:
                Bc[-1] = 0.0  # padded multiplier row: an identity row
            A[sl(p), sl(pos[("n", node)])] = Bc
            A[sl(pos[("n", node)]), sl(p)] = Bc.T
        if len(nodes) == 2 and b > 1:
            A[p * b + b - 1, p * b + b - 1] = 1.0
    return A


MAKERS = {"diag_dominant": diag_dominant, "spd": spd,
          "saddle": lambda rng, n_blocks, b, w: saddle(rng, b, w)}


# ----------------------------------------------------------------------------------------------
# jitted checks, compiled once per shape (jax.jit caches on shapes; b and w are in the shapes)
# ----------------------------------------------------------------------------------------------


@jax.jit
def _everything(band, rhs):
    f = la.band_factor(band)
    return dict(dense=la.band_to_dense(band), Ax=la.band_matvec(band, rhs), x=la.band_solve(f, rhs),
                xt=la.band_solve_transpose(f, rhs), x_dense=la.dense_solve(band, rhs), ok=f.ok())


_solve = jax.jit(la.solve)
_status = jax.jit(lambda band: (la.band_factor(band).ok(), la.band_factor(band).pivot_ratio,
                                la.band_factor(band).finite))


def _rel(x, ref):
    return np.linalg.norm(np.asarray(x).ravel() - ref.ravel()) / np.linalg.norm(ref)


CASES = [(kind, w, 6) for kind in MAKERS for w in (1, 2, 3)] + [
    (kind, 2, b) for kind in MAKERS for b in (1, 3)
]


@pytest.mark.parametrize("kind,w,b", CASES)
def test_solve_matches_numpy(kind, w, b):
    rng = np.random.default_rng(zlib.crc32(f"{kind}-{w}-{b}".encode()))
    A = MAKERS[kind](rng, N_BLOCKS, b, w)
    assert A.shape == (N_BLOCKS * b,) * 2
    # the test matrix really has block half-bandwidth w (and not less)
    I = np.arange(N_BLOCKS * b) // b
    nz = np.nonzero(A)
    assert np.max(np.abs(I[nz[0]] - I[nz[1]])) == w
    assert np.linalg.cond(A) < 1e5
    rhs = rng.normal(size=N_BLOCKS * b)
    out = _everything(la.band_from_dense(A, b, w), rhs)
    np.testing.assert_array_equal(out["dense"], A)  # band_to_dense(band_from_dense(A)) == A
    for key in ("Ax", "x", "xt", "x_dense"):
        assert out[key].shape == rhs.shape, key  # flat in, flat out
    assert _rel(out["Ax"], A @ rhs) < 1e-14
    x_ref = np.linalg.solve(A, rhs)
    for key in ("x", "x_dense"):
        assert _rel(out[key], x_ref) < 1e-10, key
    assert _rel(out["xt"], np.linalg.solve(A.T, rhs)) < 1e-10
    assert bool(out["ok"])


def test_saddle_has_zero_diagonal_multiplier_blocks():
    A = saddle(np.random.default_rng(0), 6, 2)
    for p, (kind, nodes) in enumerate(SADDLE_ORDERS[2]):
        if kind == "m":
            D = A[p * 6:(p + 1) * 6, p * 6:(p + 1) * 6]
            expect = np.zeros((6, 6))
            if len(nodes) == 2:
                expect[5, 5] = 1.0  # the padded identity row
            np.testing.assert_array_equal(D, expect)


@pytest.mark.parametrize("n_blocks,w,b", [(5, 0, 6), (2, 3, 3)])
def test_blocked_vectors_and_edge_bandwidths(n_blocks, w, b):
    """w = 0 (block diagonal) and w larger than the matrix; blocked (n_blocks, b) vectors."""
    rng = np.random.default_rng(1)
    A = diag_dominant(rng, n_blocks, b, min(w, n_blocks - 1))
    band = la.band_from_dense(A, b, w)
    assert band.shape == (n_blocks, 2 * w + 1, b, b)
    rhs = rng.normal(size=(n_blocks, b))
    out = _everything(band, rhs)
    for key in ("Ax", "x", "xt", "x_dense"):
        assert out[key].shape == (n_blocks, b), key  # blocked in, blocked out
    np.testing.assert_array_equal(out["dense"], A)
    np.testing.assert_allclose(out["Ax"].ravel(), A @ rhs.ravel(), rtol=1e-13)
    for key in ("x", "x_dense"):
        np.testing.assert_allclose(out[key].ravel(), np.linalg.solve(A, rhs.ravel()), rtol=1e-12)
    np.testing.assert_allclose(out["xt"].ravel(), np.linalg.solve(A.T, rhs.ravel()), rtol=1e-12)


def test_out_of_matrix_slots_are_ignored():
    rng = np.random.default_rng(2)
    A = diag_dominant(rng, N_BLOCKS, 3, 2)
    band = np.array(la.band_from_dense(A, 3, 2))
    assert np.all(band[0, :2] == 0) and np.all(band[-1, -2:] == 0) and np.all(band[1, 0] == 0)
    junk = band.copy()
    junk[0, :2] = 1e3
    junk[-1, -2:] = -7.0
    rhs = rng.normal(size=N_BLOCKS * 3)
    out = _everything(junk, rhs)
    np.testing.assert_array_equal(out["dense"], A)
    np.testing.assert_allclose(out["Ax"], A @ rhs, rtol=1e-13)
    for key in ("x", "x_dense"):
        np.testing.assert_allclose(out[key], np.linalg.solve(A, rhs), rtol=1e-12)
    np.testing.assert_allclose(out["xt"], np.linalg.solve(A.T, rhs), rtol=1e-12)
    # band_from_dense with a smaller w drops the blocks outside the band
    np.testing.assert_array_equal(_np_band_to_dense(la.band_from_dense(A, 3, 1)),
                                  A * _band_mask(N_BLOCKS, 3, 1))


# ----------------------------------------------------------------------------------------------
# singular pivots: status, not exceptions
# ----------------------------------------------------------------------------------------------


def test_singular_pivot_is_reported_inside_jit():
    rng = np.random.default_rng(3)
    ok, ratio, finite = _status(la.band_from_dense(saddle(rng, 3, 2), 3, 2))
    assert bool(ok) and bool(finite) and float(ratio) > 1e-6
    # multiplier block first: its diagonal block is exactly zero -> zero pivot, inf/nan result of
    # the block-by-block factorization (the core, pivot blocks of b) ...
    order = [("m", (0,))] + [("n", i) for i in range(11)]
    A = saddle(rng, 3, 2, order=order)
    assert np.linalg.cond(A) < 1e6  # the matrix itself is fine; only the ordering is not
    band = la.band_from_dense(A, 3, 2)
    core = jax.jit(la._factor)(band)
    assert not bool(core.ok()) and not bool(core.finite) and not float(core.pivot_ratio) > 0.0  # 0 or nan
    # ... which band_factor avoids: its pivot blocks group w = 2 blocks, and partial pivoting
    # inside [multiplier, node 0] finds the pivots
    ok, ratio, finite = _status(band)
    assert la._group_size(2, 3) == 2 and bool(ok) and bool(finite)
    out = _everything(band, np.ones(36))
    np.testing.assert_allclose(out["x"], out["x_dense"], rtol=1e-10, atol=1e-12)
    # free-free chain clamped only after its last node: the leading block (all nodes) is singular
    order = [("n", i) for i in range(11)] + [("m", (10,))]
    A = saddle(rng, 3, 2, order=order)
    assert np.linalg.matrix_rank(A[:33, :33]) == 33 - 3 and np.linalg.cond(A) < 1e6
    band = la.band_from_dense(A, 3, 2)
    core = jax.jit(la._factor)(band)
    assert not bool(core.ok()) and not float(core.pivot_ratio) > 1e-13
    ok, ratio, _ = _status(band)  # grouped: the multiplier shares the last pivot block, solvable
    assert bool(ok)
    np.testing.assert_allclose(_everything(band, np.ones(36))["x"], np.linalg.solve(A, np.ones(36)),
                               rtol=1e-9)
    # a singular matrix (that free-free chain alone) is reported by band_factor too
    ok, ratio, _ = _status(la.band_from_dense(A[:33, :33], 3, 2))
    assert not bool(ok) and not float(ratio) > 1e-13


# ----------------------------------------------------------------------------------------------
# assembly
# ----------------------------------------------------------------------------------------------


def _dense_assembly(blocks, ids, n_blocks):
    b = blocks.shape[-1]
    A = np.zeros((n_blocks * b,) * 2)
    for e in range(ids.shape[0]):
        for a in range(ids.shape[1]):
            for c in range(ids.shape[1]):
                i, j = ids[e, a], ids[e, c]
                A[i * b:(i + 1) * b, j * b:(j + 1) * b] += blocks[e, a, c]
    return A


def _np_band_to_dense(band):
    """Independent numpy reading of the storage rule band[i, w + j - i] = A_ij."""
    band = np.asarray(band)
    n_blocks, m, b, _ = band.shape
    w = (m - 1) // 2
    A = np.zeros((n_blocks * b,) * 2)
    for i in range(n_blocks):
        for j in range(max(0, i - w), min(n_blocks, i + w + 1)):
            A[i * b:(i + 1) * b, j * b:(j + 1) * b] = band[i, w + j - i]
    return A


def test_assemble_chain():
    rng = np.random.default_rng(4)
    ids = np.stack([np.arange(9), np.arange(1, 10)], axis=1)
    blocks = rng.normal(size=(9, 2, 2, 6, 6))
    assert la.bandwidth(ids) == 1
    band = jax.jit(lambda e: la.assemble_band(e, ids, 10, 1))(blocks)
    assert band.shape == (10, 3, 6, 6)
    assert np.all(np.asarray(band)[0, 0] == 0) and np.all(np.asarray(band)[-1, 2] == 0)
    ref = _dense_assembly(blocks, ids, 10)
    np.testing.assert_allclose(_np_band_to_dense(band), ref, rtol=1e-15)
    # storing it with a larger w gives the same matrix
    np.testing.assert_allclose(_np_band_to_dense(la.assemble_band(blocks, ids, 10, 3)), ref,
                               rtol=1e-15)


def test_assemble_two_beams_and_joint():
    rng = np.random.default_rng(5)
    # beam A nodes -> blocks 0..4, joint multiplier -> block 5, beam B nodes -> blocks 6..10
    beam_ids = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [6, 7], [7, 8], [8, 9], [9, 10]])
    joint_ids = np.array([[4, 5, 6]])  # couples non-adjacent blocks 4 and 6 through block 5
    beam = rng.normal(size=(8, 2, 2, 6, 6))
    joint = rng.normal(size=(1, 3, 3, 6, 6))
    w = max(la.bandwidth(beam_ids), la.bandwidth(joint_ids))
    assert (la.bandwidth(beam_ids), la.bandwidth(joint_ids), w) == (1, 2, 2)
    band = la.assemble_band(beam, beam_ids, 11, w) + la.assemble_band(joint, joint_ids, 11, w)
    ref = _dense_assembly(beam, beam_ids, 11) + _dense_assembly(joint, joint_ids, 11)
    np.testing.assert_allclose(_np_band_to_dense(band), ref, rtol=1e-15)
    assert np.all(ref[4 * 6:5 * 6, 6 * 6:7 * 6] != 0)  # the joint really couples 4 and 6
    # assembly is linear: its gradient w.r.t. an element block is a gather
    g = jax.grad(lambda e: jnp.sum(la.assemble_band(e, joint_ids, 11, w)[4, 4]))(joint)
    np.testing.assert_array_equal(g[0, 0, 2], np.ones((6, 6)))  # block (4, 6) -> slot w + 2
    assert float(jnp.sum(g)) == 36.0


def test_assemble_validation():
    ids = np.array([[0, 1], [1, 3]])
    blocks = np.zeros((2, 2, 2, 6, 6))
    with pytest.raises(ValueError, match="w = 1 is too small.*need w >= 2"):
        la.assemble_band(blocks, ids, 4, 1)
    with pytest.raises(ValueError, match="n_blocks = 3"):
        la.assemble_band(blocks, ids, 3, 2)
    with pytest.raises(ValueError, match="element_blocks has shape"):
        la.assemble_band(blocks[:1], ids, 4, 2)
    with pytest.raises(ValueError, match="static numpy"):
        jax.jit(lambda i: la.assemble_band(blocks, i, 4, 2))(ids)
    with pytest.raises(ValueError, match="integer"):
        la.bandwidth(ids.astype(float))


def test_shape_validation():
    band = jnp.zeros((4, 3, 6, 6))
    with pytest.raises(ValueError, match="band has shape"):
        la.band_factor(jnp.zeros((4, 2, 6, 6)))
    with pytest.raises(ValueError, match=r"rhs has shape \(23,\); need \(24,\)"):
        la.solve(band, jnp.zeros(23))
    with pytest.raises(ValueError, match="x has shape"):
        la.band_matvec(band, jnp.zeros((4, 5)))
    with pytest.raises(ValueError, match="multiple of b = 5"):
        la.band_from_dense(jnp.zeros((12, 12)), 5, 1)
    with pytest.raises(ValueError, match="w = -1"):
        la.band_from_dense(jnp.zeros((12, 12)), 6, -1)


# ----------------------------------------------------------------------------------------------
# derivatives (the (N_G, 2 W_G + 1, B_G, B_G) problem: 18 unknowns)
# ----------------------------------------------------------------------------------------------


def _grad_problem():
    rng = np.random.default_rng(6)
    A = diag_dominant(rng, N_G, B_G, W_G) - 0.3 * np.diag(np.ones(N_G * B_G))
    band = la.band_from_dense(A, B_G, W_G)
    rhs = jnp.asarray(rng.normal(size=N_G * B_G))
    c = jnp.asarray(rng.normal(size=N_G * B_G))
    j = np.arange(N_G)[:, None] + np.arange(2 * W_G + 1)[None, :] - W_G
    mask = jnp.asarray(((j >= 0) & (j < N_G))[:, :, None, None] * np.ones((1, 1, B_G, B_G)))
    return band, rhs, c, mask, rng


def _objective(solver, band, rhs, c):
    """A nonlinear scalar of the solution: 0.5 |x|^2 + c.x."""
    x = solver(band, rhs)
    return 0.5 * jnp.dot(x, x) + jnp.dot(c, x)


def test_grad_matches_finite_differences_and_dense():
    band, rhs, c, mask, rng = _grad_problem()
    grad = jax.jit(jax.grad(_objective, argnums=(1, 2)), static_argnums=0)
    g_band, g_rhs = grad(la.solve, band, rhs, c)
    d_band, d_rhs = grad(la.dense_solve, band, rhs, c)
    np.testing.assert_allclose(g_band, d_band, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(g_rhs, d_rhs, rtol=1e-10, atol=1e-13)
    assert float(jnp.max(jnp.abs(g_band * (1 - mask)))) == 0.0  # out-of-matrix slots: zero
    assert float(jnp.max(jnp.abs(g_band * mask))) > 1e-3
    # central differences along random in-matrix directions, step h = 1e-6
    h = 1e-6
    f = lambda B, r: float(_objective(_solve, B, r, c))  # noqa: E731
    for _ in range(3):
        V = jnp.asarray(rng.normal(size=band.shape)) * mask
        v = jnp.asarray(rng.normal(size=rhs.shape))
        fd = (f(band + h * V, rhs + h * v) - f(band - h * V, rhs - h * v)) / (2 * h)
        ad = float(jnp.sum(g_band * V) + jnp.dot(g_rhs, v))
        assert abs(fd - ad) < 1e-7 * abs(ad)


def test_jvp_matches_finite_differences_and_dense():
    band, rhs, c, mask, rng = _grad_problem()
    V = jnp.asarray(rng.normal(size=band.shape)) * mask
    v = jnp.asarray(rng.normal(size=rhs.shape))
    jvp = jax.jit(lambda solver, B, r, V, v: jax.jvp(solver, (B, r), (V, v)), static_argnums=0)
    x, dx = jvp(la.solve, band, rhs, V, v)
    xd, dxd = jvp(la.dense_solve, band, rhs, V, v)
    np.testing.assert_allclose(x, xd, rtol=1e-12)
    np.testing.assert_allclose(dx, dxd, rtol=1e-10, atol=1e-12)
    h = 1e-6
    fd = (_solve(band + h * V, rhs + h * v) - _solve(band - h * V, rhs - h * v)) / (2 * h)
    assert _rel(dx, np.asarray(fd)) < 1e-7


def _count_window_scans(jaxpr) -> int:
    """Number of scans (at any depth) whose carry holds the Schur window of the factorization
    ((W, W, g B_G, g B_G) for its pivot blocks of g blocks, W = ceil(W_G / g))."""
    g = la._group_size(W_G, B_G)
    window = (-(-W_G // g),) * 2 + (g * B_G,) * 2
    count = 0
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "scan":
            p = eqn.params
            carries = p["jaxpr"].in_avals[p["num_consts"]:p["num_consts"] + p["num_carry"]]
            count += any(a.shape == window for a in carries)
        for value in eqn.params.values():
            for sub in value if isinstance(value, tuple) else (value,):
                if isinstance(sub, jax.extend.core.ClosedJaxpr):
                    count += _count_window_scans(sub.jaxpr)
                elif isinstance(sub, jax.extend.core.Jaxpr):
                    count += _count_window_scans(sub)
    return count


def test_grad_does_not_differentiate_the_factorization():
    band, rhs, c, _, _ = _grad_problem()
    implicit = jax.make_jaxpr(jax.grad(lambda B, r: jnp.dot(c, la.solve(B, r)), argnums=(0, 1)))
    assert _count_window_scans(implicit(band, rhs).jaxpr) == 1  # the primal factorization only
    # the counter can fail: differentiating through band_factor adds the transposed scan
    through = jax.make_jaxpr(jax.grad(
        lambda B, r: jnp.dot(c, la.band_solve(la.band_factor(B), r)), argnums=(0, 1)))
    assert _count_window_scans(through(band, rhs).jaxpr) >= 2


# ----------------------------------------------------------------------------------------------
# transforms
# ----------------------------------------------------------------------------------------------


def test_vmap_equals_loop_and_no_retrace():
    rng = np.random.default_rng(7)
    bands = jnp.stack([la.band_from_dense(spd(rng, N_G, B_G, W_G), B_G, W_G) for _ in range(3)])
    rhss = jnp.asarray(rng.normal(size=(3, N_G * B_G)))

    @jax.jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def batched(bands, rhss):
        f = jax.vmap(la.band_factor)(bands)
        g = jax.vmap(jax.grad(lambda r: jnp.sum(la.solve(bands[0], r) ** 2)))(rhss)
        x = jax.vmap(lambda B, r, f: la.solve(B, r, factors=f))(bands, rhss, f)
        return x, g, f.min_pivot, f.max_pivot, f.ok()

    xs, g, min_pivot, max_pivot, ok = batched(bands, rhss)
    for k in range(3):
        np.testing.assert_allclose(xs[k], _solve(bands[k], rhss[k]), rtol=1e-12)  # pure vs LAPACK pivots
        np.testing.assert_allclose(xs[k], np.linalg.solve(la.band_to_dense(bands[k]), rhss[k]),
                                   rtol=1e-10)
        # gradient of |x|^2 w.r.t. rhs: 2 A^{-T} x
        A0 = np.asarray(la.band_to_dense(bands[0]))
        np.testing.assert_allclose(g[k], 2 * np.linalg.solve(A0.T, np.linalg.solve(A0, rhss[k])),
                                   rtol=1e-10)
    assert ok.shape == min_pivot.shape == (3,) and bool(jnp.all(ok))
    assert bool(jnp.all((0 < min_pivot) & (min_pivot <= max_pivot)))
    # second call, same shapes, new values: no retrace (assert_max_traces would raise)
    xs2 = batched(2.0 * bands, rhss)[0]
    np.testing.assert_allclose(xs2, 0.5 * xs, rtol=1e-12)


def test_batched_factorization_is_lapack_free_and_equals_the_single_one():
    """Under vmap the pivot blocks are factored by the jax.numpy LU (no LAPACK custom call, whose
    batched kernels deadlock sweeps over several CPU devices); it makes the same pivot choices
    and factors as LAPACK getrf, and batched solves equal the single (LAPACK) ones."""
    rng = np.random.default_rng(11)
    blocks = jnp.asarray(rng.normal(size=(40, B_G, B_G)))
    mine = jax.vmap(la._block_lu_pure)(blocks)
    ref = jax.vmap(lambda d: jax.lax.linalg.lu(d)[::2])(blocks)
    np.testing.assert_array_equal(mine[1], ref[1])
    np.testing.assert_allclose(mine[0], ref[0], rtol=0, atol=1e-13 * float(jnp.max(jnp.abs(ref[0]))))
    bands = jnp.stack([la.band_from_dense(spd(rng, N_G, B_G, W_G), B_G, W_G) for _ in range(3)])
    rhss = jnp.asarray(rng.normal(size=(3, N_G * B_G)))
    batched = jax.jit(jax.vmap(lambda B, r: la.band_solve(la.band_factor(B), r)))
    hlo = batched.lower(bands, rhss).compile().as_text()
    assert "custom-call(" not in hlo and "custom_call_target" not in hlo
    single = jax.jit(lambda B, r: la.band_solve(la.band_factor(B), r))
    assert "custom-call(" in single.lower(bands[0], rhss[0]).compile().as_text()  # LAPACK: one block
    x = batched(bands, rhss)
    for k in range(3):
        np.testing.assert_allclose(x[k], single(bands[k], rhss[k]), rtol=1e-12, atol=1e-14)
        t = jax.vmap(lambda B, r: la.band_solve_transpose(la.band_factor(B), r))(bands, rhss)[k]
        np.testing.assert_allclose(t, np.linalg.solve(la.band_to_dense(bands[k]).T, rhss[k]), rtol=1e-10)
