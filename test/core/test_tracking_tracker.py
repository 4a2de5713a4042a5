"""Association on constructed cases: crossing, occlusion, false positives, ego-motion, pursuit."""

import math

import cv2
import numpy as np
import pytest

from seeknet_core.config import ConfigError, from_dict
from seeknet_core.errors import UserError
from seeknet_core.records import DETECTION_DTYPE, TRACK_CONFIRMED, TRACK_LOST, TRACK_TENTATIVE
from seeknet_core.tracking import SortTracker, Tracker, TrackerConfig
from seeknet_core.tracking.association import (
    ColourHistograms,
    iou_matrix,
)
from seeknet_core.tracking.synthetic import render_people
from seeknet_core.tracking.tracker import (
    TRACK_REMOVED,
    _predict_tracks,
    ego_motion_transform,
    odometry_delta,
    person_anchors,
    project_anchors,
    relabel,
)

RED, BLUE, GREEN = (200, 30, 30), (30, 40, 200), (40, 170, 60)


def person_box(cx, top, height=120.0):
    return [cx - 0.18 * height, top, cx + 0.18 * height, top + height]


def run(tracker, frames, full=True):
    """Feed frames; return per frame {person: track id} for matched tracks and the outputs."""
    ids, outputs = [], []
    for frame in frames:
        if full:
            out = tracker.update(frame.detections, frame.labels, frame.amodal_masks, frame.image)
        else:
            out = tracker.update(frame.detections)
        matched = out.tracks[out.tracks["detection_index"] >= 0]
        ids.append(
            {int(frame.person_ids[r["detection_index"]]): int(r["track_id"]) for r in matched}
        )
        outputs.append(out)
    return ids, outputs


def crossing_frames(n=40):
    frames = []
    for f in range(n):
        a, b = 40 + 6 * f, 280 - 6 * f
        boxes = [person_box(a, 60), person_box(b, 70)]
        frames.append(
            render_people(boxes, np.array([RED, BLUE]), np.array([3.0, 4.0]), scores=[0.9, 0.9])
        )
    return frames


def test_crossing_people_keep_their_ids():
    ids, _ = run(Tracker(), crossing_frames())
    assert ids[5] == {0: 1, 1: 2}
    # Every frame where a person is detected and confirmed, the id is the one from the start.
    for frame_ids in ids[5:]:
        for person, track_id in frame_ids.items():
            assert track_id == person + 1


def hidden_frames(hidden_from=10, hidden_for=15, n=45, colour=RED):
    """A person walking right behind a tall obstacle that hides them completely."""
    frames = []
    occluder = np.array([[0, 0, 0, 0]])
    for f in range(n):
        cx = 60 + 4 * f
        boxes = [person_box(cx, 60)]
        if hidden_from <= f < hidden_from + hidden_for:
            # The obstacle covers the person for these frames only (it "moves" with them).
            occluder = np.array([[cx - 40, 40, cx + 40, 200]])
        else:
            occluder = np.zeros((0, 4))
        frames.append(
            render_people(boxes, np.array([colour]), np.array([3.0]), occluders=occluder)
        )
    return frames


def test_person_hidden_for_n_frames_returns_with_the_same_id():
    frames = hidden_frames()
    ids, outputs = run(Tracker(), frames)
    assert ids[5] == {0: 1}
    for f in range(10, 25):
        assert ids[f] == {}
        (row,) = outputs[f].tracks
        assert row["state"] == TRACK_LOST and row["frames_since_seen"] == f - 9
    assert ids[25] == {0: 1}
    assert outputs[25].tracks["state"][0] == TRACK_CONFIRMED
    # The plain SORT baseline forgets the person after one unmatched frame: new id.
    sort_ids, _ = run(SortTracker(), frames, full=False)
    assert sort_ids[5] == {0: 1}
    assert sort_ids[25][0] != 1


