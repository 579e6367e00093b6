"""Stage `utility_labels`: out-of-sample view utilities of the training objects -> data/utility/."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import load_config  # noqa: E402
from pipeline.crossfit import utility_labels  # noqa: E402

if __name__ == "__main__":
    cfg = load_config()
    m = utility_labels("data/shards/train", "data/utility", cfg.train_classifier, cfg.utility_labels,
                       checkpoints="data/checkpoints", cache_dir="data/cache")
    print("utility_labels:", m)
