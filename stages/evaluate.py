"""Stage `evaluate`: the paper's experiments on the test split -> data/eval/ (metrics.json + plots)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import load_config  # noqa: E402
from pipeline.evaluate import evaluate  # noqa: E402

if __name__ == "__main__":
    cfg = load_config()
    fractions = {f: Path(f"data/models/classifier-f{name}") for name, f in cfg.fractions.items()}
    m = evaluate("data/shards/test", "data/manifest/test.json", "data/models", "data/eval", cfg.evaluate,
                 fraction_models=fractions, selection=cfg.select)
    print("evaluate:", {k: m[k] for k in ("single_view", "multi_view", "rotated", "continuous_yaw")})
