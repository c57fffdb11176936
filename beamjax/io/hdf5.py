"""The HDF5 results file (layout in docs/scenes.md), written incrementally.

Layout::

    /                      attrs: beamjax_version, jax_version, scene (TOML text), analysis,
                                  precision, compile_seconds, run_seconds, status, message,
                                  results_version
    /time                  (T,)
    /beams/<name>/x        (T, n, 3)
    /beams/<name>/rotation (T, n, 3)
    /beams/<name>/X        (n, 3)
    /energy/kinetic        (T,)        (dynamics)
    /energy/strain         (T,)        /energy/potential (T,)
    /solver/iterations     (T,)        /solver/residual  (T,)
    /joints/<i>/force      (T, n_c)    (scenes with joints)
    /modal/frequencies     (m,)        /modal/shapes     (m, 6 n_nodes)   (modal)
    /restart/...           the solver state after the last finished chunk (static, dynamic):
                           attr-free datasets, ``stored`` the number of stored steps it follows

Every dataset with a step axis is chunked and resizable along T (``maxshape=(None, ...)``).
:meth:`ResultsWriter.append` adds one step (:meth:`ResultsWriter.extend` a block of steps, as a
transient solve delivers them chunk by chunk) to all of them and flushes the file, so a run that stops
(an exception, a solver failure, a killed process) leaves a readable file with every step it
finished; ``status`` is ``"running"`` until :meth:`ResultsWriter.close` sets the final status.
:meth:`ResultsWriter.checkpoint` replaces ``/restart`` after the steps it follows are written, and
:meth:`ResultsWriter.resume` reopens a stopped run's file at its restart.
"""

from __future__ import annotations

import json
import math
import os
from typing import Mapping

import h5py
import numpy as np

from ..results import RESULTS_VERSION, Results
from .xdmf import write_xdmf

__all__ = ["ResultsWriter", "read_results", "describe_file", "dataset_shapes", "write_sweep", "read_sweep",
           "is_sweep_file"]

_CHUNK_BYTES = 1 << 16  # target chunk size along T


