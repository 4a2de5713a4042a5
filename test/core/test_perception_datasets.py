"""Dataset loaders: COCO / OCHuman (RLE and polygons), JTA joints, the synthetic format."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from seeknet_core.errors import UserError
from seeknet_core.perception.datasets.coco import (
    CocoPersons,
    polygons_to_mask,
    rle_string_to_counts,
    rle_to_mask,
)
from seeknet_core.perception.datasets.common import build_targets
from seeknet_core.perception.datasets.jta import JtaSequence
from seeknet_core.perception.datasets.synthetic import (
    SyntheticConfig,
    SyntheticDataset,
    generate,
)
from seeknet_core.perception.losses import IGNORE_LABEL

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "datasets"


def _runs(mask: np.ndarray) -> list[int]:
    """Column-major run lengths starting with zeros (the COCO convention), for the tests."""
    flat = mask.T.ravel().astype(np.int8)
    change = np.flatnonzero(np.diff(flat)) + 1
    edges = np.concatenate([[0], change, [flat.size]])
    runs = np.diff(edges).tolist()
    return [0, *runs] if flat[0] else runs


def _compress(counts: list[int]) -> str:
    """COCO's compressed RLE string, written independently of the decoder under test."""
    out = []
    for i, value in enumerate(counts):
        x = value - counts[i - 2] if i > 2 else value
        more = True
        while more:
            c = x & 0x1F
            x >>= 5
            more = x != -1 if c & 0x10 else x != 0
            out.append(chr((c | 0x20 if more else c) + 48))
    return "".join(out)


def test_rle_round_trip_against_an_independent_encoder():
    rng = np.random.default_rng(0)
    mask = np.zeros((23, 17), bool)
    mask[3:15, 2:9] = True
    mask[rng.random(mask.shape) < 0.1] ^= True
    counts = _runs(mask)
    np.testing.assert_array_equal(rle_to_mask(counts, 23, 17), mask)
    np.testing.assert_array_equal(rle_string_to_counts(_compress(counts)), counts)
    with pytest.raises(UserError, match="sum"):
        rle_to_mask([1, 2], 23, 17)


def test_polygons_fill():
    mask = polygons_to_mask([[2, 2, 8, 2, 8, 6, 2, 6]], 10, 12)
    assert mask[4, 5] and not mask[0, 0] and mask.sum() == 7 * 5


def test_coco_sample_polygons():
    ds = CocoPersons(DATA / "coco_sample" / "test_coco.json", DATA / "coco_sample")
    assert ds.format == "coco" and len(ds) == 4
    sample = ds[0]
    assert sample.image.shape == (425, 640, 3) and sample.image.dtype == np.uint8
    assert sample.has_masks and sample.amodal_masks is None
    # The polygon mask of the one person fills its box (x 280.8-499.5, y 44.7-391.4).
    ys, xs = np.nonzero(sample.instance_labels == 1)
    assert abs(xs.min() - 281) <= 1 and abs(xs.max() - 499) <= 1
    assert abs(ys.min() - 45) <= 1 and abs(ys.max() - 391) <= 1


def test_ochuman_coco_format_rle():
    ds = CocoPersons(DATA / "ochuman_sample" / "test_ochuman.json", DATA / "ochuman_sample")
    assert len(ds) == 3
    counts = sum(len(ds[i].boxes) for i in range(len(ds)))
    assert counts == 5
    sample = ds[0]  # 003799.jpg, one person, bbox x 250..725, y 112..863
    ys, xs = np.nonzero(sample.instance_labels == 1)
    assert 250 <= xs.min() < xs.max() <= 725 and 112 <= ys.min() < ys.max() <= 863
    assert len(ys) > 0.2 * (725 - 250) * (863 - 112)  # a silhouette, not its box


