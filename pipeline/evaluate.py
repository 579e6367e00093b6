"""The paper's experiments on the test split (Tables 3-5, Fig. 8), as metrics and plots.

* single view: class and viewpoint accuracy over every test view (Table 3, "Full");
* multi view, canonical pose: class and pose accuracy voting over the predicted best
  views, beside all 60 views, k random views and the k views of highest true entropy
  (k = the number of predicted best views of that object) (Table 4);
* pose under rotation: every test mesh turned by each multiple of 30 degrees about +Z,
  re-normalized, re-voxelized and re-rendered, then predicted end to end;
* views chosen per class (Fig. 8), the confusion matrix, noise robustness (Table 5:
  Gaussian noise of sigma on the normalized mesh's vertices, re-rendered) and accuracy
  against the training fraction (Table 3).

Symmetric objects: an object is symmetric under a turn of d azimuth steps when its own
60 canonical views, shifted by d in azimuth, match themselves (mean silhouette IoU
>= 0.95 and mean 8-bit depth difference <= 8 where both hit). A pose counts as correct
when the predicted turn differs from the true one by such a d (d = 0 always) and the
ring offset is 0 (``pose_acc``); ``yaw_acc`` asks only the first (the turn about +Z,
whatever the ring offset voted).
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .dataset import safe_join
from .infer import Predictor, rotate_z, vote_class, vote_pose
from .meshio import load_mesh
from .normalize import normalize
from .shards import SplitReader, write_json
from .show import save_figure


@dataclass
class EvalConfig:
    rotations: list[int] = field(default_factory=lambda: list(range(12)))
    noise: list[float] = field(default_factory=lambda: [0.02, 0.04, 0.06, 0.08, 0.10])
    max_objects: int | None = None
    seed: int = 0


def symmetry_steps(depth: np.ndarray, n_rings: int, n_azimuths: int, iou_min: float = 0.95,
                   diff_max: float = 8.0) -> set[int]:
    """Azimuth turns (in steps) under which an object's (n_views, H, W) uint8 views match themselves."""
    d = depth.reshape(n_rings, n_azimuths, *depth.shape[1:]).astype(np.int16)
    hit = d > 0
    out = {0}
    for s in range(1, n_azimuths):
        he = np.roll(hit, s, axis=1)
        both = hit & he
        union = np.maximum((hit | he).sum(axis=(2, 3)), 1)
        if (both.sum(axis=(2, 3)) / union).mean() < iou_min:
            continue   # the silhouettes differ: no need to compare depths
        diff = np.abs(d - np.roll(d, s, axis=1))[both].mean() if both.any() else 255.0
        if diff <= diff_max:
            out.add(s)
    return out


def _objects_with_views(reader: SplitReader, limit: int | None):
    objs = reader.objects()
    views = reader.views()
    for i, o in enumerate(objs):
        if limit is not None and i >= limit:
            return
        imgs = [next(views) for _ in range(reader.n_views)]
        assert all(v["object_id"] == o["object_id"] for v in imgs), "views out of step with objects"
        yield o, np.stack([v["depth"] for v in imgs])


