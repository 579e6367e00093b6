"""Reading ``params.yaml`` (parsed with yaml.safe_load, never evaluated) into settings."""

from __future__ import annotations

from pathlib import Path

from .build import RenderSettings
from .errors import DatasetError
from .rig import Rig

DEFAULT_PARAMS = Path("params.yaml")


def load_params(path: str | Path = DEFAULT_PARAMS) -> dict:
    """The params file as a dict ({} if it does not exist)."""
    import yaml

    path = Path(path)
    if not path.is_file():
        return {}
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise DatasetError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: top level must be a mapping")
    return data


def render_settings(params: dict, **overrides) -> RenderSettings:
    """RenderSettings from the ``frame``, ``voxels``, ``views`` and ``render`` sections (+ overrides)."""
    vox, views, ren = params.get("voxels", {}) or {}, params.get("views", {}) or {}, params.get("render", {}) or {}
    frame = params.get("frame", {}) or {}
    try:
        rig = Rig(n_rings=int(views.get("rings", 5)), n_azimuths=int(views.get("azimuths", 12)),
                  distance=float(views.get("distance", 2.0)), yfov_deg=float(views.get("yfov_deg", 60.0)),
                  image_size=int(views.get("image_size", 224)),
                  projection=str(overrides.pop("projection", None) or views.get("projection", "perspective")),
                  ortho_half_extent=float(views.get("ortho_half_extent", 0.9)))
        kw = dict(normalize=str(frame.get("normalize", "cube")),
                  grid=int(vox.get("grid", 50)), pad=int(vox.get("pad", 3)), fill=bool(vox.get("fill", False)),
                  rig=rig, renderer=str(ren.get("renderer", "open3d")),
                  shard_size=int(ren.get("shard_size", 64)), format=str(ren.get("format", "parquet")))
        kw.update({k: v for k, v in overrides.items() if v is not None})
        return RenderSettings(**kw)
    except (TypeError, ValueError) as e:
        raise DatasetError(f"bad render params: {e}") from None
