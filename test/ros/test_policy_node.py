"""The policy node in-process: scan, odometry, goal, tracks and masks in -> Twist out."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, LaserScan, PointCloud2

from seeknet_core.policy.network import PolicyConfig, build_policy, save_policy
from seeknet_core.records import TRACK_CONFIRMED, TRACK_DTYPE
from seeknet_ros import conversions
from seeknet_ros.policy_node import PolicyNode

POLICY_YAML = Path(__file__).resolve().parents[2] / "config" / "policy.yaml"
BEAMS = 181
ANGLE_MIN, INCREMENT = -math.pi / 2, math.pi / 180
H, W = 48, 64


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    config = PolicyConfig(mask_size=16, human_channels=(4, 4, 4, 4), scan_beams=32)
    path = tmp_path_factory.mktemp("policy") / "tiny_policy.pt"
    save_policy(build_policy(config), config, path, {"note": "untrained, for tests"})
    return path


class Probe:
    def __init__(self, context) -> None:
        self.node = rclpy.create_node("policy_test_probe", context=context)
        sensor = qos_profile_sensor_data
        self.scan = self.node.create_publisher(LaserScan, "scan", sensor)
        self.odom = self.node.create_publisher(Odometry, "odom", 10)
        self.goal = self.node.create_publisher(PoseStamped, "goal_pose", 10)
        self.tracks = self.node.create_publisher(PointCloud2, "seeknet/tracks", sensor)
        self.labels = self.node.create_publisher(Image, "seeknet/track_labels", sensor)
        self.masks = self.node.create_publisher(Image, "seeknet/amodal_masks", sensor)
        self.twists: list[Twist] = []
        self.node.create_subscription(Twist, "cmd_vel", self.twists.append, 10)

    def send_state(self, range_ahead: float = 5.0, stamp: float | None = None) -> None:
        stamp = time.time() if stamp is None else stamp  # the node's clock: fresh data
        header = conversions.make_header(stamp, "robot_0/laser")
        ranges = np.full(BEAMS, 5.0, np.float32)
        ranges[85:96] = range_ahead
        self.scan.publish(conversions.array_to_scan(ranges, header, ANGLE_MIN, INCREMENT,
                                                    0.05, 6.0))  # fmt: skip
        self.odom.publish(conversions.pose_velocity_to_odometry(
            [0.0, 0.0, 0.0], [0.0, 0.0], conversions.make_header(stamp, "robot_0/odom"),
            "robot_0/base_link"))  # fmt: skip

    def send_goal(self, x: float = 4.0, y: float = 0.0, frame: str = "robot_0/odom") -> None:
        msg = PoseStamped(header=conversions.make_header(0.0, frame))
        msg.pose = conversions.array_to_pose([x, y, 0.0])
        self.goal.publish(msg)

    def send_frame(self, stamp: float | None = None, labels_encoding: str = "mono16") -> None:
        stamp = time.time() if stamp is None else stamp
        header = conversions.make_header(stamp, "robot_0/camera_optical")
        tracks = np.zeros(2, TRACK_DTYPE)
        tracks["track_id"] = [3, 7]
        tracks["score"] = [0.9, 0.3]  # track 7 is the weak detection
        tracks["pursuit"] = [0.1, 0.8]
        tracks["state"] = TRACK_CONFIRMED
        tracks["detection_index"] = [0, 1]
        tracks["x_min"], tracks["x_max"] = [4, 28], [14, 38]  # amodal boxes, pixels
        tracks["y_min"], tracks["y_max"] = [8, 10], [32, 44]
        labels = np.zeros((H, W), np.uint16)
        labels[10:30, 5:12] = 3
        labels[12:40, 30:36] = 7
        masks = np.zeros((2, H, W), bool)
        masks[0, 8:32, 4:14] = True
        masks[1, 10:44, 28:38] = True
        self.tracks.publish(conversions.records_to_table(tracks, header))
        if labels_encoding == "mono16":
            self.labels.publish(conversions.labels_to_image(labels, header))
        else:
            self.labels.publish(conversions.array_to_image(labels.astype(np.uint8), header,
                                                           labels_encoding))  # fmt: skip
        self.masks.publish(conversions.masks_to_image(masks, header))


def make_node(context, checkpoint, **params) -> PolicyNode:
    overrides = [Parameter("checkpoint", value=str(checkpoint)), Parameter("rate", value=20.0)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    node = PolicyNode(context=context, parameter_overrides=overrides)
    assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    node.trigger_activate()
    return node


def spin_fresh(executor, spin, probe, condition, timeout=10.0, frame=True):
    """Keep the inputs fresh (as a running robot would) until ``condition`` holds."""

    def tick():
        probe.send_state()
        if frame:
            probe.send_frame()
        for _ in range(8):  # drain the callbacks of the messages just sent
            executor.spin_once(timeout_sec=0.01)
        return condition()

    return spin(executor, tick, timeout)


def test_scan_and_masks_in_twist_out(ros_context, executor, spin, checkpoint):
    node = make_node(ros_context, checkpoint)
    probe = Probe(ros_context)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: node.runtime is not None and probe.goal.get_subscription_count())
    probe.send_goal()
    assert spin_fresh(executor, spin, probe, lambda: "tracks" in node.runtime.received)
    probe.twists.clear()
    assert spin_fresh(executor, spin, probe, lambda: len(probe.twists) >= 3)
    twist = probe.twists[-1]
    assert node.last_reason in ("ok", "clamped", "obstacle")  # the policy's own command
    assert math.isfinite(twist.linear.x) and 0.0 <= twist.linear.x <= 1.0
    assert -1.0 <= twist.angular.z <= 1.0
    assert node.runtime.target == 7  # the weakly detected track with the highest pursuit
    masks = node.runtime.history.masks(0, np.array([7]))
    assert masks[0].any() and masks[1].any()  # visible and amodal mask of track 7
    # Perception dies (scan and odometry keep coming): the watchdog stops the robot.
    assert spin_fresh(executor, spin, probe, lambda: node.last_reason.startswith("stale"),
                      frame=False)  # fmt: skip
    probe.twists.clear()
    assert spin_fresh(executor, spin, probe, lambda: len(probe.twists) >= 2, frame=False)
    assert (probe.twists[-1].linear.x, probe.twists[-1].angular.z) == (0.0, 0.0)


def test_each_complete_frame_is_commanded_at_once(ros_context, executor, spin, checkpoint):
    # A 0.1 Hz watchdog cannot fire within the test: every command comes from a frame.
    node = make_node(ros_context, checkpoint, rate=0.1)
    probe = Probe(ros_context)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.goal.get_subscription_count() > 0)
    probe.send_goal()
    probe.send_state()  # the goal waits for odometry to name its frame
    assert spin(executor, lambda: node.runtime.goal is not None)
    base = time.time()
    for k, stamp in enumerate([base, base + 0.1, base + 0.2]):
        probe.send_state(stamp=stamp)
        assert spin(executor, lambda: "odom" in node.runtime.received)
        probe.send_frame(stamp=stamp)
        assert spin(executor, lambda k=k: len(probe.twists) == k + 1)
    probe.send_frame(stamp=base + 0.1)  # a late copy of a frame already used: no command
    assert not spin(executor, lambda: len(probe.twists) > 3, timeout=0.5)
    assert node.counts["watchdog_commands"] == 0
    assert node.counts["commands"] == 3


def test_goal_sent_before_activation_is_kept_until_odometry_names_its_frame(
    ros_context, executor, spin, checkpoint
):
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    sender = rclpy.create_node("policy_test_goal_sender", context=ros_context)
    executor.add_node(sender)
    goal = PoseStamped(header=conversions.make_header(0.0, "robot_0/odom"))
    goal.pose = conversions.array_to_pose([2.5, -1.0, 0.0])
    sender.create_publisher(PoseStamped, "goal_pose", latched).publish(goal)
    executor.spin_once(timeout_sec=0.05)
    node = make_node(ros_context, checkpoint)  # subscribes only now
    executor.add_node(node)
    assert spin(executor, lambda: "goal" in node._held)
    assert node.runtime.goal is None
    probe = Probe(ros_context)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.odom.get_subscription_count() > 0)
    probe.send_state()
    assert spin(executor, lambda: node.runtime.goal is not None)
    np.testing.assert_allclose(node.runtime.goal, [2.5, -1.0])


def test_a_goal_or_map_in_another_frame_is_dropped(ros_context, executor, spin, checkpoint):
    from nav_msgs.msg import OccupancyGrid

    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)  # fmt: skip
    node = make_node(ros_context, checkpoint)
    probe = Probe(ros_context)
    maps = probe.node.create_publisher(OccupancyGrid, "map", latched)  # as the map subscription
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.goal.get_subscription_count() > 0)
    probe.send_state()
    assert spin(executor, lambda: node._odom_frame == "robot_0/odom")
    probe.send_goal(2.0, 1.0, frame="map")  # RViz's usual frame: no tf here to bring it over
    wrong = _walled_map(np.zeros(3))
    wrong.header.frame_id = "map"
    maps.publish(wrong)
    assert spin(executor, lambda: node.counts["wrong_frame"] == 2)
    assert node.runtime.goal is None and not node.runtime.has_map
    probe.send_goal(2.0, 1.0, frame="")  # no frame: taken as the odometry's
    assert spin(executor, lambda: node.runtime.goal is not None)
    np.testing.assert_allclose(node.runtime.goal, [2.0, 1.0])
    maps.publish(_walled_map(np.zeros(3)))
    assert spin(executor, lambda: node.runtime.has_map)
    assert node.counts["wrong_frame"] == 2 and node.counts["malformed"] == 0


def test_params_file_applies_in_a_namespace(ros_context, tmp_path):
    text = POLICY_YAML.read_text()
    assert "rate: 10.0" in text
    params = tmp_path / "policy.yaml"
    params.write_text(text.replace("rate: 10.0", "rate: 7.0"))  # same key, a visible value
    node = PolicyNode(
        context=ros_context,
        namespace="/robot_0",
        cli_args=["--ros-args", "--params-file", str(params)],
    )
    try:
        assert node.get_fully_qualified_name() == "/robot_0/seeknet_policy"
        assert node.get_parameter("rate").value == 7.0
    finally:
        node.destroy_node()


def test_obstacle_ahead_and_stale_inputs_stop_the_robot(ros_context, executor, spin,
                                                        checkpoint):  # fmt: skip
    node = make_node(ros_context, checkpoint, controller="shortest_path")
    probe = Probe(ros_context)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.goal.get_subscription_count() > 0)
    probe.send_goal(4.0, 0.0)  # straight ahead through free space
    assert spin_fresh(executor, spin, probe, lambda: any(t.linear.x > 0.1 for t in probe.twists),
                      frame=False)  # fmt: skip

    def blocked():
        probe.send_state(range_ahead=0.2)
        for _ in range(4):
            executor.spin_once(timeout_sec=0.01)
        return True

    # An obstacle 0.2 m ahead: no forward motion (the safety layer, or the baseline's own
    # brake before it; the core tests cover the safety layer alone).
    assert spin(executor, lambda: blocked() and node.runtime.scan[0][90] < 0.3, timeout=10.0)
    probe.twists.clear()
    assert spin(executor, lambda: blocked() and len(probe.twists) >= 3, timeout=10.0)
    assert all(t.linear.x == 0.0 for t in probe.twists[1:])
    # Inputs stop arriving: after stale_after (0.5 s) the command is zero.
    assert spin(executor, lambda: node.last_reason.startswith("stale"), timeout=10.0)
    probe.twists.clear()
    assert spin(executor, lambda: len(probe.twists) >= 2, timeout=10.0)
    assert (probe.twists[-1].linear.x, probe.twists[-1].angular.z) == (0.0, 0.0)


def test_nan_scan_gives_zero_and_malformed_labels_are_dropped(ros_context, executor, spin,
                                                              checkpoint):  # fmt: skip
    node = make_node(ros_context, checkpoint, controller="shortest_path")
    probe = Probe(ros_context)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.goal.get_subscription_count() > 0)
    probe.send_goal()

    def nan_scan():
        header = conversions.make_header(1.0, "robot_0/laser")
        ranges = np.full(BEAMS, 5.0, np.float32)
        ranges[3] = np.nan
        probe.scan.publish(conversions.array_to_scan(ranges, header, ANGLE_MIN, INCREMENT,
                                                     0.05, 6.0))  # fmt: skip
        probe.send_frame(labels_encoding="mono8")
        probe.odom.publish(conversions.pose_velocity_to_odometry(
            [0.0, 0.0, 0.0], [0.0, 0.0], conversions.make_header(1.0, "robot_0/odom"),
            "robot_0/base_link"))  # fmt: skip
        for _ in range(8):
            executor.spin_once(timeout_sec=0.01)
        return node.last_reason == "non-finite" and node.counts["malformed"] > 0

    assert spin(executor, nan_scan, timeout=10.0)
    probe.twists.clear()
    assert spin(executor, lambda: nan_scan() and len(probe.twists) >= 2, timeout=10.0)
    assert (probe.twists[-1].linear.x, probe.twists[-1].angular.z) == (0.0, 0.0)


def test_hostile_inputs_neither_kill_the_node_nor_move_the_robot(ros_context, executor, spin,
                                                                 checkpoint):  # fmt: skip
    node = make_node(ros_context, checkpoint)  # the learned policy: NaN must not reach it
    probe = Probe(ros_context)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.goal.get_subscription_count() > 0)
    probe.send_goal()
    assert spin_fresh(executor, spin, probe, lambda: node.last_reason in ("ok", "clamped"))

    def send(range_ahead=5.0, x=0.0, beams=BEAMS, frame_stamp=None):
        stamp = node._now()
        header = conversions.make_header(stamp, "robot_0/laser")
        ranges = np.full(beams, 5.0, np.float32)
        ranges[beams // 2 - 5 : beams // 2 + 6] = range_ahead
        increment = INCREMENT if beams > 1 else 0.0
        probe.scan.publish(conversions.array_to_scan(
            ranges, header, ANGLE_MIN, increment, 0.05, 6.0))  # fmt: skip
        probe.odom.publish(conversions.pose_velocity_to_odometry(
            [x, 0.0, 0.0], [0.0, 0.0], conversions.make_header(stamp, "robot_0/odom"),
            "robot_0/base_link"))  # fmt: skip
        probe.send_frame(stamp=stamp if frame_stamp is None else frame_stamp)
        for _ in range(8):
            executor.spin_once(timeout_sec=0.01)
        return True

    # REP-117's -inf (closer than range_min) straight ahead: an obstacle, no forward motion.
    assert spin(executor, lambda: send(range_ahead=-math.inf) and node.last_reason == "obstacle")
    probe.twists.clear()
    assert spin(executor, lambda: send(range_ahead=-math.inf) and len(probe.twists) >= 3)
    assert all(t.linear.x == 0.0 and math.isfinite(t.angular.z) for t in probe.twists)
    # A NaN odometry position and a one-beam scan: dropped; the robot stops once the good
    # inputs are stale.
    malformed = node.counts["malformed"]
    assert spin(executor, lambda: send(x=math.nan, beams=1)
                and node.last_reason.startswith("stale"))  # fmt: skip
    assert node.counts["malformed"] >= malformed + 2
    probe.twists.clear()
    assert spin(executor, lambda: send(x=math.nan, beams=1) and len(probe.twists) >= 2)
    assert all((t.linear.x, t.angular.z) == (0.0, 0.0) for t in probe.twists)
    # A paused camera re-sending one frame: its parts are late, but no jump back.
    resent = node._now()
    for _ in range(15):
        send(frame_stamp=resent)
    assert node.counts["restarts"] == 0 and node.counts["dropped_frames"] >= 30
    # Good inputs again, after one frame stamped far in the future: the node starts over.
    assert spin(executor, lambda: send(frame_stamp=node._now() + 1e6))
    assert spin(executor, lambda: send() and node.counts["restarts"] == 1, timeout=20.0)
    assert spin(executor, lambda: send() and node.last_reason in ("ok", "clamped"))


def test_parameters_change_only_while_unconfigured(ros_context, checkpoint):
    node = make_node(ros_context, checkpoint)  # configured and active
    try:
        refused = node.set_parameters([Parameter("confidence_threshold", value=0.4)])[0]
        assert not refused.successful and "configure again" in refused.reason
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        invalid = node.set_parameters([Parameter("safety.stale_after", value=-1.0)])[0]
        assert not invalid.successful and "stale_after" in invalid.reason
        assert node.set_parameters([Parameter("confidence_threshold", value=0.4)])[0].successful
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.runtime.config.confidence_threshold == 0.4
    finally:
        node.destroy_node()


def test_missing_checkpoint_fails_configure(ros_context, tmp_path):
    node = PolicyNode(
        context=ros_context,
        parameter_overrides=[Parameter("checkpoint", value=str(tmp_path / "x.pt"))],
    )
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
    node.destroy_node()


def _walled_map(origin: np.ndarray):
    """An OccupancyGrid (8 x 8 m, 0.1 m) whose frame sits at ``origin`` (x, y, yaw) in odom:
    a wall at odom x = 2 m from y = -1 m upward, so the way to a goal at (4, 0) dips below."""
    from nav_msgs.msg import OccupancyGrid

    n, res = 80, 0.1
    centres = (np.arange(n) + 0.5) * res
    gx, gy = np.meshgrid(centres, centres)  # [row, col]: y then x in the grid frame
    c, s = math.cos(origin[2]), math.sin(origin[2])
    ox, oy = origin[0] + c * gx - s * gy, origin[1] + s * gx + c * gy
    occupied = (np.abs(ox - 2.0) < 0.1) & (oy > -1.0)
    msg = OccupancyGrid(header=conversions.make_header(0.0, "robot_0/odom"))
    msg.info.resolution = res
    msg.info.width = msg.info.height = n
    msg.info.origin = conversions.array_to_pose(origin)
    msg.data = np.where(occupied, 100, 0).astype(np.int8).reshape(-1).tolist()
    return msg


def test_map_turns_the_goal_input_into_the_subgoal_around_a_wall(ros_context, executor, spin,
                                                                 checkpoint):  # fmt: skip
    from nav_msgs.msg import OccupancyGrid

    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)  # fmt: skip
    probe = Probe(ros_context)
    maps = probe.node.create_publisher(OccupancyGrid, "map", latched)
    maps.publish(_walled_map(np.array([-3.0, -4.0, 0.3])))  # before the node exists
    node = make_node(ros_context, checkpoint)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: "map" in node._held)  # until odometry names its frame
    assert spin(executor, lambda: probe.goal.get_subscription_count() > 0)
    probe.send_state()
    assert spin(executor, lambda: node.runtime.has_map)
    probe.send_goal(4.0, 0.0)
    assert spin_fresh(executor, spin, probe, lambda: len(probe.twists) >= 2)
    state = node.runtime.state()
    # Robot at the odom origin facing +x: the subgoal dips to the right (toward the gap)
    # and the remaining path is longer than the 4 m straight line.
    assert state[3] < -0.05 and state[4] > 0.45
    np.testing.assert_allclose(state[5:8], [0.4, 0.0, 0.4], atol=1e-5)  # goal, straight
    # Without a map the subgoal lies on the straight line.
    plain = make_node(ros_context, checkpoint)
    plain.runtime.on_odom(np.zeros(3), np.zeros(2), 0.0)
    plain.runtime.on_goal(np.array([4.0, 0.0]), 0.0)
    assert not plain.runtime.has_map
    np.testing.assert_allclose(plain.runtime.state()[2:5], [0.25, 0.0, 0.4], atol=1e-6)
    plain.destroy_node()


def test_camera_info_places_the_tracked_people_for_the_controllers(ros_context, executor, spin,
                                                                   checkpoint):  # fmt: skip
    node = make_node(ros_context, checkpoint)
    probe = Probe(ros_context)
    infos = probe.node.create_publisher(CameraInfo, "camera/camera_info", 10)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: infos.get_subscription_count() > 0)
    probe.send_goal()
    assert spin_fresh(executor, spin, probe, lambda: "tracks" in node.runtime.received)
    assert len(node.runtime.context(node._now()).people_xy) == 0  # no intrinsics: nobody
    header = conversions.make_header(1.0, "robot_0/camera_optical")
    uncalibrated = CameraInfo(header=header, width=W, height=H)  # K all zero
    infos.publish(uncalibrated)
    assert spin(executor, lambda: node.counts["malformed"] > 0)
    assert node.runtime.K is None
    K = np.array([[45.7, 0.0, W / 2], [0.0, 45.7, H / 2], [0.0, 0.0, 1.0]])
    infos.publish(conversions.camera_info_from_K(K, W, H, header))
    assert spin(executor, lambda: node.runtime.K is not None)

    def new_frame() -> bool:  # each call a new, current stamp
        probe.send_state()
        probe.send_frame()
        for _ in range(8):
            executor.spin_once(timeout_sec=0.01)
        return len(node.runtime.context(node._now()).people_xy) == 2

    assert spin(executor, new_frame, 10.0)
    people = node.runtime.context(node._now()).people_xy
    # Box heights 24 and 34 px: depths 45.7 * 1.72 / h = 3.3 m and 2.3 m, ahead of the robot
    # at the origin (the scan's 5 m returns disagree, so the box heights place them).
    np.testing.assert_allclose(np.sort(people[:, 0]), [2.31, 3.28], atol=0.05)


def test_a_frame_is_as_old_as_its_stamp(ros_context, executor, spin, checkpoint):
    # A node that gets to a frame late must not take its tracks for fresh: their age counts
    # from the camera stamp (here the node's clock is the wall clock).
    node = make_node(ros_context, checkpoint)
    probe = Probe(ros_context)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin(executor, lambda: probe.goal.get_subscription_count() > 0)
    probe.send_goal()

    def frame_at(age: float):
        stamp = node._now() - age
        probe.send_state(stamp=stamp)
        probe.send_frame(stamp=stamp)
        for _ in range(8):
            executor.spin_once(timeout_sec=0.01)
        return node.last_reason

    assert spin(executor, lambda: frame_at(1.0) == "stale:tracks", 10.0)
    assert "tracks" in node.runtime.received  # used, but 1 s old on arrival
    assert node.runtime.ages(node._now())["tracks"] >= 1.0
    assert spin(executor, lambda: frame_at(0.0) not in ("", "no goal", "stale:tracks"), 10.0)
