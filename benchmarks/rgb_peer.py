"""The antialiased rgb beside its peer on the same CPU: pyrender's offscreen renderer on the
software OpenGL of the machine (Mesa's llvmpipe through EGL, no GPU), the same objects, the
same stored views (the rig's intrinsics and poses), RGBA.

    python benchmarks/rgb_peer.py                          # both sets below
    python benchmarks/rgb_peer.py --set textured --extra path/to/wood.obj
    python benchmarks/rgb_peer.py --set uncoloured --copies 3 --rounds 2

Two sets of meshes: **textured**, the Khronos glTF samples and trimesh's textured OBJs in
``--corpus`` (Duck, BoxTextured, CesiumMilkTruck, fuze, capsule) with the suite's procedural
assets (scripts/textured_assets.py: a one-texel checker sphere, fine stripes on a cylinder,
a card of squares) and any ``--extra`` mesh; **uncoloured**, the first test mesh of each
ModelNet10 class in ``--modelnet`` (grey under the headlight). Each mesh ``--copies`` times.

Per set it prints:

* the project end to end, ``more-data render --split test --jobs JOBS`` (start-up, scan,
  every stage and the shards included), with the default channels and with ``--channel rgb``
  (antialiased, the default): wall time, views/s, and the ``rgb``'s own cost per view, the
  difference of the two over the views rendered;
* pyrender on llvmpipe (one process; the OpenGL renderer string it got is printed): each
  object loaded (the project's reader and normalization, so that both see the same
  geometry), uploaded as pyrender primitives with its textures (mipmapped, as pyrender
  samples them) and rendered unlit (``RenderFlags.FLAT | RGBA``) into RGBA arrays for every
  view, 4× multisampled (pyrender's framebuffer): ms per object and views/s;
* with ``--agreement-views`` (default 0,25,40; empty: none), both against the suite's
  supersampled reference (tests/raycast_reference.py, 16 × 16 rays per pixel, textures
  looked up in linear light by the reference's own code; the uncoloured set lit by the
  reference's headlight, so only the project is compared there): interior mean |diff|
  (8-bit), share within 8/255, silhouette mean |alpha − coverage|.

Best of ``--rounds`` for each timing. Nothing else should run meanwhile.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TEXTURED = ("Duck.glb", "BoxTextured.glb", "CesiumMilkTruck.glb", "fuze.obj", "capsule.obj")


def textured_set(corpus: Path, extra: list[Path], scratch: Path) -> list[Path]:
    """The textured meshes: ``TEXTURED`` from ``corpus``, the suite's procedural assets written
    into ``scratch``, then ``extra``."""
    subprocess.run([sys.executable, str(ROOT / "scripts" / "textured_assets.py"), str(scratch)], check=True,
                   stdout=subprocess.DEVNULL)
    made = sorted(scratch.glob("*/train/*.obj"))
    return [corpus / name for name in TEXTURED] + made + list(extra)


def uncoloured_set(modelnet: Path) -> list[Path]:
    """The first test mesh of each ModelNet10 class (sorted by name)."""
    return [sorted((d / "test").glob("*.off"))[0] for d in sorted(modelnet.iterdir()) if (d / "test").is_dir()]


def make_tree(meshes: list[Path], root: Path, copies: int) -> list[Path]:
    """A dataset root ``root/<mesh>-<copy>/test/`` of copies of each mesh and the files it reads
    (``copies`` of each; copies, not links: a file that resolves outside the mesh's folder is
    never read): returns the copied meshes in build order."""
    from pipeline.geometry.materials import referenced_files

    out = []
    for i, mesh in enumerate(meshes):
        side = referenced_files(mesh.read_bytes(), mesh)
        for c in range(copies):
            folder = root / f"m{i:02d}{mesh.stem.replace(' ', '_').lower()}-{c}" / "test"
            folder.mkdir(parents=True)
            for name in side:
                (folder / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(mesh.parent / name, folder / name)
            copy = folder / f"{mesh.stem}-{c}{mesh.suffix}"      # object ids are file names: one each
            shutil.copyfile(mesh, copy)
            out.append(copy)
    return out


def project_run(root: Path, out: Path, jobs: int, rgb: bool) -> float:
    """Wall seconds of ``more-data render`` over ``root`` (a fresh output folder each time)."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, "-c", "from pipeline.cli import app; app()", "render", "--split", "test",
           "--root", str(root), "--out", str(out),
           "--jobs", str(jobs), "--quiet"] + (["--channel", "rgb"] if rgb else [])
    t = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def _check_built(root: Path, jobs: int, expected: int, out: Path) -> None:
    """Every object of the tree renders with ``rgb`` (none rejected), else an error naming them."""
    project_run(root, out, jobs, rgb=True)
    manifest = json.loads((out / "test" / "manifest.json").read_text())
    if manifest["rejects"] or manifest["counts"]["objects"] != expected:
        raise SystemExit(f"the build rendered {manifest['counts']['objects']} of {expected}: {manifest['rejects']}")
    shutil.rmtree(out)


