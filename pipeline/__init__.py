"""more-data: multi-view depth datasets for MORE (entropy maps, best views, poses).

The per-object data path, as pure functions on numpy arrays::

    from pipeline import Rig, load_mesh, make_renderer, process_mesh
    v, f = load_mesh("chair_0001.off")
    obj = process_mesh(v, f, make_renderer("open3d", Rig()))  # obj.voxels, obj.depth, obj.entropy

Conventions live in one place each: the 60-view rig in :mod:`pipeline.rig`, the
8-bit depth encoding in :mod:`pipeline.depth`, the entropy in
:mod:`pipeline.entropy`, the voxel grid in :mod:`pipeline.voxelize`.
"""

from .depth import encode_depth
from .entropy import entropy_map, image_entropy, view_entropies
from .errors import DatasetError, MeshError
from .meshio import load_mesh, parse_off
from .normalize import normalize
from .peaks import find_peaks
from .process import ObjectData, process_mesh
from .render import RENDERERS, make_renderer
from .rig import N_AZIMUTHS, N_RINGS, N_VIEWS, Rig, ring_azimuth, view_index
from .voxelize import voxelize

__version__ = "0.1.0"

__all__ = [
    "DatasetError", "MeshError", "N_AZIMUTHS", "N_RINGS", "N_VIEWS", "ObjectData", "RENDERERS", "Rig",
    "encode_depth", "entropy_map", "find_peaks", "image_entropy", "load_mesh", "make_renderer",
    "normalize", "parse_off", "process_mesh", "ring_azimuth", "view_entropies", "view_index", "voxelize",
]
