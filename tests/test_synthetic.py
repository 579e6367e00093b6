import numpy as np

from pipeline import load_mesh, normalize, voxelize
from pipeline.data.synthetic import CLASSES, write_dataset


def test_same_seed_same_bytes_other_seed_other_shapes(tmp_path):
    a = write_dataset(tmp_path / "a", seed=3, per_split={"train": 2, "test": 1})
    b = write_dataset(tmp_path / "b", seed=3, per_split={"train": 2, "test": 1})
    c = write_dataset(tmp_path / "c", seed=4, per_split={"train": 2, "test": 1})
    assert len(a) == 30
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]
    assert sum(p.read_bytes() != q.read_bytes() for p, q in zip(a, c)) >= 25


def test_modelnet_layout_and_numbering(tmp_path):
    write_dataset(tmp_path, per_split={"train": 2, "test": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(CLASSES)
    assert sorted(p.name for p in (tmp_path / "chair" / "train").iterdir()) == ["chair_0001.off", "chair_0002.off"]
    assert [p.name for p in (tmp_path / "chair" / "test").iterdir()] == ["chair_0003.off"]


def test_every_shape_is_asymmetric_enough_for_its_pose_to_be_defined(tmp_path):
    paths = write_dataset(tmp_path, per_split={"train": 3})
    for p in paths:
        v, f = load_mesh(p)
        v, _ = normalize(v, f)
        g = voxelize(v, f, fill=True)
        for k in (1, 2, 3):  # 90, 180, 270 degrees about +Z
            rot = np.rot90(g, k=k, axes=(0, 1))
            overlap = (g & rot).sum() / (g | rot).sum()
            assert overlap < 0.9, f"{p.name} looks the same turned by {90 * k} degrees (IoU {overlap:.3f})"
