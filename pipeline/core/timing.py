"""Where a stage's wall time goes: named phases, printed in one line format.

    with phase("view caches", log):
        ...

logs ``time view caches: 12.3 s`` when the block ends; :data:`TIME_LINE` reads such a line
back (``more-data experiment`` collects them per stage into ``data/experiment-times.json``).
:class:`Phases` sums phases that recur (e.g. the validation of every epoch) and logs the sums.
"""

from __future__ import annotations

import contextlib
import re
import time
from typing import Callable, Iterator

TIME_LINE = re.compile(r"^time ([^:\n]+): ([0-9]+(?:\.[0-9]+)?) s$")


def time_line(name: str, seconds: float) -> str:
    """The line :data:`TIME_LINE` reads: ``time <name>: <seconds, 1 decimal> s``."""
    if ":" in name or "\n" in name:
        raise ValueError(f"a phase name has no colon or newline: {name!r}")
    return f"time {name}: {seconds:.1f} s"


@contextlib.contextmanager
def phase(name: str, log: Callable[[str], None] = print) -> Iterator[None]:
    """Log the wall time of the ``with`` block as phase ``name`` (not when it raises)."""
    t = time.perf_counter()
    yield
    log(time_line(name, time.perf_counter() - t))


class Phases:
    """Wall time summed per phase name over many blocks; :meth:`report` logs one line each."""

    def __init__(self):
        self.seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        t = time.perf_counter()
        yield
        self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t

    def report(self, log: Callable[[str], None] = print) -> None:
        for name, s in self.seconds.items():
            log(time_line(name, s))
