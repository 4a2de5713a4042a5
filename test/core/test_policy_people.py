"""PeopleEstimator: people's floor positions and velocities from tracks, scan and odometry."""

import math

import numpy as np
import pytest

from seeknet_core.config import ConfigError
from seeknet_core.errors import UserError
from seeknet_core.policy.people import PeopleConfig, PeopleEstimator, place_boxes
from seeknet_core.records import TRACK_CONFIRMED, TRACK_DTYPE, TRACK_TENTATIVE

F, CX, CY, SIZE = 228.5, 160.0, 120.0, (240, 320)
K = np.array([[F, 0.0, CX], [0.0, F, CY], [0.0, 0.0, 1.0]])
CONFIG = PeopleConfig()


def box_of(forward: float, left: float, height: float = CONFIG.person_height) -> np.ndarray:
    """The amodal box a level pinhole camera at 1.1 m sees of a person at (forward, left)."""
    u = CX - F * left / forward
    top, bottom = CY - F * (height - 1.1) / forward, CY + F * 1.1 / forward
    half = 0.5 * (bottom - top) * 0.35
    return np.array([u - half, top, u + half, bottom])


def scan_with(person_range: float, bearing: float, beams: int = 181) -> tuple:
    """A 180-degree scan of empty space (6 m) with one person's surface at ``bearing``."""
    ranges = np.full(beams, 6.0)
    increment = math.pi / (beams - 1)
    ranges[round((bearing + math.pi / 2) / increment)] = person_range
    return ranges, -math.pi / 2, increment


def tracks(*rows) -> np.ndarray:
    out = np.zeros(len(rows), TRACK_DTYPE)
    for k, (track_id, box, state) in enumerate(rows):
        out[k]["track_id"] = track_id
        out[k]["x_min"], out[k]["y_min"], out[k]["x_max"], out[k]["y_max"] = box
        out[k]["state"] = state
        out[k]["detection_index"] = k
    return out


def test_a_whole_box_is_placed_by_its_height_and_centre_column():
    placed = place_boxes(np.stack([box_of(4.0, 1.0), box_of(2.5, -0.5)]), K, SIZE, CONFIG)
    np.testing.assert_allclose(placed, [[4.0, 1.0], [2.5, -0.5]], atol=1e-9)


def test_the_lidar_range_replaces_the_depth_only_where_they_agree():
    box = box_of(4.0, 0.0, height=1.85)  # a tall person: the box-height depth is 7 % short
    by_box = place_boxes(box[None], K, SIZE, CONFIG)[0]
    assert by_box[0] == pytest.approx(4.0 * 1.72 / 1.85)
    agreeing = scan_with(4.0 - CONFIG.person_radius, 0.0)
    np.testing.assert_allclose(place_boxes(box[None], K, SIZE, CONFIG, agreeing)[0], [4.0, 0.0])
    occluder = scan_with(1.5, 0.0)  # something much nearer on that bearing: not the person
    np.testing.assert_allclose(place_boxes(box[None], K, SIZE, CONFIG, occluder)[0], by_box)


def test_boxes_cut_by_the_image_edges():
    near = box_of(1.2, 0.0)  # feet below the image: the box is cut at the bottom edge
    near[3] = SIZE[0]
    cut = near[None]
    assert np.isnan(place_boxes(cut, K, SIZE, CONFIG)).all()  # no LiDAR: not placed
    scan = scan_with(1.2 - CONFIG.person_radius, 0.0)
    np.testing.assert_allclose(place_boxes(cut, K, SIZE, CONFIG, scan)[0], [1.2, 0.0])
    side = box_of(3.0, 1.5)
    side[0] = 0.0  # cut by the left edge: its centre column is not the person's
    assert np.isnan(place_boxes(side[None], K, SIZE, CONFIG, scan_with(2.8, 0.46))).all()


def test_a_walker_is_placed_and_its_velocity_found_while_the_robot_drives_and_turns():
    estimator = PeopleEstimator()
    walker, velocity = np.array([5.0, 1.5]), np.array([-0.3, -0.5])
    for step in range(30):
        now = 0.1 * step
        pose = np.array([0.4 * now, 0.0, 0.1 * now])  # forward at 0.4 m/s, turning left
        person = walker + velocity * now
        dx, dy = person - pose[:2]
        c, s = math.cos(pose[2]), math.sin(pose[2])
        forward, left = c * dx + s * dy, -s * dx + c * dy
        estimator.update(tracks((7, box_of(forward, left), TRACK_CONFIRMED)), K, SIZE, pose, now)
    ids, xy, estimated = estimator.people(2.9)
    assert ids.tolist() == [7]
    np.testing.assert_allclose(xy, [walker + velocity * 2.9], atol=1e-6)
    np.testing.assert_allclose(estimated, [velocity], atol=1e-6)


