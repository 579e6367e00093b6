"""Object storage as the output of a build: any fsspec URL (``s3://``, ``gs://``, ``az://``,
``memory://``…).

A split is built as any build, in a local staging folder (which holds the resume state
and the split's lock), and every shard is uploaded as soon as it is written (or, with
``render.write_shards: workers``, each worker writes its shards to the store itself); the split's card and its
``manifest.json`` go last, so a split in the store is finished exactly when its manifest is
there, as on a disk, and a build that will rewrite a shard first removes the old manifest.
A killed build resumes: a shard the store holds with this build's metadata and size is kept
(shards are deterministic, so that is the right file; a cut-off upload has another size).
Reading a split back from a store (``verify``, ``card``, ``export``) works on a local copy
(:func:`fetch`). Credentials and endpoints are the filesystem's own settings (for S3:
``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``, ``AWS_ENDPOINT_URL`` or
``FSSPEC_S3_ENDPOINT_URL``).

A store that fails for a while (503 SlowDown, a reset connection, a stalled or cut-off
response) is retried with backoff by the filesystem (for S3: s3fs tries each call 5 times,
each try botocore's own attempts; timeouts: ``read_timeout`` 15 s, ``connect_timeout`` 5 s;
botocore's settings through fsspec's configuration, e.g.
``FSSPEC_S3_CONFIG_KWARGS='{"read_timeout": 30, "retries": {"max_attempts": 10}}'``). An upload is one
PUT, or a multipart upload that is completed or aborted, so no object is ever half there
under its name. When the faults outlast the retries, the build stops with a
:class:`DatasetError` naming the store's object and what failed; the finished shards stay,
and a rerun keeps them.
"""

from __future__ import annotations

import contextlib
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
    """One split's folder in a store (``url``): uploads to it, and what it already holds."""

    def __init__(self, url: str):
        self.url = url.rstrip("/")
        self.fs, self.path = open_store(self.url)
        self.fs.invalidate_cache(self.path)   # listings cached by this process may predate other writers
        self.sent = 0

    def put(self, local: Path) -> None:
        """Upload ``local`` under its name, unless it is a shard the store already holds
        (:meth:`holds`)."""
        remote = f"{self.path}/{local.name}"
        with self.failing(local.name, "upload failed"):
            if self.holds(local):
                return
            self.fs.put_file(str(local), remote)
        self.sent += 1

    @contextlib.contextmanager
    def failing(self, name: str, what: str):
        """Any error of the store inside the block (after the filesystem's own retries) as a
        :class:`DatasetError` naming the object: ``URL/name: what: reason``."""
        try:
            yield
        except DatasetError:
            raise
        except FileNotFoundError:
            raise
        except Exception as e:   # OSError, botocore's and aiohttp's own errors, timeouts
            raise DatasetError(f"{self.url}/{name}: {what}: {type(e).__name__}: {e}") from None

    def holds(self, local: Path) -> bool:
        """Whether the store has the shard ``local`` already: a file of its name and size,
        written with the same metadata (config and inputs; shards are deterministic, so that
        is the same file). A cut-off or another build's file is not it; nor is any file but a shard."""
        from .shards import read_shard_meta

        name = local.name
        if not name.startswith(("objects-", "views-")):
            return False
        try:
            if self.fs.info(f"{self.path}/{name}")["size"] != local.stat().st_size:
                return False
        except FileNotFoundError:
            return False
        mine = read_shard_meta(local)
        return mine is not None and self.shard_meta(name) == mine

    def shard_meta(self, name: str) -> dict | None:
        """The metadata of the store's shard ``name`` (None: not there, or unreadable); reads
        only the file's footer."""
        from .shards import read_shard_meta

        return read_shard_meta(f"{self.path}/{name}", opener=lambda p: self.fs.open(p, "rb"))

    def sha256(self, name: str) -> str:
        """Hex sha256 of the store's file ``name``, streamed."""
        h = hashlib.sha256()
        with self.fs.open(f"{self.path}/{name}", "rb") as f:
            while b := f.read(1 << 22):
                h.update(b)
        return h.hexdigest()

    def retire(self) -> None:
        """Remove the split's manifest from the store (before any of its shards is rewritten:
        a split without a manifest is unfinished, and says so)."""
        remote = f"{self.path}/manifest.json"
        with self.failing("manifest.json", "cannot remove the old manifest"):
            self.fs.invalidate_cache(self.path)
            if self.fs.exists(remote):
                self.fs.rm_file(remote)

    def finish(self, staged: Path, manifest: dict) -> None:
        """Every shard of ``manifest`` staged here (those not yet in the store; shards the
        workers wrote are there already), the card, then the manifest."""
        staged_shards = [staged / n for s in manifest["shards"] for n in (s["objects"], s["views"])]
        pending = [p for p in staged_shards if p.is_file() and not self.holds(p)]
        if pending:
            self.retire()
        for p in pending:
            self.put(p)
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
