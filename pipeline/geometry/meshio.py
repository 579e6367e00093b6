"""Reading meshes: ModelNet OFF (glued headers and all) and anything trimesh reads.

A mesh here is a pair ``(vertices, faces)``: float64 (V, 3) and int64 (F, 3)
triangles. Polygons with more than three corners are fan-triangulated.
Every failure is a :class:`~pipeline.core.errors.MeshError` naming file and reason.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from ..core.errors import MeshError
from ..core.fileio import atomic_write_bytes
from ..core.jit import lazy_njit

# The largest OFF file we accept; ModelNet's biggest is ~40 MB.
MAX_FILE_BYTES = 512 * 1024 * 1024
_HEADER = re.compile(rb"^\s*(?:ST)?C?N?4?n?OFF")


def read_bytes(path: Path) -> bytes:
    """A mesh file's bytes; a :class:`MeshError` naming the file when it is too big or unreadable."""
    try:
        size = os.stat(path).st_size
        if size > MAX_FILE_BYTES:
            raise MeshError(path, f"file is {size} bytes, over the {MAX_FILE_BYTES}-byte limit")
        with open(path, "rb") as f:
            return f.read()
    except MeshError:
        raise
    except OSError as e:
        raise MeshError(path, f"cannot read file: {e.strerror or e}") from None


def parse_off(data: bytes, path: str | Path | None = None, colours: bool = False):
    """Parse OFF text into ``(vertices (V,3) float64, faces (F,3) int64)``.

    Accepts ModelNet's glued header (``OFF3514 3546 0``), comments, blank lines,
    scientific notation, trailing spaces, per-vertex/per-face colours and polygons
    (fan-triangulated). Header counts are checked against the file before anything is
    allocated. With ``colours`` also the colours, each (N, 3) uint8 or None: the vertices'
    (the three numbers after x y z) and the triangles' (those after a face's indices, on
    each triangle of its fan); integers are 0..255, numbers with a point 0..1.
    """
    if b"\0" in data[:4096]:
        raise MeshError(path, "binary data, not an OFF text file")
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as e:
        raise MeshError(path, f"not an ASCII OFF file (byte {e.start} is 0x{data[e.start]:02x})") from None
    if not _HEADER.match(data):
        raise MeshError(path, "missing OFF header")
    if "#" in text:
        text = re.sub(r"#[^\n]*", "", text)
    fast = _parse_plain_off(text)
    if fast is not None:
        return (*fast, None, None) if colours else fast
    lines = [ln for ln in (s.strip() for s in text.splitlines()) if ln]
    head = lines[0]
    rest_of_head = head[head.index("OFF") + 3:].split()
    body = lines[1:]
    if rest_of_head:
        counts_tok = rest_of_head
    else:
        if not body:
            raise MeshError(path, "missing vertex/face counts after the OFF header")
        counts_tok, body = body[0].split(), body[1:]
    try:
        nv, nf = int(counts_tok[0]), int(counts_tok[1])
    except (ValueError, IndexError, OverflowError):
        raise MeshError(path, f"bad counts line {' '.join(counts_tok)[:60]!r}") from None
    if nv < 0 or nf < 0:
        raise MeshError(path, f"negative counts ({nv} vertices, {nf} faces)")
    if nv == 0 or nf == 0:
        raise MeshError(path, f"empty mesh ({nv} vertices, {nf} faces)")
    if nv + nf > len(body):
        raise MeshError(path, f"truncated: header promises {nv} vertices and {nf} faces "
                              f"but the file has only {len(body)} data lines")
    try:
        vtok = " ".join(body[:nv]).split()
        if len(vtok) == 3 * nv:
            vertices = np.array(vtok, dtype=np.float64).reshape(nv, 3)
        else:  # colours or other per-vertex extras: take the first three numbers per line
            vertices = np.array([ln.split()[:3] for ln in body[:nv]], dtype=np.float64)
            if vertices.shape != (nv, 3):
                raise ValueError
    except (ValueError, OverflowError):
        raise MeshError(path, "vertex lines must hold three numbers each") from None
    faces = _parse_faces(body[nv:nv + nf], path)
    if not colours:
        return vertices, faces
    return vertices, faces, _off_vertex_colours(body[:nv]), _off_face_colours(body[nv:nv + nf])


