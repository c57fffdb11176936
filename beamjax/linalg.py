"""Block-banded linear algebra in O(N): storage, assembly, block LU, solves (differentiable).

The global tangent of a beam model is *block banded*: ``n_blocks`` blocks of uniform size ``b``
(6 for a node [u, theta]; a joint's Lagrange-multiplier block is padded to ``b`` rows, a padded row
being an identity row), and block ``(i, j)`` is zero for ``|i - j| > w`` (the block half-bandwidth;
``w = 1`` for one beam, 2 or 3 once multiplier blocks are interleaved after the nodes they couple).

Storage
    ``band`` of shape ``(n_blocks, 2w+1, b, b)`` with ``band[i, w + j - i] = A_ij``, the ``(i, j)``
    ``b x b`` block, for ``|i - j| <= w``. Slots that fall outside the matrix (``j < 0`` or
    ``j >= n_blocks``) are ignored by every function here (they should be zero; they are masked).
    ``n = n_blocks * b`` is the order of the matrix.

Vectors
    A vector is **flat**, shape ``(n_blocks * b,)``, block ``i`` being entries ``[i*b, (i+1)*b)``.
    Every function that takes a vector also accepts the **blocked** view ``(n_blocks, b)`` and
    returns its result in the shape it was given. Batches go through ``jax.vmap``.

Solver
    :func:`band_factor` is a block LU factorization ``A = L U`` (``L`` unit block lower triangular,
    ``U`` block upper triangular) **without pivoting across pivot blocks** and with partial
    pivoting *inside* each pivot block. The pivot blocks are ``g = w`` consecutive blocks (``g = 1``
    for ``w <= 1``), so the factored matrix is block tridiagonal in blocks of ``g b``: on XLA:CPU a
    scan step costs a few µs whatever its size, so for ``w = 2`` (beams with joints) half the
    steps with a 3-block instead of a 5-block window cost less (about 0.6 times the factor + solve
    time of ungrouped blocks on the 2 x 16 and 2 x 128 bi-pendulums). Grouping a ``w = 1`` matrix
    too would speed a single solve about as much, but it quadruples the pivot-block arithmetic,
    which is what batched (vmapped) solves pay for. It is one
    ``lax.scan`` over block rows carrying the trailing ``w x w`` window of the Schur complement:
    ``O(n_blocks w^2 b^3)`` flops, ``O(n_blocks w b^2)`` memory, compile time independent of
    ``n_blocks``. :func:`band_solve` / :func:`band_solve_transpose` are ``O(n_blocks w b^2)`` scans.
    :func:`solve` is factor + solve, differentiated implicitly through
    ``jax.lax.custom_linear_solve`` (a JVP or a VJP costs one extra solve with the same factors).

Requirement (stability / existence of the factorization)
    Without pivoting across pivot blocks the factorization exists iff every *leading principal
    submatrix* ``A[:k*g*b, :k*g*b]`` at a pivot-block boundary is nonsingular (implied by the
    same condition at every block boundary, the rule stated here). This holds for SPD (or
    diagonally dominant) matrices, for stiffness + mass (dynamics), and for saddle-point systems
    ``[[K, B^T], [B, 0]]`` when each multiplier block comes after the nodes it couples *and* no set
    of node blocks forms a free (unsupported) body before the multiplier block that grounds it.
    In practice: number each beam starting from its support or joint end. A free-free chain that
    is clamped only by a multiplier placed after its *last* node violates the rule (the leading
    submatrix without that multiplier is the singular free-free stiffness) and gives a zero pivot;
    this is reported by :attr:`BandFactors.min_pivot` / :meth:`BandFactors.ok`, never raised.

Dense fallback
    :func:`dense_solve` has the same interface (converts to dense, ``jnp.linalg.solve``).
    Crossover (``benchmarks/linalg_solve.py``, 2 shared CPU cores, b = 6, w = 1 and 2): dense is
    faster up to ``n_blocks`` ~ 16 (n ~ 100; 0.07 vs 0.11 ms at n_blocks = 8), the banded solve
    from ``n_blocks`` ~ 32 (0.4 vs 0.7 ms), and it takes ~45 ms CPU at n_blocks = 4096
    (n = 24576), growing linearly. Below the crossover the difference is < 0.1 ms.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

__all__ = [
    "BandFactors",
    "assemble_band",
    "band_factor",
    "empty_factors",
    "band_from_dense",
    "band_matvec",
    "band_solve",
    "band_solve_transpose",
    "band_to_dense",
    "bandwidth",
    "dense_solve",
    "solve",
]


# ----------------------------------------------------------------------------------------------
# shape helpers (run at trace time on static shapes)
# ----------------------------------------------------------------------------------------------


def _band_shape(band) -> tuple[int, int, int]:
    """``(n_blocks, w, b)`` of a band array, or ``ValueError`` naming ``band``."""
    shape = jnp.shape(band)
    if len(shape) != 4 or shape[1] % 2 != 1 or shape[2] != shape[3] or shape[2] < 1:
        raise ValueError(
            f"band has shape {shape}; need (n_blocks, 2w+1, b, b) with an odd second axis "
            "and square b x b blocks"
        )
    if shape[0] < 1:
        raise ValueError(f"band has shape {shape}; need n_blocks >= 1")
    return shape[0], (shape[1] - 1) // 2, shape[2]


def _blocked(x, n_blocks: int, b: int, name: str = "rhs"):
    """``(x as (n_blocks, b), restore)`` where ``restore`` gives back the caller's shape."""
    shape = jnp.shape(x)
    if shape == (n_blocks * b,):
        return jnp.reshape(x, (n_blocks, b)), lambda y: jnp.reshape(y, shape)
    if shape == (n_blocks, b):
        return x, lambda y: y
    raise ValueError(
        f"{name} has shape {shape}; need ({n_blocks * b},) (flat) or ({n_blocks}, {b}) "
        f"(blocked) for a band with n_blocks = {n_blocks}, b = {b}"
    )


