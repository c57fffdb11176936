"""beamjax: geometrically exact composite thin-walled beams in JAX (Saravia, Machado, Cortinez 2011).

Public names (everything else lives in its module: ``beamjax.laminate``, ``beamjax.sections``,
``beamjax.element``, ``beamjax.model``, ``beamjax.linalg``, ``beamjax.solvers.*``):
"""

from . import _config  # noqa: F401  (enables float64, once)

from ._version import __version__  # noqa: E402,F401

from . import sections  # noqa: E402
from .api import SolverError, solve  # noqa: E402
from .laminate import Laminate  # noqa: E402
from .materials import Isotropic, Lamina  # noqa: E402
from .scene import Scene, SceneError, load_scene  # noqa: E402

__all__ = [
    "Isotropic",
    "Lamina",
    "Laminate",
    "Scene",
    "SceneError",
    "SolverError",
    "load_scene",
    "sections",
    "solve",
]
