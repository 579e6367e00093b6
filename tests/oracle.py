"""Predictors with known answers, for tests of the model-driven paths (predict, evaluate, scene).

``OraclePredictor`` knows the canonical meshes: it classifies a view by its nearest view
among their 60 canonical renders (mean absolute 8-bit difference at 32x32), so it names
the true class and viewpoint of any canonical view; its probabilities fall off with the
distance, so a view between two viewpoints shares its mass between them. Its entropy map
of a voxel grid is the true map of the canonical object with the most similar grid, and
so is its utility map (the utility of its own answers on that object's canonical views,
:func:`pipeline.learn.utility.view_utility`). ``ConstantPredictor`` always says class 0,
viewpoint 0, and predicts flat maps.
"""

import numpy as np

from pipeline.geometry.depth import encode_depth_counts
from pipeline.geometry.entropy import entropy_from_counts
from pipeline.config import SelectConfig
from pipeline.learn.infer import Predictor
from pipeline.data.process import prepare_mesh
from pipeline.learn.utility import view_utility
from pipeline.learn.viewcache import resize_views

SIZE = 32

#: the paper's rule of the view selection: every chosen view, the class by its vote, the yaw by the
#: views' majority, no shape prior (SelectConfig's defaults are params.yaml's adaptive rule)
PAPER_SELECT = {"yaw_fusion": "vote", "stop_class": 0.0, "stop_yaw": 0.0, "shape_class": 0.0, "half_turn_iou": 0.0}


def paper_select(*args, **kw) -> SelectConfig:
    """``SelectConfig(*args, **kw)`` with :data:`PAPER_SELECT` for the keys not given."""
    return SelectConfig(*args, **{**PAPER_SELECT, **kw})


class OraclePredictor(Predictor):
    def __init__(self, meshes: dict, data_params: dict, temperature: float = 2.0, **kw):
        """``meshes``: {class name: (vertices, faces)} in canonical pose, one per class."""
        super().__init__(list(meshes), data_params, **kw)
        self.temperature = temperature
        gallery, grids, maps = [], [], []
        for v, f in meshes.values():
            v, grid, _ = prepare_mesh(v, f, self.spec)
            depth, counts = encode_depth_counts(self.renderer(v, f))
            gallery.append(resize_views(depth, SIZE).reshape(len(depth), -1).astype(np.float32))
            grids.append(grid)
            maps.append(entropy_from_counts(counts).reshape(self.rig.n_rings, self.rig.n_azimuths))
        self.gallery = np.stack(gallery)              # (C, n_views, SIZE*SIZE)
        self.grids, self.maps = np.stack(grids), np.stack(maps)
        # its utility maps: what its own answers on each canonical object's views are worth
        umaps = []
        for c, g in enumerate(self.gallery):
            cp, vp = self._classify_flat(g)
            umaps.append(view_utility(cp, vp, c, {0}, self.rig.n_azimuths).reshape(self.rig.n_rings, -1))
        self.umaps = np.stack(umaps)
        self.mean_utility = self.umaps.mean(0).ravel()

    def _nearest(self, voxels) -> list[int]:
        out = []
        for g in np.asarray(voxels, bool):
            iou = (g & self.grids).sum((1, 2, 3)) / np.maximum((g | self.grids).sum((1, 2, 3)), 1)
            out.append(int(iou.argmax()))
        return out

    def entropy_maps(self, voxels):
        return self.maps[self._nearest(voxels)]

    def utility_maps(self, voxels):
        return self.umaps[self._nearest(voxels)]

    def classify(self, depth_u8):
        return self._classify_flat(resize_views(depth_u8, SIZE).reshape(len(depth_u8), -1))

    def _classify_flat(self, views):
        x = np.asarray(views, np.float32).reshape(len(views), 1, 1, -1)
        d = np.abs(x - self.gallery[None]).mean(-1)   # (N, C, n_views)
        cls = _softmax(-d.min(2) / self.temperature)
        best = d.min(2).argmin(1)
        view = _softmax(-d[np.arange(len(d)), best] / self.temperature)
        return cls, view


class ConstantPredictor(Predictor):
    def entropy_maps(self, voxels):
        return np.zeros((len(voxels), self.rig.n_rings, self.rig.n_azimuths))

    utility_maps = entropy_maps

    def classify(self, depth_u8):
        n = len(depth_u8)
        cls = np.full((n, len(self.classes)), 0.1 / max(len(self.classes) - 1, 1))
        cls[:, 0] = 0.9
        view = np.full((n, self.rig.n_views), 0.1 / (self.rig.n_views - 1))
        view[:, 0] = 0.9
        return cls, view


def _softmax(z):
    z = z - z.max(1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(1, keepdims=True)
