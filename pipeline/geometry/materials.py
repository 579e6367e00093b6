"""Meshes with their colour: trimesh scenes (glTF/GLB, OBJ + MTL, PLY…) as one triangle mesh
and its :class:`~pipeline.geometry.color.Appearance`.

Every geometry of the scene is placed by its node's transform and concatenated in the
scene graph's order (the order of trimesh's own ``force="mesh"``, so the geometry is the
same as the colourless load's). What each part contributes:

* glTF PBR materials: ``baseColorFactor`` (linear) times ``baseColorTexture`` (sRGB) at
  ``TEXCOORD_0``, times ``COLOR_0`` (linear, by the glTF spec); the wrap modes of the
  file's samplers when they all agree (trimesh keeps no sampler per texture), else repeat.
* OBJ + MTL: ``Kd`` (taken as linear, as the glTF converters do) times ``map_Kd`` (sRGB),
  the texture files read beside the mesh; repeat.
* PLY, OFF, glTF without material: vertex or face colours, 8-bit sRGB (glTF's ``COLOR_0``
  linear). A part with no colour at all gets :data:`~pipeline.geometry.color.DEFAULT_COLOR`.

Every material file a mesh names (an OBJ's ``mtllib`` libraries and ``map_Kd`` textures, a
glTF's base-colour images) is read before anything is rendered. One that is missing, outside
the mesh's folder (never read), or that cannot be decoded (a broken file, KTX2/Basis) is an
:class:`Unusable`: the surfaces that use it get the default material
(:data:`~pipeline.geometry.color.DEFAULT_COLOR`, the colour of a mesh without any), as
Blender's and trimesh's importers load such a file, and its name is kept
(:attr:`Appearance.fallbacks`) so that the object's record says so; ``strict`` loads make it
a :class:`~pipeline.core.errors.MeshError` instead.
"""

from __future__ import annotations

import json
import os
import re
import struct
from collections import namedtuple
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from ..core.errors import MeshError
from .brdf import DEFAULT_METALLIC, DEFAULT_ROUGHNESS
from .color import DEFAULT_COLOR, GL_WRAPS, Appearance
from .srgb import SRGB8_TO_LINEAR


MAPS = ("metallicRoughnessTexture", "normalTexture", "emissiveTexture")   # Appearance.maps' columns