def test_a_returning_person_gets_their_lost_track_back_not_a_neighbours():
    # Two people alike in colour stand side by side (box IoU 0.26). A is hidden for three
    # frames; the frame A comes back, B goes behind an obstacle. B's track, seen a frame ago,
    # overlaps A's detection within the IoU gate; a cascade that serves seen tracks first
    # gave it to B. Associated together, A's lost track (IoU 1 plus the lost penalty) wins.
    boxes = [person_box(140, 60), person_box(165, 60)]
    hide_a, hide_b = np.array([[110, 40, 170, 200]]), np.array([[140, 40, 195, 200]])
    frames = [
        render_people(
            boxes,
            np.array([RED, RED]),
            np.array([3.0, 3.5]),
            occluders=hide_a if 10 <= f < 13 else hide_b if f >= 13 else None,
            scores=np.array([0.9, 0.9]),
        )
        for f in range(16)
    ]
    ids, outputs = run(Tracker(), frames)
    assert ids[9] == {0: 1, 1: 2}
    assert ids[12] == {1: 2}
    assert ids[13] == {0: 1}
    assert outputs[13].tracks["state"][outputs[13].tracks["track_id"] == 2] == TRACK_LOST


def test_a_colour_flickering_across_a_hue_bin_boundary_keeps_one_id():
    # The simulator's shading moves dark cloth across the 16-bin hue boundary at 11.25 from
    # frame to frame; with hard bins the two looks were 1.0 apart (beyond the veto) and each
    # flip restarted the track. Here hue 10 and 13 alternate while the person walks.
    looks = [cv2.cvtColor(np.uint8([[[h, 200, 150]]]), cv2.COLOR_HSV2RGB)[0, 0] for h in (10, 13)]
    frames = [
        render_people([person_box(60 + 5 * f, 60)], np.array([looks[f % 2]]), np.ones(1))
        for f in range(20)
    ]
    ids, _ = run(Tracker(), frames)
    assert all(frame_ids == {0: 1} for frame_ids in ids[1:])


def test_hidden_longer_than_max_lost_time_gets_a_new_id():
    config = TrackerConfig(max_lost_time=1.0, frame_period=0.1)
    ids, _ = run(Tracker(config), hidden_frames(hidden_for=15))
    assert ids[5] == {0: 1}
    assert ids[27] == {0: 2}  # new track, confirmed after min_hits frames


def test_false_positive_never_confirms_and_never_labels_pixels():
    tracker = Tracker()
    ghost_frames = (4, 6, 8)  # a flickering false positive, never two frames in a row
    for f in range(12):
        boxes = [person_box(80 + 2 * f, 60)]
        colours = [RED]
        if f in ghost_frames:
            boxes.append(person_box(250, 80, 80))
            colours.append(GREEN)
        frame = render_people(boxes, np.array(colours), np.arange(len(boxes)) + 3.0)
        out = tracker.update(frame.detections, frame.labels, None, frame.image)
        ghosts = out.tracks[out.tracks["track_id"] != 1]
        if f in ghost_frames:
            assert len(ghosts) == 1 and ghosts["state"][0] == TRACK_TENTATIVE
            assert np.all(out.labels[frame.labels == 2] == 0)
        else:
            assert len(ghosts) == 0  # a tentative track is removed at its first miss
    assert set(out.tracks["track_id"]) == {1}
    assert out.tracks["state"][0] == TRACK_CONFIRMED
    person_pixels = frame.labels == 1
    assert np.all(out.labels[person_pixels] == 1) and np.all(out.labels[~person_pixels] == 0)


def test_low_confidence_detections_extend_tracks_but_never_start_them():
    tracker = Tracker()
    for f in range(20):
        score = 0.9 if f < 8 else 0.3  # the person becomes hard to see
        boxes = [person_box(60 + 3 * f, 60)]
        scores = [score]
        if f >= 8:  # a weak detection far from any track
            boxes.append(person_box(270, 80, 60))
            scores.append(0.3)
        frame = render_people(
            boxes,
            np.array([RED, BLUE][: len(boxes)]),
            np.arange(1.0, 1 + len(boxes)),
            scores=scores,
        )
        out = tracker.update(frame.detections, frame.labels, None, frame.image)
    (row,) = out.tracks
    assert (
        row["track_id"] == 1 and row["frames_since_seen"] == 0 and row["state"] == TRACK_CONFIRMED
    )
    assert row["score"] == pytest.approx(0.3)