def _colour8(tokens: list[str]) -> tuple[int, int, int] | None:
    """An OFF colour's first three numbers as 8-bit values (None: not a colour)."""
    try:
        if any("." in t or "e" in t.lower() for t in tokens[:3]):
            return tuple(int(min(max(float(t), 0.0), 1.0) * 255 + 0.5) for t in tokens[:3])
        return tuple(min(max(int(t), 0), 255) for t in tokens[:3])
    except ValueError:
        return None


def _off_vertex_colours(lines: list[str]) -> np.ndarray | None:
    """(V, 3) uint8 when every vertex line holds a colour after x y z, else None."""
    cols = [_colour8(ln.split()[3:]) if len(ln.split()) >= 6 else None for ln in lines]
    return None if any(c is None for c in cols) else np.array(cols, np.uint8)


def _off_face_colours(lines: list[str]) -> np.ndarray | None:
    """(triangles, 3) uint8, each polygon's colour on each triangle of its fan, when every face
    line holds one after its indices, else None."""
    cols = []
    for ln in lines:
        tok = ln.split()
        n = int(tok[0])
        c = _colour8(tok[n + 1:]) if len(tok) >= n + 4 else None
        if c is None:
            return None
        cols.extend([c] * (n - 2))
    return np.array(cols, np.uint8).reshape(-1, 3)


_PLAIN_HEAD = re.compile(r"\s*OFF[ \t]*(?:\r?\n\s*)?(\d+)[ \t]+(\d+)(?:[ \t]+\d+)?[ \t]*\r?\n")


def _parse_plain_off(text: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The fast path of :func:`parse_off`: a plain ``OFF`` file of exactly ``nv`` vertex
    triples and ``nf`` triangles, read in one pass of numpy's C number parser (no Python
    object per line; a 1.3M-triangle file in about half a second). Anything else (glued or
    coloured headers, polygons, colours, extra tokens, bad numbers) returns None, and the
    general line-by-line parser decides, with its error messages."""
    m = _PLAIN_HEAD.match(text)
    if not m:
        return None
    nv, nf = int(m.group(1)), int(m.group(2))
    if nv == 0 or nf == 0 or 3 * nv + 4 * nf > len(text) - m.end():   # cannot hold them: let the parser say
        return None
    nums = plain_numbers(text[m.end():].encode("ascii"), 3 * nv + 4 * nf)
    if nums is None:
        try:
            nums = np.fromstring(text[m.end():], sep=" ")  # whitespace-separated; newlines are whitespace
        except ValueError:   # a token that is not a number
            return None
    if len(nums) != 3 * nv + 4 * nf:
        return None
    f = nums[3 * nv:].reshape(nf, 4)
    if not np.all(f[:, 0] == 3) or not np.all((f[:, 1:] == np.floor(f[:, 1:])) & (np.abs(f[:, 1:]) < 2 ** 53)):
        return None
    return nums[:3 * nv].reshape(nv, 3), f[:, 1:].astype(np.int64)


_POW10 = np.array([10.0 ** k for k in range(16)])   # exact doubles


def plain_numbers(body: bytes, expect: int) -> np.ndarray | None:
    """The ``expect`` whitespace-separated numbers of ``body`` when each is a plain decimal
    (an optional minus, at most 15 digits, at most one point, no exponent), in one compiled
    pass; None for anything else (more or fewer numbers, an exponent, a stray character).
    Each value is its digits as an integer divided by a power of ten, both exact doubles, so
    the one rounding of the division gives the correctly rounded value, as ``strtod`` does."""
    out = np.empty(expect, np.float64)
    n = _numbers_kernel()(np.frombuffer(body, np.uint8), out, _POW10)
    return out if n == expect else None


def _numbers_loop(buf, out, pow10):  # pragma: no cover - runs compiled
    """Parse ``buf`` (ASCII bytes) into ``out``; the count, or -1 at anything not plain."""
    n, i, size = 0, 0, buf.shape[0]
    while i < size:
        c = buf[i]
        if c == 32 or c == 10 or c == 13 or c == 9:
            i += 1
            continue
        neg = c == 45
        if neg:
            i += 1
        mant, digits, frac, dot = 0, 0, 0, False
        while i < size:
            c = buf[i]
            if 48 <= c <= 57:
                digits += 1
                if digits > 15:
                    return -1
                mant = mant * 10 + (c - 48)
                if dot:
                    frac += 1
            elif c == 46 and not dot:
                dot = True
            elif c == 32 or c == 10 or c == 13 or c == 9:
                break
            else:
                return -1
            i += 1
        if digits == 0 or n >= out.shape[0]:
            return -1
        value = mant / pow10[frac]
        out[n] = -value if neg else value
        n += 1
    return n


_numbers_kernel = lazy_njit(_numbers_loop)


def used_vertices(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(V,) bool: the vertices that some face uses (a mask; faster than ``np.unique``)."""
    used = np.zeros(n_vertices, bool)
    used[np.asarray(faces).ravel()] = True
    return used


