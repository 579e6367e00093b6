"""The camera rig: the one definition of the viewpoint and camera conventions.

``rig`` (``views.rig``) names the viewpoints: ``grid`` (the paper's, the default),
``circle-12`` (MVCNN: 12 azimuths on one ring 30 degrees above the equator),
``dodecahedron-20`` (RotationNet, View-GCN: the 20 vertices of a regular dodecahedron) or
a camera file (:func:`read_camera_file`). Convention of the grid (also in the README, used
everywhere else by name only):

* The object sits in the unit cube [-0.5, 0.5]^3, +Z is up (ModelNet's up axis).
* ``n_rings`` rings (default 5) at polar angles ``step * (ring + 1)`` from +Z,
  ``step = 180 / (n_rings + 1)`` degrees: 30, 60, 90, 120, 150 by default.
  Ring 0 looks down from above, ring 4 up from below.
* ``n_azimuths`` azimuths (default 12) at ``360 / n_azimuths * azimuth`` degrees
  from +X, counter-clockwise about +Z seen from above (towards +Y).
* View index ``view = n_azimuths * ring + azimuth`` (``12 * ring + azimuth``).
* Every camera sits at ``distance`` from the origin and looks at the origin.
  Up-vector rule: the camera's up is world +Z projected onto the image plane
  (well defined, since no ring sits on a pole). Right = forward x up.
* Camera frame as in OpenGL/pyrender: the camera looks along its -Z, +Y is up,
  +X is right. Image row 0 is the top (camera up side), column 0 the left, as a
  person looking through the camera sees it. Pixel (row, col) samples the ray
  through its centre (col + 0.5, row + 0.5).
* Depth is z-depth: distance along the camera's viewing axis, in the units of
  the normalized object; 0 means the ray hit nothing.
* Intrinsics (:meth:`Rig.intrinsics`): pixel coordinates ``u = col + 0.5``,
  ``v = row + 0.5``; ``cx = cy = H / 2``. Perspective: ``u = cx + fx * x / z``,
  ``v = cy - fy * y / z`` for a camera-frame point (x, y, -z); orthographic:
  ``u = cx + fx * x``, ``v = cy - fy * y`` (fx = pixels per object unit).

The other rigs keep every rule but the positions: each camera looks at the origin with
world +Z projected as its up (a camera file may give its own up vectors), and their views
have no ring or azimuth (-1 in :meth:`Rig.ring_azimuth`; ``circle-12`` is ring 0, azimuth
0..11). ``dodecahedron-20`` orders its vertices by polar angle from +Z, then azimuth.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

N_RINGS = 5
N_AZIMUTHS = 12
N_VIEWS = N_RINGS * N_AZIMUTHS
RIGS = ("grid", "circle-12", "dodecahedron-20")   # or the path of a camera file (.csv or .json)
BOUND_RADIUS = math.sqrt(3) / 2                    # the unit cube's bounding sphere


def view_index(ring, azimuth, n_azimuths: int = N_AZIMUTHS):
    """View index ``n_azimuths * ring + azimuth`` (works on ints and arrays)."""
    return n_azimuths * ring + azimuth


def ring_azimuth(view, n_azimuths: int = N_AZIMUTHS):
    """Inverse of :func:`view_index`: ``(ring, azimuth)``."""
    return divmod(view, n_azimuths) if np.isscalar(view) else (
        np.asarray(view) // n_azimuths,
        np.asarray(view) % n_azimuths,
    )


@dataclass(frozen=True)
class Rig:
    """Viewpoints and camera intrinsics of the renders.

    ``rig``: ``grid`` (``n_rings`` x ``n_azimuths``), ``circle-12``, ``dodecahedron-20``, or
    the path of a camera file, read into ``cameras`` ((x, y, z, up_x, up_y, up_z) per view;
    set only for a file). ``yfov_deg`` is the full vertical (= horizontal, square images)
    field of view of the perspective camera; ``ortho_half_extent`` the half height of the
    orthographic view volume, in object units. ``near``/``far`` clip planes are derived from
    the camera distances so that the unit cube (bounding sphere radius sqrt(3)/2) never clips.
    """

    n_rings: int = N_RINGS
    n_azimuths: int = N_AZIMUTHS
    distance: float = 2.0
    yfov_deg: float = 60.0
    image_size: int = 224
    projection: str = "perspective"  # or "orthographic"
    ortho_half_extent: float = 0.9
    rig: str = "grid"
    cameras: tuple = ()

    def __post_init__(self):
        r = BOUND_RADIUS
        if self.projection not in ("perspective", "orthographic"):
            raise ValueError(f"projection must be 'perspective' or 'orthographic', not {self.projection!r}")
        if self.n_rings < 1 or self.n_azimuths < 1 or self.image_size < 1:
            raise ValueError("n_rings, n_azimuths and image_size must be positive")
        if self.rig in RIGS:
            if self.cameras:
                raise ValueError(f"views.cameras is set by a camera file only, not with rig {self.rig!r}")
        elif not self.cameras:
            object.__setattr__(self, "cameras", read_camera_file(self.rig))
        else:
            object.__setattr__(self, "cameras", tuple(tuple(float(x) for x in c) for c in self.cameras))
            check_cameras(np.asarray(self.cameras, np.float64), f"views.rig {self.rig}")
        if self.distance <= r:
            raise ValueError(f"distance {self.distance} puts the camera inside the unit cube's bounding sphere (r={r:.3f})")
        if self.projection == "perspective":
            half = math.radians(self.yfov_deg) / 2
            if not 0 < half < math.pi / 2:
                raise ValueError(f"yfov_deg must be in (0, 180), not {self.yfov_deg}")
            nearest = self.distances().min()
            if math.asin(r / nearest) > half:
                raise ValueError(
                    f"the unit cube clips: at distance {nearest:.3f} it needs a field of view of at least "
                    f"{2 * math.degrees(math.asin(r / nearest)):.1f} degrees, not {self.yfov_deg}"
                )
        elif self.ortho_half_extent < r:
            raise ValueError(f"ortho_half_extent must be >= {r:.3f} so the unit cube never clips")

    @classmethod
    def from_params(cls, params: dict) -> "Rig":
        """The rig of a flat params record (a manifest's, a model card's; other keys are
        ignored). A camera file's cameras come from the record, so the file need not exist."""
        from dataclasses import fields

        return cls(**{f.name: (tuple(map(tuple, params[f.name])) if f.name == "cameras" else params[f.name])
                      for f in fields(cls) if f.name in params})

    @property
    def is_grid(self) -> bool:
        """Whether the views are the ``n_rings`` x ``n_azimuths`` grid (entropy maps, peaks,
        view selection and the pose need it)."""
        return self.rig == "grid"

    @property
    def n_views(self) -> int:
        return len(self._positions_unit())

    def distances(self) -> np.ndarray:
        """(n_views,) each camera's distance from the origin (``distance`` but for a camera file)."""
        if self.cameras:
            return np.linalg.norm(np.asarray(self.cameras, np.float64)[:, :3], axis=1)
        return np.full(self.n_views, float(self.distance))

    @property
    def near(self) -> float:
        return float(self.distances().min()) - BOUND_RADIUS - 0.05

    @property
    def far(self) -> float:
        return float(self.distances().max()) + BOUND_RADIUS + 0.05

    @property
    def depth16_unit(self) -> float:
        """Object units per step of the 16-bit metric depth: ``far / 65535``, so that every
        depth the rig can see fits (:func:`pipeline.geometry.channels.metric_depth`)."""
        return self.far / 65535

    def polar_deg(self) -> np.ndarray:
        """(n_rings,) polar angle of each ring of the grid from +Z, degrees."""
        return 180.0 / (self.n_rings + 1) * (np.arange(self.n_rings) + 1)

    def azimuth_deg(self) -> np.ndarray:
        """(n_azimuths,) azimuth of each column of the grid from +X, degrees, CCW about +Z."""
        return 360.0 / self.n_azimuths * np.arange(self.n_azimuths)

    def _positions_unit(self) -> np.ndarray:
        """(n_views, 3) camera directions (grid, circle, dodecahedron: unit length) or, for a
        camera file, its positions."""
        if self.rig == "grid":
            return _sphere(np.radians(self.polar_deg())[:, None], np.radians(self.azimuth_deg())[None, :])
        if self.rig == "circle-12":
            return _sphere(np.radians([[60.0]]), np.radians(30.0 * np.arange(12))[None, :])
        if self.rig == "dodecahedron-20":
            return dodecahedron_vertices()
        return np.asarray(self.cameras, np.float64)[:, :3]

    def positions(self) -> np.ndarray:
        """(n_views, 3) camera centres in view order (grid: row ``view = n_azimuths*ring + azimuth``)."""
        p = self._positions_unit()
        return p if self.cameras else self.distance * p

    def ring_azimuth(self) -> tuple[np.ndarray, np.ndarray]:
        """(n_views,) ring and azimuth of every view (grid and circle-12; -1 for the others)."""
        n = self.n_views
        if self.rig == "grid":
            return ring_azimuth(np.arange(n), self.n_azimuths)
        if self.rig == "circle-12":
            return np.zeros(n, np.int64), np.arange(n)
        return np.full(n, -1), np.full(n, -1)

    def poses(self) -> np.ndarray:
        """(n_views, 4, 4) camera-to-world matrices (OpenGL camera frame)."""
        pos = self.positions()
        fwd = -pos / np.linalg.norm(pos, axis=1, keepdims=True)
        z = np.asarray(self.cameras, np.float64)[:, 3:] if self.cameras else np.array([0.0, 0.0, 1.0])
        up = z - np.sum(fwd * z, axis=1, keepdims=True) * fwd
        up /= np.linalg.norm(up, axis=1, keepdims=True)
        right = np.cross(fwd, up)
        poses = np.zeros((len(pos), 4, 4))
        poses[:, :3, 0] = right
        poses[:, :3, 1] = up
        poses[:, :3, 2] = -fwd
        poses[:, :3, 3] = pos
        poses[:, 3, 3] = 1.0
        return poses

    def intrinsics(self) -> tuple[float, float, float, float]:
        """``(fx, fy, cx, cy)`` in pixels (orthographic: fx = fy = pixels per object unit);
        see the module docstring for the projection they define."""
        f = self.focal_px() if self.projection == "perspective" else (self.image_size / 2) / self.ortho_half_extent
        c = self.image_size / 2
        return f, f, c, c

    def focal_px(self) -> float:
        """Perspective focal length in pixels."""
        return (self.image_size / 2) / math.tan(math.radians(self.yfov_deg) / 2)

    def camera_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel ray origins and directions in the camera frame.

        Returns ``(origins, dirs)``, each (H, W, 3). Directions have camera-z
        component -1, so a ray parameter t equals z-depth (perspective); for the
        orthographic camera origins lie on the camera plane and dirs are (0,0,-1).
        """
        n = self.image_size
        c = np.arange(n) + 0.5 - n / 2
        x = np.broadcast_to(c[None, :], (n, n))
        y = np.broadcast_to(-c[:, None], (n, n))
        if self.projection == "perspective":
            f = self.focal_px()
            dirs = np.stack([x / f, y / f, -np.ones((n, n))], axis=-1)
            origins = np.zeros_like(dirs)
        else:
            s = self.ortho_half_extent / (n / 2)
            origins = np.stack([x * s, y * s, np.zeros((n, n))], axis=-1)
            dirs = np.broadcast_to(np.array([0.0, 0.0, -1.0]), (n, n, 3)).copy()
        return origins, dirs


def _sphere(polar: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """Unit vectors at the given polar angles (from +Z) and azimuths (from +X), broadcast
    together and flattened in C order: (N, 3)."""
    p = np.stack(np.broadcast_arrays(np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth),
                                     np.cos(polar)), axis=-1)
    return p.reshape(-1, 3)


def dodecahedron_vertices() -> np.ndarray:
    """(20, 3) unit vectors to the vertices of a regular dodecahedron ((+-1, +-1, +-1), the
    cyclic permutations of (0, +-1/phi, +-phi)), ordered by polar angle from +Z, then by
    azimuth from +X in [0, 360)."""
    phi = (1 + math.sqrt(5)) / 2
    v = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    for a in (-1 / phi, 1 / phi):
        for b in (-phi, phi):
            v += [(0, a, b), (a, b, 0), (b, 0, a)]
    v = np.asarray(v, np.float64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    polar = np.round(np.degrees(np.arccos(np.clip(v[:, 2], -1, 1))), 9)
    azimuth = np.round(np.degrees(np.arctan2(v[:, 1], v[:, 0])) % 360.0, 9) % 360.0
    return v[np.lexsort((azimuth, polar))]


def read_camera_file(path: str | Path) -> tuple:
    """The cameras of a camera file: ``((x, y, z, up_x, up_y, up_z), ...)`` in file order.

    CSV with a header ``x,y,z`` and optionally ``up_x,up_y,up_z``, or JSON
    ``{"cameras": [{"position": [x, y, z], "up": [ux, uy, uz]}, ...]}`` (``up`` optional).
    Positions are in the unit cube's frame; every camera looks at the origin; a missing up
    is world +Z. A :class:`ValueError` names the file, the camera and the reason."""
    path = Path(path)
    where = f"views.rig {path}"
    if path.suffix.lower() not in (".csv", ".json"):
        raise ValueError(f"views.rig must be one of {', '.join(RIGS)} or a camera file (.csv or .json), "
                         f"not {str(path)!r}")
    try:
        text = path.read_text()
    except OSError as e:
        raise ValueError(f"{where}: cannot read the camera file: {e.strerror or e}") from None
    try:
        if path.suffix.lower() == ".json":
            rows = [(*c["position"], *c.get("up", (0.0, 0.0, 1.0))) for c in json.loads(text)["cameras"]]
        else:
            reader = csv.DictReader(text.splitlines())
            missing = {"x", "y", "z"} - set(reader.fieldnames or ())
            if missing:
                raise ValueError(f"no column {', '.join(sorted(missing))} (the header is x,y,z[,up_x,up_y,up_z])")
            rows = [(r["x"], r["y"], r["z"], r.get("up_x") or 0, r.get("up_y") or 0, r.get("up_z") or 1)
                    for r in reader]
        cams = np.asarray(rows, np.float64)
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as e:
        raise ValueError(f"{where}: not a camera file: {e}") from None
    if cams.ndim != 2 or cams.shape[1] != 6 or not len(cams):
        raise ValueError(f"{where}: no cameras, or cameras that are not 3 numbers (and an up of 3)")
    check_cameras(cams, where)
    return tuple(tuple(float(x) for x in c) for c in cams)


def check_cameras(cams: np.ndarray, where: str) -> None:
    """Refuse (N, 6) cameras that cannot see the unit cube whole: one inside its bounding
    sphere, a zero or non-finite up, or an up along the viewing direction."""
    if not np.all(np.isfinite(cams)):
        raise ValueError(f"{where}: a camera has a coordinate that is not a finite number")
    for i, c in enumerate(cams):
        pos, up = c[:3], c[3:]
        d = np.linalg.norm(pos)
        if d <= BOUND_RADIUS:
            raise ValueError(f"{where}: camera {i} at {pos.tolist()} is inside the unit cube's bounding sphere "
                             f"(distance {d:.3f} <= {BOUND_RADIUS:.3f}); put it farther from the origin")
        if np.linalg.norm(up) == 0:
            raise ValueError(f"{where}: camera {i} has a zero up vector")
        if np.linalg.norm(np.cross(pos / d, up / np.linalg.norm(up))) < 1e-6:
            raise ValueError(f"{where}: camera {i}'s up vector {up.tolist()} is along its viewing direction; "
                             f"give another up")