def _slot_mask(n_blocks: int, w: int) -> np.ndarray:
    """(n_blocks, 2w+1) bool: slot ``d`` of block row ``i`` lies inside the matrix."""
    j = np.arange(n_blocks)[:, None] + np.arange(2 * w + 1)[None, :] - w
    return (j >= 0) & (j < n_blocks)


def _static_int(value, name: str) -> int:
    if isinstance(value, jax.core.Tracer):
        raise ValueError(f"{name} must be a static Python int, got a traced value")
    if isinstance(value, bool) or int(value) != value or int(value) < 0:
        raise ValueError(f"{name} = {value!r} is invalid: need an integer >= 0")
    return int(value)


# ----------------------------------------------------------------------------------------------
# conversion, matvec, assembly
# ----------------------------------------------------------------------------------------------


def band_from_dense(A, b: int, w: int) -> jax.Array:
    """Band storage of a dense matrix.

    Args:
        A: (n, n) dense matrix, ``n = n_blocks * b``.
        b: block size (static int >= 1).
        w: block half-bandwidth (static int >= 0). Blocks with ``|i - j| > w`` are discarded.

    Returns:
        (n_blocks, 2w+1, b, b) band; out-of-matrix slots are zero. Cost O(n_blocks w b^2).
    """
    b = _static_int(b, "b")
    w = _static_int(w, "w")
    A = jnp.asarray(A)
    if b < 1 or A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] % b:
        raise ValueError(
            f"A has shape {A.shape}; need a square (n, n) matrix with n a multiple of b = {b}"
        )
    n_blocks = A.shape[0] // b
    blocks = A.reshape(n_blocks, b, n_blocks, b).transpose(0, 2, 1, 3)  # (I, J, b, b)
    mask = _slot_mask(n_blocks, w)
    rows = np.broadcast_to(np.arange(n_blocks)[:, None], mask.shape)
    cols = np.clip(rows + np.arange(2 * w + 1)[None, :] - w, 0, n_blocks - 1)
    return jnp.where(mask[:, :, None, None], blocks[rows, cols], 0)


def band_to_dense(band) -> jax.Array:
    """Dense (n, n) matrix of a band, ``n = n_blocks * b`` (testing and small problems).

    Args:
        band: (n_blocks, 2w+1, b, b).

    Returns:
        (n_blocks*b, n_blocks*b). Cost O(n_blocks^2 b^2) memory and time.
    """
    n_blocks, w, b = _band_shape(band)
    I = np.arange(n_blocks)[:, None]
    d = np.arange(n_blocks)[None, :] - I + w  # slot of block (I, J)
    inside = (d >= 0) & (d <= 2 * w)
    blocks = jnp.where(inside[:, :, None, None], band[I, np.clip(d, 0, 2 * w)], 0)
    return blocks.transpose(0, 2, 1, 3).reshape(n_blocks * b, n_blocks * b)


