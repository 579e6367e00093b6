"""What every command shares: the choice lists, the params option, errors, params files and
output locations."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from ..config import BACKENDS, FORMATS, RENDERERS, SHARD_WRITERS, SPLITS, STRATEGIES
from ..core.errors import DatasetError


def _choices(name: str, values) -> type[Enum]:
    """A command-line choice list built from the config's tuple of names."""
    return Enum(name, {v: v for v in values}, type=str)


Split = _choices("Split", SPLITS)
Renderer = _choices("Renderer", RENDERERS)
Strategy = _choices("Strategy", STRATEGIES)
Format = _choices("Format", FORMATS)
Backend = _choices("Backend", BACKENDS)
ShardWriters = _choices("ShardWriters", SHARD_WRITERS)


class ExportFormat(str, Enum):
    wds = "wds"
    mvcnn = "mvcnn"
    viewgcn = "viewgcn"
    rotationnet = "rotationnet"
    nerf = "nerf"
    points = "points"


PARAMS_OPT = typer.Option(Path("params.yaml"), "--params", help="params.yaml to read defaults from "
                                                                "(missing file: built-in defaults).")


def _fail(msg: str, code: int = 1):
    typer.secho(f"error: {msg}", err=True, fg=typer.colors.RED)
    raise typer.Exit(code)


def _config(params_path: Path):
    """The params of ``params_path``, saying on stderr which file that was, or that there was
    none (then every setting is its built-in default, the config dataclasses')."""
    from ..config import load_config

    try:
        cfg = load_config(params_path)
    except DatasetError as e:
        _fail(str(e))
    typer.echo(f"params: {params_path.resolve()}" if params_path.is_file() else
               f"params: none ({params_path} not found): the built-in defaults", err=True)
    return cfg


def _join(out: str, name: str):
    """``OUT/name`` for a local folder (a Path) or a store URL (a string)."""
    from ..data.store import is_url

    return f"{out.rstrip('/')}/{name}" if is_url(out) else Path(out) / name


def _local(path: str, stack):
    """A local folder for ``path``: itself, or a temporary copy of a store URL (closed with ``stack``)."""
    from ..data.store import fetch, is_url

    if not is_url(path):
        return Path(path)
    import tempfile

    return fetch(path, Path(stack.enter_context(tempfile.TemporaryDirectory())) / "copy")


def _resolve_root(root: Optional[Path], cfg, params_path: Path) -> Path:
    if root is not None:
        return root
    r = Path(cfg.dataset.root)
    return r if r.is_absolute() else params_path.resolve().parent / r
