"""Write requirements.lock: the exact versions, installed here, of every package that
`more-data[dev,train]` needs, directly or through another package.

    python3 scripts/lock.py            # after a tested `pip install -e '.[dev,train]'`

The lock is a pip constraints file (`pip install -c requirements.lock ...`), used by
`make repro`, `make test` and CI; the ranges in pyproject.toml stay for people who install
the package into an environment of their own.
"""

import re
import sys
from importlib import metadata
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
EXTRAS = {"dev", "train"}


def norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def closure(name: str, extras: set[str]) -> dict[str, str]:
    """``{normalized name: installed version}`` of ``name``'s requirements with ``extras``, transitively."""
    env = default_environment()
    seen: dict[str, str] = {}
    todo = [(name, frozenset(extras))]
    done = set()
    while todo:
        pkg, ex = todo.pop()
        if (norm(pkg), ex) in done:
            continue
        done.add((norm(pkg), ex))
        dist = metadata.distribution(pkg)
        for line in dist.requires or []:
            req = Requirement(line)
            if req.marker is not None and not any(req.marker.evaluate({**env, "extra": e}) for e in (ex or {""})):
                continue
            try:
                version = metadata.version(req.name)
            except metadata.PackageNotFoundError:
                sys.exit(f"{req.name} (needed by {pkg}) is not installed: install the project first")
            seen[norm(req.name)] = version
            todo.append((req.name, frozenset(req.extras)))
    return seen


def main() -> None:
    pins = closure("more-data", EXTRAS)
    pins.pop("more-data", None)
    lines = [f"{n}=={v}" for n, v in sorted(pins.items())]
    header = ("# Exact versions the test suite passed with (scripts/lock.py; Python "
              f"{sys.version_info.major}.{sys.version_info.minor}, {sys.platform}).\n"
              "# A pip constraints file: pip install -c requirements.lock -e '.[dev,train]'\n")
    (ROOT / "requirements.lock").write_text(header + "\n".join(lines) + "\n")
    print(f"requirements.lock: {len(lines)} packages")


if __name__ == "__main__":
    main()
