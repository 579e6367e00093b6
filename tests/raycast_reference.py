"""The suite's reference for the area-averaged rgb: a supersampled ray cast, shared with nothing
the renderer does.

Open3D's ``RaycastingScene`` casts ``rays × rays`` rays through a regular grid inside every
pixel square of the rig's cameras (the stored intrinsics and poses); each hit gives its
triangle and barycentric coordinates, the colour is looked up here (corner colours, and the
texture bilinear at level 0 in linear light, decoded with the sRGB formula written out
below; lit, times the headlight written out here from each hit triangle's own normal and
the ray), an alpha-tested (``MASK``) hit below its cutoff counts as a miss (the assets put
nothing behind a cut-out), and each pixel is the average of its rays: alpha = the share of
rays that hit, colour = the average of the hits, in linear light, encoded to 8-bit sRGB.
Under a light rig (``lights``), each hit's radiance instead: the glTF 2.0 metallic-roughness
BRDF written out below from the specification (:func:`gltf_brdf`), at the shading normal
(the corner normals interpolated with the hit's barycentrics, else the triangle's), turned to
the side the ray sees, summed over the lights, plus the emissive; averaged, then clamped.
Also the procedural assets the suite and ``benchmarks/rgb_area.py`` check it on.
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry.color import Appearance
from pipeline.geometry.shading import AMBIENT


def _decode(c8: np.ndarray) -> np.ndarray:
    c = c8.astype(np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _encode(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.floor(255.0 * s + 0.5).astype(np.uint8)


def _texture_lookup(tex: np.ndarray, u: np.ndarray, v: np.ndarray, data: bool = False) -> np.ndarray:
    """(N, 4) linear RGBA (alpha as stored / 255), bilinear at level 0, repeat wrap; ``data``:
    the texture holds linear values (metallic-roughness, normals), not sRGB colour."""
    h, w = tex.shape[:2]
    rgb = tex[..., :3] / 255.0 if data else _decode(tex[..., :3])
    lin = np.concatenate([rgb, tex[..., 3:4] / 255.0], axis=-1)
    x, y = u * w - 0.5, (1.0 - v) * h - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    ax, ay = (x - x0)[:, None], (y - y0)[:, None]
    xa, xb, ya, yb = x0 % w, (x0 + 1) % w, y0 % h, (y0 + 1) % h
    return ((1 - ay) * ((1 - ax) * lin[ya, xa] + ax * lin[ya, xb]) + ay * ((1 - ax) * lin[yb, xa] + ax * lin[yb, xb]))


def gltf_brdf(base, metallic, roughness, n, l, v):
    """(N, 3) the glTF 2.0 Appendix B BRDF times max(n.l, 0), for (N, 3) base colours, (N,)
    metallic and roughness, and (N, 3) unit normal, light and view directions."""
    alpha = np.maximum(roughness, 0.03) ** 2
    a2 = (alpha ** 2)[:, None]
    h = l + v
    h = h / np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-300)
    dot = lambda a, b: np.sum(a * b, axis=1, keepdims=True)   # noqa: E731
    n_l, n_v = np.clip(dot(n, l), 0, 1), np.clip(dot(n, v), 0, 1)
    n_h, v_h = np.clip(dot(n, h), 0, 1), np.minimum(np.abs(dot(v, h)), 1)
    d = a2 / (np.pi * (n_h ** 2 * (a2 - 1) + 1) ** 2)
    with np.errstate(divide="ignore"):
        vis = np.where(n_l > 0, 0.5 / (n_l * np.sqrt(n_v ** 2 * (1 - a2) + a2) + n_v * np.sqrt(n_l ** 2 * (1 - a2) + a2)),
                       0)
    schlick = (1 - v_h) ** 5
    f_dielectric = 0.04 + (1 - 0.04) * schlick
    dielectric = (1 - f_dielectric) * base / np.pi + f_dielectric * d * vis
    metal = (base + (1 - base) * schlick) * d * vis
    m = metallic[:, None]
    return ((1 - m) * dielectric + m * metal) * n_l


def _map(look, column: int, t, uv, data: bool):
    """(N, 3) the material map ``column`` of ``look.maps`` at the hits (NaN where a face has none)."""
    out = np.full((len(t), 3), np.nan)
    k = look.maps[t, column]
    for kt in set(k.tolist()) - {-1}:
        m = k == kt
        out[m] = _texture_lookup(look.textures[kt], uv[m, 0], uv[m, 1], data)[:, :3]
    return out


def _radiance(vertices, faces, look, t, w, ray, c, lights):
    """(N, 3) linear radiance of hits on triangles ``t`` at barycentrics ``w`` (N, 3) along ``ray``."""
    tv = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)[t]]
    fn = np.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    if len(look.normal_index):
        n = (w[:, :, None] * np.asarray(look.normals, np.float64)[look.normal_index[t]]).sum(1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
    else:
        n = fn.copy()
    metallic = look.metallic[t].astype(np.float64) if len(look.metallic) else np.zeros(len(t))
    rough = look.roughness[t].astype(np.float64) if len(look.roughness) else np.full(len(t), 0.5)
    emissive = np.asarray(look.emissive, np.float64)[t] if len(look.emissive) else np.zeros((len(t), 3))
    if len(look.maps):
        uv = (w[:, :, None] * look.uvs[look.uv_index[t]]).sum(1)
        mr = _map(look, 0, t, uv, True)
        has = ~np.isnan(mr[:, 0])
        rough[has] *= mr[has, 1]
        metallic[has] *= mr[has, 2]
        em = _map(look, 2, t, uv, False)
        has = ~np.isnan(em[:, 0])
        emissive[has] *= em[has]
        nm = _map(look, 1, t, uv, True)
        has = ~np.isnan(nm[:, 0])
        if has.any():
            scale = look.normal_scale[t][has] if len(look.normal_scale) else np.ones(has.sum())
            local = 2 * nm[has] - 1
            local[:, :2] *= scale[:, None]
            # the face's tangent frame: solve [e1 e2] = [dP/du dP/dv] [duv1; duv2] for the two columns
            uvc = look.uvs[look.uv_index[t[has]]].astype(np.float64)
            duv = np.stack([uvc[:, 1] - uvc[:, 0], uvc[:, 2] - uvc[:, 0]], 1)            # (M, 2 edges, 2)
            edges = np.stack([tv[has, 1] - tv[has, 0], tv[has, 2] - tv[has, 0]], 1)      # (M, 2 edges, 3)
            dp = np.linalg.solve(duv, edges)                                             # rows dP/du, dP/dv
            nn = n[has]
            side = dp[:, 1]
            along = dp[:, 0]
            if len(look.tangent_index):
                # the file's tangents, interpolated; the bitangent's side their w times N x T
                filed = look.tangent_index[t[has], 0] >= 0
                corner = np.asarray(look.tangents, np.float64)[look.tangent_index[t[has]]]       # (M, 3, 4)
                given = (w[has][:, :, None] * corner[:, :, :3]).sum(1)
                along = np.where(filed[:, None], given, along)
                side = np.where(filed[:, None], corner[:, 0, 3:4] * np.cross(nn, given), side)
            tan = along - nn * np.sum(nn * along, 1, keepdims=True)
            tan /= np.linalg.norm(tan, axis=1, keepdims=True)
            bit = np.cross(nn, tan)
            bit *= np.sign(np.sum(bit * side, 1, keepdims=True))
            mapped = local[:, :1] * tan + local[:, 1:2] * bit + local[:, 2:3] * nn
            n[has] = mapped / np.linalg.norm(mapped, axis=1, keepdims=True)
    v = -ray / np.linalg.norm(ray, axis=1, keepdims=True)
    n = np.where(np.sum(fn * v, axis=1, keepdims=True) < 0, -n, n)
    out = np.zeros((len(t), 3))
    for light in lights:
        l = np.broadcast_to(np.asarray(light.direction, np.float64), n.shape)
        out += gltf_brdf(c, metallic, rough, n, l, v) * light.irradiance * np.asarray(light.colour)
    return out + emissive


def reference_rgba(vertices, faces, look: Appearance, rig, views, rays: int = 16,
                   lit: bool = False, lights=None) -> tuple[np.ndarray, np.ndarray]:
    """``(rgba (N, H, W, 4) uint8, coverage (N, H, W) float64)`` of views ``views`` of ``rig``,
    unlit or ``lit`` by the headlight (``AMBIENT + (1 - AMBIENT) |cos|`` of the angle between
    the triangle's normal and the ray), by the module docstring's ray cast."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(faces, np.uint32)))
    n = rig.image_size
    fx, fy, cx, cy = rig.intrinsics()
    poses = rig.poses()[list(views)]
    sub = (np.arange(rays) + 0.5) / rays
    cols = (np.arange(n)[:, None] + sub[None, :]).reshape(-1)       # n * rays screen x of the rays
    rows = cols.copy()
    X, Y = np.meshgrid(cols, rows)                                   # (n*rays, n*rays)
    out = np.zeros((len(poses), n, n, 4), np.uint8)
    cover = np.zeros((len(poses), n, n))
    for k, pose in enumerate(poses):
        rot, centre = pose[:3, :3], pose[:3, 3]
        xc, yc = (X - cx) / fx, -(Y - cy) / fy
        if rig.projection == "perspective":
            d = np.stack([xc, yc, -np.ones_like(xc)], -1) @ rot.T
            o = np.broadcast_to(centre, d.shape)
        else:
            o = centre + np.stack([xc, yc, np.zeros_like(xc)], -1) @ rot.T
            d = np.broadcast_to(-rot[:, 2], o.shape)
        r = np.concatenate([o, d], -1).reshape(-1, 6).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(r))
        tri = hit["primitive_ids"].numpy().astype(np.int64)
        ok = np.isfinite(hit["t_hit"].numpy())
        bw = hit["primitive_uvs"].numpy().astype(np.float64)
        colour = np.zeros((len(r), 3))
        t, b1, b2 = tri[ok], bw[ok, 0], bw[ok, 1]
        b0 = 1.0 - b1 - b2
        w = np.stack([b0, b1, b2], 1)
        ci = look.color_index[t] if len(look.color_index) else np.zeros((len(t), 3), np.int64)
        c = (w[:, :, None] * look.colors[ci]).sum(1)
        alpha = np.ones(len(t))
        if len(look.alphas):
            alpha = (w * look.alphas[ci]).sum(1)
        if len(look.face_texture):
            k_tex = look.face_texture[t]
            for kt in set(k_tex.tolist()) - {-1}:
                m = k_tex == kt
                uv = (w[m, :, None] * look.uvs[look.uv_index[t[m]]]).sum(1)
                s = _texture_lookup(look.textures[kt], uv[:, 0], uv[:, 1])
                c[m] *= s[:, :3]
                alpha[m] *= s[:, 3]
        if len(look.face_mode):
            cut = (look.face_mode[t] == 1) & (alpha < look.cutoff[t])
            keep = np.flatnonzero(ok)[cut]
            ok[keep] = False
            c, t = c[~cut], t[~cut]
        if lights is not None:
            keep = ~cut if len(look.face_mode) else np.ones(len(w), bool)
            c = _radiance(vertices, faces, look, t, w[keep], d.reshape(-1, 3)[ok], c, lights)
        elif lit:
            tv = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)[t]]
            nrm = np.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
            ray = d.reshape(-1, 3)[ok]
            cos = np.abs((nrm * ray).sum(1)) / (np.linalg.norm(nrm, axis=1) * np.linalg.norm(ray, axis=1))
            c = c * (AMBIENT + (1.0 - AMBIENT) * np.minimum(cos, 1.0))[:, None]
        colour[ok] = c
        ok2 = ok.reshape(n, rays, n, rays)
        cnt = ok2.sum(axis=(1, 3))
        summed = (colour.reshape(n, rays, n, rays, 3) * ok2[..., None]).sum(axis=(1, 3))
        mean = summed / np.maximum(cnt, 1)[..., None]
        cover[k] = cnt / rays ** 2
        out[k, ..., :3] = np.where(cnt[..., None] > 0, _encode(mean), 0)
        out[k, ..., 3] = np.floor(255.0 * cover[k] + 0.5).astype(np.uint8)
    return out, cover


