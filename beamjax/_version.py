"""The version of beamjax (one place: the package root, api and cli import it from here)."""

__version__ = "0.1.0"
