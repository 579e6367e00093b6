"""The dataset card: a Hugging Face-style ``README.md`` beside the shards.

A build writes one card into each split folder (``OUT/<split>/README.md``, describing that
split alone, so a split imported by itself still loads) and one at the root
(``OUT/README.md``, every finished split). The YAML front matter declares two configs,
``views`` (one row per object and view, the depth PNG as an ``image`` feature) and
``objects`` (one row per object), each with its splits' files, so that::

    datasets.load_dataset("OUT", "views", split="test")
    datasets.load_dataset("OUT", "objects")

read the shards with no code of this package. The features match the Parquet schema of
:mod:`pipeline.data.shards` (the ``depth`` column stays plain PNG bytes on disk; ``datasets``
casts it to its image type when it loads). NPZ builds get a card without ``configs``
(``datasets`` has no NPZ reader).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..core.errors import DatasetError
from ..core.fileio import atomic_write_bytes
from ..geometry.lights import check_shading, describe
from ..geometry.rig import Rig
from ..geometry.voxelize import padded_size
from .shards import METRIC_UNIT, POINTS_COLUMN, SCHEMA_VERSION, SplitReader, channel_columns

CARD = "README.md"


def _features(kind: str, classes: list[str], n_views: int, channels=("depth",), schema: int = SCHEMA_VERSION,
              points: int = 0) -> list[dict]:
    """The ``datasets`` features (YAML list form) of one shard kind, column for column."""
    label = {"name": "label", "dtype": {"class_label": {"names": {str(i): c for i, c in enumerate(classes)}}}}
    if kind == "views":
        base = [{"name": "object_id", "dtype": "string"}, label,
                {"name": "view", "dtype": "int16"}, {"name": "ring", "dtype": "int8"},
                {"name": "azimuth", "dtype": "int8"}, {"name": "depth", "dtype": "image"},
                {"name": "entropy", "dtype": "float32"}]
        if schema < 2:
            return base
        return base + [{"name": "projection", "dtype": "string"},
                       *({"name": k, "dtype": "float32"} for k in ("fx", "fy", "cx", "cy")),
                       {"name": "pose", "list": "float32", "length": 16},
                       {"name": "depth_near", "dtype": "float32"}, {"name": "depth_far", "dtype": "float32"},
                       *({"name": c, "dtype": "float64" if c == METRIC_UNIT else "image"}
                         for c in channel_columns(channels))]
    base = [{"name": "object_id", "dtype": "string"}, {"name": "class_name", "dtype": "string"}, label,
            {"name": "split", "dtype": "string"}, {"name": "source", "dtype": "string"},
            {"name": "source_sha256", "dtype": "string"}, {"name": "voxels", "dtype": "binary"},
            {"name": "entropy", "list": "float32", "length": n_views}]
    if schema < 2:
        return base
    extra = [{"name": POINTS_COLUMN, "list": {"list": "float32", "length": 6}, "length": points}] if points else []
    return base + [{"name": "norm_scale", "dtype": "float64"},
                   {"name": "norm_offset", "list": "float64", "length": 3},
                   {"name": "source_to_unit", "list": "float64", "length": 16},
                   {"name": "missing_materials", "list": "string"}, {"name": "unread_material", "list": "string"},
                   *extra]


def _same(manifests: dict[str, dict]) -> dict:
    """The one manifest the card describes the columns from; splits must agree on what shapes them."""
    first_split, first = next(iter(manifests.items()))
    for split, m in manifests.items():
        for key in ("classes", "format"):
            if m[key] != first[key]:
                raise DatasetError(f"splits {first_split} and {split} differ in {key}: one card cannot describe both")
        diff = sorted(k for k in set(m["params"]) | set(first["params"])
                      if k != "shard_size" and m["params"].get(k) != first["params"].get(k))
        if diff:
            raise DatasetError(f"splits {first_split} and {split} were built with different params "
                               f"({', '.join(diff)}): one card cannot describe both")
    return first


def card_text(manifests: dict[str, dict], prefix: dict[str, str], sizes: dict[str, dict[str, int]]) -> str:
    """The card of the given splits' manifests (``{split: manifest}``, in order).

    ``prefix[split]``: the split's folder relative to the card (``"test/"`` at the root,
    ``""`` inside the split folder). ``sizes[split][kind]``: the kind's uncompressed bytes
    (:func:`data_bytes`), the card's ``num_bytes``.
    """
    import yaml

    m = _same(manifests)
    p, classes = m["params"], m["classes"]
    rig = Rig.from_params(p)
    channels = tuple(p.get("channels", ("depth",)))
    n_views, size, grid = rig.n_views, p["image_size"], padded_size(p["grid"], p["pad"])
    front = {
        "pretty_name": f"MORE multi-view depth dataset ({len(classes)} classes)",
        "license": "other",
        "task_categories": ["image-classification"],
        "tags": ["3d", "multi-view", "depth", "pose-estimation", "voxels", "more-data"],
        "size_categories": [_size_category(sum(x["counts"]["views"] for x in manifests.values()))],
    }
    if m["format"] == "parquet":
        front["configs"] = [
            {"config_name": kind, **({"default": True} if kind == "views" else {}),
             "data_files": [{"split": s, "path": f"{prefix[s]}{kind}-*.parquet"} for s in manifests]}
            for kind in ("views", "objects")]
        front["dataset_info"] = [
            {"config_name": kind, "features": _features(kind, classes, n_views, channels, m["schema_version"],
                                                           int(p.get("points", 0))),
             "splits": [{"name": s, "num_bytes": sizes[s][kind],
                        "num_examples": x["counts"]["views" if kind == "views" else "objects"]}
                       for s, x in manifests.items()]}
            for kind in ("views", "objects")]
    yaml_text = yaml.safe_dump(front, sort_keys=False, allow_unicode=True, width=1000)

    rows = "\n".join(f"| {s} | {x['counts']['objects']} | {x['counts']['views']} | {x['counts']['rejected']} "
                     f"| {len(x['shards'])} | `{x['config']}` |" for s, x in manifests.items())
    splits = list(manifests)
    s0 = "test" if "test" in manifests else splits[0]
    params = "\n".join(f"| `{k}` | `{json.dumps(v)}` |" for k, v in sorted(p.items()))
    versions = ", ".join(f"{k} {v}" for k, v in sorted(m.get("versions", {}).items())) or "not recorded"
    files = ("views-*.parquet` and `objects-*.parquet" if m["format"] == "parquet"
             else "views-*.npz` and `objects-*.npz")
    load = f"""```python
import datasets                                   # pip install datasets
views = datasets.load_dataset(PATH, "views", split="{s0}")     # PATH: the folder of this card
views[0]["depth"]           # PIL image, {size}x{size}, 8-bit; numpy.asarray(...) gives the uint8 array
objects = datasets.load_dataset(PATH, "objects", split="{s0}")
# streaming=True reads the Parquet files in place instead of copying them into the cache
```