def band_matvec(band, x) -> jax.Array:
    """``A @ x`` for a band matrix.

    Args:
        band: (n_blocks, 2w+1, b, b).
        x: (n_blocks*b,) flat or (n_blocks, b) blocked.

    Returns:
        ``A x`` in the shape of ``x``. Cost O(n_blocks w b^2). Linear in ``band`` and in ``x``.
    """
    n_blocks, w, b = _band_shape(band)
    xb, restore = _blocked(x, n_blocks, b, "x")
    xp = jnp.pad(xb, ((w, w), (0, 0)))  # zero blocks outside the matrix mask those slots
    window = xp[np.arange(n_blocks)[:, None] + np.arange(2 * w + 1)[None, :]]  # (n, 2w+1, b)
    return restore(jnp.einsum("idab,idb->ia", band, window))


def bandwidth(element_block_ids) -> int:
    """Block half-bandwidth ``w`` needed to store the assembly of ``element_block_ids``.

    Args:
        element_block_ids: (n_el, k) static integer array of block ids per element.

    Returns:
        ``max_e (max(ids[e]) - min(ids[e]))`` as a Python int (0 for no elements).
    """
    ids = _static_ids(element_block_ids)
    if ids.size == 0:
        return 0
    return int(np.max(ids.max(axis=1) - ids.min(axis=1)))


def _static_ids(element_block_ids) -> np.ndarray:
    if isinstance(element_block_ids, jax.core.Tracer):
        raise ValueError(
            "element_block_ids must be a static numpy integer array (n_el, k), got a traced value; "
            "build it in numpy outside jit"
        )
    ids = np.asarray(element_block_ids)
    if ids.ndim != 2 or not (np.issubdtype(ids.dtype, np.integer) or ids.size == 0):
        raise ValueError(
            f"element_block_ids has shape {ids.shape} and dtype {ids.dtype}; need an integer "
            "array of shape (n_el, k)"
        )
    return ids.astype(np.int64)


def assemble_band(element_blocks, element_block_ids, n_blocks: int, w: int) -> jax.Array:
    """Assemble element matrices into band storage with one scatter-add.

    Args:
        element_blocks: (n_el, k, k, b, b); block ``(a, c)`` of element ``e`` is added to the
            global block ``(ids[e, a], ids[e, c])``.
        element_block_ids: (n_el, k) **static** numpy integer array, ``0 <= id < n_blocks``.
        n_blocks: number of block rows (static int).
        w: block half-bandwidth of the result (static int, ``>= bandwidth(element_block_ids)``).

    Returns:
        (n_blocks, 2w+1, b, b) band, ``sum_e P_e^T K_e P_e``. The scatter indices are computed in
        numpy at trace time; the traced work is one ``.at[].add`` of ``n_el k^2`` blocks.
    """
    n_blocks = _static_int(n_blocks, "n_blocks")
    w = _static_int(w, "w")
    ids = _static_ids(element_block_ids)
    element_blocks = jnp.asarray(element_blocks)
    n_el, k = ids.shape
    if element_blocks.ndim != 5 or element_blocks.shape[:3] != (n_el, k, k) or (
        element_blocks.shape[3] != element_blocks.shape[4]
    ):
        raise ValueError(
            f"element_blocks has shape {element_blocks.shape}; need (n_el, k, k, b, b) = "
            f"({n_el}, {k}, {k}, b, b) to match element_block_ids {ids.shape}"
        )
    b = element_blocks.shape[3]
    if n_blocks < 1:
        raise ValueError("n_blocks must be >= 1")
    if ids.size and (ids.min() < 0 or ids.max() >= n_blocks):
        raise ValueError(
            f"element_block_ids range over [{ids.min()}, {ids.max()}]; need 0 <= id < "
            f"n_blocks = {n_blocks}"
        )
    need = bandwidth(ids)
    if need > w:
        raise ValueError(f"w = {w} is too small for element_block_ids: need w >= {need}")
    rows = ids[:, :, None]  # (n_el, k, 1)
    cols = ids[:, None, :]  # (n_el, 1, k)
    flat = (rows * (2 * w + 1) + (w + cols - rows)).reshape(-1)  # (n_el k k,)
    out = jnp.zeros((n_blocks * (2 * w + 1), b, b), element_blocks.dtype)
    out = out.at[flat].add(element_blocks.reshape(-1, b, b))
    return out.reshape(n_blocks, 2 * w + 1, b, b)


