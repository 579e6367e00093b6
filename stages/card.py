"""Stage `card`: data/shards/{train,test} -> data/shards/README.md, the dataset card of both splits."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.cli import app  # noqa: E402

if __name__ == "__main__":
    app(["card", "data/shards"])
