"""A dataset's objects, checked: one manifest entry per mesh of a split.

The meshes come from a ModelNet-layout tree or a listing file (:mod:`pipeline.data.listing`,
which also defines the ids). An entry records the object's id, class name, class index
(position in the sorted class names), split, path relative to ROOT, sha256 and vertex/face
counts, or the reason the mesh cannot be used.

A split's input manifest (``data/manifest/<split>.json``, the ``prepare`` stage's output) is a
:class:`Prepared`: :func:`write_prepared` and :func:`read_prepared` are its only writer and reader.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from ..config import SPLITS
from ..core.errors import DatasetError, MeshError, SourceChangedError
from ..core.fileio import sha256_file
from ..geometry.materials import referenced_files
from ..geometry.meshio import load_mesh, read_bytes
from .listing import Listed, check_id, derive_id, list_tree, read_listing


@dataclass
class Entry:
    object_id: str
    class_name: str
    label: int
    split: str
    path: str  # relative to the dataset root, with forward slashes
    sha256: str
    n_vertices: int | None = None
    n_faces: int | None = None
    error: str | None = None  # why the mesh cannot be used, if it cannot
    files: list | None = None  # the other files it reads (MTL, textures, buffers): [path, sha256], sorted
    up: str | None = None      # the file's up axis when not z (meshio.UP_AXES)

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("files", "up"):
            if not d[k]:
                del d[k]        # a z-up mesh that reads no other file keeps the record it always had
        return d


def content_key(entry: dict | Entry) -> str:
    """What an object's bytes depend on among the inputs: the mesh file's sha256 alone when it
    reads no other file and is +Z up, else the sha256 of it, of every file it reads (its
    ``files``) and its up axis. The
    object cache, a resumed build and a grown dataset key objects by it, so a texture changed
    in place renders that object again."""
    e = entry.to_dict() if isinstance(entry, Entry) else entry
    if not e.get("files") and not e.get("up"):
        return e["sha256"]
    return hashlib.sha256(json.dumps([e["sha256"], e.get("files") or [], e.get("up") or "z"]).encode()).hexdigest()


def side_files(root: Path, path: Path, data: bytes) -> list | None:
    """``[[path relative to root, sha256 or "missing"], ...]`` of the files the mesh at ``path``
    reads besides itself (:func:`pipeline.geometry.materials.referenced_files`), sorted; None for none."""
    out = []
    for name in referenced_files(data, path):
        f = (path.parent / name)
        try:
            rel = f.resolve().relative_to(root.resolve()).as_posix()
        except ValueError:
            rel = f.as_posix()
        try:
            out.append([rel, sha256_file(f)])
        except OSError:
            out.append([rel, "missing"])
    return sorted(out) or None


@dataclass
class Prepared:
    """One split's input: the dataset root (absolute), its class names and its entries."""

    root: Path
    split: str
    classes: list[str]
    entries: list[Entry]

    def sources(self) -> dict[str, str]:
        """{object_id: mesh path relative to the root}."""
        return {e.object_id: e.path for e in self.entries}


def write_prepared(path: str | Path, prepared: Prepared) -> Path:
    """Write a split's input manifest (JSON; the root relative to the file's folder)."""
    from ..core.fileio import write_json

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    root = os.path.relpath(Path(prepared.root).resolve(), path.resolve().parent)
    write_json(path, {"root": Path(root).as_posix(), "split": prepared.split, "classes": prepared.classes,
                      "entries": [e.to_dict() for e in prepared.entries]})
    return path


def read_prepared(path: str | Path) -> Prepared:
    """A split's input manifest; a missing file or a malformed one is a :class:`DatasetError`."""
    import json

    path = Path(path)
    try:
        m = json.loads(path.read_text())
        root = Path(m["root"])
        entries = [Entry(**e) for e in m["entries"]]
        root = root if root.is_absolute() else (path.resolve().parent / root).resolve()
        return Prepared(root, m["split"], m["classes"], entries)
    except FileNotFoundError:
        raise DatasetError(f"{path}: no input manifest (run `more-data prepare` or the prepare stage)") from None
    except (ValueError, KeyError, TypeError) as e:
        raise DatasetError(f"{path}: not an input manifest ({type(e).__name__}: {e})") from None


def prepare(root: str | Path, out: str | Path, jobs: int = 0, progress: bool = True, log=print,
            listing: str | Path | None = None, up: str = "z") -> list[Path]:
    """Scan every split of ``root`` (or of ``listing``, a file under it) and write
    ``out/<split>.json``; entries of an earlier manifest whose file is unchanged (same path
    and sha256) are reused, not re-read."""
    listed = read_listing(root, Path(root) / listing) if listing else None
    paths = []
    for split in SPLITS:
        mpath = Path(out) / f"{split}.json"
        previous = [e.to_dict() for e in read_prepared(mpath).entries] if mpath.is_file() else None
        classes, entries = scan(root, split, jobs=jobs or -1, previous=previous, progress=progress, listed=listed,
                                up=up)
        paths.append(write_prepared(mpath, Prepared(Path(root), split, classes, entries)))
        bad = sum(1 for e in entries if e.error)
        log(f"{split}: {len(entries)} files, {bad} unusable, {len(classes)} classes -> {mpath}")
    return paths


