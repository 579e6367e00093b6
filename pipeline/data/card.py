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
from ..geometry.voxelize import padded_size
from .shards import SplitReader

CARD = "README.md"


def _features(kind: str, classes: list[str], n_views: int) -> list[dict]:
    """The ``datasets`` features (YAML list form) of one shard kind, column for column."""
    label = {"name": "label", "dtype": {"class_label": {"names": {str(i): c for i, c in enumerate(classes)}}}}
    if kind == "views":
        return [{"name": "object_id", "dtype": "string"}, label,
                {"name": "view", "dtype": "int16"}, {"name": "ring", "dtype": "int8"},
                {"name": "azimuth", "dtype": "int8"}, {"name": "depth", "dtype": "image"},
                {"name": "entropy", "dtype": "float32"}]
    return [{"name": "object_id", "dtype": "string"}, {"name": "class_name", "dtype": "string"}, label,
            {"name": "split", "dtype": "string"}, {"name": "source", "dtype": "string"},
            {"name": "source_sha256", "dtype": "string"}, {"name": "voxels", "dtype": "binary"},
            {"name": "entropy", "list": "float32", "length": n_views}]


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
    n_rings, n_az = p["n_rings"], p["n_azimuths"]
    n_views, size, grid = n_rings * n_az, p["image_size"], padded_size(p["grid"], p["pad"])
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
            {"config_name": kind, "features": _features(kind, classes, n_views),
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
    body = f"""
# MORE multi-view depth dataset

Made by more-data (`more-data render`; its `pipeline/` package) from {inputs}
input meshes ({', '.join(splits)}): every mesh normalized into the unit cube, voxelized to a
{grid}³ grid, rendered as {size}×{size} depth images from {n_views} viewpoints
({n_rings} rings × {n_az} azimuths) and labelled with the Shannon entropy of each view, as
in the paper "MORE: Simultaneous Multi-View 3D Object Recognition and Pose Estimation"
(T. Parisotto, S. Mukherjee, H. Kasaei, Autonomous Robots).

| split | objects | views | rejected inputs | shards | config |
|---|---|---|---|---|---|
{rows}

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
  grayscale, {size}×{size}), `entropy` (bits). One row per object and view; an object's
  {n_views} views are consecutive, in view order.
- `objects`: `object_id`, `class_name`, `label`, `split`, `source` (the mesh's path
  under the dataset root), `source_sha256`, `voxels` (the {grid}³ boolean grid,
  `numpy.packbits` of the C-order array: `np.unpackbits(np.frombuffer(b, np.uint8))[:{grid ** 3}]
  .reshape({grid}, {grid}, {grid})`), `entropy` ({n_views} floats, the entropy map in view order).

## Conventions

- **View index** = {n_az}·ring + azimuth. Ring r at polar angle 30°·(r+1) from +Z (ring 0
  looks down from above); azimuth a at 30°·a from +X, counter-clockwise about +Z seen from
  above. The entropy map is `entropy.reshape({n_rings}, {n_az})`, `[ring, azimuth]`.
- **Frame**: the object normalized into [-0.5, 0.5]³ (`normalize: {p.get('normalize', 'cube')}`), +Z up.
- **Camera**: {p['projection']}{f", {p['yfov_deg']}° field of view" if p['projection'] == 'perspective' else ''},
  at distance {p['distance']} looking at the origin, up = +Z projected; row 0 is the top of the image.
- **8-bit depth**: background 0; the foreground's z-depth mapped linearly to 1..255 within the
  view's own depth range, nearest = 255, farthest = 1.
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