def scene_mesh(scene, path: Path, linear_vertex_colors: bool = False, wrap: tuple = (0, 0),
               colours: bool = True, no_kd: frozenset = frozenset(), usable: frozenset | None = None,
               extras: dict | None = None):
    """``(vertices (V, 3) float64, faces (F, 3) int64, Appearance)`` of a trimesh ``Scene``:
    every triangle geometry placed by its node's transform, in the graph's order.
    ``linear_vertex_colors``: the file's vertex colours are linear (glTF), not sRGB;
    ``wrap``: the textures' ``(wrap_s, wrap_t)``; ``colours`` False: the geometry alone
    (the Appearance is None); ``no_kd``: the names of OBJ materials whose MTL has no ``Kd``
    (their texture as it is, not trimesh's default diffuse 0.4); ``usable``: when given, the
    names of the only materials used, any other being the default material (a material file
    was :class:`Unusable`); ``extras``: what trimesh does not keep of a glTF's materials, by
    material name (:func:`gltf_material_extras`)."""
    import trimesh

    verts, faces, colors, color_index, uvs, uv_index, face_texture = [], [], [], [], [], [], []
    alphas, modes, cutoffs = [], [], []
    pbr, normals, normal_index, smooth, nn, scales = [], [], [], False, 0, []   # what a light rig reads
    tangents, tangent_index, nt = [], [], 0
    textures: dict[tuple, int] = {}    # (id of a trimesh image, linear data?) -> its index
    images, colored, nv, nc, nu = [], False, 0, 0, 0
    face_maps, linear = [], []

    def texture_index(image, data: bool, name) -> int:
        key = (id(image), data)
        if key not in textures:
            textures[key] = len(images)
            images.append(_texture_array(image, path, name))
            if data:
                linear.append(textures[key])
        return textures[key]

    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        g = scene.geometry.get(name)
        if not isinstance(g, trimesh.Trimesh) or len(g.faces) == 0:
            continue
        v = np.asarray(g.vertices, np.float64)
        f = np.asarray(g.faces, np.int64)
        verts.append(v @ np.asarray(transform)[:3, :3].T + np.asarray(transform)[:3, 3])
        faces.append(f + nv)
        nv += len(v)
        if not colours:
            continue
        part_normals = _file_normals(g, np.asarray(transform)[:3, :3])
        smooth |= part_normals is not None
        normals.append(part_normals if part_normals is not None else np.zeros((0, 3), np.float32))
        normal_index.append(f + nn if part_normals is not None else np.full_like(f, -1))
        nn += len(normals[-1])
        part_tangents = _file_tangents(g, np.asarray(transform)[:3, :3])
        tangents.append(part_tangents if part_tangents is not None else np.zeros((0, 4), np.float32))
        tangent_index.append(f + nt if part_tangents is not None else np.full_like(f, -1))
        nt += len(tangents[-1])
        mat = getattr(g.visual, "material", None)
        mat = mat if usable is None or getattr(mat, "name", None) in usable else None
        pbr.append(np.repeat(np.asarray([_pbr(mat, extras)], np.float32), len(f), axis=0))
        col, rows, has_colour, image, uv, alpha, mode, cutoff = _part_colour(g, linear_vertex_colors, no_kd, usable)
        maps = [getattr(mat, key, None) if uv is not None and getattr(g.visual, "kind", None) == "texture" else None
                for key in MAPS]
        colored |= has_colour or mode != 0
        colors.append(col)
        alphas.append(alpha)
        modes.append(np.full(len(f), mode, np.int8))
        cutoffs.append(np.full(len(f), cutoff, np.float32))
        color_index.append(rows + nc)
        name = getattr(mat, "name", None)
        if (image is not None or any(m is not None for m in maps)) and uv is not None:
            turn = ((extras or {}).get(name) or {}).get("uv_transform") if mat is not None else None
            uv = uv if turn is None else np.asarray(uv, np.float64) @ turn[:, :2].T + turn[:, 2]
            uvs.append(np.asarray(uv, np.float32))
            uv_index.append(f + nu)
            face_texture.append(np.full(len(f), -1 if image is None else texture_index(image, False, name), np.int32))
            nu += len(uv)
        else:
            uv_index.append(np.zeros_like(f))
            face_texture.append(np.full(len(f), -1, np.int32))
        face_maps.append(np.tile(np.array([-1 if m is None else texture_index(m, key != "emissiveTexture", name)
                                           for key, m in zip(MAPS, maps)], np.int32), (len(f), 1)))
        scales.append(np.full(len(f), _normal_scale(mat, extras), np.float32))
        nc += len(col)
    if not faces:
        points = sum(len(g.vertices) for g in scene.geometry.values() if isinstance(g, trimesh.PointCloud))
        raise MeshError(path, f"no triangles in file: points only ({points} point{'s' * (points != 1)})" if points else
                        "no triangles in file")
    v, f = np.concatenate(verts), np.concatenate(faces)
    if not colours:
        return v, f, None
    look = (Appearance(colors=np.concatenate(colors).astype(np.float32),
                       color_index=np.concatenate(color_index).astype(np.int32), colored=True) if colored
            else Appearance.plain())
    _add_surface(look, np.concatenate(pbr), normals, normal_index, f, v, smooth)
    if nt:
        look.tangents = np.concatenate(tangents).astype(np.float32)
        look.tangent_index = np.concatenate(tangent_index).astype(np.int32)
    if not colored:
        return v, f, look
    mode = np.concatenate(modes)
    if mode.any():
        look.alphas = np.concatenate(alphas).astype(np.float32)
        look.face_mode, look.cutoff = mode, np.concatenate(cutoffs)
    if images:
        look.uvs = np.concatenate(uvs) if uvs else np.zeros((1, 2), np.float32)
        look.uv_index = np.concatenate(uv_index).astype(np.int32)
        look.face_texture = np.concatenate(face_texture)
        look.textures = tuple(images)
        look.wraps = (tuple(wrap),) * len(images)
        look.linear = tuple(linear)
        maps = np.concatenate(face_maps)
        if (maps >= 0).any():
            look.maps = maps
            scale = np.concatenate(scales)
            look.normal_scale = scale if (scale != 1).any() else np.zeros(0, np.float32)
    return v, f, look


def gltf_material_extras(header: dict) -> dict:
    """``{material name: {"normal_scale", "emissive_strength", "uv_transform"}}`` of a glTF's
    materials whose names are unique: the ``normalTexture.scale``,
    ``KHR_materials_emissive_strength`` and ``KHR_texture_transform`` that trimesh does not
    keep (:func:`material_uv_transform`)."""
    mats = [m for m in header.get("materials", []) if isinstance(m, dict)]
    names = [m.get("name") for m in mats]
    out = {}
    for m in mats:
        if not isinstance(m.get("name"), str) or names.count(m["name"]) != 1:
            continue
        scale = (m.get("normalTexture") or {}).get("scale", 1.0)
        strength = ((m.get("extensions") or {}).get("KHR_materials_emissive_strength") or {}).get("emissiveStrength",
                                                                                                 1.0)
        out[m["name"]] = {"normal_scale": float(scale) if isinstance(scale, (int, float)) else 1.0,
                          "emissive_strength": float(strength) if isinstance(strength, (int, float)) else 1.0,
                          "uv_transform": material_uv_transform(m)[0]}
    return out


