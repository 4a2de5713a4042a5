"""The fast paths of the training loop give exactly what the plain computations give.

The LiDAR's compiled beam/primitive kernel against the numpy pair expansion it replaced, the
policy masks (resized only when a target reads them) against resizing every camera mask, and
the cached scan pooling against a per-group minimum; all on seeded inputs, bit for bit.
"""

import itertools
import math

import numpy as np
import pytest

from seeknet_core.errors import UserError
from seeknet_core.policy.network import PolicyConfig
from seeknet_core.policy.observation import ObservationHistory, downsample_scan, resize_mask
from sim_bridge import lidar
from sim_bridge.config import CameraConfig, LidarConfig, SimConfig
from sim_bridge.scenarios import build_scenario
from sim_bridge.world import World


def _pair_expansion(low, width, payload, sensor_base, n_seg_rows, units, angle_min, inv_step):
    """The numpy formulation: every (beam, primitive) pair as one row, then np.minimum.at."""
    beams = len(units)
    start = (low - angle_min) * inv_step
    first = np.maximum(np.ceil(start - 1e-9), 0.0)
    last = np.minimum(np.floor(start + width * inv_step + 1e-9), beams - 1.0)
    count = np.maximum(last - first + 1.0, 0.0).astype(np.int64)
    count[width < 0.0] = 0
    row = np.repeat(np.arange(len(low)), count)
    beam = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    beam += np.repeat(first.astype(np.int64), count)
    d, q = units[beam], payload[row]
    hits = np.empty(len(row))
    seg = row < n_seg_rows
    with np.errstate(divide="ignore", invalid="ignore"):
        t = q[seg, 0] / (d[seg, 0] * q[seg, 2] - d[seg, 1] * q[seg, 1])
    t[~(t > 0.0)] = np.inf
    hits[seg] = t
    d, q = d[~seg], q[~seg]
    along = d[:, 0] * q[:, 0] + d[:, 1] * q[:, 1]
    perp = d[:, 0] * q[:, 1] - d[:, 1] * q[:, 0]
    hits[~seg] = along - np.sqrt(np.maximum(q[:, 2] - perp * perp, 0.0))
    ranges = np.full(int(sensor_base.max()) + beams, 5.0)
    np.minimum.at(ranges, sensor_base[row] + beam, hits)
    return ranges


@pytest.mark.parametrize("fov", [2 * math.pi, math.radians(200), 0.5])
def test_lidar_kernel_equals_the_numpy_pair_expansion(fov):
    rng = np.random.default_rng(11)
    config = LidarConfig(beams=97, fov=fov, range_max=5.0)
    caster = lidar.LidarCaster(config, np.zeros((0, 2)), np.zeros((0, 2)))
    units = np.stack([np.cos(caster.offsets), np.sin(caster.offsets)], axis=1)
    inv_step = 1.0 / lidar.scan_angles(config)[2]
    for _ in range(20):
        n_rows, n_seg_rows = 60, 35
        low = rng.uniform(-math.pi - 2 * math.pi, math.pi, n_rows)
        width = rng.uniform(-0.5, 1.5, n_rows)  # negative: a hidden primitive
        payload = rng.normal(0.0, 2.0, (n_rows, 3))
        payload[n_seg_rows:, 2] = rng.uniform(0.0, 1.0, n_rows - n_seg_rows)  # r^2
        payload[n_seg_rows : n_seg_rows + 3, 2] = 0.0  # tangent beams
        payload[:2, 1:] = 0.0  # degenerate edges: 0 / 0 and x / 0
        # Interval ends just past a beam (in beam steps): the 1e-9 tolerance decides.
        beam = rng.integers(0, config.beams - 10, 10)
        low[:10] = caster.angle_min + (beam + 5e-7) / inv_step
        width[:10] = (rng.integers(1, 9, 10) - 1e-6) / inv_step
        sensor_base = rng.integers(0, 3, n_rows) * config.beams
        expected = _pair_expansion(
            low, width, payload, sensor_base, n_seg_rows, units, caster.angle_min, inv_step
        )
        ranges = np.full_like(expected, 5.0)
        lidar._hit_kernel(
            low, width, payload, sensor_base, n_seg_rows, units, caster.angle_min, inv_step,
            ranges,
        )  # fmt: skip
        assert ranges.tobytes() == expected.tobytes()


