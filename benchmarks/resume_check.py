"""A training stage killed with SIGKILL after an epoch and run again, beside the same stage
run without a stop: prints both model.pt hashes (they must be equal).

    python benchmarks/resume_check.py TRAIN TEST [--profile profiles/modelnet10.yaml]
        [--stage train_classifier] [--kill-after 6] [--work DIR]

The params are ``params.yaml`` with the profile's sections (and its ``cpu:`` keys for this
machine) laid over, written to ``WORK/params.yaml``; each run is ``python -m stages.STAGE``
in WORK with its own checkpoint, sharing one view cache. The stopped run is killed once its
checkpoint says the epoch ``--kill-after`` is done (so mid-way through the next epoch).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.bench import machine  # noqa: E402
from pipeline.experiment import cpu_kind, load_profile  # noqa: E402


def checkpoint_epoch(path: Path) -> int:
    import torch

    try:
        return int(torch.load(path, map_location="cpu", weights_only=True)["epoch"])
    except Exception:   # not there yet (written atomically, so never half there)
        return 0


def stage_cmd(stage: str, a, out: Path, ck: Path) -> list[str]:
    cmd = [sys.executable, "-m", f"stages.{stage}", "--train", str(a.train.resolve()), "--out", str(out),
           "--checkpoint", str(ck)]
    if stage != "train_utility":
        cmd += ["--test", str(a.test.resolve())]
    if stage in ("train_classifier", "utility_labels"):
        cmd += ["--view-cache", str(a.work / "views")]
    return cmd


def run(cmd, work: Path, log: Path, kill_after: int = 0, ck: Path | None = None) -> tuple[int, float]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.time()
    with open(log, "w") as f:
        p = subprocess.Popen(cmd, cwd=work, env=env, stdout=f, stderr=subprocess.STDOUT)
        while p.poll() is None:
            if kill_after and checkpoint_epoch(ck) >= kill_after:
                p.send_signal(signal.SIGKILL)
                p.wait()
                break
            time.sleep(1.0)
    return p.returncode, time.time() - t0


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("train", type=Path)
    ap.add_argument("test", type=Path)
    ap.add_argument("--profile", type=Path, default=ROOT / "profiles" / "modelnet10.yaml")
    ap.add_argument("--stage", default="train_classifier", choices=["train_classifier", "train_entropy"])
    ap.add_argument("--kill-after", type=int, default=6)
    ap.add_argument("--work", type=Path, default=ROOT / ".cache" / "resume-check")
    a = ap.parse_args(argv)
    a.work.mkdir(parents=True, exist_ok=True)
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    for section, keys in load_profile(a.profile, params).items():
        params[section] = {**(params.get(section) or {}), **keys}
    (a.work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    print(f"machine: {machine()}; CPU kind {cpu_kind()}; profile {a.profile.name}; stage {a.stage}")
    whole, cut = a.work / "whole", a.work / "killed"
    ck_whole, ck_cut = a.work / "whole.pt", a.work / "killed.pt"
    for p in (ck_whole, ck_cut):
        p.unlink(missing_ok=True)
    rc, s = run(stage_cmd(a.stage, a, whole, ck_whole), a.work, a.work / "whole.log")
    print(f"uninterrupted: exit {rc}, {s:.0f} s, model.pt {sha(whole / 'model.pt')}")
    rc, s = run(stage_cmd(a.stage, a, cut, ck_cut), a.work, a.work / "killed.log", a.kill_after, ck_cut)
    print(f"killed: exit {rc} (SIGKILL is {-signal.SIGKILL}) after {s:.0f} s, checkpoint at epoch "
          f"{checkpoint_epoch(ck_cut)}, model.pt written: {(cut / 'model.pt').exists()}")
    rc, s = run(stage_cmd(a.stage, a, cut, ck_cut), a.work, a.work / "resumed.log")
    said = next((ln.strip() for ln in (a.work / "resumed.log").read_text().splitlines() if "resuming" in ln), "")
    print(f"resumed: exit {rc}, {s:.0f} s ({said}), model.pt {sha(cut / 'model.pt')}")
    same = sha(whole / "model.pt") == sha(cut / "model.pt")
    print(f"model.pt identical: {same}; metrics.json identical: "
          f"{sha(whole / 'metrics.json') == sha(cut / 'metrics.json')}")
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
