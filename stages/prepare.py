"""Stage `prepare`: list the meshes of dataset.root per split -> data/manifest/<split>.json."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.cli import app  # noqa: E402

if __name__ == "__main__":
    app(["prepare", "--out", "data/manifest"])
