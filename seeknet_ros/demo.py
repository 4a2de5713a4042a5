"""``seeknet demo``: the whole system on the default scenario, then a summary and a picture.

What it does:

1. checks that every node of the graph is installed (the simulator, segmentation, tracking
   and policy nodes); a missing one is named and left out, and the summary says what could not
   be measured without it;
2. starts ``config/launch/sim_single.yaml`` (``--robots 2``: ``sim_multi.yaml``) through the
   launcher, every node its own process over DDS on loopback, plus a ``seeknet_record``
   process recording every topic (but the on-demand ``amodal_masks``/``debug_image``);
3. sends each robot its scenario goal on ``robot_i/goal_pose`` (latched, and again every
   second: ``send_goals``) and watches ``ground_truth/odom`` until every robot is within the
   arrival radius of its goal or ``--duration`` simulated seconds have passed;
4. stops the graph (recorder first, so the bag is closed while everything still runs), reads
   the bag back and prints: goal reached, collisions, detection accuracy of the people seen
   in the first frame at the start and after 1 s and 3 s, messages recorded;
5. writes ``trajectory.png``: the robot's path on the top-down world with a viewpoint every
   second labelled with the mean confidence of the target people seen from it.

Detection accuracy here follows ``seeknet eval-perception`` (seeknet_core.perception.evaluate):
targets are the people with at least 16 visible pixels in the first perceived frame; a target
counts as recognised in a later frame when a detection's amodal box overlaps its true amodal box
with IoU >= 0.5 (greedy VOC matching). Acc(t) = recognised targets / targets in the frame nearest
to ``t`` seconds after the first.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import signal
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from seeknet_core.config import non_negative_int, positive_float
from seeknet_core.errors import UserError
from seeknet_ros.launch import LaunchDescription, Launcher, NodeEntry, load_launch_file

# Console script -> module, as declared in setup.py.
NODE_MODULES = {
    "seeknet_sim": "sim_bridge.sim_node",
    "seeknet_segmentation": "seeknet_ros.segmentation_node",
    "seeknet_tracking": "seeknet_ros.tracking_node",
    "seeknet_policy": "seeknet_ros.policy_node",
}
ACCURACY_HORIZONS = (0.0, 1.0, 3.0)  # seconds after the first perceived frame
MIN_VISIBLE_PIXELS = 16  # as seeknet eval-perception's default
MATCH_IOU = 0.5  # PASCAL VOC
RECORD_EXCLUDE = "amodal_masks|debug_image"


def config_dir() -> Path:
    """``config/`` of the source tree, else the installed ``share/seeknet/config``."""
    source = Path(__file__).resolve().parents[1] / "config"
    if source.is_dir():
        return source
    installed = Path(sys.prefix) / "share" / "seeknet" / "config"
    if installed.is_dir():
        return installed
    raise UserError(f"no config directory at {source} or {installed}")


def uninstalled_nodes() -> dict[str, str]:
    """Console scripts of the graph whose module is not importable -> why."""
    return {
        exe: f"{module} is not installed"
        for exe, module in NODE_MODULES.items()
        if importlib.util.find_spec(module) is None
    }


def missing_checkpoints() -> dict[str, str]:
    """Nodes whose default checkpoint is absent -> why.

    The policy node loads its checkpoint whatever its controller: the baselines take the
    observation settings from its card.
    """
    from seeknet_core.perception.inference import default_checkpoint
    from seeknet_core.policy.train import DEFAULT_POLICY

    missing = {}
    if not default_checkpoint().is_file():
        missing["seeknet_segmentation"] = f"no checkpoint at {default_checkpoint()}"
    if not Path(DEFAULT_POLICY).is_file():
        missing["seeknet_policy"] = f"no checkpoint at {DEFAULT_POLICY}"
    return missing


def missing_nodes() -> dict[str, str]:
    """Nodes of the graph that cannot run here (module or checkpoint absent) -> why."""
    return {**missing_checkpoints(), **uninstalled_nodes()}


def demo_description(
    robots: int,
    scenario: int,
    seed: int,
    bag: Path | None,
    skip: list[str],
    params: dict[str, dict] | None = None,
) -> tuple[LaunchDescription, Path]:
    """The sim launch file for ``robots``, minus ``skip``, plus a recorder into ``bag``.

    ``params`` adds parameters per executable, e.g. ``{"seeknet_policy": {"controller": ...}}``.
    """
    name = "sim_single.yaml" if robots == 1 else "sim_multi.yaml"
    if robots not in (1, 2):
        raise UserError(f"--robots must be 1 or 2 (the launch files), got {robots}")
    description, base_dir = load_launch_file(config_dir() / "launch" / name)
    nodes = []
    for entry in description.nodes:
        if entry.executable in skip:
            continue
        extra = dict((params or {}).get(entry.executable, {}))
        if entry.executable == "seeknet_sim":
            extra.update(scenario=scenario, seed=seed)
        nodes.append(replace(entry, params={**entry.params, **extra}) if extra else entry)
    if bag is not None:
        recorder = NodeEntry(
            name="record",
            executable="seeknet_record",
            arguments=("-o", str(bag), "--all", "--exclude", RECORD_EXCLUDE),
            use_sim_time=True,
        )
        nodes.append(recorder)
    return replace(description, nodes=tuple(nodes)), base_dir


# ---------------------------------------------------------------- after the run: the bag


@dataclass
class RobotSummary:
    """What one robot did, read back from the bag."""

    name: str
    goal: tuple[float, float]
    trajectory: np.ndarray  # (T, 3) sim time s, x, y in the map
    arrival: float | None  # sim time (s) of the first pose within the radius
    final_distance: float
    collisions: int
    accuracy: dict[float, float | None]  # horizon s -> Acc, None when no frame / no target
    targets: int
    viewpoints: np.ndarray  # (V, 2) map metres
    confidences: np.ndarray  # (V,) mean target confidence, NaN: none seen
    cmd_vel: int


@dataclass
class DemoSummary:
    robots: list[RobotSummary] = field(default_factory=list)
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    sim_seconds: float = 0.0


def _frames(bag, prefix: str) -> dict[int, dict[str, object]]:
    """Per camera stamp (ns): ground-truth people and instances, and detections."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image, PointCloud2

    from seeknet_core.records import DETECTION_DTYPE, GT_PERSON_DTYPE
    from seeknet_ros.conversions import image_to_labels, table_to_records

    wanted = {
        f"{prefix}/ground_truth/people": ("people", PointCloud2),
        f"{prefix}/ground_truth/instances": ("instances", Image),
        f"{prefix}/seeknet/detections": ("detections", PointCloud2),
    }
    present = [t for t in wanted if t in bag.topics]
    frames: dict[int, dict[str, object]] = {}
    for message in bag.messages(present):
        part, cls = wanted[message.topic]
        msg = deserialize_message(message.data, cls)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if part == "people":
            value: object = table_to_records(msg, GT_PERSON_DTYPE)
        elif part == "detections":
            value = table_to_records(msg, DETECTION_DTYPE)
        else:
            value = image_to_labels(msg)
        frames.setdefault(stamp, {})[part] = value
    return frames


