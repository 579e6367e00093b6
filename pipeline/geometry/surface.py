"""Points sampled on a mesh's surface, with normals: what point-cloud networks read.

Area-weighted: each point picks a triangle with probability proportional to its area,
then a uniform point inside it (barycentric ``1 - sqrt(u)``, ``sqrt(u) (1 - v)``,
``sqrt(u) v``). Its normal is the triangle's unit normal, turned outward: the faces are
first wound consistently and outward (:func:`outward_faces`, trimesh's ``fix_normals``
rule without its per-edge Python loop), since meshes such as ModelNet's mix windings.
Seeded: the same mesh and seed give the same points.
"""

from __future__ import annotations

import hashlib

import numpy as np

from ..core.jit import lazy_njit


def outward_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F', 3) faces re-wound consistently, normals outward where the mesh has an inside;
    degenerate faces dropped (as trimesh's ``nondegenerate_faces``). The rule of trimesh's ``fix_normals(multibody=True)``, vectorized:

    * two faces are neighbours when they share an edge that no other face has; a neighbour
      is wound the same way when it runs that edge the other way round;
    * each connected part keeps the winding of its lowest face and every face takes the
      parity of its path to it along a breadth-first tree (the parity found by pointer jumping);
    * a part that is then closed and consistent (every edge run once each way) and at least 4
      faces is flipped if its signed volume is negative.
    """
    import trimesh
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    f = f[trimesh.triangles.nondegenerate(v[f], height=trimesh.tol.merge)]    # trimesh's degenerate faces
    n = len(f)
    if n == 0:
        return f
    sa, sb = _shared_edge_slots(f)             # by the faces' corners: the same after any re-winding
    e = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    same = e[sa, 0] == e[sb, 0]                # the two slots run their edge the same way
    a, b, inc = _shared_edges(sa, sb, same, n)
    # a super-root (node n) joined to the lowest face of every part: one BFS spans them all
    _, part = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False)
    roots = np.unique(part, return_index=True)[1]
    rows = np.r_[a, b, np.full(len(roots), n)]
    cols = np.r_[b, a, roots]
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    visit, pred = breadth_first_order(graph, n, directed=True, return_predecessors=True)
    up = np.where(pred < 0, n, pred)
    up[n] = n
    step = np.zeros(n + 1, np.int8)                               # each face's winding against its parent
    child = np.flatnonzero(up[:n] != n)
    key = a * (n + 1) + b                                         # the tree edge's winding, by its pair
    order = np.argsort(key)
    lo, hi = np.minimum(up[child], child), np.maximum(up[child], child)
    step[child] = inc[order[np.searchsorted(key[order], lo * (n + 1) + hi)]]
    parity = np.zeros(n + 1, np.int8)
    _parity_kernel()(visit, up, step, parity)                     # parity to the root, parents first
    flip = parity[:n].astype(bool)
    f[flip] = f[flip, ::-1]
    # closed, consistently wound parts of 4+ faces with negative volume: turned inside out
    wound = ~(same ^ flip[sa // 3] ^ flip[sb // 3])   # run the other way once re-wound (slots permute within a face)
    ok = np.zeros(3 * n, bool)                 # per edge slot: shared with one other slot, run the other way
    ok[sa[wound]] = ok[sb[wound]] = True
    open_part = np.bincount(part, weights=~ok.reshape(n, 3).all(axis=1)) > 0
    t = v[f]
    volume = np.bincount(part, weights=np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])))
    invert = ~open_part & (np.bincount(part) >= 4) & (volume < 0)
    f[invert[part]] = f[invert[part], ::-1]
    return f


def _parity_loop(visit, up, step, parity):  # pragma: no cover - runs compiled
    """In breadth-first order (every parent before its children): a face's parity is its
    parent's XOR its own step."""
    for node in visit:
        parity[node] = parity[up[node]] ^ step[node]


_parity_kernel = lazy_njit(_parity_loop)


def _shared_edge_slots(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The directed-edge slots (``3 * face + k``, edge k from corner k to k+1) of the
    undirected edges that exactly two slots share, as two aligned arrays."""
    e = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    lo, hi = e.min(axis=1), e.max(axis=1)
    key = lo * (int(hi.max(initial=0)) + 1) + hi       # the undirected edge as one integer
    order = np.argsort(key, kind="stable")            # the order of lexsort((hi, lo)), in one pass
    ks = key[order]
    same = ks[1:] == ks[:-1]
    before = np.r_[False, same[:-1]]
    after = np.r_[same[1:], False]
    i = np.flatnonzero(same & ~before & ~after)                   # runs of exactly two
    return order[i], order[i + 1]


def _shared_edges(sa: np.ndarray, sb: np.ndarray, same: np.ndarray, n: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Neighbouring faces ``(a, b)`` (a < b, each pair once) of ``n`` faces from their shared
    edge slots (:func:`_shared_edge_slots`) and whether ``b`` is wound against ``a`` (``same``:
    both slots run their edge the same way)."""
    fa, fb = sa // 3, sb // 3
    a, b = np.minimum(fa, fb), np.maximum(fa, fb)
    keep = a != b
    a, b, inc = a[keep], b[keep], same[keep]
    _, first = np.unique(a * (n + 1) + b, return_index=True)   # faces sharing two edges: once
    return a[first], b[first], inc[first]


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
