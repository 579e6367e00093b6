"""The shard format (schema version 2): writing (:class:`ShardWriter`) and reading
(:class:`SplitReader`); checking a split is :mod:`pipeline.data.verify`.

Layout of one split, ``OUT/<split>/``::

    objects-00000-of-000NN.parquet   one row per object
    views-00000-of-000NN.parquet     one row per object and view
    manifest.json                    written last: schema, params, classes, counts, sha256s, rejects

Shard ``k`` holds the objects of input entries ``k*S .. (k+1)*S-1`` of the
split's manifest order (``S`` = shard size); rejected inputs leave no rows, so
shards may be shorter than ``S``. ``--format npz`` writes ``.npz`` shards of the
same content, with the images decoded to arrays. The columns are described in
``docs/shards.md``; :data:`OBJECT_COLUMNS`, :data:`VIEW_COLUMNS` and the optional
channel columns (:data:`pipeline.geometry.channels.CHANNELS`) are the definition.

Schema 2 adds the cameras (intrinsics, pose, each view's depth range) to the views and
the normalization to the objects; a reader of schema 2 reads schema 1 too. A build with
``render.points`` > 0 adds the objects column ``points`` (:data:`POINTS_COLUMN`).
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import FORMATS
from ..core.errors import DatasetError
from ..core.fileio import AtomicFile, atomic_write, sha256_file
from ..geometry.depth import png_decode
from ..geometry.rig import Rig
from ..geometry.voxelize import padded_size

SCHEMA_VERSION = 2
READABLE_VERSIONS = (1, 2)
META_KEY = "more_data"

# A Parquet row group holds ROW_GROUP_OBJECTS whole objects (so the views of one object never
# straddle two groups, and row group g of a views shard holds the views of the objects of row
# group g of its objects shard). Shard sizes: pipeline.config.default_shard_size.
ROW_GROUP_OBJECTS = 10



@dataclass
class ObjectRow:
    """One accepted object on its way into a shard: its objects columns, in order (the
    definition of :data:`OBJECT_COLUMNS`), and the PNG bytes of its views (the views rows)."""

    object_id: str
    class_name: str
    label: int             # index in the sorted class names
    split: str
    source: str            # mesh path relative to the dataset root
    source_sha256: str
    voxels: bytes          # np.packbits of the (G, G, G) bool grid, C order
    entropy: np.ndarray    # (n_views,) float32, bits
    norm_scale: float      # normalized = norm_scale * source + norm_offset
    norm_offset: np.ndarray    # (3,) float64
    png: list[bytes]       # n_views 8-bit grayscale PNGs, in view order
    depth_near: np.ndarray     # (n_views,) float32: each view's nearest hit (decodes the 8-bit depth)
    depth_far: np.ndarray      # (n_views,) float32: ... and farthest
    channels: dict = field(default_factory=dict)   # optional channel -> n_views PNGs
    points: np.ndarray | None = None   # (n_points, 6) float32 x, y, z, nx, ny, nz (render.points > 0)
    source_to_unit: np.ndarray = field(default_factory=lambda: np.eye(4))   # (4, 4) float64: unit = M @ (file point, 1)
    missing_materials: list = field(default_factory=list)   # material files not used: "texture a.png: not found …"
    unread_material: list = field(default_factory=list)     # what of the materials nothing reads: "MTL Ks", …


@dataclass
class Reject:
    """An input that gave no rows, and why."""

    object_id: str
    source: str
    reason: str


OBJECT_COLUMNS = ("object_id", "class_name", "label", "split", "source", "source_sha256", "voxels", "entropy",
                  "norm_scale", "norm_offset", "source_to_unit", "missing_materials", "unread_material")
# the camera of a view (the same for every object: the rig's) and its depth range
CAMERA_COLUMNS = ("projection", "fx", "fy", "cx", "cy", "pose", "depth_near", "depth_far")
VIEW_COLUMNS = ("object_id", "label", "view", "ring", "azimuth", "depth", "entropy", *CAMERA_COLUMNS)
# the optional objects column of surface samples: n_points rows of x, y, z, nx, ny, nz
# (float32, normalized frame, outward unit normals), after OBJECT_COLUMNS
POINTS_COLUMN = "points"
METRIC_UNIT = "metric_depth_unit"   # beside metric_depth: object units per step
CHANNEL_PNGS = ("metric_depth", "normals", "shaded", "mask", "rgb")


def channel_columns(channels) -> tuple[str, ...]:
    """The views columns of the optional channels, in order (after :data:`VIEW_COLUMNS`)."""
    return tuple(x for c in channels if c != "depth" for x in ((c, METRIC_UNIT) if c == "metric_depth" else (c,)))


def shard_names(index: int, count: int, fmt: str) -> tuple[str, str]:
    """File names ``(objects, views)`` of shard ``index`` of ``count``."""
    return (f"objects-{index:05d}-of-{count:05d}.{fmt}", f"views-{index:05d}-of-{count:05d}.{fmt}")


# ---------------------------------------------------------------- writing
def write_shard(out: Path, index: int, count: int, fmt: str, rows: list[ObjectRow], meta: dict,
                rig: Rig, channels=("depth",), points: int = 0) -> dict:
    """Write one shard pair of ``rows`` at once (:class:`ShardWriter`); return its manifest record."""
    w = ShardWriter(out, index, count, fmt, rig, channels, points)
    try:
        for r in rows:
            w.add(r)
        return w.close(meta)
    except BaseException:
        w.abort()
        raise


class ShardWriter:
    """One shard pair, written as its objects arrive.

    ``add(row)`` takes an accepted object (:class:`ObjectRow`). Parquet shards are written one row group
    (:data:`ROW_GROUP_OBJECTS` objects) at a time into temp files, so memory holds one row
    group, not the shard; ``close(meta)`` adds the shard metadata (known only at the end: rows,
    rejects) to both files and renames them into place, views first, objects last. NPZ shards
    are written whole at ``close``. ``abort()`` removes the temp files. ``points`` > 0: every
    row holds that many surface points (the objects column :data:`POINTS_COLUMN`).
    """

    def __init__(self, out: Path, index: int, count: int, fmt: str, rig: Rig, channels=("depth",),
                 points: int = 0):
        if fmt not in FORMATS:
            raise ValueError(f"unknown shard format {fmt!r}; choose from {', '.join(FORMATS)}")
        self.out, self.index, self.count, self.fmt = Path(out), index, count, fmt
        self.rig, self.n_views, self.channels, self.points = rig, rig.n_views, tuple(channels), points
        self.cameras = rig_columns(rig)
        self.obj_name, self.view_name = shard_names(index, count, fmt)
        self.rows: list[ObjectRow] = []
        self.files, self.writers = {}, {}
        if fmt == "parquet":
            import pyarrow.parquet as pq

            for kind, name, schema in (("views", self.view_name, _views_schema(self.channels)),
                                       ("objects", self.obj_name, _objects_schema(self.n_views, points))):
                af = self.files[kind] = AtomicFile(self.out / name)
                self.writers[kind] = af.guard(lambda: pq.ParquetWriter(af.file, schema,
                                                                       compression=_compression(schema),
                                                                       write_statistics=False))

    def add(self, row: ObjectRow) -> None:
        got = None if row.points is None else np.shape(row.points)
        if got != ((self.points, 6) if self.points else None):
            raise ValueError(f"{row.object_id}: points {got}, and this shard holds "
                             f"{(self.points, 6) if self.points else 'none'}")
        self.rows.append(row)
        if self.fmt == "parquet" and len(self.rows) == ROW_GROUP_OBJECTS:
            self._flush()

    def _flush(self) -> None:
        if not self.rows:
            return
        tables = {"views": _views_table(self._view_columns(self.rows), self.channels),
                  "objects": _objects_table(_object_columns(self.rows, self.points), self.n_views, self.points)}
        for kind, t in tables.items():
            self.files[kind].guard(lambda: self.writers[kind].write_table(t))
        self.rows = []

    def close(self, meta: dict) -> dict:
        """Finish both files with ``meta`` (plus schema version, shard, of); their manifest record."""
        meta = {**meta, "schema_version": SCHEMA_VERSION, "shard": self.index, "of": self.count}
        if self.fmt == "npz":
            self._write_npz(meta)
        else:
            self._flush()
            for kind in ("views", "objects"):
                w, af = self.writers[kind], self.files[kind]
                af.guard(lambda: (w.add_key_value_metadata({META_KEY: json.dumps(meta, sort_keys=True)}), w.close()))
            for kind in ("views", "objects"):
                self.files[kind].commit()
        return shard_record(self.out, self.index, self.count, self.fmt)

    def abort(self) -> None:
        for w in self.writers.values():
            try:
                w.close()
            except Exception:
                pass
        for af in self.files.values():
            af.abort()

    def _view_columns(self, rows: list[ObjectRow]) -> dict:
        """The views columns of ``rows``: object id, label, the rig's columns repeated, the
        entropies and depth ranges, the PNGs of every channel (``depth`` first)."""
        n = self.n_views
        cols = {"object_id": [r.object_id for r in rows for _ in range(n)],
                "label": np.repeat(np.array([r.label for r in rows], np.int32), n)}
        cols.update({k: (v * len(rows) if isinstance(v, list) else np.tile(v, (len(rows),) + (1,) * (v.ndim - 1)))
                     for k, v in self.cameras.items()})
        for name in ("entropy", "depth_near", "depth_far"):
            cols[name] = (np.concatenate([getattr(r, name) for r in rows]).astype(np.float32) if rows
                          else np.zeros(0, np.float32))
        cols["depth"] = [p for r in rows for p in r.png]
        for c in self.channels:
            if c != "depth":
                cols[c] = [p for r in rows for p in r.channels[c]]
        if "metric_depth" in self.channels:
            cols[METRIC_UNIT] = np.full(n * len(rows), self.rig.depth16_unit)
        return cols

    def _write_npz(self, meta: dict) -> None:
        rows, n_views = self.rows, self.n_views
        view_cols = self._view_columns(rows)
        size = meta["image_size"]
        blank = {"normals": (0, size, size, 3), "rgb": (0, size, size, 4), "metric_depth": (0, size, size)}
        for c in self.channels:      # images decoded to arrays
            pngs = view_cols[c]
            view_cols[c] = np.stack([png_decode(p) for p in pngs]) if pngs else \
                np.zeros(blank.get(c, (0, size, size)), np.uint16 if c == "metric_depth" else np.uint8)
        _write_npz(self.out / self.view_name, {k: np.asarray(v) for k, v in view_cols.items()}, meta)
        obj_cols = _object_columns(rows, self.points)
        arrays = {k: np.asarray(obj_cols[k]) for k in ("object_id", "class_name", "split", "source",
                                                        "source_sha256")}
        arrays["norm_scale"] = np.asarray(obj_cols["norm_scale"], np.float64)
        arrays["norm_offset"] = (np.stack(obj_cols["norm_offset"]).astype(np.float64) if rows
                                 else np.zeros((0, 3), np.float64))
        arrays["source_to_unit"] = (np.stack(obj_cols["source_to_unit"]).reshape(-1, 4, 4).astype(np.float64) if rows
                                    else np.zeros((0, 4, 4), np.float64))
        for key in ("missing_materials", "unread_material"):
            arrays[key] = np.array(["\n".join(m) for m in obj_cols[key]], dtype=str)
        arrays["label"] = np.asarray(obj_cols["label"], np.int32)
        arrays["voxels"] = (np.stack([np.frombuffer(b, np.uint8) for b in obj_cols["voxels"]]) if rows
                            else np.zeros((0, meta["voxel_bytes"]), np.uint8))
        arrays["entropy"] = (np.stack(obj_cols["entropy"]).astype(np.float32) if rows
                             else np.zeros((0, n_views), np.float32))
        if self.points:
            arrays[POINTS_COLUMN] = (np.stack(obj_cols[POINTS_COLUMN]).astype(np.float32) if rows
                                     else np.zeros((0, self.points, 6), np.float32))
        _write_npz(self.out / self.obj_name, arrays, meta)


def _object_columns(rows: list[ObjectRow], points: int = 0) -> dict:
    return {k: [getattr(r, k) for r in rows] for k in OBJECT_COLUMNS + ((POINTS_COLUMN,) if points else ())}


def rig_columns(rig: Rig) -> dict:
    """The per-view columns that depend on the rig alone, (n_views, ...) each: view, ring,
    azimuth, projection, fx, fy, cx, cy (pixels) and the (16,) row-major camera-to-world pose."""
    ring, az = rig.ring_azimuth()
    fx, fy, cx, cy = rig.intrinsics()
    n = rig.n_views
    return {"view": np.arange(n, dtype=np.int16), "ring": np.asarray(ring).astype(np.int8),
            "azimuth": np.asarray(az).astype(np.int8), "projection": [rig.projection] * n,
            **{k: np.full(n, v, np.float32) for k, v in (("fx", fx), ("fy", fy), ("cx", cx), ("cy", cy))},
            "pose": rig.poses().reshape(n, 16).astype(np.float32)}


def shard_record(out: Path, index: int, count: int, fmt: str, sha256=None) -> dict:
    """Shard ``index``'s manifest record: its file names and their sha256s (``sha256(name)``;
    default: of the files under ``out``)."""
    obj_name, view_name = shard_names(index, count, fmt)
    sha256 = sha256 or (lambda name: sha256_file(out / name))
    return {"objects": obj_name, "objects_sha256": sha256(obj_name), "views": view_name,
            "views_sha256": sha256(view_name)}


def _objects_schema(n_views: int, points: int = 0):
    import pyarrow as pa

    extra = [(POINTS_COLUMN, pa.list_(pa.list_(pa.float32(), 6), points))] if points else []
    return pa.schema([
        ("object_id", pa.string()), ("class_name", pa.string()), ("label", pa.int32()), ("split", pa.string()),
        ("source", pa.string()), ("source_sha256", pa.string()), ("voxels", pa.binary()),
        ("entropy", pa.list_(pa.float32(), n_views)), ("norm_scale", pa.float64()),
        ("norm_offset", pa.list_(pa.float64(), 3)), ("source_to_unit", pa.list_(pa.float64(), 16)),
        ("missing_materials", pa.list_(pa.string())), ("unread_material", pa.list_(pa.string())), *extra,
    ])


def _views_schema(channels=("depth",)):
    import pyarrow as pa

    extra = [(c, pa.float64() if c == METRIC_UNIT else pa.binary()) for c in channel_columns(channels)]
    return pa.schema([
        ("object_id", pa.string()), ("label", pa.int32()), ("view", pa.int16()), ("ring", pa.int8()),
        ("azimuth", pa.int8()), ("depth", pa.binary()), ("entropy", pa.float32()), ("projection", pa.string()),
        ("fx", pa.float32()), ("fy", pa.float32()), ("cx", pa.float32()), ("cy", pa.float32()),
        ("pose", pa.list_(pa.float32(), 16)), ("depth_near", pa.float32()), ("depth_far", pa.float32()), *extra,
    ])


def _compression(schema):
    """zstd for every column but the channels' PNGs, which are deflated already (zstd would
    spend time on them for a few percent)."""
    png = [n for n in schema.names if n in CHANNEL_PNGS]
    return {n: "none" if n in png else "zstd" for n in schema.names} if png else "zstd"


def _fixed_list(rows, width: int, dtype):
    import pyarrow as pa

    flat = np.concatenate([np.asarray(x, dtype).reshape(-1) for x in rows]) if len(rows) else np.zeros(0, dtype)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), width)


def _objects_table(cols, n_views, points: int = 0):
    import pyarrow as pa

    data = {**cols, "entropy": _fixed_list(cols["entropy"], n_views, np.float32),
            "norm_offset": _fixed_list(cols["norm_offset"], 3, np.float64),
            "source_to_unit": _fixed_list(cols["source_to_unit"], 16, np.float64)}
    if points:
        data[POINTS_COLUMN] = pa.FixedSizeListArray.from_arrays(_fixed_list(cols[POINTS_COLUMN], 6, np.float32),
                                                                points)
    return pa.table(data, schema=_objects_schema(n_views, points))


def _views_table(cols, channels):
    import pyarrow as pa

    return pa.table({**cols, "pose": _fixed_list(cols["pose"], 16, np.float32)}, schema=_views_schema(channels))


def _write_npz(path: Path, arrays: dict, meta: dict) -> None:
    """A deterministic .npz: fixed member timestamps, no pickled objects."""
    arrays = {**arrays, "__meta__": np.array(json.dumps(meta, sort_keys=True))}

    def write(f):
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for name in sorted(arrays):
                buf = io.BytesIO()
                a = np.asarray(arrays[name])
                np.lib.format.write_array(buf, a if a.flags.c_contiguous else np.ascontiguousarray(a),
                                          allow_pickle=False)
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                z.writestr(info, buf.getvalue())

    atomic_write(path, write)


def read_shard_meta(path, opener=None) -> dict | None:
    """The metadata a shard was written with, or None if it is unreadable. ``opener(path)``
    opens it as a binary file (default: a local file; a store's ``fs.open`` reads only the
    footer of a Parquet shard)."""
    try:
        with (opener or (lambda p: open(p, "rb")))(path) as f:
            if str(path).endswith(".parquet"):
                import pyarrow.parquet as pq

                md = pq.ParquetFile(f).metadata.metadata or {}   # the file's key-value metadata
                return json.loads(md[META_KEY.encode()])
            with np.load(f, allow_pickle=False) as z:
                return json.loads(str(z["__meta__"].reshape(-1)[0]))
    except Exception:
        return None


# ---------------------------------------------------------------- reading
class SplitReader:
    """Streams one split's shards as numpy arrays (no PyTorch needed).

    ``SplitReader("data/shards/test")``: ``.manifest``, ``.classes``,
    ``len()`` (objects), ``.objects()`` and ``.views()`` iterators of dicts.
    Memory holds one Parquet row group (or one NPZ shard) at a time.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        mpath = self.path / "manifest.json"
        if not mpath.is_file():
            raise DatasetError(f"{self.path}: no manifest.json (not a finished more-data split)")
        try:
            self.manifest = json.loads(mpath.read_text())
        except (OSError, ValueError) as e:
            raise DatasetError(f"{mpath}: unreadable manifest: {e}") from None
        v = self.manifest.get("schema_version")
        if v not in READABLE_VERSIONS:
            raise DatasetError(f"{mpath}: schema version {v!r}, this reader reads versions "
                               f"{', '.join(map(str, READABLE_VERSIONS))}")
        self.classes: list[str] = self.manifest["classes"]
        self.format: str = self.manifest["format"]
        p = self.manifest["params"]
        self.grid_size: int = padded_size(p["grid"], p["pad"])
        self.rig: Rig = Rig.from_params(p)
        self.n_views: int = self.rig.n_views
        self.channels: tuple[str, ...] = tuple(p.get("channels", ("depth",)))
        self.points: int = int(p.get("points", 0))    # surface points per object (0: no points column)

    def require_grid(self, what: str) -> None:
        """A :class:`DatasetError` unless this split's views are the paper's grid: ``what``
        (an entropy map, its 3D CNN, view selection, the pose) needs rings and azimuths."""
        if not self.rig.is_grid:
            raise DatasetError(f"{self.path}: {what} needs the grid of views (views.rig: grid), and this split was "
                               f"rendered with views.rig: {self.rig.rig}")

    def __len__(self) -> int:
        return self.manifest["counts"]["objects"]

    def files(self, kind: str) -> list[Path]:
        """The shard files of ``kind`` (``objects`` or ``views``), in shard order."""
        from .dataset import safe_join

        return [safe_join(self.path, s[kind]) for s in self.manifest["shards"]]

    def units(self, kind: str) -> list[tuple[Path, int | None]]:
        """The smallest readable pieces of a kind, in order: ``(file, row group)`` for Parquet,
        ``(file, None)`` for NPZ (one shard is read whole)."""
        return [u for f in self.files(kind) for u in self.file_units(f)]

    def file_units(self, path: Path) -> list[tuple[Path, int | None]]:
        """The units of one shard file, in order."""
        if self.format == "parquet":
            import pyarrow.parquet as pq

            return [(path, rg) for rg in range(pq.ParquetFile(path).num_row_groups)]
        return [(path, None)]

    def read_unit(self, unit: tuple[Path, int | None], columns: list[str] | None = None) -> dict:
        """One unit as columns: ``{name: array or list}`` (``object_id`` always included)."""
        path, rg = unit
        if rg is not None:
            import pyarrow.parquet as pq

            t = pq.ParquetFile(path).read_row_group(rg, columns=columns)
            return {name: _column(t.column(name)) for name in t.column_names}
        with np.load(path, allow_pickle=False) as z:
            names = [n for n in z.files if n != "__meta__" and (columns is None or n in columns)]
            if "object_id" not in names:
                names.append("object_id")
            return {n: (z[n].tolist() if z[n].dtype.kind == "U" else z[n]) for n in names}

    def batches(self, kind: str, columns: list[str] | None = None) -> Iterator[dict]:
        """Every unit of a kind as columns, in order (one row group in memory at a time)."""
        for unit in self.units(kind):
            yield self.read_unit(unit, columns)

    def unpack_voxels(self, packed) -> np.ndarray:
        n = self.grid_size
        bits = np.unpackbits(np.frombuffer(packed, np.uint8) if isinstance(packed, bytes) else packed)
        return bits[: n ** 3].reshape(n, n, n).astype(bool)

    def objects(self, columns: list[str] | None = None) -> Iterator[dict]:
        """One dict per object: the object columns, ``voxels`` unpacked to (56,56,56) bool,
        ``entropy`` a (60,) float32 array, ``points`` (when the build has them) an
        (n_points, 6) float32 array, ``source_to_unit`` (4, 4), ``missing_materials`` and ``unread_material`` lists of str."""
        for batch in self.batches("objects", columns):
            for i in range(len(batch["object_id"])):
                row = {k: batch[k][i] for k in batch}
                if "voxels" in row:
                    row["voxels"] = self.unpack_voxels(row["voxels"])
                if "entropy" in row:
                    row["entropy"] = np.asarray(row["entropy"], np.float32)
                if POINTS_COLUMN in row:
                    row[POINTS_COLUMN] = np.asarray(row[POINTS_COLUMN], np.float32).reshape(-1, 6)
                if "source_to_unit" in row:
                    row["source_to_unit"] = np.asarray(row["source_to_unit"], np.float64).reshape(4, 4)
                for key in ("missing_materials", "unread_material"):
                    if isinstance(row.get(key), str):     # NPZ: one string, a line per file
                        row[key] = row[key].split("\n") if row[key] else []
                yield row

    def views(self, decode: bool = True, columns: list[str] | None = None) -> Iterator[dict]:
        """One dict per view: ``object_id, label, view, ring, azimuth, depth, entropy``, the
        camera columns and the optional channels; ``depth`` a (224,224) uint8 array, every
        channel an array (PNG bytes with ``decode=False``, Parquet only), ``pose`` (4, 4)."""
        for batch in self.batches("views", columns):
            for i in range(len(batch["object_id"])):
                row = {k: batch[k][i] for k in batch}
                for c in self.channels:
                    if decode and isinstance(row.get(c), bytes):
                        row[c] = png_decode(row[c])
                if "pose" in row:
                    row["pose"] = np.asarray(row["pose"], np.float64).reshape(4, 4)
                yield row


