"""The DAG as a DVC experiment under a params profile (``more-data experiment ROOT``).

A profile is a YAML file with some of ``params.yaml``'s sections and keys (e.g.
``profiles/modelnet10.yaml``, the real-data profile). :func:`overrides` turns it
into ``dvc exp run -S key=value`` sets, so ``dvc exp show`` lists each run beside
the others, and the workspace holds the run's outputs where the default DAG puts
them (``data/eval/metrics.json``, ...). :func:`run_experiment` runs it and times
each stage from DVC's own output.
"""

from __future__ import annotations

import json
import re
import subprocess
import time
from pathlib import Path

from .core.errors import DatasetError

STAGE_LINE = re.compile(r"^(?:Running stage|Stage) '([^']+)'")


def overrides(profile: dict, prefix: str = "") -> list[str]:
    """``{"a": {"b": 1, "c": [0, 6]}}`` -> ``["a.b=1", "a.c=[0, 6]"]`` (values as YAML flow)."""
    import yaml

    out = []
    for key, value in profile.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out += overrides(value, f"{name}.")
        else:
            text = yaml.safe_dump(value, default_flow_style=True, width=10 ** 6).strip()
            out.append(f"{name}={text.removesuffix('...').strip()}")
    return out


def load_profile(path: str | Path, params: dict) -> dict:
    """A profile's sections, each key checked against ``params.yaml`` (a typo fails here, not in a stage)."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: profile not found")
    profile = yaml.safe_load(path.read_text()) or {}
    if not isinstance(profile, dict):
        raise DatasetError(f"{path}: a profile is a mapping of params.yaml sections")
    for section, keys in profile.items():
        if section not in params:
            raise DatasetError(f"{path}: section {section!r} is not in params.yaml")
        if isinstance(keys, dict):
            unknown = set(keys) - set(params[section] or {})
            if unknown:
                raise DatasetError(f"{path}: {section} has no key(s) {', '.join(sorted(unknown))}")
    return profile


def run_experiment(sets: list[str], name: str | None, targets: list[str], echo=print,
                   times_path: str | Path = "data/experiment-times.json") -> dict:
    """``dvc exp run [-n NAME] -S ... [TARGETS]``, its output passed through; returns and writes
    ``{"stages": {stage: seconds}, "total_s": ..., "command": [...]}``. Raises on failure."""
    cmd = ["dvc", "exp", "run"] + (["-n", name] if name else []) + [a for s in sets for a in ("-S", s)] + targets
    echo("$ " + " ".join(cmd))
    t0 = time.time()
    starts: list[tuple[str, float]] = []
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1) as p:
        for line in p.stdout:
            echo(line.rstrip("\n"))
            m = STAGE_LINE.match(line)
            if m:
                starts.append((m.group(1), time.time()))
        rc = p.wait()
    end = time.time()
    if rc:
        raise DatasetError(f"dvc exp run failed (exit {rc}); its output is above")
    stages = {}
    for (stage, t), nxt in zip(starts, starts[1:] + [("", end)]):
        stages[stage] = round(stages.get(stage, 0.0) + nxt[1] - t, 1)
    result = {"command": cmd, "stages": stages, "total_s": round(end - t0, 1)}
    Path(times_path).parent.mkdir(parents=True, exist_ok=True)
    Path(times_path).write_text(json.dumps(result, indent=2) + "\n")
    return result