# ----------------------------------------------------------------------------------------------
# dense b x b pivot blocks: D[perm] = L U, solves by two triangular solves
#
# Two implementations of the same algorithm (LAPACK getrf's partial pivoting: the largest
# |entry| of the column), chosen per call by `_lapack_unless_batched`:
# * one block (the solvers' case): lax.linalg.lu / triangular_solve, LAPACK custom calls, the
#   fewest XLA:CPU kernels for a 6x6 block;
# * a batch of blocks (under vmap: sweeps, batched solves): the jax.numpy version below (loops
#   unrolled over the b columns at trace time), vectorised over the batch. LAPACK's batched
#   kernels (jaxlib 0.10 `ParallelBatchMap`) fan a batch out over the intra-op thread pool that
#   the device programs themselves run on, which deadlocks sweeps over several CPU devices.
# Derivatives (never needed by the solvers, which differentiate solves implicitly) are those of
# the jax.numpy version.
# ----------------------------------------------------------------------------------------------


def _lapack_unless_batched(pure):
    """Decorator: ``lapack(*args)`` when called unbatched, ``vmap(pure)`` under ``jax.vmap``;
    JVPs by ``jax.jvp(pure)``. ``lapack`` is the decorated function."""

    def wrap(lapack):
        inner = jax.custom_batching.custom_vmap(lapack)

        @inner.def_vmap
        def _rule(axis_size, in_batched, *args):
            args = [a if batched else jnp.broadcast_to(a, (axis_size,) + jnp.shape(a))
                    for a, batched in zip(args, in_batched)]
            out = jax.vmap(pure)(*args)
            return out, jax.tree_util.tree_map(lambda _: True, out)

        outer = jax.custom_jvp(inner)
        outer.defjvp(lambda primals, tangents: jax.jvp(pure, primals, tangents))
        return outer

    return wrap


def _block_lu_pure(D):
    """``D[perm] = L U`` of one (b, b) block: (packed lu (b, b), perm (b,) int32).

    Rows are not swapped while eliminating: step j takes as pivot the first row of largest
    ``|entry|`` in column j among the rows not yet pivotal, eliminates column j from the other
    such rows (keeping their multipliers in column j), and the packed factors are the rows in
    pivot order at the end (LAPACK's layout, and its choice except between exactly equal
    candidates, where LAPACK takes the first in its swapped row order)."""
    b = D.shape[-1]
    rows = jnp.arange(b)
    A, used, order = D, jnp.zeros(b, bool), []
    for j in range(b):
        col = A[:, j]
        p = jnp.argmax(jnp.where(used, -1.0, jnp.abs(col)))
        is_p = rows == p
        prow = jnp.sum(jnp.where(is_p[:, None], A, 0), axis=0)
        used = used | is_p
        if j < b - 1:
            l = jnp.where(used, 0.0, col / prow[j])
            A = A - jnp.where((rows > j)[None, :], l[:, None] * prow[None, :], 0)
            A = jnp.where((~used)[:, None] & (rows == j)[None, :], l[:, None], A)
        order.append(p)
    perm = jnp.stack(order).astype(jnp.int32)
    return A[perm], perm


def _lower_solve(lu, y):
    """``L^{-1} y`` with the unit lower factor in ``lu``; y (b, m): row i from the rows before it."""
    x = [y[0]]
    for i in range(1, lu.shape[-1]):
        x.append(y[i] - lu[i, :i] @ jnp.stack(x))
    return jnp.stack(x)


def _upper_solve(lu, y):
    """``U^{-1} y`` with the upper factor in ``lu``; y (b, m): row i from the rows after it."""
    b = lu.shape[-1]
    x = [None] * b
    x[b - 1] = y[b - 1] / lu[b - 1, b - 1]
    for i in range(b - 2, -1, -1):
        x[i] = (y[i] - lu[i, i + 1:] @ jnp.stack(x[i + 1:])) / lu[i, i]
    return jnp.stack(x)


def _lu_solve_pure(lu, perm, y):
    return _upper_solve(lu, _lower_solve(lu, y[perm]))


