"""The XDMF sidecar read the way ParaView reads it: VTK's XDMF reader (``vtkXdmfReader``, the
``vtk`` wheel, a test dependency) opens the ``.xmf`` of every kind of results file, and the points
and arrays it hands back equal the HDF5 datasets exactly.

Solves: the two-cantilever scene of test_results.py (static, and modal about its static state and
about the undeformed state) and the two-link pendulum of test_api_dynamic.py (dynamic), the
structures those modules compile too. Sweep files (``beamjax sweep``) have no sidecar.
"""

import copy

import h5py
import numpy as np
import pytest

from beamjax.api import solve
from beamjax.io.hdf5 import ResultsWriter
from beamjax.io.xdmf import write_xdmf
from beamjax.scene import load_scene
from test_api_dynamic import two_link_dict
from test_results import two_beam_dict


def _arrays(data) -> dict:
    """name -> copy of each array of a vtkFieldData (point or field data)."""
    from vtkmodules.util.numpy_support import vtk_to_numpy

    return {data.GetArrayName(i): vtk_to_numpy(data.GetArray(i)).copy()
            for i in range(data.GetNumberOfArrays())}


def read_xdmf(xmf) -> list:
    """Every entry that VTK's XDMF reader exposes, in the reader's time order: a list of
    (time or None, {beam: {"points": (n, 3), "cells": number of cells, "point": {name: array},
    "field": {name: array}}}). The entries are read last to first (a reader revisits steps in any
    order; its cache of points must not hand back another step's). Fails on any error or warning
    of the reader."""
    # vtk is a test dependency (a missing one fails here); imported on first use, not at collection
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader

    reader, events = vtkXdmfReader(), []
    for event in ("ErrorEvent", "WarningEvent"):
        reader.AddObserver(event, lambda obj, name: events.append(name))
    reader.SetFileName(str(xmf))
    reader.UpdateInformation()
    info = reader.GetOutputInformation(0)
    key = vtkStreamingDemandDrivenPipeline.TIME_STEPS()
    times = list(info.Get(key)) if info.Has(key) else [None]
    entries = []
    for t in reversed(times):
        if t is None:
            reader.Update()
        else:
            reader.UpdateTimeStep(t)
        blocks = reader.GetOutputDataObject(0)
        beams = {}
        for i in range(blocks.GetNumberOfBlocks()):
            grid = blocks.GetBlock(i)
            name = blocks.GetMetaData(i).Get(blocks.NAME()).split("[")[0]  # the reader appends [k]
            beams[name] = {"points": vtk_to_numpy(grid.GetPoints().GetData()).copy(),
                           "cells": grid.GetNumberOfCells(),
                           "point": _arrays(grid.GetPointData()), "field": _arrays(grid.GetFieldData())}
        entries.append((t, beams))
    assert events == [], f"the XDMF reader reported {events} on {xmf}"
    return entries[::-1]