def reappear_frames(colour_after):
    """A person vanishes for 10 frames and reappears 60 px from the place they vanished."""
    frames = []
    for f in range(30):
        if 10 <= f < 20:
            boxes, colours = np.zeros((0, 4)), np.zeros((0, 3), np.uint8)
        else:
            cx = 100 if f < 10 else 160
            boxes, colours = [person_box(cx, 60)], np.array([RED if f < 10 else colour_after])
        frames.append(render_people(boxes, colours, np.ones(len(boxes))))
    return frames


def test_appearance_reidentifies_a_person_outside_the_box_gate():
    ids, _ = run(Tracker(), reappear_frames(RED))
    assert ids[9] == {0: 1}
    assert ids[20] == {0: 1}  # no box overlap with the prediction: matched by colour
    other, _ = run(Tracker(), reappear_frames(BLUE))
    assert other[9] == {0: 1}
    assert other[20] == {0: 2}  # someone else: a new track, not the old id


def test_ego_motion_from_odometry_keeps_a_standing_person_through_a_fast_turn():
    config = TrackerConfig()
    focal = config.focal_px
    ids_with, ids_without = [], []
    for use_odometry, ids in ((True, ids_with), (False, ids_without)):
        tracker = Tracker(config)
        yaw = 0.0
        for f in range(12):
            if f >= 6:
                yaw += 0.16  # the robot turns left at 1.6 rad/s: the person moves right
            bearing = 0.5 - yaw  # standing still, at first 0.5 rad to the left
            cx = 160.0 - focal * math.tan(bearing)
            frame = render_people([person_box(cx, 60)], np.array([RED]), np.ones(1))
            assert len(frame.detections) == 1
            out = tracker.update(
                frame.detections,
                frame.labels,
                None,
                None,
                (0.0, 0.0, yaw) if use_odometry else None,
            )
            ids.append(set(out.tracks["track_id"][out.tracks["detection_index"] >= 0]))
    assert all(s == {1} for s in ids_with)
    assert any(s != {1} for s in ids_without[6:])  # lost and restarted without odometry


def test_a_reset_odometry_frame_is_a_jump_not_robot_motion():
    # The robot stands still; its base driver restarts and odometry jumps from (5, 3, 1.2) to
    # the origin. Read as motion, that would throw every prediction out of the image.
    ids, lost_ids = [], []
    for hidden in ((), (4, 5, 6, 7)):  # seen throughout / behind something during the jump
        tracker = Tracker()
        seen = ids if not hidden else lost_ids
        for f in range(12):
            odometry = (5.0, 3.0, 1.2) if f < 6 else (0.0, 0.0, 0.0)
            people = [] if f in hidden else [person_box(140.0, 60)]
            frame = render_people(people, np.array([RED])[: len(people)], np.ones(len(people)))
            out = tracker.update(frame.detections, frame.labels, None, frame.image, odometry)
            seen.append(set(out.tracks["track_id"][out.tracks["detection_index"] >= 0]))
        assert tracker.odometry_jumps == 1
    assert all(s == {1} for s in ids[1:])
    assert lost_ids[8:] == [{1}] * 4  # back from behind the obstacle with its old id


def test_a_person_the_robot_turned_its_back_on_gets_their_track_back():
    """The robot turns 2 rad away from a standing person and back, the person out of view for
    2 s. Frame-to-frame ego-motion corrections lost the box once the person passed beside the
    camera; the odometry-frame anchor of a lost track brings it back where it was."""
    tracker = Tracker(TrackerConfig())
    yaws = (
        [0.0] * 5
        + [0.2 * k for k in range(1, 11)]
        + [2.0] * 5
        + [2.0 - 0.2 * k for k in range(1, 11)]
    )
    ids = []
    for yaw in yaws:
        boxes = [person_box(160.0 - 228.5 * math.tan(-yaw), 60)] if abs(yaw) < 0.5 else []
        frame = render_people(boxes, np.array([RED])[: len(boxes)], np.ones(len(boxes)))
        out = tracker.update(frame.detections, frame.labels, None, None, (1.0, 2.0, yaw))
        ids.append(set(out.tracks["track_id"][out.tracks["detection_index"] >= 0].tolist()))
    assert ids[4] == {1} and ids[10] == set()  # seen, then out of view
    assert ids[-1] == {1}