or with pyarrow / pandas / duckdb / polars, one kind at a time:

```python
import duckdb
duckdb.sql("SELECT label, count(*) FROM '{prefix[s0]}views-*.parquet' GROUP BY label")
```
""" if m["format"] == "parquet" else """NPZ shards: `numpy.load(path)` gives one array per column
(`depth` decoded to uint8 images); `datasets` has no NPZ reader, so this card declares no configs.
"""
    inputs = ", ".join(str(x["counts"]["inputs"]) for x in manifests.values())
    layout, views_text = _views_text(rig)
    v2 = m["schema_version"] >= 2
    camera_cols = (" (`projection`, `fx`, `fy`, `cx`, `cy` in pixels, `pose` the 4×4 camera-to-world matrix "
                   "as 16 floats, row-major) and the 8-bit depth's range (`depth_near`, `depth_far`)") if v2 else ""
    norm_cols = (", `norm_scale` and `norm_offset` (3 floats): the normalization of the mesh as read (+Z up), "
                 "unit cube = norm_scale · mesh + norm_offset; `source_to_unit` (16 floats, a row-major 4×4): "
                 "the whole transform from the mesh file's own frame (a glTF's or a +Y-up file's turn to +Z up "
                 "included), unit cube point = M · (file point, 1); `missing_materials` (a list of text): the "
                 "material files (MTL, textures) that were missing or could not be decoded, whose surfaces have "
                 "the default material (empty for most objects); `unread_material` (a list of text): what of the "
                 "material files nothing reads (`MTL Ks`, `extension KHR_texture_transform`, …)") if v2 else ""
    shading = shading_text(p.get("rgb_shading", "none"))
    alpha = ("alpha the share of the pixel's square that the object covers (255 inside, 0 on the background; "
             "colour and alpha straight, not premultiplied)" if p.get("antialias", False)
             else "alpha 255 where the object is, (0, 0, 0, 0) elsewhere")
    channel_text = "".join("\n  - " + CHANNEL_TEXT[c].format(unit=rig.depth16_unit, shading=shading, alpha=alpha)
                           for c in channels if c != "depth")
    fallbacks = sum(len(x.get("missing_materials", [])) for x in manifests.values())
    fallback_text = (f"\n{fallbacks} of the objects have surfaces given the default material because a material "
                     f"file was missing or could not be decoded; the objects column `missing_materials` names "
                     f"them, and the split's `manifest.json` lists them.\n") if fallbacks else ""
    body = f"""
