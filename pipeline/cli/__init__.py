"""The ``more-data`` command line: :data:`app`, its commands in :mod:`.data` (building and
exporting datasets) and :mod:`.models` (predicting, scenes, benchmarks, experiments), what
they share in :mod:`.common`."""

from __future__ import annotations

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Build MORE multi-view depth datasets: voxel grids, 60 depth views and entropy maps "
                       "from ModelNet-style meshes, as sharded Parquet/NPZ.")

from . import data, models  # noqa: E402,F401  (registers the commands, in this order)
