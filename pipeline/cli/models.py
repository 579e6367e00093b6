"""The model commands: predict, scene, bench, experiment."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from ..config import RENDERERS, SceneConfig
from ..core.errors import DatasetError, MeshError
from . import app
from .common import PARAMS_OPT, Renderer, Split, Strategy, _config, _fail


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

    from ..geometry.meshio import load_mesh
    from ..learn.infer import NetworkPredictor
    from ..show import prediction_png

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
        from ..core.fileio import write_json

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
    from ..learn.infer import NetworkPredictor
    from ..learn.scene import load_points, recognize
    from ..show import overview_png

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
        from ..core.fileio import write_json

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
    from ..bench import report
    from ..data.listing import list_split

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
               table3: bool = typer.Option(False, "--table3", help="Add Table 3: the six classifiers "
                                           "trained on fractions of the training views and objects, and their "
                                           "figures (data/table3/; 46 min more in fp32 on 2 cores)."),
               target: Optional[list[str]] = typer.Option(None, help="Run only up to these stages "
                                                                     "(repeatable; default: card, verify, "
                                                                     "evaluate, and table3 with --table3)."),
               cpu: Optional[str] = typer.Option(None, help="Apply the profile's keys for this kind of CPU: "
                                                 "bf16 (native bf16) or fp32 (default: this machine's kind)."),
               dry_run: bool = typer.Option(False, "--dry-run", help="Print the dvc command and stop."),
               params_path: Path = PARAMS_OPT):
    """Build ROOT, train the paper's system and evaluate it with a params profile, as one `dvc exp run`.

    Run from the repository root. The outputs land where the default DAG puts them
    (data/shards, data/models, data/eval/metrics.json, with --table3 data/table3/metrics.json);
    `dvc exp show` lists the runs side by side; per-stage wall times go to
    data/experiment-times.json, which also says whether Table 3 ran.
    """
    from ..config import read_params
    from ..experiment import (cpu_kind, experiment_targets, isa_limits, limits_text, load_profile, overrides,
                              run_experiment)

    if not root.is_dir():
        _fail(f"{root}: not a folder")
    try:
        kind = cpu or cpu_kind()
        typer.echo(f"profile {profile}: the keys for a CPU {'with' if kind == 'bf16' else 'without'} native bf16 "
                   f"(cpu: {kind}{'' if cpu else ', this machine'})")
        if caps := isa_limits():
            typer.echo(f"instruction sets capped: {limits_text(caps)}")
        sets = [f"dataset.root={root.resolve()}"] + overrides(load_profile(profile, read_params(params_path), kind))
        targets = experiment_targets(table3, target)
        if dry_run:
            typer.echo(" ".join(["dvc", "exp", "run"] + (["-n", name] if name else [])
                                + [f"-S '{s}'" for s in sets] + targets))
            return
        result = run_experiment(sets, name, targets, echo=typer.echo, profile_cpu=kind)
    except DatasetError as e:
        _fail(str(e))
    typer.echo("\nstage wall times (s): " + ", ".join(f"{k} {v:g}" for k, v in result["stages"].items())
               + f"; total {result['total_s']:g}")
    for stage, phases in result["phases"].items():
        typer.echo(f"  {stage}: " + ", ".join(f"{k} {v:g}" for k, v in phases.items()))
    if result["table3"] is not True:
        typer.echo(f"Table 3: {result['table3']}")