def _texture_infos(material: dict) -> dict:
    """``{name: textureInfo}`` of a glTF material's textures (base colour first)."""
    pbr = material.get("pbrMetallicRoughness") or {}
    infos = {"baseColorTexture": pbr.get("baseColorTexture"),
             "metallicRoughnessTexture": pbr.get("metallicRoughnessTexture"),
             "normalTexture": material.get("normalTexture"), "emissiveTexture": material.get("emissiveTexture")}
    return {k: i for k, i in infos.items() if isinstance(i, dict)}


def uv_transform(info: dict) -> np.ndarray | None:
    """The (2, 3) affine map of texture coordinates as trimesh holds them (v up: ``(u, 1 - v)``
    of the file's) that a textureInfo's ``KHR_texture_transform`` gives, or None (none, or
    not numbers). In the file's UV space (origin at the image's top left, v down) the
    extension's ``offset``, ``rotation`` r and ``scale`` map ``uv`` to ``T R S uv`` with
    ``R = [[cos r, sin r], [-sin r, cos r]]``: the matrix of the extension's own example (its
    lower-left quadrant, turned 90 degrees clockwise) and of Blender's, Babylon's and three.js's
    importers; the GLSL listing in the extension's text has its transpose
    (KhronosGroup/glTF#1563)."""
    ext = (info.get("extensions") or {}).get("KHR_texture_transform")
    if not isinstance(ext, dict):
        return None
    try:
        ox, oy = (float(x) for x in ext.get("offset", (0.0, 0.0)))
        sx, sy = (float(x) for x in ext.get("scale", (1.0, 1.0)))
        r = float(ext.get("rotation", 0.0))
    except (TypeError, ValueError):
        return None
    c, s = np.cos(r), np.sin(r)
    file_space = np.array([[c * sx, s * sy, ox], [-s * sx, c * sy, oy], [0.0, 0.0, 1.0]])
    flip = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, 1.0]])     # (u, v) <-> (u, 1 - v), its own inverse
    return (flip @ file_space @ flip)[:2]


def material_uv_transform(material: dict) -> tuple[np.ndarray | None, tuple[str, ...]]:
    """``(the (2, 3) map, the textures whose own transform is not it)`` of a glTF material: its
    textures share one set of texture coordinates here, so the base colour's
    :func:`uv_transform` (else the first of its textures that has one) applies to all; a
    texture whose transform differs (none where the others have one included) is named."""
    infos = _texture_infos(material)
    maps = {k: uv_transform(i) for k, i in infos.items()}
    chosen = next((m for m in maps.values() if m is not None), None)
    if chosen is None:
        return None, ()
    differ = tuple(k for k, m in maps.items() if m is None or not np.allclose(m, chosen))
    return chosen, differ


def _normal_scale(mat, extras: dict | None) -> float:
    return ((extras or {}).get(getattr(mat, "name", None)) or {}).get("normal_scale", 1.0)


def _pbr(mat, extras: dict | None = None) -> tuple:
    """``(metallic, roughness, emissive r, g, b)`` of a trimesh material: glTF's
    ``metallicFactor``, ``roughnessFactor`` (1 where the file says nothing, as the spec's
    defaults) and ``emissiveFactor`` (× ``KHR_materials_emissive_strength`` from ``extras``);
    any other material (OBJ, PLY) or none the defaults of :mod:`pipeline.geometry.brdf`, not
    emissive."""
    if mat is None or not hasattr(mat, "baseColorFactor"):
        return DEFAULT_METALLIC, DEFAULT_ROUGHNESS, 0.0, 0.0, 0.0
    metallic = 1.0 if getattr(mat, "metallicFactor", None) is None else float(mat.metallicFactor)
    rough = 1.0 if getattr(mat, "roughnessFactor", None) is None else float(mat.roughnessFactor)
    em = getattr(mat, "emissiveFactor", None)
    em = np.zeros(3) if em is None else np.asarray(em, np.float64).reshape(-1)[:3]
    em = em * ((extras or {}).get(getattr(mat, "name", None)) or {}).get("emissive_strength", 1.0)
    return (min(max(metallic, 0.0), 1.0), min(max(rough, 0.0), 1.0), *np.clip(em, 0.0, None).tolist())


