"""The two MORE networks (PyTorch; install the ``train`` extra).

* :class:`EntropyNet` — voxel grid (N, 1, 56, 56, 56) -> 60 entropies (N, 60).
  Two branches, Conv3d with ``filters`` kernels of 3³ and of 5³, each followed by
  average pooling, batch norm and dropout, flattened and concatenated; a fully
  connected hidden layer (ReLU, dropout) and a linear output (paper, sec. 3.1/4.2).
* :class:`ViewClassifier` — one depth view (N, 1, S, S) float in [0, 1] (from
  :func:`preprocess_views`) -> class logits and viewpoint logits (60): a backbone
  whose last layer is split into two heads (late branching, paper sec. 3.2/4.3).
  Backbones: torchvision MobileNetV2 or VGG16 (the paper's; the gray view is
  replicated to 3 channels and normalized with the ImageNet mean/std inside the
  model, so ImageNet weights apply), or ``convnet``, a small plain CNN for CPUs
  (:func:`convnet`).
* :class:`ShapeNet` — voxel grid (N, 1, 56, 56, 56) -> the shape network's four heads: the
  entropy map (60), the utility map (60), class logits (C) and yaw logits over the rig's
  azimuth steps (12), from one trunk shared by all heads or from two (maps; class and yaw).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..config import PRECISIONS
from ..core.errors import DatasetError

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class EntropyNet(nn.Module):
    def __init__(self, grid: int = 56, n_views: int = 60, filters: int = 8, hidden: int = 512,
                 conv_dropout: float = 0.25, fc_dropout: float = 0.5, pool: int = 4):
        super().__init__()

        def branch(k):
            return nn.Sequential(nn.Conv3d(1, filters, k), nn.ReLU(), nn.AvgPool3d(pool),
                                 nn.BatchNorm3d(filters), nn.Dropout(conv_dropout), nn.Flatten())

        self.b3, self.b5 = branch(3), branch(5)
        n = filters * ((grid - 2) // pool) ** 3 + filters * ((grid - 4) // pool) ** 3
        self.head = nn.Sequential(nn.Linear(n, hidden), nn.ReLU(), nn.Dropout(fc_dropout), nn.Linear(hidden, n_views))

    def start_at(self, mean_entropy) -> None:
        """Start training from the predict-the-mean baseline: output bias = the training
        mean, output weights small (an initialization; the architecture is the paper's)."""
        out = self.head[-1]
        with torch.no_grad():
            out.bias.copy_(torch.as_tensor(mean_entropy, dtype=out.bias.dtype))
            out.weight.mul_(0.01)

    #: on a CPU, each branch's Conv3d -> ReLU -> AvgPool3d runs as one sparse kernel
    #: (:mod:`pipeline.learn.sparseconv`: same parameters and sums); False: PyTorch's layers
    fused = True

    def _branch(self, seq: nn.Sequential, x):
        if self.fused and x.device.type == "cpu":
            from .sparseconv import ConvReluPool

            conv, pool = seq[0], seq[2]
            train = torch.is_grad_enabled() and (conv.weight.requires_grad or conv.bias.requires_grad)
            return seq[3:](ConvReluPool.apply(x, conv.weight, conv.bias, pool.kernel_size, train))
        return seq(x)

    def forward(self, x):
        return self.head(torch.cat([self._branch(self.b3, x), self._branch(self.b5, x)], dim=1))


def shape_trunk(width: int = 16, hidden: int = 256, dropout: float = 0.3, grid: int = 56) -> nn.Sequential:
    """(N, 1, G, G, G) occupancy -> (N, hidden) features: 2x2x2 max pooling (56³ -> 28³, a
    VoxNet-sized grid), three 3³ convolutions of ``width``, 2·width and 4·width channels (batch
    norm, ReLU; 2x2x2 max pooling after the first two: 28³ -> 14³ -> 7³), flattened (where things
    are in the grid is kept: the yaw head needs it), a fully connected layer, ReLU and dropout.
    About 72 M multiply-adds per object at width 16."""
    def block(cin, cout, pool):
        return [nn.Conv3d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm3d(cout), nn.ReLU(inplace=True)] + (
            [nn.MaxPool3d(2)] if pool else [])

    side = grid // 2 // 2 // 2
    return nn.Sequential(nn.MaxPool3d(2), *block(1, width, True), *block(width, 2 * width, True),
                         *block(2 * width, 4 * width, False), nn.Flatten(),
                         nn.Linear(4 * width * side ** 3, hidden), nn.ReLU(inplace=True), nn.Dropout(dropout))


#: the shape network's heads, in the order :meth:`ShapeNet.forward` returns them
SHAPE_HEADS = ("entropy", "utility", "class", "yaw")


class ShapeNet(nn.Module):
    """The shape network: one voxel grid -> ``(entropy map (N, n_views), utility map (N,
    n_views), class logits (N, C), yaw logits (N, n_azimuths))``.

    Yaw convention (:mod:`pipeline.learn.pose`): yaw logit ``s`` is the object turned
    counter-clockwise about +Z, seen from above, by ``s`` azimuth steps from its canonical
    frame. ``trunks`` 1: all heads on one trunk; 2: the maps on one, class and yaw on another."""

    def __init__(self, n_classes: int, n_views: int = 60, n_azimuths: int = 12, trunks: int = 1, width: int = 16,
                 hidden: int = 256, dropout: float = 0.3, grid: int = 56):
        super().__init__()
        if trunks not in (1, 2):
            raise ValueError(f"trunks must be 1 or 2, not {trunks}")
        self.maps_trunk = shape_trunk(width, hidden, dropout, grid)
        self.shape_trunk = self.maps_trunk if trunks == 1 else shape_trunk(width, hidden, dropout, grid)
        self.entropy_head = nn.Linear(hidden, n_views)
        self.utility_head = nn.Linear(hidden, n_views)
        self.class_head = nn.Linear(hidden, n_classes)
        self.yaw_head = nn.Linear(hidden, n_azimuths)

    def start_at(self, mean_entropy, mean_utility) -> None:
        """The map heads start from the training means (as :meth:`EntropyNet.start_at`)."""
        with torch.no_grad():
            for head, mean in ((self.entropy_head, mean_entropy), (self.utility_head, mean_utility)):
                head.bias.copy_(torch.as_tensor(mean, dtype=head.bias.dtype))
                head.weight.mul_(0.01)

    def forward(self, x):
        m = self.maps_trunk(x)
        s = m if self.shape_trunk is self.maps_trunk else self.shape_trunk(x)
        return self.entropy_head(m), self.utility_head(m), self.class_head(s), self.yaw_head(s)


BACKBONES = ("convnet", "mobilenet_v2", "vgg16")


def convnet(width: int = 32, dropout: float = 0.2) -> tuple[nn.Sequential, int]:
    """A small CNN for 1-channel views on a CPU -> ``(features, feature width)``.

    A 5×5 stride-2 stem of ``width`` channels, then three stages of 2w, 4w, 8w
    channels (3×3 conv, batch norm, ReLU, 2×2 max pooling), 2×2 adaptive average
    pooling (keeps where things are in the view, which the viewpoint head needs), a
    fully connected layer of 8w, ReLU and dropout. About 44 M multiply-adds per 56×56
    view at w = 32 (MobileNetV2 needs fewer, but its depthwise convolutions run far
    slower per operation on a CPU: README "Real ModelNet10").
    """
    def conv(cin, cout, k=3, stride=1):
        return [nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=False), nn.BatchNorm2d(cout),
                nn.ReLU(inplace=True)]

    w = width
    layers = conv(1, w, 5, 2)
    for cin, cout in ((w, 2 * w), (2 * w, 4 * w), (4 * w, 8 * w)):
        layers += conv(cin, cout) + [nn.MaxPool2d(2)]
    layers += [nn.AdaptiveAvgPool2d(2), nn.Flatten(), nn.Linear(8 * w * 4, 8 * w), nn.ReLU(inplace=True),
               nn.Dropout(dropout)]
    return nn.Sequential(*layers), 8 * w


