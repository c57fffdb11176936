"""Small helpers shared by the modules of beamjax (private to the package)."""

from __future__ import annotations

import jax
import numpy as np


def is_concrete(*values) -> bool:
    """Whether no leaf of ``values`` (arrays, pytrees, None) is a JAX tracer: their values are
    known, so they can be checked (and geometry built with NumPy)."""
    return not any(isinstance(v, jax.core.Tracer) for v in jax.tree_util.tree_leaves(values))


def concrete_value(x):
    """``x`` as a float NumPy array when its value is known (`is_concrete`), else None."""
    return np.asarray(x, dtype=float) if is_concrete(x) else None