def test_native_ochuman_json_with_holes(tmp_path):
    image = np.full((30, 40, 3), 90, np.uint8)
    cv2.imwrite(str(tmp_path / "a.jpg"), image)
    data = {
        "keypoint_names": [], "keypoint_visible": {},
        "images": [{
            "image_id": 1, "file_name": "a.jpg", "height": 30, "width": 40,
            "annotations": [{
                "bbox": [5, 5, 25, 25], "keypoints": None, "max_iou": 0.6,
                "segms": {"outer": [[5, 5, 25, 5, 25, 25, 5, 25]],
                          "inner": [[10, 10, 15, 10, 15, 15, 10, 15]]},
            }],
        }],
    }  # fmt: skip
    (tmp_path / "ochuman.json").write_text(json.dumps(data))
    ds = CocoPersons(tmp_path / "ochuman.json", tmp_path)
    assert ds.format == "ochuman"
    sample = ds[0]
    np.testing.assert_array_equal(sample.boxes, [[5, 5, 25, 25]])
    assert sample.instance_labels[7, 7] == 1 and sample.instance_labels[12, 12] == 0


def test_coco_uncompressed_rle_crowd_and_errors(tmp_path):
    cv2.imwrite(str(tmp_path / "b.png"), np.zeros((8, 6, 3), np.uint8))
    mask = np.zeros((8, 6), bool)
    mask[2:6, 1:4] = True
    data = {
        "images": [{"id": 3, "file_name": "b.png", "height": 8, "width": 6}],
        "categories": [{"id": 1, "name": "person"}, {"id": 2, "name": "dog"}],
        "annotations": [
            {"image_id": 3, "category_id": 1, "bbox": [1, 2, 3, 4], "iscrowd": 1,
             "segmentation": {"size": [8, 6], "counts": _runs(mask)}},
            {"image_id": 3, "category_id": 2, "bbox": [0, 0, 2, 2], "iscrowd": 0,
             "segmentation": [[0, 0, 2, 0, 2, 2]]},
        ],
    }  # fmt: skip
    (tmp_path / "c.json").write_text(json.dumps(data))
    sample = CocoPersons(tmp_path / "c.json", tmp_path)[0]
    assert len(sample.boxes) == 1  # the dog is not a person
    np.testing.assert_array_equal(sample.instance_labels == 1, mask)
    assert sample.ignore.tolist() == [True]  # crowd
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(UserError, match="invalid JSON"):
        CocoPersons(tmp_path / "bad.json", tmp_path)
    with pytest.raises(UserError, match="no such"):
        CocoPersons(tmp_path / "missing.json", tmp_path)


def test_jta_sequence_boxes_without_masks(tmp_path):
    frames = tmp_path / "seq_0"
    frames.mkdir()
    cv2.imwrite(str(frames / "1.jpg"), np.zeros((100, 200, 3), np.uint8))
    rows = []
    for j in range(22):  # person 5: joints on a vertical line x = 50, y 20..62
        rows.append([1, 5, j, 50 + (j % 3), 20 + 2 * j, 0, 0, 5, int(j < 11), 0])
    for j in range(22):  # person 6: all joints occluded
        rows.append([1, 6, j, 150, 30 + j, 0, 0, 9, 1, 0])
    (tmp_path / "seq_0.json").write_text(json.dumps(rows))
    seq = JtaSequence(tmp_path / "seq_0.json", frames, pad=0.1)
    assert len(seq) == 1
    sample = seq[0]
    assert sample.instance_labels is None and sample.amodal_masks is None
    height = 42.0  # joint extent 20..62
    np.testing.assert_allclose(
        sample.boxes[0], [50 - 0.1 * height, 20 - 0.1 * height, 52 + 0.1 * height,
                          62 + 0.1 * height], rtol=1e-5,
    )  # fmt: skip
    np.testing.assert_allclose(sample.visible_fraction, [0.5, 0.0])
    assert sample.ignore.tolist() == [False, True]
    # No masks: the semantic and offset losses are masked out.
    targets = build_targets(sample, 64, 32, 32.0, 6)
    assert (targets.semantic == IGNORE_LABEL).all() and not targets.offset_valid.any()
    (tmp_path / "bad.json").write_text(json.dumps([[1, 2, 3]]))
    with pytest.raises(UserError, match="rows of 10"):
        JtaSequence(tmp_path / "bad.json", frames)


