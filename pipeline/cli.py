"""The ``more-data`` command line."""

from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from .config import BACKENDS, FORMATS, RENDERERS, SHARD_WRITERS, SPLITS, STRATEGIES, SceneConfig
from .core.errors import DatasetError, MeshError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Build MORE multi-view depth datasets: voxel grids, 60 depth views and entropy maps "
                       "from ModelNet-style meshes, as sharded Parquet/NPZ.")


def _choices(name: str, values) -> type[Enum]:
    """A command-line choice list built from the config's tuple of names."""
    return Enum(name, {v: v for v in values}, type=str)


Split = _choices("Split", SPLITS)
Renderer = _choices("Renderer", RENDERERS)
Strategy = _choices("Strategy", STRATEGIES)
Format = _choices("Format", FORMATS)
Backend = _choices("Backend", BACKENDS)
ShardWriters = _choices("ShardWriters", SHARD_WRITERS)


class ExportFormat(str, Enum):
    wds = "wds"
    mvcnn = "mvcnn"
    viewgcn = "viewgcn"
    rotationnet = "rotationnet"
    nerf = "nerf"
    points = "points"


PARAMS_OPT = typer.Option(Path("params.yaml"), "--params", help="params.yaml to read defaults from "
                                                                "(missing file: built-in defaults).")


def _fail(msg: str, code: int = 1):
    typer.secho(f"error: {msg}", err=True, fg=typer.colors.RED)
    raise typer.Exit(code)


def _config(params_path: Path):
    """The params of ``params_path``, saying on stderr which file that was, or that there was
    none (then every setting is its built-in default, the config dataclasses')."""
    from .config import load_config

    try:
        cfg = load_config(params_path)
    except DatasetError as e:
        _fail(str(e))
    typer.echo(f"params: {params_path.resolve()}" if params_path.is_file() else
               f"params: none ({params_path} not found): the built-in defaults", err=True)
    return cfg


def _join(out: str, name: str):
    """``OUT/name`` for a local folder (a Path) or a store URL (a string)."""
    from .data.store import is_url

    return f"{out.rstrip('/')}/{name}" if is_url(out) else Path(out) / name


def _local(path: str, stack):
    """A local folder for ``path``: itself, or a temporary copy of a store URL (closed with ``stack``)."""
    from .data.store import fetch, is_url

    if not is_url(path):
        return Path(path)
    import tempfile

    return fetch(path, Path(stack.enter_context(tempfile.TemporaryDirectory())) / "copy")


def _resolve_root(root: Optional[Path], cfg, params_path: Path) -> Path:
    if root is not None:
        return root
    r = Path(cfg.dataset.root)
    return r if r.is_absolute() else params_path.resolve().parent / r


@app.command()
def synth(out: Path = typer.Argument(Path("data/synthetic"), help="Folder to write ROOT/<class>/<split>/*.off into."),
          seed: Optional[int] = typer.Option(None, help="Random seed; the same seed gives byte-identical files "
                                                        "(default: synthetic.seed)."),
          train: Optional[int] = typer.Option(None, help="Objects per class in the train split "
                                                         "(default: synthetic.train_per_class)."),
          test: Optional[int] = typer.Option(None, help="Objects per class in the test split "
                                                        "(default: synthetic.test_per_class)."),
          params_path: Path = PARAMS_OPT):
    """Generate the embedded synthetic ModelNet-style dataset (10 furniture classes)."""
    from .data.synthetic import write_dataset

    p = _config(params_path).synthetic
    paths = write_dataset(out, seed=p.seed if seed is None else seed,
                          per_split={"train": p.train_per_class if train is None else train,
                                     "test": p.test_per_class if test is None else test})
    typer.echo(f"wrote {len(paths)} meshes under {out}")


