"""The dataset commands: synth, render, prepare, verify, card, export, show."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from ..core.errors import DatasetError, MeshError
from . import app
from .common import (PARAMS_OPT, Backend, ExportFormat, Format, Renderer, ShardWriters, Split, _config, _fail,
                     _join, _local, _resolve_root)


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
    from ..data.synthetic import write_dataset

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
           antialias: Optional[bool] = typer.Option(None, "--antialias/--no-antialias",
                                                    help="rgb and shaded as area averages: mip-mapped textures, "
                                                         "8x8 samples where an edge crosses, alpha = coverage; "
                                                         "--no-antialias: one point sample per pixel, texel-exact "
                                                         "(default: render.antialias)."),
           rgb_shading: Optional[str] = typer.Option(None, help="The rgb channel's light: none (the albedo, "
                                                                "under even light), headlight (the shaded "
                                                                "channel's Lambertian term, in linear light) or "
                                                                "four-suns (key, fill, rim and bottom suns through "
                                                                "the glTF metallic-roughness BRDF); a list of "
                                                                "lights of your own goes in params.yaml "
                                                                "(default: render.rgb_shading)."),
           points: Optional[int] = typer.Option(None, min=0, help="Surface points with normals per object, the "
                                                               "objects column points (0: none; default: "
                                                               "render.points)."),
           strict: bool = typer.Option(False, help="Reject an object whose material files (an OBJ's MTL, a "
                                                   "texture) are missing or cannot be decoded, instead of "
                                                   "rendering those surfaces with the default material "
                                                   "(render.strict: true), and exit non-zero if any input is "
                                                   "rejected."),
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

    from ..data.build import build_split, build_summary
    from ..data.dataset import Prepared, read_prepared, scan
    from ..data.listing import read_listing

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
        if antialias is not None:
            spec = replace(spec, antialias=antialias)
        if strict:
            spec = replace(spec, strict=True)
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
                                                             progress=not quiet, listed=listed, up=cfg.dataset.up))
        split_out = _join(out, split.value)
        m = build_split(prepared, split_out, spec, run, limit=limit, progress=not quiet, wait=wait,
                        log=lambda msg: typer.echo(msg, err=True), object_cache=object_cache)
    except (DatasetError, MeshError, ValueError, OSError) as e:
        _fail(str(e))
    typer.echo(build_summary(m, split_out))
    if card:
        from ..data.card import write_root_card
        from ..data.store import is_url, root_card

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
    from ..data.dataset import prepare as prepare_splits

    cfg = _config(params_path)
    try:
        prepare_splits(_resolve_root(root, cfg, params_path), out, jobs=jobs, log=typer.echo,
                       listing=listing or cfg.dataset.listing, up=cfg.dataset.up)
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

    from ..data.verify import verify_split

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
    from ..data.card import write_root_card
    from ..data.store import is_url, root_card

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

    from ..data.export import export_wds
    from ..data.layouts import ExportRequest, export_layout
    from ..data.store import is_url, put_folder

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

    from ..data.shards import SplitReader
    from ..show import contact_sheet, view_sheet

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
