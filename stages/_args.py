"""The command-line arguments the stages share (each stage adds its own)."""

import argparse


def training_parser(doc: str, test: bool = True) -> argparse.ArgumentParser:
    """A stage's parser with the paths every model stage takes: the training split, the test
    split (``test``), the model folder and the checkpoint file."""
    ap = argparse.ArgumentParser(description=doc)
    ap.add_argument("--train", required=True, help="training split's shard folder")
    if test:
        ap.add_argument("--test", required=True, help="test split's shard folder (the test metrics)")
    ap.add_argument("--out", required=True, help="model folder: model.pt, card.json, metrics.json, history.csv")
    ap.add_argument("--checkpoint", required=True, help="resumable checkpoint file (outside the outputs)")
    return ap