def peer_run(meshes: list[Path], image_size: int, keep: dict | None = None) -> tuple[float, str]:
    """``(seconds, renderer)``: pyrender in a process of its own (EGL must be chosen before
    OpenGL loads) over ``meshes``; ``keep``: {mesh index: [view, ...]} whose RGBA it saves."""
    with tempfile.TemporaryDirectory() as tmp:
        job = Path(tmp) / "job.json"
        job.write_text(json.dumps({"meshes": [str(m) for m in meshes], "size": image_size,
                                   "keep": {str(k): v for k, v in (keep or {}).items()}, "out": tmp}))
        env = dict(os.environ, PYOPENGL_PLATFORM="egl")
        subprocess.run([sys.executable, __file__, "--peer-worker", str(job)], check=True, env=env, cwd=ROOT)
        res = json.loads((Path(tmp) / "result.json").read_text())
        if keep:
            for k in keep:
                keep[k] = np.load(Path(tmp) / f"keep{k}.npy")
    return res["seconds"], res["renderer"]


def _peer_worker(job_file: Path) -> None:
    """pyrender over the job's meshes, timed from the first load to the last view read back."""
    import pyrender
    from OpenGL import GL

    from pipeline.geometry.meshio import load_mesh
    from pipeline.geometry.normalize import normalize
    from pipeline.geometry.rig import Rig

    job = json.loads(job_file.read_text())
    rig = Rig(image_size=job["size"])
    poses = rig.poses()
    fx, fy, cx, cy = rig.intrinsics()
    r = pyrender.OffscreenRenderer(rig.image_size, rig.image_size)
    camera = pyrender.IntrinsicsCamera(fx, fy, cx, cy, znear=0.01, zfar=100.0)
    flags = pyrender.RenderFlags.FLAT | pyrender.RenderFlags.RGBA
    renderer = GL.glGetString(GL.GL_RENDERER).decode()
    t = time.perf_counter()
    for i, path in enumerate(job["meshes"]):
        v, f, look = load_mesh(path, appearance=True)
        v = normalize(v, f)[0]
        scene = pyrender.Scene(bg_color=(0, 0, 0, 0), ambient_light=(1.0, 1.0, 1.0))
        for prim in _primitives(v, f, look):
            scene.add(pyrender.Mesh([prim]))
        node = scene.add(camera, pose=poses[0])
        views = []
        for k, pose in enumerate(poses):
            scene.set_pose(node, pose)
            rgba, _ = r.render(scene, flags=flags)
            if str(i) in job["keep"] and k in job["keep"][str(i)]:
                views.append(rgba)
        if views:
            np.save(Path(job["out"]) / f"keep{i}.npy", np.stack(views))
    seconds = time.perf_counter() - t
    r.delete()
    (Path(job["out"]) / "result.json").write_text(json.dumps({"seconds": seconds, "renderer": renderer}))