def _chunks(shape: tuple, itemsize: int) -> tuple:
    per_step = itemsize * max(1, math.prod(shape))
    return (max(1, min(1024, _CHUNK_BYTES // per_step)),) + tuple(shape)


class ResultsWriter:
    """Writes a results file step by step.

    Args:
        path: the .h5 file to create (overwritten if it exists).
        static: arrays without a step axis, path -> array (``beams/<name>/X``).
        attrs: root attributes (str / float values), e.g. from ``Results.attrs()``; ``status`` is
            set to "running" until :meth:`close`.
        xdmf: also write the ParaView sidecar ``<path stem>.xmf`` on :meth:`close`.

    Use as a context manager: leaving the block through an exception closes the file with status
    "interrupted" and the exception text as message.
    """

    def __init__(self, path, static: Mapping[str, np.ndarray], attrs: Mapping, xdmf: bool = True):
        self.path = os.fspath(path)
        self.xdmf = xdmf
        self.n_steps = 0
        self._step_keys: tuple = ()
        self._file = h5py.File(self.path, "w")
        for key, value in attrs.items():
            self._file.attrs[key] = value
        self._file.attrs["status"] = "running"
        self._file.attrs["results_version"] = RESULTS_VERSION
        for key, value in static.items():
            self._file.create_dataset(key, data=np.asarray(value))
        self._file.flush()

    @classmethod
    def resume(cls, path, attrs: Mapping, xdmf: bool = True):
        """Reopen the file of a stopped run at its restart: ``(writer, restart)``.

        The steps stored after the restart (``/restart/stored`` steps are kept) and the datasets
        a run writes at its end (those without a step axis that are not in ``/restart``'s run's
        static arrays: failure locations) are removed; ``attrs`` are set again, status "running".
        ``restart``: the ``/restart`` datasets (numpy; scalars as Python numbers)."""
        self = cls.__new__(cls)
        self.path, self.xdmf = os.fspath(path), xdmf
        f = self._file = h5py.File(self.path, "r+")
        if "restart" not in f:
            f.close()
            raise ValueError(f"{self.path}: no /restart group: not a resumable run")
        restart = {k: (d[()].item() if d.ndim == 0 and d.dtype.kind in "iub" else d[()])
                   for k, d in f["restart"].items()}
        self.n_steps = int(restart["stored"])
        steps = [k for k, d in _walk(f) if not k.startswith("restart/") and d.maxshape[0] is None]
        for key in steps:
            f[key].resize(self.n_steps, axis=0)
        for key in [k for k, d in _walk(f) if k.startswith("beams/") and "/failure/" in k]:
            del f[key]
        self._step_keys = tuple(steps)
        for key, value in attrs.items():
            f.attrs[key] = value
        f.attrs["status"] = "running"
        f.flush()
        return self, restart

    @property
    def closed(self) -> bool:
        return self._file is None

    def checkpoint(self, restart: Mapping[str, np.ndarray]) -> None:
        """Replace ``/restart`` (a solver's state after its last finished chunk, and ``stored``:
        the number of stored steps written up to it), then flush."""
        f = self._file
        if "restart" in f:
            del f["restart"]
        g = f.create_group("restart")
        for key, value in restart.items():
            g.create_dataset(key, data=np.asarray(value))
        f.flush()

    def datasets(self) -> dict:
        """Every dataset written so far but ``/restart`` (path -> numpy array)."""
        return {key: d[()] for key, d in _walk(self._file) if not key.startswith("restart/")}

    def append(self, step: Mapping[str, np.ndarray]) -> None:
        """Append one step (path -> array without the step axis) to every dataset, then flush."""
        self.extend({key: np.asarray(value)[None] for key, value in step.items()})

    def extend(self, block: Mapping[str, np.ndarray]) -> None:
        """Append a block of steps (path -> array with a leading step axis, the same length for
        every path) to every dataset, then flush. The first block creates the datasets."""
        f = self._file
        if f is None:
            raise ValueError(f"{self.path}: the results file is closed")
        block = {key: np.asarray(value) for key, value in block.items()}
        lengths = {value.shape[0] for value in block.values()}
        if len(lengths) > 1:
            raise ValueError(f"{self.path}: a block of steps needs one length for every dataset, got "
                             + ", ".join(f"{k}: {v.shape[0]}" for k, v in block.items()))
        if self.n_steps == 0 and not self._step_keys:
            for key, value in block.items():
                shape = value.shape[1:]
                f.create_dataset(key, shape=(0,) + shape, maxshape=(None,) + shape,
                                 dtype=value.dtype, chunks=_chunks(shape, value.dtype.itemsize))
            self._step_keys = tuple(block)
        elif set(block) != set(self._step_keys):
            raise ValueError(f"{self.path}: step {self.n_steps} has datasets {sorted(block)}, "
                             f"expected {sorted(self._step_keys)}")
        T = lengths.pop() if lengths else 0
        for key, value in block.items():
            ds = f[key]
            ds.resize(self.n_steps + T, axis=0)
            ds[self.n_steps:] = value
        self.n_steps += T
        f.flush()

    def add(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Write further whole datasets (path -> array), e.g. a static solve's joint forces, which
        the solver returns at its end; then flush."""
        if self._file is None:
            raise ValueError(f"{self.path}: the results file is closed")
        for key, value in arrays.items():
            self._file.create_dataset(key, data=np.asarray(value))
        self._file.flush()

    def close(self, status: str, message: str = "", **attrs) -> None:
        """Set the final ``status``, ``message`` and further attrs (timings), close, write XDMF."""
        if self._file is None:
            return
        self._file.attrs["status"] = status
        self._file.attrs["message"] = message
        for key, value in attrs.items():
            self._file.attrs[key] = value
        self._file.close()
        self._file = None
        if self.xdmf:
            write_xdmf(self.path)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and self._file is not None:
            self.close("interrupted", f"{exc_type.__name__}: {exc}")
        return False


def _walk(group, prefix=""):
    for key, item in group.items():
        path = f"{prefix}{key}"
        if isinstance(item, h5py.Dataset):
            yield path, item
        else:
            yield from _walk(item, path + "/")


def _attr(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_results(path) -> Results:
    """Read a results file into :class:`~beamjax.results.Results` (all datasets by path, but the
    solver's ``/restart`` state)."""
    with h5py.File(os.fspath(path), "r") as f:
        data = {key: ds[()] for key, ds in _walk(f) if not key.startswith("restart/")}
        a = {k: _attr(v) for k, v in f.attrs.items()}
    return Results(
        data=data,
        analysis=a.get("analysis", ""),
        status=a.get("status", ""),
        message=a.get("message", ""),
        precision=a.get("precision", ""),
        version=a.get("beamjax_version", ""),
        jax_version=a.get("jax_version", ""),
        scene=a.get("scene", ""),
        compile_seconds=float(a.get("compile_seconds", math.nan)),
        run_seconds=float(a.get("run_seconds", math.nan)),
        warnings=tuple(json.loads(a.get("warnings", "[]"))),
    )


def read_attrs(path) -> dict:
    """The root attributes of a results file, and ``restart``: whether it has a ``/restart``."""
    with h5py.File(os.fspath(path), "r") as f:
        return {**{k: _attr(v) for k, v in f.attrs.items()}, "restart": "restart" in f}


def describe_file(path) -> dict:
    """What a results file holds: ``{"attrs": {name: value}, "datasets": {path: (shape, dtype)}}``.

    Raises:
        OSError: the file does not exist or is not an HDF5 file.
    """
    with h5py.File(os.fspath(path), "r") as f:
        return {"attrs": {k: _attr(v) for k, v in f.attrs.items()},
                "datasets": {key: (tuple(ds.shape), str(ds.dtype)) for key, ds in _walk(f)}}


def dataset_shapes(path) -> dict:
    """path -> shape of every dataset of an HDF5 file."""
    return {k: shape for k, (shape, _) in describe_file(path)["datasets"].items()}


def write_sweep(path, values: Mapping[str, np.ndarray], data: Mapping[str, np.ndarray],
                attrs: Mapping) -> None:
    """One HDF5 file for a sweep of B designs: ``/sweep/<key path>`` (B, ...) the swept inputs
    (the coordinates; dots of the key path kept in the dataset name), and every results dataset
    of :class:`~beamjax.results.Results` under its usual path with a leading design axis B
    (``/solver/converged`` (B, T) marks each design's converged steps). Root attributes as for
    a results file, plus ``sweep_paths`` (the swept key paths) and ``n_designs``."""
    with h5py.File(path, "w") as f:
        for key, value in attrs.items():
            f.attrs[key] = value
        keys = list(values)
        f.attrs["sweep_paths"] = ",".join(keys)
        f.attrs["n_designs"] = int(next(iter(values.values())).shape[0])
        for key in keys:
            d = f.create_dataset(f"sweep/{key}", data=np.asarray(values[key]))
            d.attrs["coordinate"] = key
        for key, value in data.items():
            f.create_dataset(key, data=np.asarray(value))


def is_sweep_file(path) -> bool:
    """Whether an HDF5 file is a sweep file (:func:`write_sweep`: root attribute ``sweep_paths``).

    Raises:
        OSError: the file does not exist or is not an HDF5 file.
    """
    with h5py.File(os.fspath(path), "r") as f:
        return "sweep_paths" in f.attrs


def read_sweep(path) -> tuple[dict, dict, dict]:
    """Read a sweep file (:func:`write_sweep`): ``(values, data, attrs)`` with ``values`` the swept
    key path -> (B, ...) inputs in the order of ``sweep_paths``, ``data`` every other dataset by
    its results path, (B, ...), and ``attrs`` the root attributes.

    Raises:
        OSError: the file does not exist or is not an HDF5 file.
        ValueError: the file is not a sweep file.
    """
    with h5py.File(os.fspath(path), "r") as f:
        a = {k: _attr(v) for k, v in f.attrs.items()}
        if "sweep_paths" not in a:
            raise ValueError("not a sweep file (no sweep_paths attribute; beamjax sweep -o writes one)")
        paths = [p for p in str(a["sweep_paths"]).split(",") if p]
        values = {p: f["sweep"][p][()] for p in paths}
        data = {key: ds[()] for key, ds in _walk(f) if not key.startswith("sweep/")}
    return values, data, a