TANGENT_ALIAS = "_TANGENT"     # a glTF's TANGENT under a name trimesh keeps (a custom vertex attribute)


def with_tangent_alias(data: bytes, header: dict) -> bytes:
    """The glTF/GLB ``data`` with each primitive's ``TANGENT`` accessor also named
    :data:`TANGENT_ALIAS`, which trimesh keeps as a vertex attribute row for row with the
    vertices (it drops ``TANGENT`` itself); unchanged where no primitive has one. A
    Draco-compressed primitive's is left out (its accessors hold no data of their own)."""
    import copy

    def read(h):        # the attribute dicts of the primitives whose TANGENT trimesh can be given
        prims = [p for m in h.get("meshes") or [] if isinstance(m, dict) for p in m.get("primitives") or []]
        return [p["attributes"] for p in prims if isinstance(p, dict) and isinstance(p.get("attributes"), dict) and
                "TANGENT" in p["attributes"] and "KHR_draco_mesh_compression" not in (p.get("extensions") or {})]

    if not read(header):
        return data
    h = copy.deepcopy(header)
    for attrs in read(h):
        attrs[TANGENT_ALIAS] = attrs["TANGENT"]
    return glb_with_header(data, h)


def _file_tangents(g, transform: np.ndarray) -> np.ndarray | None:
    """(V, 4) float32 the file's tangents of a geometry (:func:`with_tangent_alias`): xyz turned
    by its node's linear ``transform`` (a tangent moves with the surface) and made unit, w the
    bitangent's sign (-1 or 1, flipped by a mirroring transform); None where it gives none."""
    t = (getattr(g, "vertex_attributes", None) or {}).get(TANGENT_ALIAS)
    if t is None:
        return None
    t = np.asarray(t, np.float64)
    if t.shape != (len(g.vertices), 4) or not np.isfinite(t).all():
        return None
    return turn_tangents(np.column_stack([t[:, :3], np.where(t[:, 3] < 0, -1.0, 1.0)]), transform)


def turn_tangents(tangents: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """(T, 4) float32 ``tangents`` (xyz, the bitangent's sign w) under the linear ``transform``
    (3, 3): xyz turned with the surface and made unit, w flipped where it mirrors."""
    t = np.asarray(tangents, np.float64)
    xyz = t[:, :3] @ np.asarray(transform, np.float64).T
    xyz /= np.maximum(np.linalg.norm(xyz, axis=1, keepdims=True), 1e-300)
    w = t[:, 3] * (-1.0 if np.linalg.det(transform) < 0 else 1.0)
    return np.column_stack([xyz, w]).astype(np.float32)


def _file_normals(g, rotation: np.ndarray) -> np.ndarray | None:
    """(V, 3) float32 unit vertex normals that the file gives a geometry (glTF ``NORMAL``, OBJ
    ``vn``, PLY normals), turned by its node's ``rotation`` (the inverse transpose), or None
    where it gives none (trimesh would make them up)."""
    if "vertex_normals" not in g._cache:
        return None
    n = np.asarray(g.vertex_normals, np.float64)
    if n.shape != (len(g.vertices), 3) or not np.isfinite(n).all():
        return None
    n = n @ np.linalg.inv(rotation) if abs(np.linalg.det(rotation)) > 1e-300 else n     # rows: (M^-T n)^T = n^T M^-1
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0).astype(np.float32)


def _add_surface(look: Appearance, pbr: np.ndarray, normals: list, normal_index: list, f: np.ndarray,
                 v: np.ndarray, smooth: bool) -> None:
    """Set what a light rig reads on ``look``: ``pbr`` (F, 5) per face (:func:`_pbr`) where any
    differs from the defaults, and the file's vertex normals where some part has them (a part
    without them, and a zero normal, gets its face normals as corner normals)."""
    from .shading import face_normals

    defaults = np.array([DEFAULT_METALLIC, DEFAULT_ROUGHNESS, 0.0, 0.0, 0.0], np.float32)
    if len(pbr) and not (pbr == defaults).all():
        look.metallic, look.roughness = pbr[:, 0].copy(), pbr[:, 1].copy()
        if (pbr[:, 2:] > 0).any():
            look.emissive = np.ascontiguousarray(pbr[:, 2:])
    if not smooth:
        return
    rows = np.concatenate(normal_index)
    table = np.concatenate(normals)
    flat = face_normals(v, f).astype(np.float32)
    bad = rows < 0
    if len(table):
        bad |= np.linalg.norm(table[np.maximum(rows, 0)], axis=2) < 0.5
    extra = np.flatnonzero(bad.any(axis=1))           # faces with a corner lacking a normal: flat ones
    rows = rows.copy()
    rows[extra] = len(table) + np.arange(len(extra))[:, None]
    look.normals = np.concatenate([table, flat[extra]]).astype(np.float32)
    look.normal_index = rows.astype(np.int32)