def _parse_faces(lines: list[str], path) -> np.ndarray:
    ftok = " ".join(lines).split()
    try:
        if len(ftok) == 4 * len(lines):
            arr = np.array(ftok, dtype=np.int64).reshape(-1, 4)
            if np.all(arr[:, 0] == 3):
                return arr[:, 1:].copy()
        tris = []
        for ln in lines:
            tok = ln.split()
            n = int(tok[0])
            if n < 3 or len(tok) < n + 1:
                raise MeshError(path, f"bad face line {ln[:60]!r}")
            idx = [int(t) for t in tok[1:n + 1]]
            tris.extend((idx[0], idx[i], idx[i + 1]) for i in range(1, n - 1))
        return np.array(tris, dtype=np.int64).reshape(-1, 3)
    except (ValueError, OverflowError):
        raise MeshError(path, "face lines must hold integer vertex indices (in range)") from None


def validate(vertices: np.ndarray, faces: np.ndarray, path=None) -> tuple[np.ndarray, np.ndarray]:
    """Check a mesh and return it as float64/int64 arrays; raise MeshError if unusable.

    Rejects: no faces, non-finite coordinates, face indices out of range, and
    meshes whose surface area is zero (every triangle degenerate, or a point).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise MeshError(path, f"no vertices (vertex array shape {v.shape})")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise MeshError(path, f"no triangles (face array shape {f.shape})")
    f = f.astype(np.int64, copy=False)
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(path, f"face index out of range (indices {f.min()}..{f.max()}, {len(v)} vertices)")
    used = v[used_vertices(f, len(v))]
    if not np.all(np.isfinite(used)):
        raise MeshError(path, "non-finite vertex coordinates (NaN or inf)")
    extent = used.max(0) - used.min(0)
    if extent.max() <= 0:
        raise MeshError(path, "zero extent: every vertex the faces use is the same point")
    # some triangle with area; in chunks, so a huge mesh needs neither time nor memory for it
    for start in range(0, len(f), 65536):
        tri = v[f[start:start + 65536]]
        area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        if np.any(area2 > 1e-12 * extent.max() ** 2):
            return v, f
    raise MeshError(path, "zero surface area: every triangle is degenerate")


UP_AXES = ("z", "y")   # the up axis of a mesh file: z (ModelNet, the project's frame) or y (ShapeNet's OBJ)
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])   # (x, y, z) -> (x, -z, y), Blender's


def load_mesh(path: str | Path, data: bytes | None = None, appearance: bool = False, up: str = "z",
              strict: bool = False):
    """Load and validate a mesh file: ``(vertices (V,3) float64, faces (F,3) int64)``.

    ``.off`` goes through :func:`parse_off`, ``.ctm`` through :func:`read_ctm`; other formats (OBJ, PLY, STL, GLB...)
    through trimesh, with scenes concatenated into one mesh, each part placed by its
    node's transform. With ``data`` the file's bytes are given (``path`` then only names it
    and gives its format; textures are read from its folder). With ``appearance`` also the
    mesh's colour, an :class:`~pipeline.geometry.color.Appearance`
    (:mod:`pipeline.geometry.materials`): the surfaces whose material file (MTL, texture) is
    missing or cannot be decoded get the default material, the file named in the Appearance's
    ``fallbacks``; with ``strict`` such a file is a :class:`MeshError` naming the mesh and the
    file. ``up``: the file's up axis (``z`` or ``y``,
    :data:`UP_AXES`), turned into the project's +Z up; glTF/GLB is +Y up by its specification
    and always turned, whatever ``up`` says.
    """
    from .color import Appearance

    path = Path(path)
    data = read_bytes(path) if data is None else data
    if path.suffix.lower() in COMPRESSED and not path.name.lower().endswith(TAR_ARCHIVES):
        inner, data = path.with_suffix(""), decompress(data, path)     # rock.obj.bz2 -> rock.obj, textures beside it
        try:
            return load_mesh(inner, data, appearance, up, strict)
        except MeshError as e:
            raise MeshError(path, f"{inner.name} in the archive: {e.reason}") from None
    turn = source_turn(path, up)
    if path.suffix.lower() == ".off":
        if not appearance:
            v, f = parse_off(data, path)
            return validate(v if turn is None else v @ turn.T, f, path)
        v, f, vc, fc = parse_off(data, path, colours=True)
        look = _off_appearance(f, vc, fc)
    elif path.suffix.lower() == ".ctm":
        v, f = read_ctm(data, path)
        look = None
    else:
        v, f, look = _load_trimesh(data, path, appearance, strict)
    v, f = validate(v if turn is None else v @ turn.T, f, path)
    if look is not None and turn is not None and len(look.normals):
        look.normals = np.ascontiguousarray(look.normals @ turn.T.astype(np.float32))
    if look is not None and turn is not None and len(look.tangents):
        from .materials import turn_tangents

        look.tangents = turn_tangents(look.tangents, turn)
    return (v, f, look or Appearance.plain()) if appearance else (v, f)


COMPRESSED = (".gz", ".bz2", ".xz")          # one file, compressed: read as the file inside
TAR_ARCHIVES = (".tar.gz", ".tar.bz2", ".tar.xz", ".tgz")


def decompress(data: bytes, path: Path) -> bytes:
    """The bytes inside a ``.gz``, ``.bz2`` or ``.xz`` file, at most :data:`MAX_FILE_BYTES`;
    a :class:`MeshError` naming the archive when it cannot be decompressed."""
    import bz2
    import gzip
    import io
    import lzma

    kind = path.suffix.lower()
    opener = {".gz": lambda f: gzip.GzipFile(fileobj=f), ".bz2": bz2.BZ2File, ".xz": lzma.LZMAFile}[kind]
    try:
        with opener(io.BytesIO(data)) as f:
            out = f.read(MAX_FILE_BYTES + 1)
    except (OSError, EOFError, lzma.LZMAError) as e:
        raise MeshError(path, f"cannot decompress the {kind} archive: {e}") from None
    if len(out) > MAX_FILE_BYTES:
        raise MeshError(path, f"the {kind} archive holds over {MAX_FILE_BYTES} bytes, the limit")
    return out


def read_ctm(data: bytes, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (V, 3) float64, faces (F, 3) int64)`` of an OpenCTM file (python-openctm, the
    format's C library; geometry only: its UV maps and custom attributes are not read); a
    :class:`MeshError` naming the file when it is not one or cannot be decoded."""
    import tempfile

    if data[:4] != b"OCTM":
        raise MeshError(path, "not an OpenCTM file (no OCTM header)")
    why = ctm_layout_problem(data)
    if why:   # the library does not check its reads: a short file would decode stale memory
        raise MeshError(path, f"not a whole OpenCTM file: {why}")
    import openctm

    with tempfile.TemporaryDirectory() as tmp:      # the library reads from a file name only
        f = Path(tmp) / "mesh.ctm"
        f.write_bytes(data)
        try:
            mesh = openctm.import_mesh(str(f))
        except Exception as e:
            raise MeshError(path, f"cannot decode the OpenCTM file: {e}") from None
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)