def _boxes(rows: np.ndarray) -> np.ndarray:
    return np.stack([rows["x_min"], rows["y_min"], rows["x_max"], rows["y_max"]], 1).astype(
        np.float64
    )


def target_matches(frame: dict[str, object], targets: np.ndarray) -> np.ndarray:
    """Score of the detection matched to each target person id in ``frame`` (NaN: missed)."""
    from seeknet_core.perception.evaluate import greedy_match

    people = frame["people"]
    detections = frame["detections"]
    scores = np.full(len(targets), np.nan)
    assert isinstance(people, np.ndarray) and isinstance(detections, np.ndarray)
    rows = {int(pid): i for i, pid in enumerate(people["person_id"])}
    present = [(k, rows[int(t)]) for k, t in enumerate(targets) if int(t) in rows]
    if not present or len(detections) == 0:
        return scores
    gt = people[[i for _, i in present]]
    match = greedy_match(_boxes(detections), detections["score"], _boxes(gt), MATCH_IOU)
    for d in np.flatnonzero(match >= 0):
        scores[present[int(match[d])][0]] = float(detections["score"][d])
    return scores


def accuracy_over_time(
    frames: dict[int, dict[str, object]], horizons=ACCURACY_HORIZONS
) -> tuple[dict[float, float | None], np.ndarray, list[tuple[int, np.ndarray]]]:
    """Acc at each horizon, the target ids, and (stamp, target scores) for every frame."""
    complete = sorted(
        s for s, f in frames.items() if {"people", "instances", "detections"} <= f.keys()
    )
    accuracy: dict[float, float | None] = {h: None for h in horizons}
    if not complete:
        return accuracy, np.zeros(0, np.uint32), []
    first = frames[complete[0]]
    labels = first["instances"]
    people = first["people"]
    assert isinstance(labels, np.ndarray) and isinstance(people, np.ndarray)
    counts = np.bincount(labels.ravel(), minlength=int(people["person_id"].max(initial=0)) + 2)
    targets = np.array(
        [pid for pid in people["person_id"] if counts[int(pid) + 1] >= MIN_VISIBLE_PIXELS],
        np.uint32,
    )
    per_frame = [(s, target_matches(frames[s], targets)) for s in complete]
    if len(targets) == 0:
        return accuracy, targets, per_frame
    stamps = np.array(complete, np.int64)
    for horizon in horizons:
        wanted = complete[0] + int(horizon * 1e9)
        index = int(np.argmin(np.abs(stamps - wanted)))
        if abs(int(stamps[index]) - wanted) <= 0.2e9:  # a frame within 0.2 s of the horizon
            accuracy[horizon] = float(np.mean(np.isfinite(per_frame[index][1])))
    return accuracy, targets, per_frame


