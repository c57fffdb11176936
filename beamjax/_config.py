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

Ahead-of-time programs. Tracing and lowering a solver program takes seconds (2.3 s + 0.5 s for the
quick-start scene's time-step chunk) *every* process, also when JAX's persistent cache then finds
the compiled executable. Inside ``with program_store(store):`` a top-level call of a program made
with ``solver_jit(..., export=True)`` looks up its `jax.export` artifact in ``store`` (an object
with ``get(key) -> bytes | None`` and ``put(key, bytes)``, e.g. `beamjax.io.programs.ProgramStore`,
which keeps them in files) under a key of everything the program depends on besides the values of
its array arguments: the function's name, the static part of the arguments (pickled), the shapes
and dtypes of the arrays, the beamjax source, the jax, jaxlib, equinox and numpy versions, the x64
flag, the platform and device count, ``XLA_FLAGS`` and the compiler options. On a hit, the artifact is
called (JAX's persistent cache, when enabled, supplies the executable); on a miss, the program is
exported, stored and called. Only module-level functions whose result is determined by their
arguments may be exported (no closures); arguments that cannot be pickled, or a program that
cannot be exported, run through the plain compiled path.
"""

import contextlib
import contextvars
import dataclasses
import functools
import hashlib
import os
import pathlib
import pickle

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


_PROGRAM_STORE = contextvars.ContextVar("beamjax_program_store", default=None)


@contextlib.contextmanager
def program_store(store):
    """Inside the block, top-level calls of exportable solver programs (``solver_jit(...,
    export=True)``) reuse the `jax.export` artifacts kept in ``store`` (module docstring); ``None``
    turns the lookup off. The setting is a context variable: threads that should see it run in a
    copy of the caller's context (``contextvars.copy_context().run``)."""
    token = _PROGRAM_STORE.set(store)
    try:
        yield store
    finally:
        _PROGRAM_STORE.reset(token)


@functools.cache
def _environment_key() -> bytes:
    """What every exported program depends on besides its own function and arguments."""
    root = pathlib.Path(__file__).parent
    source = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        source.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    import jaxlib
    import numpy

    return pickle.dumps((source.hexdigest(), jax.__version__, jaxlib.__version__, eqx.__version__,
                         numpy.__version__,
                         bool(jax.config.jax_enable_x64), jax.default_backend(), jax.device_count(),
                         os.environ.get("XLA_FLAGS", ""), sorted(solver_compiler_options().items())))


class _Program:
    """An exported program and what turns its flat outputs back into the function's result."""

    def __init__(self, exported, out_tree, out_static):
        self.exported, self.out_tree, self.out_static = exported, out_tree, out_static
        self.call = jax.jit(exported.call, compiler_options=solver_compiler_options())

    def __call__(self, leaves):
        # committed to one device, so that inputs placed by earlier calls (committed) and fresh
        # ones (uncommitted) share one compiled wrapper
        leaves = jax.device_put(leaves, jax.config.jax_default_device or jax.devices()[0])
        out = jax.tree_util.tree_unflatten(self.out_tree, self.call(*leaves))
        return eqx.combine(out, self.out_static)

    def to_bytes(self) -> bytes:
        # the artifact without its derivative rule (a local function; never needed: exported
        # programs run only as top-level, undifferentiated calls); the output structure as an
        # object with placeholder leaves (pytree definitions of equinox modules do not unpickle)
        template = jax.tree_util.tree_unflatten(self.out_tree, [0] * self.out_tree.num_leaves)
        return pickle.dumps((dataclasses.replace(self.exported, _get_vjp=None), template, self.out_static))

    @classmethod
    def from_bytes(cls, blob: bytes):
        exported, template, out_static = pickle.loads(blob)
        return cls(exported, jax.tree_util.tree_structure(template), out_static)


def _exported_call(fn, store, programs, args, kwargs):
    """``fn(*args, **kwargs)`` through the artifact in ``store`` (exported and stored on a miss);
    ``programs`` (key -> `_Program`) keeps the programs loaded in this process, so that repeated
    calls reuse their compiled wrapper. ``NotImplemented`` when the arguments cannot be keyed or
    the program cannot be exported."""
    dynamic, static = eqx.partition((args, kwargs), eqx.is_array)
    leaves, in_tree = jax.tree_util.tree_flatten(dynamic)
    try:
        avals = [(x.shape, str(x.dtype), bool(getattr(x, "weak_type", False))) for x in leaves]
        key = hashlib.sha256(pickle.dumps((fn.__module__, fn.__qualname__, static, in_tree, avals))
                             + _environment_key()).hexdigest()
    except (pickle.PicklingError, TypeError, AttributeError):
        return NotImplemented
    program = programs.get(key)
    if program is None:
        blob = store.get(key)
        if blob is not None:
            try:
                program = _Program.from_bytes(blob)
            except Exception:  # unreadable or written by another version: export it again
                program = None
        if program is None:
            box = []

            def flat(*xs):
                a, kw = eqx.combine(jax.tree_util.tree_unflatten(in_tree, xs), static)
                out_dynamic, out_static = eqx.partition(fn(*a, **kw), eqx.is_array)
                out_leaves, out_tree = jax.tree_util.tree_flatten(out_dynamic)
                box.append((out_tree, out_static))
                return out_leaves

            try:
                shapes = [jax.ShapeDtypeStruct(x.shape, x.dtype, weak_type=w)
                          for x, (_, _, w) in zip(leaves, avals)]
                exported = jax.export.export(jax.jit(flat))(*shapes)
                program = _Program(exported, *box[0])
                store.put(key, program.to_bytes())
            except Exception:  # e.g. a host callback, which jax.export refuses
                return NotImplemented
        programs[key] = program
    return program(leaves)


def solver_jit(fn, jit=eqx.filter_jit, export=False, **jit_kwargs):
    """``jit(fn, **jit_kwargs)`` (default ``equinox.filter_jit``), compiled with
    `solver_compiler_options` when it is a top-level program (decided at the first call, not at
    import: probing needs the backend, which a user may still be configuring). Called on tracers
    (inside a user's ``jit``, ``grad`` or ``vmap``) it is the plain ``jit``: JAX takes compiler
    options only on top-level programs.

    ``export=True``: a top-level call inside ``with program_store(store):`` runs the program's
    `jax.export` artifact from ``store`` (module docstring). Only for a module-level ``fn`` whose
    result depends on nothing but its arguments."""
    if export and (getattr(fn, "__closure__", None) or "<locals>" in fn.__qualname__):
        raise ValueError(f"solver_jit(export=True) needs a module-level function, got {fn.__qualname__}")
    nested = jit(fn, **jit_kwargs)
    programs = {}  # exported programs loaded by this process

    @functools.cache
    def top_level():
        return jit(fn, compiler_options=solver_compiler_options(), **jit_kwargs)

    @functools.wraps(fn)
    def call(*args, **kwargs):
        traced = any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves((args, kwargs)))
        if traced:
            return nested(*args, **kwargs)
        store = _PROGRAM_STORE.get() if export else None
        if store is not None:
            out = _exported_call(fn, store, programs, args, kwargs)
            if out is not NotImplemented:
                return out
        return top_level()(*args, **kwargs)

    return call
