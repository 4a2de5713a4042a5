"""The demo's read-back: detection accuracy over time, viewpoints, collisions, goals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from seeknet_core.records import DETECTION_DTYPE, GT_PERSON_DTYPE
from seeknet_ros import demo
from seeknet_ros.bag import Bag
from seeknet_ros.conversions import make_header, records_to_table
from seeknet_ros.record import SplitBagWriter

SECOND = 1_000_000_000


def _people(boxes: dict[int, tuple[float, float, float, float]]) -> np.ndarray:
    rows = np.zeros(len(boxes), GT_PERSON_DTYPE)
    for row, (pid, box) in zip(rows, boxes.items(), strict=True):
        row["person_id"] = pid
        row["x_min"], row["y_min"], row["x_max"], row["y_max"] = box
    return rows


def _detections(boxes: list[tuple[float, float, float, float, float]]) -> np.ndarray:
    rows = np.zeros(len(boxes), DETECTION_DTYPE)
    for i, (row, box) in enumerate(zip(rows, boxes, strict=True)):
        row["x_min"], row["y_min"], row["x_max"], row["y_max"], row["score"] = box
        row["index"] = i
    return rows


def _labels(visible: dict[int, int]) -> np.ndarray:
    """A label image with ``visible[pid]`` pixels of person ``pid`` (value pid + 1)."""
    labels = np.zeros((20, 40), np.uint16)
    flat = labels.reshape(-1)
    start = 0
    for pid, count in visible.items():
        flat[start : start + count] = pid + 1
        start += count
    return labels


def test_accuracy_follows_the_targets_of_the_first_frame():
    a, b, c = (0, 0, 10, 30), (20, 0, 30, 30), (50, 0, 60, 30)
    people = _people({0: a, 1: b, 2: c})
    # Person 2 has too few visible pixels in the first frame: not a target.
    first = {"people": people, "instances": _labels({0: 30, 1: 20, 2: 5}),
             "detections": _detections([(*a, 0.4)])}  # fmt: skip
    later = {"people": people, "instances": _labels({0: 30, 1: 30, 2: 30}),
             "detections": _detections([(*a, 0.9), (*b, 0.7), (*c, 0.8)])}  # fmt: skip
    missed = {"people": people, "instances": _labels({0: 30}),
              "detections": _detections([(40, 40, 45, 45, 0.9)])}  # fmt: skip
    frames = {0: first, SECOND: later, 3 * SECOND: missed}
    accuracy, targets, per_frame = demo.accuracy_over_time(frames)
    assert sorted(targets.tolist()) == [0, 1]
    assert accuracy == {0.0: 0.5, 1.0: 1.0, 3.0: 0.0}
    np.testing.assert_allclose(per_frame[0][1], [0.4, np.nan])
    np.testing.assert_allclose(per_frame[1][1], [0.9, 0.7])


def test_no_frame_near_a_horizon_is_not_a_number():
    people = _people({0: (0, 0, 10, 30)})
    frame = {"people": people, "instances": _labels({0: 30}),
             "detections": _detections([(0, 0, 10, 30, 0.9)])}  # fmt: skip
    accuracy, _, _ = demo.accuracy_over_time({0: frame})
    assert accuracy == {0.0: 1.0, 1.0: None, 3.0: None}


def test_viewpoints_every_second_with_mean_confidence():
    trajectory = np.array([[t * 0.5, t, 0.0] for t in range(8)], np.float64)  # 0 .. 3.5 s
    per_frame = [(int(t * 0.5 * SECOND), np.array([0.2 * t, np.nan])) for t in range(8)]
    points, confidences = demo._viewpoints(trajectory, per_frame)
    np.testing.assert_allclose(points[:, 0], [0, 2, 4, 6])
    np.testing.assert_allclose(confidences, [0.0, 0.4, 0.8, 1.2])


def test_collisions_count_runs_of_contact_steps(tmp_path):
    writer = SplitBagWriter(tmp_path / "c", 0, 0)
    writer.add_topic("/robot_0/collisions", "sensor_msgs/msg/PointCloud2", [])
    for t in (1.0, 1.05, 1.1, 4.0, 4.05, 9.0):  # three separate contacts
        msg = records_to_table(np.zeros(1, DETECTION_DTYPE), make_header(t, "map"))
        writer.write("/robot_0/collisions", int(t * SECOND), serialize_message(msg))
    writer.close()
    with Bag(tmp_path / "c") as bag:
        assert demo.count_collisions(bag, "/robot_0/collisions") == 3
        assert demo.count_collisions(bag, "/robot_1/collisions") == 0


def test_a_robot_that_rolls_on_past_the_arrival_radius_still_reached_its_goal(tmp_path):
    """The monitor stops the demo on arrival; the simulator runs on until it is shut down, so
    the last recorded pose can lie just outside the radius (it once printed "goal reached:
    no" right after "every robot reached its goal")."""
    from nav_msgs.msg import Odometry

    writer = SplitBagWriter(tmp_path / "g", 0, 0)
    writer.add_topic("/robot_0/ground_truth/odom", "nav_msgs/msg/Odometry", [])
    for step, x in enumerate([0.0, 1.0, 2.0, 2.6, 3.6]):  # goal (3, 0), radius 0.5: past it
        msg = Odometry(header=make_header(10.0 + step, "map"))
        msg.pose.pose.position.x = x
        writer.write("/robot_0/ground_truth/odom", (10 + step) * SECOND, serialize_message(msg))
    writer.close()
    (robot,) = demo.summarize(tmp_path / "g", [(3.0, 0.0)], 0.5).robots
    assert robot.arrival == pytest.approx(13.0) and robot.final_distance == pytest.approx(0.6)
    writer = SplitBagWriter(tmp_path / "n", 0, 0)
    writer.add_topic("/robot_0/ground_truth/odom", "nav_msgs/msg/Odometry", [])
    writer.write("/robot_0/ground_truth/odom", SECOND, serialize_message(Odometry()))
    writer.close()
    (robot,) = demo.summarize(tmp_path / "n", [(3.0, 0.0)], 0.5).robots
    assert robot.arrival is None and "goal reached: no" in demo.format_summary(
        demo.DemoSummary(robots=[robot]), {}
    )


def test_arrival_is_sim_time_since_the_simulation_started_for_every_robot(tmp_path):
    """Not since each robot's first recorded odometry: the recorder joins the simulation late,
    and one robot's first message may be recorded later than another's."""
    from nav_msgs.msg import Odometry

    writer = SplitBagWriter(tmp_path / "two", 0, 0)
    for index, first in enumerate((1.5, 4.0)):
        topic = f"/robot_{index}/ground_truth/odom"
        writer.add_topic(topic, "nav_msgs/msg/Odometry", [])
        for step, x in enumerate([0.0, 1.0, 2.0, 3.0]):  # at the goal (3, 0) on the 4th pose
            msg = Odometry(header=make_header(first + step, "map"))
            msg.pose.pose.position.x = x
            writer.write(topic, int((first + step) * SECOND), serialize_message(msg))
    writer.close()
    summary = demo.summarize(tmp_path / "two", [(3.0, 0.0), (3.0, 0.0)], 0.5)
    assert [robot.arrival for robot in summary.robots] == pytest.approx([4.5, 7.0])
    assert "goal reached: yes, after 4.5 s of sim time" in demo.format_summary(summary, {})


def test_goals_in_the_odometry_frame_of_the_start_pose():
    from sim_bridge.world import World

    world = World.from_scenario(1, seed=0, n_robots=1)
    robot = world.robots[0]
    (goal,) = demo.scenario_goals(1, 0, 1)
    x, y, theta = robot.pose
    dx, dy = goal.odom_xy
    back = (x + dx * math.cos(theta) - dy * math.sin(theta),
            y + dx * math.sin(theta) + dy * math.cos(theta))  # fmt: skip
    assert back == pytest.approx(goal.map_xy)
    assert goal.map_xy == pytest.approx(tuple(robot.goal))
    msg = demo.goal_pose_message(goal, 0)
    assert msg.header.frame_id == "robot_0/odom" and msg.pose.position.x == dx


def test_checkpoint_params_need_existing_files(tmp_path):
    from seeknet_core.errors import UserError

    with pytest.raises(UserError, match="no such checkpoint"):
        demo.checkpoint_params(tmp_path / "none.pt", None)
    (tmp_path / "s.pt").write_bytes(b"x")
    params = demo.checkpoint_params(tmp_path / "s.pt", None)
    assert params == {"seeknet_segmentation": {"checkpoint": str((tmp_path / "s.pt").resolve())}}


def test_demo_description_has_a_recorder_and_the_scenario(tmp_path):
    description, _ = demo.demo_description(2, 3, 7, tmp_path / "bag", ["seeknet_policy"])
    names = [n.name for n in description.nodes]
    assert "robot_1/segmentation" in names and "record" == names[-1]
    assert not any(n.executable == "seeknet_policy" for n in description.nodes)
    sim = next(n for n in description.nodes if n.executable == "seeknet_sim")
    assert sim.params["scenario"] == 3 and sim.params["seed"] == 7 and sim.params["robots"] == 2