def _primitives(v, f, look):
    """pyrender primitives of a loaded mesh: one colour and no UVs (every ModelNet OFF), one
    indexed primitive of that colour; else one per texture (unwelded corners: each corner its
    own colour and UV), base colour = corner colour (sRGB, as COLOR_0) × texture."""
    import pyrender

    from pipeline.geometry.srgb import linear_to_srgb8

    if not len(look.color_index) and not len(look.uv_index):
        colour = (0.8, 0.8, 0.8) if not look.colored else tuple(float(x) for x in look.colors[0])
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=(*colour, 1.0), doubleSided=True)
        return [pyrender.Primitive(positions=np.asarray(v, np.float32), indices=np.asarray(f, np.uint32),
                                   material=material)]
    n = len(f)
    tex = look.face_texture if len(look.face_texture) else np.full(n, -1)
    rows = look.color_index if len(look.color_index) else np.zeros((n, 3), np.int64)
    colors = np.asarray(look.colors, np.float32)[rows].reshape(-1, 3)
    if not look.colored:
        colors = np.full_like(colors, 0.8)
    alphas = (np.asarray(look.alphas, np.float32)[rows].reshape(-1, 1) if len(look.alphas)
              else np.ones((3 * n, 1), np.float32))
    positions = np.asarray(v, np.float32)[f].reshape(-1, 3)
    uv = np.asarray(look.uvs, np.float32)[look.uv_index].reshape(-1, 2) if len(look.uv_index) else None
    out = []
    for k in np.unique(tex):
        corner = np.repeat(tex == k, 3)
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=(1.0, 1.0, 1.0, 1.0), doubleSided=True)
        if k >= 0:
            sampler = pyrender.Sampler(wrapS=[10497, 33071, 33648][look.wraps[k][0]],
                                       wrapT=[10497, 33071, 33648][look.wraps[k][1]])
            material.baseColorTexture = pyrender.Texture(source=look.textures[k], source_channels="RGBA",
                                                         sampler=sampler)
        rgba8 = np.concatenate([linear_to_srgb8(colors[corner]), np.round(255 * alphas[corner]).astype(np.uint8)], 1)
        out.append(pyrender.Primitive(positions=positions[corner], color_0=rgba8,
                                      texcoord_0=(uv[corner] * [1, 1] if uv is not None and k >= 0 else None),
                                      material=material))
    return out


def agreement_rows(meshes: list[Path], views: list[int], image_size: int, peer: bool) -> list[tuple]:
    """Per mesh ``(name, ours, pyrender or None)``, each :func:`tests.raycast_reference.agreement`."""
    from pipeline.geometry.color import render_rgb
    from pipeline.geometry.meshio import load_mesh
    from pipeline.geometry.normalize import normalize
    from pipeline.geometry.render import make_renderer
    from pipeline.geometry.rig import Rig
    from tests.raycast_reference import agreement, reference_rgba

    rig = Rig(image_size=image_size)
    raster = make_renderer("raster", rig)
    keep = {i: views for i in range(len(meshes))}
    if peer:
        peer_run(meshes, image_size, keep)
    rows = []
    for i, path in enumerate(meshes):
        v, f, look = load_mesh(path, appearance=True)
        v = normalize(v, f)[0]
        ref, cover = reference_rgba(v, f, look, rig, views, 16, lit=not look.colored)
        depth, ids = raster.render_ids(v, f, views=views, cutout=look.cutout())
        ours = agreement(render_rgb(depth, ids, v, f, look, rig, views=views), ref, cover)
        theirs = agreement(keep[i], ref, cover) if peer else None
        rows.append((path.name, ours, theirs))
    return rows


def _fmt(g) -> str:
    return "–" if g is None else f"{g['mae']:.2f} | {100 * g['within8']:.1f} % | {g['alpha_err']:.3f}"


