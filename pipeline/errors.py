"""Typed errors raised by the data path."""

from __future__ import annotations

from pathlib import Path


class MeshError(ValueError):
    """A mesh that cannot be used, with the file it came from and why.

    ``str(err)`` reads ``"<path>: <reason>"``; ``err.path`` and ``err.reason``
    hold the parts so callers (the manifest's rejects) can store them apart.
    """

    def __init__(self, path: str | Path | None, reason: str):
        self.path = None if path is None else str(path)
        self.reason = reason
        super().__init__(f"{self.path or '<mesh>'}: {reason}")


class DatasetError(ValueError):
    """A dataset folder, manifest or shard set that is not what it should be."""
