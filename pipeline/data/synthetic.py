"""The embedded default dataset: furniture-like composite shapes, made from a seed.

Ten ModelNet10-style classes built from boxes and cylinders with randomized
proportions, in a canonical frame: +Z up, the object's front facing +X. Every
shape has a feature that breaks the 180-degree symmetry about Z (a backrest, a
headboard, drawer fronts, a screen stand, a tank...), so its pose is defined.
:func:`write_dataset` writes them as ``ROOT/<class>/<split>/<class>_NNNN.off``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from ..geometry.meshio import write_off

CLASSES = ("bathtub", "bed", "chair", "desk", "dresser", "monitor", "night_stand", "sofa", "table", "toilet")


class _Parts:
    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.meshes: list[trimesh.Trimesh] = []

    def u(self, lo, hi):
        return float(self.rng.uniform(lo, hi))

    def box(self, size, centre):
        m = trimesh.creation.box(extents=size)
        m.apply_translation(centre)
        self.meshes.append(m)

    def cyl(self, radius, height, centre, axis="z", sections=16):
        m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
        if axis == "x":
            m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
        elif axis == "y":
            m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
        m.apply_translation(centre)
        self.meshes.append(m)

    def legs(self, lx, ly, h, t, z0=0.0, inset=0.0):
        for sx in (-1, 1):
            for sy in (-1, 1):
                self.box((t, t, h), (sx * (lx / 2 - t / 2 - inset), sy * (ly / 2 - t / 2 - inset), z0 + h / 2))

    def mesh(self):
        m = trimesh.util.concatenate(self.meshes)
        return np.asarray(m.vertices), np.asarray(m.faces)


def _table(p):
    lx, ly, h, top, t = p.u(0.8, 1.2), p.u(0.5, 0.8), p.u(0.6, 0.8), p.u(0.03, 0.06), p.u(0.04, 0.08)
    p.legs(lx, ly, h, t)
    p.box((lx, ly, top), (0, 0, h + top / 2))
    dh = p.u(0.08, 0.14)
    p.box((lx * 0.45, ly * p.u(0.4, 0.6), dh), (lx / 4, 0, h - dh / 2))  # drawer box under the front half
    p.box((lx - 2 * t, ly / 2 - t, 0.03), (0, ly / 4 - t / 2, h * p.u(0.2, 0.35)))  # low shelf at the +y end


def _chair(p):
    w, d, h, t = p.u(0.4, 0.55), p.u(0.4, 0.55), p.u(0.4, 0.5), p.u(0.03, 0.05)
    p.legs(d, w, h, t)
    p.box((d, w, 0.05), (0, 0, h + 0.025))
    bh = p.u(0.4, 0.6)
    p.box((0.04, w, bh), (-d / 2 + 0.02, 0, h + 0.05 + bh / 2))  # backrest at -x
    if p.u(0, 1) < 0.5:  # armrests
        for s in (-1, 1):
            p.box((d * 0.8, 0.04, 0.04), (0, s * (w / 2 - 0.02), h + 0.25))


def _bed(p):
    lx, ly, h = p.u(1.0, 1.3), p.u(1.6, 2.0), p.u(0.3, 0.45)
    p.box((lx, ly, h), (0, 0, h / 2))
    p.box((lx, 0.06, h + p.u(0.4, 0.7)), (0, -ly / 2 - 0.03, (h + 0.55) / 2))  # headboard at -y
    p.box((lx, 0.05, h + 0.1), (0, ly / 2 + 0.025, (h + 0.1) / 2))  # footboard
    p.box((lx * 0.4, 0.25, 0.1), (lx * 0.22, -ly / 2 + 0.2, h + 0.05))  # one pillow, off-centre
    p.box((lx * 0.95, ly * p.u(0.3, 0.5), 0.03), (0, ly * 0.2, h + 0.015))  # blanket


def _sofa(p):
    lx, ly, h = p.u(0.7, 0.9), p.u(1.4, 2.0), p.u(0.35, 0.45)
    p.box((lx, ly, h), (0, 0, h / 2))
    bh = p.u(0.35, 0.5)
    p.box((0.2, ly, bh), (-lx / 2 + 0.1, 0, h + bh / 2))  # back at -x
    ah = p.u(0.15, 0.25)
    for s in (-1, 1):
        p.box((lx, 0.15, ah), (0, s * (ly / 2 - 0.075), h + ah / 2))
    p.box((lx * 0.6, ly * 0.9, 0.08), (0.08, 0, h + 0.04))  # cushions towards the front


def _monitor(p):
    w, sh, t = p.u(0.6, 0.9), p.u(0.35, 0.55), p.u(0.02, 0.05)
    neck = p.u(0.12, 0.25)
    p.box((p.u(0.18, 0.28), p.u(0.22, 0.35), 0.02), (0.03, 0, 0.01))  # foot, forward
    p.box((0.04, 0.06, neck), (-0.05, 0, 0.02 + neck / 2))  # neck behind the screen
    p.box((t, w, sh), (-0.05 + 0.02 + t / 2, 0, 0.02 + neck + sh / 2 - 0.05))  # screen
    p.box((0.06, w * 0.3, sh * 0.3), (-0.05 - 0.03, 0, 0.02 + neck + sh / 2 - 0.05))  # back casing


def _bathtub(p):
    lx, ly, h, t = p.u(0.6, 0.8), p.u(1.4, 1.8), p.u(0.4, 0.55), 0.05
    p.box((lx, ly, t), (0, 0, t / 2))
    for s in (-1, 1):
        p.box((t, ly, h), (s * (lx / 2 - t / 2), 0, h / 2))
        p.box((lx, t, h), (0, s * (ly / 2 - t / 2), h / 2))
    deck = p.u(0.2, 0.3)
    p.box((lx, deck, 0.06), (0, ly / 2 - deck / 2, h - 0.03))  # deck at the tap end
    p.box((lx - 2 * t, 0.05, h * 0.8), (0, -ly / 2 + 0.15, h * 0.45))  # sloped-back stand-in at the far end
    p.cyl(0.025, 0.25, (-lx / 2 + 0.1, ly / 2 - 0.15, h + 0.12))  # tap at one corner
    p.cyl(0.02, 0.15, (-lx / 2 + 0.1 + 0.07, ly / 2 - 0.15, h + 0.22), axis="x")


def _desk(p):
    lx, ly, h, t = p.u(0.6, 0.8), p.u(1.1, 1.5), p.u(0.7, 0.78), 0.05
    p.box((lx, ly, 0.04), (0, 0, h + 0.02))
    pw = p.u(0.35, 0.45)
    p.box((lx, pw, h), (0, ly / 2 - pw / 2, h / 2))  # drawer pedestal at +y
    for k in range(3):
        p.box((0.02, pw * 0.85, h / 3 - 0.04), (lx / 2 + 0.01, ly / 2 - pw / 2, h / 6 + k * h / 3))
    p.box((t, t, h), (lx / 2 - t, -ly / 2 + t, h / 2))
    p.box((t, t, h), (-lx / 2 + t, -ly / 2 + t, h / 2))
    p.box((0.02, ly - pw, h * 0.5), (-lx / 2 + 0.01, -pw / 2, h * 0.7))  # modesty panel at the back


def _dresser(p):
    lx, ly, h = p.u(0.45, 0.6), p.u(0.9, 1.5), p.u(0.8, 1.1)
    p.box((lx, ly, h), (0, 0, h / 2 + 0.08))
    n = int(p.rng.integers(3, 6))
    for k in range(n):
        z = 0.08 + (k + 0.5) * h / n
        p.box((0.03, ly * 0.9, h / n * 0.8), (lx / 2 + 0.015, 0, z))  # drawer fronts on +x
        p.box((0.04, 0.1, 0.03), (lx / 2 + 0.05, 0, z))  # handles
    p.legs(lx, ly, 0.08, 0.06)
    bh = p.u(0.15, 0.3)
    p.box((0.04, ly, bh), (-lx / 2 + 0.02, 0, 0.08 + h + bh / 2))  # back board on top


def _night_stand(p):
    lx, ly, h = p.u(0.35, 0.45), p.u(0.4, 0.55), p.u(0.45, 0.6)
    p.legs(lx, ly, 0.1, 0.04)
    p.box((lx, ly, 0.03), (0, 0, 0.115))
    p.box((lx, ly, 0.03), (0, 0, 0.1 + h))
    p.box((lx, 0.03, h), (0, -ly / 2 + 0.015, 0.1 + h / 2))
    p.box((lx, 0.03, h), (0, ly / 2 - 0.015, 0.1 + h / 2))
    p.box((0.03, ly, h), (-lx / 2 + 0.015, 0, 0.1 + h / 2))  # back; the front (+x) is open below
    p.box((0.03, ly - 0.06, h * 0.35), (lx / 2 - 0.015, 0, 0.1 + h * 0.8))  # drawer front
    p.box((0.04, 0.08, 0.025), (lx / 2 + 0.02, 0, 0.1 + h * 0.8))


def _toilet(p):
    r, h = p.u(0.17, 0.22), p.u(0.35, 0.42)
    p.cyl(r * 0.6, h * 0.6, (0.05, 0, h * 0.3), sections=20)  # pedestal
    p.cyl(r, h * 0.4, (0.1, 0, h * 0.8), sections=24)  # bowl
    p.cyl(r * 1.02, 0.03, (0.1, 0, h + 0.015), sections=24)  # seat
    tw, th = p.u(0.35, 0.45), p.u(0.3, 0.4)
    p.box((0.18, tw, th), (0.1 - r - 0.05, 0, h + th / 2 - 0.05))  # tank at -x
    p.box((0.04, 0.06, 0.02), (0.1 - r - 0.05, tw / 2 - 0.06, h + th - 0.04))  # flush lever, one side


BUILDERS = {
    "bathtub": _bathtub, "bed": _bed, "chair": _chair, "desk": _desk, "dresser": _dresser,
    "monitor": _monitor, "night_stand": _night_stand, "sofa": _sofa, "table": _table, "toilet": _toilet,
}


def make_shape(class_name: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One random instance of a class: ``(vertices (V,3), faces (F,3))``, +Z up, front +X."""
    if class_name not in BUILDERS:
        raise ValueError(f"unknown synthetic class {class_name!r}; choose from {', '.join(CLASSES)}")
    p = _Parts(rng)
    BUILDERS[class_name](p)
    return p.mesh()