def run_set(name: str, meshes: list[Path], a, scratch: Path) -> None:
    from pipeline.geometry.rig import Rig

    n_views = Rig(image_size=a.size).n_views
    tree = scratch / f"{name}-root"
    linked = make_tree(meshes, tree, a.copies)
    _check_built(tree, a.jobs, len(linked), scratch / f"{name}-check")
    views = len(linked) * n_views
    depth_s, rgb_s, peer_s = [], [], []
    renderer = ""
    for _ in range(a.rounds):
        depth_s.append(project_run(tree, scratch / f"{name}-out", a.jobs, rgb=False))
        rgb_s.append(project_run(tree, scratch / f"{name}-out", a.jobs, rgb=True))
        s, renderer = peer_run(linked, a.size)
        peer_s.append(s)
    d, g, p = min(depth_s), min(rgb_s), min(peer_s)
    own = (g - d) / views * 1e3
    peer_ms = p / views * 1e3
    print(f"\n## {name}: {len(meshes)} meshes × {a.copies} copies = {len(linked)} objects × {n_views} views "
          f"= {views} views, {a.size} px; best of {a.rounds} rounds")
    print(f"peer's OpenGL renderer: {renderer}\n")
    print("| | wall s | ms per object | views/s |")
    print("|---|---|---|---|")
    print(f"| `more-data render --jobs {a.jobs}`, default channels (depth) | {d:.2f} | {d / len(linked) * 1e3:.1f} | "
          f"{views / d:.1f} |")
    print(f"| `more-data render --jobs {a.jobs} --channel rgb` (antialiased) | {g:.2f} | {g / len(linked) * 1e3:.1f} | "
          f"{views / g:.1f} |")
    print(f"| pyrender on {renderer.split(' (')[0]} (FLAT, RGBA arrays; load and upload included) | {p:.2f} | "
          f"{p / len(linked) * 1e3:.1f} | {views / p:.1f} |")
    print(f"\nthe antialiased rgb's own cost: {own:.2f} ms per view ({1e3 / own:.0f} views/s); pyrender: "
          f"{peer_ms:.2f} ms per view; ratio {own / peer_ms:.2f} (target <= {1 / 1.5:.2f}, aim <= 0.50)")
    print(f"rounds (s): depth {['%.2f' % x for x in depth_s]}, rgb {['%.2f' % x for x in rgb_s]}, "
          f"pyrender {['%.2f' % x for x in peer_s]}")
    if a.agreement_views:
        views_k = [int(x) for x in a.agreement_views.split(",")]
        peer = name == "textured"
        print(f"\nagreement with the 16×16 reference, views {views_k}: interior MAE | within 8/255 | silhouette "
              f"abs(alpha − coverage)\n")
        print("| mesh | project | pyrender |")
        print("|---|---|---|")
        for mesh, ours, theirs in agreement_rows(meshes, views_k, a.size, peer):
            print(f"| {mesh} | {_fmt(ours)} | {_fmt(theirs)} |", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", choices=("textured", "uncoloured", "both"), default="both")
    ap.add_argument("--corpus", type=Path, default=ROOT.parent / "shared" / "corpus" / "trimesh-models")
    ap.add_argument("--modelnet", type=Path, default=ROOT.parent / "shared" / "modelnet-sample" / "ModelNet10")
    ap.add_argument("--extra", type=Path, nargs="*", default=[], help="more textured meshes")
    ap.add_argument("--copies", type=int, default=3, help="copies of each mesh")
    ap.add_argument("--rounds", type=int, default=2, help="timings taken; the best is reported")
    ap.add_argument("--jobs", type=int, default=2, help="the project's worker processes")
    ap.add_argument("--size", type=int, default=224, help="image size")
    ap.add_argument("--agreement-views", default="0,25,40", help="views compared with the reference ('': none)")
    ap.add_argument("--peer-worker", type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.peer_worker:
        return _peer_worker(a.peer_worker)
    import platform

    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), platform.processor())
    print(f"CPU: {cpu}, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        if a.set in ("textured", "both"):
            run_set("textured", textured_set(a.corpus, a.extra, scratch / "procedural"), a, scratch)
        if a.set in ("uncoloured", "both"):
            run_set("uncoloured", uncoloured_set(a.modelnet), a, scratch)


if __name__ == "__main__":
    main()