class ToImageNet(nn.Module):
    """(N, 1, S, S) in [0, 1] -> (N, 3, S, S) replicated and ImageNet-normalized."""

    def __init__(self):
        super().__init__()
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, x):
        return (x.expand(-1, 3, -1, -1) - self.mean) / self.std


class ViewClassifier(nn.Module):
    def __init__(self, n_classes: int, n_views: int = 60, backbone: str = "mobilenet_v2", dropout: float = 0.2,
                 width: int = 32):
        super().__init__()
        if backbone not in BACKBONES:
            raise ValueError(f"unknown backbone {backbone!r}; choose one of {', '.join(BACKBONES)}")
        if backbone != "convnet":
            import torchvision  # 1-2 s to import: only for the torchvision backbones

        self.backbone_name = backbone
        self.adapt = nn.Identity() if backbone == "convnet" else ToImageNet()
        if backbone == "convnet":
            self.features, width = convnet(width, dropout)
            net = None
        elif backbone == "mobilenet_v2":
            net = torchvision.models.mobilenet_v2(weights=None)
            self.features = nn.Sequential(net.features, nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Dropout(dropout))
            width = net.last_channel
        elif backbone == "vgg16":
            net = torchvision.models.vgg16(weights=None)
            self.features = nn.Sequential(net.features, net.avgpool, nn.Flatten(), *list(net.classifier)[:-1])
            width = net.classifier[-1].in_features
        else:
            raise ValueError(f"unknown backbone {backbone!r}; choose one of {', '.join(BACKBONES)}")
        # the whole torchvision model, unregistered: its key names for loading ImageNet weights
        object.__setattr__(self, "_net", net)
        self.class_head = nn.Linear(width, n_classes)
        self.view_head = nn.Linear(width, n_views)

    def forward(self, x):
        z = self.features(self.adapt(x))
        return self.class_head(z), self.view_head(z)

    def load_backbone_weights(self, path: str | Path) -> int:
        """Load a torchvision state dict (e.g. ImageNet weights saved with
        ``torch.save(model.state_dict(), path)``) into the backbone; its own
        classifier layer is skipped. Returns the number of tensors loaded."""
        path = Path(path)
        if self._net is None:
            raise DatasetError(f"{path}: the {self.backbone_name} backbone has no pretrained weights to load")
        if not path.is_file():
            raise DatasetError(f"{path}: pretrained weights file not found (set train_classifier.weights to an "
                               f"existing file, or to null to train from scratch)")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:
            raise DatasetError(f"{path}: not a loadable state dict: {e}") from None
        own = self._net.state_dict()
        skip = "classifier.1." if self.backbone_name == "mobilenet_v2" else "classifier.6."
        take = {k: v for k, v in state.items() if k in own and not k.startswith(skip) and v.shape == own[k].shape}
        if not take:
            raise DatasetError(f"{path}: no tensor matches a {self.backbone_name} backbone")
        self._net.load_state_dict(take, strict=False)
        return len(take)


