"""Products of small operands as element-wise work (a private helper of the kernels).

Inside a ``vmap``-ed element or joint kernel, every ``@`` or ``einsum`` of 3-vectors and 3x3
matrices becomes a batched dot, which XLA:CPU compiles and launches as a kernel of its own and
which ends the fusion of the element-wise work around it. Written as sums of broadcast products
over the contraction index, the same products fuse with their neighbours: fewer kernels (compile
time) and fewer launches (run time). Values are the same to round-off (the order of the sum may
differ). Use for contractions of a few terms only, and measure: the joint kernels use it (their
chunk program has about a third fewer kernels); the element residual and the rotation kernels keep
their dots, because there the fused kernels grow more than their number falls and the chunk
compiles more slowly.
"""

from __future__ import annotations


def dot(a, b):
    """``sum_i a[..., i] * b[..., i]`` (the last axes contracted, a few terms)."""
    out = a[..., 0] * b[..., 0]
    for i in range(1, a.shape[-1]):
        out = out + a[..., i] * b[..., i]
    return out


def mm(A, B):
    """``A @ B`` for ``A`` (..., m, k) or (k,) and ``B`` (..., k, n) or (k,), k small."""
    if A.ndim == 1 and B.ndim == 1:
        return dot(A, B)
    if B.ndim == 1:
        terms = [A[..., :, i] * B[i] for i in range(A.shape[-1])]
    elif A.ndim == 1:
        terms = [A[i] * B[..., i, :] for i in range(A.shape[0])]
    else:
        terms = [A[..., :, i, None] * B[..., None, i, :] for i in range(A.shape[-1])]
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out