def agreement(ours: np.ndarray, ref: np.ndarray, cover: np.ndarray) -> dict:
    """Interior pixels (the reference covers them and their 8 neighbours fully): ``mae`` (8-bit,
    R, G, B) and ``within8`` (share whose three differences are all <= 8); silhouette pixels
    (partly covered by the reference, or by ours): ``alpha_err``, mean |alpha / 255 - coverage|."""
    from scipy import ndimage

    full = cover >= 1.0
    inner = np.stack([ndimage.binary_erosion(m, structure=np.ones((3, 3)), border_value=0) for m in full])
    diff = np.abs(ours[..., :3].astype(np.int16) - ref[..., :3].astype(np.int16))[inner]
    a = ours[..., 3] / 255.0
    edge = ((cover > 0) & (cover < 1)) | ((a > 0) & (a < 1))
    return {"mae": float(diff.mean()) if diff.size else 0.0,
            "within8": float((diff.max(axis=1) <= 8).mean()) if diff.size else 1.0,
            "alpha_err": float(np.abs(a - cover)[edge].mean()) if edge.any() else 0.0,
            "interior": int(inner.sum()), "silhouette": int(edge.sum())}


# ---------------------------------------------------------------- procedural assets
def uv_sphere(segments: int = 96, rings: int = 48) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(vertices, faces, uvs)``: a unit-diameter sphere, u around (+Z up), v from pole to pole,
    a seam column of its own vertices so the UVs do not wrap inside a triangle."""
    th = np.linspace(0, np.pi, rings + 1)
    ph = np.linspace(0, 2 * np.pi, segments + 1)
    T, P = np.meshgrid(th, ph, indexing="ij")
    v = 0.5 * np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    uv = np.stack([P / (2 * np.pi), 1.0 - T / np.pi], -1).reshape(-1, 2)
    idx = np.arange((rings + 1) * (segments + 1)).reshape(rings + 1, segments + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    f = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    area = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    return v, f[area > 1e-12], uv.astype(np.float32)


def cylinder(segments: int = 128) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An open cylinder, diameter 1 and height 1 about +Z, u around it, v up."""
    ph = np.linspace(0, 2 * np.pi, segments + 1)
    ring = np.stack([0.5 * np.cos(ph), 0.5 * np.sin(ph)], -1)
    v = np.concatenate([np.column_stack([ring, np.full(len(ph), -0.5)]), np.column_stack([ring, np.full(len(ph), 0.5)])])
    uv = np.concatenate([np.column_stack([ph / (2 * np.pi), np.zeros(len(ph))]),
                         np.column_stack([ph / (2 * np.pi), np.ones(len(ph))])]).astype(np.float32)
    k = np.arange(segments)
    m = len(ph)
    f = np.concatenate([np.stack([k, k + 1, k + m], 1), np.stack([k + 1, k + 1 + m, k + m], 1)])
    return v, f, uv