def test_a_person_anchor_projects_back_to_its_box_and_moves_with_the_robot():
    principal = (160.0, 120.0)
    boxes = np.array([[100.0, 130.0, 40.0, 110.0], [250.0, 110.0, 30.0, 80.0]])
    pose = (1.0, -2.0, 0.7)
    anchors = person_anchors(boxes, np.zeros(2), pose, 228.5, principal, 1.72, 0.2)
    np.testing.assert_allclose(project_anchors(anchors, pose, 228.5, principal, 320), boxes)
    depth = 228.5 * 1.72 / 110.0  # the first person, 0.5 m nearer after a step forward
    forward = (1.0 + 0.5 * math.cos(0.7), -2.0 + 0.5 * math.sin(0.7), 0.7)
    nearer = project_anchors(anchors, forward, 228.5, principal, 320)
    np.testing.assert_allclose(nearer[0, 3], 110.0 * depth / (depth - 0.5))
    behind = project_anchors(anchors, (1.0, -2.0, 0.7 + math.pi), 228.5, principal, 320)
    assert (behind[:, 0] == -640.0).all()  # out of any view
    walking = person_anchors(boxes[:1], np.array([-5.0]), pose, 228.5, principal, 1.72, 0.2)
    np.testing.assert_allclose(np.hypot(*walking[0, 2:4]), 5.0 * depth / 228.5)


def test_ego_motion_model_rotation_and_forward_motion():
    principal = (160.0, 120.0)
    box = np.array([[160.0, 120.0, 40.0, 100.0]])
    turned = ego_motion_transform(box, (0.0, 0.0, 0.01), 228.5, principal, 1.72)
    assert turned[0, 0] - 160.0 == pytest.approx(228.5 * 0.01, rel=1e-3)  # f * dyaw
    depth = 228.5 * 1.72 / 100.0
    closer = ego_motion_transform(box, (0.5, 0.0, 0.0), 228.5, principal, 1.72)
    np.testing.assert_allclose(closer[0, 2:], box[0, 2:] * depth / (depth - 0.5))
    assert odometry_delta((1.0, 1.0, math.pi / 2), (1.0, 2.0, math.pi / 2 + 0.1)) == pytest.approx(
        (1.0, 0.0, 0.1)
    )


def test_pursuit_is_high_for_weak_recent_people_and_decays_when_unseen():
    config = TrackerConfig(
        pursuit_lambda=0.6,
        confidence_history=5,
        pursuit_memory=2.0,
        high_score=0.25,
        new_track_score=0.25,
    )
    tracker = Tracker(config)
    for f in range(6):
        frame = render_people(
            [person_box(100 + f, 60), person_box(240, 60)],
            np.array([RED, BLUE]),
            np.array([2.0, 3.0]),
            scores=[0.3, 0.9],
        )
        out = tracker.update(frame.detections, frame.labels, None, frame.image)
    weak, strong = out.tracks[np.argsort(out.tracks["track_id"])]
    assert weak["pursuit"] == pytest.approx((0.6 - 0.3) / 0.6, abs=1e-6)
    assert strong["pursuit"] == 0.0
    np.testing.assert_allclose(tracker.confidence_history(int(weak["track_id"])), [0.3] * 5)
    for _ in range(10):  # the weak person is hidden for one second
        frame = render_people(
            [person_box(240, 60)], np.array([BLUE]), np.array([3.0]), scores=[0.9]
        )
        out = tracker.update(frame.detections, frame.labels, None, frame.image)
    weak = out.tracks[out.tracks["track_id"] == 1][0]
    assert weak["state"] == TRACK_LOST
    assert weak["pursuit"] == pytest.approx(0.5 * math.exp(-1.0 / 2.0), abs=1e-6)


