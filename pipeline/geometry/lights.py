"""The light of the ``rgb`` channel (``render.rgb_shading``): one definition of every rig.

A setting is a name or a list of directional lights:

* ``none``: the albedo (the base colour under even light; :mod:`pipeline.geometry.color`);
* ``headlight``: the ``shaded`` channel's Lambertian headlight times the base colour
  (:mod:`pipeline.geometry.shading`);
* ``four-suns``: :data:`FOUR_SUNS`, the key, fill, rim and bottom suns of the Objaverse-XL
  rendering script, in its (Blender's) frame, which is the project's (+Z up);
* a list of :class:`Light`: directional lights of the user's own, each
  ``{direction: [x, y, z], irradiance: E, colour: [r, g, b]}`` (``colour`` optional, white).

Under a list (``four-suns`` is one) a surface point's outgoing radiance is
``L = sum_lights f(l, v) * E * colour * max(n . l, 0) + emissive`` with ``f`` the glTF 2.0
metallic-roughness BRDF (:mod:`pipeline.geometry.brdf`), ``l`` the unit direction *toward*
the light in the object (unit-cube) frame, ``E`` its irradiance on a surface facing it
(linear units: a white Lambertian surface facing one light of irradiance ``E`` alone has
radiance ``E / pi``), no shadows and no ambient light. docs/conventions.md "Light".
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

NAMES = ("none", "headlight", "four-suns")

Light = namedtuple("Light", "direction irradiance colour")
Light.__doc__ = """A directional light: ``direction`` (3,) unit, toward the light, in the
object frame; ``irradiance`` >= 0 on a surface facing it; ``colour`` (3,) linear RGB in [0, 1]."""

_S = 1.0 / math.sqrt(2.0)
FOUR_SUNS = (Light((-0.5, -0.5, _S), math.pi * 0.4, (1.0, 1.0, 1.0)),    # key
             Light((0.5, 0.5, _S), math.pi * 0.3, (1.0, 1.0, 1.0)),      # fill
             Light((-0.5, -0.5, _S), math.pi * 0.4, (1.0, 1.0, 1.0)),    # rim (the script's rotation: the key's)
             Light((0.0, 0.0, -1.0), math.pi * 0.2, (1.0, 1.0, 1.0)))    # bottom
"""The Objaverse-XL script's four suns (a Blender sun shines along its local -Z; these are the
directions toward them) at irradiances pi x (0.4, 0.3, 0.4, 0.2): a white Lambertian surface
facing the key (and so the rim) alone is linear 0.8."""


def check_shading(value, where: str = "render.rgb_shading"):
    """The canonical form of a ``rgb_shading`` setting: a name of :data:`NAMES` (str) or a tuple
    of :class:`Light` (unit directions, floats); a :class:`ValueError` naming the setting, and the
    entry (``render.rgb_shading[2].direction``) where one light is bad."""
    if isinstance(value, str):
        if value not in NAMES:
            raise ValueError(f"{where}: unknown light {value!r}; choose one of {', '.join(NAMES)}, or give a "
                             "list of lights ({direction: [x, y, z], irradiance: E, colour: [r, g, b]})")
        return value
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"{where} must be one of {', '.join(NAMES)} or a non-empty list of lights, not {value!r}")
    return tuple(_light(entry, f"{where}[{i}]") for i, entry in enumerate(value))


def _light(entry, where: str) -> Light:
    if isinstance(entry, Light):
        entry = entry._asdict()
    if not isinstance(entry, dict):
        raise ValueError(f"{where} must be a mapping with direction, irradiance and colour, not {entry!r}")
    unknown = sorted(set(entry) - {"direction", "irradiance", "colour"})
    if unknown:
        raise ValueError(f"{where}: unknown key {', '.join(map(repr, unknown))} (direction, irradiance, colour)")
    if "direction" not in entry or "irradiance" not in entry:
        raise ValueError(f"{where} needs a direction and an irradiance")
    d = _vector(entry["direction"], f"{where}.direction")
    length = math.sqrt(sum(x * x for x in d))
    if not length > 1e-12:
        raise ValueError(f"{where}.direction: a zero vector has no direction")
    e = entry["irradiance"]
    if isinstance(e, bool) or not isinstance(e, (int, float)) or not math.isfinite(e) or e < 0:
        raise ValueError(f"{where}.irradiance must be a number >= 0, not {e!r}")
    colour = _vector(entry.get("colour", (1.0, 1.0, 1.0)), f"{where}.colour")
    if any(c < 0 or c > 1 for c in colour):
        raise ValueError(f"{where}.colour: each of r, g, b must lie in [0, 1], not {list(colour)}")
    return Light(tuple(x / length for x in d), float(e), colour)


def _vector(x, where: str) -> tuple:
    if isinstance(x, (str, bytes)) or not hasattr(x, "__len__") or len(x) != 3:
        raise ValueError(f"{where} must be three numbers, not {x!r}")
    if not all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in x):
        raise ValueError(f"{where} must be three finite numbers, not {x!r}")
    return tuple(float(c) for c in x)


def rig_lights(shading) -> tuple | None:
    """The lights of a checked setting (``four-suns``: :data:`FOUR_SUNS`), None for ``none``
    and ``headlight`` (which are not lists of lights)."""
    if shading == "four-suns":
        return FOUR_SUNS
    return None if isinstance(shading, str) else tuple(shading)


def lights_array(lights) -> np.ndarray:
    """(L, 6) float64 rows ``lx, ly, lz, E r, E g, E b`` (the kernels' layout) of ``lights``,
    lights of one direction summed into one row (the BRDF is linear in the light: ``four-suns``'
    key and rim are one row)."""
    rows: dict[tuple, list] = {}
    for l in lights:
        row = rows.setdefault(tuple(l.direction), [0.0, 0.0, 0.0])
        for k, c in enumerate(l.colour):
            row[k] += l.irradiance * c
    return np.array([[*d, *e] for d, e in rows.items()], np.float64).reshape(-1, 6)


def as_record(shading):
    """The JSON form of a checked setting: the name, or the list of lights as mappings."""
    if isinstance(shading, str):
        return shading
    return [{"direction": list(l.direction), "irradiance": l.irradiance, "colour": list(l.colour)} for l in shading]


def describe(shading) -> str:
    """One sentence naming the light, for the dataset card."""
    lights = rig_lights(shading)
    if lights is None:
        return shading
    rows = "; ".join(f"toward ({', '.join(f'{x:.4g}' for x in l.direction)}) at irradiance {l.irradiance:.4g}"
                     + ("" if l.colour == (1.0, 1.0, 1.0) else f", colour ({', '.join(f'{c:.3g}' for c in l.colour)})")
                     for l in lights)
    name = "four-suns" if shading == "four-suns" else f"{len(lights)} light{'s' * (len(lights) != 1)} of its own"
    return f"{name}: {rows}"
