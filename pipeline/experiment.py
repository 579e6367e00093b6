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
import os
import re
import subprocess
import time
from pathlib import Path

from .core.errors import DatasetError
from .core.timing import TIME_LINE

STAGE_LINE = re.compile(r"^(?:Running stage|Stage) '([^']+)'")
#: what DVC says of a stage: it runs, it is restored from the run cache, or it is up to date
STAGE_STATUS = ((re.compile(r"^Running stage '([^']+)'"), "ran"),
                (re.compile(r"^Stage '([^']+)' is cached - skipping run"), "run cache"),
                (re.compile(r"^Stage '([^']+)' didn't change, skipping"), "up to date"))


def stage_status(line: str) -> tuple[str, str] | None:
    """``(stage, "ran" | "run cache" | "up to date")`` of one line of ``dvc repro`` / ``dvc exp
    run`` output, or None for any other line."""
    for pattern, status in STAGE_STATUS:
        m = pattern.match(line)
        if m:
            return m.group(1), status
    return None

#: what ``more-data experiment`` runs: the paper's system (the data, its card and checks, the
#: entropy, utility and shape networks, the classifier, ``evaluate``) ...
SYSTEM_TARGETS = ("card", "verify", "evaluate")
#: ... and, with ``--table3``, Table 3 (the six fraction classifiers and their figures)
TABLE3_TARGETS = ("table3",)


def experiment_targets(table3: bool, given: list[str] | None = None) -> list[str]:
    """The ``dvc exp run`` targets: ``given`` where any, else :data:`SYSTEM_TARGETS` (+
    :data:`TABLE3_TARGETS` with ``table3``)."""
    if given:
        return list(given)
    return list(SYSTEM_TARGETS) + (list(TABLE3_TARGETS) if table3 else [])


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


#: the kinds of CPU a profile may name under ``cpu:`` (native bf16 or not)
CPU_KINDS = ("bf16", "fp32")


#: environment variables that cap the instruction sets the numeric libraries use (PyTorch's
#: own kernels, oneDNN's convolutions, numba's compiled kernels); e.g. ``ATEN_CPU_CAPABILITY=avx2
#: ONEDNN_MAX_CPU_ISA=AVX2 NUMBA_CPU_NAME=haswell`` runs a CPU with native bf16 as an AVX2-only one
ISA_LIMITS = ("ATEN_CPU_CAPABILITY", "ONEDNN_MAX_CPU_ISA", "NUMBA_CPU_NAME")


def isa_limits(env=None) -> dict[str, str]:
    """The :data:`ISA_LIMITS` set in ``env`` (default ``os.environ``), recorded beside a run's times."""
    env = os.environ if env is None else env
    return {k: env[k] for k in ISA_LIMITS if env.get(k)}


def limits_text(limits: dict[str, str]) -> str:
    """``{"A": "x", "B": "y"}`` -> ``"A=x B=y"``, as the variables are set on a command line."""
    return " ".join(f"{k}={v}" for k, v in limits.items())


def cpu_kind(env=None, flags: set[str] | None = None) -> str:
    """``bf16`` where the CPU runs bf16 natively (AVX-512 BF16 or AMX in ``flags``, default this
    CPU's from ``/proc/cpuinfo``) and ``ONEDNN_MAX_CPU_ISA`` (if set in ``env``, default
    ``os.environ``) does not cap oneDNN below them; else ``fp32``."""
    if flags is None:
        try:
            flags = set(" ".join(line for line in Path("/proc/cpuinfo").read_text().splitlines()
                                 if line.startswith("flags")).split())
        except OSError:
            flags = set()
    cap = isa_limits(env).get("ONEDNN_MAX_CPU_ISA", "").upper()
    capped = cap not in ("", "ALL", "DEFAULT") and "BF16" not in cap and "AMX" not in cap
    return "bf16" if flags & {"avx512_bf16", "amx_bf16"} and not capped else "fp32"