def test_only_confirmed_matched_tracks_count_and_slow_or_old_estimates_go():
    estimator = PeopleEstimator(PeopleConfig(walking_speed=0.3, forget_after=1.0))
    unmatched = tracks((2, box_of(3.0, 0.0), TRACK_CONFIRMED))
    unmatched["detection_index"] = -1
    estimator.update(tracks((1, box_of(3.0, 0.0), TRACK_TENTATIVE)), K, SIZE, np.zeros(3), 0.0)
    estimator.update(unmatched, K, SIZE, np.zeros(3), 0.0)
    assert len(estimator.people(0.0)[1]) == 0
    for step in range(5):  # 0.2 m/s: below walking_speed, reported standing
        box = box_of(3.0, 0.02 * step)
        estimator.update(tracks((3, box, TRACK_CONFIRMED)), K, SIZE, np.zeros(3), 0.1 * step)
    _, xy, velocity = estimator.people(0.4)
    assert len(xy) == 1 and not velocity.any()
    estimator.update(tracks(), K, SIZE, np.zeros(3), 1.5)  # 1.1 s unseen: forgotten
    assert len(estimator.people(1.5)[1]) == 0


def test_people_config_is_validated():
    for bad in ({"person_height": 0.0}, {"lidar_agreement": 1.5}, {"alpha": 0.0},
                {"beta": 2.0}, {"walking_speed": -0.1}, {"forget_after": 0.0}):  # fmt: skip
        with pytest.raises(ConfigError):
            PeopleConfig(**bad)


def test_the_node_runtime_hands_the_controllers_people_in_the_map_frame(tmp_path):
    from seeknet_core.policy.network import PolicyConfig, build_policy, save_policy
    from seeknet_core.policy.planning import GridMap
    from seeknet_core.policy.runtime import PolicyNodeConfig, PolicyRuntime

    config = PolicyConfig(mask_size=16, human_channels=(4, 4, 4, 4), scan_beams=32)
    path = tmp_path / "tiny.pt"
    save_policy(build_policy(config), config, path, {"note": "untrained, for tests"})
    runtime = PolicyRuntime(PolicyNodeConfig(checkpoint=str(path)))
    # The map's frame sits at (1, 2) in the odometry frame, turned by +90 degrees.
    runtime.on_map(GridMap(0.0, 0.0, 0.1, np.zeros((60, 60), np.float32)),
                   np.array([1.0, 2.0, math.pi / 2]), 0.0)  # fmt: skip
    runtime.on_goal(np.array([1.0, 5.0]), 0.0)
    labels, masks = np.zeros(SIZE, np.uint16), np.zeros((1, *SIZE), bool)
    for step in range(10):  # a person walking +x in the odometry frame at 0.5 m/s
        now = 0.1 * step
        runtime.on_odom(np.zeros(3), np.zeros(2), now)
        runtime.on_scan(np.full(32, 6.0), -math.pi / 2, math.pi / 31, now)
        if step == 1:
            with pytest.raises(UserError):
                runtime.on_camera_info(np.zeros((3, 3)))  # uncalibrated: refused
            runtime.on_camera_info(K)
        box = box_of(4.0 + 0.5 * now, 0.5)
        runtime.on_frame(tracks((5, box, TRACK_CONFIRMED)), labels, masks, now)
    context = runtime.context(0.9)
    np.testing.assert_allclose(context.people_xy, [[-1.5, -3.45]], atol=1e-6)
    np.testing.assert_allclose(context.people_velocity, [[0.0, -0.5]], atol=1e-6)


def test_greedy_runs_in_the_node_runtime_looking_at_the_placed_target(tmp_path):
    from seeknet_core.policy.baselines import GreedyView
    from seeknet_core.policy.network import PolicyConfig, build_policy, save_policy
    from seeknet_core.policy.runtime import PolicyNodeConfig, PolicyRuntime

    config = PolicyConfig(mask_size=16, human_channels=(4, 4, 4, 4), scan_beams=32)
    path = tmp_path / "tiny.pt"
    save_policy(build_policy(config), config, path, {"note": "untrained, for tests"})
    runtime = PolicyRuntime(PolicyNodeConfig(checkpoint=str(path), controller="greedy"))
    assert isinstance(runtime.controller, GreedyView)
    assert "tracks" in runtime.required
    runtime.on_goal(np.array([5.0, 0.0]), 0.0)
    runtime.on_camera_info(K)
    labels, masks = np.zeros(SIZE, np.uint16), np.zeros((1, *SIZE), bool)
    weak = tracks((4, box_of(3.0, 1.0), TRACK_CONFIRMED))
    weak["score"], weak["pursuit"] = 0.3, 0.9  # below lambda: the target
    for step in range(3):
        now = 0.1 * step
        runtime.on_odom(np.zeros(3), np.zeros(2), now)
        runtime.on_scan(np.full(181, 6.0), -math.pi / 2, math.pi / 180, now)
        runtime.on_frame(weak, labels, masks, now)
        verdict = runtime.step(now)
    assert runtime.target == 4
    np.testing.assert_allclose(runtime.context(0.2).targets_xy[0, 0], [3.0, 1.0], atol=1e-6)
    assert np.isfinite([verdict.v, verdict.w]).all()
    assert runtime.controller.looked[0] > 0.0  # it spent its look budget on the target