def view_depth(view: dict) -> np.ndarray:
    """A views row's z-depth (H, W) float, object units, 0 = background: from the
    ``metric_depth`` channel if the row has it, else the 8-bit depth and its range."""
    from ..geometry.depth import decode_depth

    def image(name):
        x = view[name]
        return png_decode(x) if isinstance(x, bytes) else np.asarray(x)

    if view.get("metric_depth") is not None:
        return image("metric_depth").astype(np.float64) * view[METRIC_UNIT]
    return decode_depth(image("depth"), view["depth_near"], view["depth_far"]).astype(np.float64)


def view_points(view: dict, obj: dict | None = None) -> dict:
    """The 3D points of a views row's foreground pixels (schema 2): ``unit`` (P, 3) in the unit
    cube, ``source`` (P, 3) in the mesh file's own frame (with ``obj``, the object's objects row:
    its ``source_to_unit``; shards made before it: ``norm_scale``, ``norm_offset``, which leave out
    a glTF's or y-up file's turn), ``pixels`` ``(rows, cols)``. Depth as :func:`view_depth`."""
    from ..geometry.cameras import backproject, to_source

    if "pose" not in view:
        raise DatasetError("this views row has no camera (schema 1 shards): render it again to get points")
    unit, pixels = backproject(view_depth(view), view["fx"], view["fy"], view["cx"], view["cy"],
                               np.asarray(view["pose"]), view.get("projection", "perspective"))
    out = {"unit": unit, "pixels": pixels}
    if obj is not None:
        out["source"] = to_source(unit, source_to_unit(obj))
    return out


def source_to_unit(obj: dict) -> np.ndarray:
    """(4, 4) float64 of an objects row: its ``source_to_unit`` column (unit = M @ (file point, 1)),
    or, for shards made before that column, the one of ``norm_scale`` and ``norm_offset``."""
    m = obj.get("source_to_unit")
    if m is not None:
        return np.asarray(m, np.float64).reshape(4, 4)
    out = np.eye(4) * float(obj["norm_scale"])
    out[:3, 3], out[3, 3] = np.asarray(obj["norm_offset"], np.float64), 1.0
    return out


def _column(col):
    import pyarrow as pa

    if pa.types.is_fixed_size_list(col.type):   # (rows, size) or, nested, (rows, size, inner size)
        flat, shape = col.combine_chunks(), [len(col)]
        while pa.types.is_fixed_size_list(flat.type):
            shape.append(flat.type.list_size)
            flat = flat.values
        return flat.to_numpy().reshape(shape)
    if pa.types.is_binary(col.type) or pa.types.is_string(col.type) or pa.types.is_list(col.type):
        return col.to_pylist()
    return col.to_numpy()
