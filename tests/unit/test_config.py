"""beamjax/_config.py: float64 by default, the solver programs' XLA options and their exported
(ahead-of-time) form."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import beamjax  # noqa: F401
from beamjax import _config


def test_float64_is_the_default():
    assert jnp.asarray(1.0).dtype == jnp.float64


def test_unknown_compiler_options_are_left_out(monkeypatch):
    """An option the installed jaxlib does not know is dropped (probed), the known ones kept."""
    monkeypatch.setattr(_config, "SOLVER_OPTIONS", {"xla_llvm_disable_expensive_passes": True,
                                                    "xla_no_such_option_in_any_jaxlib": True})
    _config.solver_compiler_options.cache_clear()
    try:
        assert _config.solver_compiler_options() == {"xla_llvm_disable_expensive_passes": True}
    finally:
        _config.solver_compiler_options.cache_clear()
    assert set(_config.solver_compiler_options()) <= set(_config.SOLVER_OPTIONS)


def test_solver_jit_at_top_level_and_nested():
    """A solver program compiles with the options at top level and works inside a user's jit,
    grad and vmap (where JAX takes no compiler options)."""
    f = _config.solver_jit(lambda x, n: jnp.sin(x) * n)  # n: a static int (filter_jit)
    x = jnp.linspace(0.0, 1.0, 5)
    np.testing.assert_allclose(f(x, 3), 3 * np.sin(np.linspace(0.0, 1.0, 5)), rtol=1e-15)
    np.testing.assert_allclose(jax.jit(lambda x: f(x, 2))(x), 2 * np.sin(np.linspace(0.0, 1.0, 5)),
                               rtol=1e-15)
    np.testing.assert_allclose(jax.grad(lambda s: f(s, 2))(0.3), 2 * np.cos(0.3), rtol=1e-15)
    np.testing.assert_allclose(jax.vmap(lambda s: f(s, 1))(x), np.sin(np.linspace(0.0, 1.0, 5)), rtol=1e-15)


def test_solver_jit_takes_the_jit_and_its_keywords():
    f = _config.solver_jit(lambda x, n: x * n, jax.jit, static_argnums=1)
    assert float(f(jnp.asarray(2.0), 3)) == 6.0
    assert float(jax.jit(lambda x: f(x, 4))(jnp.asarray(2.0))) == 8.0
    assert float(jax.grad(lambda x: f(x, 5))(1.0)) == 5.0


# ----------------------------------------------------------------------------------------------
# exported programs (program_store)
# ----------------------------------------------------------------------------------------------


class _Params(eqx.Module):
    scale: jax.Array
    power: int = eqx.field(static=True)


def _iterate(params, x, n):
    """A program with a static field, a static int and a loop: x -> (scale x)^power, n times."""
    y = jax.lax.fori_loop(0, n, lambda i, y: jnp.tanh(params.scale * y) ** params.power, x)
    return {"y": y, "power": params.power}


_exported = _config.solver_jit(_iterate, export=True)


def _traces(fn, *args):
    """``fn(*args)`` and the names of the functions JAX traced for it."""
    names = []

    def listener(event, duration, **kwargs):
        if event == "/jax/core/compile/jaxpr_trace_duration":
            names.append(kwargs.get("fun_name"))

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        out = fn(*args)
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    return out, names


def test_exported_programs_are_stored_reused_and_keyed_by_structure(tmp_path):
    """Inside `program_store`, a program is exported once per structure (static fields and ints,
    shapes, dtypes), stored, and later loaded by a new store without tracing; its results equal
    the compiled function's; a damaged file is exported again; outside the block nothing is
    stored."""
    from beamjax.io.programs import ProgramStore

    p, x = _Params(jnp.asarray(1.3), 3), jnp.linspace(-1.0, 1.0, 4)
    expected = jax.jit(_iterate, static_argnums=2)(p, x, 5)
    _exported(p, x, 5)
    assert not tmp_path.exists() or not list(tmp_path.iterdir())
    with _config.program_store(ProgramStore(tmp_path)):
        out, names = _traces(_exported, p, x, 5)
    assert "flat" in names and len(list(tmp_path.glob("*.jaxprog"))) == 1
    np.testing.assert_array_equal(out["y"], expected["y"])
    assert out["power"] == 3 and isinstance(out["power"], int)
    # the same program in a new process (a new solver_jit: nothing loaded yet) reads the file:
    # not traced, the same answer for new values
    again = _config.solver_jit(_iterate, export=True)
    with _config.program_store(ProgramStore(tmp_path)):
        out, names = _traces(again, _Params(jnp.asarray(0.7), 3), x + 0.5, 5)
        assert "flat" not in names and "_iterate" not in names
        np.testing.assert_array_equal(out["y"], jax.jit(_iterate, static_argnums=2)(
            _Params(jnp.asarray(0.7), 3), x + 0.5, 5)["y"])
        # another static field, static int or shape: another program
        again(_Params(jnp.asarray(0.7), 2), x, 5)
        again(p, x, 6)
        again(p, jnp.zeros(3), 5)
    files = sorted(tmp_path.glob("*.jaxprog"))
    assert len(files) == 4
    for f in files:
        f.write_bytes(b"damaged")
    with _config.program_store(ProgramStore(tmp_path)):
        out, names = _traces(_config.solver_jit(_iterate, export=True), p, x, 5)
    assert "flat" in names
    np.testing.assert_array_equal(out["y"], expected["y"])


def test_export_needs_a_module_level_function_and_picklable_arguments(tmp_path):
    from beamjax.io.programs import ProgramStore

    with pytest.raises(ValueError, match="module-level function"):
        _config.solver_jit(lambda x: x, export=True)
    # a static argument that cannot be pickled (a lambda): the plain compiled path, nothing stored
    f = _config.solver_jit(_apply, export=True)
    with _config.program_store(ProgramStore(tmp_path)):
        np.testing.assert_allclose(f(lambda x: 2 * x, jnp.ones(3)), 2 * np.ones(3))
    assert not list(tmp_path.glob("*.jaxprog"))


def _apply(fn, x):
    return fn(x)
