"""Gymnasium (one robot) and PettingZoo ``ParallelEnv`` (many robots) navigation environments.

Each episode draws a scenario family (from ``EnvConfig.families``) and a layout seed from the
environment's seeded generator, so ``reset(seed=s)`` fixes the whole episode.

Observation (a ``Dict`` space, all float32), per robot:

- ``scan``: (stack, beams) the last ``stack`` LiDAR scans, oldest first, metres in
  [0, range_max]; dropped beams (inf) read ``range_max``. After a reset the first scan fills
  the stack.
- ``goal``: (2,) the goal in the robot frame (x forward, y left), metres.
- ``velocity``: (2,) the robot's previous (v m/s, w rad/s).

Action: (2,) float32 ``[v, w]`` in ``[0, 1] x [-1, 1]`` (the paper's action space); values
outside are clamped by the world, NaN/inf raise ``CommandError`` (a ``ValueError``).

Reward (CrowdMove, Fan et al. 2018, with the constants the paper lists): ``r_arrival = 15``
when within ``arrival_radius`` of the goal, else ``w_g * (previous distance - distance)`` with
``w_g = 2.5``; ``r_collision = -15`` on any contact; ``w_w * |w|`` with ``w_w = -0.1`` when
``|w| > 0.7``: the pure terms of ``seeknet_core.rewards``, shared with the policy. The terms
are reported in ``info["reward_terms"]``.

``terminated`` is true when the robot reaches its goal or collides (a terminal state of the
task); ``truncated`` is true when ``max_steps`` run out first (a time limit, not a state of the
task), exactly as Gymnasium defines them.

Extending: subclass and override ``observation_spaces`` / ``observe`` to add observation keys
(e.g. segmentation masks) and ``reward_terms`` to add reward terms (e.g. detection confidence);
both environments call the same hooks.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from seeknet_core.config import help_field
from seeknet_core.rewards import RewardConfig, collision_reward, goal_reward, rotation_reward
from sim_bridge.config import SimConfig
from sim_bridge.entities import CollisionEvent
from sim_bridge.scenarios import TRAIN_FAMILIES, build_scenario
from sim_bridge.world import CommandError, World

GOAL_LIMIT = 1000.0  # metres; bounds of the goal observation (any map this simulator loads)


@dataclass(frozen=True)
class EnvConfig:
    """Navigation task settings; reward constants from the paper (after CrowdMove)."""

    families: tuple[int, ...] = help_field(TRAIN_FAMILIES, "scenario families to draw from")
    n_robots: int = help_field(2, "robots per episode (the PettingZoo env; Gymnasium uses 1)")
    max_steps: int = help_field(500, "steps before truncation")
    scan_stack: int = help_field(3, "LiDAR scans in an observation (the paper stacks 3)")
    rewards: RewardConfig = help_field(
        RewardConfig(), "reward constants and the arrival radius (the paper's values)"
    )

    def __post_init__(self) -> None:
        if not self.families or any(f not in range(1, 7) for f in self.families):
            raise ValueError(f"families must be a non-empty subset of 1..6, got {self.families}")
        if self.n_robots < 1 or self.max_steps < 1 or self.scan_stack < 1:
            raise ValueError("n_robots, max_steps and scan_stack must be >= 1")


def navigation_reward(
    previous_distance: float,
    distance: float,
    angular_velocity: float,
    collided: bool,
    config: EnvConfig,
) -> dict[str, float]:
    """The CrowdMove reward terms of one robot for one step (metres, rad/s)."""
    rewards = config.rewards
    return {
        "goal": float(goal_reward(previous_distance, distance, rewards)),
        "collision": float(collision_reward(collided, rewards)),
        "rotation": float(rotation_reward(angular_velocity, rewards)),
    }


def goal_in_robot_frame(pose: np.ndarray, goal: tuple[float, float]) -> np.ndarray:
    """(2,) goal (x forward, y left) in the frame of ``pose`` (x, y, theta), metres."""
    dx, dy = goal[0] - pose[0], goal[1] - pose[1]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.array([c * dx + s * dy, -s * dx + c * dy])


class _NavigationTask:
    """What both environments share: the world, scan stacks, distances and the hooks."""

    env_config: EnvConfig
    sim_config: SimConfig
    world: World

    def _setup(self, env_config: EnvConfig | None, sim_config: SimConfig | None) -> None:
        self.env_config = env_config if env_config is not None else EnvConfig()
        self.sim_config = sim_config if sim_config is not None else SimConfig()
        self._stacks: list[np.ndarray] = []
        self._distances = np.zeros(0)
        self._steps = 0

    def _new_episode(self, rng: np.random.Generator, n_robots: int, options: dict | None) -> None:
        options = dict(options or {})
        unknown = set(options) - {"family", "scenario_seed"}
        if unknown:  # Gymnasium's checker passes its own keys: warn, do not fail
            warnings.warn(
                f"ignoring unknown reset options {sorted(unknown)}; known: family, scenario_seed",
                stacklevel=3,
            )
        families = self.env_config.families
        family = int(options.get("family", families[int(rng.integers(len(families)))]))
        scenario_seed = int(options.get("scenario_seed", rng.integers(2**31)))
        spec = build_scenario(family, scenario_seed, n_robots=n_robots)
        self.world = World.from_spec(spec, self.sim_config, seed=scenario_seed)
        self._steps = 0
        self._distances = np.array([self._distance(i) for i in range(n_robots)])
        scans = self._clean_scans()
        self._stacks = [
            np.repeat(scans[i][None], self.env_config.scan_stack, 0) for i in range(n_robots)
        ]

    def _distance(self, index: int) -> float:
        robot = self.world.robots[index]
        return float(np.hypot(robot.goal[0] - robot.pose[0], robot.goal[1] - robot.pose[1]))

    def _clean_scans(self) -> np.ndarray:
        scans = self.world.scan_all()
        return np.where(np.isfinite(scans), scans, np.float32(self.sim_config.lidar.range_max))

    def _advance(self, commands: np.ndarray) -> tuple[list[dict[str, float]], np.ndarray, list]:
        """Step the world; per-robot reward terms, collided flags and events."""
        events = self.world.step(commands)
        self._steps += 1
        scans = self._clean_scans()
        for i, stack in enumerate(self._stacks):
            stack[:-1] = stack[1:]
            stack[-1] = scans[i]
        terms, collided, per_robot = [], np.zeros(len(self.world.robots), bool), []
        for i, robot in enumerate(self.world.robots):
            mine = [e for e in events if e.robot_id == robot.id]
            collided[i] = bool(mine)
            per_robot.append(mine)
            distance = self._distance(i)
            terms.append(self.reward_terms(i, self._distances[i], distance, mine))
            self._distances[i] = distance
        return terms, collided, per_robot

    # -------------------------------------------------------------- hooks for subclasses

    def observation_spaces(self) -> dict[str, spaces.Space]:
        """The per-robot observation entries; extend the dict in a subclass."""
        lidar = self.sim_config.lidar
        return {
            "scan": spaces.Box(
                0.0, lidar.range_max, (self.env_config.scan_stack, lidar.beams), np.float32
            ),
            "goal": spaces.Box(-GOAL_LIMIT, GOAL_LIMIT, (2,), np.float32),
            "velocity": spaces.Box(
                np.array([0.0, -1.0], np.float32), np.array([1.0, 1.0], np.float32)
            ),
        }

    def observe(self, index: int) -> dict[str, np.ndarray]:
        """Robot ``index``'s observation (see the module docstring)."""
        robot = self.world.robots[index]
        return {
            "scan": self._stacks[index].copy(),
            "goal": goal_in_robot_frame(robot.pose, robot.goal).astype(np.float32),
            "velocity": np.asarray(robot.velocity, dtype=np.float32),
        }

    def reward_terms(
        self,
        index: int,
        previous_distance: float,
        distance: float,
        events: list[CollisionEvent],
    ) -> dict[str, float]:
        """Named reward terms of robot ``index`` for the step just taken; they are summed."""
        w = float(self.world.robots[index].velocity[1])
        return navigation_reward(previous_distance, distance, w, bool(events), self.env_config)

    def _action_space(self) -> spaces.Box:
        return spaces.Box(np.array([0.0, -1.0], np.float32), np.array([1.0, 1.0], np.float32))