def assert_same(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype, f"{what}: {a.dtype} read back, {b.dtype} stored"
    np.testing.assert_array_equal(a, b, err_msg=what)


def check_steps(h5_path):
    """A static or dynamic file: one entry per stored step, at its time; per stored beam the
    deformed axis x[k] and the rotation[k] as point data."""
    entries = read_xdmf(h5_path.with_suffix(".xmf"))
    with h5py.File(h5_path, "r") as f:
        time = f["time"][()]
        assert [t for t, _ in entries] == time.tolist()
        names = sorted(f["beams"])
        for k, (_, beams) in enumerate(entries):
            assert sorted(beams) == names
            for b, grid in beams.items():
                assert_same(grid["points"], f[f"beams/{b}/x"][k], f"{b} x, step {k}")
                assert list(grid["point"]) == ["rotation"]
                assert_same(grid["point"]["rotation"], f[f"beams/{b}/rotation"][k], f"{b} rotation")
                assert grid["cells"] == f[f"beams/{b}/X"].shape[0] - 1
    return entries


def check_modes(h5_path, ranges, geometry):
    """A modal file: one entry per mode at "time" 1, 2, ...; per stored beam the points of
    ``geometry`` ("X", or "x" for the static state of step 0), the beam's rows of the mode shape
    as point data ``displacement`` and ``rotation``, and the frequency as field data. ``ranges``:
    beam -> (first node, n_nodes) in the model."""
    entries = read_xdmf(h5_path.with_suffix(".xmf"))
    with h5py.File(h5_path, "r") as f:
        freqs = f["modal/frequencies"][()]
        shapes = f["modal/shapes"][()].reshape(len(freqs), -1, 6)
        assert [t for t, _ in entries] == [1.0 + k for k in range(len(freqs))]
        names = sorted(f["beams"])
        for k, (_, beams) in enumerate(entries):
            assert sorted(beams) == names
            for b, grid in beams.items():
                first, n = ranges[b]
                X = f[f"beams/{b}/X"][()] if geometry == "X" else f[f"beams/{b}/x"][0]
                assert_same(grid["points"], X, f"{b} geometry, mode {k + 1}")
                assert sorted(grid["point"]) == ["displacement", "rotation"]
                phi = shapes[k, first:first + n]
                assert_same(grid["point"]["displacement"], phi[:, :3], f"{b} u, mode {k + 1}")
                assert_same(grid["point"]["rotation"], phi[:, 3:], f"{b} θ, mode {k + 1}")
                assert_same(grid["field"]["frequency"], freqs[k:k + 1], f"{b} frequency")
                assert grid["cells"] == n - 1
    return entries


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Results files of the static, dynamic and modal solves (both beams stored, except the modes
    about the undeformed state, which store beam "b" only: its rows start after beam "a"'s)."""
    folder = tmp_path_factory.mktemp("xdmf")
    static = two_beam_dict()
    static["output"] = {"every": 2}
    about_static = copy.deepcopy(static)
    about_static["analysis"] = {"kind": "modal", "modes": 2, "about": "static", "steps": 10}
    undeformed = copy.deepcopy(about_static)
    undeformed["analysis"]["about"] = "undeformed"
    undeformed["output"] = {"beams": ["b"]}
    paths = {}
    for name, scene in (("static", static), ("dynamic", two_link_dict()),
                        ("about_static", about_static), ("undeformed", undeformed)):
        paths[name] = folder / f"{name}.h5"
        assert solve(load_scene(scene), output=paths[name]).status == "success"
    model = load_scene(static).build_model()
    return paths, {b: (first, n) for b, first, n in model.beam_ranges}


def test_static_and_dynamic_files_show_every_stored_step(files):
    paths, _ = files
    entries = check_steps(paths["static"])
    assert len(entries) == 6 and sorted(entries[0][1]) == ["a", "b"]  # load steps 0, 2, ..., 10
    assert np.max(np.abs(entries[-1][1]["a"]["points"][-1] - [2.0, 0.0, 0.0])) > 1e-4  # deformed
    entries = check_steps(paths["dynamic"])
    assert len(entries) == 11 and sorted(entries[0][1]) == ["link1", "link2"]
    np.testing.assert_allclose([t for t, _ in entries], np.arange(11) * 2e-3, rtol=1e-12)


def test_modal_files_show_every_mode(files):
    paths, ranges = files
    assert ranges == {"a": (0, 5), "b": (5, 5)}
    entries = check_modes(paths["about_static"], ranges, geometry="x")
    assert len(entries) == 2 and sorted(entries[0][1]) == ["a", "b"]
    assert np.max(np.abs(entries[0][1]["b"]["point"]["displacement"])) > 0  # a real shape
    entries = check_modes(paths["undeformed"], ranges, geometry="X")
    assert len(entries) == 2 and list(entries[0][1]) == ["b"]
    with h5py.File(paths["undeformed"], "r") as f:
        assert "time" not in f  # no static state: the points are the reference axis X
        freqs = f["modal/frequencies"][()]
    assert f'Name="mode 2: {freqs[1]:.6g} Hz"' in paths["undeformed"].with_suffix(".xmf").read_text()


#: root attributes of the hand-made files: a scene of two beams, "long" (4 nodes) then "short" (2)
ATTRS = {"beamjax_version": "0.1.0", "jax_version": "x", "analysis": "modal", "precision": "float32",
         "scene": '[[beams]]\nname = "long"\nelements = 3\n\n[[beams]]\nname = "short"\nelements = 1\n'}


def test_float32_files_read_back_exactly(tmp_path):
    """A float32 modal file and a float32 file of steps: the reader returns float32 arrays, equal
    to the stored ones (the mode shapes travel as XML text in the sidecar)."""
    rng = np.random.default_rng(3)
    X = {"long": rng.normal(size=(4, 3)).astype(np.float32),
         "short": rng.normal(size=(2, 3)).astype(np.float32)}
    modal = {"modal/frequencies": np.array([0.1, 3.3], np.float32),
             "modal/shapes": rng.normal(size=(2, 36)).astype(np.float32),
             **{f"beams/{b}/X": v for b, v in X.items()}}
    with ResultsWriter(tmp_path / "modes.h5", modal, ATTRS) as w:
        w.close("success")
    entries = check_modes(tmp_path / "modes.h5", {"long": (0, 4), "short": (4, 2)}, geometry="X")
    assert entries[1][1]["short"]["point"]["displacement"].dtype == np.float32

    with ResultsWriter(tmp_path / "steps.h5", {f"beams/{b}/X": v for b, v in X.items()},
                       {**ATTRS, "analysis": "static"}) as w:
        for k in range(3):
            w.append({"time": np.float32(k / 3),
                      **{f"beams/{b}/{d}": rng.normal(size=v.shape).astype(np.float32)
                         for b, v in X.items() for d in ("x", "rotation")}})
        w.close("success")
    assert len(check_steps(tmp_path / "steps.h5")) == 3


def test_files_without_steps_show_the_reference_axes_or_nothing(tmp_path):
    """A run stopped before its first step: one entry without time, the reference axes. A file
    without beams: no sidecar (an empty XDMF document crashes VTK's reader), and one left from
    an earlier run is removed."""
    X = np.arange(12.0).reshape(4, 3)
    with ResultsWriter(tmp_path / "early.h5", {"beams/a/X": X}, {**ATTRS, "analysis": "static"}) as w:
        w.close("interrupted", "stopped")
    [(t, beams)] = read_xdmf(tmp_path / "early.xmf")
    assert t is None and list(beams) == ["a"] and beams["a"]["point"] == {}
    assert_same(beams["a"]["points"], X, "reference axis")

    (tmp_path / "empty.xmf").write_text("left from an earlier run")
    with ResultsWriter(tmp_path / "empty.h5", {}, {**ATTRS, "analysis": "static"}) as w:
        w.close("interrupted")
    assert not (tmp_path / "empty.xmf").exists()
    assert write_xdmf(tmp_path / "empty.h5") is None


def test_mode_shapes_that_do_not_fit_the_scene_are_an_error(tmp_path):
    path = tmp_path / "bad.h5"
    with h5py.File(path, "w") as f:
        f.attrs["scene"] = ATTRS["scene"]
        f["beams/long/X"] = np.zeros((4, 3))
        f["modal/frequencies"] = np.ones(2)
        f["modal/shapes"] = np.zeros((2, 30))  # the scene has 6 nodes: 36 columns
    with pytest.raises(ValueError, match=r"modal/shapes \(2, 30\) does not fit 2 modes .* long: 4, short: 2"):
        write_xdmf(path)
