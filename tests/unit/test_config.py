"""beamjax/_config.py: float64 by default, and the solver programs' XLA options."""

import jax
import jax.numpy as jnp
import numpy as np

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
