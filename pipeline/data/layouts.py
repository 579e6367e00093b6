"""Exports of a built split in the layouts other training code reads unchanged
(``more-data export --format FORMAT``; docs/consumers.md).

* ``mvcnn``: ``ROOT/<class>/<split>/<object>_<channel>_vNNN.png``, the 12 views of a
  ``circle-12`` build, v001 = azimuth 0°, then 30°, 60°… counter-clockwise about +Z, the
  views of an object consecutive in sorted order (``mvcnn_pytorch``'s
  ``MultiviewImgDataset`` and, for ``shaded``, ``SingleImgDataset``, which globs ``*shaded*.png``).
* ``viewgcn``: the same tree with the 20 views of a ``dodecahedron-20`` build, in
  :data:`ROTATIONNET_VERTICES` order (View-GCN's graph is built on that list).
* ``rotationnet``: ``ROOT/<train|test>/<class>/<object>_NNN.png`` (torchvision's
  ``ImageFolder``; ``ROOT/val`` links to ``test``), NNN = 001…020 in :data:`ROTATIONNET_VERTICES`
  order, the order its case-2 table of view permutations (``vcand_case2.npy``) assumes.
* ``nerf``: ``ROOT/<split>/<object>/`` with ``images/NNNN.png`` (RGBA, alpha = the object;
  the ``rgb`` channel when the build has it, else ``shaded``, unless another is asked for),
  optional ``depth/NNNN.png`` (16-bit z-depth, ``z = value * depth_unit_scale_factor``
  object units, 0 = background) and ``masks/NNNN.png``, a ``transforms.json``
  (nerfstudio, instant-ngp: ``fl_x fl_y cx cy w h camera_angle_x``, per frame ``file_path``,
  camera-to-world ``transform_matrix`` in OpenGL's frame, ``depth_file_path``, ``mask_path``)
  and ``transforms_{train,val,test}.json`` (the Blender-synthetic loaders: ``file_path``
  without extension; every 8th frame held out for val and test, the rest train). The
  frames are in the build's unit cube; ``more_data`` in ``transforms.json`` gives the
  object and its ``source_to_unit`` (4 × 4, row-major: ``unit = M @ (file point, 1)``, so
  ``file point = inverse(M) @ (unit, 1)``; with the older ``norm_scale``, ``norm_offset``).
* ``points``: ``ROOT/<class>/<name>.txt``, rows ``x,y,z,nx,ny,nz`` (``%.6f``) of points
  sampled on the normalized mesh (the unit cube of the build): the build's ``points``
  column when it has one (and the count asked for is its count, the seed 0), else sampled
  from the source meshes the same way (:func:`pipeline.data.process.surface_points`), with
  ``modelnetN_shape_names.txt``, ``modelnetN_<split>.txt`` (the ``modelnet40_normal_resampled``
  layout of PointNet++ and its forks); ``<name>`` is the object id when it reads
  ``<class>_<token>`` (their loaders take the class from the name), else ``<class>_<sha8>``,
  listed in ``names-<split>.csv``. Sampling needs the source meshes (``root``); each is
  checked against its ``source_sha256``.

Every export is deterministic, parallel over the split's shards (joblib), resumable (a
record per finished shard in ``ROOT/.export-<split>/``; a rerun keeps the shards whose files
are there with their hashes) and atomic per file; ``ROOT/export-<split>.json``, written last,
lists every file with its sha256. A request the build cannot serve (a rig or channel it
lacks) is refused before anything is written, naming what to rebuild with.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import DatasetError
from ..core.fileio import atomic_write, atomic_write_bytes, sha256_file, write_json
from .export import _png, shard_objects
from .shards import SplitReader, source_to_unit

LAYOUT_SCHEMA = 1
DEFAULT_POINTS = 10_000    # points per object of a points export of a build without a points column

# RotationNet's case-2 vertex order (generate_case2_rotation_candidates.m), which View-GCN's
# graph uses too: the dodecahedron's vertices as listed there, not normalized.
_PHI = (1 + math.sqrt(5)) / 2
ROTATIONNET_VERTICES = np.array(
    [(1, 1, 1), (1, 1, -1), (1, -1, 1), (1, -1, -1), (-1, 1, 1), (-1, 1, -1), (-1, -1, 1), (-1, -1, -1),
     (0, 1 / _PHI, _PHI), (0, 1 / _PHI, -_PHI), (0, -1 / _PHI, _PHI), (0, -1 / _PHI, -_PHI),
     (_PHI, 0, 1 / _PHI), (_PHI, 0, -1 / _PHI), (-_PHI, 0, 1 / _PHI), (-_PHI, 0, -1 / _PHI),
     (1 / _PHI, _PHI, 0), (-1 / _PHI, _PHI, 0), (1 / _PHI, -_PHI, 0), (-1 / _PHI, -_PHI, 0)], np.float64)


def rotationnet_order() -> np.ndarray:
    """(20,) our ``dodecahedron-20`` view index of each RotationNet vertex, in its order:
    file k of a ``rotationnet``/``viewgcn`` export is our view ``rotationnet_order()[k]``."""
    from ..geometry.rig import dodecahedron_vertices

    ours = dodecahedron_vertices()
    theirs = ROTATIONNET_VERTICES / np.linalg.norm(ROTATIONNET_VERTICES, axis=1, keepdims=True)
    match = np.argmax(theirs @ ours.T, axis=1)
    assert len(set(match.tolist())) == 20 and np.allclose(ours[match], theirs)
    return match


@dataclass(frozen=True)
class Layout:
    """What a format needs of the build (``rig`` None: any) and whether it writes images."""

    name: str
    rig: str | None
    images: bool = True


FORMATS = {"mvcnn": Layout("mvcnn", "circle-12"), "viewgcn": Layout("viewgcn", "dodecahedron-20"),
           "rotationnet": Layout("rotationnet", "dodecahedron-20"), "nerf": Layout("nerf", None),
           "points": Layout("points", None, images=False)}


@dataclass(frozen=True)
class ExportRequest:
    """One export: the format, the channel its images show (None: :meth:`for_build` picks
    ``rgb`` for ``nerf`` when the build has it, else ``shaded``), and for ``points`` the source
    meshes' root, the number of points (None: the build's ``points`` column, else
    :data:`DEFAULT_POINTS`) and the sampling seed (with the mesh's sha256)."""

    format: str
    channel: str | None = None
    root: str | None = None
    n_points: int | None = None
    seed: int = 0
    nerf_depth: bool = True
    nerf_mask: bool = True

    def for_build(self, reader: SplitReader) -> "ExportRequest":
        """This request with its channel chosen: as asked, else ``rgb`` for a ``nerf`` export
        of a build that has it (NeRF tools fit colour), else ``shaded``."""
        if self.channel is not None:
            return self
        from dataclasses import replace

        return replace(self, channel="rgb" if self.format == "nerf" and "rgb" in reader.channels else "shaded")

    def key(self, reader: SplitReader) -> dict:
        """What the export's bytes depend on (a rerun with another key starts over)."""
        d = {"schema": LAYOUT_SCHEMA, "format": self.format, "split_config": reader.manifest["config"]}
        if self.format == "points":
            d.update(n_points=self.points_per_object(reader), seed=self.seed)
        else:
            d["channel"] = self.channel
        if self.format == "nerf":
            d.update(depth=self.nerf_depth, mask=self.nerf_mask)
        return d

    def points_per_object(self, reader: SplitReader) -> int:
        """Points per object of a ``points`` export: as asked, else the build's column's, else :data:`DEFAULT_POINTS`."""
        return self.n_points or reader.points or DEFAULT_POINTS

    def from_column(self, reader: SplitReader) -> bool:
        """Whether the ``points`` export copies the build's ``points`` column (else it samples the meshes)."""
        return bool(reader.points) and self.points_per_object(reader) == reader.points and self.seed == 0


def check_request(reader: SplitReader, req: ExportRequest) -> None:
    """A :class:`DatasetError` (before anything is written) unless ``reader``'s build can
    give ``req``: the rig its format reads, the channel asked for (for ``nerf``, metric
    depth and mask when asked for), the meshes for ``points``."""
    where = reader.path
    if req.format not in FORMATS:
        raise DatasetError(f"unknown export format {req.format!r}: one of {', '.join(FORMATS)} (or wds)")
    lay = FORMATS[req.format]
    if lay.rig and reader.rig.rig != lay.rig:
        raise DatasetError(f"{where}: the {req.format} format reads the {lay.rig} rig, and this split was rendered "
                           f"with views.rig: {reader.rig.rig}; rebuild it with --rig {lay.rig}")
    need = [req.channel] if lay.images else []
    if req.format == "nerf":
        need += [c for c, on in (("metric_depth", req.nerf_depth), ("mask", req.nerf_mask)) if on]
    missing = [c for c in need if c not in reader.channels]
    if missing:
        more = " ".join(f"--channel {c}" for c in missing)
        raise DatasetError(f"{where}: the {req.format} export needs the channel(s) {', '.join(missing)}, and this "
                           f"split holds {', '.join(reader.channels)}; rebuild it with {more}"
                           + (" (or export without them: --no-depth / --no-mask)" if req.format == "nerf" else ""))
    if req.format == "points":
        if req.n_points is not None and req.n_points < 1:
            raise DatasetError(f"points per object must be at least 1, not {req.n_points}")
        if not req.from_column(reader) and (not req.root or not Path(req.root).is_dir()):
            held = f"holds {reader.points} points per object" if reader.points else "has no points column"
            raise DatasetError(f"{where}: this split {held}, so the points export samples the source meshes: give "
                               f"their dataset root (--root), not {req.root!r}, or rebuild with render.points: "
                               f"{req.points_per_object(reader)}")


# ---------------------------------------------------------------- one shard
def point_name(object_id: str, class_name: str) -> str:
    """The file stem of an object in the ``points`` layout: its id when it is
    ``<class>_<token without _>`` (the loaders take the class from it), else ``<class>_<sha8>``."""
    if re.fullmatch(re.escape(class_name) + r"_[^_/\\]+", object_id):
        return object_id
    return f"{class_name}_{hashlib.sha256(object_id.encode()).hexdigest()[:8]}"


def _decode(png) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png))) if isinstance(png, bytes) else np.asarray(png)