# MORE multi-view depth dataset

Made by more-data (`more-data render`; its `pipeline/` package) from {inputs}
input meshes ({', '.join(splits)}): every mesh normalized into the unit cube, voxelized to a
{grid}³ grid, rendered as {size}×{size} depth images from {n_views} viewpoints
({layout}) and labelled with the Shannon entropy of each view, as
in the paper "MORE: Simultaneous Multi-View 3D Object Recognition and Pose Estimation"
(T. Parisotto, S. Mukherjee, H. Kasaei, Autonomous Robots).

| split | objects | views | rejected inputs | shards | config |
|---|---|---|---|---|---|
{rows}
{fallback_text}
Classes (label = index): {', '.join(f'{i} {c}' for i, c in enumerate(classes))}.

## Loading

{load}
With this package: `pipeline.data.shards.SplitReader("{prefix[s0] or '.'}")` (numpy, no PyTorch) or
`pipeline.learn.torchdata.ShardStream` (a PyTorch dataset).

## Files

Each split folder holds `{files}` side by side (shard k of both kinds holds the same
objects, in the same order) and `manifest.json`: counts, the sha256 of every shard, the
rejected inputs with their reasons, the params and library versions below.

- `views`: `object_id`, `label`, `view`, `ring`, `azimuth`, `depth` (PNG, 8-bit
  grayscale, {size}×{size}), `entropy` (bits), the camera{camera_cols}. One row per object and
  view; an object's {n_views} views are consecutive, in view order.{channel_text}
- `objects`: `object_id`, `class_name`, `label`, `split`, `source` (the mesh's path
  under the dataset root), `source_sha256`, `voxels` (the {grid}³ boolean grid,
  `numpy.packbits` of the C-order array: `np.unpackbits(np.frombuffer(b, np.uint8))[:{grid ** 3}]
  .reshape({grid}, {grid}, {grid})`), `entropy` ({n_views} floats, one per view, in view order){norm_cols}.

## Conventions