@app.command()
def render(split: Split = typer.Option(..., help="Which split to build."),
           root: Optional[Path] = typer.Option(None, help="Dataset root ROOT/<class>/<split>/<mesh>; "
                                                          "default: dataset.root in params.yaml."),
           out: str = typer.Option("data/shards", help="Output folder, or a store URL (s3://bucket/prefix, any "
                                                       "fsspec URL: built in .cache/staging, uploaded shard by "
                                                       "shard, manifest last); the split goes to OUT/<split>/."),
           manifest: Optional[Path] = typer.Option(None, help="Use this prepared split manifest (from `prepare`) "
                                                              "instead of scanning the root."),
           limit: Optional[int] = typer.Option(None, min=1, help="Only the first N objects of the split."),
           jobs: Optional[int] = typer.Option(None, min=0, help="Worker processes (0: all cores; "
                                                                "default: render.jobs in params, else all cores)."),
           renderer: Optional[Renderer] = typer.Option(None, help="Depth backend (default: render.renderer)."),
           fmt: Optional[Format] = typer.Option(None, "--format", help="Shard format (default: render.format)."),
           projection: Optional[str] = typer.Option(None, help="perspective or orthographic "
                                                               "(default: views.projection)."),
           rig: Optional[str] = typer.Option(None, help="The viewpoints: grid (the paper's 5 x 12), circle-12 "
                                                        "(MVCNN), dodecahedron-20 (RotationNet, View-GCN) or a "
                                                        "camera file (.csv: x,y,z[,up_x,up_y,up_z]; .json) "
                                                        "(default: views.rig)."),
           channel: Optional[list[str]] = typer.Option(None, "--channel", help="An image channel beside the 8-bit "
                                                       "depth, repeatable: metric_depth (16-bit), normals, shaded, "
                                                       "mask, rgb (the surface's colour: textures, vertex colours, "
                                                       "materials; RGBA) (default: render.channels)."),
           rgb_shading: Optional[str] = typer.Option(None, help="The rgb channel's light: none (the albedo, "
                                                                "under even light) or headlight (the shaded "
                                                                "channel's Lambertian term, in linear light); a "
                                                                "mesh with no colour is always lit "
                                                                "(default: render.rgb_shading)."),
           points: Optional[int] = typer.Option(None, min=0, help="Surface points with normals per object, the "
                                                               "objects column points (0: none; default: "
                                                               "render.points)."),
           strict: bool = typer.Option(False, help="Exit non-zero if any input is rejected."),
           backend: Optional[Backend] = typer.Option(None, help="local (joblib processes here) or dask "
                                                                "(default: render.backend)."),
           scheduler: Optional[str] = typer.Option(None, help="Dask scheduler address tls://HOST:PORT for "
                                                              "--backend dask (default: render.scheduler)."),
           ship_meshes: Optional[bool] = typer.Option(None, "--ship-meshes/--shared-root",
                                                      help="dask: send each mesh's bytes with its task, or let "
                                                           "workers read the root path they share "
                                                           "(default: render.ship_meshes, else ship)."),
           write_shards: Optional[ShardWriters] = typer.Option(
               None, help="Who writes the shards: driver (tasks send each object here, this process writes) or "
                          "workers (a task renders a whole shard and writes it to OUT itself, a store URL or a "
                          "folder the workers share; this process writes only the manifest). Same bytes "
                          "(default: render.write_shards)."),
           object_cache: Optional[Path] = typer.Option(None, help="Folder of objects rendered before, by "
                                                                  "mesh content and config: only meshes it lacks "
                                                                  "are rendered (and added to it)."),
           wait: bool = typer.Option(False, "--wait", help="If another render is writing OUT/<split>, wait for "
                                                           "it to finish (then resume from its shards) instead of "
                                                           "stopping at once."),
           card: bool = typer.Option(True, "--card/--no-card",
                                     help="Also rewrite OUT/README.md, the dataset card of every finished split "
                                          "(the split's own card, OUT/<split>/README.md, is always written; "
                                          "the DVC pipeline writes the root card in its `card` stage)."),
           params_path: Path = PARAMS_OPT,
           quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar.")):
    """Run one split end to end: load, normalize, voxelize, render every view (60 by default)
    with its camera and channels, entropy, shards.

    Rejected inputs (unreadable or degenerate meshes) are listed in the split's
    manifest.json with their reasons; the run goes on. Rerunning resumes: shards
    already written with the same settings are kept.
    """
    from dataclasses import replace

    from .data.build import build_split, build_summary
    from .data.dataset import Prepared, read_prepared, scan
    from .data.listing import read_listing

    cfg = _config(params_path)
    try:
        spec = cfg.data
        if projection:
            spec = replace(spec, rig=replace(spec.rig, projection=projection))
        if rig:
            spec = replace(spec, rig=replace(spec.rig, rig=rig, cameras=()))
        if channel:
            spec = replace(spec, channels=("depth", *(c for c in channel if c != "depth")))
        spec = replace(spec, **{k: v.value for k, v in (("renderer", renderer), ("format", fmt)) if v})
        if points is not None:
            spec = replace(spec, points=points)
        if rgb_shading is not None:
            spec = replace(spec, rgb_shading=rgb_shading)
        given = {"jobs": jobs, "backend": backend and backend.value, "scheduler": scheduler,
                 "ship_meshes": ship_meshes, "write_shards": write_shards and write_shards.value}
        run = replace(cfg.render, **{k: v for k, v in given.items() if v is not None})
        if manifest is not None:
            prepared = read_prepared(manifest)
            prepared.root = root or prepared.root
        else:
            root_dir = _resolve_root(root, cfg, params_path)
            listed = read_listing(root_dir, root_dir / cfg.dataset.listing) if cfg.dataset.listing else None
            prepared = Prepared(root_dir, split.value, *scan(root_dir, split.value, jobs=run.jobs or -1,
                                                             progress=not quiet, listed=listed))
        split_out = _join(out, split.value)
        m = build_split(prepared, split_out, spec, run, limit=limit, progress=not quiet, wait=wait,
                        log=lambda msg: typer.echo(msg, err=True), object_cache=object_cache)
    except (DatasetError, MeshError, ValueError, OSError) as e:
        _fail(str(e))
    typer.echo(build_summary(m, split_out))
    if card:
        from .data.card import write_root_card
        from .data.store import is_url, root_card

        try:
            typer.echo(f"dataset card: {root_card(out) if is_url(out) else write_root_card(out)}")
        except DatasetError as e:   # e.g. the other split was built with other params: say so, keep the split
            typer.secho(f"warning: no root dataset card: {e}", err=True, fg=typer.colors.YELLOW)
    if m["counts"]["rejected"]:
        for r in m["rejects"][:10]:
            typer.echo(f"  {r['source']}: {r['reason']}", err=True)
        if strict:
            raise typer.Exit(2)


@app.command()
def prepare(root: Optional[Path] = typer.Option(None, help="Dataset root (default: dataset.root in params.yaml)."),
            listing: Optional[Path] = typer.Option(None, help="A CSV or JSON Lines file under the root listing the "
                                                              "meshes: path, class, split, optionally object_id "
                                                              "(default: dataset.listing; none: the ModelNet "
                                                              "layout ROOT/<class>/<split>/)."),
            out: Path = typer.Option(Path("data/manifest"), help="Folder for <split>.json manifests."),
            jobs: int = typer.Option(0, min=0, help="Worker processes for hashing and checking (0: all cores)."),
            params_path: Path = PARAMS_OPT):
    """List every mesh of each split with class, label, sha256 and counts (or why it is unusable)."""
    from .data.dataset import prepare as prepare_splits

    cfg = _config(params_path)
    try:
        prepare_splits(_resolve_root(root, cfg, params_path), out, jobs=jobs, log=typer.echo,
                       listing=listing or cfg.dataset.listing)
    except DatasetError as e:
        _fail(str(e))


@app.command()
def verify(where: str = typer.Argument(..., metavar="PATH", help="A split folder (OUT/<split>) or a folder of "
                                                                  "splits (OUT), or a store URL of either (read "
                                                                  "from a local copy)."),
           quick: bool = typer.Option(False, help="Only manifest, checksums and shard metadata; "
                                                  "skip decoding every image."),
           jobs: int = typer.Option(0, min=0, help="Worker processes decoding row groups in parallel (0: all cores).")):
    """Check a dataset: schema, counts, checksums, PNGs, 60 views per object, voxel padding, entropies."""
    import contextlib

    from .data.verify import verify_split

    stack = contextlib.ExitStack()
    try:
        path = _local(where, stack)
    except DatasetError as e:
        _fail(str(e))
    name = lambda s: where if s == path else _join(where, s.name)  # noqa: E731  (as given, not the copy)
    splits = [path] if (path / "manifest.json").exists() else sorted(
        p for p in path.iterdir() if p.is_dir() and (p / "manifest.json").exists()) if path.is_dir() else []
    if not splits:
        _fail(f"{where}: no manifest.json here or in its subfolders (not a more-data dataset)")
    bad = 0
    for s in splits:
        problems = verify_split(s, deep=not quick, jobs=jobs)
        if problems:
            bad += 1
            typer.secho(f"{name(s)}: {len(problems)} problem(s)", err=True, fg=typer.colors.RED)
            for p in problems[:50]:
                typer.echo(f"  {p.replace(str(s), name(s))}", err=True)   # the store's names, not the copy's
        else:
            m = json.loads((s / "manifest.json").read_text())
            typer.echo(f"{name(s)}: ok ({m['counts']['objects']} objects, {m['counts']['views']} views, "
                       f"{len(m['shards'])} shard(s))")
    stack.close()
    if bad:
        raise typer.Exit(1)


@app.command()
def card(out: str = typer.Argument("data/shards", help="Dataset folder OUT (with <split>/ folders), or a store "
                                                         "URL of one.")):
    """Write OUT/README.md: a Hugging Face dataset card of every finished split (configs `views` and
    `objects`, features, counts, params, conventions), so `datasets.load_dataset(OUT, "views")` works."""
    from .data.card import write_root_card
    from .data.store import is_url, root_card

    try:
        typer.echo(f"wrote {root_card(out) if is_url(out) else write_root_card(out)}")
    except (DatasetError, OSError) as e:
        _fail(str(e))


@app.command()
def export(split_dir: str = typer.Argument(..., help="A finished split folder (OUT/<split>), or a store URL of one."),
           out: str = typer.Option(..., help="Folder (wds: or store URL) to write into; export every split of a "
                                             "build into the same folder (its manifest is written last)."),
           fmt: ExportFormat = typer.Option(ExportFormat.wds, "--format",
                                            help="wds: WebDataset tars, one sample per object. mvcnn: "
                                                 "<class>/<split>/<object>_<channel>_v001.png, 12 views of a "
                                                 "circle-12 build (mvcnn_pytorch). viewgcn: the same tree, 20 views "
                                                 "of a dodecahedron-20 build (View-GCN). rotationnet: "
                                                 "<split>/<class>/<object>_001.png in its case-2 vertex order. nerf: "
                                                 "per object images, depth, masks and transforms.json. points: "
                                                 "<class>/<object>.txt of x,y,z,nx,ny,nz surface samples "
                                                 "(PointNet++). docs/consumers.md."),
           channel: Optional[str] = typer.Option(None, help="The image of mvcnn, viewgcn, rotationnet and nerf: any "
                                                            "channel the build holds (shaded, rgb, depth, normals, "
                                                            "metric_depth, mask); default: rgb for nerf when the "
                                                            "build has it, else shaded."),
           root: Optional[Path] = typer.Option(None, help="points: the dataset root of the source meshes, to sample "
                                                          "them when the build has no points column (each is "
                                                          "checked against the build's sha256)."),
           points: Optional[int] = typer.Option(None, min=1, help="points: samples per object; default: the "
                                                                "build's points column (render.points), copied, "
                                                                "else 10,000 sampled from the meshes (--root)."),
           seed: int = typer.Option(0, help="points: the sampling seed (with the mesh's sha256); another seed "
                                            "than 0 samples the meshes anew (--root)."),
           depth: bool = typer.Option(True, "--depth/--no-depth", help="nerf: write each frame's 16-bit metric "
                                                                        "depth (needs the metric_depth channel)."),
           mask: bool = typer.Option(True, "--mask/--no-mask", help="nerf: write each frame's mask (needs the "
                                                                     "mask channel)."),
           jobs: int = typer.Option(0, min=0, help="Worker processes, one shard each (0: all cores); the output "
                                                   "does not depend on it."),
           compress: bool = typer.Option(True, "--gzip/--no-gzip", help="wds: write .tar.gz (about the size of the "
                                                                         "Parquet shards) or plain .tar."),
           quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar.")):
    """Export a built split for other training code: WebDataset tars, or the layouts that MVCNN,
    View-GCN, RotationNet, NeRF tools and point-cloud networks read unchanged."""
    import contextlib
    import tempfile

    from .data.export import export_wds
    from .data.layouts import ExportRequest, export_layout
    from .data.store import is_url, put_folder

    with contextlib.ExitStack() as stack:
        try:
            if fmt != ExportFormat.wds:
                if is_url(out):
                    _fail(f"{out}: the {fmt.value} layout is written to a local folder (only wds goes to a store)")
                req = ExportRequest(fmt.value, channel=channel, root=str(root) if root else None, n_points=points,
                                    seed=seed, nerf_depth=depth, nerf_mask=mask)
                m = export_layout(_local(split_dir, stack), out, req, jobs=jobs, progress=not quiet,
                                  log=lambda s: typer.echo(s, err=True))
                typer.echo(f"{m['split']}: {m['objects']} objects as {fmt.value}, {len(m['files'])} files under {out} "
                           f"(manifest: {_join(out, 'export-' + m['split'] + '.json')})")
                return
            local_out = Path(stack.enter_context(tempfile.TemporaryDirectory())) if is_url(out) else Path(out)
            m = export_wds(_local(split_dir, stack), local_out, compress=compress, progress=not quiet)
            if is_url(out):
                put_folder(local_out, out)
        except (DatasetError, OSError) as e:
            _fail(str(e))
    typer.echo(f"{m['split']}: {m['samples']} samples in {len(m['shards'])} tar(s) under {out} "
               f"(urls: {_join(out, m['urls'])})")


@app.command()
def show(object_id: str = typer.Argument(..., help="Object id (in a ModelNet tree the mesh file's stem, "
                                                   "e.g. chair_0001)."),
         data: Path = typer.Option(Path("data/shards"), help="Dataset folder OUT (with <split>/ folders)."),
         split: Optional[Split] = typer.Option(None, help="Only look in this split."),
         output: Optional[Path] = typer.Option(None, "--output", "-o", help="PNG to write (default: OBJECT_ID.png)."),
         channel: str = typer.Option("depth", help="The channel to show: depth, or one the split was rendered "
                                                   "with (metric_depth, normals, shaded, mask, rgb).")):
    """Write a PNG of an object's views: on the paper's grid a 5x12 contact sheet beside its
    entropy map, best views marked; on another rig (or for another channel) every view in rows."""
    import numpy as np

    from .data.shards import SplitReader
    from .show import contact_sheet, view_sheet

    splits = [data / split.value] if split else sorted(p for p in data.iterdir() if (p / "manifest.json").exists())
    for s in splits:
        try:
            reader = SplitReader(s)
        except DatasetError as e:
            _fail(str(e))
        if channel not in reader.channels:
            _fail(f"{s}: no {channel!r} channel (this split has {', '.join(reader.channels)})")
        views = [v for v in reader.views() if v["object_id"] == object_id]
        if views:
            views.sort(key=lambda v: v["view"])
            obj = next(o for o in reader.objects(columns=["object_id", "class_name"]) if o["object_id"] == object_id)
            images = np.stack([v[channel] for v in views])
            ent = np.array([v["entropy"] for v in views])
            path = output or Path(object_id.replace("/", "__") + ".png")   # an id may hold folders
            title = f"{object_id} ({obj['class_name']}, {s.name}, {reader.rig.rig} rig, {channel})"
            if reader.rig.is_grid and channel == "depth":
                contact_sheet(images, ent, path, title=title, n_rings=reader.rig.n_rings,
                              n_azimuths=reader.rig.n_azimuths)
            else:
                view_sheet(images, ent, path, title=title, columns=reader.rig.n_azimuths if reader.rig.is_grid else 12)
            typer.echo(f"wrote {path}")
            return
    _fail(f"object {object_id!r} not found under {data}")


def _selection(params: Path, **overrides):
    """The view selection: params.yaml's ``select`` section, with command-line overrides."""
    from dataclasses import replace

    return replace(_config(params).select, **{k: v for k, v in overrides.items() if v is not None})


MESH_SUFFIXES = (".off", ".obj", ".ply", ".stl", ".glb", ".gltf")


def _mesh_paths(items: list[Path]) -> list[Path]:
    """Files as given; folders -> their mesh files (recursive, sorted); quoted globs expanded."""
    import glob

    out = []
    for item in items:
        if item.is_dir():
            out += sorted(p for p in item.rglob("*") if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
        elif not item.exists() and any(c in str(item) for c in "*?["):
            out += sorted(Path(p) for p in glob.glob(str(item), recursive=True) if Path(p).is_file())
        else:
            out.append(item)
    return out


@app.command()
def predict(meshes: list[Path] = typer.Argument(..., help="Mesh files (OFF, OBJ, PLY, STL, GLB...), folders "
                                                         "(every mesh below) or quoted globs."),
            models: Path = typer.Option(Path("data/models"), help="Folder with classifier/model.pt and "
                                                                  "entropy/, utility/ and shape/model.pt "
                                                                  "(from `dvc repro`)."),
            renderer: Optional[Renderer] = typer.Option(None, help="Depth backend for the selected views "
                                                                   "(default: the one the training data used)."),
            strategy: Optional[Strategy] = typer.Option(None, help="How views are chosen: peaks (of the "
                                                                   "predicted entropy map, the paper), spread "
                                                                   "(entropy, kept apart), utility (the predicted "
                                                                   "utility map, kept apart), fixed (the training "
                                                                   "objects' mean utility), coverage (spread over "
                                                                   "the sphere) (default: params.yaml `select`)."),
            views: Optional[int] = typer.Option(None, min=0, help="Views to use (0: as many as the map has "
                                                                  "peaks; default: params.yaml `select.k`)."),
            stop_class: Optional[float] = typer.Option(None, min=0, max=1, help="Adaptive views: stop taking "
                                                       "views once the class posterior reaches this, and the yaw "
                                                       "posterior --stop-yaw (0: always all the views; default: "
                                                       "params.yaml `select.stop_class`)."),
            stop_yaw: Optional[float] = typer.Option(None, min=0, max=1, help="The yaw posterior that must be "
                                                     "reached too (default: params.yaml `select.stop_yaw`)."),
            shape: bool = typer.Option(True, "--shape/--no-shape", help="The shape network's class and yaw as "
                                       "the prior the views update, at params.yaml `select.shape_class` and "
                                       "`select.shape_yaw` (--no-shape: the views alone, the paper)."),
            png: Optional[Path] = typer.Option(None, help="Also write a PNG of the views used and their "
                                                          "predictions (one mesh only)."),
            output: Optional[Path] = typer.Option(None, "--output", "-o", help="Write the JSON here: the result "
                                                  "of one mesh, or an array for several (default: standard "
                                                  "output, one JSON line per mesh for several)."),
            params: Path = PARAMS_OPT):
    """Predict class and pose (yaw about +Z) of meshes: utility (or entropy) model -> chosen views ->
    classifier -> votes, the views rendered and classified one at a time until the votes are
    confident (select.stop_class, select.stop_yaw).

    The models load once for all meshes; a mesh that cannot be read gives a line with
    its `error` and the others go on (exit 1 at the end). The JSON lists the views in the
    order taken, with the posteriors after each. Timing goes to standard error.
    """
    import time

    from .geometry.meshio import load_mesh
    from .learn.infer import NetworkPredictor
    from .show import prediction_png

    t0 = time.perf_counter()
    paths = _mesh_paths(meshes)
    if not paths:
        _fail("no mesh files found in " + ", ".join(map(str, meshes)))
    if png and len(paths) > 1:
        _fail("--png takes one mesh")
    try:
        sel = _selection(params, strategy=strategy.value if strategy else None, k=views, stop_class=stop_class,
                         stop_yaw=stop_yaw, **({} if shape else {"shape_class": 0.0, "shape_yaw": 0.0}))
        pred = NetworkPredictor(models, renderer=renderer.value if renderer else None, selection=sel)
    except (DatasetError, ValueError) as e:
        _fail(str(e))
    t1 = time.perf_counter()
    results, failed, taken = [], 0, 0
    for path in paths:
        try:
            pr = pred.predict(*load_mesh(path), source=str(path))
        except (DatasetError, MeshError, ValueError) as e:
            if len(paths) == 1:
                _fail(str(e))
            r, failed = {"source": str(path), "error": str(e)}, failed + 1
        else:
            if png:
                prediction_png(pr, png, pred.rig.n_azimuths)
            r = pr.to_json()
            taken += len(pr.views_used)
        results.append(r)
        if len(paths) > 1 and not output:
            typer.echo(json.dumps(r))
    t2 = time.perf_counter()
    if output:
        from .core.fileio import write_json

        write_json(output, results[0] if len(paths) == 1 else results)
    elif len(paths) == 1:
        typer.echo(json.dumps(results[0], indent=2))
    typer.echo(f"predict: {len(paths)} mesh(es) in {t2 - t1:.2f} s ({1000 * (t2 - t1) / len(paths):.1f} ms per mesh, "
               f"{taken / len(paths):.1f} views rendered per mesh of at most {sel.k or 'the peaks'}) after "
               f"{t1 - t0:.2f} s loading the models", err=True)
    if failed:
        typer.secho(f"error: {failed} of {len(paths)} meshes could not be predicted", err=True, fg=typer.colors.RED)
        raise typer.Exit(1)


@app.command()
def scene(path: Path = typer.Argument(..., help="Point cloud (PLY, PCD, XYZ) or depth image (PNG, with "
                                                 "--intrinsics)."),
          models: Path = typer.Option(Path("data/models"), help="Folder with the trained models."),
          intrinsics: Optional[str] = typer.Option(None, help="fx,fy,cx,cy of the depth camera (depth images)."),
          depth_scale: float = typer.Option(1000.0, help="Depth image units per scene unit (1000: mm -> m)."),
          plane_distance: float = typer.Option(SceneConfig.plane_distance,
                                               help="RANSAC inlier distance for the table plane, scene units."),
          cluster_eps: float = typer.Option(SceneConfig.cluster_eps, help="Euclidean clustering radius, scene units."),
          min_points: int = typer.Option(SceneConfig.min_points, help="Smallest cluster kept as an object candidate."),
          png: Optional[Path] = typer.Option(None, help="Write a top-down overview PNG with boxes and labels."),
          output: Optional[Path] = typer.Option(None, "--output", "-o", help="Write the JSON here "
                                                                             "(default: standard output)."),
          params: Path = PARAMS_OPT):
    """Find the objects on a table in a scene and recognize each: label, confidence, pose, oriented box."""
    from .learn.infer import NetworkPredictor
    from .learn.scene import load_points, recognize
    from .show import overview_png

    p = SceneConfig(plane_distance=plane_distance, cluster_eps=cluster_eps, min_points=min_points)
    try:
        intr = tuple(float(x) for x in intrinsics.split(",")) if intrinsics else None
        if intr is not None and len(intr) != 4:
            raise ValueError("--intrinsics takes four numbers: fx,fy,cx,cy")
        pts = load_points(path, intr, depth_scale)
        result = recognize(pts, NetworkPredictor(models, selection=_selection(params)), p, source=str(path))
    except (DatasetError, ValueError) as e:
        _fail(str(e))
    if png:
        overview_png(pts, result, png)
    if output:
        from .core.fileio import write_json

        write_json(output, result)
    else:
        typer.echo(json.dumps(result, indent=2))


@app.command()
def bench(root: Path = typer.Argument(Path("../shared/modelnet-sample/ModelNet10"),
                                      help="A ModelNet-style folder of meshes."),
          split: Split = typer.Option(Split.test, help="Which split's meshes to time."),
          jobs: int = typer.Option(2, min=1, help="Worker processes for the end-to-end run."),
          renderer: list[Renderer] = typer.Option(list(RENDERERS), "--renderer",
                                                  help="Depth backends to time side by side, the first against the "
                                                       "others (repeat the option; pyrender uses the GPU through "
                                                       "EGL where one is present)."),
          limit: Optional[int] = typer.Option(None, min=1, help="Only the first N meshes."),
          baseline: bool = typer.Option(True, help="Also time the straightforward per-view baseline.")):
    """Print ms per object for each step of each depth path (and a straightforward per-view baseline), then
    end-to-end objects/s and memory per worker, all measured in the same run."""
    from .bench import report
    from .data.listing import list_split

    try:
        files = list_split(root, split.value)
    except DatasetError as e:
        _fail(str(e))
    files = files[:limit] if limit else files
    if not files:
        _fail(f"no meshes in {root} for split {split.value}")
    report(files, root, split.value, jobs, tuple(r.value for r in renderer), baseline=baseline, limit=limit,
           echo=typer.echo)


@app.command()
def experiment(root: Path = typer.Argument(..., help="A ModelNet-style folder ROOT/<class>/<train|test>/*.off "
                                                     "(e.g. a full ModelNet10)."),
               profile: Path = typer.Option(Path("profiles/modelnet10.yaml"), help="Params profile: the "
                                            "params.yaml keys to set for this run (default: the real-data "
                                            "profile)."),
               name: Optional[str] = typer.Option(None, help="Experiment name in `dvc exp show` "
                                                             "(default: DVC picks one)."),
               target: Optional[list[str]] = typer.Option(None, help="Run only up to these stages "
                                                                     "(repeatable; default: the whole DAG)."),
               cpu: Optional[str] = typer.Option(None, help="Apply the profile's keys for this kind of CPU: "
                                                 "bf16 (native bf16) or fp32 (default: this machine's kind)."),
               dry_run: bool = typer.Option(False, "--dry-run", help="Print the dvc command and stop."),
               params_path: Path = PARAMS_OPT):
    """Build ROOT and train and evaluate both models with a params profile, as one `dvc exp run`.

    Run from the repository root. The outputs land where the default DAG puts them
    (data/shards, data/models, data/eval/metrics.json); `dvc exp show` lists the runs
    side by side; per-stage wall times go to data/experiment-times.json.
    """
    from .config import read_params
    from .experiment import cpu_kind, isa_limits, limits_text, load_profile, overrides, run_experiment

    if not root.is_dir():
        _fail(f"{root}: not a folder")
    try:
        kind = cpu or cpu_kind()
        typer.echo(f"profile {profile}: the keys for a CPU {'with' if kind == 'bf16' else 'without'} native bf16 "
                   f"(cpu: {kind}{'' if cpu else ', this machine'})")
        if caps := isa_limits():
            typer.echo(f"instruction sets capped: {limits_text(caps)}")
        sets = [f"dataset.root={root.resolve()}"] + overrides(load_profile(profile, read_params(params_path), kind))
        if dry_run:
            typer.echo(" ".join(["dvc", "exp", "run"] + (["-n", name] if name else [])
                                + [f"-S '{s}'" for s in sets] + list(target or [])))
            return
        result = run_experiment(sets, name, list(target or []), echo=typer.echo, profile_cpu=kind)
    except DatasetError as e:
        _fail(str(e))
    typer.echo("\nstage wall times (s): " + ", ".join(f"{k} {v:g}" for k, v in result["stages"].items())
               + f"; total {result['total_s']:g}")
    for stage, phases in result["phases"].items():
        typer.echo(f"  {stage}: " + ", ".join(f"{k} {v:g}" for k, v in phases.items()))
