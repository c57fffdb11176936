"""The status vocabulary of every beamjax solver: `RESULTS`, and the fields every solve reports.

`RESULTS` is an ``equinox.Enumeration`` (as ``optimistix.RESULTS``): each value carries its
message. A status is data — an enumeration item whose value is an int32 array, a scalar for one
solve or one entry per step for a path or a trajectory — so it is computed inside ``jit``, carried
through ``lax.while_loop``/``scan`` and batched by ``vmap`` like any array; it is never an
exception inside a traced program. The public edge (`beamjax.api.solve`, the eager solvers) turns
a failure status into its message, or into an exception with ``throw=True``.

The values are ordered: the converged ones first (`successful`, `roundoff`), so that the Newton
core, which works on the int32 codes (`code`), tests convergence by ``code <= ROUNDOFF``.

`SolverResult` is the common base of the traced results (`NewtonResult`, `StaticPath`,
`Trajectory`, `EigenSolution`): a ``status`` field, the statistics ``iterations``,
``factorizations`` and ``residual`` (named alike everywhere), and the derived ``converged`` and
``message``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["RESULTS", "SolverResult", "code", "converged", "from_code", "message", "SUCCESS", "ROUNDOFF",
           "MAX_ITERATIONS", "NONFINITE", "RUNNING"]


class RESULTS(eqx.Enumeration):
    successful = "converged"
    roundoff = "converged to the floating-point floor (residual stalled at round-off above the tolerance)"
    max_iterations = "did not converge within max_iterations"
    nonfinite = "the residual or the solution became non-finite (singular tangent or divergence)"
    step_failed = "an earlier step failed: this step was not computed"
    eigen_not_converged = ("the eigen-solver did not converge for all wanted modes (or more modes were asked "
                           "than the model has)")


def code(status) -> jax.Array:
    """The int32 code of a status item (its only array leaf)."""
    (value,) = jax.tree_util.tree_leaves(status)
    return value


def from_code(value) -> RESULTS:
    """The `RESULTS` item of an int32 code array (any shape: one code per step of a path)."""
    return jax.tree_util.tree_map(lambda _: jnp.asarray(value, jnp.int32), RESULTS.successful)


SUCCESS = int(code(RESULTS.successful))
ROUNDOFF = int(code(RESULTS.roundoff))
MAX_ITERATIONS = int(code(RESULTS.max_iterations))
NONFINITE = int(code(RESULTS.nonfinite))
RUNNING = -1  # the Newton loop's code of an iterate not yet judged (never in a returned status)


def converged(status) -> jax.Array:
    """bool array (the shape of the status): converged, to the tolerance or at the round-off floor."""
    return code(status) <= ROUNDOFF


def message(status) -> str:
    """The message of a concrete status: that of its first non-converged entry (for a path, the
    step where it stopped), else that of the scalar status or "converged"; "traced" in a trace."""
    value = code(status)
    if isinstance(value, jax.core.Tracer):
        return "traced"
    value = np.asarray(value).reshape(-1)
    bad = value[value > ROUNDOFF]
    pick = bad[0] if bad.size else (value[0] if value.size == 1 else SUCCESS)
    return RESULTS[from_code(np.int32(pick))]


class SolverResult(eqx.Module):
    """The fields common to every traced solve's result.

    Subclasses have the fields ``status`` (a `RESULTS` item: a scalar for one solve, one code per
    step for a path), ``iterations``, ``factorizations`` and ``residual`` (per solve or per step).
    """

    status: eqx.AbstractVar[RESULTS]
    iterations: eqx.AbstractVar[jax.Array]
    factorizations: eqx.AbstractVar[jax.Array]
    residual: eqx.AbstractVar[jax.Array]

    @property
    def converged(self) -> jax.Array:
        """bool (per step for a path): the status is `RESULTS.successful` or `RESULTS.roundoff`."""
        return converged(self.status)

    @property
    def message(self) -> str:
        """The message of the status (host side; see `message`)."""
        return message(self.status)
