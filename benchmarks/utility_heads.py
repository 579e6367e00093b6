"""A network of its own, or a second head on the entropy network, for the utility model?

Trains, with the same train_utility config, seed, epochs and training objects:

- ``own``: the paper's 3D CNN with one 60-output head on the utility labels (what the
  ``train_utility`` stage trains);
- ``shared``: the same network with a 120-output head, the 60 utilities and the 60 view
  entropies (bits / 8, so both halves lie in [0, 1]), one L1 loss over both: a second head on
  the entropy network's trunk.

and prints, on the VALIDATION objects (held out of the train split, never the test split),
the utility MAE and mean per-object rank correlation of each, of the mean utility map, and
the training seconds.

    python benchmarks/utility_heads.py --data data [--params params.yaml] [--epochs N]
"""

import argparse
import dataclasses
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from pipeline.config import load_config  # noqa: E402
from pipeline.learn.crossfit import read_utility_labels  # noqa: E402
from pipeline.learn.models import EntropyNet, autocast  # noqa: E402
from pipeline.data.shards import SplitReader  # noqa: E402
from pipeline.learn.torchdata import loader  # noqa: E402
from pipeline.learn.loop import device, fit  # noqa: E402
from pipeline.learn.splits import Splits  # noqa: E402
from pipeline.learn.train import EntropyTask  # noqa: E402
from pipeline.learn.utility import rank_correlation  # noqa: E402

ENTROPY_SCALE = 8.0  # bits: the largest entropy of an 8-bit image


def entropies(train_dir: Path) -> dict[str, np.ndarray]:
    """{object_id: (n_views,) entropy in bits} of a split."""
    reader, out = SplitReader(train_dir), {}
    for unit in reader.units("objects"):
        batch = reader.read_unit(unit, ["object_id", "entropy"])
        out.update({o: np.asarray(e, np.float32) for o, e in zip(batch["object_id"], batch["entropy"])})
    return out


class SharedTask(EntropyTask):
    """One network, two heads: outputs [utility (n_views), entropy / 8 (n_views)]."""

    def __init__(self, splits, cfg, dev, targets, yaw_weight):
        super().__init__(splits, cfg, dev, targets=targets, yaw_weight=yaw_weight)
        tr = splits.train
        self.model = EntropyNet(tr.grid_size, 2 * tr.n_views, cfg.filters, cfg.hidden, cfg.conv_dropout,
                                cfg.fc_dropout, cfg.pool).to(dev)


@torch.no_grad()
def utility_figures(model, task, n_views: int) -> dict:
    """Utility MAE and mean rank correlation of the model's first ``n_views`` outputs on the
    task's validation objects, and of the training objects' mean utility map."""
    model.eval()
    mean = task.mean[:n_views]
    ae = rc = bae = brc = 0.0
    n = 0
    for x, y in loader(task.val_ds, task.cfg.batch, 0):
        with autocast(task.dev.type, task.cfg.precision):
            p = model(x.to(task.dev)).float().cpu().numpy()[:, :n_views]
        y = y.numpy()[:, :n_views]
        ae += np.abs(p - y).mean(1).sum()
        bae += np.abs(mean - y).mean(1).sum()
        rc += sum(rank_correlation(a, b) for a, b in zip(p, y))
        brc += sum(rank_correlation(mean, b) for b in y)
        n += len(y)
    return {"mae": ae / n, "rank_corr": rc / n, "base_mae": bae / n, "base_rank_corr": brc / n, "n": n}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("data"), help="DVC data folder (shards/, utility/)")
    ap.add_argument("--params", type=Path, default=Path("params.yaml"), help="params file (train_utility section)")
    ap.add_argument("--epochs", type=int, default=None, help="override train_utility.epochs")
    a = ap.parse_args()
    cfg = load_config(a.params).train_utility
    if a.epochs:
        cfg = dataclasses.replace(cfg, epochs=a.epochs)
    train_dir = a.data / "shards" / "train"
    utility, yaw_weight = read_utility_labels(a.data / "utility" / "labels.parquet")
    ent = entropies(train_dir)
    joint = {o: np.concatenate([u, ent[o] / ENTROPY_SCALE]) for o, u in utility.items()}
    splits = Splits(train_dir, train_dir, 1.0, cfg.val_fraction, cfg.seed)
    n_views = splits.train.n_views
    print(f"{len(splits.train_ids)} training / {len(splits.val_ids)} validation objects, "
          f"{cfg.epochs} epochs, {platform.machine()}, {torch.get_num_threads()} threads", flush=True)
    rows = {}
    for name, make in (("own", lambda: EntropyTask(splits, cfg, device(), targets=utility, yaw_weight=yaw_weight)),
                       ("shared", lambda: SharedTask(splits, cfg, device(), joint, yaw_weight))):
        torch.manual_seed(cfg.seed)
        task = make()
        t = time.time()
        with tempfile.TemporaryDirectory() as tmp:
            fit(task, cfg, Path(tmp), Path(tmp) / "checkpoint.pt", name, log=lambda s: print(f"  {s}", flush=True))
            seconds = time.time() - t
            task.model.load_state_dict(torch.load(Path(tmp) / "model.pt", weights_only=False)["state_dict"])
        rows[name] = {**utility_figures(task.model, task, n_views), "seconds": seconds}
        print(f"{name}: {rows[name]}", flush=True)
    print(f"\n{'network':10s} {'val MAE':>8s} {'rank corr':>10s} {'seconds':>8s}")
    for name, r in rows.items():
        print(f"{name:10s} {r['mae']:8.4f} {r['rank_corr']:10.3f} {r['seconds']:8.0f}")
    r = rows["own"]
    print(f"{'mean map':10s} {r['base_mae']:8.4f} {r['base_rank_corr']:10.3f}")
    best = max(rows, key=lambda k: rows[k]["rank_corr"])
    print(f"higher validation rank correlation: {best}")


if __name__ == "__main__":
    main()