def test_d_change_cost_tracks_the_crossing_too():
    ids, _ = run(Tracker(TrackerConfig(motion_cost="d_change")), crossing_frames())
    for frame_ids in ids[5:]:
        for person, track_id in frame_ids.items():
            assert track_id == person + 1


def test_iou_on_hand_computed_boxes():
    boxes = np.array([[5, 0, 15, 10.0], [20, 20, 30, 30.0], [0, 0, 0, 10.0]])
    iou = iou_matrix(np.array([[0, 0, 10, 10.0]]), boxes)
    np.testing.assert_allclose(iou, [[50 / 150, 0.0, 0.0]])


def test_amodal_mask_source_and_bad_inputs():
    frames = crossing_frames(12)
    ids, _ = run(Tracker(TrackerConfig(mask_source="amodal")), frames)
    assert ids[-1] == {0: 1, 1: 2}
    tracker = Tracker()
    with pytest.raises(UserError, match="DETECTION_DTYPE"):
        tracker.update(np.zeros(3))
    frame = frames[0]
    with pytest.raises(UserError, match="labels must be"):
        tracker.update(frame.detections, frame.labels.astype(np.int32))
    with pytest.raises(UserError, match="image is"):
        tracker.update(frame.detections, frame.labels, None, frame.image[:10])
    bad = frame.detections.copy()
    bad["index"][0] = 7
    with pytest.raises(UserError, match="no slot"):
        tracker.update(bad, frame.labels, frame.amodal_masks)
    nan = np.zeros(1, DETECTION_DTYPE)
    nan["x_min"] = np.nan
    with pytest.raises(UserError, match="non-finite"):
        tracker.update(nan)
    huge = frame.detections.copy()
    huge["index"][0] = 2**32 - 1  # a byte-swapped or hostile index: no label image holds it
    with pytest.raises(UserError, match="uint16"):
        tracker.update(huge, frame.labels, None, frame.image)


def test_config_from_mapping_names_the_bad_field():
    assert from_dict(TrackerConfig, {"motion_cost": "d_change"}).motion_cost == "d_change"
    with pytest.raises(ConfigError, match="motion_cost"):
        from_dict(TrackerConfig, {"motion_cost": "euclid"})
    with pytest.raises(ConfigError, match="low_score"):
        from_dict(TrackerConfig, {"low_score": 0.9, "high_score": 0.5})


def test_relabel_maps_detections_to_tracks_and_unknown_labels_to_zero():
    labels = np.array([[0, 1, 2, 3, 9, 65535]], np.uint16)
    out = relabel(labels, np.array([0, 1, 2]), [(7, 0), (8, 2)])
    np.testing.assert_array_equal(out, [[0, 7, 0, 8, 0, 0]])
    assert out.dtype == np.uint16


def test_relabel_is_a_clipped_table_look_up_on_any_label_image():
    # Labels in runs (whole 4-pixel words of one label, which the look-up writes at once),
    # mixed words, odd sizes and labels beyond the table.
    rng = np.random.default_rng(3)
    for trial in range(100):
        shape = tuple(rng.integers(1, 30, 2))
        labels = rng.integers(0, 12, shape) * (rng.random(shape) < 0.6)
        if trial % 2:
            labels = np.repeat(labels, 4, axis=1)[:, : shape[1] + trial % 7]
        labels[rng.random(labels.shape) < 0.05] = 40000
        labels = labels.astype(np.uint16)
        indices = rng.permutation(10)
        pairs = [(int(t), row) for row, t in enumerate(rng.integers(1, 60000, 6))]
        table = np.zeros(int(indices.max()) + 3, np.uint16)
        for track_id, row in pairs:
            table[indices[row] + 1] = track_id
        np.testing.assert_array_equal(
            relabel(labels, indices, pairs), np.take(table, labels, mode="clip")
        )


