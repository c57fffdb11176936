"""``python -m beamjax.scene``: print the scene reference (``docs/scenes.md``)."""

from .schema import markdown

print(markdown(), end="")