def test_lidar_kernel_keeps_nan_like_np_minimum():
    config = LidarConfig(beams=8, fov=2 * math.pi, range_max=5.0)
    caster = lidar.LidarCaster(config, np.zeros((0, 2)), np.zeros((0, 2)))
    units = np.stack([np.cos(caster.offsets), np.sin(caster.offsets)], axis=1)
    # One circle row over every beam with a NaN centre: every hit is NaN.
    ranges = np.full(8, 5.0)
    lidar._hit_kernel(
        np.array([-math.pi]), np.array([2 * math.pi]), np.array([[np.nan, 0.0, 1.0]]),
        np.array([0]), 0, units, caster.angle_min, 8 / (2 * math.pi), ranges,
    )  # fmt: skip
    assert np.isnan(ranges).all()


def _frames(seed: int, steps: int):
    config = SimConfig(camera=CameraConfig(width=64, height=48))
    world = World(lambda s: build_scenario(3, s, n_robots=1), config, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        world.step(np.array([[rng.uniform(0.0, 1.0), rng.uniform(-1.0, 1.0)]]))
        yield world, world.camera(0)


@pytest.mark.parametrize("seed", [0, 5])
def test_policy_masks_are_the_resized_camera_masks(seed):
    config = PolicyConfig(mask_size=32, human_channels=(8, 16, 16, 16))
    history = ObservationHistory(config, 1, 10.0)
    frames = []  # newest last: (visible, amodal) masks of the people kept, by id
    checked = 0
    for step, (world, frame) in enumerate(_frames(seed, 30)):
        seen = [int(p["person_id"]) for p in frame.people if p["visible_fraction"] > 0]
        keep = seen if step % 2 else None  # None keeps everybody
        visible = dict(frame.visible_masks)
        if seen and step % 3 == 0:
            del visible[seen[0]]  # no visible mask: the policy sees zeros
        history.push_masks(0, visible, frame.amodal_masks, keep)
        kept = frame.amodal_masks.keys() if keep is None else keep
        frames.append({i: (visible.get(i), frame.amodal_masks[i]) for i in kept})
        for target in {-1, *(p.id for p in world.people)}:
            out = history.masks(0, np.array([target]))
            for age, stored in enumerate(reversed(frames[-config.mask_history :])):
                pair = stored.get(target)
                if pair is None:
                    assert not out[2 * age : 2 * age + 2].any()
                    continue
                amodal = resize_mask(pair[1], config.mask_size)
                vis = np.zeros_like(amodal) if pair[0] is None else resize_mask(pair[0], 32)
                assert np.array_equal(out[2 * age], vis)
                assert np.array_equal(out[2 * age + 1], amodal)
                checked += int(amodal.any())
    assert checked > 10  # real, non-empty masks were compared


def test_a_mask_that_is_not_an_image_is_rejected_when_pushed():
    history = ObservationHistory(PolicyConfig(mask_size=16), 1, 10.0)
    with pytest.raises(UserError, match="person 3: mask must be"):
        history.push_masks(0, {}, {3: np.zeros((2, 4, 4), dtype=bool)})


@pytest.mark.parametrize(("size", "beams"), [(512, 128), (360, 128), (100, 7), (128, 128)])
def test_scan_pooling_is_the_minimum_of_each_group(size, beams):
    rng = np.random.default_rng(size)
    ranges = rng.uniform(0.0, 12.0, size).astype(np.float32)
    ranges[rng.integers(0, size, 5)] = np.inf
    ranges[rng.integers(0, size, 3)] = np.nan
    edges = np.linspace(0, size, beams + 1).astype(np.int64)
    clean = np.where(np.isnan(ranges), 0.0, np.minimum(ranges, 10.0))
    expected = np.array(
        [clean[a:b].min() / 10.0 for a, b in itertools.pairwise(edges)], np.float32
    )
    for _ in range(2):  # the second call uses the cached group starts
        assert downsample_scan(ranges, beams, 10.0).tobytes() == expected.tobytes()
