"""XDMF (.xmf) sidecar of a results file, for ParaView.

Open the ``.xmf`` in ParaView (its XDMF reader) next to its ``.h5``. The sidecar is a temporal
collection; each entry is a spatial collection with one Polyline grid per stored beam (its nodes
joined by 2-node segments), named after the beam:

* static and dynamic analyses: one entry per stored step, at its load factor or time. Geometry:
  the hyperslab ``[k, :, :]`` of ``/beams/<name>/x`` (the deformed axis); node attribute
  ``rotation``: the same hyperslab of ``/beams/<name>/rotation``. Both refer to the HDF5 file.
* modal analyses: one entry per mode, at "time" 1, 2, ..., m (the mode number), so ParaView's time
  control steps through the modes. Geometry: the state the modes are about, ``/beams/<name>/X``
  (``about = "undeformed"``) or the static state stored as step 0 (``about = "static"``). Node
  attributes ``displacement`` and ``rotation`` (n, 3): the beam's rows of the mode shape
  ``/modal/shapes`` (as stored, mass-normalised); grid attribute ``frequency`` (Hz; field data in
  ParaView), also in the entry's name. A shape row interleaves u and θ node by node over all nodes
  of the model, which no hyperslab can split, so these values are written into the sidecar as XML
  text (shortest round-trip decimals: the exact stored values). ParaView's "Warp By Vector" on
  ``displacement`` draws a mode; animating its scale factor makes it oscillate.
* a file without steps or modes (a run stopped before its first step): one entry, no time, with the
  reference geometry ``/beams/<name>/X``.

A file with no beam at all gets no sidecar (VTK's XDMF reader, ParaView's, crashes on a document
without grids).
"""

from __future__ import annotations

import os
import tomllib
from xml.sax.saxutils import escape, quoteattr

import h5py
import numpy as np

__all__ = ["xdmf_text", "write_xdmf", "file_contents"]


def _number(dtype) -> str:
    dtype = np.dtype(dtype)
    kind = "Int" if dtype.kind in "iu" else "Float"
    return f'NumberType="{kind}" Precision="{dtype.itemsize}"'


def _dims(shape) -> str:
    return " ".join(str(int(s)) for s in shape)


def _hdf(h5: str, dataset: str, shape, dtype) -> str:
    """A DataItem reading the whole dataset ``dataset`` (shape, dtype) of the HDF5 file."""
    return (f'<DataItem Dimensions="{_dims(shape)}" {_number(dtype)} Format="HDF">'
            f'{h5}:{escape(dataset)}</DataItem>')


def _slab(h5: str, dataset: str, k, shape, dtype, key: str | None = None) -> str:
    """A DataItem selecting step k, (1, n, 3), of a (T, n, 3) dataset, or (k None) all of an (n, 3)
    dataset.

    VTK's XDMF reader (ParaView's) keys its cache of a grid's points on the text of the geometry's
    first DataItem. A HyperSlab has no text of its own (the reader then logs an error for every
    grid); the comment ``key`` gives it one, unique to the results file's write, the beam and the
    step, so that a cached grid is reused only for the same points (also after a rerun and a
    reload of the file).
    """
    if k is None:
        n = shape[0]
        select, count, out = "0 0 1 1", f"{n} 3", f"{n} 3"
    else:
        n = shape[1]
        select, count, out = f"{k} 0 0 1 1 1", f"1 {n} 3", f"1 {n} 3"
    rank = len(shape)
    comment = f"<!--{key}-->" if key else ""
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{out}" Type="HyperSlab">{comment}'
            f'<DataItem Dimensions="3 {rank}" Format="XML">{select} {count}</DataItem>'
            + _hdf(h5, dataset, shape, dtype) + "</DataItem>")


def _values(a: np.ndarray) -> str:
    """A DataItem holding the array ``a`` as XML text (Python's shortest round-trip decimals)."""
    a = np.asarray(a)
    text = " ".join(repr(v) for v in a.astype(np.float64).ravel().tolist())
    return f'<DataItem Dimensions="{_dims(a.shape)}" {_number(a.dtype)} Format="XML">{text}</DataItem>'


def _attribute(name: str, item: str, kind: str = "Vector", center: str = "Node") -> str:
    return f'<Attribute Name={quoteattr(name)} AttributeType="{kind}" Center="{center}">{item}</Attribute>'