def _rgba(image: np.ndarray, alpha: np.ndarray) -> bytes:
    from PIL import Image

    rgb = np.repeat(image[..., None], 3, axis=2) if image.ndim == 2 else image
    buf = io.BytesIO()
    Image.fromarray(np.dstack([rgb, alpha]).astype(np.uint8), "RGBA").save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


class _Writer:
    """Writes files under ``out`` atomically (not each one fsync'ed: the manifest is), and
    remembers each one's relative name and sha256."""

    def __init__(self, out: Path):
        self.out, self.files = out, {}

    def put(self, rel: str, data: bytes) -> None:
        path = self.out / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda f: f.write(data), durable=False)
        self.files[rel] = hashlib.sha256(data).hexdigest()


def _view_files(w: _Writer, reader, req, obj, views, split) -> None:
    cls, oid = obj["class_name"], obj["object_id"]
    if req.format in ("mvcnn", "viewgcn"):
        order = range(12) if req.format == "mvcnn" else rotationnet_order()
        for k, v in enumerate(order):
            w.put(f"{cls}/{split}/{oid}_{req.channel}_v{k + 1:03d}.png", _png(views[v][req.channel]))
    elif req.format == "rotationnet":
        for k, v in enumerate(rotationnet_order()):
            w.put(f"{split}/{cls}/{oid}_{k + 1:03d}.png", _png(views[v][req.channel]))


