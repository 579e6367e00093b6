"""The 60-view camera rig: the one definition of the viewpoint convention.

Convention (also in the README, used everywhere else by name only):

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

N_RINGS = 5
N_AZIMUTHS = 12
N_VIEWS = N_RINGS * N_AZIMUTHS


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
    """Viewpoints and camera intrinsics of the depth renders.

    ``yfov_deg`` is the full vertical (= horizontal, square images) field of
    view of the perspective camera; ``ortho_half_extent`` the half height of the
    orthographic view volume, in object units. ``near``/``far`` clip planes are
    derived from ``distance`` so that the unit cube (bounding sphere radius
    sqrt(3)/2) never clips.
    """

    n_rings: int = N_RINGS
    n_azimuths: int = N_AZIMUTHS
    distance: float = 2.0
    yfov_deg: float = 60.0
    image_size: int = 224
    projection: str = "perspective"  # or "orthographic"
    ortho_half_extent: float = 0.9

    def __post_init__(self):
        r = math.sqrt(3) / 2
        if self.projection not in ("perspective", "orthographic"):
            raise ValueError(f"projection must be 'perspective' or 'orthographic', not {self.projection!r}")
        if self.n_rings < 1 or self.n_azimuths < 1 or self.image_size < 1:
            raise ValueError("n_rings, n_azimuths and image_size must be positive")
        if self.distance <= r:
            raise ValueError(f"distance {self.distance} puts the camera inside the unit cube's bounding sphere (r={r:.3f})")
        if self.projection == "perspective":
            half = math.radians(self.yfov_deg) / 2
            if not 0 < half < math.pi / 2:
                raise ValueError(f"yfov_deg must be in (0, 180), not {self.yfov_deg}")
            if math.asin(r / self.distance) > half:
                raise ValueError(
                    f"the unit cube clips: at distance {self.distance} it needs a field of view of at least "
                    f"{2 * math.degrees(math.asin(r / self.distance)):.1f} degrees, not {self.yfov_deg}"
                )
        elif self.ortho_half_extent < r:
            raise ValueError(f"ortho_half_extent must be >= {r:.3f} so the unit cube never clips")

    @property
    def n_views(self) -> int:
        return self.n_rings * self.n_azimuths

    @property
    def near(self) -> float:
        return self.distance - math.sqrt(3) / 2 - 0.05

    @property
    def far(self) -> float:
        return self.distance + math.sqrt(3) / 2 + 0.05

    def polar_deg(self) -> np.ndarray:
        """(n_rings,) polar angle of each ring from +Z, degrees."""
        return 180.0 / (self.n_rings + 1) * (np.arange(self.n_rings) + 1)

    def azimuth_deg(self) -> np.ndarray:
        """(n_azimuths,) azimuth of each column from +X, degrees, CCW about +Z."""
        return 360.0 / self.n_azimuths * np.arange(self.n_azimuths)

    def positions(self) -> np.ndarray:
        """(n_views, 3) camera centres, row ``view = n_azimuths*ring + azimuth``."""
        pol = np.radians(self.polar_deg())[:, None]
        az = np.radians(self.azimuth_deg())[None, :]
        p = np.stack(
            np.broadcast_arrays(np.sin(pol) * np.cos(az), np.sin(pol) * np.sin(az), np.cos(pol)), axis=-1
        )
        return (self.distance * p).reshape(-1, 3)

    def poses(self) -> np.ndarray:
        """(n_views, 4, 4) camera-to-world matrices (OpenGL camera frame)."""
        pos = self.positions()
        fwd = -pos / np.linalg.norm(pos, axis=1, keepdims=True)
        z = np.array([0.0, 0.0, 1.0])
        up = z - (fwd @ z)[:, None] * fwd
        up /= np.linalg.norm(up, axis=1, keepdims=True)
        right = np.cross(fwd, up)
        poses = np.zeros((len(pos), 4, 4))
        poses[:, :3, 0] = right
        poses[:, :3, 1] = up
        poses[:, :3, 2] = -fwd
        poses[:, :3, 3] = pos
        poses[:, 3, 3] = 1.0
        return poses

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