def card(tilt_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A unit square in the XZ plane (normal -Y... +Y), turned ``tilt_deg`` about Z; u along X, v along Z."""
    v = np.array([[-0.5, 0, -0.5], [0.5, 0, -0.5], [0.5, 0, 0.5], [-0.5, 0, 0.5]])
    a = np.radians(tilt_deg)
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    return v @ rz.T, np.array([[0, 1, 2], [0, 2, 3]]), uv


def textured(faces, uvs, texture, mode: int = 0, cutoff: float = 0.5) -> Appearance:
    """One texture over every face (uv rows = vertex rows), white factor, the alpha mode ``mode``."""
    n = len(faces)
    return Appearance(colors=np.ones((1, 3), np.float32), color_index=np.zeros((n, 3), np.int32), uvs=uvs,
                      uv_index=np.asarray(faces, np.int32), face_texture=np.zeros(n, np.int32), textures=(texture,),
                      wraps=((0, 0),), face_mode=np.full(n, mode, np.int8), cutoff=np.full(n, cutoff, np.float32))


def one_texel_checker(size: int = 2048) -> np.ndarray:
    """Black and white texels alternating: the area average is linear 0.5, sRGB 188."""
    i = np.add.outer(np.arange(size), np.arange(size)) % 2
    return np.repeat((255 * i).astype(np.uint8)[..., None], 3, -1)


def stripes(width: int = 2048, height: int = 8, texels: int = 1) -> np.ndarray:
    """Red and blue vertical stripes ``texels`` wide."""
    red = (np.arange(width) // texels) % 2 == 0
    row = np.where(red[:, None], [255, 0, 0], [0, 0, 255]).astype(np.uint8)
    return np.ascontiguousarray(np.broadcast_to(row, (height, width, 3)))


def squares(size: int = 512, cell: int = 8) -> np.ndarray:
    """A checker of ``cell``-texel squares, orange and dark blue."""
    i = ((np.arange(size)[:, None] // cell + np.arange(size)[None, :] // cell) % 2).astype(bool)
    return np.where(i[..., None], [240, 140, 20], [20, 40, 120]).astype(np.uint8)


def disc_cutout(size: int = 256, radius: float = 0.3) -> np.ndarray:
    """A texture with alpha 0 inside the disc of ``radius`` (in UV units) about (0.5, 0.5), 255 outside."""
    c = (np.arange(size) + 0.5) / size
    inside = (c[None, :] - 0.5) ** 2 + (c[:, None] - 0.5) ** 2 < radius ** 2
    tex = np.zeros((size, size, 4), np.uint8)
    tex[..., :3] = [200, 60, 60]
    tex[..., 3] = np.where(inside, 0, 255)
    return tex


def assets() -> dict:
    """{name: (vertices, faces, Appearance)}: the suite's procedural textured assets."""
    sv, sf, suv = uv_sphere()
    cv, cf, cuv = cylinder()
    gv, gf, guv = card(tilt_deg=0.0)
    return {"one-texel checker sphere": (sv, sf, textured(sf, suv, one_texel_checker())),
            "fine stripes cylinder": (cv, cf, textured(cf, cuv, stripes())),
            "squares card": (gv, gf, textured(gf, guv, squares())),
            "cut-out card": (gv, gf, textured(gf, guv, disc_cutout(), mode=1))}


def smooth_sphere(look_kw: dict, texture=None):
    """The suite's UV sphere with its analytic vertex normals and the material ``look_kw``."""
    v, f, uv = uv_sphere()
    n = len(f)
    kw = dict(colors=np.array([[0.9, 0.6, 0.3]], np.float32), color_index=np.zeros((n, 3), np.int32),
              normals=(v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32),
              normal_index=f.astype(np.int32))
    if texture is not None:
        kw.update(colors=np.ones((1, 3), np.float32), uvs=uv, uv_index=f.astype(np.int32),
                  face_texture=np.zeros(n, np.int32), textures=(texture,), wraps=((0, 0),))
    kw.update({k: (np.full(n, x, np.float32) if np.ndim(x) == 0 else np.tile(np.asarray(x, np.float32), (n, 1)))
               for k, x in look_kw.items()})
    return v, f, Appearance(**kw)


def faceted(path):
    """An uncoloured, flat-faceted real mesh (a ModelNet10 OFF ``path``): no normals, no material."""
    from pipeline.geometry.meshio import load_mesh
    from pipeline.geometry.normalize import normalize

    v, f = load_mesh(path)
    return normalize(v, f)[0], f, Appearance.plain()


def tilt_normal_map(width: int = 256, height: int = 8, waves: int = 3, tilt: float = 0.6) -> np.ndarray:
    """A tangent-space normal map whose normals tilt along u only: ``(sin a, 0, cos a)``,
    ``a = tilt sin(2 pi waves u)``, as 8-bit ``(n + 1) / 2``."""
    u = (np.arange(width) + 0.5) / width
    a = tilt * np.sin(2 * np.pi * waves * u)
    n = np.stack([np.sin(a), np.zeros_like(a), np.cos(a)], -1)
    row = np.floor((n + 1) * 127.5 + 0.5).astype(np.uint8)
    return np.ascontiguousarray(np.broadcast_to(row, (height, width, 3)))


def metal_roughness_map(size: int = 256, cell: int = 32) -> np.ndarray:
    """G (roughness) rising along u from 0.2 to 1, B (metallic) a checker of ``cell`` texels."""
    u = (np.arange(size) + 0.5) / size
    g = np.broadcast_to((0.2 + 0.8 * u)[None, :], (size, size))
    b = ((np.arange(size)[:, None] // cell + np.arange(size)[None, :] // cell) % 2).astype(float)
    return np.floor(np.stack([np.zeros_like(g), g, b], -1) * 255 + 0.5).astype(np.uint8)


def mapped(faces, uvs, base, maps: dict, **material) -> Appearance:
    """One base texture (or none: ``base`` a colour) and the material ``maps``
    ({"metallicRoughness" | "normal" | "emissive": texture}) over every face."""
    n = len(faces)
    textures, cols = [], [-1, -1, -1]
    kw = dict(colors=np.ones((1, 3), np.float32), color_index=np.zeros((n, 3), np.int32), uvs=uvs,
              uv_index=np.asarray(faces, np.int32), face_texture=np.full(n, -1, np.int32))
    if isinstance(base, np.ndarray) and base.ndim == 3:
        textures.append(base)
        kw["face_texture"] = np.zeros(n, np.int32)
    else:
        kw["colors"] = np.asarray([base], np.float32)
    linear = []
    for j, key in enumerate(("metallicRoughness", "normal", "emissive")):
        if key in maps:
            cols[j] = len(textures)
            if key != "emissive":
                linear.append(len(textures))
            textures.append(maps[key])
    kw.update(textures=tuple(textures), wraps=((0, 0),) * len(textures), linear=tuple(linear),
              maps=np.tile(np.asarray(cols, np.int32), (n, 1)))
    kw.update({k: (np.full(n, x, np.float32) if np.ndim(x) == 0 else np.tile(np.asarray(x, np.float32), (n, 1)))
               for k, x in material.items()})
    return Appearance(**kw)


def lit_assets(off_path) -> dict:
    """{name: (vertices, faces, Appearance)}: the suite's lit assets (a ModelNet OFF ``off_path`` the faceted one)."""
    return {"smooth metallic sphere": smooth_sphere({"metallic": 1.0, "roughness": 0.3}),
            "sharp metallic sphere": smooth_sphere({"metallic": 1.0, "roughness": 0.05}),
            "textured dielectric sphere": smooth_sphere({"metallic": 0.0, "roughness": 0.5}, texture=squares(256, 16)),
            "emissive rough sphere": smooth_sphere({"metallic": 0.2, "roughness": 0.9, "emissive": (0.1, 0.0, 0.05)}),
            "faceted ModelNet mesh": faceted(off_path),
            "normal-mapped card": normal_mapped_card(),
            "normal-mapped card, the file's tangents": normal_mapped_card(file_tangents=True),
            "metal-roughness textured sphere": metal_roughness_sphere()}


def normal_mapped_card(file_tangents: bool = False):
    """The suite's card, tilted to face the key light, its normals tilting along u by a normal
    map; ``file_tangents``: with vertex tangents given (as a glTF's ``TANGENT``) along the
    card's ``-dP/dv`` with w = -1, a frame turned a quarter from the one its UVs give, so that
    the normals tilt along v."""
    v, f, uv = card(tilt_deg=35.0)
    v = v @ np.array([[1, 0, 0], [0, np.cos(0.5), -np.sin(0.5)], [0, np.sin(0.5), np.cos(0.5)]]).T
    look = mapped(f, uv, (0.7, 0.7, 0.7), {"normal": tilt_normal_map()}, metallic=0.0, roughness=0.35)
    if file_tangents:
        e1, e2 = v[f[0, 1]] - v[f[0, 0]], v[f[0, 2]] - v[f[0, 0]]
        d1, d2 = uv[f[0, 1]] - uv[f[0, 0]], uv[f[0, 2]] - uv[f[0, 0]]
        dp_dv = np.linalg.solve(np.array([d1, d2]), np.array([e1, e2]))[1]
        along = -dp_dv / np.linalg.norm(dp_dv)
        look.tangents = np.tile(np.append(along, -1.0), (len(v), 1)).astype(np.float32)
        look.tangent_index = np.asarray(f, np.int32)
    return v, f, look


def metal_roughness_sphere():
    """The smooth sphere with a metallic-roughness texture (a metal checker, roughness along u) and
    an emissive texture (the squares) at emissive factor 0.2."""
    v, f, uv = uv_sphere()
    look = mapped(f, uv, (0.9, 0.7, 0.4), {"metallicRoughness": metal_roughness_map(),
                                            "emissive": squares(128, 16)}, metallic=1.0, roughness=1.0,
                  emissive=(0.2, 0.2, 0.2))
    look.normals = (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)
    look.normal_index = f.astype(np.int32)
    return v, f, look
