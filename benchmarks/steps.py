"""Per-step and end-to-end timing; the same as `more-data bench` (see its --help).

    python benchmarks/steps.py ../shared/modelnet-sample/ModelNet10 --split test --jobs 2
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.cli import app  # noqa: E402

if __name__ == "__main__":
    app(["bench", *sys.argv[1:]], prog_name="steps.py")
