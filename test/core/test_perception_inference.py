"""Checkpoint round trip, the two inference engines, images of any size, the HOG baseline."""

import json

import numpy as np
import pytest
import torch

from seeknet_core.errors import UserError
from seeknet_core.perception.hog import HogDetector
from seeknet_core.perception.inference import (
    Segmenter,
    card_path,
    default_checkpoint,
    load_network,
    save_checkpoint,
)
from seeknet_core.perception.model import Box2PixNet, NetworkConfig, SegmenterConfig
from seeknet_core.records import DETECTION_DTYPE

PRIORS = np.array([[6, 14], [12, 30], [20, 50]] * 7, np.float32)
CARD = {
    "network": {"width_multiplier": 0.25, "decoder_channels": 8, "num_priors": 21,
                "offset_scale": 32.0},
    "input_size": [128, 96], "priors": PRIORS.tolist(), "training": {}, "metrics": {},
}  # fmt: skip


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    net = Box2PixNet(NetworkConfig(width_multiplier=0.25, decoder_channels=8), PRIORS)
    with torch.no_grad():
        net.amodal_template.fill_(1.0)
        net.pixel_head[1].bias.copy_(torch.tensor([0.0, 0.3, 0.0, 0.0]))
        for p in net.parameters():  # move off the initialisation so BN statistics matter
            p.add_(0.01 * torch.randn_like(p))
        net.stem[0][1].running_mean.uniform_(-0.1, 0.1)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, net.eval(), CARD)
    return path


def test_checkpoint_round_trip_weights_only(checkpoint):
    net, card = load_network(checkpoint)
    assert card["format"] == "seeknet-segmenter" and card["input_size"] == [128, 96]
    state = torch.load(checkpoint, weights_only=True)
    for name, tensor in net.state_dict().items():
        assert torch.equal(tensor, state[name]), name
    np.testing.assert_allclose(net.priors.numpy(), PRIORS)
    assert net.amodal_template.min().item() == 1.0


def test_bad_checkpoints_are_clear_user_errors(tmp_path, checkpoint):
    with pytest.raises(UserError, match="no such checkpoint"):
        load_network(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00garbage")
    with pytest.raises(UserError, match="checkpoint card missing"):
        load_network(bad)
    card_path(bad).write_text(card_path(checkpoint).read_text())
    with pytest.raises(UserError, match="not a PyTorch weights file"):
        load_network(bad)
    card_path(bad).write_text("{")
    with pytest.raises(UserError, match="corrupt checkpoint card"):
        load_network(bad)


@pytest.mark.parametrize(("field", "value"), [("width_multiplier", 0.5), ("offset_scale", 16.0)])
def test_a_card_edited_away_from_its_weights_names_the_field(tmp_path, checkpoint, field, value):
    path = tmp_path / "edited.pt"
    path.write_bytes(checkpoint.read_bytes())
    card = json.loads(card_path(checkpoint).read_text())
    card["training"] = {"config": {"network": dict(card["network"])}}
    card_path(path).write_text(json.dumps(card))
    load_network(path)  # as written by training
    card["network"][field] = value
    card_path(path).write_text(json.dumps(card))
    with pytest.raises(UserError, match=rf"network\.{field} is {value}, but the weights were"):
        load_network(path)


def test_onnx_and_torch_give_the_same_outputs(checkpoint):
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)
    outputs = {}
    for backend in ("torch", "onnx"):
        seg = Segmenter(SegmenterConfig(checkpoint=str(checkpoint), backend=backend,
                                        score_threshold=0.0))  # fmt: skip
        batch = image[None, :96, :128].transpose(0, 3, 1, 2).astype(np.float32) / 255
        outputs[backend] = (seg.forward(batch), seg(image))
    (raw_t, res_t), (raw_o, res_o) = outputs["torch"], outputs["onnx"]
    for a, b in zip(raw_t, raw_o, strict=True):
        np.testing.assert_allclose(a, b, atol=2e-4, rtol=1e-3)
    assert len(res_t.detections) > 0
    np.testing.assert_allclose(res_t.detections["score"], res_o.detections["score"], atol=1e-4)
    assert np.mean(res_t.instance_labels == res_o.instance_labels) > 0.999