def summarize(
    bag_path: Path, goals: list[tuple[float, float]], arrival_radius: float
) -> DemoSummary:
    """Read the demo bag back into a :class:`DemoSummary`."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    from seeknet_ros.bag import Bag

    summary = DemoSummary()
    with Bag(bag_path) as bag:
        summary.messages = bag.message_count
        summary.topics = {t: s.count for t, s in bag.topics.items()}
        for index, goal in enumerate(goals):
            prefix = f"/robot_{index}"
            path = []
            odom_topic = f"{prefix}/ground_truth/odom"
            if odom_topic in bag.topics:
                for message in bag.messages([odom_topic]):
                    msg = deserialize_message(message.data, Odometry)
                    t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                    path.append((t, msg.pose.pose.position.x, msg.pose.pose.position.y))
            trajectory = np.array(path, np.float64).reshape(-1, 3)
            distances = np.hypot(trajectory[:, 1] - goal[0], trajectory[:, 2] - goal[1])
            # Arrival ends an episode (as in the evaluation): the robot may roll on a little
            # between the monitor's stop and the shutdown of the simulator.
            within = np.flatnonzero(distances < arrival_radius)
            # The simulator's clock starts at 0 with the simulation (its latched map is stamped
            # 0), the same origin for every robot; the recorder joins later.
            arrival = float(trajectory[within[0], 0]) if len(within) else None
            collisions = count_collisions(bag, f"{prefix}/collisions")
            frames = _frames(bag, prefix)
            accuracy, targets, per_frame = accuracy_over_time(frames)
            viewpoints, confidences = _viewpoints(trajectory, per_frame)
            summary.robots.append(
                RobotSummary(
                    name=f"robot_{index}",
                    goal=goal,
                    trajectory=trajectory,
                    arrival=arrival,
                    final_distance=float(distances[-1]) if len(distances) else math.nan,
                    collisions=collisions,
                    accuracy=accuracy,
                    targets=len(targets),
                    viewpoints=viewpoints,
                    confidences=confidences,
                    cmd_vel=summary.topics.get(f"{prefix}/cmd_vel", 0),
                )
            )
            if len(trajectory):
                summary.sim_seconds = max(
                    summary.sim_seconds, trajectory[-1, 0] - trajectory[0, 0]
                )
    return summary


def count_collisions(bag, topic: str, gap: float = 0.25) -> int:
    """Collisions on ``topic``: runs of contact steps (a message per step with a contact)
    separated by more than ``gap`` seconds count once each."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import PointCloud2

    if topic not in bag.topics:
        return 0
    stamps = []
    for message in bag.messages([topic]):
        msg = deserialize_message(message.data, PointCloud2)
        stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
    stamps.sort()
    return sum(1 for i, t in enumerate(stamps) if i == 0 or t - stamps[i - 1] > gap)


