import numpy as np
import pytest
import trimesh

from pipeline import MeshError, load_mesh, parse_off
from pipeline.geometry.meshio import write_off

from .conftest import box_mesh

CUBE_OFF = """OFF
8 6 0
-1 -1 -1
1 -1 -1
1 1 -1
-1 1 -1
-1 -1 1
1 -1 1
1 1 1
-1 1 1
4 0 3 2 1
4 4 5 6 7
4 0 1 5 4
4 2 3 7 6
4 1 2 6 5
4 0 4 7 3
"""


def test_quads_are_fan_triangulated():
    v, f = parse_off(CUBE_OFF.encode())
    assert v.shape == (8, 3) and f.shape == (12, 3)
    assert set(np.unique(f)) == set(range(8))


def test_glued_header_scientific_notation_trailing_spaces_comments():
    text = "OFF3 1 0   \n# a comment\n1.0e-3 -2.5E+1 3  \n0 0 0\n  1e0 1 1\t \n3 0 1 2  \n\n"
    v, f = parse_off(text.encode())
    np.testing.assert_allclose(v[0], [1e-3, -25, 3])
    assert f.tolist() == [[0, 1, 2]]


def test_header_on_its_own_line_with_counts_on_the_next():
    v, f = parse_off(b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    assert v.shape == (3, 3) and f.shape == (1, 3)


def test_face_colours_are_ignored():
    v, f = parse_off(b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 255 0 0\n")
    assert f.tolist() == [[0, 1, 2]]


def test_real_glued_header_bathtubs_load(modelnet40):
    glued = [p for p in sorted((modelnet40 / "bathtub").rglob("*.off")) if p.read_bytes()[:3] == b"OFF" and
             p.read_bytes()[3:4].isdigit()]
    assert len(glued) >= 3, "the sample's README promises three glued-header bathtubs"
    for p in glued:
        v, f = load_mesh(p)
        nv, nf = map(int, p.read_text().split("\n", 1)[0][3:].split()[:2])
        assert v.shape == (nv, 3)
        assert len(f) >= nf


@pytest.mark.parametrize("ext", ["obj", "ply", "stl", "glb"])
def test_other_formats_via_trimesh(tmp_path, ext):
    v, f = box_mesh()
    path = tmp_path / f"box.{ext}"
    trimesh.Trimesh(v, f, process=False).export(path)
    v2, f2 = load_mesh(path)
    assert len(f2) == 12
    if ext == "glb":      # glTF is +Y up: read into the project's +Z up, (x, y, z) -> (x, -z, y)
        v = v @ np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]).T
    np.testing.assert_allclose(v2.min(0), v.min(0), atol=1e-6)
    np.testing.assert_allclose(v2.max(0), v.max(0), atol=1e-6)


def test_write_off_round_trip(tmp_path):
    v, f = box_mesh()
    write_off(tmp_path / "b.off", v, f)
    v2, f2 = load_mesh(tmp_path / "b.off")
    np.testing.assert_allclose(v2, v, atol=1e-6)
    assert (f2 == f).all()


BAD = {
    "empty.off": (b"", "missing OFF header"),
    "no_faces.off": (b"OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n", "empty mesh"),
    "truncated.off": (b"OFF\n4 2 0\n0 0 0\n1 0 0\n", "truncated"),
    "huge_counts.off": (b"OFF\n3000000000 3000000000 0\n0 0 0\n", "truncated"),
    "text.off": (b"OFF\n3 1 0\n0 0 zero\n1 0 0\n0 1 0\n3 0 1 2\n", "three numbers"),
    "nan.off": (b"OFF\n3 1 0\nnan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "non-finite"),
    "inf.off": (b"OFF\n3 1 0\ninf 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "non-finite"),
    "range.off": (b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "out of range"),
    "negative.off": (b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n", "out of range"),
    "point.off": (b"OFF\n3 1 0\n1 1 1\n1 1 1\n1 1 1\n3 0 1 2\n", "zero extent"),
    "degenerate.off": (b"OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n", "zero surface area"),
    "garbage.off": (bytes(range(256)) * 4, "binary"),
    "latin1.off": ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 \u00e9\n".encode("latin-1"), "not an ASCII"),
    "bad.obj": (b"this is not an obj\n", "no triangles"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_input_raises_typed_error_naming_file_and_reason(tmp_path, name):
    data, reason = BAD[name]
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(MeshError) as exc:
        load_mesh(path)
    assert str(path) in str(exc.value)
    assert reason in exc.value.reason
    assert exc.value.path == str(path)


def test_missing_file_is_a_mesh_error(tmp_path):
    with pytest.raises(MeshError, match="cannot read"):
        load_mesh(tmp_path / "nope.off")


def test_every_sample_mesh_loads(modelnet10):
    files = sorted(modelnet10.rglob("*.off"))
    assert len(files) >= 100
    for p in files:
        v, f = load_mesh(p)
        assert f.max() < len(v)
