"""The code each DVC stage runs, from the imports of its script: writes dvc.yaml's code deps.

A stage's code deps are its script (``cmd: python -m stages.NAME`` -> ``stages/NAME.py``)
and every file of ``pipeline/`` that running it can execute: the transitive closure of
its imports, at module level and inside functions, with each package's ``__init__.py``
on the way. Data deps (``data/...``, ``${dataset.root}``) are left as written.

    python scripts/stage_deps.py           # rewrite dvc.yaml's code deps
    python scripts/stage_deps.py --check   # exit 1 if dvc.yaml is not current (tests/test_layout.py)
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pipeline", "stages")
CMD = re.compile(r"python -m (stages\.[a-z_0-9]+)")


def module_file(dotted: str, root: Path = ROOT) -> Path | None:
    """The file of a dotted module name inside this repository (None: not ours)."""
    if dotted.split(".")[0] not in PACKAGES:
        return None
    base = root.joinpath(*dotted.split("."))
    for f in (base.with_suffix(".py"), base / "__init__.py"):
        if f.is_file():
            return f
    return None


def dotted_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, root: Path = ROOT) -> set[str]:
    """Dotted names of this repository's modules that ``path`` imports anywhere in its body."""
    name = dotted_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            found.add(mod)
            found |= {f"{mod}.{a.name}" for a in node.names}   # `from pkg import module`
    return {m for m in found if module_file(m, root)}


def closure(path: Path, root: Path = ROOT) -> set[Path]:
    """Every file of this repository that importing ``path``'s module can run, with the
    ``__init__.py`` of each package on the way."""
    seen, todo = set(), [path]
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        mods = imported_modules(f, root) | {dotted_name(f, root)}
        for m in mods:
            parts = m.split(".")
            for i in range(1, len(parts) + 1):
                g = module_file(".".join(parts[:i]), root)
                if g and g not in seen:
                    todo.append(g)
    return seen


def code_deps(module: str, root: Path = ROOT) -> list[str]:
    """dvc.yaml code deps of the stage ``python -m MODULE``: its script first, then sorted."""
    script = module_file(module, root)
    files = sorted(f.relative_to(root).as_posix() for f in closure(script, root) if f != script)
    return [script.relative_to(root).as_posix()] + files


def rewrite(text: str, root: Path = ROOT) -> str:
    """dvc.yaml with each stage's code deps (``stages/…``, ``pipeline/…``) generated."""
    out, module, lines, i = [], None, text.split("\n"), 0
    while i < len(lines):
        line = lines[i]
        out.append(line)
        m = CMD.search(line)
        if m:
            module = m.group(1)
        if line.strip() == "deps:" and module:
            i += 1
            items = []
            while i < len(lines) and lines[i].lstrip().startswith("- "):
                items.append(lines[i])
                i += 1
            indent = items[0][: len(items[0]) - len(items[0].lstrip())] if items else " " * 8
            code = re.compile(r"^\s*- (stages|pipeline)/")
            out += [f"{indent}- {d}" for d in code_deps(module, root)] + [x for x in items if not code.match(x)]
            module = None
            continue
        i += 1
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="only check that dvc.yaml is current")
    a = ap.parse_args(argv)
    path = ROOT / "dvc.yaml"
    text = path.read_text()
    new = rewrite(text)
    if a.check:
        if new != text:
            print("dvc.yaml code deps are not current: run python scripts/stage_deps.py", file=sys.stderr)
            return 1
        return 0
    if new != text:
        path.write_text(new)
        print("dvc.yaml: code deps rewritten")
    return 0


if __name__ == "__main__":
    sys.exit(main())
