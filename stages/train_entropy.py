"""Stage `train_entropy`: shards -> data/models/entropy/ (model.pt, card.json, metrics.json, history.csv)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import load_config  # noqa: E402
from pipeline.train import train_entropy  # noqa: E402

if __name__ == "__main__":
    m = train_entropy("data/shards/train", "data/shards/test", "data/models/entropy", load_config().train_entropy,
                      checkpoint="data/checkpoints/entropy.pt")
    print("train_entropy:", m)