def describe(root: Path, item: Listed, classes: list[str], previous: dict | None = None, up: str = "z") -> Entry:
    """Manifest entry of one mesh; a previous entry with the same path and sha256 is reused.
    ``up``: the dataset's up axis, for a mesh whose listing row names none."""
    base = dict(object_id=item.object_id, class_name=item.class_name, label=classes.index(item.class_name),
                split=item.split, path=item.path, up=None if (item.up or up) == "z" else (item.up or up))
    path = root / item.path
    try:
        item.path.encode("utf-8")
    except UnicodeEncodeError:
        safe = item.path.encode("utf-8", "surrogateescape").decode("utf-8", "replace")
        base.update(object_id=derive_id(safe, item.class_name, item.split), path=safe)
        return Entry(**base, sha256="", error="file name is not valid UTF-8")
    try:
        digest = sha256_file(path)
    except OSError as e:
        return Entry(**base, sha256="", error=f"cannot read file: {e.strerror or e}")
    except Exception as e:  # never let one file stop a scan of thousands
        return Entry(**base, sha256="", error=f"cannot read file: {type(e).__name__}: {e}")
    try:
        files = side_files(root, path, read_bytes(path)) if path.suffix.lower() in (".obj", ".gltf", ".glb") else None
    except OSError as e:
        return Entry(**base, sha256="", error=f"cannot read file: {e.strerror or e}")
    if previous and previous.get("sha256") == digest and previous.get("path") == item.path:
        keep = {k: previous.get(k) for k in ("n_vertices", "n_faces", "error")}
        return Entry(**base, sha256=digest, **keep, files=files)
    try:
        v, f = load_mesh(path)
        return Entry(**base, sha256=digest, n_vertices=len(v), n_faces=len(f), files=files)
    except MeshError as e:
        return Entry(**base, sha256=digest, error=e.reason, files=files)


def tree_items(root: Path, split: str) -> tuple[list[str], list[Listed]]:
    """``(classes, meshes)`` of a ModelNet-layout split, ids by :func:`derive_id` (the stem).
    An id that is not safe (:func:`check_id`) makes a listed item whose entry is rejected."""
    classes, files = list_tree(root, split)
    items = []
    for f in files:
        rel = f.relative_to(root).as_posix()
        items.append(Listed(rel, f.parent.parent.name, split, derive_id(rel, f.parent.parent.name, split)))
    return classes, items


def scan(root: str | Path, split: str, jobs: int = 1, previous: list[dict] | None = None,
         progress: bool = False, listed: dict[str, list[Listed]] | None = None,
         up: str = "z") -> tuple[list[str], list[Entry]]:
    """``(classes, entries)`` of one split, from the ModelNet tree under ``root`` or from
    ``listed`` (:func:`pipeline.data.listing.read_listing`); unusable meshes carry ``error``.
    ``up``: the meshes' up axis (``dataset.up``; a listing row's ``up`` wins).

    In a tree, duplicate object ids within a split (or unsafe ones) are an error of the
    dataset, reported on the entry (a listing refuses them outright).
    """
    from joblib import Parallel, delayed
    from tqdm.auto import tqdm

    root = Path(root)
    if listed is None:
        classes, items = tree_items(root, split)
    else:
        classes, items = sorted({m.class_name for ms in listed.values() for m in ms}), listed[split]
    prev = {e["path"]: e for e in (previous or [])}
    it = Parallel(n_jobs=jobs, return_as="generator")(
        delayed(describe)(root, m, classes, prev.get(m.path), up) for m in items)
    entries = list(tqdm(it, total=len(items), desc=f"scan {split}", unit="file", disable=not progress or None))
    seen: dict[str, str] = {}
    for e in entries:
        try:
            check_id(e.object_id, e.path)
        except DatasetError as err:
            e.error = e.error or str(err)
            continue
        if e.object_id in seen:
            e.error = e.error or f"duplicate object id {e.object_id!r} (also {seen[e.object_id]})"
        else:
            seen[e.object_id] = e.path
    return classes, entries


def safe_join(root: str | Path, rel: str) -> Path:
    """``root / rel`` for a manifest path, refusing absolute paths and ``..`` escapes."""
    if os.path.isabs(rel) or any(part == ".." for part in Path(rel).parts):
        raise DatasetError(f"manifest path {rel!r} is not relative to the dataset root")
    return Path(root) / rel


def read_manifest_mesh(root: str | Path, rel: str, sha256: str, data: bytes | None = None,
                       appearance: bool = False, up: str | None = None, strict: bool = False):
    """The mesh a manifest entry names, as it was when the manifest was made:
    ``(path, vertices (V,3) float64, faces (F,3) int64)`` of ``root / rel`` (see :func:`safe_join`),
    with ``appearance`` also its colour (:func:`pipeline.geometry.meshio.load_mesh`, ``strict``
    as there).

    ``up``: the entry's up axis (None: z). ``data``: the file's bytes when already read (textures
    are still read beside the file). Raises :class:`SourceChangedError` when the
    bytes' sha256 is not ``sha256`` (the file changed since), :class:`MeshError` naming the file
    when it cannot be read or parsed.
    """
    path = safe_join(root, rel)
    data = read_bytes(path) if data is None else data
    if hashlib.sha256(data).hexdigest() != sha256:
        raise SourceChangedError(f"{path}: the mesh changed since the manifest was made (sha256 differs; "
                                 f"run the prepare stage again)")
    if appearance:
        return (path, *load_mesh(path, data, appearance=True, up=up or "z", strict=strict))
    v, f = load_mesh(path, data, up=up or "z")
    return path, v, f
