"""``seeknet_sim``: the simulator on ROS 2, any number of robots, stamped in simulated time.

One plain rclpy node. Each step it calls ``World.step`` with the latest command of every robot,
publishes ``/clock`` and the robots' sensors through ``seeknet_ros.conversions``, and nothing
else: the dynamics, sensors and ground truth are the ROS-free ``sim_bridge`` core.

Topics, per robot ``i`` under the namespace ``robot_i/`` (see docs/ros_interface.md):

- publishes ``scan`` (sensor_msgs/LaserScan, sensor-data QoS, frame ``robot_i/laser``),
  ``camera/image_raw`` (sensor_msgs/Image rgb8, reliable depth 5, ``robot_i/camera_optical``),
  ``camera/camera_info`` (sensor_msgs/CameraInfo), ``odom`` (nav_msgs/Odometry in
  ``robot_i/odom``, child ``robot_i/base_link``), ``ground_truth/odom`` (pose in ``map``),
  ``ground_truth/instances`` (Image mono16, person id + 1), ``ground_truth/people``
  (PointCloud2 table of ``GT_PERSON_DTYPE``), ``ground_truth/amodal_masks`` (Image mono8 mask
  stack in ``ground_truth/people`` row order, only while subscribed) and ``collisions``
  (PointCloud2 table of ``COLLISION_DTYPE``, only on steps with contacts) and ``map``
  (nav_msgs/OccupancyGrid of the walls and obstacles, people left out, 0.1 m cells, 100 =
  occupied; in ``robot_i/odom``, reliable and transient-local so a late subscriber gets it;
  published at start and at each reset);
- subscribes ``cmd_vel`` (geometry_msgs/Twist: v = linear.x, w = angular.z), with a watchdog:
  a robot without a command for ``sim.watchdog_timeout`` sim seconds is stopped. A NaN or
  infinite command is logged and dropped.

Global: publishes ``/clock`` (rosgraph_msgs/Clock); services ``~/reset`` (std_srvs/Trigger:
rebuild the episode from the ``scenario`` and ``seed`` parameters) and ``~/step``
(std_srvs/Trigger: advance one step, lock-step mode only).

Parameters: the fields of ``SimNodeConfig`` (``scenario``, ``seed``, ``robots``,
``world_file``, ``mode``, ``real_time_factor``, ``scan_rate``, ``camera_rate``,
``ground_truth``) and of ``sim_bridge.config.SimConfig`` under ``sim.`` (``sim.dt``,
``sim.lidar.beams``, ...), each declared with its help string as description. Only
``scenario`` and ``seed`` may change at run time (applied at the next reset).

Time: simulated seconds since the node started, monotonic across resets (a reset does not
rewind ``/clock``). Every message is stamped with the simulated time of the step it shows.
The node paces itself on a steady wall clock, never on its own ``/clock``.
"""

from __future__ import annotations

import math
import os
import re
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import rclpy
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, LaserScan, PointCloud2
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from seeknet_core.config import ConfigError, help_field
from seeknet_core.errors import UserError
from seeknet_core.policy.planning import GridMap
from seeknet_core.records import COLLISION_DTYPE, COLLISION_KINDS
from seeknet_ros import conversions
from seeknet_ros.params import declare_config, read_config
from seeknet_ros.qos import OUTPUT_QOS
from seeknet_ros.spinning import stopping_on_signal
from sim_bridge import lidar
from sim_bridge.config import SimConfig
from sim_bridge.entities import CollisionEvent
from sim_bridge.scenarios import FAMILY_NAMES
from sim_bridge.world import World
from sim_bridge.worldfile import load_world

# collisions: one row per (robot, thing touched) contact of a step, in the map frame.
_RATE_TOLERANCE = 1e-6
_RUNTIME_PARAMETERS = ("scenario", "seed")


