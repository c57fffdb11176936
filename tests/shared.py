"""What several test modules share: the repository's paths and the E-glass/epoxy ply used across
the tests (importable as ``shared`` from every test directory: pytest puts ``tests/``, the folder of
the root conftest, on ``sys.path``)."""

import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
EXAMPLES = ROOT / "examples"

#: E-glass/epoxy ply of the paper's box (material candidate A of docs/formulation.md §9), as the
#: keyword arguments of beamjax.materials.Lamina.
EGLASS = dict(E1=53.78e9, E2=17.93e9, G12=8.96e9, nu12=0.25, density=1968.9, G13=8.96e9, G23=3.45e9)
#: the same as a scene's [materials.<name>] table.
EGLASS_TABLE = {"kind": "lamina", **EGLASS}


def scene_leaves(scene):
    """Every numeric input of a scene by its key path, as numpy arrays."""
    import numpy as np

    return {p: np.asarray(scene.get(p)) for p in scene.numeric_paths()}


def assert_scenes_equal(a, b):
    """Two scenes with the same structure and bit-identical numeric inputs (dtypes included)."""
    import numpy as np

    assert a.structure == b.structure
    la, lb = scene_leaves(a), scene_leaves(b)
    assert la.keys() == lb.keys()
    for p in la:
        assert la[p].dtype == lb[p].dtype, p
        np.testing.assert_array_equal(la[p], lb[p], err_msg=p)
