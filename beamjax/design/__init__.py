"""Design: gradients of results, bounded optimisation, and batched sweeps.

Everything here rests on one fact: ``beamjax.solve(scene.set(path, x))`` is a JAX function of
``x`` (a traced solve, differentiated implicitly; see :func:`beamjax.solve`). So

* :func:`value_and_grad` is ``jax.value_and_grad`` of ``objective(solve(scene with x))``
  (:mod:`beamjax.design.gradients`);
* :func:`optimize` minimises it over bounded and periodic variables with a projected L-BFGS whose
  every accepted iterate is feasible and lowers the objective, from one or many starts at once,
  subject to inequality :class:`Constraint` s on any result by an augmented Lagrangian
  (:mod:`beamjax.design.optimize`);
* :func:`sweep` evaluates many designs with ``jax.vmap``, sharded over devices and hosts
  (:mod:`beamjax.design.sweep`).

Pure functions of scenes and arrays: no files (``beamjax.io`` and the CLI write the outputs).
"""

from .gradients import forward_value_and_grad, set_many, value_and_grad
from .optimize import Constraint, OptimizeResult, OptimizeRun, Variable, optimize
from .sweep import SweepResult, Sweeper, grid, sweep

__all__ = ["set_many", "value_and_grad", "forward_value_and_grad", "optimize", "Variable", "Constraint",
           "OptimizeResult", "OptimizeRun", "sweep", "Sweeper", "SweepResult", "grid"]
