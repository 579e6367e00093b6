"""Stage `train_utility`: shards + utility labels -> data/models/utility/ (model.pt, card.json, metrics.json)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import load_config  # noqa: E402
from pipeline.crossfit import train_utility  # noqa: E402

if __name__ == "__main__":
    m = train_utility("data/shards/train", "data/utility/labels.parquet", "data/models/utility",
                      load_config().train_utility, checkpoint="data/checkpoints/utility.pt")
    print("train_utility:", m)
