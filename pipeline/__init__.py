"""more-data: multi-view depth datasets for MORE (entropy maps, best views, poses).

The per-object data path, as pure functions on numpy arrays::

    from pipeline import Rig, load_mesh, make_renderer, process_mesh
    v, f = load_mesh("chair_0001.off")
    obj = process_mesh(v, f, make_renderer("raster", Rig()))  # obj.voxels, obj.depth, obj.entropy

The package is layered; a module imports only from its own layer and the ones below:

- :mod:`pipeline.core`: errors, atomic files, the optional JIT, figures;
- :mod:`pipeline.geometry`: meshes, the unit cube, voxels, the 60-view rig, depth
  rendering and its 8-bit encoding, entropy, peaks, point clouds;
- :mod:`pipeline.config`: one dataclass per ``params.yaml`` section;
- :mod:`pipeline.data`: scanning a dataset, building, storing, verifying and exporting shards;
- :mod:`pipeline.learn`: the models, their training, view selection, prediction, evaluation;
- the applications: :mod:`pipeline.cli`, :mod:`pipeline.experiment`, :mod:`pipeline.bench`,
  :mod:`pipeline.show`.

Conventions live in one place each: the 60-view rig in :mod:`pipeline.geometry.rig`, the
8-bit depth encoding in :mod:`pipeline.geometry.depth`, the entropy in
:mod:`pipeline.geometry.entropy`, the voxel grid in :mod:`pipeline.geometry.voxelize`.
The names of ``_LAZY`` are importable from ``pipeline`` itself, each module loaded on
first use (so ``import pipeline`` is cheap and loads no PyTorch).
"""

__version__ = "0.1.0"

#: the public names and their modules, imported on first use (PyTorch only when needed)
_LAZY = {
    "DatasetError": "core.errors",
    "MeshError": "core.errors",
    "ObjectData": "data.process",
    "process_mesh": "data.process",
    "encode_depth": "geometry.depth",
    "entropy_map": "geometry.entropy",
    "image_entropy": "geometry.entropy",
    "view_entropies": "geometry.entropy",
    "load_mesh": "geometry.meshio",
    "parse_off": "geometry.meshio",
    "normalize": "geometry.normalize",
    "find_peaks": "geometry.peaks",
    "RENDERERS": "geometry.render",
    "make_renderer": "geometry.render",
    "N_AZIMUTHS": "geometry.rig",
    "N_RINGS": "geometry.rig",
    "N_VIEWS": "geometry.rig",
    "Rig": "geometry.rig",
    "ring_azimuth": "geometry.rig",
    "view_index": "geometry.rig",
    "voxelize": "geometry.voxelize",
    "Config": "config", "DataSpec": "config", "load_config": "config",
    "Prepared": "data.dataset", "prepare": "data.dataset", "read_prepared": "data.dataset", "scan": "data.dataset",
    "build_split": "data.build", "render_split": "data.build",
    "SplitReader": "data.shards", "view_points": "data.shards", "view_depth": "data.shards",
    "backproject": "geometry.cameras", "verify_split": "data.verify", "write_root_card": "data.card",
    "export_wds": "data.export",
    "ShardStream": "learn.torchdata", "ObjectViews": "learn.torchdata", "loader": "learn.torchdata",
    "NetworkPredictor": "learn.infer", "Predictor": "learn.infer", "Prediction": "learn.infer",
    "evaluate": "learn.evaluate",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'pipeline' has no attribute {name!r}")


__all__ = sorted(_LAZY)