@pytest.mark.parametrize("shape", [(240, 320, 3), (333, 500, 3), (512, 512, 3), (90, 200)])
def test_any_image_size_comes_back_at_source_resolution(checkpoint, shape):
    seg = Segmenter(SegmenterConfig(checkpoint=str(checkpoint), score_threshold=0.0))
    image = np.random.default_rng(1).integers(0, 255, shape, dtype=np.uint8)
    result = seg(image)
    h, w = shape[:2]
    n = len(result.detections)
    assert result.detections.dtype == DETECTION_DTYPE
    assert result.instance_labels.shape == (h, w) and result.instance_labels.dtype == np.uint16
    assert result.amodal_masks.shape == (n, h, w) and result.amodal_masks.dtype == bool
    assert result.instance_labels.max() <= n
    assert np.all(np.diff(result.detections["score"]) <= 0)  # descending confidence
    # Boxes are clipped to the image (its ground truth is); the random net puts some outside.
    det = result.detections
    assert det["x_min"].min() >= -1e-3 and det["y_min"].min() >= -1e-3
    assert det["x_max"].max() <= w + 1e-3 and det["y_max"].max() <= h + 1e-3
    for k in range(n):  # visible pixels lie inside the amodal mask
        assert not np.any((result.instance_labels == k + 1) & ~result.amodal_masks[k])
    with pytest.raises(UserError, match="uint8"):
        seg(np.zeros((10, 10, 3), np.float32))
    # One pass for the metrics: the same result plus every box down to the low threshold.
    median = float(np.median(result.detections["score"]))
    seg = Segmenter(SegmenterConfig(checkpoint=str(checkpoint), score_threshold=median))
    alone = seg(image)
    same, scored = seg.result_and_boxes(image, 0.0)
    np.testing.assert_array_equal(same.detections, alone.detections)
    np.testing.assert_array_equal(same.instance_labels, alone.instance_labels)
    assert len(scored) >= len(alone.detections) and scored[:, 4].min() < median


def test_packaged_default_checkpoint_and_card():
    path = default_checkpoint()
    assert path.stat().st_size <= 20 * 1024 * 1024
    card = json.loads(card_path(path).read_text())
    for key in ("data", "command", "seed", "wall_time_s"):
        assert card["training"][key] not in (None, ""), key
    assert card["metrics"], "the card must hold the held-out metrics"
    seg = Segmenter()
    assert seg.config.input_width == card["input_size"][0]
    result = seg(np.full((240, 320, 3), 128, np.uint8))
    assert result.instance_labels.shape == (240, 320)


def test_hog_baseline_has_the_same_output_type():
    hog = HogDetector()
    image = np.full((240, 320, 3), 200, np.uint8)
    # A dark upright figure on a light background (head, torso, legs).
    image[40:60, 150:170] = 40
    image[60:140, 140:180] = 30
    image[140:220, 142:158] = 30
    image[140:220, 162:178] = 30
    result = hog(image)
    assert result.detections.dtype == DETECTION_DTYPE
    assert result.instance_labels.shape == (240, 320)
    assert result.amodal_masks.shape == (len(result.detections), 240, 320)
    same, boxes = hog.result_and_boxes(image, 0.0)
    assert boxes.shape[1] == 5 and len(boxes) >= len(result.detections)
    np.testing.assert_array_equal(same.instance_labels, result.instance_labels)
    for k, det in enumerate(result.detections):  # each mask is its (clipped) box
        xs = np.nonzero(result.amodal_masks[k])[1]
        assert xs.min() >= int(det["x_min"]) and xs.max() < np.ceil(det["x_max"])


def test_camera_frames_are_matched_person_by_person(checkpoint):
    from sim_bridge.world import World

    seg = Segmenter(SegmenterConfig(checkpoint=str(checkpoint), score_threshold=0.0))
    frame = World.from_scenario(1, seed=0).camera(0)
    result, people = seg.camera_frame(frame)
    in_view = frame.people[frame.people["x_max"] > frame.people["x_min"]]
    assert people["person_id"].tolist() == in_view["person_id"].tolist()
    np.testing.assert_allclose(people["visible_fraction"], in_view["visible_fraction"])
    np.testing.assert_allclose(people["distance"], in_view["distance"])
    assert np.all(people["score"][~people["detected"]] == 0.0)
    assert result.instance_labels.shape == frame.instance_labels.shape
