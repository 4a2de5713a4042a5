"""Vectorised environments of the PPO trainer: every robot of every world is one SB3 slot.

:class:`RecognitionVecEnv` steps its worlds in this process. :class:`ProcessVecEnv` splits
them into groups, one per process: this process steps the first group while worker processes
step the others at the same time, so a rollout uses every core; its slots, observations,
rewards and episode infos are exactly those of a :class:`RecognitionVecEnv` over the same
worlds.
"""

from __future__ import annotations

import multiprocessing
import traceback
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from seeknet_core.errors import UserError
from seeknet_core.policy.env import EmbodiedRecognitionEnv


def _concatenate(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Dict observations of consecutive slot groups as one, key by key."""
    return {k: np.concatenate([part[k] for part in parts]) for k in parts[0]}


class RecognitionVecEnv(VecEnv):
    """Many :class:`EmbodiedRecognitionEnv` worlds as one SB3 ``VecEnv`` of robot slots.

    Slot ``k`` is robot ``k % n_robots`` of world ``k // n_robots``. When a world's episode
    ends every slot of it is done (``TimeLimit.truncated`` for robots that did not terminate)
    and the world resets; ``infos[k]['episode']`` carries the return and length (SB3's
    Monitor convention) plus ``arrived``, ``collided`` and ``family``.
    """

    def __init__(self, worlds: list[EmbodiedRecognitionEnv], first_world: int = 0) -> None:
        """``first_world``: index of ``worlds[0]`` in a split env (:meth:`seed` offsets by it)."""
        self.worlds = worlds
        self.first_world = first_world
        self.n_robots = worlds[0].config.n_robots
        policy = worlds[0].config.policy
        super().__init__(
            len(worlds) * self.n_robots, policy.observation_space(), policy.action_space()
        )
        self.policy_config = policy
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._actions: np.ndarray | None = None

    def set_families(self, families: tuple[int, ...]) -> None:
        """Families drawn at the next world resets."""
        for world in self.worlds:
            world.families = tuple(families)

    def reset(self):
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return _concatenate([world.reset() for world in self.worlds])

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        velocities = self.policy_config.action_to_velocity(self._actions)
        r = self.n_robots
        observations, rewards, dones, infos = [], [], [], []
        for index, world in enumerate(self.worlds):
            obs, reward, _, truncated, world_infos = world.step(
                velocities[index * r : (index + 1) * r]
            )
            slots = slice(index * r, (index + 1) * r)
            self._returns[slots] += reward
            self._lengths[slots] += 1
            done = world.done
            if done:
                for i, info in enumerate(world_infos):
                    slot = index * r + i
                    info["terminal_observation"] = {k: v[i] for k, v in obs.items()}
                    info["TimeLimit.truncated"] = bool(truncated[i])
                    info["episode"] = {
                        "r": float(self._returns[slot]),
                        "l": int(self._lengths[slot]),
                        "arrived": info["arrived"],
                        "collided": info["collided"],
                        "family": world.family,
                    }
                self._returns[slots] = 0.0
                self._lengths[slots] = 0
                obs = world.reset()
            observations.append(obs)
            rewards.append(reward)
            dones.append(np.full(r, done))
            infos.extend(world_infos)
        return _concatenate(observations), np.concatenate(rewards), np.concatenate(dones), infos

    def close(self) -> None:
        return None

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [
            getattr(self.worlds[i // self.n_robots], attr_name) for i in self._get_indices(indices)
        ]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for i in self._get_indices(indices):
            setattr(self.worlds[i // self.n_robots], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        return [
            getattr(self.worlds[i // self.n_robots], method_name)(*method_args, **method_kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def seed(self, seed: int | None = None):
        for offset, world in enumerate(self.worlds, start=self.first_world):
            world.rng = np.random.default_rng(None if seed is None else seed + offset)
        return [seed] * self.num_envs


def _serve(connection, env: RecognitionVecEnv) -> None:
    """Worker loop: run ``(method, args, kwargs)`` requests on ``env`` until ``close``."""
    try:
        while True:
            method, args, kwargs = connection.recv()
            if method == "close":
                break
            try:
                connection.send((True, getattr(env, method)(*args, **kwargs)))
            except Exception:  # sent back: the trainer raises it with this traceback
                connection.send((False, traceback.format_exc()))
    except (EOFError, KeyboardInterrupt):  # the trainer is gone, or Ctrl+C reached the group
        pass
    finally:
        connection.close()


class ProcessVecEnv(VecEnv):
    """A :class:`RecognitionVecEnv`'s worlds split over ``processes`` processes.

    The worlds are split into contiguous groups (``numpy.array_split``); this process keeps
    the first and steps it while each worker steps its own, so slot ``k`` is the same robot
    as in the unsplit env. Workers are spawned (no fork of a process holding torch or OpenCV
    threads) with a pickled copy of their worlds: from then on step, reset and seed through
    this env only, not through the unsplit env's copies.
    """

    def __init__(self, env: RecognitionVecEnv, processes: int) -> None:
        if processes < 1:
            raise UserError(f"env processes: must be >= 1, got {processes}")
        super().__init__(env.num_envs, env.observation_space, env.action_space)
        self.n_robots = env.n_robots
        self.policy_config = env.policy_config
        groups = np.array_split(np.arange(len(env.worlds)), min(processes, len(env.worlds)))
        self.local = RecognitionVecEnv([env.worlds[i] for i in groups[0]])
        # (first slot, slot count) of each group, this process's first
        self._slots = [(int(g[0]) * self.n_robots, len(g) * self.n_robots) for g in groups]
        context = multiprocessing.get_context("spawn")
        self._workers = []
        for group in groups[1:]:
            share = RecognitionVecEnv([env.worlds[i] for i in group], first_world=int(group[0]))
            ours, theirs = context.Pipe()
            process = context.Process(target=_serve, args=(theirs, share), daemon=True)
            process.start()
            theirs.close()
            self._workers.append((ours, process))
        self._actions: np.ndarray | None = None

    @property
    def worker_pids(self) -> list[int]:
        """Process ids of the workers (for CPU accounting)."""
        return [process.pid for _, process in self._workers]

    def _request(self, worker: int, method: str, *args, **kwargs) -> None:
        self._workers[worker][0].send((method, args, kwargs))

    def _reply(self, worker: int) -> Any:
        connection, process = self._workers[worker]
        try:
            ok, value = connection.recv()
        except EOFError as exc:
            raise RuntimeError(
                f"environment worker {process.pid} exited (code {process.exitcode})"
            ) from exc
        if not ok:
            raise RuntimeError(f"environment worker {process.pid} failed:\n{value}")
        return value

    def _everywhere(self, method: str, *args) -> list[Any]:
        """``method(*args)`` on every group, the workers' running meanwhile."""
        for w in range(len(self._workers)):
            self._request(w, method, *args)
        local = getattr(self.local, method)(*args)
        return [local, *(self._reply(w) for w in range(len(self._workers)))]

    def set_families(self, families: tuple[int, ...]) -> None:
        """Families drawn at the next world resets, in every process."""
        self._everywhere("set_families", tuple(families))

    def reset(self):
        return _concatenate(self._everywhere("reset"))

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        for w, (first, count) in enumerate(self._slots[1:]):
            self._request(w, "step", actions[first : first + count])
        self._actions = actions[: self._slots[0][1]]

    def step_wait(self):
        parts = [self.local.step(self._actions)]
        parts += [self._reply(w) for w in range(len(self._workers))]
        observations = _concatenate([p[0] for p in parts])
        rewards = np.concatenate([p[1] for p in parts])
        dones = np.concatenate([p[2] for p in parts])
        infos = [info for p in parts for info in p[3]]
        return observations, rewards, dones, infos

    def seed(self, seed: int | None = None):
        self._everywhere("seed", seed)
        return [seed] * self.num_envs

    def close(self) -> None:
        for connection, process in self._workers:
            try:
                connection.send(("close", (), {}))
            except OSError:  # the worker is gone already
                pass
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
            connection.close()
        self._workers = []

    def _grouped(self, method: str, indices, *args, **kwargs) -> list[Any]:
        """``method(*args, indices=...)`` on the groups holding ``indices``, in their order."""
        order = list(self._get_indices(indices))
        per_group: list[list[int]] = [[] for _ in self._slots]
        for i in order:
            g = next(g for g, (first, count) in enumerate(self._slots) if i < first + count)
            per_group[g].append(i - self._slots[g][0])
        for w, local_indices in enumerate(per_group[1:]):
            self._request(w, method, *args, indices=local_indices, **kwargs)
        results = [getattr(self.local, method)(*args, indices=per_group[0], **kwargs)]
        results += [self._reply(w) for w in range(len(self._workers))]
        if results[0] is None:  # set_attr returns nothing
            return []
        by_slot = {
            self._slots[g][0] + i: value
            for g, (local_indices, values) in enumerate(zip(per_group, results, strict=True))
            for i, value in zip(local_indices, values, strict=True)
        }
        return [by_slot[i] for i in order]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return self._grouped("get_attr", indices, attr_name)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._grouped("set_attr", indices, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        return self._grouped("env_method", indices, method_name, *method_args, **method_kwargs)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
