"""The 2.5D camera: projection, occlusion, amodal ground truth, distractors, determinism."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from seeknet_core.config import ConfigError
from seeknet_core.errors import UserError
from sim_bridge.camera import render
from sim_bridge.config import CameraConfig
from sim_bridge.entities import Appearance, Obstacle, Person, Robot, Wall

CONFIG = CameraConfig()  # 320 x 240, 70 deg horizontal field of view, 1.1 m high, level


def scene(people=(), walls=(), obstacles=(), robots=None):
    """A world with the camera robot at the origin facing +x."""
    if robots is None:
        robots = [Robot(id=0, pose=np.array([0.0, 0.0, 0.0]))]
    return SimpleNamespace(
        walls=list(walls), obstacles=list(obstacles), people=list(people), robots=list(robots)
    )


def person(pid, x, y, heading=math.pi, height=1.75, **kwargs):
    return Person(
        id=pid,
        position=np.array([x, y], dtype=float),
        heading=heading,
        appearance=Appearance(height=height),
        **kwargs,
    )


def row(frame, pid):
    return frame.people[frame.people["person_id"] == pid][0]


def box_height(record):
    return record["y_max"] - record["y_min"]


def test_person_straight_ahead_has_pinhole_height_and_is_centred():
    distance, height = 4.0, 1.8
    frame = render(scene([person(3, distance, 0.0, height=height)]), 0, CONFIG)
    record = row(frame, 3)
    f = CONFIG.focal_px
    assert box_height(record) == pytest.approx(f * height / distance, abs=3.0)
    cx, cy = frame.K[0, 2], frame.K[1, 2]
    assert 0.5 * (record["x_min"] + record["x_max"]) == pytest.approx(cx + 0.5, abs=1.5)
    # Feet on the floor: the box bottom is where the floor at that distance projects.
    assert record["y_max"] == pytest.approx(cy + f * CONFIG.mount_height / distance, abs=3.0)
    assert record["visible_fraction"] == 1.0
    assert record["distance"] == pytest.approx(distance)
    assert record["bearing"] == pytest.approx(0.0, abs=1e-9)
    assert (record["map_x"], record["map_y"]) == (pytest.approx(distance), 0.0)
    assert frame.K[0, 0] == pytest.approx(f) and frame.K[1, 1] == pytest.approx(f)
    np.testing.assert_allclose(frame.pose, [0.0, 0.0, CONFIG.mount_height, 0.0, 0.0])


def test_size_falls_with_distance_and_side_view_is_narrower():
    near = row(render(scene([person(0, 3.0, 0.0)]), 0, CONFIG), 0)
    far = row(render(scene([person(0, 6.0, 0.0)]), 0, CONFIG), 0)
    assert box_height(near) == pytest.approx(2.0 * box_height(far), rel=0.06)
    front = row(render(scene([person(0, 3.0, 0.0, heading=math.pi)]), 0, CONFIG), 0)
    side = row(render(scene([person(0, 3.0, 0.0, heading=math.pi / 2)]), 0, CONFIG), 0)
    front_width = front["x_max"] - front["x_min"]
    side_width = side["x_max"] - side["x_min"]
    assert side_width < 0.8 * front_width


def test_bearing_is_positive_to_the_left():
    frame = render(scene([person(0, 4.0, 1.0), person(1, 4.0, -1.0)]), 0, CONFIG)
    left, right = row(frame, 0), row(frame, 1)
    assert left["bearing"] == pytest.approx(math.atan2(1.0, 4.0))
    assert right["bearing"] == pytest.approx(-math.atan2(1.0, 4.0))
    assert left["x_max"] < frame.K[0, 2] < right["x_min"]


def test_low_box_hides_the_legs_but_not_the_head():
    box = Obstacle("rectangle", (3.0, 0.0), (0.4, 1.2), height=0.7, color=(150, 110, 70))
    frame = render(scene([person(0, 4.5, 0.0)], obstacles=[box]), 0, CONFIG)
    record = row(frame, 0)
    visible, amodal = frame.visible_masks[0], frame.amodal_masks[0]
    assert 0.2 < record["visible_fraction"] < 0.95
    assert not (visible & ~amodal).any()  # visible is inside amodal ...
    assert (amodal & ~visible).any()  # ... strictly
    rows = np.flatnonzero(amodal.any(axis=1))
    head_rows, feet_rows = rows[:5], rows[-5:]
    assert visible[head_rows].any(axis=1).all()
    assert not visible[feet_rows].any()
    assert record["visible_y_max"] < record["y_max"]
    assert record["visible_y_min"] == record["y_min"]
    # The occluded legs are not labelled; the box is drawn there instead.
    assert not (frame.instance_labels[feet_rows] > 0).any()


def test_person_behind_a_wall_is_invisible_but_in_the_ground_truth():
    wall = Wall((3.0, -2.0), (3.0, 2.0), height=2.5)
    frame = render(scene([person(7, 5.0, 0.2)], walls=[wall]), 0, CONFIG)
    record = row(frame, 7)
    assert record["visible_fraction"] == 0.0
    assert not (frame.instance_labels == 8).any()
    assert not frame.visible_masks[7].any()
    assert frame.amodal_masks[7].any()
    assert record["x_max"] > record["x_min"] and record["y_max"] > record["y_min"]
    assert record["visible_x_max"] == record["visible_x_min"] == 0.0
    assert record["distance"] == pytest.approx(math.hypot(5.0, 0.2))


def test_tall_shelf_hides_a_whole_person_and_short_one_does_not():
    shelf = Obstacle("rectangle", (3.0, 0.0), (0.4, 1.5), height=2.0)
    hidden = row(render(scene([person(0, 4.0, 0.0)], obstacles=[shelf]), 0, CONFIG), 0)
    assert hidden["visible_fraction"] == 0.0
    stool = Obstacle("round", (3.0, 0.0), (0.5, 0.5), height=0.45)
    partly = row(render(scene([person(0, 4.0, 0.0)], obstacles=[stool]), 0, CONFIG), 0)
    assert 0.5 < partly["visible_fraction"] < 1.0


def test_nearer_person_occludes_the_one_behind():
    front, back = person(0, 3.0, 0.0), person(1, 6.0, 0.15)
    frame = render(scene([back, front]), 0, CONFIG)  # list order must not matter
    assert row(frame, 0)["visible_fraction"] == 1.0
    occluded = row(frame, 1)
    assert 0.0 < occluded["visible_fraction"] < 0.6
    hidden = frame.amodal_masks[1] & ~frame.visible_masks[1]
    assert hidden.any()
    assert (frame.instance_labels[hidden] == 1).mean() > 0.95  # covered by person 0 (label 1)


def test_other_robot_hides_the_feet_of_a_person_just_behind_it():
    # A 0.4 m robot 0.5 m in front of the person covers the image rows of the feet; the
    # camera robot's own body is never drawn.
    robots = [
        Robot(id=0, pose=np.array([0.0, 0.0, 0.0])),
        Robot(id=1, pose=np.array([3.5, 0.0, 0.0]), radius=0.3),
    ]
    frame = render(scene([person(0, 4.0, 0.0)], robots=robots), 0, CONFIG)
    assert 0.5 < row(frame, 0)["visible_fraction"] < 1.0
    alone = render(scene([person(0, 4.0, 0.0)], robots=robots[:1]), 0, CONFIG)
    assert row(alone, 0)["visible_fraction"] == 1.0


def test_distractors_are_drawn_but_never_labelled():
    coat_stand = Obstacle(
        "round", (3.0, 0.0), (0.3, 0.3), height=1.75, color=(40, 90, 170), distractor=True
    )
    empty = render(scene(), 0, CONFIG)
    frame = render(scene(obstacles=[coat_stand]), 0, CONFIG)
    assert not frame.instance_labels.any()
    assert len(frame.people) == 0 and not frame.visible_masks
    centre = int(frame.K[0, 2])
    changed = np.abs(frame.rgb.astype(int) - empty.rgb.astype(int)).sum(axis=2) > 30
    assert changed[:, centre - 3 : centre + 3].sum() > 100
    # The top band is skin-toned like a face: reddish, brighter than the blue body.
    top_row = np.flatnonzero(changed[:, centre])[0] + 3
    r, g, b = frame.rgb[top_row, centre].astype(int)
    assert r > g > b


def test_instance_labels_agree_with_masks_in_a_crowd():
    rng = np.random.default_rng(5)
    people = [
        person(
            pid,
            rng.uniform(2.0, 8.0),
            rng.uniform(-3.0, 3.0),
            heading=rng.uniform(-3, 3),
            behaviour="walking",
            walk_phase=rng.uniform(0, 6),
        )
        for pid in range(10)
    ]
    obstacles = [
        Obstacle("square", (3.0, 0.5), (0.6, 0.6), 0.8),
        Obstacle("round", (5.0, -1.0), (0.5, 0.5), 1.9),
    ]
    walls = [Wall((9.0, -6.0), (9.0, 6.0)), Wall((0.0, 4.0), (9.0, 4.0))]
    frame = render(scene(people, walls, obstacles), 0, CONFIG)
    assert frame.rgb.shape == (240, 320, 3) and frame.rgb.dtype == np.uint8
    assert frame.instance_labels.dtype == np.uint16
    union = np.zeros((240, 320), dtype=bool)
    seen = 0
    for record in frame.people:
        pid = int(record["person_id"])
        visible, amodal = frame.visible_masks[pid], frame.amodal_masks[pid]
        np.testing.assert_array_equal(visible, frame.instance_labels == pid + 1)
        assert not (visible & ~amodal).any()
        assert not (visible & union).any()
        union |= visible
        if amodal.any():
            assert record["visible_fraction"] == pytest.approx(visible.sum() / amodal.sum())
            ys, xs = np.nonzero(amodal)
            assert (record["x_min"], record["y_min"]) == (xs.min(), ys.min())
            assert (record["x_max"], record["y_max"]) == (xs.max() + 1, ys.max() + 1)
        if visible.any():
            ys, xs = np.nonzero(visible)
            box = [record[f"visible_{k}"] for k in ("x_min", "y_min", "x_max", "y_max")]
            assert box == [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
        seen += visible.any()
    np.testing.assert_array_equal(union, frame.instance_labels > 0)
    assert seen >= 3


def test_person_outside_the_frustum_has_empty_ground_truth():
    behind, aside = person(0, -3.0, 0.0), person(1, 0.5, 4.0)
    frame = render(scene([behind, aside]), 0, CONFIG)
    for pid in (0, 1):
        record = row(frame, pid)
        assert not frame.amodal_masks[pid].any() and not frame.visible_masks[pid].any()
        assert record["x_min"] == record["x_max"] == record["y_max"] == 0.0
        assert record["visible_fraction"] == 0.0
    assert abs(row(frame, 0)["bearing"]) == pytest.approx(math.pi)
    assert row(frame, 1)["distance"] == pytest.approx(math.hypot(0.5, 4.0))


def test_pitched_camera_projects_with_the_tilt():
    pitch = math.radians(10.0)
    config = CameraConfig(pitch=pitch)
    distance, height = 4.0, 1.8
    frame = render(scene([person(0, distance, 0.0, height=height)]), 0, config)
    record = row(frame, 0)
    f, cy = config.focal_px, frame.K[1, 2]
    feet = cy + f * math.tan(math.atan2(config.mount_height, distance) - pitch)
    crown = cy - f * math.tan(math.atan2(height - config.mount_height, distance) + pitch)
    assert record["y_max"] == pytest.approx(feet, abs=3.0)
    assert record["y_min"] == pytest.approx(crown, abs=3.0)
    assert record["visible_fraction"] == 1.0
    np.testing.assert_array_equal(frame.visible_masks[0], frame.instance_labels == 1)
    assert frame.pose[4] == pitch


def test_noise_is_seeded_and_off_means_identical_frames():
    world = scene(
        [person(0, 4.0, 0.5, behaviour="walking", walk_phase=1.0)], [Wall((8, -5), (8, 5))]
    )
    quiet = [render(world, 0, CONFIG) for _ in range(2)]
    np.testing.assert_array_equal(quiet[0].rgb, quiet[1].rgb)
    noisy = CameraConfig(noise_std=6.0)
    first = render(world, 0, noisy, np.random.default_rng(3))
    second = render(world, 0, noisy, np.random.default_rng(3))
    other = render(world, 0, noisy, np.random.default_rng(4))
    np.testing.assert_array_equal(first.rgb, second.rgb)
    assert (first.rgb != other.rgb).any()
    difference = first.rgb.astype(float) - quiet[0].rgb
    assert 4.0 < difference.std() < 8.0
    assert abs(difference.mean()) < 0.3  # zero-mean: rounded, not truncated
    np.testing.assert_array_equal(first.instance_labels, quiet[0].instance_labels)
    with pytest.raises(UserError, match="rng"):
        render(world, 0, noisy)


def test_lighting_scales_brightness():
    world = scene([person(0, 4.0, 0.0)], [Wall((6, -5), (6, 5))])
    bright = render(world, 0, CONFIG).rgb.astype(float).mean()
    dim = render(world, 0, CameraConfig(lighting=0.5)).rgb.astype(float).mean()
    assert dim == pytest.approx(0.5 * bright, rel=0.05)


def test_floor_and_walls_are_textured():
    frame = render(scene(walls=[Wall((5.0, -5.0), (5.0, 5.0))]), 0, CONFIG)
    floor = frame.rgb[200:, :, 0].astype(int)
    assert len(np.unique(floor)) > 2 and floor.std() > 5  # checker tiles
    wall_row = frame.rgb[100, :, 0].astype(int)
    assert len(np.unique(wall_row)) > 2  # panel seams and shading vary along the wall


def test_bad_robot_index_is_a_clear_error():
    with pytest.raises(UserError, match="robot_index 2"):
        render(scene(), 2, CONFIG)


def furnished_room():
    corners = [(-6.0, -6.0), (6.0, -6.0), (6.0, 6.0), (-6.0, 6.0)]
    walls = [Wall(corners[k], corners[(k + 1) % 4]) for k in range(4)]
    obstacles = [
        Obstacle("square", (2.0, 1.5), (0.8, 0.8), 0.6, yaw=0.3),
        Obstacle("rectangle", (3.5, -2.0), (1.8, 0.5), 2.0, yaw=1.4),
        Obstacle("round", (-2.0, 2.5), (0.6, 0.6), 0.9),
        Obstacle("round", (4.0, 3.5), (0.3, 0.3), 1.75, distractor=True),
    ]
    rng = np.random.default_rng(1)
    people = [
        person(pid, *rng.uniform(-5.0, 5.0, 2), heading=rng.uniform(-3, 3), walk_phase=pid)
        for pid in range(8)
    ]
    robots = [
        Robot(id=0, pose=np.array([-4.5, -0.3, 0.0])),
        Robot(id=1, pose=np.array([1.0, 0.6, 0.0])),
    ]
    return scene(people, walls, obstacles, robots)


@pytest.mark.parametrize("pitch", [0.0, 0.2])
def test_full_turn_in_a_room_keeps_the_ground_truth_consistent(pitch):
    world = furnished_room()
    config = CameraConfig(pitch=pitch)
    seen = set()
    for yaw in np.linspace(-math.pi, math.pi, 16, endpoint=False):
        world.robots[0].pose[2] = yaw
        frame = render(world, 0, config)
        assert frame.rgb.shape == (240, 320, 3)
        union = np.zeros((240, 320), dtype=bool)
        for record in frame.people:
            pid = int(record["person_id"])
            visible, amodal = frame.visible_masks[pid], frame.amodal_masks[pid]
            np.testing.assert_array_equal(visible, frame.instance_labels == pid + 1)
            assert not (visible & ~amodal).any() and not (visible & union).any()
            union |= visible
            assert 0.0 <= record["visible_fraction"] <= 1.0
            if visible.any():
                seen.add(pid)
        np.testing.assert_array_equal(union, frame.instance_labels > 0)
    assert len(seen) >= 6  # turning around, most people come into view


def test_bad_person_ids_are_a_clear_error():
    with pytest.raises(UserError, match="unique"):
        render(scene([person(1, 3.0, 0.0), person(1, 4.0, 1.0)]), 0, CONFIG)
    with pytest.raises(UserError, match="65534"):
        render(scene([person(65535, 3.0, 0.0)]), 0, CONFIG)


def test_other_robots_are_drawn_as_solid_cylinders():
    robots = [
        Robot(id=0, pose=np.array([0.0, 0.0, 0.0])),
        Robot(id=1, pose=np.array([2.0, 0.0, 0.0]), radius=0.2),
    ]
    alone = render(scene(robots=robots[:1]), 0, CONFIG).rgb.astype(int)
    frame = render(scene(robots=robots), 0, CONFIG).rgb.astype(int)
    changed = np.abs(frame - alone).sum(axis=2) > 30
    f, cx, cy = CONFIG.focal_px, 0.5 * (CONFIG.width - 1), 0.5 * (CONFIG.height - 1)
    # Silhouette edges: the tangent rays at asin(r / d) either side of the centre.
    columns = np.flatnonzero(changed.any(axis=0))
    half = f * math.tan(math.asin(0.2 / 2.0))
    assert columns.min() == pytest.approx(cx - half, abs=1.5)
    assert columns.max() == pytest.approx(cx + half, abs=1.5)
    # Seen from 1.1 m the 0.4 m cylinder shows its whole top: in the centre column it reaches
    # up to the back rim at 2.2 m and down past the image bottom (front foot at 1.8 m).
    rows = np.flatnonzero(changed[:, round(cx)])
    assert rows.min() == pytest.approx(cy + f * (CONFIG.mount_height - 0.4) / 2.2, abs=1.5)
    assert rows.max() == CONFIG.height - 1
    assert len(rows) == rows.max() - rows.min() + 1  # solid, no floor showing through


def test_a_row_of_low_boxes_does_not_drop_the_wall_behind():
    boxes = [Obstacle("square", (2.0 + 0.8 * k, 0.0), (0.4, 0.4), 0.3) for k in range(7)]
    wall = Wall((9.0, -5.0), (9.0, 5.0), color=(200, 40, 40))
    frame = render(scene(walls=[wall], obstacles=boxes), 0, CONFIG)
    cx, cy = round(frame.K[0, 2]), round(frame.K[1, 2])
    r, g, b = frame.rgb[cy, cx].astype(int)  # the horizon row sees the wall above the boxes
    assert r > 2 * g and r > 2 * b


def test_person_at_the_image_edge_is_clipped_not_occluded():
    f = CONFIG.focal_px
    # Centre just inside the left edge: half the figure is outside the image.
    lateral = 4.0 * (0.5 * CONFIG.width) / f
    frame = render(scene([person(0, 4.0, lateral)]), 0, CONFIG)
    record = row(frame, 0)
    assert record["x_min"] == 0.0 and 0.0 < record["x_max"] < 20.0
    assert record["visible_fraction"] == 1.0  # clipped by the image, not hidden
    assert frame.amodal_masks[0][:, 0].any()


def test_people_beyond_range_are_not_drawn():
    config = CameraConfig(range_max=5.0)
    frame = render(scene([person(0, 4.0, 0.0), person(1, 6.0, 0.5)]), 0, config)
    assert frame.amodal_masks[0].any() and not frame.amodal_masks[1].any()
    assert row(frame, 1)["distance"] == pytest.approx(math.hypot(6.0, 0.5))


def test_unsupported_pitch_is_a_config_error():
    with pytest.raises(ConfigError, match=r"camera\.pitch"):
        render(scene(), 0, CameraConfig(pitch=math.radians(60.0)))


def test_a_frame_is_not_changed_by_the_next_render():
    people = [person(0, 4.0, 0.3), person(1, 6.0, -0.5), person(2, -3.0, 0.0)]
    world = scene(people, [Wall((8, -5), (8, 5))])
    first = render(world, 0, CONFIG)
    kept = {
        "rgb": first.rgb.copy(),
        "labels": first.instance_labels.copy(),
        "visible": {k: v.copy() for k, v in first.visible_masks.items()},
        "amodal": {k: v.copy() for k, v in first.amodal_masks.items()},
    }
    world.robots[0].pose[2] = 0.4  # a different view: other pixels, other masks
    second = render(world, 0, CONFIG)
    assert first.visible_masks[0].any() and first.amodal_masks[1].any()
    assert (second.rgb != first.rgb).any()
    np.testing.assert_array_equal(first.rgb, kept["rgb"])
    np.testing.assert_array_equal(first.instance_labels, kept["labels"])
    for pid in (0, 1, 2):
        np.testing.assert_array_equal(first.visible_masks[pid], kept["visible"][pid])
        np.testing.assert_array_equal(first.amodal_masks[pid], kept["amodal"][pid])
    # The person behind the camera has the shared all-false mask, which cannot be written.
    assert not first.amodal_masks[2].any()
    with pytest.raises(ValueError):
        first.amodal_masks[2][0, 0] = True


def test_the_compiled_kernels_are_compiled_once_for_every_kind_of_scene():
    from sim_bridge import camera

    worlds = [
        scene(),  # nothing but floor
        scene([person(0, 3.0, 0.0)], [Wall((5, -5), (5, 5))]),
        scene(  # a box and a round obstacle, both culled when the robot turns away
            [person(0, 3.0, 0.2), person(1, 5.0, -0.3)],
            obstacles=[
                Obstacle("square", (2.5, 1.0), (0.6, 0.6), 0.5),
                Obstacle("round", (4.0, -1.0), (0.4, 0.4), 1.0),
            ],
            robots=[Robot(id=0, pose=np.array([0.0, 0.0, 0.0])), Robot(id=1, pose=[2, 0, 0])],
        ),
    ]
    for world in worlds:
        for yaw in (0.0, math.pi):
            world.robots[0].pose[2] = yaw
            for config in (CONFIG, CameraConfig(pitch=0.2)):
                render(world, 0, config)
    # One specialisation each: a new argument type (a read-only or non-contiguous array, an
    # int where a float is expected) would compile the kernel again in every process.
    for kernel in (camera._background_kernel, camera._composite_kernel, camera._mask_kernel):
        assert len(kernel.signatures) == 1, kernel.signatures