def ctm_layout_problem(data: bytes) -> str:
    """Why the OpenCTM file ``data`` (format version 5: RAW, MG1 or MG2) is not whole, or "":
    its chunks walked by their tags and sizes, each checked to lie inside the file."""
    import struct

    pos = 0

    def take(n: int) -> bytes:
        nonlocal pos
        if pos + n > len(data):
            raise ValueError(f"it ends at byte {len(data)}, inside a chunk that needs {pos + n}")
        pos += n
        return data[pos - n:pos]

    def ints(n: int = 1):
        return struct.unpack(f"<{n}i", take(4 * n))

    def tag(want: bytes) -> None:
        got = take(4)
        if got != want:
            raise ValueError(f"{want.decode()} expected at byte {pos - 4}, found {got!r}")

    def text() -> None:
        take(max(ints()[0], 0))

    def packed() -> None:
        size = ints()[0]
        if size < 0:
            raise ValueError(f"a negative packed size at byte {pos - 4}")
        take(5 + size)            # LZMA properties, then the packed bytes

    try:
        take(4)
        version, = ints()
        method = take(4)
        nv, nt, nuv, nattr, flags = ints(5)
        text()
        if version != 5 or method not in (b"RAW\0", b"MG1\0", b"MG2\0") or min(nv, nt, nuv, nattr) < 0:
            return f"version {version}, method {method!r}: not one this reader knows"
        normals = flags & 1
        if method == b"RAW\0":
            for name, size in (("INDX", 12 * nt), ("VERT", 12 * nv), *((("NORM", 12 * nv),) if normals else ())):
                tag(name.encode())
                take(size)
            for _ in range(nuv):
                tag(b"TEXC"), text(), text(), take(8 * nv)
            for _ in range(nattr):
                tag(b"ATTR"), text(), take(16 * nv)
        else:
            mg2 = method == b"MG2\0"
            if mg2:
                tag(b"MG2H"), take(44)
            for name in ((b"VERT", b"GIDX", b"INDX") if mg2 else (b"INDX", b"VERT")) + ((b"NORM",) if normals else ()):
                tag(name)
                packed()
            for _ in range(nuv):
                tag(b"TEXC"), text(), text(), take(4 * mg2), packed()
            for _ in range(nattr):
                tag(b"ATTR"), text(), take(4 * mg2), packed()
    except (ValueError, struct.error) as e:
        return str(e)
    return ""