def _viewpoints(
    trajectory: np.ndarray, per_frame: list[tuple[int, np.ndarray]], period: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """A viewpoint every ``period`` s: robot (x, y) and the mean matched target confidence."""
    points, confidences = [], []
    next_time = -math.inf
    for stamp, scores in per_frame:
        t = stamp * 1e-9
        if t < next_time or not len(trajectory):
            continue
        next_time = t + period
        row = int(np.argmin(np.abs(trajectory[:, 0] - t)))
        points.append(trajectory[row, 1:])
        seen = scores[np.isfinite(scores)]
        confidences.append(float(seen.mean()) if len(seen) else math.nan)
    return np.array(points, np.float64).reshape(-1, 2), np.array(confidences, np.float64)


def format_summary(summary: DemoSummary, missing: dict[str, str]) -> str:
    lines = ["", "SeekNet demo summary", "===================="]
    for robot in summary.robots:
        acc = []
        for horizon, value in robot.accuracy.items():
            label = "start" if horizon == 0.0 else f"{horizon:g} s"
            acc.append(f"{label}: " + ("n/a" if value is None else f"{100 * value:.0f}%"))
        reached = (
            "no" if robot.arrival is None else f"yes, after {robot.arrival:.1f} s of sim time"
        )
        lines += [
            f"{robot.name}: goal reached: {reached} "
            f"(final distance {robot.final_distance:.2f} m to goal {robot.goal[0]:.2f}, "
            f"{robot.goal[1]:.2f}); collisions: {robot.collisions}; cmd_vel messages: "
            f"{robot.cmd_vel}",
            f"  detection accuracy of {robot.targets} target(s) seen in the first frame: "
            + ", ".join(acc)
            if robot.targets
            else "  detection accuracy: n/a (no perceived frame with a visible person)",
        ]
    lines.append(
        f"messages recorded: {summary.messages} on {len(summary.topics)} topics over "
        f"{summary.sim_seconds:.1f} s of simulated time"
    )
    if missing:
        lines.append(
            "NOT MEASURED: these nodes did not run: "
            + "; ".join(f"{m} ({why})" for m, why in missing.items())
        )
        if "seeknet_policy" in missing:
            lines.append(
                "  without seeknet_policy nothing drives the robot: it stays at its start"
            )
        if "seeknet_segmentation" in missing:
            lines.append("  without seeknet_segmentation there are no detections: accuracy n/a")
    return "\n".join(lines)


def write_trajectory_png(
    path: Path, summary: DemoSummary, scenario: int, seed: int, robots: int
) -> Path:
    """Top-down world with each robot's path, viewpoints and confidences."""
    from seeknet_core.evaluation.plots import plot_trajectories

    reached = [robot.name for robot in summary.robots if robot.arrival is not None]
    run = {
        "label": f"scenario {scenario}, seed {seed}"
        + (f"; goal reached: {', '.join(reached)}" if reached else "; goal not reached"),
        "family": scenario,
        "seed": seed,
        "layout_robots": robots,
        "trajectories": [robot.trajectory[:, 1:] for robot in summary.robots],
        "viewpoints": [robot.viewpoints for robot in summary.robots],
        "confidences": [robot.confidences for robot in summary.robots],
    }
    return plot_trajectories(path, [run], columns=1)


# ---------------------------------------------------------------- the run


@dataclass(frozen=True)
class Goal:
    """A robot's goal in the map and in its odometry frame (the robot's start pose)."""

    map_xy: tuple[float, float]
    odom_xy: tuple[float, float]


def scenario_goals(scenario: int, seed: int, robots: int) -> list[Goal]:
    """Each robot's goal in the world the simulator builds for ``scenario`` and ``seed``."""
    from sim_bridge.sim_node import relative_pose
    from sim_bridge.world import World

    world = World.from_scenario(scenario, seed=seed, n_robots=robots)
    goals = []
    for robot in world.robots:
        goal = np.array([robot.goal[0], robot.goal[1], 0.0])
        odom = relative_pose(np.asarray(robot.pose, float), goal)
        goals.append(Goal((float(goal[0]), float(goal[1])), (float(odom[0]), float(odom[1]))))
    return goals


def goal_pose_message(goal: Goal, index: int):
    """``robot_<index>/goal_pose`` as the policy node takes it: a PoseStamped in odometry."""
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.frame_id = f"robot_{index}/odom"
    msg.pose.position.x, msg.pose.position.y = goal.odom_xy
    msg.pose.orientation.w = 1.0
    return msg


def send_goals(node, goals: list[Goal], period: float = 1.0) -> list:
    """Publish each robot's goal on ``/robot_i/goal_pose`` now and every ``period`` s.

    Latched, so the policy node (subscribed transient-local as well) gets it whenever it
    becomes active, a respawn included; the repeat reaches subscribers that are volatile only
    and subscribe late (a user's tools).

    Returns:
        The publishers and the timer (keep them alive).
    """
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile

    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publishers = [
        node.create_publisher(PoseStamped, f"/robot_{i}/goal_pose", latched)
        for i in range(len(goals))
    ]

    def publish() -> None:
        for index, (publisher, goal) in enumerate(zip(publishers, goals, strict=True)):
            publisher.publish(goal_pose_message(goal, index))

    publish()
    return [*publishers, node.create_timer(period, publish)]


class _Monitor:
    """An in-process node: sends the goals, follows ground truth until arrival."""

    def __init__(self, goals: list[Goal], arrival_radius: float) -> None:
        from nav_msgs.msg import Odometry

        from seeknet_ros.spinning import BackgroundNode

        self.ros = BackgroundNode("seeknet_demo")
        self.goals = goals
        self.arrival_radius = arrival_radius
        self.poses: list[tuple[float, float, float] | None] = [None] * len(goals)
        self.goal_senders = send_goals(self.ros.node, goals)
        for index in range(len(goals)):
            self.ros.node.create_subscription(
                Odometry,
                f"/robot_{index}/ground_truth/odom",
                lambda m, i=index: self._on_odom(i, m),
                10,
            )
        self.ros.start()

    def _on_odom(self, index: int, msg) -> None:
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.poses[index] = (t, msg.pose.pose.position.x, msg.pose.pose.position.y)

    def sim_time(self) -> float:
        return max((p[0] for p in self.poses if p is not None), default=0.0)

    def distances(self) -> list[float]:
        return [
            math.inf if p is None else math.hypot(p[1] - g.map_xy[0], p[2] - g.map_xy[1])
            for p, g in zip(self.poses, self.goals, strict=True)
        ]

    def all_arrived(self) -> bool:
        return all(d < self.arrival_radius for d in self.distances())

    def close(self) -> None:
        self.ros.close()


def checkpoint_params(segmentation: Path | None, policy: Path | None) -> dict[str, dict]:
    """Per-executable ``checkpoint`` parameters for the checkpoints given (checked to exist)."""
    params: dict[str, dict] = {}
    for exe, path in (("seeknet_segmentation", segmentation), ("seeknet_policy", policy)):
        if path is not None:
            if not path.is_file():
                raise UserError(f"{path}: no such checkpoint file")
            params[exe] = {"checkpoint": str(path.resolve())}
    return params


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robots", type=int, default=1, choices=(1, 2), help="1 or 2 robots")
    parser.add_argument("--scenario", type=int, default=1, help="scenario family 1..6")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="episode seed")
    parser.add_argument(
        "--duration",
        type=positive_float,
        default=90.0,
        help="most simulated seconds before giving up",
    )
    parser.add_argument(
        "--wall-timeout", type=positive_float, default=240.0, help="most wall seconds for the run"
    )
    parser.add_argument(
        "-o", "--output", type=Path, default=Path("demo_output"), help="folder for bag and PNG"
    )
    parser.add_argument(
        "--controller",
        default="policy",
        choices=("policy", "shortest_path", "greedy", "passive", "random"),
        help="what the policy node runs: the learned policy (default) or a baseline",
    )
    parser.add_argument(
        "--segmentation-checkpoint",
        type=Path,
        default=None,
        help="segmenter checkpoint instead of the packaged default",
    )
    parser.add_argument(
        "--policy-checkpoint",
        type=Path,
        default=None,
        help="policy checkpoint instead of the packaged default",
    )