def test_only_lost_tracks_whose_prediction_runs_away_are_dropped():
    mean = np.array([[160.0, 120.0, 40.0, 100.0, 0.0, 0.0, 0.0, 0.0]] * 4)
    mean[1, 0] = mean[2, 0] = 320.0 * 30  # far outside the 320 x 240 view
    mean[3, 1] = np.nan
    cov = np.ones((4, 3, 4))
    state = np.array([TRACK_LOST, TRACK_LOST, TRACK_CONFIRMED, TRACK_LOST])
    age = np.zeros(4, np.int64)
    runaway = _predict_tracks(mean, cov, state, age, 0.05, 0.00625, 2.0, (240, 320))
    np.testing.assert_array_equal(runaway, [False, True, False, True])
    np.testing.assert_array_equal(age, [1, 1, 1, 1])


def test_a_lost_duplicate_is_merged_into_the_older_id_only_when_alike():
    for colour, merged in ((RED, True), (BLUE, False)):
        tracker = Tracker()
        for _ in range(5):
            frame = render_people([person_box(100, 60)], np.array([RED]), np.ones(1))
            tracker.update(frame.detections, frame.labels, None, frame.image)
        tracks = tracker._tracks
        assert len(tracks) == 1
        # A younger track on the same box, seen this frame (as when a cut-off box drifted
        # and a new track formed), while the old one (row 0) is lost.
        frame = render_people([person_box(100, 60)], np.array([colour]), np.ones(1))
        columns = {name: getattr(tracks, name)[[0]].copy() for name in tracks.ARRAYS}
        columns.update(track_id=np.array([2]), age=np.array([2]))
        columns["appearance"] = colour_histogram(frame)[None]
        tracks.extend(tracks.masks[:1], **columns)
        tracks.state[0], tracks.frames_since_seen[0] = TRACK_LOST, 1
        tracker._merge_duplicates()
        live = sorted(tracks.track_id[tracks.state != TRACK_REMOVED].tolist())
        if merged:
            assert live == [1]
            assert tracks.state[0] == TRACK_CONFIRMED and tracks.frames_since_seen[0] == 0
        else:
            assert live == [1, 2]


def colour_histogram(frame):
    """The hue-saturation histogram of the first detection of a synthetic frame."""
    histograms, _ = ColourHistograms((16, 8))(frame.image, frame.labels, [1])
    return histograms[0]


def test_occluded_detections_neither_use_nor_update_appearance():
    tracker = Tracker(TrackerConfig(appearance_min_visible=0.5))
    for f in range(4):
        frame = render_people([person_box(100 + 2 * f, 60)], np.array([RED]), np.ones(1))
        tracker.update(frame.detections, frame.labels, None, frame.image)
    before = tracker._tracks.appearance[0].copy()
    # Now mostly hidden and showing another colour: the match holds, the model is unchanged.
    frame = render_people(
        [person_box(108, 60)], np.array([BLUE]), np.ones(1), occluders=[[60, 60, 160, 160]]
    )
    assert frame.detections["visible_fraction"][0] < 0.5
    out = tracker.update(frame.detections, frame.labels, None, frame.image)
    assert out.tracks["track_id"][0] == 1 and out.tracks["frames_since_seen"][0] == 0
    np.testing.assert_array_equal(tracker._tracks.appearance[0], before)


def test_a_lost_track_that_ran_away_is_dropped():
    tracker = Tracker()
    for _ in range(4):
        frame = render_people(
            [person_box(100, 60), person_box(220, 60)], np.array([RED, BLUE]), np.ones(2)
        )
        tracker.update(frame.detections, frame.labels, None, frame.image)
    empty = render_people(np.zeros((0, 4)), np.zeros((0, 3), np.uint8), np.zeros(0))
    tracker.update(empty.detections, empty.labels, None, empty.image)
    tracks = tracker._tracks
    assert list(tracks.state) == [TRACK_LOST, TRACK_LOST]
    # In the simulator an inconsistent lost box, turned by the ego-motion model, once grew to
    # 1e38 pixels. A prediction 30 image widths away is dropped; 2 widths away is kept (the
    # robot may turn back to that person).
    tracks.mean[0, 0] = 160.0 + 30 * 320.0
    tracks.mean[1, 0] = 160.0 + 2 * 320.0
    out = tracker.update(empty.detections, empty.labels, None, empty.image)
    assert list(out.tracks["track_id"]) == [2]