def source_turn(path: str | Path, up: str = "z") -> np.ndarray | None:
    """The (3, 3) rotation :func:`load_mesh` applies to the file's own coordinates to make them
    +Z up (``turned = R @ point``), or None for none: :data:`Y_UP_TO_Z_UP` for glTF/GLB (+Y
    up by its specification, whatever ``up`` says) and for ``up="y"``."""
    if up not in UP_AXES:
        raise ValueError(f"unknown up axis {up!r}; choose from {', '.join(UP_AXES)}")
    return Y_UP_TO_Z_UP if up == "y" or Path(path).suffix.lower() in (".glb", ".gltf") else None


def _off_appearance(faces: np.ndarray, vertex_colours, face_colours):
    """The Appearance of an OFF file's colours (vertex colours first), or None."""
    from .color import SRGB8_TO_LINEAR, Appearance

    if vertex_colours is not None:
        return Appearance(colors=SRGB8_TO_LINEAR[vertex_colours], color_index=faces.astype(np.int32))
    if face_colours is not None:
        rows = np.repeat(np.arange(len(faces), dtype=np.int32)[:, None], 3, axis=1)
        return Appearance(colors=SRGB8_TO_LINEAR[face_colours], color_index=rows)
    return None


# glTF extensions that a file may list in ``extensionsRequired`` and that are honoured: Draco
# geometry (DracoPy decodes it) and unlit materials (the base colour is what is rendered)
GLTF_EXTENSIONS = ("KHR_draco_mesh_compression", "KHR_materials_unlit")