def load_profile(path: str | Path, params: dict, cpu: str | None = None) -> dict:
    """A profile's sections, each key checked against ``params.yaml`` (a typo fails here, not in a stage).

    A profile may hold ``cpu: {bf16: {...}, fp32: {...}}``: sections whose keys apply only on
    that kind of CPU (``cpu``: the kind to apply, default :func:`cpu_kind` of this machine),
    laid over the others, so what differs by CPU is written in the profile and lands in the
    run's params (``dvc exp show``), never chosen silently by a stage."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: profile not found")
    profile = yaml.safe_load(path.read_text()) or {}
    if not isinstance(profile, dict):
        raise DatasetError(f"{path}: a profile is a mapping of params.yaml sections")
    by_cpu = profile.pop("cpu", None) or {}
    if not isinstance(by_cpu, dict) or set(by_cpu) - set(CPU_KINDS):
        raise DatasetError(f"{path}: cpu: holds a mapping for each of {', '.join(CPU_KINDS)}")
    cpu = cpu or cpu_kind()
    if cpu not in CPU_KINDS:
        raise DatasetError(f"unknown kind of CPU {cpu!r}; choose {' or '.join(CPU_KINDS)}")
    for part in [profile] + list(by_cpu.values()):
        _check_sections(path, part, params)
    for section, keys in (by_cpu.get(cpu) or {}).items():
        profile[section] = {**(profile.get(section) or {}), **keys} if isinstance(keys, dict) else keys
    return profile


def _check_sections(path: Path, profile: dict, params: dict) -> None:
    for section, keys in profile.items():
        if section not in params:
            raise DatasetError(f"{path}: section {section!r} is not in params.yaml")
        if isinstance(keys, dict):
            unknown = set(keys) - set(params[section] or {})
            if unknown:
                raise DatasetError(f"{path}: {section} has no key(s) {', '.join(sorted(unknown))}")


def run_experiment(sets: list[str], name: str | None, targets: list[str], echo=print,
                   times_path: str | Path = "data/experiment-times.json", profile_cpu: str | None = None) -> dict:
    """``dvc exp run [-n NAME] -S ... [TARGETS]``, its output passed through; returns and writes
    ``{"stages": {stage: seconds}, "status": {stage: "ran" | "run cache" | "up to date"},
    "phases": {stage: {phase: seconds}}, "total_s": ..., "machine": ...,
    "cpu": this CPU's kind, "profile_cpu": the kind whose profile keys were applied, "isa_limits":
    :func:`isa_limits`, "table3": true or why not, "command": [...]}``: ``stages`` holds the wall
    time of each stage that ran (DVC's run cache and an up-to-date stage cost no stage time:
    ``status`` says which each was, :func:`stage_status`); the phases are the stages' ``time
    <phase>: <s> s`` lines (:mod:`pipeline.core.timing`), summed per stage. Raises on failure."""
    cmd = ["dvc", "exp", "run"] + (["-n", name] if name else []) + [a for s in sets for a in ("-S", s)] + targets
    echo("$ " + " ".join(cmd))
    t0 = time.time()
    starts: list[tuple[str, float]] = []
    status: dict[str, str] = {}
    phases: dict[str, dict[str, float]] = {}
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1) as p:
        for line in p.stdout:
            line = line.rstrip("\n")
            echo(line)
            m = STAGE_LINE.match(line)
            if m:
                starts.append((m.group(1), time.time()))
            said = stage_status(line)
            if said:
                status[said[0]] = said[1]
            t = TIME_LINE.match(line)
            if t and starts:
                got = phases.setdefault(starts[-1][0], {})
                got[t.group(1)] = round(got.get(t.group(1), 0.0) + float(t.group(2)), 1)
        rc = p.wait()
    end = time.time()
    if rc:
        raise DatasetError(f"dvc exp run failed (exit {rc}); its output is above")
    stages = {}
    for (stage, t), nxt in zip(starts, starts[1:] + [("", end)]):
        if status.get(stage) == "ran":
            stages[stage] = round(stages.get(stage, 0.0) + nxt[1] - t, 1)
    from .bench import machine

    kind = cpu_kind()
    table3 = "table3" in status or any(s.startswith(("train_fraction", "train_object_fraction")) for s in status)
    result = {"command": cmd, "machine": machine(), "cpu": kind, "profile_cpu": profile_cpu or kind,
              "isa_limits": isa_limits(), "table3": table3 or "not run (more-data experiment --table3 adds it)",
              "stages": stages, "status": status, "phases": phases, "total_s": round(end - t0, 1)}
    Path(times_path).parent.mkdir(parents=True, exist_ok=True)
    Path(times_path).write_text(json.dumps(result, indent=2) + "\n")
    times_png(result, Path(times_path).with_suffix(".png"))
    return result


def times_png(result: dict, path: str | Path) -> Path:
    """One bar per stage of ``result["stages"]`` (minutes), split into its phases (the rest of
    the stage, e.g. start-up and writing, in grey)."""
    from .core.figures import pyplot, save_figure

    plt = pyplot()
    stages = list(result["stages"])
    fig, ax = plt.subplots(figsize=(10, 0.35 * len(stages) + 1.6))
    colors = [c for c in plt.get_cmap("tab20").colors if len(set(c)) > 1]   # no greys: grey is the rest
    names = []                                             # one color per phase name, models alike
    for y, stage in enumerate(stages):
        left = 0.0
        for name, s in (result.get("phases") or {}).get(stage, {}).items():
            model, _, rest = name.partition(" ")
            key = rest if model in ("entropy", "classifier", "utility") and rest else name
            first = key not in names
            if first:
                names.append(key)
            ax.barh(y, s / 60, left=left, color=colors[names.index(key) % len(colors)], label=key if first else None)
            left += s / 60
        total = result["stages"][stage] / 60
        ax.barh(y, max(total - left, 0), left=left, color="0.8", label="rest of the stage" if y == 0 else None)
        ax.text(total, y, f" {total:.1f}", va="center", fontsize=7)
    ax.set_yticks(range(len(stages)), stages, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("minutes")
    caps = limits_text(result.get("isa_limits") or {})
    ax.set_title(f"where the time goes: {result['total_s'] / 60:.1f} min in all ({result.get('machine', '')}; "
                 f"{result.get('profile_cpu', '?')} profile)" + (f"\ninstruction sets capped: {caps}" if caps else ""),
                 fontsize=9)
    longest = max(result["stages"].values(), default=60) / 60
    ax.set_xlim(0, 1.65 * longest)                         # the right third is the legend's, never over a bar
    ax.legend(fontsize=7, loc="upper right")
    return save_figure(fig, path)