def _part_colour(g, linear_vertex_colors: bool, no_kd: frozenset = frozenset(), usable: frozenset | None = None):
    """One geometry's ``(colours (C, 3) float32 linear, corner rows (F, 3) into them,
    coloured?, texture image or None, uv (V, 2) or None, alphas (C,), alpha mode, cutoff)``;
    a material not in ``usable`` (when given) is the default material."""
    vis, f = g.visual, np.asarray(g.faces, np.int64)
    kind = getattr(vis, "kind", None)
    flat = np.zeros_like(f)

    def ones(c):
        return np.ones(len(c), np.float32)

    if kind == "vertex":
        c = _vertex_colours(vis.vertex_colors, linear_vertex_colors)
        return c, f, True, None, None, ones(c), 0, 0.5
    if kind == "face":
        per_face = np.repeat(np.arange(len(f))[:, None], 3, axis=1)
        c = _vertex_colours(vis.face_colors, linear_vertex_colors)
        return c, per_face, True, None, None, ones(c), 0, 0.5
    mat = getattr(vis, "material", None)
    if mat is None or (usable is not None and getattr(mat, "name", None) not in usable):
        return np.array([DEFAULT_COLOR], np.float32), flat, False, None, None, np.ones(1, np.float32), 0, 0.5
    factor, image, alpha, mode, cutoff = _material(mat, no_kd)
    uv = getattr(vis, "uv", None)
    vc = vis.vertex_attributes.get("color") if hasattr(vis, "vertex_attributes") else None
    if vc is not None and len(vc) == len(g.vertices):   # glTF COLOR_0 beside a material
        vca = np.asarray(vc)
        a = (vca[:, 3] / 255.0 if vca.dtype == np.uint8 else vca[:, 3]) if vca.shape[1] == 4 else np.ones(len(vca))
        return ((factor * _vertex_colours(vc, linear_vertex_colors)).astype(np.float32), f, True, image, uv,
                (alpha * a).astype(np.float32), mode, cutoff)
    if image is not None and uv is not None or not np.allclose(factor, 1.0) or mode != 0:
        return factor[None, :].astype(np.float32), flat, True, image, uv, np.array([alpha], np.float32), mode, cutoff
    return (np.array([DEFAULT_COLOR], np.float32), flat, False, None, None, np.ones(1, np.float32), 0,
            0.5)   # white, untextured: no colour


def _material(mat, no_kd: frozenset = frozenset()):
    """``(factor (3,) float64 linear, image or None, alpha, alpha mode, cutoff)`` of a trimesh
    material (PBR or simple). glTF: ``alphaMode`` (OPAQUE 0, MASK 1, BLEND 2) and
    ``alphaCutoff`` (0.5 by default), the factor's alpha; OBJ: opaque, and a material in
    ``no_kd`` (a ``map_Kd`` without ``Kd``) the texture as it is."""
    if mat is None:
        return np.ones(3), None, 1.0, 0, 0.5
    alpha, mode, cutoff = 1.0, 0, 0.5
    if hasattr(mat, "baseColorFactor"):
        factor, image = mat.baseColorFactor, mat.baseColorTexture
        mode = {"MASK": 1, "BLEND": 2}.get(str(getattr(mat, "alphaMode", None) or "OPAQUE").upper(), 0)
        if getattr(mat, "alphaCutoff", None) is not None:
            cutoff = float(mat.alphaCutoff)
    else:
        factor, image = getattr(mat, "diffuse", None), getattr(mat, "image", None)
        if getattr(mat, "name", None) in no_kd:
            factor = None
    if factor is not None and len(factor) == 4:
        alpha = float(np.asarray(factor, np.float64)[3] / 255.0)
    factor = np.ones(3) if factor is None else np.asarray(factor, np.float64)[:3] / 255.0
    return factor, image, alpha, mode, cutoff


