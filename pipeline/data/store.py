"""Object storage as the output of a build: any fsspec URL (``s3://``, ``gs://``, ``az://``,
``memory://``…).

A split is built as any build, in a local staging folder (which holds the resume state
and the split's lock), and every shard is uploaded as soon as it is written; the split's
card and its ``manifest.json`` go last, so a split in the store is finished exactly when its
manifest is there, as on a disk. A killed build resumes from its staging folder, and the
upload skips the files the store already holds with the same size (shards are deterministic,
so a file of the right name and size is the right file; a cut-off upload has another size).
Reading a split back from a store (``verify``, ``card``, ``export``) works on a local copy
(:func:`fetch`). Credentials and endpoints are the filesystem's own settings (for S3:
``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``, ``AWS_ENDPOINT_URL`` or
``FSSPEC_S3_ENDPOINT_URL``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from ..core.errors import DatasetError


def is_url(path) -> bool:
    """Whether ``path`` names a store (``scheme://…``, not ``file://``) rather than a local folder."""
    text = str(path)
    return "://" in text and not text.startswith("file://")


def open_store(url: str):
    """``(filesystem, path)`` of a store URL; a missing fsspec backend is a clear error."""
    import fsspec

    try:
        return fsspec.core.url_to_fs(url)
    except (ImportError, ValueError) as e:
        raise DatasetError(f"{url}: cannot open this store ({e}); for s3:// install s3fs") from None


def staging_dir(url: str, root: str | Path = ".cache/staging") -> Path:
    """The local folder a build for ``url`` is staged in (one per URL)."""
    return Path(root) / hashlib.sha256(url.rstrip("/").encode()).hexdigest()[:16]


class SplitUpload:
    """Uploads of one split's files to ``url`` (the split's folder in the store)."""

    def __init__(self, url: str):
        self.url = url.rstrip("/")
        self.fs, self.path = open_store(self.url)
        self.sent = 0

    def put(self, local: Path) -> None:
        """Upload ``local`` under its name, unless the store holds a file of that name and size."""
        remote = f"{self.path}/{local.name}"
        try:
            if self.fs.exists(remote) and self.fs.size(remote) == local.stat().st_size:
                return
            self.fs.put_file(str(local), remote)
        except OSError as e:
            raise DatasetError(f"{self.url}/{local.name}: upload failed: {e}") from None
        self.sent += 1

    def finish(self, staged: Path, manifest: dict) -> None:
        """Every shard of ``manifest`` (those not yet there), the card, then the manifest."""
        for s in manifest["shards"]:
            self.put(staged / s["views"])
            self.put(staged / s["objects"])
        if (staged / "README.md").is_file():
            self.put(staged / "README.md")
        self.put(staged / "manifest.json")


def fetch(url: str, local: str | Path) -> Path:
    """A local copy of a store folder (a split, or a folder of splits): every file under it."""
    fs, path = open_store(url)
    local = Path(local)
    if not fs.exists(path):
        raise DatasetError(f"{url}: nothing there")
    fs.get(path.rstrip("/") + "/", str(local), recursive=True)
    return local


def put_folder(local: Path, url: str, last: str = "manifest.json") -> None:
    """Upload every file of ``local`` to ``url``, ``last`` after all the others."""
    up = SplitUpload(url)
    files = [p for p in Path(local).iterdir() if p.is_file() and not p.name.startswith(".")]
    for p in sorted(files, key=lambda p: (p.name == last, p.name)):
        up.put(p)


def root_card(url: str) -> str:
    """Write the dataset card of every finished split under a store folder (``URL/README.md``)."""
    import tempfile

    from .card import write_root_card

    with tempfile.TemporaryDirectory() as tmp:
        local = fetch(url, Path(tmp) / "copy")
        SplitUpload(url).put(write_root_card(local))
    return url.rstrip("/") + "/README.md"
