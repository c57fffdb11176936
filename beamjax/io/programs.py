"""Files of ahead-of-time solver programs: the `jax.export` artifacts that
``beamjax._config.program_store`` looks up, one file per key.

A run of a scene whose programs are stored skips tracing and lowering them (seconds per process);
with JAX's persistent compilation cache beside it, it skips compiling them too.
"""

from __future__ import annotations

import os
import tempfile

__all__ = ["ProgramStore"]


class ProgramStore:
    """Artifacts in ``directory/<key>.jaxprog``.

    Reading or writing errors are not raised: a missing, unreadable or unwritable file is a
    miss, and the program is traced and compiled as without a store. Files are written whole
    (a temporary file renamed into place), so a concurrent reader sees a complete file or none.
    """

    def __init__(self, directory):
        self.directory = os.fspath(directory)

    def _path(self, key: str) -> str:
        return os.path.join(self.directory, f"{key}.jaxprog")

    def get(self, key: str):
        """The stored bytes of ``key``, or None."""
        try:
            with open(self._path(key), "rb") as f:
                return f.read()
        except OSError:
            return None

    def put(self, key: str, blob: bytes) -> None:
        """Store ``blob`` under ``key`` (nothing happens where the directory is not writable)."""
        tmp = None
        try:
            os.makedirs(self.directory, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.directory, suffix=".tmp")
            with os.fdopen(fd, "wb") as f:
                f.write(blob)
            os.replace(tmp, self._path(key))
        except OSError:
            if tmp is not None and os.path.exists(tmp):
                os.remove(tmp)