def _beam_grid(name: str, n: int, geometry: str, attributes=()) -> str:
    """A Polyline grid of n nodes (n - 1 segments) with its geometry and attribute elements."""
    connectivity = " ".join(f"{j} {j + 1}" for j in range(n - 1))
    return (f'<Grid Name={quoteattr(name)} GridType="Uniform">'
            f'<Topology TopologyType="Polyline" NodesPerElement="2" NumberOfElements="{n - 1}">'
            f'<DataItem Dimensions="{n - 1} 2" NumberType="Int" Format="XML">{connectivity}</DataItem>'
            f'</Topology><Geometry GeometryType="XYZ">{geometry}</Geometry>'
            + "".join(attributes) + "</Grid>")


def _model_beams(scene: str) -> dict:
    """name -> (first node, n_nodes) of every beam of the model, from the scene's TOML (empty if
    the file has none): the model numbers the nodes beam after beam in scene order, ``elements + 1``
    nodes per beam."""
    try:
        beams = tomllib.loads(scene).get("beams", []) if scene else []
    except tomllib.TOMLDecodeError:
        return {}
    out, first = {}, 0
    for b in beams:
        if not isinstance(b, dict) or "name" not in b or "elements" not in b:
            return {}
        n = int(b["elements"]) + 1
        out[b["name"]] = (first, n)
        first += n
    return out


def file_contents(h5_path) -> dict:
    """What the sidecar of a results file shows, read from the file.

    Returns a dict: ``time`` (T,) stored times / load factors (empty without steps); ``beams``:
    name -> {dataset name ("X", "x", "rotation") -> (shape, dtype)}, in model order where the
    file's scene gives it; ``modes``: None, or {"frequencies": (m,) Hz, "about_static": whether the
    modes are about the stored static state, "shapes": beam name -> (m, n, 6) [u, θ] per node};
    ``token``: the file's modification time (ns), which tells one write of the file from another.

    Raises:
        ValueError: the mode shapes do not fit the beams of the scene stored in the file.
    """
    h5_path = os.fspath(h5_path)
    with h5py.File(h5_path, "r") as f:
        scene = f.attrs.get("scene", "")
        scene = scene.decode() if isinstance(scene, bytes) else str(scene)
        time = f["time"][()] if isinstance(f.get("time"), h5py.Dataset) else np.zeros(0)
        beams = {}
        for name, g in f["beams"].items() if isinstance(f.get("beams"), h5py.Group) else ():
            sets = {k: (g[k].shape, g[k].dtype) for k in ("X", "x", "rotation")
                    if isinstance(g.get(k), h5py.Dataset)}
            if "X" in sets or "x" in sets:
                beams[name] = sets
        frequencies = f["modal/frequencies"][()] if "modal/frequencies" in f else None
        shapes = f["modal/shapes"][()] if "modal/shapes" in f else None
    layout = _model_beams(scene)
    order = [b for b in layout if b in beams] + [b for b in beams if b not in layout]
    beams = {b: beams[b] for b in order}
    modes = None
    if frequencies is not None and shapes is not None and len(frequencies):
        n_model = sum(n for _, n in layout.values())
        nodes = ", ".join(f"{b}: {n}" for b, (_, n) in layout.items()) or "none"
        if shapes.ndim != 2 or shapes.shape != (len(frequencies), 6 * n_model):
            raise ValueError(f"{h5_path}: modal/shapes {shapes.shape} does not fit {len(frequencies)} "
                             f"modes of the scene stored in the file (6 values per node; nodes per "
                             f"beam: {nodes})")
        rows = shapes.reshape(len(frequencies), n_model, 6)
        placed = {}
        for b, sets in beams.items():
            n = (sets["X"] if "X" in sets else sets["x"])[0][-2]
            if b not in layout or layout[b][1] != n:
                raise ValueError(f"{h5_path}: beam {b!r} ({n} nodes) is not a beam of the scene stored "
                                 f"in the file (nodes per beam: {nodes})")
            first = layout[b][0]
            placed[b] = rows[:, first:first + n]
        about_static = len(time) > 0 and all("x" in sets for sets in beams.values())
        modes = {"frequencies": frequencies, "shapes": placed, "about_static": about_static}
    return {"time": time, "beams": beams, "modes": modes, "token": os.stat(h5_path).st_mtime_ns}