def evaluate(test_dir: str | Path, manifest: str | Path, models: str | Path, out: str | Path, cfg: EvalConfig,
             fraction_models: dict[float, Path] | None = None, log=print) -> dict:
    """Run every experiment; write ``out/metrics.json`` and the plots; return the metrics."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    reader = SplitReader(test_dir)
    pred = Predictor(models)
    if pred.classes != reader.classes:
        raise ValueError(f"models were trained on classes {pred.classes}, the test split has {reader.classes}")
    man = json.loads(Path(manifest).read_text())
    root = Path(man["root"])
    root = root if root.is_absolute() else Path(manifest).resolve().parent / root
    sources = {e["object_id"]: e["path"] for e in man["entries"]}
    n_r, n_a = pred.rig.n_rings, pred.rig.n_azimuths
    rng = np.random.default_rng(cfg.seed)
    strategies = ("best", "all", "random_k", "true_top_k")
    acc = {s: {"class": 0, "pose": 0, "yaw": 0} for s in strategies}
    sv_class = sv_view = n_views_total = 0
    views_per_class: dict[str, list[int]] = {c: [] for c in reader.classes}
    confusion = []
    rot_class = np.zeros(len(cfg.rotations))
    rot_pose = np.zeros(len(cfg.rotations))
    rot_yaw = np.zeros(len(cfg.rotations))
    noise_class = np.zeros(len(cfg.noise))
    n_obj = n_sym = 0
    for o, depth in _objects_with_views(reader, cfg.max_objects):
        n_obj += 1
        label = int(o["label"])
        cp, vp = pred.classify(depth)
        sv_class += int((cp.argmax(1) == label).sum())
        sv_view += int((vp.argmax(1) == np.arange(len(vp))).sum())
        n_views_total += len(vp)
        sym = symmetry_steps(depth, n_r, n_a)
        n_sym += len(sym) > 1
        emap = pred.entropy_maps(o["voxels"][None])[0]
        best = pred.best_views(emap)
        k = len(best)
        choice = {"best": best, "all": list(range(n_r * n_a)),
                  "random_k": sorted(rng.choice(n_r * n_a, size=k, replace=False).tolist()),
                  "true_top_k": np.argsort(-o["entropy"], kind="stable")[:k].tolist()}
        for s, views in choice.items():
            c, _, _ = vote_class(cp[views])
            (dr, da), _, _ = vote_pose(views, vp[views], n_a)
            acc[s]["class"] += c == label
            acc[s]["pose"] += dr == 0 and da in sym
            acc[s]["yaw"] += da in sym
            if s == "best":
                confusion.append((reader.classes[label], reader.classes[c]))
        views_per_class[o["class_name"]].append(k)
        # end to end from the mesh: turned, and noisy
        v, f = load_mesh(safe_join(root, sources[o["object_id"]]))
        v, _ = normalize(v, f)
        turned = pred.predict_many([(rotate_z(v, steps, n_a), f) for steps in cfg.rotations]) if cfg.rotations else []
        for i, (steps, r) in enumerate(zip(cfg.rotations, turned)):
            rot_class[i] += r["label"] == label
            yaw_ok = (r["pose"]["azimuth_steps"] - steps) % n_a in sym
            rot_pose[i] += r["pose"]["ring_steps"] == 0 and yaw_ok
            rot_yaw[i] += yaw_ok
        noisy = [(v + np.random.default_rng([cfg.seed, n_obj, i]).normal(0.0, sigma, v.shape), f)
                 for i, sigma in enumerate(cfg.noise)]
        for i, r in enumerate(pred.predict_many(noisy) if noisy else []):
            noise_class[i] += r["label"] == label
        if n_obj % 10 == 0:
            log(f"evaluate: {n_obj} objects")
    if n_obj == 0:
        raise ValueError(f"{test_dir}: no test objects")
    metrics = {
        "objects": n_obj, "symmetric_objects": n_sym,
        "single_view": {"class_acc": sv_class / n_views_total, "view_acc": sv_view / n_views_total},
        "multi_view": {s: {"class_acc": acc[s]["class"] / n_obj, "pose_acc": acc[s]["pose"] / n_obj,
                           "yaw_acc": acc[s]["yaw"] / n_obj} for s in strategies},
        "views_used": {"mean": float(np.mean([k for ks in views_per_class.values() for k in ks]))},
        "rotated": {"class_acc": float(rot_class.sum() / (n_obj * len(cfg.rotations))),
                    "pose_acc": float(rot_pose.sum() / (n_obj * len(cfg.rotations))),
                    "yaw_acc": float(rot_yaw.sum() / (n_obj * len(cfg.rotations))),
                    "per_rotation_pose_acc": {str(30 * s): float(a / n_obj) for s, a in zip(cfg.rotations, rot_pose)}},
        "noise": {f"{s:g}": float(a / n_obj) for s, a in zip(cfg.noise, noise_class)},
    }
    fractions = {"1": json.loads((Path(models) / "classifier" / "metrics.json").read_text())}
    for frac, d in sorted((fraction_models or {}).items(), reverse=True):
        mpath = Path(d) / "metrics.json"
        if mpath.is_file():
            fractions[f"{frac:g}"] = json.loads(mpath.read_text())
    metrics["train_fraction"] = {f: {"class_acc": m["test_class_acc"], "view_acc": m["test_view_acc"]}
                                 for f, m in fractions.items()}
    write_json(out / "metrics.json", metrics)
    _write_csv(out / "confusion.csv", ["actual", "predicted"], confusion)
    _write_csv(out / "noise.csv", ["sigma", "class_acc"], [(s, metrics["noise"][f"{s:g}"]) for s in cfg.noise])
    _write_csv(out / "train_fraction.csv", ["fraction", "class_acc", "view_acc"],
               [(f, m["class_acc"], m["view_acc"]) for f, m in metrics["train_fraction"].items()])
    _write_csv(out / "rotation.csv", ["rotation_deg", "pose_acc"],
               [(30 * s, a / n_obj) for s, a in zip(cfg.rotations, rot_pose)])
    _violin(views_per_class, out / "views_per_class.png")
    _confusion_png(confusion, reader.classes, out / "confusion.png")
    return metrics


def _write_csv(path: Path, header, rows) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    os.replace(tmp, path)


def _violin(views_per_class: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [c for c, ks in views_per_class.items() if ks]
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(names)), 4))
    data = [views_per_class[c] for c in names]
    ax.violinplot(data, showmedians=True)
    ax.set_xticks(range(1, len(names) + 1), names, rotation=30, ha="right")
    ax.set_ylabel("best views used")
    ax.set_title("views chosen per class (test split)")
    save_figure(fig, path)


def _confusion_png(pairs, classes, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = np.zeros((len(classes), len(classes)), int)
    for a, p in pairs:
        m[classes.index(a), classes.index(p)] += 1
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    ax.imshow(m, cmap="Blues")
    for i in range(len(classes)):
        for j in range(len(classes)):
            if m[i, j]:
                ax.text(j, i, m[i, j], ha="center", va="center", fontsize=8,
                        color="white" if m[i, j] > m.max() / 2 else "black")
    ax.set_xticks(range(len(classes)), classes, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(classes)), classes, fontsize=8)
    ax.set_xlabel("predicted (majority vote over the best views)")
    ax.set_ylabel("actual")
    save_figure(fig, path)
