"""Stage `train_classifier`: shards -> data/models/classifier/ (model.pt, card.json, metrics, plots)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.params import load_params  # noqa: E402
from pipeline.train import ClassifierConfig, from_params, train_classifier  # noqa: E402

if __name__ == "__main__":
    cfg = from_params(ClassifierConfig, load_params().get("train_classifier"))
    m = train_classifier("data/shards/train", "data/shards/test", "data/models/classifier", cfg,
                         checkpoint="data/checkpoints/classifier.pt")
    print("train_classifier:", m)