def _step_entries(h5: str, contents: dict) -> list:
    """(name, time, grids) of every stored step of a static or dynamic analysis."""
    entries = []
    for k, t in enumerate(np.asarray(contents["time"]).tolist()):
        grids = []
        for i, (name, sets) in enumerate(contents["beams"].items()):
            if "x" not in sets:
                continue
            key = f"{contents['token']} beam {i} step {k}"
            attributes = [_attribute("rotation", _slab(h5, f"/beams/{name}/rotation", k, *sets["rotation"]))
                          ] if "rotation" in sets else []
            grids.append(_beam_grid(name, sets["x"][0][1],
                                    _slab(h5, f"/beams/{name}/x", k, *sets["x"], key=key), attributes))
        entries.append((f"step {k}", float(t), grids))
    return entries


def _mode_entries(h5: str, contents: dict) -> list:
    """(name, mode number, grids) of every mode of a modal analysis."""
    modes, entries = contents["modes"], []
    frequencies = np.asarray(modes["frequencies"])
    for k in range(len(frequencies)):
        grids = []
        for i, (name, sets) in enumerate(contents["beams"].items()):
            if modes["about_static"]:  # the static state, step 0 of the file
                geometry = _slab(h5, f"/beams/{name}/x", 0, *sets["x"],
                                 key=f"{contents['token']} beam {i} step 0")
            elif "X" in sets:
                geometry = _slab(h5, f"/beams/{name}/X", None, *sets["X"],
                                 key=f"{contents['token']} beam {i} reference")
            else:
                continue
            phi = modes["shapes"][name][k]
            grids.append(_beam_grid(name, phi.shape[0], geometry, (
                _attribute("displacement", _values(phi[:, :3])),
                _attribute("rotation", _values(phi[:, 3:])),
                _attribute("frequency", _values(frequencies[k:k + 1]), "Scalar", "Grid"))))
        entries.append((f"mode {k + 1}: {float(frequencies[k]):.6g} Hz", float(k + 1), grids))
    return entries


def _reference_entry(h5: str, contents: dict) -> list:
    """The reference geometry of the stored beams, one entry without time (or none)."""
    grids = [_beam_grid(name, sets["X"][0][0], _slab(h5, f"/beams/{name}/X", None, *sets["X"],
                                                     key=f"{contents['token']} beam {i} reference"))
             for i, (name, sets) in enumerate(contents["beams"].items()) if "X" in sets]
    return [("reference", None, grids)] if grids else []


def xdmf_text(h5_name: str, contents: dict) -> str | None:
    """The XDMF document of a results file, or None where it has no grid to show.

    Args:
        h5_name: the HDF5 file name as the .xmf refers to it (relative to the .xmf).
        contents: what the file holds, as :func:`file_contents` returns it.
    """
    h5 = escape(h5_name)
    entries = _mode_entries(h5, contents) if contents["modes"] else _step_entries(h5, contents)
    entries = [e for e in entries if e[2]] or _reference_entry(h5, contents)
    if not entries:
        return None
    temporal = entries[0][1] is not None
    lines = ['<?xml version="1.0" ?>', '<Xdmf Version="3.0">', "<Domain>"]
    if temporal:
        lines.append('<Grid Name="beamjax" GridType="Collection" CollectionType="Temporal">')
    for name, t, grids in entries:
        lines.append(f'<Grid Name={quoteattr(name)} GridType="Collection" CollectionType="Spatial">')
        if t is not None:
            lines.append(f'<Time Value="{t!r}"/>')
        lines += grids
        lines.append("</Grid>")
    if temporal:
        lines.append("</Grid>")
    lines += ["</Domain>", "</Xdmf>", ""]
    return "\n".join(lines)


def write_xdmf(h5_path, xmf_path=None) -> str | None:
    """Write the sidecar of ``h5_path`` (default ``<stem>.xmf`` next to it) and return its path;
    for a file with no beam to show, remove a sidecar left at that path and return None.

    Raises:
        ValueError: the mode shapes of a modal results file do not fit the scene stored in it.
    """
    h5_path = os.fspath(h5_path)
    if xmf_path is None:
        xmf_path = os.path.splitext(h5_path)[0] + ".xmf"
    xmf_path = os.fspath(xmf_path)
    rel = os.path.relpath(os.path.abspath(h5_path), os.path.dirname(os.path.abspath(xmf_path)))
    text = xdmf_text(rel, file_contents(h5_path))
    if text is None:
        if os.path.exists(xmf_path):
            os.remove(xmf_path)
        return None
    with open(xmf_path, "w", encoding="utf-8") as f:
        f.write(text)
    return xmf_path