- **Views** (`rig: {rig.rig}`): {views_text}
- **Frame**: the object normalized into [-0.5, 0.5]³ (`normalize: {p.get('normalize', 'cube')}`), +Z up.
- **Camera**: {p['projection']}{f", {p['yfov_deg']}° field of view" if p['projection'] == 'perspective' else ''},
  looking at the origin, up = +Z projected (or the camera file's up); row 0 is the top of the image.
  Camera-to-world `pose` (4×4, row-major) in the OpenGL camera frame: the camera looks along
  its −Z, +Y up, +X right (OpenCV's frame: `pose @ diag(1, −1, −1, 1)`). A pixel (row, col)
  at depth z (z-depth, object units) is the camera-frame point
  `((col + 0.5 − cx)·z/fx, −(row + 0.5 − cy)·z/fy, −z)` (orthographic: `(col + 0.5 − cx)/fx`,
  `−(row + 0.5 − cy)/fy`, fx = fy = pixels per object unit); `pose` takes it to the unit cube,
  and `inverse(source_to_unit) · (point, 1)` to the mesh file's own frame.
- **8-bit depth**: background 0; the foreground's z-depth mapped linearly to 1..255 within the
  view's own depth range, nearest = 255, farthest = 1: `z = depth_far − (v − 1)·(depth_far −
  depth_near)/254` for v ≥ 1.
- **Entropy**: Shannon entropy in bits of the 256-bin histogram of the 8-bit image, every
  pixel counted (`skimage.measure.shannon_entropy`).
- **Voxels**: `grid[i, j, k]`, i along x, j along y, k along z; {p['grid']}³ over the unit
  cube plus {p['pad']} empty voxels per side; a voxel is set where the surface meets it
  (`fill: {json.dumps(p['fill'])}`).

## How it was made

| param | value |
|---|---|
{params}

Depth backend `{p['renderer']}`; libraries: {versions}. A rebuild with the same params,
inputs and shaping code (the `config` hash) gives byte-identical shards.

## Licence and credit

The shards are derived from the input meshes; their licence applies (for ModelNet meshes:
Wu et al., "3D ShapeNets: A Deep Representation for Volumetric Shapes", CVPR 2015,
for research use).
"""
    return f"---\n{yaml_text}---\n{body}"


CHANNEL_TEXT = {
    "metric_depth": "`metric_depth`: PNG, 16-bit grey, z-depth = value × `metric_depth_unit` ({unit:.6g} object "
                    "units per step), 0 = background.",
    "normals": "`normals`: PNG, 8-bit RGB, the unit normal n of the surface in the unit cube's frame, facing the "
               "camera, as round((n + 1) × 127.5); (0, 0, 0) = background.",
    "shaded": "`shaded`: PNG, 8-bit grey, Lambertian under a light at the camera: round(255 × (0.2 + 0.8 cos)), "
              "cos between the normal and the ray to the camera; 0 = background.",
    "mask": "`mask`: PNG, 8-bit grey, 255 where the object is, 0 elsewhere.",
    "rgb": "`rgb`: PNG, 8-bit sRGB with alpha, the surface's base colour (textures, vertex colours, materials; "
           "decoded from sRGB, interpolated and filtered in linear light, encoded back to sRGB), {shading}; {alpha}.",
}
RGB_SHADING_TEXT = {"none": "unlit (the albedo)",
                    "headlight": "lit in linear light by the headlight of `shaded` (× (0.2 + 0.8 cos))"}
_GREY = ("a surface with no colour at all (no material, or a material file that could not be used) is grey, "
         "linear 0.8 (sRGB 231)")


def shading_text(record) -> str:
    """The card's words for the record's ``rgb_shading`` (a name or a list of lights)."""
    shading = check_shading(record)
    if isinstance(shading, str) and shading in RGB_SHADING_TEXT:
        return (RGB_SHADING_TEXT[shading] + "; " + _GREY + ", lit by the headlight of `shaded` whatever the "
                "shading, so that its shape shows")
    return ("lit by directional lights without shadows or ambient light (" + describe(shading) + "; directions "
            "toward the lights in the object frame, +Z up), through the glTF 2.0 metallic-roughness BRDF, each "
            "pixel's radiance averaged in linear light, clamped to [0, 1] and sRGB-encoded with no tone curve; "
            + _GREY + ", metallic 0, roughness 0.5")


def _views_text(rig: Rig) -> tuple[str, str]:
    """A short name of the rig's views, and their conventions, for the card."""
    if rig.rig == "grid":
        n_r, n_a = rig.n_rings, rig.n_azimuths
        return (f"{n_r} rings × {n_a} azimuths",
                f"view index = {n_a}·ring + azimuth. Ring r at polar angle {180 / (n_r + 1):g}°·(r+1) from +Z "
                f"(ring 0 looks down from above); azimuth a at {360 / n_a:g}°·a from +X, counter-clockwise about +Z "
                f"seen from above, at distance {rig.distance}. The entropy map is "
                f"`entropy.reshape({n_r}, {n_a})`, `[ring, azimuth]`.")
    if rig.rig == "circle-12":
        return ("one ring of 12, 30° above the equator",
                f"view = azimuth, at 30°·view from +X, counter-clockwise about +Z, 30° above the equator (polar "
                f"angle 60°), at distance {rig.distance} (MVCNN's circle of 12); ring is 0.")
    if rig.rig == "dodecahedron-20":
        return ("the 20 vertices of a regular dodecahedron",
                f"the vertices of a regular dodecahedron ((±1, ±1, ±1) and the cyclic permutations of "
                f"(0, ±1/φ, ±φ)) at distance {rig.distance}, ordered by polar angle from +Z, then azimuth from +X; "
                f"ring and azimuth are −1.")
    return (f"{rig.n_views} cameras of a camera file",
            "the cameras of the file the build named (positions and up vectors in the `cameras` param below), "
            "in file order; ring and azimuth are −1.")


def _size_category(n: int) -> str:
    for limit, name in ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K"),
                        (1_000_000, "100K<n<1M"), (10_000_000, "1M<n<10M")):
        if n < limit:
            return name
    return "n>10M"


def data_bytes(split_dir: Path, manifest: dict, opener=None) -> dict[str, int]:
    """Uncompressed bytes of each kind's shards (from the Parquet footers; 0 for NPZ).
    ``opener(name)``: the shard file ``name`` as an open binary file (default: under ``split_dir``)."""
    if manifest["format"] != "parquet":
        return {"views": 0, "objects": 0}
    import pyarrow.parquet as pq

    opener = opener or (lambda name: open(Path(split_dir) / name, "rb"))
    out = {}
    for kind in ("views", "objects"):
        total = 0
        for s in manifest["shards"]:
            with opener(s[kind]) as f:
                md = pq.ParquetFile(f).metadata
            total += sum(md.row_group(i).total_byte_size for i in range(md.num_row_groups))
        out[kind] = total
    return out


def write_split_card(split_dir: str | Path, manifest: dict, opener=None) -> Path:
    """``OUT/<split>/README.md`` for one split (atomic); ``opener``: as :func:`data_bytes`'s."""
    split_dir, split = Path(split_dir), manifest["split"]
    text = card_text({split: manifest}, {split: ""}, {split: data_bytes(split_dir, manifest, opener)})
    return atomic_write_bytes(split_dir / CARD, text.encode())


def write_root_card(out: str | Path) -> Path:
    """``OUT/README.md`` for every finished split under ``OUT`` (train first, then test, then
    the rest by name); a :class:`DatasetError` if there is none or they disagree."""
    out = Path(out)
    order = {"train": 0, "test": 1}
    found = sorted((p for p in out.iterdir() if p.is_dir() and (p / "manifest.json").is_file()),
                   key=lambda p: (order.get(p.name, 2), p.name)) if out.is_dir() else []
    if not found:
        raise DatasetError(f"{out}: no finished split (no <split>/manifest.json) to describe")
    manifests = {p.name: SplitReader(p).manifest for p in found}
    sizes = {p.name: data_bytes(p, manifests[p.name]) for p in found}
    return atomic_write_bytes(out / CARD, card_text(manifests, {s: f"{s}/" for s in manifests}, sizes).encode())