def bf16_supported() -> bool:
    """Whether this CPU runs bf16 matmuls and convolutions natively (AVX-512 BF16 / AMX, oneDNN)."""
    try:
        return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def autocast_dtype(device_type: str, precision: str = "auto") -> torch.dtype | None:
    """The mixed-precision dtype of ``precision`` on a device, or None for fp32.

    ``auto``: float16 on a GPU, bfloat16 on a CPU with native bf16, else fp32; ``bf16``:
    bfloat16 where native (fp32 elsewhere: emulated bf16 is slower than fp32); ``fp32``: none.
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, not {precision!r}")
    if precision == "fp32":
        return None
    if device_type == "cuda":
        return torch.float16 if precision == "auto" else torch.bfloat16
    return torch.bfloat16 if bf16_supported() else None


def autocast(device_type: str, precision: str = "auto"):
    """``torch.autocast`` for :func:`autocast_dtype` (a no-op context for fp32)."""
    dtype = autocast_dtype(device_type, precision)
    return torch.autocast(device_type, dtype=dtype or torch.float32, enabled=dtype is not None)


def preprocess_views(views_u8) -> torch.Tensor:
    """(N, S, S) uint8 views at the classifier's input size (numpy or tensor) -> (N, 1, S, S)
    float in [0, 1], channels-last in memory (faster convolutions on a CPU)."""
    x = torch.as_tensor(views_u8)
    if x.dtype != torch.uint8 or x.dim() != 3:
        raise ValueError(f"expected (N, S, S) uint8 views, got {x.dtype} {tuple(x.shape)}")
    return x.unsqueeze(1).float().div_(255.0).contiguous(memory_format=torch.channels_last)


def load_model(path: str | Path, expect_classes: list[str] | None = None):
    """Load a trained model file (``model.pt``) -> ``(model, card)``, on the CPU, eval mode
    (a view classifier in channels-last memory format, as it trained)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: model file not found (run `dvc repro` to train)")
    blob = torch.load(path, map_location="cpu", weights_only=True)
    card = blob["card"]
    if expect_classes is not None and card["classes"] != list(expect_classes):
        raise DatasetError(f"{path}: trained on classes {card['classes']}, the data has {list(expect_classes)}")
    p = card["params"]
    if card["model"] == "EntropyNet":
        model = EntropyNet(card["grid"], card["n_views"], p["filters"], p["hidden"], p["conv_dropout"],
                           p["fc_dropout"], p["pool"])
    elif card["model"] == "ShapeNet":
        model = ShapeNet(len(card["classes"]), card["n_views"], card["n_azimuths"], p["trunks"], p["width"],
                         p["hidden"], p["dropout"], card["grid"])
    else:
        model = ViewClassifier(len(card["classes"]), card["n_views"], card["backbone"], width=p.get("width", 32))
        card.setdefault("input_size", card.get("image_size"))   # cards written before the rename
    model.load_state_dict(blob["state_dict"])
    if card["model"] == "ViewClassifier":   # as it trained: channels-last (bf16 inference ~3x faster so)
        model = model.to(memory_format=torch.channels_last)
    return model.eval(), card


@torch.no_grad()
def classify_views(model: nn.Module, views_u8: np.ndarray, batch: int = 256,
                   precision: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """(N, S, S) uint8 views at the model's input size -> (class logits, viewpoint logits), float32 on the CPU.

    ``precision`` as in :func:`autocast_dtype` (``auto``: bf16 on a CPU that has it)."""
    model.eval()
    dev = next(model.parameters()).device
    cs, vs = [], []
    for b in range(0, len(views_u8), batch):
        with autocast(dev.type, precision):
            lc, lv = model(preprocess_views(np.ascontiguousarray(views_u8[b:b + batch])).to(dev))
        cs.append(lc.float().cpu())
        vs.append(lv.float().cpu())
    if not cs:
        return torch.zeros(0), torch.zeros(0)
    return torch.cat(cs), torch.cat(vs)
