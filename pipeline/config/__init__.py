"""Every setting of the pipeline: one dataclass per ``params.yaml`` section.

The section's keys are the dataclass's field names and the dataclass is the only place
a default lives (``params.yaml`` states the values a run uses). :func:`load_config`
reads the whole file (``yaml.safe_load``, never evaluated) into a :class:`Config`;
:func:`section` builds one dataclass from one section and names unknown keys. The
camera rig (section ``views``) is :class:`pipeline.geometry.rig.Rig`, the convention's home.

:class:`DataSpec` is what shapes a split's bytes (frame, voxels, rig, depth backend,
storage): its flat :meth:`DataSpec.params` record is stored in every manifest and model
card, and :meth:`DataSpec.from_params` reads one back.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from ..core.errors import DatasetError
from ..geometry.channels import check_channels
from ..geometry.lights import as_record, check_shading
from ..geometry.meshio import UP_AXES
from ..geometry.render import RENDERERS, TRIANGLE_BACKENDS
from ..geometry.rig import Rig
from ..geometry.voxelize import GRID, PAD, padded_size
from .evaluation import STRATEGIES, VOTES, EvalConfig, SelectConfig, _choice  # noqa: F401 (re-exported)

DEFAULT_PARAMS = Path("params.yaml")
NORMALIZE_MODES = ("cube", "yaw")
SCHEDULES = ("plateau", "onecycle")
SUBSAMPLES = ("views", "objects")      # what train_classifier.train_fraction keeps (pipeline.learn.train)
FRACTIONS = {"third": 0.3333, "tenth": 0.1, "twentieth": 0.05}   # Table 3's fractions of the training data
PRECISIONS = ("auto", "fp32", "bf16")   # pipeline.learn.models.autocast_dtype
FORMATS = ("parquet", "npz")            # shard formats (pipeline.data.shards)
BACKENDS = ("local", "dask")            # where render's work runs (pipeline.data.build)
SHARD_WRITERS = ("driver", "workers")   # who writes render's shards (pipeline.data.build)
SPLITS = ("train", "test")

# Objects per shard when render.shard_size is 0 (auto): a Parquet shard holds
# PARQUET_SHARD_OBJECTS objects (about 200 MB of views on ModelNet10 at 224 px); an NPZ
# shard is read whole, so it holds as many objects as fit NPZ_SHARD_BYTES of decoded views.
PARQUET_SHARD_OBJECTS = 2048
NPZ_SHARD_BYTES = 256 * 2 ** 20


def default_shard_size(fmt: str, n_views: int, image_size: int) -> int:
    """Objects per shard when ``render.shard_size`` is 0 (auto)."""
    if fmt == "npz":
        return max(1, min(PARQUET_SHARD_OBJECTS, NPZ_SHARD_BYTES // (n_views * image_size ** 2)))
    return PARQUET_SHARD_OBJECTS


# ---------------------------------------------------------------- data
@dataclass(frozen=True)
class DatasetConfig:
    """``dataset``: the meshes. ``root`` (relative to params.yaml): a ModelNet-style folder
    ``ROOT/<class>/<split>/*.off``, or, with ``listing``, the folder the listing's paths are
    relative to; ``listing``: a CSV or JSON Lines file under ``root`` (path relative to it)
    with the columns path, class, split and optionally object_id and up (:mod:`pipeline.data.listing`);
    ``up``: the meshes' up axis (a row's ``up`` wins), turned into the project's +Z up."""

    root: str = "data/synthetic"
    listing: str | None = None
    up: str = "z"             # the meshes' up axis, z or y (ShapeNet's OBJ); glTF is always +Y up, turned to +Z

    def __post_init__(self):
        _choice("dataset", "up", self.up, UP_AXES)


@dataclass(frozen=True)
class SyntheticConfig:
    """``synthetic``: the embedded default dataset."""

    seed: int = 0
    train_per_class: int = 30
    test_per_class: int = 10


@dataclass(frozen=True)
class FrameConfig:
    """``frame``: how a mesh is put into the unit cube (:func:`pipeline.geometry.normalize.normalize`)."""

    normalize: str = "cube"

    def __post_init__(self):
        _choice("frame", "normalize", self.normalize, NORMALIZE_MODES)


@dataclass(frozen=True)
class VoxelConfig:
    """``voxels``: ``grid`` voxels per side over the unit cube, ``pad`` empty voxels per side."""

    grid: int = GRID
    pad: int = PAD
    fill: bool = False

    def __post_init__(self):
        if self.grid < 1 or self.pad < 0:
            raise ValueError("voxels.grid must be positive and voxels.pad non-negative")

    @property
    def size(self) -> int:
        """Voxels per side of the padded grid (:func:`pipeline.geometry.voxelize.padded_size`)."""
        return padded_size(self.grid, self.pad)


@dataclass(frozen=True)
class RenderConfig:
    """``render``: the depth backend, the storage, and how the work is spread (``jobs``,
    ``backend``, ``scheduler``, ``ship_meshes``, ``solo_faces``, ``write_shards`` never change
    the bytes)."""

    renderer: str = "raster"
    shard_size: int = 0        # objects per shard; 0: auto (default_shard_size)
    format: str = "parquet"
    jobs: int = 0
    backend: str = "local"
    scheduler: str | None = None
    ship_meshes: bool = True
    solo_faces: int = 250_000  # meshes with more triangles run one at a time, alone (memory bound)
    write_shards: str = "driver"   # driver: tasks return objects, the driver writes; workers: a task per shard
    channels: tuple = ("depth",)   # depth (always), metric_depth, normals, shaded, mask, rgb (geometry/channels.py)
    points: int = 2048         # surface points with normals per object (objects column points); 0: none
    rgb_shading: str | tuple = "none"  # the rgb channel's light: none (the albedo), headlight, four-suns or a list of
                                       # lights {direction, irradiance, colour} (geometry/lights.py)
    antialias: bool = True     # rgb and shaded as area averages (geometry/antialias.py); false: one point sample per pixel
    strict: bool = False       # a material file that cannot be used (missing MTL or texture) rejects the object;
                               # false: its surfaces get the default material, the object's record names it

    def __post_init__(self):
        for key in ("antialias", "strict"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"render.{key} must be true or false, not {getattr(self, key)!r}")
        _choice("render", "renderer", self.renderer, RENDERERS)
        object.__setattr__(self, "rgb_shading", check_shading(self.rgb_shading))
        if not isinstance(self.rgb_shading, str) or self.rgb_shading == "four-suns":
            if not self.antialias and "rgb" in self.channels:
                raise ValueError("render.rgb_shading: a light rig needs render.antialias: true (the lit colour is "
                                 "an area average only)")
        if isinstance(self.channels, str):
            raise ValueError(f"render.channels must be a list of channel names, not {self.channels!r}")
        object.__setattr__(self, "channels", check_channels(self.channels, self.renderer,
                                                            self.renderer in TRIANGLE_BACKENDS))
        _choice("render", "format", self.format, FORMATS)
        _choice("render", "backend", self.backend, BACKENDS)
        _choice("render", "write_shards", self.write_shards, SHARD_WRITERS)
        if self.shard_size < 0:
            raise ValueError("render.shard_size must be 0 (auto) or a positive number of objects")
        if isinstance(self.points, bool) or not isinstance(self.points, int) or self.points < 0:
            raise ValueError(f"render.points must be 0 (none) or a positive number of points, not {self.points!r}")


@dataclass(frozen=True)
class DataSpec:
    """Every knob that shapes the data of a split: frame, voxels, rig, depth backend, storage.

    ``shard_size`` 0 means auto: :attr:`objects_per_shard` is then
    :func:`default_shard_size` of the format and rig; manifests record the
    number used."""

    frame: FrameConfig = field(default_factory=FrameConfig)
    voxels: VoxelConfig = field(default_factory=VoxelConfig)
    rig: Rig = field(default_factory=Rig)
    renderer: str = RenderConfig.renderer
    shard_size: int = RenderConfig.shard_size
    format: str = RenderConfig.format
    channels: tuple = RenderConfig.channels
    points: int = RenderConfig.points
    rgb_shading: str | tuple = RenderConfig.rgb_shading
    antialias: bool = RenderConfig.antialias
    strict: bool = RenderConfig.strict

    def __post_init__(self):
        checked = RenderConfig(renderer=self.renderer, shard_size=self.shard_size, format=self.format,
                               channels=self.channels, points=self.points,
                               rgb_shading=self.rgb_shading, antialias=self.antialias,
                               strict=self.strict)   # validates
        object.__setattr__(self, "channels", checked.channels)
        object.__setattr__(self, "rgb_shading", checked.rgb_shading)

    @property
    def objects_per_shard(self) -> int:
        return self.shard_size or default_shard_size(self.format, self.rig.n_views, self.rig.image_size)

    def params(self) -> dict:
        """The flat record stored in manifests, shard metadata and model cards."""
        return {**asdict(self.frame), **asdict(self.voxels), **asdict(self.rig), "renderer": self.renderer,
                "shard_size": self.objects_per_shard, "format": self.format, "channels": list(self.channels),
                "points": self.points, **({"rgb_shading": as_record(self.rgb_shading)} if "rgb" in self.channels else {}),
                **({"antialias": self.antialias} if {"rgb", "shaded"} & set(self.channels) else {}),
                **({"strict": True} if self.strict else {})}   # a default build keeps the record it always had

    @classmethod
    def from_params(cls, p: dict) -> "DataSpec":
        """The spec of a flat record (data made before ``normalize`` existed: ``cube``; before
        ``points``: none). ``rgb_shading`` is in the record only when ``rgb`` is a channel (it
        shapes nothing else), so a build without ``rgb`` keeps the record it always had."""
        pick = lambda c: c(**{f.name: p[f.name] for f in fields(c) if f.name in p})  # noqa: E731
        return cls(frame=pick(FrameConfig), voxels=pick(VoxelConfig), rig=Rig.from_params(p),
                   **{k: (tuple(p[k]) if k == "channels" else p[k])
                      for k in ("renderer", "shard_size", "format", "channels", "rgb_shading") if k in p},
                   points=p.get("points", 0),   # a record of rgb or shaded without the key: point sampled
                   antialias=p.get("antialias", RenderConfig.antialias if not {"rgb", "shaded"} & set(p.get(
                       "channels", ())) else False), strict=p.get("strict", False))

    @classmethod
    def from_config(cls, cfg: "Config") -> "DataSpec":
        return cls(frame=cfg.frame, voxels=cfg.voxels, rig=cfg.views, renderer=cfg.render.renderer,
                   shard_size=cfg.render.shard_size, format=cfg.render.format, channels=cfg.render.channels,
                   points=cfg.render.points, rgb_shading=cfg.render.rgb_shading, antialias=cfg.render.antialias,
                   strict=cfg.render.strict)


# ---------------------------------------------------------------- training
@dataclass
class EntropyConfig:
    """``train_entropy``; the defaults are params.yaml's (the embedded default dataset's); where
    the paper differs, its value is in the comment."""

    epochs: int = 8             # the paper: 30
    batch: int = 16
    lr: float = 5e-4            # the paper: 5e-5 (needs far more epochs)
    schedule: str = "plateau"   # plateau: ReduceLROnPlateau on the validation MAE (the paper); onecycle
    lr_factor: float = 0.3
    lr_min: float = 3e-7
    patience: int = 3
    filters: int = 8
    hidden: int = 512
    conv_dropout: float = 0.25
    fc_dropout: float = 0.5
    pool: int = 4
    val_fraction: float = 0.1
    seed: int = 0
    workers: int = 0            # DataLoader worker processes (the objects are small)
    precision: str = "fp32"     # or auto: bf16 autocast on a CPU with native bf16, fp16 on a GPU; or bf16.
                                # fp32: with the sparse first layers, bf16 is slower here (README "Training")

    def __post_init__(self):
        _choice("train_entropy", "schedule", self.schedule, SCHEDULES)
        _choice("train_entropy", "precision", self.precision, PRECISIONS)


@dataclass
class ClassifierConfig:
    """``train_classifier``; the defaults are params.yaml's (the embedded default dataset's); where
    the paper differs, its value is in the comment."""

    backbone: str = "mobilenet_v2"   # mobilenet_v2, vgg16 (the paper's) or convnet (small, for CPUs)
    width: int = 32                  # convnet: channels of its first stage
    weights: str | None = None
    input_size: int = 64             # the classifier's input size (views are resized once, viewcache); paper: 224
    coarse_size: int = 0             # the first epochs train on views of this size (0: none; see coarse_epochs)
    coarse_share: float = 0.0        # ... the first floor(coarse_share * epochs) of them, not validated
    epochs: int = 3                  # the paper: 10
    batch: int = 32
    views_per_object: int = 0        # views drawn per training object each epoch (0: all of them)
    lr: float = 1e-3                 # the paper: 1e-4
    schedule: str = "plateau"        # plateau: ReduceLROnPlateau on the validation loss (the paper); onecycle
    weight_decay: float = 0.0
    lr_factor: float = 0.5
    lr_min: float = 1e-8
    patience: int = 2
    train_fraction: float = 1.0
    subsample: str = "views"         # what train_fraction keeps: views (the paper's Table 3: that fraction of
                                     # all training views, every object keeping one) or objects (of the objects)
    val_fraction: float = 0.1
    val_views: int = 0               # views validated per held-out object, drawn once (0: all of them)
    val_epochs: int = 0              # epochs validated: the last val_epochs (0: all); the kept one is of them
    test_views: int = 0              # views tested per test object, drawn once (0: all of them)
    seed: int = 0
    threads: int = 0                 # torch CPU threads (0: torch's default, one per core)
    precision: str = "auto"          # as train_entropy.precision
    label_smoothing: float = 0.0     # of the class and the viewpoint cross-entropy
    aug_scale: float = 0.0           # training views zoomed by 1 + U(-s, s) (pipeline.learn.augment)
    aug_shift: float = 0.0           # ... and shifted by U(-s, s) of the view's width
    aug_depth: float = 0.0           # foreground depth codes stretched by 1 + U(-s, s)
    aug_erase: float = 0.0           # probability of erasing one rectangle of the view

    def __post_init__(self):
        _choice("train_classifier", "schedule", self.schedule, SCHEDULES)
        _choice("train_classifier", "precision", self.precision, PRECISIONS)
        _choice("train_classifier", "subsample", self.subsample, SUBSAMPLES)
        if not 0 < self.train_fraction <= 1:
            raise ValueError(f"train_classifier.train_fraction must be in (0, 1], not {self.train_fraction}")
        if not 0 <= self.coarse_share < 1:
            raise ValueError(f"train_classifier.coarse_share must be in [0, 1), not {self.coarse_share}")
        if self.coarse_share > 0 and not 0 < self.coarse_size < self.input_size:
            raise ValueError(f"train_classifier.coarse_share {self.coarse_share} needs a coarse_size between 0 "
                             f"and input_size {self.input_size}, not {self.coarse_size}")

    @property
    def coarse_epochs(self) -> int:
        """The first epochs, trained on views of ``coarse_size`` (progressive resizing): the
        early epochs learn coarse shapes at a fraction of the operations, the rest at
        ``input_size``, on which alone the model is validated and tested."""
        return int(self.coarse_share * self.epochs) if self.coarse_size else 0


@dataclass
class UtilityLabelConfig:
    """``utility_labels``: out-of-sample view utilities of the training objects
    (:mod:`pipeline.learn.utility`). ``folds`` classifiers, each with ``train_classifier``'s
    config but ``epochs``, each trained on the other folds' objects (never on the
    validation objects) and labelling its own fold."""

    folds: int = 2
    epochs: int = 3
    input_size: int = 0         # the fold classifiers' view size, to train and to label (0: train_classifier's)
    yaw_weight: float = 0.5     # utility = (1 - w) P(true class) + w P(right yaw)
    seed: int = 0

    def __post_init__(self):
        if self.folds < 2 or self.epochs < 1 or not 0 <= self.yaw_weight <= 1 or self.input_size < 0:
            raise ValueError("utility_labels: folds >= 2, epochs >= 1, input_size >= 0 and yaw_weight in [0, 1]")

    def fold_config(self, cls: ClassifierConfig) -> ClassifierConfig:
        """The fold classifiers' config: ``cls`` with ``epochs``, trained on every object of
        the other folds, on views of ``input_size`` (``cls.input_size`` if 0); progressive
        resizing stays where ``cls.coarse_size`` is smaller than that size."""
        size = self.input_size or cls.input_size
        coarse = cls.coarse_size if cls.coarse_size < size else 0
        return replace(cls, epochs=self.epochs, train_fraction=1.0, subsample="views", input_size=size,
                       coarse_size=coarse,
                       coarse_share=cls.coarse_share if coarse else 0.0)


@dataclass
class UtilityModelConfig(EntropyConfig):
    """``train_utility``: the utility model, the paper's entropy 3D CNN (:class:`EntropyConfig`'s
    fields) trained on the utility labels instead of the entropies."""


@dataclass
class ShapeConfig:
    """``train_shape``: the shape network (:class:`pipeline.learn.models.ShapeNet`) on the
    voxel grids of the training objects turned about +Z by every azimuth step of the rig
    (:mod:`pipeline.learn.turns`), from scratch. Its heads: the entropy map, the utility map
    (the utility labels), the class and the yaw."""

    epochs: int = 6
    batch: int = 32
    lr: float = 1e-3
    schedule: str = "onecycle"   # onecycle or plateau (ReduceLROnPlateau on the validation loss)
    lr_factor: float = 0.3
    lr_min: float = 1e-7
    patience: int = 2
    weight_decay: float = 0.0
    trunks: int = 1              # 1: every head on one trunk; 2: the maps on one, class and yaw on another
    width: int = 8               # channels of the first 3D convolution (then 2x, 4x)
    hidden: int = 256
    dropout: float = 0.3
    turns_per_object: int = 4    # turned copies of each training object drawn per epoch (of n_azimuths)
    map_weight: float = 1.0      # of the map heads' L1 losses (each in units of its targets' spread)
    val_fraction: float = 0.1    # and seed: the classifier's, so both hold out the same objects
    seed: int = 0
    jobs: int = 0                # processes voxelizing the turned copies (0: all cores; never changes the model)
    precision: str = "auto"      # as train_classifier.precision: bf16 autocast where native

    def __post_init__(self):
        _choice("train_shape", "schedule", self.schedule, SCHEDULES)
        _choice("train_shape", "precision", self.precision, PRECISIONS)
        if self.trunks not in (1, 2):
            raise ValueError("train_shape.trunks must be 1 or 2")
        if self.epochs < 1 or self.batch < 1 or self.width < 1 or self.turns_per_object < 1:
            raise ValueError("train_shape: epochs, batch, width and turns_per_object must be >= 1")


@dataclass
class SceneConfig:
    """``more-data scene``: plane and cluster finding (command-line options, not in params.yaml)."""

    plane_distance: float = 0.01   # RANSAC inlier distance, scene units
    cluster_eps: float = 0.03      # DBSCAN neighbourhood radius, scene units
    min_points: int = 100          # smallest cluster kept as a candidate
    ransac_iterations: int = 1000
    seed: int = 0


# ---------------------------------------------------------------- the file
@dataclass
class Config:
    """The whole ``params.yaml``."""

    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)
    frame: FrameConfig = field(default_factory=FrameConfig)
    voxels: VoxelConfig = field(default_factory=VoxelConfig)
    views: Rig = field(default_factory=Rig)
    render: RenderConfig = field(default_factory=RenderConfig)
    train_entropy: EntropyConfig = field(default_factory=EntropyConfig)
    train_classifier: ClassifierConfig = field(default_factory=ClassifierConfig)
    fractions: dict = field(default_factory=lambda: dict(FRACTIONS))   # name -> training fraction (Table 3)
    utility_labels: UtilityLabelConfig = field(default_factory=UtilityLabelConfig)
    train_utility: UtilityModelConfig = field(default_factory=UtilityModelConfig)
    train_shape: ShapeConfig = field(default_factory=ShapeConfig)
    select: SelectConfig = field(default_factory=SelectConfig)
    evaluate: EvalConfig = field(default_factory=EvalConfig)

    @property
    def data(self) -> DataSpec:
        return DataSpec.from_config(self)


def section(cls, values: dict | None, name: str | None = None):
    """One dataclass from one params section; unknown keys and bad values are a :class:`DatasetError`."""
    name = name or cls.__name__
    values = dict(values or {})
    unknown = set(values) - {f.name for f in fields(cls)}
    if unknown:
        raise DatasetError(f"params section {name!r}: unknown keys {', '.join(sorted(unknown))}")
    try:
        return cls(**values)
    except (TypeError, ValueError) as e:
        raise DatasetError(f"params section {name!r}: {e}") from None


def read_params(path: str | Path = DEFAULT_PARAMS) -> dict:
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


def load_config(path: str | Path = DEFAULT_PARAMS) -> Config:
    """``params.yaml`` as a :class:`Config` (a missing file or section: the defaults)."""
    raw = read_params(path)
    unknown = set(raw) - {f.name for f in fields(Config)}
    if unknown:
        raise DatasetError(f"{path}: unknown params sections {', '.join(sorted(unknown))}")
    kw = {}
    for f in fields(Config):
        if f.name == "fractions" and f.name in raw:
            kw[f.name] = {str(k): float(v) for k, v in (raw[f.name] or {}).items()}
        elif f.name in raw:
            cls = f.default_factory().__class__
            kw[f.name] = section(cls, raw[f.name], f.name)
    return Config(**kw)