class NavigationEnv(_NavigationTask, gym.Env):
    """One robot navigating to its goal among people (Gymnasium API)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        env_config: EnvConfig | None = None,
        sim_config: SimConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        self._setup(env_config, sim_config)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = spaces.Dict(self.observation_spaces())
        self.action_space = self._action_space()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        self._new_episode(self.np_random, 1, options)
        return self.observe(0), {"family": self.world.spec.family, "seed": self.world.spec.seed}

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        command = np.asarray(action, dtype=float).reshape(1, 2)
        terms, collided, events = self._advance(command)
        arrived = bool(self._distances[0] < self.env_config.rewards.arrival_radius)
        terminated = arrived or bool(collided[0])
        truncated = not terminated and self._steps >= self.env_config.max_steps
        info = {
            "reward_terms": terms[0],
            "arrived": arrived,
            "collided": bool(collided[0]),
            "events": events[0],
            "distance": float(self._distances[0]),
        }
        return self.observe(0), float(sum(terms[0].values())), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from sim_bridge.topdown import render_topdown

        return render_topdown(self.world, scale=30.0, scans=self.world.scan_all())


class MultiNavigationEnv(_NavigationTask, ParallelEnv):
    """Several robots navigating at once (PettingZoo ``ParallelEnv``); agents ``robot_<i>``.

    A robot that arrives or collides leaves ``agents`` and stays in the world, stopped, as an
    obstacle for the others. ``step`` needs an action for every live agent; an action for an
    unknown or finished agent raises ``CommandError``.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "name": "seeknet_navigation_v0",
    }

    def __init__(
        self,
        env_config: EnvConfig | None = None,
        sim_config: SimConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        self._setup(env_config, sim_config)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.possible_agents = [f"robot_{i}" for i in range(self.env_config.n_robots)]
        self.agents: list[str] = []
        self._rng = np.random.default_rng()
        self._obs_space = spaces.Dict(self.observation_spaces())
        self._act_space = self._action_space()

    @functools.cache  # noqa: B019 (one space object per agent, as PettingZoo asks)
    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        return self._act_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._new_episode(self._rng, self.env_config.n_robots, options)
        self.agents = list(self.possible_agents)
        observations = {a: self.observe(i) for i, a in enumerate(self.possible_agents)}
        infos = {a: {"family": self.world.spec.family} for a in self.agents}
        return observations, infos

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise CommandError(f"actions for unknown or finished agents {sorted(unknown)}")
        missing = set(self.agents) - set(actions)
        if missing:
            raise CommandError(f"no action for live agents {sorted(missing)}")
        commands = np.zeros((len(self.possible_agents), 2))
        for i, agent in enumerate(self.possible_agents):
            if agent in actions:
                commands[i] = np.asarray(actions[agent], dtype=float).reshape(2)
        terms, collided, events = self._advance(commands)
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for i, agent in enumerate(self.possible_agents):
            if agent not in self.agents:
                continue
            arrived = bool(self._distances[i] < self.env_config.rewards.arrival_radius)
            observations[agent] = self.observe(i)
            rewards[agent] = float(sum(terms[i].values()))
            terminations[agent] = arrived or bool(collided[i])
            truncations[agent] = (
                not terminations[agent] and self._steps >= self.env_config.max_steps
            )
            infos[agent] = {
                "reward_terms": terms[i],
                "arrived": arrived,
                "collided": bool(collided[i]),
                "events": events[i],
            }
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from sim_bridge.topdown import render_topdown

        return render_topdown(self.world, scale=30.0, scans=self.world.scan_all())