def _vertex_colours(c, linear: bool) -> np.ndarray:
    """(N, 3) float32 linear RGB of trimesh's (N, 3 or 4) uint8 colours (sRGB unless ``linear``)."""
    c = np.asarray(c)
    c8 = c[:, :3].astype(np.uint8) if c.dtype == np.uint8 else np.clip(np.round(c[:, :3] * 255), 0, 255).astype(np.uint8)
    return (c8.astype(np.float32) / 255.0) if linear else SRGB8_TO_LINEAR[c8]


def _texture_array(image, path: Path, material: str | None = None) -> np.ndarray:
    """(H, W, 4) uint8 RGBA (sRGB colour, linear alpha) of a PIL image (decoded here, once per mesh); a :class:`MeshError`
    naming the texture (its file, else its material) when it cannot be decoded."""
    name = getattr(image, "filename", "") or f"of material {material!r}"
    try:
        return np.ascontiguousarray(np.asarray(image.convert("RGBA"), np.uint8))
    except Exception as e:   # PIL raises many kinds on a broken file
        raise MeshError(path, f"texture {name}: cannot decode it ({type(e).__name__}: {e})") from None


# ---------------------------------------------------------------- the files' own records
def gltf_header(data: bytes, path: Path) -> dict:
    """The JSON of a ``.gltf`` file or of a ``.glb``'s first chunk ({} when unreadable: trimesh then says why)."""
    try:
        if data[:4] == b"glTF":
            length, kind = struct.unpack("<I4s", data[12:20])
            return json.loads(data[20:20 + length]) if kind == b"JSON" else {}
        return json.loads(data)
    except (ValueError, struct.error):
        return {}


def gltf_wrap(header: dict) -> tuple[int, int]:
    """The textures' ``(wrap_s, wrap_t)`` (indices of :data:`~pipeline.geometry.color.WRAPS`):
    the samplers' when every texture's agrees, else repeat (glTF's default)."""
    samplers = header.get("samplers", [])
    modes = set()
    for t in header.get("textures", []):
        s = samplers[t["sampler"]] if "sampler" in t and t["sampler"] < len(samplers) else {}
        modes.add((GL_WRAPS.get(s.get("wrapS", 10497), 0), GL_WRAPS.get(s.get("wrapT", 10497), 0)))
    return modes.pop() if len(modes) == 1 else (0, 0)


def referenced_files(data: bytes, path: Path) -> list[str]:
    """The names (relative to the mesh's folder) of the files an OBJ or glTF/GLB reads besides
    itself: an OBJ's ``mtllib`` libraries and their ``map_Kd`` textures, a glTF's external
    ``buffers`` and ``images`` (not ``data:`` URIs). Libraries that cannot be read are named
    but not followed."""
    suffix = path.suffix.lower()
    names: list[str] = []
    if suffix == ".obj":
        text = data.decode("utf-8", "replace")
        for lib in re.findall(r"^\s*mtllib\s+(.+?)\s*$", text, re.M):
            names.append(lib)
            try:
                mtl = (path.parent / lib).read_text("utf-8", "replace")
            except OSError:
                continue
            for tex in re.findall(r"^\s*map_Kd\s+(.+?)\s*$", mtl, re.M):
                names.append(tex if (path.parent / tex).exists() else tex.split()[-1])
    elif suffix in (".gltf", ".glb"):
        header = gltf_header(data, path)
        for item in header.get("buffers", []) + header.get("images", []):
            uri = item.get("uri")
            if uri and not uri.startswith("data:"):
                names.append(unquote(uri))
    return sorted(set(names))


@dataclass(frozen=True)
class Unusable:
    """A material file that could not be used: ``kind`` (``material library``, ``texture``),
    ``name`` (as the mesh names it, or ``embedded image 3``) and ``reason``."""

    kind: str
    name: str
    reason: str

    def __str__(self) -> str:
        return f"{self.kind} {self.name}: {self.reason}"


def check_gltf_images(header: dict, data: bytes, path: Path, resolver) -> tuple[list[Unusable], set[int]]:
    """``(unusable images, indices of the materials that use them)``: every image a material's
    ``baseColorTexture`` uses, checked to be there and to decode (its ``uri``, or its index
    if embedded)."""
    images, textures = header.get("images", []), header.get("textures", [])
    uses: dict[int, set[int]] = {}    # texture index -> materials
    for m, mat in enumerate(header.get("materials", [])):
        ref = mat.get("pbrMetallicRoughness", {}).get("baseColorTexture")
        if isinstance(ref, dict) and isinstance(ref.get("index"), int):
            uses.setdefault(ref["index"], set()).add(m)
    bad: list[Unusable] = []
    materials: set[int] = set()
    for t in sorted(uses):
        tex = textures[t] if 0 <= t < len(textures) else None
        source = tex.get("source") if isinstance(tex, dict) else None
        if tex is None:
            problem = Unusable("texture", f"{t}", f"the file lists only {len(textures)} textures")
        elif source is None:
            ext = ", ".join(sorted((tex.get("extensions") or {}).keys())) or "none"
            problem = Unusable("texture", f"{t}", f"no image this reader decodes (extensions: {ext})")
        elif not 0 <= source < len(images):
            problem = Unusable("texture", f"image {source}", f"the file lists only {len(images)} images")
        else:
            problem = _gltf_image_problem(header, data, images[source], source, path, resolver)
        if problem is not None:
            if problem not in bad:
                bad.append(problem)
            materials |= uses[t]
    return bad, materials


