"""Top-down pictures, episode GIFs, the go-to-goal controller and ``seeknet sim``."""

import math

import numpy as np
import pytest
from PIL import Image

from seeknet_ros.cli import main as seeknet_main
from sim_bridge.controllers import GoToGoal
from sim_bridge.entities import Obstacle, Person, Robot, Wall, WorldSpec
from sim_bridge.topdown import (
    GOAL_COLOUR,
    PERSON_COLOUR,
    render_topdown,
    save_gif,
    save_png,
)
from sim_bridge.world import World


def _scene() -> World:
    spec = WorldSpec(
        "pic",
        walls=[Wall((0.0, 0.0), (8.0, 0.0))],
        obstacles=[Obstacle("square", (6.0, 4.0), (1.0, 1.0), 2.0)],
        people=[Person(0, np.array([2.0, 5.0]), 0.0, radius=0.3)],
        robots=[Robot(0, np.array([2.0, 2.0, 0.0]), goal=(7.0, 7.0))],
        bounds=(0.0, 0.0, 8.0, 8.0),
    )
    return World.from_spec(spec, seed=0)


def _px(x, y, scale=20.0, margin=0.3, top=8.0):
    return round((x + margin) * scale), round((top + margin - y) * scale)


def test_topdown_draws_walls_people_goal_obstacles_and_rays():
    world = _scene()
    image = render_topdown(world, scale=20.0, scans=world.scan_all(), show_frustum=False)
    assert image.shape == (round(8.6 * 20), round(8.6 * 20), 3) and image.dtype == np.uint8
    col, row = _px(4.0, 0.0)
    assert tuple(image[row, col]) == (0, 0, 0)  # wall
    col, row = _px(2.0, 5.15)
    assert tuple(image[row, col]) == PERSON_COLOUR  # inside the person's disc, off the tick
    col, row = _px(7.0, 7.0)
    assert tuple(image[row, col]) == GOAL_COLOUR
    col, row = _px(6.0, 4.0)
    assert image[row, col].max() < 200  # the obstacle is filled, not white
    # A LiDAR ray from the robot straight ahead (+x) tints the floor between robot and box.
    col, row = _px(4.5, 2.0)
    assert tuple(image[row, col]) != (255, 255, 255)
    col, row = _px(4.5, 7.5)
    assert tuple(image[row, col]) == (255, 255, 255)  # nothing drawn there


def test_png_and_gif_round_trip(tmp_path):
    world = _scene()
    frames = []
    for _ in range(4):
        world.step([[0.5, 0.2]])
        frames.append(render_topdown(world, scale=10.0))
    png = save_png(frames[-1], tmp_path / "a" / "top.png")
    np.testing.assert_array_equal(np.asarray(Image.open(png).convert("RGB")), frames[-1])
    gif = save_gif(frames, tmp_path / "ep.gif", fps=10)
    with Image.open(gif) as animation:
        assert animation.n_frames == 4
        assert animation.size == (frames[0].shape[1], frames[0].shape[0])


def test_go_to_goal_reaches_goals_around_people_without_collisions():
    world = World.from_scenario(4, seed=0, n_robots=2)
    controller = GoToGoal()
    events = []
    for _ in range(400):
        events += world.step(controller(world))
        distances = [math.dist(r.pose[:2], r.goal) for r in world.robots]
        if max(distances) < controller.config.goal_tolerance:
            break
    assert max(distances) < controller.config.goal_tolerance
    assert events == []


def test_seeknet_sim_writes_a_png_and_a_gif(tmp_path, capsys):
    code = seeknet_main(
        ["sim", "--scenario", "2", "--seed", "1", "--robots", "2", "--steps", "12",
         "--gif-stride", "3", "--scale", "10", "--out", str(tmp_path)]
    )  # fmt: skip
    assert code == 0
    out = capsys.readouterr().out
    assert "corridor_s1: 12 steps" in out and "topdown.png" in out
    with Image.open(tmp_path / "episode.gif") as animation:
        assert animation.n_frames == 5  # steps 0, 3, 6, 9 and the final state
    assert Image.open(tmp_path / "topdown.png").size[0] > 100


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--steps", "0"], "--steps must be >= 1"),
        (["--scenario", "9"], "unknown scenario family 9"),
        (["--world", "/nonexistent/world.yaml"], "no such file"),
    ],
)
def test_seeknet_sim_bad_input_exits_2_with_a_message(argv, message, tmp_path, capsys):
    assert seeknet_main(["sim", "--out", str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err


def test_seeknet_sim_reads_a_sim_config_and_names_bad_fields(tmp_path, capsys):
    good = tmp_path / "sim.yaml"
    good.write_text("dt: 0.05\nlidar: {beams: 90, fov: 6.283185307179586, range_max: 8.0}\n")
    args = ["sim", "--steps", "4", "--no-gif", "--out", str(tmp_path), "--config", str(good)]
    assert seeknet_main(args) == 0
    assert "0.2 s simulated" in capsys.readouterr().out  # 4 steps of 0.05 s
    bad = tmp_path / "bad.yaml"
    bad.write_text("lidar: {beams: many}\n")
    args[-1] = str(bad)
    assert seeknet_main(args) == 2
    assert "lidar.beams: expected an integer" in capsys.readouterr().err
