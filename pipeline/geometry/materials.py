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

Every texture a material names is read before anything is rendered: one that is missing or
cannot be decoded is a :class:`~pipeline.core.errors.MeshError` naming the mesh and the file.
"""

from __future__ import annotations

import json
import re
import struct
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from ..core.errors import MeshError
from .color import DEFAULT_COLOR, GL_WRAPS, Appearance
from .srgb import SRGB8_TO_LINEAR


def scene_mesh(scene, path: Path, linear_vertex_colors: bool = False, wrap: tuple = (0, 0),
               colours: bool = True, no_kd: frozenset = frozenset()):
    """``(vertices (V, 3) float64, faces (F, 3) int64, Appearance)`` of a trimesh ``Scene``:
    every triangle geometry placed by its node's transform, in the graph's order.
    ``linear_vertex_colors``: the file's vertex colours are linear (glTF), not sRGB;
    ``wrap``: the textures' ``(wrap_s, wrap_t)``; ``colours`` False: the geometry alone
    (the Appearance is None); ``no_kd``: the names of OBJ materials whose MTL has no ``Kd``
    (their texture as it is, not trimesh's default diffuse 0.4)."""
    import trimesh

    verts, faces, colors, color_index, uvs, uv_index, face_texture = [], [], [], [], [], [], []
    alphas, modes, cutoffs = [], [], []
    textures: dict[int, int] = {}    # id of a trimesh image -> its index
    images, colored, nv, nc, nu = [], False, 0, 0, 0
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
        col, rows, has_colour, image, uv, alpha, mode, cutoff = _part_colour(g, linear_vertex_colors, no_kd)
        colored |= has_colour or mode != 0
        colors.append(col)
        alphas.append(alpha)
        modes.append(np.full(len(f), mode, np.int8))
        cutoffs.append(np.full(len(f), cutoff, np.float32))
        color_index.append(rows + nc)
        if image is not None and uv is not None:
            key = id(image)
            if key not in textures:
                textures[key] = len(images)
                images.append(_texture_array(image, path, getattr(getattr(g.visual, "material", None), "name", None)))
            uvs.append(np.asarray(uv, np.float32))
            uv_index.append(f + nu)
            face_texture.append(np.full(len(f), textures[key], np.int32))
            nu += len(uv)
        else:
            uv_index.append(np.zeros_like(f))
            face_texture.append(np.full(len(f), -1, np.int32))
        nc += len(col)
    if not faces:
        raise MeshError(path, "no triangles in file")
    v, f = np.concatenate(verts), np.concatenate(faces)
    if not colours:
        return v, f, None
    if not colored:
        return v, f, Appearance.plain()
    look = Appearance(colors=np.concatenate(colors).astype(np.float32),
                      color_index=np.concatenate(color_index).astype(np.int32), colored=True)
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
    return v, f, look


def _part_colour(g, linear_vertex_colors: bool, no_kd: frozenset = frozenset()):
    """One geometry's ``(colours (C, 3) float32 linear, corner rows (F, 3) into them,
    coloured?, texture image or None, uv (V, 2) or None, alphas (C,), alpha mode, cutoff)``."""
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
    if mat is None:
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


def check_gltf_images(header: dict, data: bytes, path: Path, resolver) -> None:
    """Every image a material's ``baseColorTexture`` uses is there and decodes; else a
    :class:`MeshError` naming the mesh and the image (its ``uri``, or its index if embedded)."""
    images, textures = header.get("images", []), header.get("textures", [])
    used = {textures[m["pbrMetallicRoughness"]["baseColorTexture"]["index"]].get("source")
            for m in header.get("materials", []) if "baseColorTexture" in m.get("pbrMetallicRoughness", {})
            and m["pbrMetallicRoughness"]["baseColorTexture"].get("index", len(textures)) < len(textures)}
    for i in sorted(k for k in used if k is not None):
        if i >= len(images):
            raise MeshError(path, f"texture image {i}: the file lists only {len(images)} images")
        img = images[i]
        name = img.get("uri", f"embedded image {i}")
        if "uri" in img and not img["uri"].startswith("data:"):
            blob = _read_beside(img["uri"], path, resolver)
        elif "bufferView" in img:
            blob = _glb_view(header, data, img["bufferView"], path, name)
        else:
            continue   # a data: URI; trimesh decodes it, and _texture_array says if it cannot
        _decode_check(blob, name, path)


def check_mtl_textures(data: bytes, path: Path, resolver) -> frozenset:
    """Every material library an OBJ names (``mtllib``) and every ``map_Kd`` texture in them
    is beside the mesh and decodes; else a :class:`MeshError` naming the mesh and the file.
    Returns the names of the materials with a ``map_Kd`` and no ``Kd``."""
    text = data.decode("utf-8", "replace")
    no_kd = set()
    for lib in re.findall(r"^\s*mtllib\s+(.+?)\s*$", text, re.M):
        mtl = _read_beside(lib, path, resolver).decode("utf-8", "replace")
        for block in re.split(r"^\s*newmtl\s+", mtl, flags=re.M)[1:]:
            name = block.split("\n", 1)[0].strip()
            if re.search(r"^\s*map_Kd\s", block, re.M) and not re.search(r"^\s*Kd\s", block, re.M):
                no_kd.add(name)
        for tex in re.findall(r"^\s*map_Kd\s+(.+?)\s*$", mtl, re.M):
            name = tex.split()[-1] if not _exists(tex, resolver) else tex   # options (-s 1 1 1 ...) before the name
            _decode_check(_read_beside(name, path, resolver), name, path)
    return frozenset(no_kd)


def _exists(name: str, resolver) -> bool:
    try:
        resolver.get(name)
        return True
    except Exception:
        return False


def _read_beside(name: str, path: Path, resolver) -> bytes:
    if resolver is None:
        raise MeshError(path, f"texture {name}: the mesh was given as bytes, with no folder to read it from")
    try:
        return resolver.get(name)
    except Exception:
        raise MeshError(path, f"texture {name}: not found beside the mesh") from None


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


def _decode_check(blob: bytes, name: str, path: Path) -> None:
    """The image's header and structure read (PNG: every chunk's CRC) without decoding its
    pixels, which :func:`_texture_array` does once, later."""
    import io

    from PIL import Image

    try:
        with Image.open(io.BytesIO(blob)) as im:
            im.verify()
    except Exception as e:
        raise MeshError(path, f"texture {name}: cannot decode it ({type(e).__name__}: {e})") from None
