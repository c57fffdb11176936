"""Lowest eigenpairs of ``K phi = omega^2 M phi`` for block-banded matrices in O(N) per iteration.

The numerical core of the modal analysis (natural frequencies and mode shapes about the undeformed
state or a static equilibrium; the model-level wrapper assembles ``K`` = tangent stiffness
including the geometric stiffness at that state, and ``M`` = mass). Method: **shift-invert subspace
iteration** (Bathe 1971; Bathe, *Finite Element Procedures*, §11.6) with the O(N) block-banded LU
of :mod:`beamjax.linalg`:

1. factor ``A = K - sigma M`` once (:func:`beamjax.linalg.band_factor`);
2. iterate ``Y = A^{-1} M X`` on a block of ``p`` vectors (``p`` = ``subspace``, default
   ``max(2m, m + 8)`` for ``m`` wanted modes, at most ``n``);
3. M-orthonormalise the block, ``Q = R^{-T} Y`` with ``R^T R = Y M Y^T`` (Cholesky), computed
   stably by classical Gram-Schmidt with re-orthogonalisation in the M inner product; because
   ``(K - sigma M) Y = M X``, the same combinations of ``M X`` give ``(K - sigma M) Q`` without
   any product with ``K``. Rayleigh-Ritz: ``jnp.linalg.eigh`` of the small projected matrix
   ``Q (K - sigma M) Q^T`` (p x p); the new ``X`` are the Ritz vectors, nearest to ``sigma`` first;
4. stop when every wanted Ritz pair ``(mu_i = lambda_i - sigma, x_i)`` (``x_i^T M x_i = 1``)
   satisfies ``|| mu_i A^{-1} M x_i - x_i ||_M <= tol`` (a relative residual of the shift-inverted
   operator; it bounds the eigenvector error by about ``tol |mu_i| / gap_i`` and the eigenvalue
   error by about ``tol^2 |mu_i|``); or when that residual has stalled at its round-off floor
   (about ``eps cond(K - sigma M)``, which can exceed ``tol`` for stiff models) for
   ``STALL_ITERATIONS`` iterations, which counts as converged if the wanted eigenvalues then
   change by less than ``STALL_EIGENVALUE_RTOL`` (relative to ``lambda - sigma``) or than their
   round-off, ``STALL_NOISE eps`` times the scale ``max_i A_ii / M_ii`` of ``A = K - sigma M``
   (which decides for a rigid-body pair, whose ``lambda - sigma = -sigma`` can be small); or after
   ``n_iterations`` iterations.

The loop is a ``lax.while_loop``. Cost per iteration O(n_blocks w^2 b^2 p + n p^2): ``p`` banded
solves and matvecs and ``p x p`` dense algebra. No ``n x n`` array is formed anywhere.

Matrices (docs/formulation.md §8, ``beamjax.linalg`` conventions): ``K_band`` and ``M_band`` are
``(n_blocks, 2w+1, b, b)`` band arrays (their half-bandwidths may differ, e.g. a lumped ``M`` with
``w = 0``), symmetric. ``K`` may be an indefinite saddle-point matrix ``[[K, B^T], [B, 0]]`` whose
Lagrange-multiplier blocks (ordered after the nodes they couple; padded multiplier rows are
identity rows) have zero rows and columns of ``M``; supported DOFs have identity rows/columns in
``K`` and zero ones in ``M``. Then every iterate satisfies the constraints exactly (``B q = 0``,
supported DOFs 0) and the Ritz pairs are those of the constrained problem: the infinite
eigenvalues of the singular pencil never appear. Mode vectors carry all ``n`` entries
(multiplier components included).

Shift ``sigma``: the pairs nearest ``sigma`` are found, so ``sigma`` must lie *below* the lowest
wanted eigenvalue, and ``K - sigma M`` must satisfy the banded LU's ordering rule (every leading
principal block submatrix nonsingular, see :mod:`beamjax.linalg`). ``sigma = 0`` suits a supported
structure (``K`` positive definite on the constraint manifold). A free-floating structure (rigid
body modes, ``K`` singular) needs ``sigma < 0``, e.g. ``-0.1`` times the first elastic
eigenvalue: the first iterates span directions as weak as ``(lambda_1 - sigma)/(lambda_p - sigma)``
relative to the strongest, and directions weaker than ``RANK_RTOL`` are lost.

Derivatives: eigenvalues are differentiable through a ``jax.custom_jvp``: for a simple eigenvalue
with M-normalised mode ``phi``, ``d lambda = phi^T (dK - lambda dM) phi`` (the iterations are never
differentiated; ``jax.grad`` and ``jax.jacfwd`` both work). Mode shapes are returned through
``lax.stop_gradient``: they are constants for differentiation.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import lax

from .._config import solver_jit
from ..linalg import band_factor, band_matvec, band_solve
from .status import RESULTS, ROUNDOFF, SUCCESS, SolverResult, code, from_code

__all__ = ["EigenSolution", "ModalSolution", "band_eigenpairs", "band_eigensolve", "default_subspace",
           "modal_analysis", "stiffness_mass_scale", "SHIFT_EXPONENT", "RIGID_NOISE"]

#: A block vector whose M-norm after M-orthogonalisation against the previous ones falls below
#: this fraction of its original M-norm counts as linearly dependent (dropped).
RANK_RTOL = 1e-12
#: Stop when the largest wanted residual has not fallen below ``STALL_FACTOR`` times its best value
#: for this many iterations (the round-off floor, about ``eps cond(K - sigma M)``, lies above ``tol``).
STALL_ITERATIONS = 5
STALL_FACTOR = 0.999
#: ... and accept such a stop as converged when the wanted eigenvalues changed by less than this
#: (relative to ``lambda - sigma``) in the last iteration.
STALL_EIGENVALUE_RTOL = 1e-10
#: ... or by less than this many times ``eps max_i A_ii / M_ii`` (the round-off of an eigenvalue of
#: the pencil; the rigid-body eigenvalues of free beams and hinged chains scatter by 0.01 to 0.1 times
#: ``eps`` times that scale, measured).
STALL_NOISE = 10.0
#: `modal_analysis` factors ``K + sigma M`` with ``sigma = eps**SHIFT_EXPONENT * Lambda`` (eps of
#: the model's float type: 1.5e-8 Lambda in float64), ``Lambda`` the model's stiffness-to-mass scale
#: (the largest ``K_ii / M_ii`` over the translational DOFs, about the highest eigenvalue): far
#: below the elastic eigenvalues of interest, far above the round-off of a rigid-body eigenvalue
#: (about ``eps Lambda``); ``cond(K + sigma M)`` is about ``eps**-SHIFT_EXPONENT``.
SHIFT_EXPONENT = 0.5
#: An eigenvalue ``|omega^2| <= RIGID_NOISE * eps * Lambda`` (2.2e-13 Lambda in float64; the
#: rigid-body eigenvalues of free beams and hinged chains scatter by 0.01 to 0.1 ``eps Lambda``,
#: measured) is zero to round-off: a rigid-body (or mechanism) mode, its frequency reported as
#: exactly 0 and flagged. An elastic mode below it cannot be resolved in the float type anyway
#: (a mesh far too fine for its slenderness: L/h above about 1e4 for a slender beam in float64).
RIGID_NOISE = 1000.0


class EigenSolution(SolverResult):
    """Result of :func:`band_eigensolve`.

    Attributes:
        eigenvalues: (m,) ``omega^2`` ascending (rad^2/s^2 for SI ``K``, ``M``); NaN for a wanted
            pair that does not exist (more modes asked than finite eigenvalues).
        modes: (m, n) M-normalised mode shapes (``phi_i^T M phi_j = delta_ij``), sign fixed so that
            the entry of largest magnitude is positive.
        status: `RESULTS`: ``successful`` (all pairs exist and all ``residual <= tol``),
            ``roundoff`` (the residuals stalled at their round-off floor with the eigenvalues
            stable, module docstring) or ``eigen_not_converged``; ``converged``: one of the first two.
        iterations: () int, subspace iterations done.
        factorizations: () int, factorizations of ``K - sigma M`` (one).
        residual: (m,) ``|| mu_i A^{-1} M x_i - x_i ||_M`` of the last check (relative).
    """

    eigenvalues: jax.Array
    modes: jax.Array
    status: RESULTS
    iterations: jax.Array
    factorizations: jax.Array
    residual: jax.Array


def default_subspace(n_modes: int, n: int) -> int:
    """Default subspace size ``min(max(2 m, m + 8), n)`` (Bathe's rule)."""
    return int(min(max(2 * n_modes, n_modes + 8), n))


def _static_int(value, name, low):
    if isinstance(value, jax.core.Tracer) or isinstance(value, bool):
        raise ValueError(f"{name} must be a static Python int >= {low}, got {value!r}")
    try:
        ivalue = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a Python int >= {low}, got {value!r}") from None
    if ivalue != value or ivalue < low:
        raise ValueError(f"{name} = {value!r} is invalid: need an integer >= {low}")
    return ivalue


def _band_shape(band, name):
    shape = jnp.shape(band)
    if len(shape) != 4 or shape[0] < 1 or shape[1] % 2 != 1 or shape[2] != shape[3] or shape[2] < 1:
        raise ValueError(
            f"{name} has shape {shape}; need a band array (n_blocks, 2w+1, b, b) "
            "(see beamjax.linalg)"
        )
    return shape[0], (shape[1] - 1) // 2, shape[2]


def _widen(band, w_from, w_to):
    """Band of half-bandwidth ``w_to >= w_from`` holding the same matrix (zero outer slots)."""
    pad = w_to - w_from
    return jnp.pad(band, ((0, 0), (pad, pad), (0, 0), (0, 0))) if pad else band


def _check(K_band, M_band, n_modes, n_iterations, subspace):
    nk, wk, bk = _band_shape(K_band, "K_band")
    nm, wm, bm = _band_shape(M_band, "M_band")
    if (nk, bk) != (nm, bm):
        raise ValueError(
            f"K_band has {nk} blocks of size {bk} but M_band has {nm} blocks of size {bm}; "
            "they must describe matrices of the same order and block size"
        )
    n = nk * bk
    n_modes = _static_int(n_modes, "n_modes", 1)
    n_iterations = _static_int(n_iterations, "n_iterations", 2)
    if n_modes > n:
        raise ValueError(f"n_modes = {n_modes} exceeds the matrix order n = {n}")
    if subspace is None:
        subspace = default_subspace(n_modes, n)
    subspace = _static_int(subspace, "subspace", 1)
    if not n_modes <= subspace <= n:
        raise ValueError(
            f"subspace = {subspace} is invalid: need n_modes = {n_modes} <= subspace <= n = {n}"
        )
    return n_modes, n_iterations, subspace


def _m_orthonormalise(Y, MY, AY):
    """M-orthonormalise the rows of ``Y`` by classical Gram-Schmidt with re-orthogonalisation.

    Row ``j`` is made M-orthogonal to the accepted rows ``< j`` in two passes (CGS2), then
    M-normalised; ``MY`` and ``AY`` (``M Y`` and ``A Y``) follow the same linear combinations, so
    no matrix product is needed. In exact arithmetic this is ``Q = R^{-T} Y`` with ``R^T R`` the
    Cholesky factorisation of ``Y M Y^T``, but it loses accuracy only like ``eps cond(Y)``, not
    ``eps cond(Y)^2``: directions down to ``RANK_RTOL`` of the dominant one are kept.
    A row whose M-norm falls below ``RANK_RTOL`` of its original norm is numerically dependent:
    it is zeroed and flagged.

    Args:
        Y, MY, AY: (p, n).

    Returns:
        (Q, MQ, AQ, ok): (p, n) each and (p,) bool.
    """
    p = Y.shape[0]
    rows = jnp.arange(p)

    def one_row(j, carry):
        Q, MQ, AQ, ok = carry
        y, my, ay = Y[j], MY[j], AY[j]
        norm0 = jnp.sqrt(jnp.abs(y @ my))
        previous = (rows < j) & ok
        for _ in range(2):
            c = jnp.where(previous, Q @ my, 0.0)  # q_k^T M y
            y, my, ay = y - c @ Q, my - c @ MQ, ay - c @ AQ
        norm = jnp.sqrt(jnp.abs(y @ my))
        good = norm > RANK_RTOL * norm0
        inv = jnp.where(good, 1.0 / jnp.where(good, norm, 1.0), 0.0)
        return Q.at[j].set(y * inv), MQ.at[j].set(my * inv), AQ.at[j].set(ay * inv), ok.at[j].set(good)

    zeros = jnp.zeros_like(Y)
    return lax.fori_loop(0, p, one_row, (zeros, zeros, zeros, jnp.zeros(p, bool)))


def _rayleigh_ritz(Q, MQ, AQ, ok):
    """Ritz pairs of the M-orthonormal block ``Q``: ``(mu (p,), X, MX, genuine (p,))``.

    ``C = Q A Q^T`` (with ``A = K - sigma M``) is the projected pencil on an M-orthonormal basis;
    ``mu = lambda - sigma``. Zeroed (dependent) rows get a decoupled value larger in magnitude
    than every other one and ``genuine = False``. Pairs are ordered nearest to sigma first.
    """
    C = Q @ AQ.T
    C = 0.5 * (C + C.T)
    big = 2.0 * jnp.linalg.norm(C) + 1.0
    mu, W = jnp.linalg.eigh(C + jnp.diag(jnp.where(ok, 0.0, big)))
    genuine = jnp.sum(jnp.where(ok[:, None], W * W, 0.0), axis=0) > 0.5
    order = jnp.argsort(jnp.where(genuine, jnp.abs(mu), jnp.inf))
    W = W[:, order]
    return mu[order], W.T @ Q, W.T @ MQ, genuine[order]


def _start_block(p, n, dtype):
    """Deterministic pseudo-random (p, n) start block with entries in [-1/2, 1/2).

    The fractional part of ``43758.5453 sin(12.9898 i + 78.233 j)`` (a classic cheap hash): no
    PRNG to compile, no large constant in the program, and no linear dependence between rows.
    """
    i = lax.broadcasted_iota(dtype, (p, n), 0)
    j = lax.broadcasted_iota(dtype, (p, n), 1)
    h = 43758.5453 * jnp.sin(12.9898 * (i + 1.0) + 78.233 * (j + 1.0))
    return h - jnp.floor(h) - 0.5


def _subspace_iteration(K_band, M_band, shift, n_modes, n_iterations, p, tol):
    n_blocks, wk, b = K_band.shape[0], (K_band.shape[1] - 1) // 2, K_band.shape[2]
    wm = (M_band.shape[1] - 1) // 2
    w = max(wk, wm)
    n = n_blocks * b
    A = _widen(K_band, wk, w) - shift * _widen(M_band, wm, w)
    factors = band_factor(A)
    mass = jax.vmap(lambda x: band_matvec(M_band, x))  # (p, n) -> (p, n)
    inverse = jax.vmap(lambda r: band_solve(factors, r))

    X0 = _start_block(p, n, A.dtype)

    def residuals(X, MX, mu, genuine, Y, MY):
        # || mu A^-1 M x - x ||_M for the wanted pairs (x M-normalised): relative residual
        r = mu[:n_modes, None] * Y[:n_modes] - X[:n_modes]
        Mr = mu[:n_modes, None] * MY[:n_modes] - MX[:n_modes]
        res = jnp.sqrt(jnp.abs(jnp.sum(r * Mr, axis=1)))
        return jnp.where(genuine[:n_modes], res, jnp.inf)

    def cond(state):
        k, res, stall = state[0], state[5], state[7]
        # the first check (k = 1) compares the start block with its image: never accept it
        return (k < n_iterations) & ((k < 2) | (~jnp.all(res <= tol) & (stall < STALL_ITERATIONS)))

    def body(state):
        k, X, MX, mu, genuine, _, best, stall, _ = state
        Y = inverse(MX)
        MY = mass(Y)
        res = residuals(X, MX, mu, genuine, Y, MY)
        mu_new, X_new, MX_new, genuine_new = _rayleigh_ritz(*_m_orthonormalise(Y, MY, MX))  # A Y = M X
        worst = jnp.max(res)
        improved = worst < STALL_FACTOR * best
        d_mu = jnp.abs(mu_new[:n_modes] - mu[:n_modes])
        return (
            k + 1, X_new, MX_new, mu_new, genuine_new, res,
            jnp.where(improved, worst, best), jnp.where(improved, 0, stall + 1), d_mu,
        )

    inf = jnp.asarray(jnp.inf, A.dtype)
    state0 = (
        jnp.asarray(0),
        X0,
        mass(X0),
        jnp.zeros(p, A.dtype),
        jnp.ones(p, bool),
        jnp.full((n_modes,), inf),
        inf,
        jnp.asarray(0),
        jnp.full((n_modes,), inf),
    )
    k, X, MX, mu, genuine, res, _, stall, d_mu = lax.while_loop(cond, body, state0)

    modes = X[:n_modes]
    norms = jnp.sqrt(jnp.abs(jnp.sum(modes * MX[:n_modes], axis=1)))
    modes = modes / jnp.where(norms > 0, norms, 1.0)[:, None]
    lam = jnp.where(genuine[:n_modes], shift + mu[:n_modes], jnp.nan)
    order = jnp.argsort(lam)
    lam, modes, res = lam[order], modes[order], res[order]
    big = jnp.argmax(jnp.abs(modes), axis=1)
    sign = jnp.sign(jnp.take_along_axis(modes, big[:, None], axis=1))
    modes = modes * jnp.where(sign == 0, 1.0, sign)
    Ad = jnp.diagonal(A[:, w], axis1=1, axis2=2)
    Md = jnp.diagonal(M_band[:, wm], axis1=1, axis2=2)
    scale = jnp.max(jnp.where(Md > 0, jnp.abs(Ad) / jnp.where(Md > 0, Md, 1.0), 0.0))
    noise = STALL_NOISE * jnp.finfo(A.dtype).eps * scale
    stable = d_mu <= STALL_EIGENVALUE_RTOL * jnp.abs(mu[:n_modes]) + noise
    at_floor = (stall >= STALL_ITERATIONS) & jnp.all(stable)
    exist = jnp.all(genuine[:n_modes])
    status = jnp.where(exist & jnp.all(res <= tol), SUCCESS,
                       jnp.where(exist & at_floor, ROUNDOFF, code(RESULTS.eigen_not_converged)))
    return lam, modes, k, res, status.astype(jnp.int32)


@jax.custom_jvp
def _attach_eigenvalue_derivatives(K_band, M_band, eigenvalues, modes):
    """Identity on ``eigenvalues``; its JVP is ``d lambda_i = phi_i^T (dK - lambda_i dM) phi_i``."""
    return eigenvalues


@_attach_eigenvalue_derivatives.defjvp
def _attach_jvp(primals, tangents):
    K_band, M_band, eigenvalues, modes = primals
    dK, dM, _, _ = tangents  # eigenvalues, modes enter as constants (stop_gradient)
    quad = jax.vmap(lambda band, phi: phi @ band_matvec(band, phi), in_axes=(None, 0))
    d_eigenvalues = quad(dK, modes) - eigenvalues * quad(dM, modes)
    return eigenvalues, d_eigenvalues


def band_eigensolve(K_band, M_band, n_modes, n_iterations=100, subspace=None, shift=0.0, tol=1e-10):
    """Lowest eigenpairs of ``K phi = lambda M phi`` by shift-invert subspace iteration (O(N)).

    See the module docstring for the method, the matrix conventions (saddle-point multiplier
    blocks, supported DOFs), the choice of ``shift`` and the derivatives.

    Args:
        K_band: (n_blocks, 2w_K+1, b, b) symmetric stiffness (tangent about the chosen state).
        M_band: (n_blocks, 2w_M+1, b, b) symmetric positive semi-definite mass.
        n_modes: static int ``m >= 1``, number of eigenpairs wanted.
        n_iterations: static int, maximum number of subspace iterations.
        subspace: static int ``p``, ``m <= p <= n``; default ``min(max(2m, m+8), n)``. The
            convergence rate of pair ``i`` is ``(lambda_i - sigma)/(lambda_{p+1} - sigma)`` per
            iteration. A ``p`` above the number of finite eigenvalues is tolerated (the surplus
            directions are detected as dependent and dropped), but wasted.
        shift: scalar ``sigma`` below the lowest wanted eigenvalue (not differentiated).
        tol: relative residual tolerance (see the module docstring).

    Returns:
        :class:`EigenSolution`: ``eigenvalues`` (m,) differentiable (simple eigenvalues),
        ``modes`` (m, n) (constants for differentiation), ``status``, ``iterations``,
        ``factorizations``, ``residual`` (and ``converged``, ``message``).
    """
    n_modes, n_iterations, p = _check(K_band, M_band, n_modes, n_iterations, subspace)
    K_band = jnp.asarray(K_band, dtype=jnp.result_type(float, K_band))
    M_band = jnp.asarray(M_band, dtype=K_band.dtype)
    lam, modes, k, res, status = _subspace_iteration(
        lax.stop_gradient(K_band),
        lax.stop_gradient(M_band),
        lax.stop_gradient(jnp.asarray(shift, K_band.dtype)),
        n_modes,
        n_iterations,
        p,
        tol,
    )
    lam = _attach_eigenvalue_derivatives(K_band, M_band, lax.stop_gradient(lam), lax.stop_gradient(modes))
    return EigenSolution(eigenvalues=lam, modes=lax.stop_gradient(modes), status=from_code(status),
                         iterations=k, factorizations=jnp.ones((), jnp.int32), residual=res)


def band_eigenpairs(K_band, M_band, n_modes, n_iterations=100, subspace=None, shift=0.0, tol=1e-10):
    """``(omega^2 (n_modes,), modes (n_modes, n))``: :func:`band_eigensolve` without diagnostics.

    Eigenvalues ascending, modes M-normalised (``phi^T M phi = 1``). Arguments as in
    :func:`band_eigensolve`.
    """
    sol = band_eigensolve(K_band, M_band, n_modes, n_iterations, subspace, shift, tol)
    return sol.eigenvalues, sol.modes


# ----------------------------------------------------------------------------------------------
# model level
# ----------------------------------------------------------------------------------------------


class ModalSolution(SolverResult):
    """Natural frequencies and mode shapes of a model about a state.

    Attributes:
        frequencies: (m,) natural frequencies (Hz), ascending; exactly 0 for a rigid-body mode.
        eigenvalues: (m,) ω² (rad²/s²), differentiable.
        shapes: (m, n_nodes, 6) mass-normalised mode shapes [u, θ] per node.
        rigid_body: (m,) bool, the rigid-body (and mechanism) modes: ω² at the round-off of zero
            (``|ω²| <= RIGID_NOISE eps`` times the model's stiffness-to-mass scale).
        shift: () the σ of the factored ``K + σ M`` (rad²/s²).
        status, iterations, factorizations, residual: of the eigen-solver (`EigenSolution`).
    """

    frequencies: jax.Array
    eigenvalues: jax.Array
    shapes: jax.Array
    rigid_body: jax.Array
    shift: jax.Array
    status: RESULTS
    iterations: jax.Array
    factorizations: jax.Array
    residual: jax.Array


def stiffness_mass_scale(K_band, M_band, translational):
    """``Lambda``, the largest ``K_ii / M_ii`` over the DOFs where ``translational`` (n_blocks, 6)
    bool and ``M_ii > 0`` (0 when there is none), from the diagonal blocks of the bands.

    ``e_i^T K e_i / e_i^T M e_i`` lies between the lowest and the highest eigenvalue: the scale of
    the highest translational (axial, shear) frequencies of the mesh."""
    wk, wm = (K_band.shape[1] - 1) // 2, (M_band.shape[1] - 1) // 2
    Kd = jnp.diagonal(K_band[:, wk], axis1=1, axis2=2)
    Md = jnp.diagonal(M_band[:, wm], axis1=1, axis2=2)
    use = translational & (Md > 0)
    return jnp.max(jnp.where(use, jnp.abs(Kd) / jnp.where(use, Md, 1.0), 0.0))


@functools.partial(solver_jit, export=True)
def modal_analysis(model, n_modes: int, z=None, t=1.0, k=None, n_iterations: int = 200, shift=None,
                   tol: float = 1e-10) -> ModalSolution:
    """Lowest natural frequencies of ``model`` about the state ``z`` (docs/formulation.md §5, §7).

    ``K`` is the full tangent at ``z`` (material, geometric k_G and load stiffness, the joints'
    [[pBᵀB + K_λ, kBᵀ], [kB, 0]] blocks), so a pre-loaded configuration (a static equilibrium at
    load factor ``t``) shifts the frequencies; ``M`` is the iteration mass (translational consistent
    or lumped, rotational TᵀJT). Supports are eliminated (identity K rows, zero M rows), joints by
    their multiplier blocks: the modes satisfy the linearised constraints exactly.

    Free structures and mechanisms: ``K`` is singular when the structure can move as a rigid body
    (no or too few supports; hinges). The solve factors ``K + σ M`` instead (a spectral shift, σ =
    ``eps**SHIFT_EXPONENT`` times the model's stiffness-to-mass scale `stiffness_mass_scale`), which
    is regular and keeps the order of the eigenvalues; ω² = λ(K + σ M) − σ. A rigid-body mode comes
    out at ω² ≈ 0 to round-off: its frequency is reported as exactly 0 and ``rigid_body`` flags
    it (a free beam has six, a hinged pendulum one per hinge it can swing about). Frequencies are
    never NaN for an existing mode; a mode beyond the finite eigenvalues (more modes than the free
    degrees of freedom with mass) stays NaN and the status says not converged.

    Args:
        model: a `beamjax.model.Model`.
        n_modes: static number of modes.
        z: (n_blocks, 6) state (default: the undeformed reference).
        t: load factor of the state (for follower-load stiffness and the joints).
        k: augmented-Lagrangian scaling (default: the model's translational stiffness scale).
        n_iterations, tol: see `band_eigensolve`.
        shift: σ of the factored ``K + σ M`` (rad²/s², >= 0; `band_eigensolve`'s shift is −σ);
            None: ``eps**SHIFT_EXPONENT`` times the stiffness-to-mass scale (above).
    """
    dtype = model.X.dtype
    if z is None:
        z = model.merge(jnp.zeros((model.n_nodes, 6), dtype))
    if k is None:
        k = model.translational_stiffness_scale() if model.n_joints else jnp.asarray(1.0, dtype)
    _, K = model.system(z, t, k, k)
    target = jnp.where(model.block_fixed, z, 0.0)
    _, K = model.apply_supports(jnp.zeros_like(z), K, z, target)
    q, _ = model.split(z)
    M = model.mass_band(q)
    translational = jnp.zeros((model.n_blocks, 6), bool).at[model.node_block.array, :3].set(True)
    scale = lax.stop_gradient(stiffness_mass_scale(K, M, translational))
    eps = float(jnp.finfo(dtype).eps)
    sigma = eps**SHIFT_EXPONENT * scale if shift is None else jnp.asarray(shift, dtype)
    sol = band_eigensolve(K, M, n_modes, n_iterations=n_iterations, shift=-sigma, tol=tol)
    shapes = sol.modes.reshape(n_modes, model.n_blocks, 6)[:, model.node_block.array]
    lam = sol.eigenvalues
    rigid = jnp.abs(lam) <= RIGID_NOISE * eps * scale
    zero = rigid | (lam <= 0.0)  # the square root only of positive ω² (finite derivatives)
    omega = jnp.where(zero, 0.0, jnp.sqrt(jnp.where(zero, 1.0, lam)))
    return ModalSolution(frequencies=omega / (2 * jnp.pi), eigenvalues=lam, shapes=shapes,
                         rigid_body=rigid, shift=sigma, status=sol.status, iterations=sol.iterations,
                         factorizations=sol.factorizations, residual=sol.residual)
