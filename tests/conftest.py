"""Test configuration.

XLA's CPU backend spends most of a test's time compiling; the tests run each program a few times
only, so they ask XLA for less optimisation: LLVM at -O0 without its expensive passes (about 2x
faster compiles, measured on the element kernels), XLA:CPU's elemental emitters instead of its
MLIR fusion emitters for every program (the solver programs use them anyway: beamjax/_config.py;
the element and laminate tests compile in 27 s instead of 44 s), and no loop-invariant code
motion out of while loops (the bi-pendulum's time-step chunk compiles in 3.0 s instead of 3.7 s).
These change how fast a program runs, not what it computes. Benchmarks and users keep XLA's
defaults.

Compiled programs go to one persistent compilation cache in a temporary folder of the session,
shared by the xdist workers and the processes the tests start (a program compiled twice in the
suite, in two workers or by two jit wrappers of the same computation, is compiled once), and the
command line's cache (``BEAMJAX_CACHE_DIR``) is that folder too: tests never read or write the
user's cache, so a run on a fresh machine and a run here compile the same programs.
"""

import atexit
import os
import shutil
import tempfile

import pytest

os.environ.setdefault("XLA_FLAGS",
                      "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true "
                      "--xla_cpu_use_fusion_emitters=false "
                      "--xla_disable_hlo_passes=while-loop-invariant-code-motion")
if "BEAMJAX_TEST_CACHE" not in os.environ:  # the controller (or a run without xdist) makes it
    os.environ["BEAMJAX_TEST_CACHE"] = tempfile.mkdtemp(prefix="beamjax-tests-")
    atexit.register(shutil.rmtree, os.environ["BEAMJAX_TEST_CACHE"], ignore_errors=True)
os.environ["BEAMJAX_CACHE_DIR"] = os.environ["BEAMJAX_TEST_CACHE"]

import jax  # noqa: E402

import beamjax  # noqa: E402,F401  (enables float64 before any test builds arrays)

jax.config.update("jax_compilation_cache_dir", os.environ["BEAMJAX_TEST_CACHE"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


# the longest tests first, so that the two xdist workers finish together (measured durations:
# each of these compiles a reverse-mode transient or runs long transients)
_FIRST = ("test_notebooks.py", "test_design_dynamic.py", "test_dynamics.py", "test_rotating.py")


# modules that solve the same small scenes (test_results.two_beam_dict, test_api_dynamic.two_link_dict):
# one xdist worker runs them all (``--dist loadgroup``, pyproject.toml), so that it compiles their
# programs once
_SHARED_SCENES = ("test_results.py", "test_io.py", "test_api_dynamic.py", "test_api_resume.py",
                  "test_xdmf.py")


def pytest_collection_modifyitems(items):
    def module(item):
        return item.nodeid.split("::")[0].rsplit("/", 1)[-1]

    def rank(item):
        return _FIRST.index(module(item)) if module(item) in _FIRST else len(_FIRST)

    items.sort(key=rank)
    for item in items:
        if module(item) in _SHARED_SCENES:
            item.add_marker(pytest.mark.xdist_group("shared_scenes"))
