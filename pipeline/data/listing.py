"""Which meshes make a dataset, from a folder tree or from a listing file, and their ids.

Two inputs, one result (a list of :class:`Listed` per split, sorted by class then path):

* the ModelNet layout ``ROOT/<class>/<split>/<name>.<ext>`` (:func:`list_tree`);
* a listing (:func:`read_listing`): a CSV file with a header, or JSON Lines, with the
  columns ``path`` (relative to ROOT), ``class`` (any text), ``split`` (``train`` or
  ``test``) and optionally ``object_id``.

**Ids.** Without an ``object_id``, an object's id is its path relative to ROOT without the
file extension, with every directory named as its class or its split left out
(:func:`derive_id`): ``chair/train/chair_0001.off`` -> ``chair_0001`` (so a ModelNet tree and
its listing give the same ids), ``03001627/1a6f…/models/model_normalized.obj`` ->
``03001627/1a6f…/models/model_normalized``. The rule looks at one path only, so adding a
mesh never changes another's id. An id is a file and tar member name downstream: one with
a ``..`` or empty part, a leading ``/``, a backslash, or a control character is refused
(:func:`check_id`), and so is a path that leaves ROOT.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..config import SPLITS
from ..core.errors import DatasetError

MESH_EXTENSIONS = (".off", ".obj", ".ply", ".stl", ".glb", ".gltf", ".3mf", ".dae", ".zae", ".3dxml", ".xaml", ".ctm")
from ..geometry.meshio import UP_AXES  # noqa: E402

LISTING_COLUMNS = ("path", "class", "split")   # and, optionally, object_id and up (z or y)


@dataclass(frozen=True)
class Listed:
    """One mesh of a split: its path relative to ROOT (forward slashes), class and id."""

    path: str
    class_name: str
    split: str
    object_id: str
    up: str | None = None   # the mesh file's up axis when its row says (z or y); None: the dataset's


def derive_id(path: str, class_name: str, split: str) -> str:
    """The id of a mesh without one: its ROOT-relative path without the extension, leaving
    out the directories named as its class or its split."""
    parts = PurePosixPath(path).with_suffix("").parts
    return "/".join([p for p in parts[:-1] if p not in (class_name, split)] + [parts[-1]])


def check_id(object_id: str, where: str) -> str:
    """``object_id`` if it is safe as a file name part, else a :class:`DatasetError` naming ``where``."""
    bad = next((c for c in object_id if ord(c) < 32 or ord(c) == 127), None)
    why = ("is empty" if not object_id else
           f"holds the control character {bad!r}" if bad is not None else
           "starts with '/'" if object_id.startswith("/") else
           "holds a backslash" if "\\" in object_id else
           "has an empty or '..' part" if any(p in ("", ".", "..") for p in object_id.split("/")) else None)
    if why:
        raise DatasetError(f"{where}: object id {object_id!r} {why} (ids become file names)")
    return object_id


def check_path(root: Path, rel: str, where: str) -> str:
    """``rel`` (a ROOT-relative path from a listing) with forward slashes, if it stays inside
    ROOT and names an existing file; else a :class:`DatasetError` naming ``where``."""
    rel = rel.replace("\\", "/")
    if not rel or rel.startswith("/") or os.path.isabs(rel) or ".." in PurePosixPath(rel).parts:
        raise DatasetError(f"{where}: path {rel!r} leaves the dataset root {root}")
    full = (root / rel).resolve()
    if not full.is_relative_to(root.resolve()):
        raise DatasetError(f"{where}: path {rel!r} leaves the dataset root {root} (through a link)")
    if not full.is_file():
        raise DatasetError(f"{where}: {rel}: no such file under {root}")
    return rel


def _rows(listing: Path):
    """``(line number, {column: text})`` of a CSV (with a header) or JSON Lines listing."""
    try:
        text = listing.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise DatasetError(f"{listing}: no such listing") from None
    except UnicodeDecodeError as e:
        raise DatasetError(f"{listing}: not UTF-8 text ({e})") from None
    if listing.suffix.lower() in (".jsonl", ".ndjson"):
        for n, line in enumerate(text.splitlines(), 1):
            if line.strip():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError as e:
                    raise DatasetError(f"{listing}:{n}: not a JSON object ({e.msg})") from None
                if not isinstance(row, dict):
                    raise DatasetError(f"{listing}:{n}: not a JSON object")
                yield n, {k: "" if v is None else str(v) for k, v in row.items()}
        return
    reader = csv.DictReader(text.splitlines())
    missing = [c for c in LISTING_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise DatasetError(f"{listing}: the header lacks the column(s) {', '.join(missing)} "
                           f"(a listing has path, class, split and optionally object_id and up)")
    for row in reader:
        yield reader.line_num, {k: (v or "") for k, v in row.items() if k is not None}


def read_listing(root: str | Path, listing: str | Path) -> dict[str, list[Listed]]:
    """{split: meshes sorted by class then path} of a listing; any bad row is a
    :class:`DatasetError` naming the file and line (a missing file, a path that leaves
    ROOT, an unknown split, an empty class, a duplicate or unsafe id)."""
    root, listing = Path(root), Path(listing)
    out: dict[str, list[Listed]] = {s: [] for s in SPLITS}
    seen: dict[tuple[str, str], str] = {}
    for n, row in _rows(listing):
        where = f"{listing}:{n}"
        missing = [c for c in LISTING_COLUMNS if c not in row]
        if missing:
            raise DatasetError(f"{where}: no {', '.join(missing)}")
        split, cls = row["split"].strip(), row["class"].strip()
        if split not in SPLITS:
            raise DatasetError(f"{where}: unknown split {split!r}; choose from {', '.join(SPLITS)}")
        if not cls:
            raise DatasetError(f"{where}: empty class")
        path = check_path(root, row["path"].strip(), where)
        oid = check_id(row.get("object_id", "").strip() or derive_id(path, cls, split), where)
        if (split, oid) in seen:
            raise DatasetError(f"{where}: object id {oid!r} of {path} is also the id of {seen[split, oid]} "
                               f"in the {split} split (ids must be unique; give an object_id column)")
        seen[split, oid] = path
        up = row.get("up", "").strip().lower() or None
        if up not in (None, *UP_AXES):
            raise DatasetError(f"{where}: unknown up axis {up!r}; choose from {', '.join(UP_AXES)}")
        out[split].append(Listed(path, cls, split, oid, up))
    for items in out.values():
        items.sort(key=lambda m: (m.class_name, m.path))
    return out


def find_classes(root: str | Path) -> list[str]:
    """Sorted class folder names of a ModelNet-layout root (folders holding a split folder)."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: dataset root is not a folder")
    classes = sorted(d.name for d in root.iterdir()
                     if d.is_dir() and any((d / s).is_dir() for s in SPLITS))
    if not classes:
        raise DatasetError(f"{root}: no <class>/<train|test>/ folders found (ModelNet layout expected; "
                           f"other layouts: dataset.listing)")
    return classes


def list_split(root: str | Path, split: str, classes: list[str] | None = None) -> list[Path]:
    """Mesh files of one split of a ModelNet-layout root, sorted by class then file name."""
    root = Path(root)
    if split not in SPLITS:
        raise DatasetError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
    classes = classes if classes is not None else find_classes(root)
    files = []
    for c in classes:
        d = root / c / split
        if d.is_dir():
            files += sorted((p for p in d.iterdir() if p.suffix.lower() in MESH_EXTENSIONS),
                            key=lambda p: p.name)
    return files


def list_tree(root: str | Path, split: str) -> tuple[list[str], list[Path]]:
    """``(classes, files)`` of a ModelNet-layout split."""
    classes = find_classes(root)
    return classes, list_split(root, split, classes)