def write_dataset(root: str | Path, seed: int = 0, per_split: dict[str, int] | None = None,
                  classes: tuple[str, ...] | list[str] = CLASSES) -> list[Path]:
    """Write the synthetic dataset as ``root/<class>/<split>/<class>_NNNN.off``.

    Instance ``n`` of a class and split depends only on ``(seed, class, split, n)``,
    so the files are byte-identical for the same arguments. Numbering runs on
    across splits (train first) as in ModelNet. Returns the written paths.
    """
    per_split = per_split or {"train": 8, "test": 4}
    root = Path(root)
    written = []
    for c in classes:
        ci = CLASSES.index(c) if c in CLASSES else None
        if ci is None:
            raise ValueError(f"unknown synthetic class {c!r}; choose from {', '.join(CLASSES)}")
        number = 1
        for si, (split, n) in enumerate(per_split.items()):
            d = root / c / split
            d.mkdir(parents=True, exist_ok=True)
            for k in range(n):
                rng = np.random.default_rng([seed, ci, si, k])
                v, f = make_shape(c, rng)
                path = d / f"{c}_{number:04d}.off"
                write_off(path, v, f)
                written.append(path)
                number += 1
    return written


def replace_dataset(root: str | Path, seed: int = 0, per_split: dict[str, int] | None = None) -> list[Path]:
    """:func:`write_dataset` into a sibling folder, then put it in place of ``root``: a
    stopped run leaves the previous dataset whole. Returns the paths under ``root``."""
    import shutil

    root = Path(root)
    tmp = root.with_name(f".{root.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    paths = write_dataset(tmp, seed=seed, per_split=per_split)
    shutil.rmtree(root, ignore_errors=True)
    tmp.rename(root)
    return [root / p.relative_to(tmp) for p in paths]