def test_synthetic_dataset_round_trip(tmp_path):
    config = SyntheticConfig(families=(1, 2), frames=6, frames_per_episode=3, shard_size=4)
    meta = generate(config, tmp_path / "d", seed=3, command="test")
    assert meta["shards"] == ["shard_00000.npz", "shard_00001.npz"]
    meta_file = json.loads((tmp_path / "d" / "meta.json").read_text())
    assert meta_file["format"] == "seeknet-perception-synthetic" and meta_file["frames"] == 6
    frames = list(SyntheticDataset(tmp_path / "d"))
    assert len(frames) == 6 and {f.family for f in frames} == {1, 2}
    assert len(list(SyntheticDataset(tmp_path / "d", families=(2,)))) == 3
    people = 0
    for frame in frames:
        s = frame.sample
        assert s.image.shape == (240, 320, 3)
        for k in range(len(s.boxes)):
            visible = s.instance_labels == k + 1
            assert not np.any(visible & ~s.amodal_masks[k])  # visible is part of amodal
            if frame.people["visible_fraction"][k] > 0:
                fraction = visible.sum() / s.amodal_masks[k].sum()
                assert fraction == pytest.approx(frame.people["visible_fraction"][k], rel=1e-4)
            people += 1
    assert people > 0
    with pytest.raises(UserError, match="already holds"):
        generate(config, tmp_path / "d", seed=3)
    # Same seed, same frames.
    generate(config, tmp_path / "e", seed=3)
    again = list(SyntheticDataset(tmp_path / "e"))
    np.testing.assert_array_equal(again[4].sample.image, frames[4].sample.image)
    # Families it does not hold, and a damaged shard, are errors that say so.
    with pytest.raises(UserError, match=r"no frames of families \[5, 6\]"):
        SyntheticDataset(tmp_path / "d", families=(5, 6))
    (tmp_path / "e" / "shard_00001.npz").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(UserError, match=r"shard_00001\.npz: not a dataset shard"):
        list(SyntheticDataset(tmp_path / "e"))
    (tmp_path / "e" / "shard_00001.npz").write_bytes(b"")
    with pytest.raises(UserError, match="not a dataset shard"):
        list(SyntheticDataset(tmp_path / "e"))
    with np.load(tmp_path / "d" / "shard_00000.npz") as shard:
        arrays = dict(shard)
    arrays["rgb"] = arrays["rgb"][:, :-8]  # images shorter than their label images
    np.savez(tmp_path / "e" / "shard_00000.npz", **arrays)
    with pytest.raises(UserError, match="do not agree in shape"):
        list(SyntheticDataset(tmp_path / "e"))
    meta = json.loads((tmp_path / "e" / "meta.json").read_text())
    del meta["shards"]
    (tmp_path / "e" / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(UserError, match="shards must be a list"):
        SyntheticDataset(tmp_path / "e")


def test_make_perception_data_keeps_the_config_files_frames_and_families(tmp_path, capsys):
    from seeknet_ros import cli

    config = tmp_path / "small.yaml"
    config.write_text("frames: 2\nfamilies: [2]\nframes_per_episode: 2\n")
    assert cli.main(["make-perception-data", "--out", str(tmp_path / "d"), "--config",
                     str(config)]) == 0  # fmt: skip
    meta = json.loads((tmp_path / "d" / "meta.json").read_text())
    assert meta["frames"] == 2 and meta["families"] == [2]
    # a flag still overrides the file
    assert cli.main(["make-perception-data", "--out", str(tmp_path / "e"), "--config",
                     str(config), "--frames", "1"]) == 0  # fmt: skip
    assert json.loads((tmp_path / "e" / "meta.json").read_text())["frames"] == 1