@_lapack_unless_batched(_block_lu_pure)
def _block_lu(D):
    """``D[perm] = L U`` of one (b, b) block: (packed lu (b, b), perm (b,) int32)."""
    lu, _, perm = lax.linalg.lu(D)
    return lu, perm.astype(jnp.int32)


@_lapack_unless_batched(_lu_solve_pure)
def _lu_solve(lu, perm, y):
    """``D^{-1} y`` for y (b, m), from ``D[perm] = L U``."""
    tri = lax.linalg.triangular_solve
    z = tri(lu, y[perm], left_side=True, lower=True, unit_diagonal=True)
    return tri(lu, z, left_side=True, lower=False)


# ----------------------------------------------------------------------------------------------
# factorization
# ----------------------------------------------------------------------------------------------


class BandFactors(eqx.Module):
    """Block LU factors ``A = L U`` of a band matrix (output of :func:`band_factor`).

    Fields (``n = n_blocks``):
        inv: (n, b, b) ``D_k^{-1}`` of the pivot blocks ``D_k = U_kk`` (from their LU with
            partial pivoting, ``D_k[perm] = L U``): the solves apply it as one product per block
            row, one kernel instead of two triangular solves and a permutation.
        lower: (n, w, b, b), ``lower[k, r] = L_{k+1+r, k} = S_{k+1+r, k} D_k^{-1}``.
        upper: (n, w, b, b), ``upper[k, r] = U_{k, k+1+r}``.
        min_pivot: () smallest ``|diag|`` of the U factors of the pivot blocks' LU.
        max_pivot: () largest ``|diag|``.
        finite: () bool, all factors finite.

    Zero-fill beyond the matrix (``k + 1 + r >= n``) is kept as zeros. The factors are those of
    the *grouped* matrix (``group`` consecutive blocks per pivot block, see :func:`band_factor`):
    ``n = ceil(n_blocks / group)`` pivot blocks of order ``group * block``.
    """

    inv: jax.Array
    lower: jax.Array
    upper: jax.Array
    min_pivot: jax.Array
    max_pivot: jax.Array
    finite: jax.Array
    n_blocks: int = eqx.field(static=True)  # of the matrix that was factored
    group: int = eqx.field(static=True)  # its blocks per pivot block (see band_factor)

    @property
    def block(self) -> int:
        """Block size b of the matrix that was factored."""
        return self.inv.shape[-1] // self.group

    @property
    def pivot_ratio(self) -> jax.Array:
        """() ``min_pivot / max_pivot``: a cheap singularity indicator (not a condition number);
        about eps or less when a pivot block is numerically singular, nan after a breakdown."""
        return self.min_pivot / self.max_pivot

    def ok(self, rtol=None) -> jax.Array:
        """() bool, usable inside ``jit``: factors finite and ``pivot_ratio > rtol``.

        Args:
            rtol: relative pivot threshold; default ``n_blocks * b * eps`` (the usual rank
                tolerance). An exactly singular leading block gives a ratio near or below eps.
        """
        n_blocks, b = self.inv.shape[-3:-1]
        if rtol is None:
            rtol = n_blocks * b * jnp.finfo(self.inv.dtype).eps
        return self.finite & (self.min_pivot > rtol * self.max_pivot)


def band_factor(band) -> BandFactors:
    """Block LU factorization without inter-block pivoting (partial pivoting inside blocks).

    Algorithm: for k = 0..n-1, with ``S`` the Schur complement updated so far,
    ``D_k = S_kk = P L U`` (dense LU), ``L_ik = S_ik D_k^{-1}``, ``U_kj = S_kj`` and
    ``S_ij -= L_ik U_kj`` for ``k < i, j <= k + w``. One ``lax.scan`` over k carries the trailing
    ``w x w`` block window of ``S``; block row/column ``k + w`` enters the window from ``band``.

    Requires every leading principal block submatrix to be nonsingular (see module docstring);
    otherwise a pivot block is singular, the factors contain inf/nan and ``ok()`` is False.

    Args:
        band: (n_blocks, 2w+1, b, b).

    Returns:
        :class:`BandFactors`. Cost O(n_blocks (w^2 + w + 1) b^3) flops, O(n_blocks w b^2) memory.
        jit/vmap-safe and differentiable by JAX's rules through the scan, but for derivatives of
        solutions differentiate :func:`solve`, which never differentiates this loop.
    """
    n_blocks, w, b = _band_shape(band)
    band = jnp.asarray(band)
    if not jnp.issubdtype(band.dtype, jnp.inexact):
        band = band.astype(float)
    g = _group_size(w, b)
    return dataclasses.replace(_factor(_group_band(band, g)), n_blocks=n_blocks, group=g)


