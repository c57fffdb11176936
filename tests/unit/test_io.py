"""HDF5 results files (incremental, interrupted, subsets) and the XDMF sidecar."""

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from beamjax.api import SolverError, solve
from beamjax.io.hdf5 import ResultsWriter, dataset_shapes, read_results
from beamjax.io.xdmf import write_xdmf
from beamjax.scene import load_scene
from test_results import failing_scene, two_beam_dict

ATTRS = {"beamjax_version": "0.1.0", "jax_version": "x", "scene": "title = \"t\"\n",
         "analysis": "static", "precision": "float64"}


def synthetic_steps(T, n=4, seed=0):
    rng = np.random.default_rng(seed)
    return [{"time": np.float64(k / T), "beams/a/x": rng.normal(size=(n, 3)),
             "beams/a/rotation": rng.normal(size=(n, 3)), "energy/strain": np.float64(k),
             "energy/potential": np.float64(-k), "solver/iterations": np.int32(k),
             "solver/residual": np.float64(1e-12 * k)} for k in range(T)]


def test_append_then_read_back(tmp_path):
    path = tmp_path / "r.h5"
    steps = synthetic_steps(5)
    static = {"beams/a/X": np.arange(12.0).reshape(4, 3)}
    with ResultsWriter(path, static, ATTRS) as w:
        for s in steps:
            w.append(s)
        with pytest.raises(ValueError, match="step 5 has datasets"):
            w.append({"time": np.float64(1.0)})
        w.close("success", "done", compile_seconds=1.5, run_seconds=0.25)
    r = read_results(path)
    assert r.status == "success" and r.message == "done" and r.scene == ATTRS["scene"]
    assert (r.compile_seconds, r.run_seconds) == (1.5, 0.25)
    np.testing.assert_array_equal(r["beams/a/X"], static["beams/a/X"])
    for key in steps[0]:
        np.testing.assert_array_equal(r[key], np.stack([s[key] for s in steps]), err_msg=key)
    assert r["solver/iterations"].dtype == np.int32
    with h5py.File(path, "r") as f:  # resizable, chunked along T
        for key in steps[0]:
            assert f[key].maxshape[0] is None and f[key].chunks is not None, key
        assert f["beams/a/X"].maxshape == (4, 3)
        assert set(f.attrs) >= {"beamjax_version", "jax_version", "scene", "analysis", "precision",
                                "compile_seconds", "run_seconds", "status"}
    assert (tmp_path / "r.xmf").exists()


def test_blocks_of_steps_and_whole_datasets(tmp_path):
    """extend() appends blocks of steps (a transient solve's chunks), mixed with append(); add()
    writes whole datasets (a static solve's joint forces, known at its end)."""
    path = tmp_path / "blocks.h5"
    steps = synthetic_steps(7)

    def block(ss):
        return {k: np.stack([s[k] for s in ss]) for k in ss[0]}

    with ResultsWriter(path, {}, ATTRS) as w:
        w.extend(block(steps[:3]))
        w.append(steps[3])
        w.extend(block(steps[4:]))
        assert w.n_steps == 7
        with pytest.raises(ValueError, match="one length for every dataset"):
            w.extend({"time": np.zeros(2), "beams/a/x": np.zeros((3, 4, 3))})
        w.add({"joints/0/force": np.arange(14.0).reshape(7, 2)})
        w.close("success")
    r = read_results(path)
    for key in steps[0]:
        np.testing.assert_array_equal(r[key], np.stack([s[key] for s in steps]), err_msg=key)
    np.testing.assert_array_equal(r["joints/0/force"], np.arange(14.0).reshape(7, 2))
    with pytest.raises(ValueError, match="closed"):
        w.extend(block(steps[:1]))


def test_exception_inside_the_writer_keeps_the_finished_steps(tmp_path):
    path = tmp_path / "r.h5"
    steps = synthetic_steps(6)
    with pytest.raises(RuntimeError, match="boom"):
        with ResultsWriter(path, {}, ATTRS) as w:
            for k, s in enumerate(steps):
                if k == 3:
                    raise RuntimeError("boom")
                w.append(s)
    r = read_results(path)
    assert r.status == "interrupted" and r.message == "RuntimeError: boom"
    assert r.n_steps == 3
    np.testing.assert_array_equal(r["beams/a/x"], np.stack([s["beams/a/x"] for s in steps[:3]]))


