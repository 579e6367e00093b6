"""The retained heap: freed activation-sized blocks are reused, not faulted in anew."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# a few training steps of the view classifier at the profile's size (56², batch 64)
WORKLOAD = textwrap.dedent("""
    import json, resource, sys
    sys.path.insert(0, {root!r})
    import torch
    from pipeline.core.heap import retain_freed_memory
    from pipeline.learn.models import ViewClassifier
    applied = retain_freed_memory() if sys.argv[1] == "retained" else None
    torch.manual_seed(0)
    model = ViewClassifier(10, 60, "convnet", width=32).to(memory_format=torch.channels_last)
    x = torch.rand(64, 1, 56, 56).contiguous(memory_format=torch.channels_last)
    def step():
        lc, lv = model(x)
        (lc.sum() + lv.sum()).backward()
    step()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(8):
        step()
    print(json.dumps({{"applied": applied, "faults": resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before}}))
""").format(root=str(ROOT))


def faults(heap: str) -> dict:
    out = subprocess.run([sys.executable, "-c", WORKLOAD, heap], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_freed_blocks_are_reused_instead_of_faulted_in_again():
    default, retained = faults("default"), faults("retained")
    assert retained["applied"] is True
    # glibc's default hands the activations back and faults them in at every step
    assert retained["faults"] * 5 < default["faults"], (default, retained)