def _load_trimesh(data: bytes, path: Path, appearance: bool = False, strict: bool = False):
    """``(vertices, faces, Appearance or None)`` of a file trimesh reads, as one mesh; the
    Appearance's ``fallbacks`` name the material files that could not be used
    (:mod:`pipeline.geometry.materials`; with ``strict`` the first is a :class:`MeshError`)."""
    import io

    import trimesh

    from . import materials

    fmt = _trimesh_format(path)
    if not data.strip():
        raise MeshError(path, "empty file")
    resolver = trimesh.resolvers.FilePathResolver(path.parent) if path.parent.is_dir() else None
    header = materials.gltf_header(data, path) if fmt in ("glb", "gltf") else {}
    unhonoured = sorted(set(header.get("extensionsRequired", None) or ()) - set(GLTF_EXTENSIONS))
    if unhonoured:
        raise MeshError(path, f"the file requires the glTF extension{'s' * (len(unhonoured) > 1)} "
                              f"{', '.join(unhonoured)}, which this reader does not support "
                              f"(supported: {', '.join(GLTF_EXTENSIONS)})")
    no_kd, usable, unusable, unread = frozenset(), None, [], ()
    if appearance and fmt in ("glb", "gltf"):
        unusable, defaulted = materials.check_gltf_images(header, data, path, resolver)
        unread = materials.gltf_unread(header)
        if defaulted and not strict:
            data = materials.without_materials(data, header, defaulted)
        data = materials.with_tangent_alias(data, materials.gltf_header(data, path) if defaulted and not strict
                                            else header)
    elif appearance and fmt == "obj":
        no_kd, unusable, usable, unread = materials.check_mtl_textures(data, path, resolver)
    if strict and unusable:
        raise MeshError(path, f"{unusable[0]} (strict: a material file that cannot be used rejects the object)")
    try:
        scene = trimesh.load(io.BytesIO(data), file_type=fmt, force="scene", process=False, resolver=resolver)
    except Exception as e:  # trimesh raises many kinds; all mean "unreadable"
        raise MeshError(path, f"trimesh cannot read it: {type(e).__name__}: {e}") from None
    v, f, look = materials.scene_mesh(scene, path, linear_vertex_colors=fmt in ("glb", "gltf"),
                                      wrap=materials.gltf_wrap(header), colours=appearance, no_kd=no_kd,
                                      usable=usable, extras=materials.gltf_material_extras(header))
    if look is not None:
        look.fallbacks = tuple(str(u) for u in unusable)
        look.unread = unread
    return v, f, look


# formats trimesh has a name for but no reader of in this install
NOT_READ = {"step": "STEP (.step, a CAD boundary representation): not a mesh",
            "stp": "STEP (.stp, a CAD boundary representation): not a mesh",
            "iges": "IGES (a CAD boundary representation): not a mesh",
            "igs": "IGES (a CAD boundary representation): not a mesh",
            "binvox": "binvox (a voxel grid): not a mesh",
            "msh": "Gmsh .msh (a volume mesh): not read"}


def _trimesh_format(path: Path) -> str:
    """trimesh's file type of ``path`` (``tar.gz`` for ``x.tar.gz``), or a :class:`MeshError`
    naming the format when it is not one this install reads (:func:`mesh_formats`)."""
    import trimesh

    name = path.name.lower()
    fmt = path.suffix.lower().lstrip(".")
    for double in ("tar.gz", "tar.bz2", "tar.xz"):
        if name.endswith("." + double):
            fmt = double
    fmt = "tar.gz" if fmt == "tgz" else fmt
    if fmt in ("zip", "tar", "tar.gz", "tar.bz2", "tar.xz") or fmt in trimesh.available_formats():
        return fmt
    if fmt in NOT_READ:
        raise MeshError(path, f"unsupported format: {NOT_READ[fmt]}")
    raise MeshError(path, f"unsupported format: .{fmt} is not a mesh format this reader knows "
                          f"(see docs/conventions.md)")


def write_off(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write a triangle mesh as OFF text (atomically: temp file then rename)."""
    path = Path(path)
    lines = ["OFF", f"{len(vertices)} {len(faces)} 0"]
    lines += [f"{x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())