@dataclass(frozen=True)
class SimNodeConfig:
    """Settings of the ``seeknet_sim`` node (ROS parameters of the same names)."""

    scenario: int = help_field(1, "scenario family 1..6 (5 and 6 are the held-out test families)")
    seed: int = help_field(
        0, "episode seed used at start and by every reset; -1 = a fresh random seed each time"
    )
    robots: int = help_field(1, "number of robots, in namespaces robot_0/ .. robot_{N-1}/")
    world_file: str = help_field(
        "",
        "world file (YAML scene or scenario reference, sim_bridge/worldfile.py) used instead of "
        "scenario; it must hold `robots` robots; empty = use scenario",
    )
    mode: Literal["realtime", "lockstep"] = help_field(
        "realtime",
        "realtime: step on a wall-clock timer; lockstep: step when every robot's cmd_vel "
        "arrived (or on the ~/step service)",
    )
    real_time_factor: float = help_field(
        1.0,
        "realtime mode: sim seconds per wall second (2 = twice as fast); 0 = as fast as possible",
    )
    scan_rate: float = help_field(10.0, "LaserScan rate, Hz of sim time; must divide 1 / sim.dt")
    camera_rate: float = help_field(
        10.0, "camera image and ground-truth rate, Hz of sim time; must divide 1 / sim.dt"
    )
    ground_truth: bool = help_field(
        True, "publish ground_truth/* topics (instances, people, amodal masks, odom)"
    )
    sim: SimConfig = help_field(SimConfig(), "the simulated world (dt, sensors, crowd)")

    def __post_init__(self) -> None:
        if self.robots < 1:
            raise ValueError(f"robots must be >= 1, got {self.robots}")
        if self.seed < -1:
            raise ValueError(f"seed must be >= 0, or -1 for a new seed per reset, got {self.seed}")
        if self.real_time_factor < 0.0:
            raise ValueError(f"real_time_factor must be >= 0, got {self.real_time_factor}")
        self.steps_per(self.scan_rate, "scan_rate")
        self.steps_per(self.camera_rate, "camera_rate")

    @property
    def physics_rate(self) -> float:
        """World steps per sim second, Hz (``1 / sim.dt``)."""
        return 1.0 / self.sim.dt

    def steps_per(self, rate: float, name: str = "rate") -> int:
        """Physics steps between two messages of a sensor published at ``rate`` Hz."""
        ratio = self.physics_rate / rate if rate > 0.0 else 0.0
        steps = round(ratio)
        if steps < 1 or abs(ratio - steps) > _RATE_TOLERANCE * max(1.0, ratio):
            divisors = [self.physics_rate / k for k in range(1, 6)]
            raise ValueError(
                f"{name} = {rate} Hz must be the physics rate 1 / sim.dt = "
                f"{self.physics_rate:g} Hz divided by a whole number, e.g. "
                + ", ".join(f"{d:g}" for d in divisors)
            )
        return steps


def robot_namespace(index: int) -> str:
    """Namespace and frame prefix of the robot at ``index`` in ``World.robots``."""
    return f"robot_{index}"


