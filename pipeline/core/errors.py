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


class SourceChangedError(DatasetError):
    """A mesh file whose bytes no longer match the sha256 its manifest entry recorded."""


class DiskFullError(DatasetError):
    """No space left on the device (or quota) while writing ``path``.

    ``written``: bytes of the file written before the write failed (removed again);
    ``free``: bytes free on its file system afterwards; ``need``: an estimate of the
    bytes the whole job still needs, and ``folder`` the job's output folder, when the
    caller knows them.
    """

    def __init__(self, path: str | Path, written: int, free: int, need: int | None = None,
                 folder: str | Path | None = None):
        self.path, self.written, self.free, self.need = Path(path), written, free, need
        self.folder = Path(folder) if folder is not None else self.path.parent
        try:
            name = self.path.relative_to(self.folder)
        except ValueError:
            name = self.path
        mb = lambda n: f"{n / 1e6:.1f} MB"  # noqa: E731
        msg = (f"{self.folder}: no space left on the device while writing {name} "
               f"({mb(written)} written before it filled, {mb(free)} free now)")
        if need is not None:
            msg += f"; about {mb(need)} more are needed to finish"
        super().__init__(msg + ". Everything finished so far is kept: free space and run it again to resume.")

    def needing(self, need: int, folder: str | Path) -> "DiskFullError":
        """The same error with the job's estimate of the space it needs and its folder."""
        return DiskFullError(self.path, self.written, self.free, need, folder)