def run(args: argparse.Namespace) -> int:
    from seeknet_core.rewards import RewardConfig

    arrival_radius = RewardConfig().arrival_radius
    params = checkpoint_params(args.segmentation_checkpoint, args.policy_checkpoint)
    params.setdefault("seeknet_policy", {})["controller"] = args.controller
    missing = {
        m: why for m, why in missing_nodes().items() if "checkpoint" not in params.get(m, {})
    }
    if "seeknet_sim" in missing:
        raise UserError("the simulator node sim_bridge/sim_node.py is not installed: no demo")
    if missing:
        print(
            "seeknet demo: these nodes cannot run and are left out: "
            + "; ".join(f"{m} ({why})" for m, why in missing.items()),
            flush=True,
        )
    args.output.mkdir(parents=True, exist_ok=True)
    bag = args.output / f"demo_{time.strftime('%Y%m%d_%H%M%S')}"
    for exe, values in params.items():
        if "checkpoint" in values:
            print(f"seeknet demo: {exe} uses checkpoint {values['checkpoint']}", flush=True)
    if args.controller != "policy":
        print(f"seeknet demo: the policy node runs the {args.controller} baseline", flush=True)
    description, base_dir = demo_description(
        args.robots, args.scenario, args.seed, bag, list(missing), params
    )
    goals = scenario_goals(args.scenario, args.seed, args.robots)
    launcher = Launcher(description, base_dir)
    monitor = _Monitor(goals, arrival_radius)
    signal.signal(signal.SIGTERM, _raise_interrupt)  # SIGTERM stops the demo like Ctrl-C
    started = time.monotonic()
    reason = "wall-clock limit"
    try:
        launcher.start()
        next_report = started + 5.0
        while time.monotonic() - started < args.wall_timeout:
            if not launcher.poll():
                reason = "a required process exited"
                break
            if monitor.all_arrived():
                reason = "every robot reached its goal"
                break
            if monitor.sim_time() >= args.duration:
                reason = f"{args.duration:g} s of simulated time"
                break
            if time.monotonic() >= next_report:
                next_report += 5.0
                far = ", ".join(f"{d:.2f} m" for d in monitor.distances())
                print(
                    f"[demo] sim t={monitor.sim_time():.1f} s, distance to goal: {far}", flush=True
                )
            time.sleep(0.1)
    except KeyboardInterrupt:
        reason = "Ctrl-C"
    finally:
        monitor.close()
        launcher.stop()
    print(f"[demo] stopped after {time.monotonic() - started:.0f} s: {reason}", flush=True)
    summary = summarize(bag, [g.map_xy for g in goals], arrival_radius)
    print(format_summary(summary, missing))
    png = write_trajectory_png(
        args.output / "trajectory.png", summary, args.scenario, args.seed, args.robots
    )
    print(f"bag: {bag}\ntrajectory: {png}")
    return 1 if missing else 0