def _gltf_image_problem(header: dict, data: bytes, img: dict, index: int, path: Path, resolver) -> Unusable | None:
    """Why image ``index`` (its record ``img``) cannot be used, or None."""
    name = img.get("uri", f"embedded image {index}") if not str(img.get("uri", "")).startswith("data:") \
        else f"embedded image {index}"
    if "uri" in img and not img["uri"].startswith("data:"):
        blob, why = read_beside(unquote(img["uri"]), resolver)
        if blob is None:
            return Unusable("texture", name, why)
    elif "bufferView" in img:
        blob = _glb_view(header, data, img["bufferView"], path, name)
    else:
        return None   # a data: URI; trimesh decodes it, and _texture_array says if it cannot
    why = _decode_problem(blob)
    return None if why is None else Unusable("texture", name, why)


def without_materials(data: bytes, header: dict, materials: set[int]) -> bytes:
    """The glTF/GLB file ``data`` (its JSON ``header``) with the materials of index
    ``materials`` replaced by the default material (their name kept), the rest as it was."""
    mats = [({"name": m["name"]} if "name" in m else {}) if i in materials else m
            for i, m in enumerate(header.get("materials", []))]
    return glb_with_header(data, {**header, "materials": mats})


def glb_with_header(data: bytes, header: dict) -> bytes:
    """The glTF/GLB file ``data`` with its JSON replaced by ``header`` (a GLB's binary chunk
    byte for byte)."""
    text = json.dumps(header, separators=(",", ":")).encode()
    if data[:4] != b"glTF":
        return text
    text += b" " * (-len(text) % 4)      # a GLB chunk is 4-byte aligned, JSON padded with spaces
    old = struct.unpack("<I", data[12:16])[0]
    body = struct.pack("<I4s", len(text), b"JSON") + text + data[20 + old:]
    return data[:8] + struct.pack("<I", 12 + len(body)) + body


MtlCheck = namedtuple("MtlCheck", "no_kd unusable usable unread")
MtlCheck.__doc__ = """What :func:`check_mtl_textures` found: the materials with a ``map_Kd`` and
no ``Kd``, the :class:`Unusable` files, the usable materials (None: every one) and the MTL
statements that nothing reads (``("MTL Ks", "MTL illum")``)."""
MTL_READ = ("newmtl", "Kd", "map_Kd")
GLTF_READ = ("KHR_draco_mesh_compression", "KHR_materials_emissive_strength",
             "KHR_texture_transform")   # extensions read


def check_mtl_textures(data: bytes, path: Path, resolver) -> MtlCheck:
    """The :class:`MtlCheck` of an OBJ: every material library it names (``mtllib``) and every
    ``map_Kd`` texture in them, checked to be beside the mesh and to decode. The usable
    materials (None when every file is): those defined by a library that was read, with a
    texture that was (any other, such as the one trimesh makes up for a ``usemtl`` of a
    missing library, gets the default)."""
    text = data.decode("utf-8", "replace")
    no_kd, fallback, bad, defined, unread = set(), set(), [], set(), set()
    for lib in re.findall(r"^\s*mtllib\s+(.+?)\s*$", text, re.M):
        blob, why = read_beside(lib, resolver)
        if blob is None:
            bad.append(Unusable("material library", lib, why))
            continue
        mtl = blob.decode("utf-8", "replace")
        unread |= {k for k in re.findall(r"^\s*([A-Za-z_]\w*)", mtl, re.M) if k not in MTL_READ}
        for block in re.split(r"^\s*newmtl\s+", mtl, flags=re.M)[1:]:
            name = block.split("\n", 1)[0].strip()
            defined.add(name)
            if re.search(r"^\s*map_Kd\s", block, re.M) and not re.search(r"^\s*Kd\s", block, re.M):
                no_kd.add(name)
            for tex in re.findall(r"^\s*map_Kd\s+(.+?)\s*$", block, re.M):
                tname, (blob_t, why) = tex, read_beside(tex, resolver)
                if blob_t is None and tex.split()[-1] != tex:   # options (-s 1 1 1 ...) before the name
                    tname, (blob_t, why) = tex.split()[-1], read_beside(tex.split()[-1], resolver)
                why = why if blob_t is None else _decode_problem(blob_t)
                if why is not None:
                    problem = Unusable("texture", tname, why)
                    bad += [] if problem in bad else [problem]
                    fallback.add(name)
    return MtlCheck(frozenset(no_kd), bad, (frozenset(defined - fallback) if bad else None),
                    tuple(f"MTL {k}" for k in sorted(unread)))


