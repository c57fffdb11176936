"""Shift-invert subspace iteration on block-banded matrices (beamjax/solvers/modal.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sla

from beamjax.linalg import band_from_dense
from beamjax.solvers.modal import band_eigenpairs, band_eigensolve, default_subspace, stiffness_mass_scale

# one compilation per (shapes, n_modes, n_iterations, subspace)
solve = jax.jit(band_eigensolve, static_argnums=(2, 3, 4))


def _chain(k, m, fixed_free=True):
    """Dense K, M of a chain of springs k (n,) and masses m (n,); spring 0 grounds mass 0 if fixed_free."""
    k = jnp.asarray(k, dtype=float)
    k_right = jnp.concatenate([k[1:], jnp.zeros(1)])  # spring between mass i and i+1
    k_left = k if fixed_free else k.at[0].set(0.0)
    K = jnp.diag(k_left + k_right) - jnp.diag(k[1:], 1) - jnp.diag(k[1:], -1)
    return K, jnp.diag(jnp.asarray(m, dtype=float))


def _assert_m_orthonormal(modes, M_dense, atol=1e-12):
    G = np.asarray(modes) @ np.asarray(M_dense) @ np.asarray(modes).T
    np.testing.assert_allclose(G, np.eye(G.shape[0]), atol=atol)


def _assert_same_modes(modes, reference, M_dense, atol):
    # reference columns M-normalised; equal up to sign
    c = np.asarray(modes) @ np.asarray(M_dense) @ np.asarray(reference)
    np.testing.assert_allclose(np.abs(np.diag(c)), 1.0, atol=atol)


# ---------------------------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------------------------


def test_fixed_free_chain_closed_form():
    N, k, m = 40, 3.0, 2.0
    K, M = _chain(np.full(N, k), np.full(N, m))
    sol = solve(band_from_dense(K, 1, 1), band_from_dense(M, 1, 0), 6, 100, None, 0.0, 1e-10)
    j = np.arange(1, 7)
    exact = 4 * k / m * np.sin((2 * j - 1) * np.pi / (2 * (2 * N + 1))) ** 2
    np.testing.assert_allclose(sol.eigenvalues, exact, rtol=1e-11)
    assert bool(sol.converged) and int(sol.iterations) < 100
    assert np.all(np.asarray(sol.residual) <= 1e-10)
    # phi_j(i) = sin((2j-1) i pi / (2N+1)), i = 1..N
    i = np.arange(1, N + 1)
    shapes = np.sin(np.outer(i, 2 * j - 1) * np.pi / (2 * N + 1))
    shapes /= np.sqrt(np.sum(m * shapes**2, axis=0))
    _assert_same_modes(sol.modes, shapes, M, atol=1e-10)
    _assert_m_orthonormal(sol.modes, M)
    # sign convention: the largest entry of each mode is positive
    modes = np.asarray(sol.modes)
    assert np.all(modes[np.arange(6), np.argmax(np.abs(modes), axis=1)] > 0)


@pytest.mark.parametrize("shift_factor", [0.1, 1e-7])
def test_free_free_chain_needs_a_negative_shift(shift_factor):
    # rigid-body mode lambda = 0: K is singular, sigma < 0 makes K - sigma M regular. A tiny
    # |sigma| makes K - sigma M ill-conditioned (cond ~ 1e11): the residual stalls at its
    # round-off floor above tol, which the stall test accepts while the eigenvalues stay exact
    N, k, m = 40, 3.0, 2.0
    K, M = _chain(np.full(N, k), np.full(N, m), fixed_free=False)
    j = np.arange(6)
    exact = 4 * k / m * np.sin(j * np.pi / (2 * N)) ** 2  # lambda_0 = 0
    shift = float(-shift_factor * exact[1])
    sol = solve(band_from_dense(K, 1, 1), band_from_dense(M, 1, 0), 6, 100, None, shift, 1e-10)
    np.testing.assert_allclose(sol.eigenvalues[0], 0.0, atol=1e-12 * exact[1])
    np.testing.assert_allclose(sol.eigenvalues[1:], exact[1:], rtol=1e-11)
    np.testing.assert_allclose(np.abs(sol.modes[0]), 1 / np.sqrt(N * m), rtol=1e-9)  # rigid translation
    assert bool(sol.converged) and int(sol.iterations) < 30
    if shift_factor < 1e-3:
        assert float(jnp.max(sol.residual)) > 1e-10  # stopped by the stall test, not by tol


def test_six_dof_blocks_with_supported_node_closed_form():
    """Six independent fixed-free chains (one per DOF) mixed by a rotation of the nodal DOFs.

    Block 0 is a supported node: identity rows/columns in K, zero in M. The spectrum is the union
    of the six chains' closed-form spectra; the supported block of every mode is zero. (Same
    shapes as the random test below: one compilation.)
    """
    N = 19
    kd = np.array([1.0, 2.0, 3.0, 5.0, 7.0, 11.0])
    md = np.array([1.0, 1.5, 0.7, 2.0, 1.1, 3.0])
    rng = np.random.default_rng(1)
    Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    K = np.zeros((6 * (N + 1), 6 * (N + 1)))
    M = np.zeros_like(K)
    K[:6, :6] = np.eye(6)
    for d in range(6):
        Kc, Mc = _chain(np.full(N, kd[d]), np.full(N, md[d]))
        idx = 6 + 6 * np.arange(N) + d
        K[np.ix_(idx, idx)] = Kc
        M[np.ix_(idx, idx)] = Mc
    R = sla.block_diag(np.eye(6), *([Q] * N))  # q = R q': dense 6x6 blocks, same spectrum
    K, M = R.T @ K @ R, R.T @ M @ R
    sol = solve(band_from_dense(K, 6, 1), band_from_dense(M, 6, 1), 6, 200, None, 0.0, 1e-10)
    j = np.arange(1, N + 1)
    s2 = np.sin((2 * j - 1) * np.pi / (2 * (2 * N + 1))) ** 2
    exact = np.sort(np.concatenate([4 * kd[d] / md[d] * s2 for d in range(6)]))[:6]
    assert np.min(np.diff(exact)) > 1e-3  # distinct
    np.testing.assert_allclose(sol.eigenvalues, exact, rtol=1e-11)
    np.testing.assert_allclose(sol.modes[:, :6], 0.0, atol=0)
    _assert_m_orthonormal(sol.modes, M)
    resid = K @ np.asarray(sol.modes).T - M @ np.asarray(sol.modes).T * np.asarray(sol.eigenvalues)
    assert np.max(np.abs(resid)) < 1e-10 * np.max(np.abs(K))
    assert bool(sol.converged)


# ---------------------------------------------------------------------------------------------
# random banded problems and saddle points vs dense references
# ---------------------------------------------------------------------------------------------


def _random_spd_band(rng, n_blocks, b, diag_shift):
    """Dense ``B B^T + I`` with B block lower bidiagonal: SPD, block half-bandwidth 1."""
    n = n_blocks * b
    B = np.zeros((n, n))
    for i in range(n_blocks):
        s = slice(i * b, (i + 1) * b)
        B[s, s] = rng.normal(size=(b, b)) + diag_shift * np.eye(b)
        if i:
            B[s, slice((i - 1) * b, i * b)] = rng.normal(size=(b, b))
    return B @ B.T + np.eye(n)


def test_random_spd_band_matches_scipy():
    rng = np.random.default_rng(11)
    n_blocks, b = 20, 6
    K = _random_spd_band(rng, n_blocks, b, 0.5)
    M = _random_spd_band(rng, n_blocks, b, 3.0)
    ref_vals, ref_vecs = sla.eigh(K, M, subset_by_index=[0, 5])
    sol = solve(band_from_dense(jnp.asarray(K), b, 1), band_from_dense(jnp.asarray(M), b, 1),
                6, 200, None, 0.0, 1e-10)
    np.testing.assert_allclose(sol.eigenvalues, ref_vals, rtol=1e-8)
    _assert_same_modes(sol.modes, ref_vecs, M, atol=1e-8)
    _assert_m_orthonormal(sol.modes, M, atol=1e-11)
    assert bool(sol.converged)


@pytest.mark.parametrize("lumped", [False, True])
def test_cantilever_beam_with_element_stiffness_and_inertia(lumped):
    """19 beam elements (beamjax.element stiffness, beamjax.inertia mass), node 0 clamped.

    Axial and torsion modes have exact discrete closed forms (theta = pi/(2N), h = L/N):
    consistent axial ``6 EA/(m h^2) (1 - cos theta)/(2 + cos theta)``, lumped axial
    ``4 EA/(m h^2) sin^2(theta/2)``, torsion (rotary inertia lumped) ``4 GJ/(J1 h^2) sin^2(theta/2)``.
    Bending is compared with Euler-Bernoulli, ``(beta L)^4 EI/(m L^4)``.
    """
    from beamjax.element import element_tangent
    from beamjax.inertia import element_iteration_mass

    n_el, L, m = 19, 1.0, 1.0
    EA, EI2, EI3, GJ, J1 = 100.0, 1.0, 2.0, 0.5, 0.01
    x = np.linspace(0.0, L, n_el + 1)
    X = np.stack([x, 0 * x, 0 * x], axis=1)
    X_e = jnp.asarray(np.stack([X[:-1], X[1:]], axis=1))
    E_e = jnp.tile(jnp.eye(3), (n_el, 2, 1, 1))
    D = jnp.diag(jnp.array([EA, EI2, EI3, 1e5, 1e5, GJ, 0.0, 0.0, 0.0]))
    J = jnp.diag(jnp.array([J1, 1e-6, 1e-6]))
    k_e = np.asarray(jax.jit(jax.vmap(lambda a, e: element_tangent(a, e, jnp.zeros(12), D)))(X_e, E_e))
    mass = jax.vmap(lambda a, e: element_iteration_mass(a, e, jnp.zeros(12), m, J, lumped))
    m_e = np.asarray(jax.jit(mass)(X_e, E_e))
    n = 6 * (n_el + 1)
    K, M = np.zeros((n, n)), np.zeros((n, n))
    for e in range(n_el):
        s = slice(6 * e, 6 * e + 12)
        K[s, s] += k_e[e]
        M[s, s] += m_e[e]
    K[:6], K[:, :6], M[:6], M[:, :6] = 0.0, 0.0, 0.0, 0.0
    K[:6, :6] = np.eye(6)  # clamped node: identity K, zero M
    sol = solve(band_from_dense(jnp.asarray(K), 6, 1), band_from_dense(jnp.asarray(M), 6, 1),
                6, 200, None, 0.0, 1e-10)
    lam = np.asarray(sol.eigenvalues)
    h, th = L / n_el, np.pi / (2 * n_el)
    torsion = 4 * GJ / (J1 * h**2) * np.sin(th / 2) ** 2
    if lumped:
        axial = 4 * EA / (m * h**2) * np.sin(th / 2) ** 2
    else:
        axial = 6 * EA / (m * h**2) * (1 - np.cos(th)) / (2 + np.cos(th))
    np.testing.assert_allclose(lam[[2, 3]], [torsion, axial], rtol=1e-10)
    b1 = 1.875104068711961**4 / L**4 / m
    np.testing.assert_allclose(lam[[0, 1]], [b1 * EI2, b1 * EI3], rtol=2e-3)
    b2 = 4.694091132974175**4 / L**4 / m
    np.testing.assert_allclose(lam[[4, 5]], [b2 * EI2, b2 * EI3], rtol=1.5e-2)
    assert bool(sol.converged)


# saddle point [[K, B^T], [B, 0]]: 10 nodes of 6 DOFs (free-free element chain), a clamp
# multiplier block after node 0 and a 3-row constraint block (padded to 6 rows) after node 5
N_NODES, B_SIZE = 10, 6
_rng = np.random.default_rng(5)
_S = [(_a := _rng.normal(size=(6, 6))) @ _a.T + 2 * np.eye(6) for _ in range(N_NODES - 1)]
_MR = [(_a := _rng.normal(size=(6, 6))) @ _a.T + np.eye(6) for _ in range(N_NODES - 1)]
_B1 = _rng.normal(size=(3, 12))
_DB1 = _rng.normal(size=(3, 12))  # direction of the differentiated constraint change
ORDER = [0, "c0", 1, 2, 3, 4, 5, "c1", 6, 7, 8, 9]  # block order
_NODE_BLOCK = {node: i for i, node in enumerate(ORDER) if not isinstance(node, str)}


def _node_matrices():
    n = 6 * N_NODES
    K, M = np.zeros((n, n)), np.zeros((n, n))
    for e in range(N_NODES - 1):
        s = slice(6 * e, 6 * e + 12)
        K[s, s] += np.kron(np.array([[1.0, -1.0], [-1.0, 1.0]]), _S[e])
        M[s, s] += np.kron(np.array([[2.0, 1.0], [1.0, 2.0]]) / 6, _MR[e])
    return K, M


def _constraints(t):
    """(9, 60) constraint matrix: clamp of node 0 and 3 rows on nodes 4, 5 (``B1 + t dB1``)."""
    C = jnp.zeros((9, 6 * N_NODES))
    C = C.at[:6, :6].set(jnp.eye(6))
    return C.at[6:, 24:36].set(_B1 + t * _DB1)


def _saddle_dense(t):
    Kq, Mq = _node_matrices()
    C = _constraints(t)
    n = 6 * len(ORDER)
    rows = np.concatenate(
        [np.arange(6) + 6 * _NODE_BLOCK[i] for i in range(N_NODES)]
    )  # positions of node DOFs in the block order
    r0 = 6 * ORDER.index("c0") + np.arange(6)
    r1 = 6 * ORDER.index("c1") + np.arange(6)
    K = jnp.zeros((n, n)).at[np.ix_(rows, rows)].set(Kq)
    M = jnp.zeros((n, n)).at[np.ix_(rows, rows)].set(Mq)
    K = K.at[np.ix_(r0, rows)].set(C[:6]).at[np.ix_(rows, r0)].set(C[:6].T)
    K = K.at[np.ix_(r1[:3], rows)].set(C[6:]).at[np.ix_(rows, r1[:3])].set(C[6:].T)
    K = K.at[r1[3:], r1[3:]].set(1.0)  # padded multiplier rows: identity
    return K, M, rows


SADDLE_WEIGHTS = jnp.array([1.0, 0.5, 0.25])


@jax.jit
def _saddle_solve_and_gradient(t):
    """Solution at ``t`` and ``d/dt`` of a weighted sum of the three lowest eigenvalues."""

    def objective(s):
        K, M, _ = _saddle_dense(s)
        sol = band_eigensolve(band_from_dense(K, 6, 2), band_from_dense(M, 6, 2), 6)
        return SADDLE_WEIGHTS @ sol.eigenvalues[:3], sol

    (_, sol), grad = jax.value_and_grad(objective, has_aux=True)(t)
    return sol, grad


def _null_space_reference(t):
    Kq, Mq = _node_matrices()
    Z = sla.null_space(np.asarray(_constraints(t)))
    vals, y = sla.eigh(Z.T @ Kq @ Z, Z.T @ Mq @ Z, subset_by_index=[0, 5])
    return vals, Z @ y, Kq, Mq


def test_saddle_point_matches_null_space_projection():
    sol, _ = _saddle_solve_and_gradient(0.0)
    vals, vecs, Kq, Mq = _null_space_reference(0.0)
    np.testing.assert_allclose(sol.eigenvalues, vals, rtol=1e-9)
    K, M, rows = _saddle_dense(0.0)
    q = np.asarray(sol.modes)[:, rows]
    _assert_same_modes(q, vecs, Mq, atol=1e-8)
    _assert_m_orthonormal(q, Mq, atol=1e-11)
    # the full saddle system holds, multiplier rows included (B q = 0), padded rows are zero
    phi = np.asarray(sol.modes).T
    resid = np.asarray(K) @ phi - np.asarray(M) @ phi * np.asarray(sol.eigenvalues)
    assert np.max(np.abs(resid)) < 1e-9 * np.max(np.abs(K))
    r1 = 6 * ORDER.index("c1")
    np.testing.assert_allclose(sol.modes[:, r1 + 3 : r1 + 6], 0.0, atol=1e-12)
    assert bool(sol.converged)


def test_saddle_eigenvalue_derivative_through_constraints():
    # d lambda/dt with the constraint B(t): the multiplier components carry it (phi^T dK phi)
    h = 1e-5
    _, g = _saddle_solve_and_gradient(0.0)
    fd = SADDLE_WEIGHTS @ (_null_space_reference(h)[0][:3] - _null_space_reference(-h)[0][:3]) / (2 * h)
    assert abs(float(g)) > 1e-3
    np.testing.assert_allclose(g, fd, rtol=1e-6)


# ---------------------------------------------------------------------------------------------
# derivatives, transforms, rank, cost
# ---------------------------------------------------------------------------------------------

N_SMALL = 12
K_PARAMS = jnp.asarray(np.random.default_rng(2).uniform(1.0, 3.0, N_SMALL))
M_PARAMS = jnp.asarray(np.random.default_rng(3).uniform(0.5, 2.0, N_SMALL))
WEIGHTS = jnp.array([1.0, 0.3, 0.1])


def _small_bands(k, m):
    K, M = _chain(k, m)
    return band_from_dense(K, 1, 1), band_from_dense(M, 1, 0)


def _objective_banded(k, m):
    return WEIGHTS @ band_eigenpairs(*_small_bands(k, m), 3)[0]


def _objective_dense(k, m):
    K, M = _chain(k, m)
    s = 1.0 / jnp.sqrt(m)
    return WEIGHTS @ jnp.linalg.eigh(s[:, None] * K * s[None, :])[0][:3]


banded_value_and_grad = jax.jit(jax.value_and_grad(_objective_banded, argnums=(0, 1)))
dense_value_and_grad = jax.jit(jax.value_and_grad(_objective_dense, argnums=(0, 1)))


def test_eigenvalue_gradients_match_dense_eigh_and_central_differences():
    value, (gk, gm) = banded_value_and_grad(K_PARAMS, M_PARAMS)
    value_dense, (dk, dm) = dense_value_and_grad(K_PARAMS, M_PARAMS)
    np.testing.assert_allclose(value, value_dense, rtol=1e-12)
    np.testing.assert_allclose(gk, dk, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(gm, dm, rtol=1e-9, atol=1e-12)
    h = 1e-6
    f = lambda k, m: banded_value_and_grad(k, m)[0]
    for i in (0, 5, N_SMALL - 1):
        e = jnp.zeros(N_SMALL).at[i].set(h)
        fd_k = (f(K_PARAMS + e, M_PARAMS) - f(K_PARAMS - e, M_PARAMS)) / (2 * h)
        fd_m = (f(K_PARAMS, M_PARAMS + e) - f(K_PARAMS, M_PARAMS - e)) / (2 * h)
        np.testing.assert_allclose(gk[i], fd_k, rtol=1e-6)
        np.testing.assert_allclose(gm[i], fd_m, rtol=1e-6)


def test_vmap_and_forward_mode():
    # lambda(s K) = s lambda(K): values and the JVP (d/ds = lambda(K)) over a batch of scales
    scales = jnp.array([0.5, 1.0, 4.0])
    Kb, Mb = _small_bands(K_PARAMS, M_PARAMS)
    eig = lambda s: band_eigenpairs(s * Kb, Mb, 3)[0]
    lam, dlam = jax.jit(jax.vmap(lambda s: jax.jvp(eig, (s,), (1.0,))))(scales)
    base = np.linalg.eigh(np.asarray(_chain(K_PARAMS, M_PARAMS)[0])
                          / np.sqrt(np.outer(M_PARAMS, M_PARAMS)))[0][:3]
    np.testing.assert_allclose(lam, scales[:, None] * base, rtol=1e-11)
    np.testing.assert_allclose(dlam, np.tile(base, (3, 1)), rtol=1e-9)


def test_surplus_subspace_directions_and_missing_modes():
    # 4 of 12 DOFs supported (identity K, zero M): only 8 finite eigenvalues; ask for 9 with a
    # subspace of 10: the 8 existing pairs converge, the missing one is NaN and flagged
    K, M = _chain(K_PARAMS, M_PARAMS)
    free = np.arange(4, N_SMALL)
    Kf, Mf = np.asarray(K)[np.ix_(free, free)], np.asarray(M)[np.ix_(free, free)]
    K = jnp.zeros_like(K).at[np.ix_(free, free)].set(Kf).at[np.arange(4), np.arange(4)].set(1.0)
    M = jnp.zeros_like(M).at[np.ix_(free, free)].set(Mf)
    sol = solve(band_from_dense(K, 1, 1), band_from_dense(M, 1, 0), 9, 40, 10, 0.0, 1e-10)
    np.testing.assert_allclose(sol.eigenvalues[:8], sla.eigh(Kf, Mf, eigvals_only=True), rtol=1e-11)
    assert np.all(np.asarray(sol.residual[:8]) <= 1e-10)
    assert np.isnan(float(sol.eigenvalues[8])) and not bool(sol.converged)
    np.testing.assert_allclose(sol.modes[:8, :4], 0.0, atol=0)
    assert (default_subspace(3, N_SMALL) == 11 and default_subspace(6, 1000) == 14
            and default_subspace(20, 1000) == 40)


def _max_intermediate_size(jaxpr):
    """Largest array (element count) produced anywhere in a jaxpr, sub-jaxprs included."""
    best = 0
    for eqn in jaxpr.eqns:
        for v in eqn.outvars:
            best = max(best, int(np.prod(getattr(v.aval, "shape", ()))))
        for p in eqn.params.values():
            for sub in p if isinstance(p, (list, tuple)) else [p]:
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    best = max(best, _max_intermediate_size(inner))
    return best


def test_cost_per_iteration_is_linear_no_dense_matrix():
    sizes = {}
    for n_blocks in (50, 100):
        rng = np.random.default_rng(0)
        n = 6 * n_blocks
        Kb = jnp.asarray(rng.normal(size=(n_blocks, 3, 6, 6)))
        Mb = jnp.asarray(rng.normal(size=(n_blocks, 1, 6, 6)))
        jaxpr = jax.make_jaxpr(lambda a, m: band_eigenpairs(a, m, 6))(Kb, Mb)
        sizes[n] = _max_intermediate_size(jaxpr.jaxpr)
        assert sizes[n] <= 20 * n < n * n  # band (18 n), p x n iterates (14 n): never n x n
    assert 1.9 < sizes[600] / sizes[300] <= 2.0  # memory linear in n (band padding adds a constant)


def test_argument_validation():
    Kb, Mb = _small_bands(K_PARAMS, M_PARAMS)
    with pytest.raises(ValueError, match="K_band has shape"):
        band_eigenpairs(Kb[0], Mb, 2)
    with pytest.raises(ValueError, match="M_band has"):
        band_eigenpairs(Kb, jnp.zeros((N_SMALL - 1, 1, 1, 1)), 2)
    with pytest.raises(ValueError, match="n_modes"):
        band_eigenpairs(Kb, Mb, 0)
    with pytest.raises(ValueError, match="n_modes = 13 exceeds"):
        band_eigenpairs(Kb, Mb, 13)
    with pytest.raises(ValueError, match="subspace = 2 is invalid"):
        band_eigenpairs(Kb, Mb, 3, subspace=2)
    with pytest.raises(ValueError, match="subspace = 13 is invalid"):
        band_eigenpairs(Kb, Mb, 3, subspace=13)
    with pytest.raises(ValueError, match="n_iterations"):
        band_eigenpairs(Kb, Mb, 3, n_iterations=0)


def test_stiffness_mass_scale_is_the_largest_translational_diagonal_ratio():
    # 2 blocks: K_ii = 1..12, M_ii = 2 but 0 at block 1's uz (a supported dof); rotations not counted
    K = np.zeros((2, 3, 6, 6))
    K[:, 1] = np.stack([np.diag(np.arange(1.0, 7.0)), np.diag(np.arange(7.0, 13.0))])
    m = np.full((2, 6), 2.0)
    m[1, 2] = 0.0
    M = np.stack([np.diag(r) for r in m])[:, None]
    translational = np.tile([True, True, True, False, False, False], (2, 1))
    assert float(stiffness_mass_scale(jnp.asarray(K), jnp.asarray(M), translational)) == 8.0 / 2.0
    assert float(stiffness_mass_scale(jnp.asarray(K), jnp.asarray(M), np.zeros((2, 6), bool))) == 0.0
