"""Stage `evaluate`: the paper's experiments on the test split (params: evaluate, select) ->
OUT/metrics.json, the CSVs and the charts."""

import argparse

from pipeline.config import load_config
from pipeline.core.heap import retain_freed_memory
from pipeline.learn.evaluate import evaluate


def main(argv=None):
    retain_freed_memory()   # freed activations reused, not faulted in anew at every step
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--test", required=True, help="test split's shard folder")
    ap.add_argument("--manifest", required=True, help="test split's input manifest (the meshes to turn and noise)")
    ap.add_argument("--models", required=True, help="folder of the entropy/, classifier/ and utility/ models")
    ap.add_argument("--out", required=True, help="folder for metrics.json, the CSVs and the charts")
    a = ap.parse_args(argv)
    cfg = load_config()
    m = evaluate(a.test, a.manifest, a.models, a.out, cfg.evaluate, selection=cfg.select)
    print("evaluate:", {k: m[k] for k in ("single_view", "multi_view", "rotated", "continuous_yaw")})


if __name__ == "__main__":
    main()
