"""Stage `evaluate`: the paper's experiments on the test split -> data/eval/ (metrics.json + plots)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.evaluate import EvalConfig, evaluate  # noqa: E402
from pipeline.params import load_params  # noqa: E402
from pipeline.selection import Selection  # noqa: E402
from pipeline.train import from_params  # noqa: E402

if __name__ == "__main__":
    params = load_params()
    cfg = from_params(EvalConfig, params.get("evaluate"))
    selection = from_params(Selection, params.get("select"))
    fractions = {float(f): Path(f"data/models/classifier-f{name}") for name, f in (params.get("fractions") or {}).items()}
    m = evaluate("data/shards/test", "data/manifest/test.json", "data/models", "data/eval", cfg,
                 fraction_models=fractions, selection=selection)
    print("evaluate:", {k: m[k] for k in ("single_view", "multi_view", "rotated", "continuous_yaw")})
