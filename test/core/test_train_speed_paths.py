"""The fast paths of the training loop give exactly what the plain computations give.

The LiDAR's compiled beam/primitive kernel against the numpy pair expansion it replaced, the
camera's compiled figure layout (boxes, key points, line widths) against its numpy
formulation, the policy masks (resized only when a target reads them) against resizing every
camera mask, and the cached scan pooling against a per-group minimum; all on seeded inputs,
bit for bit.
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
        rows = np.empty((n_rows, 4))  # strided views, as LidarCaster.cast passes them
        width, payload = rows[:, 0], rows[:, 1:]
        width[:] = rng.uniform(-0.5, 1.5, n_rows)  # negative: a hidden primitive
        payload[:] = rng.normal(0.0, 2.0, (n_rows, 3))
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
    # A circle row over every beam with a NaN centre: every hit is NaN.
    ranges = np.full(8, 5.0)
    # Rows: width, payload (strided views, as cast passes them); the second one is hidden.
    rows = np.array([[2 * math.pi, np.nan, 0.0, 1.0], [-1.0, 1.0, 0.0, 1.0]])
    lidar._hit_kernel(
        np.array([-math.pi, 0.0]), rows[:, 0], rows[:, 1:], np.array([0, 0]), 0, units,
        caster.angle_min, 8 / (2 * math.pi), ranges,
    )  # fmt: skip
    assert np.isnan(ranges).all()


def _numpy_layout(depth, lateral, height, centre_depth, stature, head, cam, level_w, level_h):
    """The figure layout of ``camera._layout_kernel`` as whole-array numpy operations."""
    from sim_bridge import camera as c

    focal, cx, cy = cam
    px_points = focal / np.maximum(depth, c.NEAR_CLIP)
    uv = np.stack(
        [lateral * px_points + cx, (c.CameraConfig().mount_height - height) * px_points + cy], -1
    )
    px = focal / np.maximum(centre_depth, c.NEAR_CLIP)
    side = np.maximum(0.5 * c.LEG_THICKNESS * stature, head) * px + 2.0
    box = np.empty((4, len(depth)))
    box[:2], box[2:] = uv.min(axis=1).T, uv.max(axis=1).T
    box[0] -= side
    box[1] -= c.HEAD_HALF_HEIGHT * stature * px + 2
    box[2:] += side
    box[:2], box[2:] = np.floor(box[:2]), np.ceil(box[2:]) + 1
    box = np.minimum(np.maximum(box, 0.0), [[level_w], [level_h], [level_w], [level_h]])
    box = box.astype(int)
    drawn = (depth.min(axis=1) > c.NEAR_CLIP) & (centre_depth < 10.0)
    drawn &= (box[0] < box[2]) & (box[1] < box[3])
    fixed = np.rint(uv * c._SCALE).astype(np.int32)
    fixed -= (box[:2].T << c._SHIFT).astype(np.int32)[:, None, :]
    base = np.multiply.outer(stature, (c.LEG_THICKNESS, c.ARM_THICKNESS, c.NECK_THICKNESS))
    base = np.maximum(np.rint(base * px[:, None]), 1.0)
    widths = np.empty((len(depth), 7))
    widths[:, [0, 2, 4]] = base
    widths[:, [1, 3]] = np.maximum(np.rint(base[:, :2] * (0.6, 0.8)), 1.0)
    widths[:, 5] = head * px * c._SCALE
    widths[:, 6] = c.HEAD_HALF_HEIGHT * stature * px * c._SCALE
    widths[:, 5:] = np.maximum(np.rint(widths[:, 5:]), 1.0)
    return box, drawn, fixed, widths.astype(int)


def test_figure_layout_kernel_equals_its_numpy_formulation():
    from sim_bridge import camera

    rng = np.random.default_rng(4)
    n, level_w, level_h = 40, 64, 48
    cam = (55.4, 31.5, 23.5)
    for _ in range(10):
        centre_depth = rng.uniform(-1.0, 12.0, n)  # behind the camera to beyond range
        depth = centre_depth[:, None] + rng.normal(0.0, 0.15, (n, 21))
        lateral = rng.uniform(-6.0, 6.0, n)[:, None] + rng.normal(0.0, 0.2, (n, 21))
        height = rng.uniform(0.0, 1.9, (n, 21))
        stature = rng.uniform(1.0, 2.0, n)
        head = rng.uniform(0.05, 0.1, n)
        box = np.empty((4, n), dtype=np.int64)
        drawn = np.empty(n, dtype=np.bool_)
        fixed = np.empty((n, 21, 2), dtype=np.int32)
        widths = np.empty((n, 7), dtype=np.int64)
        camera._layout_kernel(
            depth, lateral, height, centre_depth, stature, head, *cam,
            camera.CameraConfig().mount_height, 10.0, float(level_w), float(level_h),
            box, drawn, fixed, widths,
        )  # fmt: skip
        expected = _numpy_layout(
            depth, lateral, height, centre_depth, stature, head, cam, level_w, level_h
        )
        assert 0 < drawn.sum() < n  # both kinds occur
        for got, want in zip((box, drawn, fixed, widths), expected, strict=True):
            assert got.dtype == want.dtype and got.tobytes() == want.tobytes()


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


def test_the_new_kernels_compile_once_for_every_kind_of_scene():
    from sim_bridge import camera

    for family in (1, 4):
        for robots in (1, 2):
            for pitch in (0.0, 0.2):
                config = SimConfig(camera=CameraConfig(width=64, height=48, pitch=pitch))
                world = World(lambda s, f=family, r=robots: build_scenario(f, s, r), config, 3)
                world.step(np.zeros((robots, 2)))
                world.scan_all()
                world.camera(robots - 1)
    # One specialisation each: a new argument type would compile again in every process.
    for kernel in (camera._layout_kernel, lidar._hit_kernel):
        assert len(kernel.signatures) == 1, kernel.signatures
