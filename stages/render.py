"""Stage `render@<split>`: data/manifest/<split>.json -> data/shards/<split>/ (shards + manifest.json)."""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.cli import app  # noqa: E402

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--split", required=True, choices=["train", "test"])
    args = ap.parse_args()
    app(["render", "--split", args.split, "--manifest", f"data/manifest/{args.split}.json", "--out", "data/shards",
         "--no-card"])   # the root card is the `card` stage's output
