"""The one place where beamjax configures JAX: float64 by default, and the XLA options of the
solver programs.

Imported first by ``beamjax/__init__.py``. A user who wants float32 asks for it per scene
(``analysis.precision = "float32"``) or casts inputs; the global switch stays on so that the
float64 default holds wherever beamjax is imported.

The solvers' compiled programs (`solver_jit`: the time-step chunk, the initial state, the static
load step, the modal solve; the gradient, optimisation-step and sweep programs of
`beamjax.design`) are compiled with `SOLVER_OPTIONS`, per program, so that a user's
other JAX code is not affected. Both options shorten the compilation of the solver programs and
leave their run time unchanged (`benchmarks/dynamics.py`, docs/performance.md):

* ``xla_llvm_disable_expensive_passes``: LLVM's expensive optimisation passes are skipped; they
  take about a fifth of the compile time and gain nothing measurable at run time;
* ``xla_cpu_use_fusion_emitters = False``: XLA:CPU's elemental emitters instead of its MLIR fusion
  emitters, which compile the many small fused kernels of a time-step chunk more slowly for the
  same run time.

An option that the installed jaxlib does not know is left out (probed once, on first use, with a
trivial program), so a newer or older jax only loses the speed-up.
"""

import functools

import equinox as eqx
import jax

jax.config.update("jax_enable_x64", True)

SOLVER_OPTIONS = {"xla_llvm_disable_expensive_passes": True, "xla_cpu_use_fusion_emitters": False}


@functools.cache
def solver_compiler_options() -> dict:
    """The entries of `SOLVER_OPTIONS` that this jaxlib's compiler accepts (probed once)."""
    known = {}
    for key, value in SOLVER_OPTIONS.items():
        try:
            jax.jit(lambda x: x + 1, compiler_options={key: value}).lower(1.0).compile()
        except Exception:  # e.g. INVALID_ARGUMENT: No such compile option
            continue
        known[key] = value
    return known


def solver_jit(fn, jit=eqx.filter_jit, **jit_kwargs):
    """``jit(fn, **jit_kwargs)`` (default ``equinox.filter_jit``), compiled with
    `solver_compiler_options` when it is a top-level program (decided at the first call, not at
    import: probing needs the backend, which a user may still be configuring). Called on tracers
    (inside a user's ``jit``, ``grad`` or ``vmap``) it is the plain ``jit``: JAX takes compiler
    options only on top-level programs."""
    nested = jit(fn, **jit_kwargs)

    @functools.cache
    def top_level():
        return jit(fn, compiler_options=solver_compiler_options(), **jit_kwargs)

    @functools.wraps(fn)
    def call(*args, **kwargs):
        traced = any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves((args, kwargs)))
        return (nested if traced else top_level())(*args, **kwargs)

    return call
