"""Stage `train_entropy`: shards -> data/models/entropy/ (model.pt, card.json, metrics.json, history.csv)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.params import load_params  # noqa: E402
from pipeline.train import EntropyConfig, from_params, train_entropy  # noqa: E402

if __name__ == "__main__":
    cfg = from_params(EntropyConfig, load_params().get("train_entropy"))
    m = train_entropy("data/shards/train", "data/shards/test", "data/models/entropy", cfg,
                      checkpoint="data/checkpoints/entropy.pt")
    print("train_entropy:", m)