def gltf_unread(header: dict) -> tuple[str, ...]:
    """What of a glTF's materials nothing reads: its extensions but :data:`GLTF_READ`
    (``"extension KHR_xyz"``), an ``occlusionTexture`` (it darkens ambient light only, and no
    rig has any), texture coordinate sets other than 0, a ``KHR_texture_transform`` that
    differs between one material's textures (the base colour's applies to all:
    :func:`material_uv_transform`) or is on a material whose name is not unique (not applied),
    a Draco-compressed primitive's ``TANGENT``."""
    out = [f"extension {e}" for e in sorted(set(header.get("extensionsUsed") or [])) if e not in GLTF_READ]
    mats = [m for m in header.get("materials") or [] if isinstance(m, dict)]
    if any("occlusionTexture" in m for m in mats):
        out.append("occlusionTexture (no ambient light)")
    infos = [i for m in mats for i in _texture_infos(m).values()]
    sets = [i.get("texCoord", 0) for i in infos] + \
           [((i.get("extensions") or {}).get("KHR_texture_transform") or {}).get("texCoord", 0) for i in infos]
    if any(x != 0 for x in sets):
        out.append("texCoord other than 0 (TEXCOORD_0 used)")
    names = [m.get("name") for m in mats]
    transforms = [material_uv_transform(m) for m in mats]
    differ = sorted({k for _, keys in transforms for k in keys})
    if differ:
        out.append(f"KHR_texture_transform differs between textures ({', '.join(differ)} not as given)")
    if any(turn is not None and (not isinstance(m.get("name"), str) or names.count(m["name"]) != 1)
           for m, (turn, _) in zip(mats, transforms)):
        out.append("KHR_texture_transform on a material without a unique name (not applied)")
    prims = [p for m in header.get("meshes") or [] if isinstance(m, dict) for p in m.get("primitives") or []]
    if any(isinstance(p, dict) and "TANGENT" in (p.get("attributes") or {}) and
           "KHR_draco_mesh_compression" in (p.get("extensions") or {}) for p in prims):
        out.append("TANGENT of a Draco-compressed primitive (tangents from the UVs)")
    return tuple(out)


def read_beside(name: str, resolver) -> tuple[bytes | None, str]:
    """``(bytes, "")`` of the file ``name`` beside the mesh, or ``(None, why not)``: outside the
    mesh's folder (never read), not found, or no folder at all (a mesh given as bytes)."""
    if resolver is None:
        return None, "the mesh was given as bytes, with no folder to read it from"
    if os.path.isabs(name) or os.path.normpath(name).split(os.sep)[0] == "..":
        return None, "outside the mesh's folder (not read)"
    try:
        return resolver.get(name), ""
    except Exception:
        return None, "not found beside the mesh"


def _glb_view(header: dict, data: bytes, index: int, path: Path, name: str) -> bytes:
    """The bytes of buffer view ``index`` of a ``.glb``'s binary chunk."""
    try:
        view = header["bufferViews"][index]
        length = struct.unpack("<I", data[12:16])[0]
        start = 20 + length + 8     # after the JSON chunk and the BIN chunk's header
        off = start + view.get("byteOffset", 0)
        blob = data[off:off + view["byteLength"]]
        if len(blob) != view["byteLength"]:
            raise ValueError("past the end of the file")
        return blob
    except (KeyError, IndexError, ValueError, struct.error) as e:
        raise MeshError(path, f"texture {name}: its buffer view cannot be read ({e})") from None


def _decode_problem(blob: bytes) -> str | None:
    """Why the image ``blob`` cannot be decoded (its header and structure read, PNG: every
    chunk's CRC, without decoding its pixels, which :func:`_texture_array` does once later),
    or None."""
    import io

    from PIL import Image

    try:
        with Image.open(io.BytesIO(blob)) as im:
            im.verify()
    except Exception as e:
        return f"cannot decode it ({type(e).__name__}: {e})"
    return None
