"""Points sampled on a mesh's surface, with normals: what point-cloud networks read.

Area-weighted: each point picks a triangle with probability proportional to its area,
then a uniform point inside it (barycentric ``1 - sqrt(u)``, ``sqrt(u) (1 - v)``,
``sqrt(u) v``). Its normal is the triangle's unit normal, turned outward: the faces are
first wound consistently and outward (trimesh's ``fix_normals``), since meshes such as
ModelNet's mix windings. Seeded: the same mesh and seed give the same points.
"""

from __future__ import annotations

import hashlib

import numpy as np


def outward_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) faces re-wound consistently, normals outward where the mesh has an inside
    (trimesh ``fix_normals`` on each connected part); degenerate faces dropped."""
    import trimesh

    m = trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64), process=False)
    m.update_faces(m.nondegenerate_faces())
    m.fix_normals(multibody=True)
    return np.asarray(m.faces)


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points on the triangles ``faces`` of (V, 3) ``vertices``, area-weighted:
    ``(points (n, 3) float64, normals (n, 3) float64 unit)``, in the vertices' frame; each
    normal is its triangle's, by the right-hand rule of its winding."""
    v = np.asarray(vertices, np.float64)
    tri = v[np.asarray(faces, np.int64)]                      # (F, 3, 3)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(cross, axis=1)
    if not area.sum() > 0:
        raise ValueError("the mesh has no surface (every triangle has zero area)")
    cdf = np.cumsum(area)
    pick = np.minimum(np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right"), len(area) - 1)
    u, w = rng.random(n), rng.random(n)
    s = np.sqrt(u)
    bary = np.stack([1 - s, s * (1 - w), s * w], axis=1)
    points = np.einsum("nk,nkd->nd", bary, tri[pick])
    normals = cross[pick] / area[pick, None]
    return points, normals


def object_rng(object_id: str, seed: int = 0) -> np.random.Generator:
    """The random stream of one object's samples: from its id and ``seed`` only."""
    return np.random.default_rng([seed, int(hashlib.sha256(object_id.encode()).hexdigest()[:15], 16)])
