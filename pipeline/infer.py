"""Inference: best views -> majority votes for the class and the pose.

Pose convention: the object's rotation from its canonical (upright, front +X)
frame in rig steps. A view rendered from ``(ring, azimuth)`` that the
classifier recognizes as canonical viewpoint ``(ring', azimuth')`` says the
object is turned by ``(azimuth - azimuth') mod n_azimuths`` azimuth steps
(counter-clockwise about +Z, 30 degrees each) and ``ring - ring'`` ring steps.
Each selected view votes for its offset; the most votes win, ties broken by
the summed viewpoint confidence. The class is voted the same way, ties broken
by summed class probability.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from .rig import Rig


def vote_class(probs: np.ndarray) -> tuple[int, float, int]:
    """(n_views, n_classes) softmax -> ``(label, confidence, votes)``.

    Majority of the per-view argmax; ties by summed probability of the tied
    classes. Confidence = summed probability of the winner / n_views.
    """
    probs = np.asarray(probs, dtype=np.float64)
    pred = probs.argmax(1)
    votes = np.bincount(pred, minlength=probs.shape[1])
    score = probs.sum(0)
    best = max(range(probs.shape[1]), key=lambda c: (votes[c], score[c], -c))
    return int(best), float(score[best] / len(probs)), int(votes[best])


def pose_offsets(views: list[int], predicted: list[int], n_azimuths: int = 12) -> list[tuple[int, int]]:
    """Per view, ``(ring_steps, azimuth_steps)`` = rendered minus predicted viewpoint
    (azimuth mod ``n_azimuths``)."""
    out = []
    for v, p in zip(views, predicted):
        (r, a), (rp, ap) = divmod(int(v), n_azimuths), divmod(int(p), n_azimuths)
        out.append((r - rp, (a - ap) % n_azimuths))
    return out


def vote_pose(views: list[int], view_probs: np.ndarray, n_azimuths: int = 12) -> tuple[tuple[int, int], float, int]:
    """Views rendered and their (n, n_views) viewpoint softmax -> ``((ring_steps, azimuth_steps),
    confidence, votes)``; majority vote, ties by summed confidence of the voting views."""
    view_probs = np.asarray(view_probs, dtype=np.float64)
    pred = view_probs.argmax(1)
    offs = pose_offsets(views, pred.tolist(), n_azimuths)
    votes, conf = defaultdict(int), defaultdict(float)
    for o, p, row in zip(offs, pred, view_probs):
        votes[o] += 1
        conf[o] += row[p]
    best = max(votes, key=lambda o: (votes[o], conf[o], -abs(o[0]), -o[1]))
    return best, conf[best] / len(offs), votes[best]


def rotate_z(vertices: np.ndarray, steps: int, n_azimuths: int = 12) -> np.ndarray:
    """Turn vertices counter-clockwise about +Z by ``steps * 360/n_azimuths`` degrees."""
    t = np.radians(360.0 / n_azimuths * steps)
    c, s = np.cos(t), np.sin(t)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(vertices, np.float64) @ rot.T


class Predictor:
    """Loads the two trained models (``models/entropy/model.pt``, ``models/classifier/model.pt``)
    and predicts class and pose of meshes."""

    def __init__(self, models: str | Path = "data/models", renderer: str = "open3d", top_k: int | None = None):
        import torch

        from .render import make_renderer
        from .train import load_model

        models = Path(models)
        self.entropy_model, self.entropy_card = load_model(models / "entropy" / "model.pt")
        self.classifier, self.card = load_model(models / "classifier" / "model.pt")
        from .errors import DatasetError

        p = self.card.get("data_params")
        if p is None or self.entropy_card.get("data_params") is None:
            raise DatasetError(f"{models}: model cards lack the data params (trained by an older version; retrain)")
        if self.entropy_card["data_params"] != p:
            raise ValueError(f"{models}: the two models were trained on data made with different params")
        self.classes = self.card["classes"]
        self.grid, self.pad, self.fill = p["grid"], p["pad"], p["fill"]
        self.rig = Rig(n_rings=p["n_rings"], n_azimuths=p["n_azimuths"], distance=p["distance"],
                       yfov_deg=p["yfov_deg"], image_size=p["image_size"], projection=p["projection"],
                       ortho_half_extent=p["ortho_half_extent"])
        self.renderer = make_renderer(renderer, self.rig)
        self.top_k = top_k
        self._torch = torch

    # -- the steps, batched over objects or views
    def entropy_maps(self, voxels: np.ndarray) -> np.ndarray:
        """(N, 56, 56, 56) bool -> (N, rings, azimuths) predicted entropy maps."""
        torch = self._torch
        with torch.no_grad():
            x = torch.from_numpy(np.asarray(voxels, np.float32)[:, None])
            e = self.entropy_model(x).numpy()
        return e.reshape(len(e), self.rig.n_rings, self.rig.n_azimuths)

    def best_views(self, emap: np.ndarray) -> list[int]:
        """View indices of the peaks of a (rings, azimuths) map, best first (at most ``top_k``)."""
        from .peaks import find_peaks

        return [r * self.rig.n_azimuths + a for r, a in find_peaks(emap, top_k=self.top_k)]

    def classify(self, depth_u8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, H, W) uint8 views -> (class softmax (N, C), viewpoint softmax (N, 60)); the views are
        resized to the classifier's input size exactly as its training views were (viewcache)."""
        from .train import classify_views
        from .viewcache import resize_views

        lc, lv = classify_views(self.classifier, resize_views(depth_u8, self.card["image_size"]))
        torch = self._torch
        return torch.softmax(lc, 1).numpy(), torch.softmax(lv, 1).numpy()

    def predict(self, vertices: np.ndarray, faces: np.ndarray, source: str = "") -> dict:
        """The whole path on one validated mesh; returns the JSON-ready result."""
        from .depth import encode_depth_counts
        from .normalize import normalize
        from .voxelize import voxelize

        v, _ = normalize(vertices, faces)
        vox = voxelize(v, faces, grid=self.grid, pad=self.pad, fill=self.fill)
        emap = self.entropy_maps(vox[None])[0]
        views = self.best_views(emap)
        depth, _ = encode_depth_counts(self.renderer(v, faces, views=views))
        return self.decide(views, *self.classify(depth), emap=emap, source=source, depth=depth)

    def predict_points(self, points: np.ndarray, source: str = "") -> dict:
        """The same path for an object given as points (a scene candidate): voxels from the
        points, best views from the predicted map, splat depth views of the points."""
        from .depth import encode_depth_counts
        from .points import normalize_points, render_points, voxelize_points

        p, _ = normalize_points(points)
        vox = voxelize_points(p, grid=self.grid, pad=self.pad)
        emap = self.entropy_maps(vox[None])[0]
        views = self.best_views(emap)
        depth, _ = encode_depth_counts(render_points(p, self.rig, views=views))
        return self.decide(views, *self.classify(depth), emap=emap, source=source, depth=depth)

    def predict_many(self, meshes: list[tuple[np.ndarray, np.ndarray]]) -> list[dict]:
        """:meth:`predict` for several meshes, each network run once on the whole batch."""
        from .depth import encode_depth_counts
        from .normalize import normalize
        from .voxelize import voxelize

        norm = [(normalize(v, f)[0], f) for v, f in meshes]
        vox = np.stack([voxelize(v, f, grid=self.grid, pad=self.pad, fill=self.fill) for v, f in norm])
        emaps = self.entropy_maps(vox)
        views = [self.best_views(e) for e in emaps]
        depth = [encode_depth_counts(self.renderer(v, f, views=vs))[0] for (v, f), vs in zip(norm, views)]
        cp, vp = self.classify(np.concatenate(depth))
        out, start = [], 0
        for vs, e in zip(views, emaps):
            k = len(vs)
            out.append(self.decide(vs, cp[start:start + k], vp[start:start + k], emap=e))
            start += k
        return out

    def decide(self, views, class_probs, view_probs, emap=None, source="", depth=None) -> dict:
        label, conf, votes = vote_class(class_probs)
        (dr, da), pconf, pvotes = vote_pose(views, view_probs, self.rig.n_azimuths)
        step = 360.0 / self.rig.n_azimuths
        per_view = []
        for v, cp, vp in zip(views, class_probs, view_probs):
            r, a = divmod(int(v), self.rig.n_azimuths)
            c, p = int(cp.argmax()), int(vp.argmax())
            per_view.append({"view": int(v), "ring": r, "azimuth": a, "class": self.classes[c],
                             "class_prob": round(float(cp[c]), 4), "viewpoint": p,
                             "viewpoint_prob": round(float(vp[p]), 4)})
        out = {"source": source, "class": self.classes[label], "label": label, "confidence": round(conf, 4),
               "class_votes": votes,
               "pose": {"azimuth_steps": int(da), "azimuth_deg": float(da * step), "ring_steps": int(dr),
                        "confidence": round(pconf, 4), "votes": pvotes},
               "views_used": [int(v) for v in views], "per_view": per_view}
        if emap is not None:
            out["entropy_map"] = np.round(emap, 4).tolist()
        if depth is not None:
            out["_depth"] = depth
        return out


def prediction_png(result: dict, path: str | Path, n_azimuths: int = 12) -> Path:
    """A picture of the views used, each with its predicted class and viewpoint."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    depth = result["_depth"]
    n = len(depth)
    cols = min(n, 6)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.9 * rows + 0.6), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, img, pv in zip(axes.ravel(), depth, result["per_view"]):
        ax.imshow(img, cmap="gray", vmin=0, vmax=255)
        ok = pv["class"] == result["class"]
        ax.set_title(f"view {pv['view']} (r{pv['ring']}, a{pv['azimuth']})\n{pv['class']} {pv['class_prob']:.2f}"
                     f" | vp {pv['viewpoint']}", fontsize=8, color="black" if ok else "red")
    pose = result["pose"]
    fig.suptitle(f"{Path(result['source']).name}: {result['class']} (confidence {result['confidence']:.2f}), "
                 f"turned {pose['azimuth_deg']:g}° about +Z, ring offset {pose['ring_steps']}", fontsize=10)
    from .show import save_figure

    return save_figure(fig, path)