def _nerf_object(w: _Writer, reader, req, obj, views, split) -> None:
    """One object as a NeRF scene: images (RGBA), depth, masks and the transforms files."""
    base = f"{split}/{obj['object_id']}"
    v0, size = views[0], reader.rig.image_size
    fx, fy, cx, cy = (float(v0[k]) for k in ("fx", "fy", "cx", "cy"))
    if v0["projection"] != "perspective":
        raise DatasetError(f"{reader.path}: the nerf export needs a perspective rig (views.projection)")
    frames = []
    for v in views:
        k = int(v["view"])
        image = _decode(v[req.channel])
        if image.ndim == 3 and image.shape[2] == 4:      # rgb: its alpha is the mask already
            image, alpha = image[..., :3], image[..., 3]
        else:
            alpha = _decode(v["mask"]) if "mask" in reader.channels else np.where(_decode(v["depth"]) > 0, 255, 0)
        w.put(f"{base}/images/{k:04d}.png", _rgba(image, alpha))
        frame = {"file_path": f"images/{k:04d}.png",
                 "transform_matrix": np.asarray(v["pose"], np.float64).reshape(4, 4).tolist()}
        if req.nerf_depth:
            w.put(f"{base}/depth/{k:04d}.png", _png(v["metric_depth"]))
            frame["depth_file_path"] = f"depth/{k:04d}.png"
        if req.nerf_mask:
            w.put(f"{base}/masks/{k:04d}.png", _png(v["mask"]))
            frame["mask_path"] = f"masks/{k:04d}.png"
        frames.append(frame)
    intr = {"camera_model": "OPENCV", "fl_x": fx, "fl_y": fy, "cx": cx, "cy": cy, "w": size, "h": size,
            "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0, "camera_angle_x": 2 * math.atan(size / (2 * fx))}
    if req.nerf_depth:
        intr["depth_unit_scale_factor"] = float(v0["metric_depth_unit"])
    # the frames are in the build's unit cube: file point = inverse(source_to_unit) @ (point, 1)
    intr["more_data"] = {"object_id": obj["object_id"], "class_name": obj["class_name"],
                         "source_to_unit": source_to_unit(obj).tolist(),
                         "norm_scale": float(obj["norm_scale"]),
                         "norm_offset": np.asarray(obj["norm_offset"], np.float64).tolist()}
    w.put(f"{base}/transforms.json", _json({**intr, "frames": frames}))
    held = [f for i, f in enumerate(frames) if i % 8 == 0]
    train = [f for i, f in enumerate(frames) if i % 8 != 0]
    for name, part in (("train", train), ("val", held), ("test", held)):
        blender = [{**f, "file_path": "./" + f["file_path"][:-4]} for f in part]   # the loaders add .png
        w.put(f"{base}/transforms_{name}.json", _json({"camera_angle_x": intr["camera_angle_x"], "frames": blender}))


def _json(obj) -> bytes:
    return (json.dumps(obj, indent=2) + "\n").encode()


def _points_object(w: _Writer, reader: SplitReader, req: ExportRequest, obj: dict) -> str:
    name = point_name(obj["object_id"], obj["class_name"])
    rows = obj["points"] if req.from_column(reader) else _sample_points(req, obj, req.points_per_object(reader))
    buf = io.StringIO()
    np.savetxt(buf, rows, fmt="%.6f", delimiter=",")
    w.put(f"{obj['class_name']}/{name}.txt", buf.getvalue().encode())
    return name


def _sample_points(req: ExportRequest, obj: dict, n: int) -> np.ndarray:
    """(n, 6) surface points of an object's source mesh in the build's frame, as the build samples them."""
    from .dataset import read_manifest_mesh
    from .process import surface_points

    from ..geometry.cameras import to_unit
    from ..geometry.meshio import source_turn

    path, v, f = read_manifest_mesh(req.root, obj["source"], obj["source_sha256"])   # turned as a z-up file is
    turn = source_turn(path)
    if obj.get("source_to_unit") is None:     # shards made before the column: glTF's turn only
        unit = v * float(obj["norm_scale"]) + np.asarray(obj["norm_offset"], np.float64)
    else:                                     # the file's own frame -> the build's
        unit = to_unit(v if turn is None else v @ turn, source_to_unit(obj))
    return surface_points(unit, f, n, obj["source_sha256"], req.seed)


def export_shard(split_dir: str, out: str, req: ExportRequest, k: int) -> dict:
    """Write the objects of shard ``k`` in ``req``'s layout under ``out``; return the
    shard's record (its files with their sha256, and for ``points`` the names)."""
    reader = SplitReader(split_dir)
    split = reader.manifest["split"]
    w, names = _Writer(Path(out)), []
    for obj, views in shard_objects(reader, k):
        if req.format == "points":
            names.append([_points_object(w, reader, req, obj), obj["object_id"]])
        elif req.format == "nerf":
            _nerf_object(w, reader, req, obj, views, split)
        else:
            _view_files(w, reader, req, obj, views, split)
    return {"shard": k, "files": w.files, "names": names}


# ---------------------------------------------------------------- the split
def export_layout(split_dir: str | Path, out: str | Path, req: ExportRequest, jobs: int = 0,
                  progress: bool = True, log=lambda _: None) -> dict:
    """Export ``split_dir`` in ``req.format``'s layout into ``out``; return its manifest
    (``out/export-<split>.json``)."""
    from joblib import Parallel, delayed
    from tqdm.auto import tqdm

    reader = SplitReader(split_dir)
    req = req.for_build(reader)
    check_request(reader, req)
    out = Path(out)
    split, n = reader.manifest["split"], len(reader.manifest["shards"])
    key = req.key(reader)
    state = out / f".export-{split}"
    final = out / f"export-{split}.json"
    state.mkdir(parents=True, exist_ok=True)
    final.unlink(missing_ok=True)              # not finished until it is rewritten
    kept = _kept_shards(out, state, key, n)
    write_json(state / "key.json", key)
    todo = [k for k in range(n) if k not in kept]
    log(f"export {split} as {req.format}: {len(kept)} shard(s) kept from an earlier run, {len(todo)} to write")
    bar = tqdm(total=n, initial=len(kept), desc=f"export {split} ({req.format})", unit="shard",
               disable=not progress or None)
    jobs = jobs or os.cpu_count() or 1
    records = dict(kept)
    try:
        run = Parallel(n_jobs=min(jobs, max(len(todo), 1)), return_as="generator_unordered")
        for rec in run(delayed(export_shard)(str(split_dir), str(out), req, k) for k in todo):
            write_json(state / f"shard-{rec['shard']:05d}.json", rec)
            records[rec["shard"]] = rec
            bar.update(1)
    finally:
        bar.close()
    files = {rel: h for k in range(n) for rel, h in records[k]["files"].items()}
    extra = _split_files(out, req, reader, split, [nm for k in range(n) for nm in records[k]["names"]])
    files.update(extra)
    if req.format in ("mvcnn", "viewgcn", "rotationnet"):
        _check_sorted_order(files, req, reader)
    manifest = {"format": req.format, "schema_version": LAYOUT_SCHEMA, "split": split, "key": key,
                "classes": reader.classes, "objects": len(reader), "files": dict(sorted(files.items()))}
    write_json(final, manifest)
    return manifest


def _kept_shards(out: Path, state: Path, key: dict, n: int) -> dict[int, dict]:
    """The shard records of an earlier run of the same export whose files are all there with their hashes."""
    try:
        same = json.loads((state / "key.json").read_text()) == key
    except (OSError, ValueError):
        same = False
    kept = {}
    for p in sorted(state.glob("shard-*.json")):
        try:
            rec = json.loads(p.read_text())
        except (OSError, ValueError):
            rec = None
        if not same or rec is None or rec.get("shard") not in range(n) or \
                not all((out / rel).is_file() and sha256_file(out / rel) == h for rel, h in rec["files"].items()):
            p.unlink()
            continue
        kept[rec["shard"]] = rec
    return kept


def _split_files(out: Path, req: ExportRequest, reader, split: str, names: list) -> dict:
    """The files of a whole split: the points layout's lists, RotationNet's ``val`` link."""
    files = {}
    if req.format == "points":
        if len({nm for nm, _ in names}) != len(names):
            raise DatasetError(f"{reader.path}: two objects share a file name in the points layout")
        prefix = f"modelnet{len(reader.classes)}"
        for rel, text in ((f"{prefix}_shape_names.txt", "".join(c + "\n" for c in reader.classes)),
                          (f"{prefix}_{split}.txt", "".join(nm + "\n" for nm, _ in sorted(names))),
                          (f"names-{split}.csv", "name,object_id\n" + "".join(f"{a},{b}\n" for a, b in sorted(names)))):
            atomic_write_bytes(out / rel, text.encode())
            files[rel] = hashlib.sha256(text.encode()).hexdigest()
    if req.format == "rotationnet" and split == "test" and not (out / "val").exists():
        os.symlink("test", out / "val")   # train_rotationnet.py reads DATA/train and DATA/val
    return files


def _check_sorted_order(files: dict, req: ExportRequest, reader) -> None:
    """What the consumers' glob-and-sort will see: each class folder's sorted files are the
    objects' views, ``n_views`` consecutive per object (a name that sorts between another
    object's views would shift every object after it)."""
    per = 12 if req.format == "mvcnn" else 20
    folders: dict[str, list[str]] = {}
    for rel in files:
        folders.setdefault(rel.rsplit("/", 1)[0], []).append(rel.rsplit("/", 1)[1])
    for folder, names in folders.items():
        names.sort()
        stems = [re.sub(r"(_[a-z_]+_v|_)\d{3}\.png$", "", nm) for nm in names]
        for i in range(0, len(names), per):
            if len(set(stems[i:i + per])) != 1:
                raise DatasetError(f"{reader.path}: in {folder}, the sorted file names interleave the views of "
                                   f"{sorted(set(stems[i:i + per]))}: rename those objects")