def relative_pose(origin: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``pose`` (x, y, yaw in map) expressed in the frame of ``origin`` (both (3,)).

    The odometry frame of a robot is its start pose, so its odometry is the relative pose.
    """
    dx, dy = pose[0] - origin[0], pose[1] - origin[1]
    c, s = math.cos(origin[2]), math.sin(origin[2])
    yaw = math.atan2(math.sin(pose[2] - origin[2]), math.cos(pose[2] - origin[2]))
    return np.array([c * dx + s * dy, -s * dx + c * dy, yaw])


def collision_records(events: Iterable[CollisionEvent]) -> np.ndarray:
    """World collision events as ``COLLISION_DTYPE`` rows."""
    events = list(events)
    records = np.zeros(len(events), COLLISION_DTYPE)
    for row, event in enumerate(events):
        records[row] = (
            event.robot_id,
            COLLISION_KINDS.index(event.kind),
            event.other_id,
            event.position[0],
            event.position[1],
        )
    return records


def unknown_robot_topics(topic_names: Iterable[str], namespace: str, robots: int) -> list[str]:
    """``cmd_vel`` topics in the graph addressed to robots this simulator does not have."""
    prefix = namespace.rstrip("/")
    pattern = re.compile(rf"^{re.escape(prefix)}/robot_(\d+)/cmd_vel$")
    return sorted(
        name
        for name in topic_names
        if (match := pattern.match(name)) is not None and int(match.group(1)) >= robots
    )


class CommandBuffer:
    """The latest command of each robot, its sim-time stamp and the lock-step arrival flags."""

    def __init__(self, robots: int, timeout: float) -> None:
        self.timeout = timeout
        self.commands = np.zeros((robots, 2))
        self.received_at = np.full(robots, -np.inf)
        self.arrived = np.zeros(robots, dtype=bool)

    def put(self, index: int, action: np.ndarray, now: float) -> None:
        """Store robot ``index``'s ``[v, w]`` received at sim time ``now`` (seconds)."""
        self.commands[index] = action
        self.received_at[index] = now
        self.arrived[index] = True

    def expired(self, now: float) -> np.ndarray:
        """(N,) bool: robots whose last command is older than the watchdog timeout."""
        return now - self.received_at > self.timeout + 1e-9

    def actions(self, now: float) -> np.ndarray:
        """(N, 2) commands to apply at sim time ``now``; expired ones are zero (stop)."""
        return np.where(self.expired(now)[:, None], 0.0, self.commands)

    def all_arrived(self) -> bool:
        """True once every robot sent a command since the last step (lock-step)."""
        return bool(self.arrived.all())

    def clear(self) -> None:
        """Start waiting for the next step's commands."""
        self.arrived[:] = False


class _RobotIO:
    """Publishers and the subscription of one robot (names relative to ``robot_i/``)."""

    def __init__(self, node: SimNode, index: int, config: SimNodeConfig) -> None:
        ns = robot_namespace(index)
        reliable = QoSProfile(depth=10)
        self.frames = {
            name: f"{ns}/{name}" for name in ("odom", "base_link", "laser", "camera_optical")
        }
        self.scan = node.create_publisher(LaserScan, f"{ns}/scan", qos_profile_sensor_data)
        self.odom = node.create_publisher(Odometry, f"{ns}/odom", reliable)
        self.collisions = node.create_publisher(PointCloud2, f"{ns}/collisions", reliable)
        latched = QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.map = node.create_publisher(OccupancyGrid, f"{ns}/map", latched)
        self.image = self.camera_info = None
        if config.sim.camera.enabled:
            # Reliable: a larger camera's images stay whole for reliable subscribers
            # (seeknet_ros.qos); best-effort subscribers accept it too.
            self.image = node.create_publisher(Image, f"{ns}/camera/image_raw", OUTPUT_QOS)
            self.camera_info = node.create_publisher(
                CameraInfo, f"{ns}/camera/camera_info", reliable
            )
        self.gt_odom = self.gt_instances = self.gt_people = self.gt_amodal = None
        if config.ground_truth:
            self.gt_odom = node.create_publisher(Odometry, f"{ns}/ground_truth/odom", reliable)
            if config.sim.camera.enabled:
                self.gt_instances = node.create_publisher(
                    Image, f"{ns}/ground_truth/instances", reliable
                )
                self.gt_people = node.create_publisher(
                    PointCloud2, f"{ns}/ground_truth/people", reliable
                )
                self.gt_amodal = node.create_publisher(
                    Image, f"{ns}/ground_truth/amodal_masks", reliable
                )
        self.cmd_vel = node.create_subscription(
            Twist, f"{ns}/cmd_vel", lambda msg: node.on_cmd_vel(index, msg), reliable
        )


class SimNode(Node):
    """The simulator node; see the module docstring for topics, services and parameters.

    Attributes:
        world: the ``World`` of the current episode.
        config: the ``SimNodeConfig`` read from the parameters at start.
        dropped_commands: count of malformed (NaN/inf) ``cmd_vel`` messages dropped.
        ignored_command_topics: ``cmd_vel`` topics seen in the graph for robots that do not
            exist (each is warned about once).
    """

    def __init__(self, **kwargs: Any) -> None:
        """Declare and read the parameters, build the world; ``kwargs`` go to ``Node``.

        Raises:
            ConfigError, UserError: invalid parameters, scenario or world file.
        """
        super().__init__("seeknet_sim", **kwargs)
        try:
            self._setup()
        except Exception:
            self.destroy_node()  # a node that cannot start leaves nothing behind in the graph
            raise

    def _setup(self) -> None:
        declare_config(self, SimNodeConfig)
        self.config = read_config(self, SimNodeConfig)  # ConfigError names the bad parameter
        cfg = self.config
        self._scan_every = cfg.steps_per(cfg.scan_rate)
        self._camera_every = cfg.steps_per(cfg.camera_rate)
        self._scan_angles = lidar.scan_angles(cfg.sim.lidar)
        self._family = cfg.scenario
        self.world = self._build_world(cfg.scenario, cfg.seed)
        self._time_offset = 0.0  # sim seconds of the episodes before the current one
        self._origins = self._start_poses()
        self.commands = CommandBuffer(cfg.robots, cfg.sim.watchdog_timeout)
        self._stopped = np.ones(cfg.robots, dtype=bool)  # watchdog state, for logging changes
        self.ignored_command_topics: set[str] = set()
        self.dropped_commands = 0

        self._clock_pub = self.create_publisher(ClockMsg, "/clock", QoSProfile(depth=10))
        self._robots = [_RobotIO(self, i, cfg) for i in range(cfg.robots)]
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(Trigger, "~/step", self._on_step)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        wall = Clock(clock_type=ClockType.STEADY_TIME)  # never pace on our own /clock
        if cfg.mode == "realtime":
            period = cfg.sim.dt / cfg.real_time_factor if cfg.real_time_factor > 0 else 0.0
            self.create_timer(period, self.advance, clock=wall)
        self._pace = (time.monotonic(), self.sim_time)
        self.create_timer(2.0, self._housekeeping, clock=wall)
        self._publish_maps()
        self._publish_observations([])
        self.get_logger().info(
            f"{self._episode_summary()}, "
            f"{cfg.robots} robot(s), {cfg.mode} at {cfg.physics_rate:g} Hz physics, "
            f"scan {cfg.scan_rate:g} Hz, camera "
            + (f"{cfg.camera_rate:g} Hz" if cfg.sim.camera.enabled else "off")
        )

    # ------------------------------------------------------------------ world

    def _build_world(self, family: int, seed: int) -> World:
        seed_or_none = None if seed < 0 else seed
        if self.config.world_file:
            spec = load_world(self.config.world_file)  # ConfigError names file and field
            if len(spec.robots) != self.config.robots:
                raise ConfigError(
                    f"{self.config.world_file} holds {len(spec.robots)} robot(s) but robots is "
                    f"{self.config.robots}: set robots:={len(spec.robots)}"
                )
            return World.from_spec(spec, config=self.config.sim, seed=seed_or_none)
        world = World.from_scenario(
            family, seed=seed_or_none, config=self.config.sim, n_robots=self.config.robots
        )
        if len(world.robots) != self.config.robots:
            raise UserError(
                f"scenario {family} made {len(world.robots)} robot(s), "
                f"{self.config.robots} were asked for"
            )
        return world

    def _episode_summary(self) -> str:
        spec = self.world.spec
        if self.config.world_file:
            return f"{spec.name} (world file {self.config.world_file})"
        return f"{spec.name}: scenario {spec.family}, seed {spec.seed}"

    def _start_poses(self) -> np.ndarray:
        return np.array([robot.pose for robot in self.world.robots], dtype=float)

    @property
    def sim_time(self) -> float:
        """Simulated seconds since the node started (monotonic across resets)."""
        return self._time_offset + self.world.time

    def reset(self) -> str:
        """Start a new episode from the ``scenario`` and ``seed`` parameters; returns a summary.

        With a ``world_file`` the scene is the file's every time; the seed drives sensor noise.

        Raises:
            UserError: the scenario cannot be built; the current episode is kept.
        """
        family = int(self.get_parameter("scenario").value)
        seed = int(self.get_parameter("seed").value)
        elapsed = self.world.time
        if family != self._family and not self.config.world_file:
            self.world = self._build_world(family, seed)
            self._family = family
        else:
            self.world.reset(None if seed < 0 else seed)
        self._time_offset += elapsed
        self._origins = self._start_poses()
        self.commands = CommandBuffer(self.config.robots, self.config.sim.watchdog_timeout)
        self._publish_maps()
        self._publish_observations([])
        return self._episode_summary()

    def advance(self) -> None:
        """One physics step with the current commands, then publish what is due."""
        now = self.sim_time
        expired = self.commands.expired(now)
        for index in np.flatnonzero(expired & ~self._stopped):
            self.get_logger().info(
                f"{robot_namespace(index)}: no cmd_vel for "
                f"{self.config.sim.watchdog_timeout:g} s of sim time, stopping"
            )
        self._stopped = expired
        events = self.world.step(self.commands.actions(now), self.config.sim.dt)
        self.commands.clear()
        self._publish_observations(events)

    # ------------------------------------------------------------------ callbacks

    def on_cmd_vel(self, index: int, msg: Twist) -> None:
        """Keep robot ``index``'s command (drop a non-finite one); in lock-step maybe step."""
        try:
            action = conversions.twist_to_action(msg)
        except ValueError as exc:
            self.dropped_commands += 1
            self.get_logger().warning(
                f"{robot_namespace(index)}/cmd_vel dropped: {exc}", throttle_duration_sec=1.0
            )
            return
        self.commands.put(index, action, self.sim_time)
        if self.config.mode == "lockstep" and self.commands.all_arrived():
            self.advance()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        try:
            response.message = self.reset()
            response.success = True
            self.get_logger().info(f"reset: {response.message}")
        except UserError as exc:
            response.success, response.message = False, f"reset failed: {exc}"
            self.get_logger().error(response.message)
        return response

    def _on_step(self, request: Trigger.Request, response: Trigger.Response):
        if self.config.mode != "lockstep":
            response.success = False
            response.message = "~/step works in lockstep mode only (mode is realtime)"
            return response
        self.advance()
        response.success, response.message = True, f"t = {self.sim_time:.3f} s"
        return response

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name not in _RUNTIME_PARAMETERS:
                return SetParametersResult(
                    successful=False,
                    reason=f"{parameter.name} is fixed at start; only "
                    f"{', '.join(_RUNTIME_PARAMETERS)} change at run time (then call ~/reset)",
                )
            if parameter.type_ != Parameter.Type.INTEGER:
                return SetParametersResult(
                    successful=False, reason=f"{parameter.name} must be an integer"
                )
            if parameter.name == "seed" and parameter.value < -1:
                return SetParametersResult(successful=False, reason="seed must be >= -1")
            if parameter.name == "scenario" and parameter.value not in FAMILY_NAMES:
                return SetParametersResult(
                    successful=False,
                    reason=f"unknown scenario {parameter.value}; choose one of {FAMILY_NAMES}",
                )
        return SetParametersResult(successful=True)

    def _housekeeping(self) -> None:
        """Warn about commands for robots that do not exist and about a lagging clock."""
        names = (name for name, _ in self.get_topic_names_and_types())
        for topic in unknown_robot_topics(names, self.get_namespace(), self.config.robots):
            if topic not in self.ignored_command_topics:
                self.ignored_command_topics.add(topic)
                self.get_logger().warning(
                    f"{topic}: no such robot (this simulator has robot_0 .. "
                    f"robot_{self.config.robots - 1}); those commands are ignored"
                )
        wall_now, sim_now = time.monotonic(), self.sim_time
        wall_then, sim_then = self._pace
        self._pace = (wall_now, sim_now)
        target = self.config.real_time_factor
        achieved = (sim_now - sim_then) / max(wall_now - wall_then, 1e-9)
        if self.config.mode == "realtime" and target > 0 and achieved < 0.9 * target:
            self.get_logger().warning(
                f"running at {achieved:.2f}x real time, below the requested {target:g}x",
                throttle_duration_sec=10.0,
            )

    # ------------------------------------------------------------------ publishing

    def _publish_maps(self) -> None:
        """Each robot's latched ``map``: the world's walls and obstacles in its odom frame."""
        grid = GridMap.from_world(self.world)
        header = conversions.make_header(self.sim_time, "")
        for index, io in enumerate(self._robots):
            header.frame_id = io.frames["odom"]
            origin = relative_pose(self._origins[index], np.array([grid.x0, grid.y0, 0.0]))
            io.map.publish(conversions.grid_to_occupancy(grid, origin, header))

    def _publish_observations(self, events: list[CollisionEvent]) -> None:
        now = self.sim_time
        stamp = conversions.seconds_to_stamp(now)
        self._clock_pub.publish(ClockMsg(clock=stamp))
        step = self.world.step_count
        scans = self.world.scan_all() if step % self._scan_every == 0 else None
        camera_due = self.config.sim.camera.enabled and step % self._camera_every == 0
        for index, (robot, io) in enumerate(zip(self.world.robots, self._robots, strict=True)):
            odom_header = conversions.make_header(now, io.frames["odom"])
            odom_pose = relative_pose(self._origins[index], robot.pose)
            io.odom.publish(
                conversions.pose_velocity_to_odometry(
                    odom_pose, robot.velocity, odom_header, io.frames["base_link"]
                )
            )
            if io.gt_odom is not None:
                io.gt_odom.publish(
                    conversions.pose_velocity_to_odometry(
                        robot.pose,
                        robot.velocity,
                        conversions.make_header(now, "map"),
                        io.frames["base_link"],
                    )
                )
            if scans is not None:
                angle_min, _, increment = self._scan_angles
                io.scan.publish(
                    conversions.array_to_scan(
                        scans[index],
                        conversions.make_header(now, io.frames["laser"]),
                        angle_min,
                        increment,
                        self.config.sim.lidar.range_min,
                        self.config.sim.lidar.range_max,
                        scan_time=1.0 / self.config.scan_rate,
                    )
                )
            if camera_due:
                self._publish_camera(
                    index, io, conversions.make_header(now, io.frames["camera_optical"])
                )
            mine = [event for event in events if event.robot_id == robot.id]
            if mine:
                io.collisions.publish(
                    conversions.records_to_table(
                        collision_records(mine), conversions.make_header(now, "map")
                    )
                )

    def _publish_camera(self, index: int, io: _RobotIO, header: Header) -> None:
        frame = self.world.camera(index)
        height, width = frame.instance_labels.shape
        io.image.publish(conversions.array_to_image(frame.rgb, header, "rgb8"))
        io.camera_info.publish(conversions.camera_info_from_K(frame.K, width, height, header))
        if io.gt_instances is None:
            return
        io.gt_instances.publish(conversions.labels_to_image(frame.instance_labels, header))
        io.gt_people.publish(conversions.records_to_table(frame.people, header))
        if io.gt_amodal.get_subscription_count() > 0:
            masks = np.zeros((len(frame.people), height, width), dtype=bool)
            for row, person_id in enumerate(frame.people["person_id"]):
                if int(person_id) in frame.amodal_masks:
                    masks[row] = frame.amodal_masks[int(person_id)]
            io.gt_amodal.publish(conversions.masks_to_image(masks, header))


def main(args: list[str] | None = None) -> int:
    """Run the simulator node until SIGINT/SIGTERM; exit 2 on invalid parameters."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        rclpy.init(args=args)
    except RuntimeError as exc:  # rcl's RCLError: malformed --ros-args or parameter file
        print(f"seeknet_sim: cannot start: {exc}", file=sys.stderr)
        return 2
    # Made before the node, so that a signal during start-up never meets a half-built executor.
    executor = SingleThreadedExecutor()
    node = None
    try:
        with stopping_on_signal():  # a signal can land while the node still starts
            node = SimNode()
            executor.add_node(node)
            executor.spin()
    except (UserError, ParameterException) as exc:
        rclpy.logging.get_logger("seeknet_sim").fatal(f"cannot start: {exc}")
        return 2
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