def test_killed_process_leaves_a_readable_file(tmp_path):
    """A process that dies without closing the file (os._exit) after 3 flushed appends."""
    path = tmp_path / "killed.h5"
    code = f"""
import os, sys
sys.path.insert(0, {os.path.dirname(__file__)!r})
sys.path.insert(0, {os.path.dirname(os.path.dirname(__file__))!r})
from test_io import synthetic_steps, ATTRS
from beamjax.io.hdf5 import ResultsWriter
w = ResultsWriter({str(path)!r}, {{}}, ATTRS)
for s in synthetic_steps(3):
    w.append(s)
os._exit(3)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3, proc.stderr
    r = read_results(path)
    assert r.status == "running" and r.n_steps == 3
    np.testing.assert_array_equal(r["time"], [0, 1 / 3, 2 / 3])


def test_solve_writes_the_output_subset_incrementally(tmp_path):
    path = tmp_path / "two.h5"
    scene = load_scene(two_beam_dict())
    seen = []

    def progress(p):
        if p.phase == "running" and p.steps:  # after a step (not when the programs are ready)
            seen.append(p.done)
            if p.done == 7:
                raise KeyboardInterrupt  # an interrupted run (Ctrl-C) after step 7

    with pytest.raises(KeyboardInterrupt):
        solve(scene, output=path, progress=progress)
    partial = read_results(path)
    assert seen == list(range(1, 8)) and partial.status == "interrupted"
    np.testing.assert_allclose(partial["time"], [0, 0.2, 0.4, 0.6], atol=1e-15)  # every 2nd step

    results = solve(scene, output=path)
    back = read_results(path)
    assert back.keys() == results.keys() == ["beams/a/X", "beams/a/rotation", "beams/a/x",
                                             "energy/potential", "energy/strain",
                                             "solver/iterations", "solver/residual", "time"]
    for k in results.keys():
        np.testing.assert_array_equal(back[k], results[k], err_msg=k)
    assert back.attrs() == results.attrs()
    assert dataset_shapes(path)["beams/a/x"] == (6, 5, 3)
    assert load_scene(two_beam_dict()).to_toml() == back.scene


def test_failed_solve_keeps_its_steps_in_the_file(tmp_path):
    path = tmp_path / "failed.h5"
    with pytest.raises(SolverError) as info:
        solve(failing_scene(), output=path)
    assert str(path) in str(info.value)
    back = read_results(path)
    assert back.status == "failed" and back.message.startswith("load step 5 of 10 failed")
    np.testing.assert_array_equal(back["time"], info.value.results["time"])
    np.testing.assert_array_equal(back["beams/a/x"], info.value.results["beams/a/x"])
    assert back.n_steps >= 3


def test_xdmf_is_well_formed_and_matches_the_datasets(tmp_path):
    path = tmp_path / "two beams.h5"  # a space in the name must survive
    steps = synthetic_steps(4, n=5)
    for s in steps:
        s["beams/b/x"] = s["beams/a/x"][:3]
        s["beams/b/rotation"] = s["beams/a/rotation"][:3]
    with ResultsWriter(path, {"beams/a/X": np.zeros((5, 3)), "beams/b/X": np.zeros((3, 3))},
                       ATTRS) as w:
        for s in steps:
            w.append(s)
        w.close("success")
    xmf = tmp_path / "two beams.xmf"
    assert write_xdmf(path) == str(xmf)
    root = ET.parse(xmf).getroot()
    shapes = dataset_shapes(path)
    temporal = root.find("Domain/Grid")
    assert temporal.get("CollectionType") == "Temporal"
    grids = temporal.findall("Grid")
    assert len(grids) == 4
    np.testing.assert_array_equal([float(g.find("Time").get("Value")) for g in grids],
                                  [s["time"] for s in steps])
    n_slabs = 0
    for k, g in enumerate(grids):
        beams = {b.get("Name"): b for b in g.findall("Grid")}
        assert set(beams) == {"a", "b"}
        for name, b in beams.items():
            n = shapes[f"beams/{name}/X"][0]
            topo = b.find("Topology")
            assert topo.get("TopologyType") == "Polyline" and int(topo.get("NumberOfElements")) == n - 1
            conn = np.array(topo.find("DataItem").text.split(), int).reshape(n - 1, 2)
            np.testing.assert_array_equal(conn, np.stack([np.arange(n - 1), np.arange(1, n)], 1))
            for slab in (b.find("Geometry/DataItem"), b.find("Attribute/DataItem")):
                select, data = slab.findall("DataItem")
                file_name, dataset = data.text.split(":")
                assert file_name == "two beams.h5"
                assert tuple(int(x) for x in data.get("Dimensions").split()) == shapes[dataset[1:]]
                start, stride, count = np.array(select.text.split(), int).reshape(3, 3)
                assert start.tolist() == [k, 0, 0] and stride.tolist() == [1, 1, 1]
                assert count.tolist() == [1, n, 3] == [int(x) for x in slab.get("Dimensions").split()]
                n_slabs += 1
    assert n_slabs == 4 * 2 * 2
    assert grids[0].find("Grid/Attribute").get("Name") == "rotation"
