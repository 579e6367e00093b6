"""The paper's experiments on the test split (Tables 3-5, Fig. 8), as metrics and plots.

Each experiment is one function returning its table, in :mod:`pipeline.learn.view_tables` (on the
rendered test views, read once into :mod:`pipeline.learn.records`) and
:mod:`pipeline.learn.end_to_end` (from the changed meshes, in worker processes); this module runs
them and writes the report:

* :func:`single_view`: class and viewpoint accuracy over every test view (Table 3, "Full");
* :func:`multi_view`: class and pose (yaw) accuracy voting over the chosen views, beside
  all 60 views, k random views and the k views of highest true entropy (k = the number
  of views the predictor chose for that object) (Table 4), with the pose of each yaw
  fusion beside the configured one (:func:`pose_fusions`) and per class (:func:`pose_per_class`);
* :func:`adaptive`: the chosen views taken in order until the stopping rule
  (:mod:`pipeline.learn.adaptive`) stops: class and pose accuracy and the mean number of
  views, overall and per class; :func:`adaptive_sweep` the same for a grid of thresholds;
* :func:`selection_curve`: the same votes against the number of views k for each view
  selection strategy (:mod:`pipeline.learn.selection`);
* :func:`turned`: every test mesh turned about +Z by each multiple of 30 degrees,
  re-normalized, re-voxelized, re-rendered and predicted end to end (discrete pose:
  the paper's vote);
* :func:`continuous`: every test mesh turned by random (seeded) angles: median yaw
  error and accuracy within 15 and 30 degrees, of the continuous yaw and of the vote;
* :func:`noisy`: Gaussian noise of sigma on the normalized mesh's vertices (Table 5);
* :func:`shape_tables`: the shape network alone (class and pose from the voxels), the views
  alone and the two fused (:class:`pipeline.learn.adaptive.ShapePrior`), over all views, the
  chosen views and the adaptive views, overall, per class and as confusions; and its entropy and
  utility maps against the truth, beside the entropy and utility models';
* views chosen per class (Fig. 8), the confusion matrix, the objects called symmetric.

Symmetric objects: an object is symmetric under a turn of d azimuth steps when its own
60 canonical views, shifted by d in azimuth, match themselves: silhouette IoU >= 0.98 on
average and >= 0.95 in every view, and mean 8-bit depth difference <= 3 where both hit.
A yaw counts as correct when it differs from the true turn by such a d (d = 0 always).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import EvalConfig
from ..core.fileio import write_csv, write_json
from ..core.timing import phase
from ..data.dataset import read_prepared
from ..data.shards import SplitReader
from .end_to_end import collect_variants, continuous, noisy, start_variants, turned
from .infer import NetworkPredictor, Predictor
from .plots import adaptive_png, confusion_png, selection_curve_png, views_per_class_png
from .records import object_records
from .view_tables import (SHAPE_TABLES, adaptive, adaptive_sweep, curve_margins, multi_view, pose_fusions,
                          pose_per_class, selection_curve, shape_tables, single_view, utility_model_fit)


def evaluate(test_dir: str | Path, manifest: str | Path, models: str | Path, out: str | Path, cfg: EvalConfig,
             predictor: Predictor | None = None, selection=None, log=print) -> dict:
    """Run every experiment; write ``out/metrics.json`` and the plots; return the metrics.

    ``predictor``: default the trained models under ``models``, rendering with the
    renderer recorded in the test shards' manifest; ``selection`` its view selection.
    Table 3 (the fraction classifiers) is not among them: :mod:`pipeline.learn.table3`.
    """
    reader = SplitReader(test_dir)
    reader.require_grid("the evaluation (view selection and the pose)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if predictor is None:
        predictor = NetworkPredictor(models, renderer=reader.manifest["params"]["renderer"], selection=selection)
    pred = predictor
    from ..core.errors import DatasetError

    if pred.classes != reader.classes:
        raise DatasetError(f"models were trained on classes {pred.classes}, the test split has {reader.classes}")
    n_a = pred.rig.n_azimuths
    prepared = read_prepared(manifest)
    root, sources = prepared.root, prepared.sources()
    with phase("test objects classified (all views)", log):
        records = object_records(reader, pred, sources, cfg.max_objects, log=log)
    if not records:
        raise DatasetError(f"{test_dir}: no test objects")
    # in worker processes the turned and noisy meshes are under way while this one makes the tables
    pending = start_variants(records, root, pred, cfg)
    with phase("multi-view tables, adaptive sweep, selection curve", log):
        mv, confusion, per_class = multi_view(records, pred, cfg.seed)
        mv["adaptive"] = adaptive(records, pred)
        sweep = adaptive_sweep(records, pred)
        curve = selection_curve(records, pred.rig, cfg.curve_k, pred.selection, cfg.seed, pred.mean_utility)
    with phase("turned and noisy meshes (end to end)", log):
        variants = collect_variants(pending, log=log)
    with phase("shape network alone, views alone, fused", log):
        shape, shape_confusion = shape_tables(records, pred)
    symmetric = [(r.object_id, r.class_name, " ".join(str(s) for s in sorted(r.symmetric) if s))
                 for r in records if len(r.symmetric) > 1]
    metrics = {
        "objects": len(records), "symmetric_objects": len(symmetric),
        "selection": {"strategy": pred.selection.strategy, "k": pred.selection.k,
                      "min_distance": pred.selection.min_distance, "vote": pred.selection.vote,
                      "renderer": pred.renderer_name},
        "single_view": single_view(records),
        "multi_view": mv,
        "views_used": {"mean": float(np.mean([k for ks in per_class.values() for k in ks]))},
        "pose_fusions": pose_fusions(records, pred),
        "pose_per_class": pose_per_class(records, pred),
        "curve_margins": curve_margins(curve, pred.selection.strategy),
        "utility_model": utility_model_fit(records, pred.mean_utility),
        "rotated": turned(records, variants, n_a),
        "continuous_yaw": continuous(records, variants, n_a),
        "noise": noisy(records, variants),
        "end_to_end_random_views": ({"rotated": turned(records, variants, n_a, True),
                                     "continuous_yaw": continuous(records, variants, n_a, True),
                                     "noise": noisy(records, variants, True)} if cfg.random_baseline else {}),
        "shape": shape,
    }
    write_json(out / "metrics.json", metrics)
    write_csv(out / "confusion.csv", ["actual", "predicted"], confusion)
    if shape_confusion:
        write_csv(out / "shape_confusion.csv", ["actual", *SHAPE_TABLES], shape_confusion)
        confusion_png([(row[0], row[1]) for row in shape_confusion], reader.classes, out / "shape_confusion.png")
    write_csv(out / "symmetric.csv", ["object_id", "class", "steps"], symmetric)
    write_csv(out / "noise.csv", ["sigma", "class_acc"], sorted((float(s), a) for s, a in metrics["noise"].items()))
    write_csv(out / "rotation.csv", ["rotation_deg", "pose_acc"],
               [(d, a) for d, a in metrics["rotated"].get("per_rotation_pose_acc", {}).items()])
    write_csv(out / "selection_curve.csv", list(curve[0]), [list(r.values()) for r in curve])
    selection_curve_png(curve, out / "selection_curve.png", "test split")
    write_csv(out / "adaptive_sweep.csv", list(sweep[0]), [list(r.values()) for r in sweep])
    adaptive_png(sweep, out / "adaptive.png", "test split", chosen=mv["adaptive"], all_views=mv["all"])
    views_per_class_png(per_class, out / "views_per_class.png")
    confusion_png(confusion, reader.classes, out / "confusion.png")
    return metrics