def empty_factors(n_blocks: int, w: int, b: int, dtype=float) -> BandFactors:
    """Zero :class:`BandFactors` with the shapes that :func:`band_factor` gives for an
    ``(n_blocks, 2w+1, b, b)`` band: a placeholder for a loop that carries factors (e.g. a
    modified Newton iteration) before any matrix was factored. Nothing is traced but shapes."""
    shape = jax.ShapeDtypeStruct((_static_int(n_blocks, "n_blocks"), 2 * _static_int(w, "w") + 1, b, b),
                                 dtype)
    return jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(band_factor, shape))


def _group_size(w: int, b: int) -> int:
    """Blocks per pivot block: ``w`` (the grouped matrix is block tridiagonal; module docstring)."""
    return max(w, 1)


def _group_band(band, g: int):
    """(n_blocks, 2w+1, b, b) -> the same matrix in blocks of g b: (ceil(n_blocks/g), 2W+1, gb, gb)
    with W = ceil(w/g); the matrix is padded with identity blocks up to a multiple of g."""
    n_blocks, w, b = _band_shape(band)
    if g == 1:
        return band
    n_g, W = -(-n_blocks // g), -(-w // g)
    eye = jnp.broadcast_to(jnp.eye(b, dtype=band.dtype), (n_g * g - n_blocks, 2 * w + 1, b, b))
    pad = eye * (np.arange(2 * w + 1) == w)[None, :, None, None]
    bandp = jnp.concatenate([band, pad, jnp.zeros((1, 2 * w + 1, b, b), band.dtype)], axis=0)
    # block (g I + a, g (I + D) + c) of the grouped slot (I, D): band[g I + a, w + g D + c - a]
    I, D, a, c = np.ix_(np.arange(n_g), np.arange(-W, W + 1), np.arange(g), np.arange(g))
    row, col = g * I + a, g * (I + D) + c
    slot = w + col - row
    inside = (row < n_blocks) & (col >= 0) & (col < n_blocks)  # slots outside A are ignored
    valid = (np.abs(slot - w) <= w) & (inside | (row == col))  # padding: identity blocks
    row = np.where(valid, row, n_g * g)  # the zero block
    slot = np.where(valid, slot, 0)
    blocks = bandp[row, slot]  # (n_g, 2W+1, g, g, b, b)
    return blocks.transpose(0, 1, 2, 4, 3, 5).reshape(n_g, 2 * W + 1, g * b, g * b)


def _grouped_solve(core, factors: BandFactors, rhs):
    """``core(factors, y)`` (a solve on the grouped blocks, y (n_pivot_blocks, g b)) applied to
    ``rhs`` in the caller's shape: blocks grouped (zero padded) in, ungrouped out."""
    n_blocks, b, g = factors.n_blocks, factors.block, factors.group
    rb, restore = _blocked(rhs, n_blocks, b)
    rb = rb.astype(jnp.result_type(rb.dtype, factors.inv.dtype))
    n_g = -(-n_blocks // g)
    x = core(factors, jnp.pad(rb, ((0, n_g * g - n_blocks), (0, 0))).reshape(n_g, g * b))
    return restore(x.reshape(-1, b)[:n_blocks])


def _factor(band) -> BandFactors:
    """The block LU of :func:`band_factor` on ``band`` as given (no grouping)."""
    n_blocks, w, b = _band_shape(band)
    dtype = band.dtype
    k = np.arange(n_blocks)
    enters = (k + w < n_blocks)[:, None, None, None]  # row/col k+w exists
    bandp = jnp.concatenate([band, jnp.zeros((w, 2 * w + 1, b, b), dtype)], axis=0)
    # new_row[k, c] = A_{k+w, k+c} (c = 0..w);  new_col[k, r] = A_{k+r, k+w} (r = 0..w-1)
    new_row = jnp.where(enters, bandp[w:, : w + 1], 0)
    r = np.arange(w)
    new_col = jnp.where(enters, bandp[k[:, None] + r[None, :], 2 * w - r[None, :]], 0)
    # initial window S_0[r, c] = A_{r, c}, r, c < w (zero outside the matrix)
    rc = np.arange(w)
    in0 = (rc[:, None] < n_blocks) & (rc[None, :] < n_blocks)
    slot0 = np.clip(w + rc[None, :] - rc[:, None], 0, 2 * w)
    S0 = jnp.where(in0[:, :, None, None], bandp[rc[:, None], slot0], 0)

    def step(S, inputs):
        col, row = inputs  # (w, b, b), (w+1, b, b)
        top = jnp.concatenate([S, col[:, None]], axis=1)  # (w, w+1, b, b)
        W = jnp.concatenate([top, row[None]], axis=0)  # (w+1, w+1, b, b), rows/cols k..k+w
        lu, perm = _block_lu(W[0, 0])
        inv = _lu_solve(lu, perm, jnp.eye(b, dtype=dtype))
        upper = W[0, 1:]
        if w > 0:
            lower = jnp.einsum("rab,bc->rac", W[1:, 0], inv)  # L_r = S_{k+1+r, k} D^{-1}
            S_new = W[1:, 1:] - jnp.einsum("rab,cbd->rcad", lower, upper)
        else:
            lower = jnp.zeros((0, b, b), dtype)
            S_new = S
        d = jnp.abs(jnp.diagonal(lu))
        return S_new, (inv, lower, upper, jnp.min(d), jnp.max(d))

    _, (inv, lower, upper, dmin, dmax) = lax.scan(step, S0, (new_col, new_row))
    finite = jnp.all(jnp.isfinite(inv)) & jnp.all(jnp.isfinite(lower)) & jnp.all(jnp.isfinite(upper))
    return BandFactors(inv, lower, upper, jnp.min(dmin), jnp.max(dmax), finite, n_blocks=n_blocks, group=1)


# ----------------------------------------------------------------------------------------------
# triangular solves
# ----------------------------------------------------------------------------------------------


def _factors_shape(factors: BandFactors) -> tuple[int, int, int]:
    n_blocks, w, b = factors.lower.shape[:3]
    return n_blocks, w, factors.inv.shape[-1]


def band_solve(factors: BandFactors, rhs) -> jax.Array:
    """Solve ``A x = rhs`` with the factors of :func:`band_factor`.

    Forward ``L y = rhs`` (a scan pushing ``L_{k+1+r,k} y_k`` into a window of pending right-hand
    sides), then backward ``U x = y`` (a reverse scan carrying ``x_{k+1..k+w}``).

    Args:
        factors: :class:`BandFactors` of A.
        rhs: (n_blocks*b,) or (n_blocks, b).

    Returns:
        x in the shape of ``rhs``. Cost O(n_blocks w b^2).
    """
    return _grouped_solve(_solve, factors, rhs)


def _solve(factors: BandFactors, rb):
    """``A x = rb`` on the grouped blocks (block tridiagonal or diagonal): rb (n, B) -> x (n, B).

    Forward ``y_k = rb_k - L_{k,k-1} y_{k-1}``, backward ``x_k = D_k^{-1} (y_k - U_{k,k+1} x_{k+1})``:
    each a scan whose step is two or three fused products (its carry one block)."""
    n_blocks, w, b = _factors_shape(factors)
    if w == 0:
        return jnp.einsum("kab,kb->ka", factors.inv, rb)
    _check_grouped(w)
    L = jnp.concatenate([jnp.zeros((1, b, b), rb.dtype), factors.lower[:-1, 0]], axis=0)  # L_{k,k-1}

    def forward(y_prev, inputs):
        r, Lk = inputs
        y = r - Lk @ y_prev
        return y, y

    _, y = lax.scan(forward, jnp.zeros(b, rb.dtype), (rb, L))

    def backward(x_next, inputs):
        yk, inv, U = inputs
        x = inv @ (yk - U @ x_next)
        return x, x

    _, x = lax.scan(backward, jnp.zeros(b, rb.dtype), (y, factors.inv, factors.upper[:, 0]), reverse=True)
    return x


def _check_grouped(w):
    if w != 1:
        raise ValueError(f"the solves take the factors of band_factor (block tridiagonal in pivot blocks), "
                         f"got factors with {w} off-diagonal pivot blocks")


def band_solve_transpose(factors: BandFactors, rhs) -> jax.Array:
    """Solve ``A^T x = rhs`` with the factors of ``A`` (adjoints of unsymmetric systems).

    ``A^T = U^T L^T``: forward ``U^T z = rhs`` (pivot blocks by transposed triangular solves), then
    backward ``L^T x = z``.

    Args:
        factors: :class:`BandFactors` of A (not of A^T).
        rhs: (n_blocks*b,) or (n_blocks, b).

    Returns:
        x in the shape of ``rhs``. Cost O(n_blocks w b^2).
    """
    return _grouped_solve(_solve_transpose, factors, rhs)


def _solve_transpose(factors: BandFactors, rb):
    """``A^T x = rb`` on the grouped blocks: rb (n, B) -> x (n, B). ``A^T = U^T L^T``: forward
    ``z_k = D_k^{-T} (rb_k - U_{k-1,k}^T z_{k-1})``, backward ``x_k = z_k - L_{k+1,k}^T x_{k+1}``."""
    n_blocks, w, b = _factors_shape(factors)
    if w == 0:
        return jnp.einsum("kba,kb->ka", factors.inv, rb)
    _check_grouped(w)
    U = jnp.concatenate([jnp.zeros((1, b, b), rb.dtype), factors.upper[:-1, 0]], axis=0)  # U_{k-1,k}

    def forward(z_prev, inputs):
        r, inv, Uk = inputs
        z = inv.T @ (r - Uk.T @ z_prev)
        return z, z

    _, z = lax.scan(forward, jnp.zeros(b, rb.dtype), (rb, factors.inv, U))

    def backward(x_next, inputs):
        zk, Lk = inputs
        x = zk - Lk.T @ x_next
        return x, x

    _, x = lax.scan(backward, jnp.zeros(b, rb.dtype), (z, factors.lower[:, 0]), reverse=True)
    return x


# ----------------------------------------------------------------------------------------------
# differentiable solves
# ----------------------------------------------------------------------------------------------


def solve(band, rhs, factors: BandFactors | None = None) -> jax.Array:
    """Solve ``A x = rhs`` in O(N), differentiable with respect to ``band`` and ``rhs``.

    Derivatives are implicit (``jax.lax.custom_linear_solve`` with ``matvec = band_matvec``):
    ``dx = A^{-1} (drhs - dA x)``; reverse mode uses :func:`band_solve_transpose` with the same
    factors. The factorization loop itself is never differentiated.

    Args:
        band: (n_blocks, 2w+1, b, b).
        rhs: (n_blocks*b,) or (n_blocks, b).
        factors: optional ``band_factor(band)`` computed by the caller (e.g. a Newton solver that
            checks ``factors.ok()`` first); must be the factors of this ``band``.

    Returns:
        x in the shape of ``rhs``. A singular pivot block gives inf/nan (no exception); check
        ``band_factor(band).ok()`` when that matters.
    """
    n_blocks, _, b = _band_shape(band)
    rb, restore = _blocked(rhs, n_blocks, b)
    rb = rb.astype(jnp.result_type(rb.dtype, band.dtype))
    if factors is None:
        factors = band_factor(lax.stop_gradient(band))
    else:
        factors = lax.stop_gradient(factors)
    x = lax.custom_linear_solve(
        lambda v: band_matvec(band, v),
        rb,
        solve=lambda _, r: band_solve(factors, r),
        transpose_solve=lambda _, r: band_solve_transpose(factors, r),
    )
    return restore(x)


def dense_solve(band, rhs) -> jax.Array:
    """Dense fallback of :func:`solve` (same interface): to dense, then ``jnp.linalg.solve``.

    Partial pivoting over the whole matrix, so it needs no ordering rule, but costs
    O((n_blocks b)^3) time and O((n_blocks b)^2) memory. Differentiable by JAX's own rules.

    Args:
        band: (n_blocks, 2w+1, b, b).
        rhs: (n_blocks*b,) or (n_blocks, b).

    Returns:
        x in the shape of ``rhs``.
    """
    n_blocks, _, b = _band_shape(band)
    rb, restore = _blocked(rhs, n_blocks, b)
    x = jnp.linalg.solve(band_to_dense(band), rb.reshape(-1))
    return restore(x.reshape(n_blocks, b))
