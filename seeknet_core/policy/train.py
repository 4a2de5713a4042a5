"""PPO training of the SeekNet policy (stable-baselines3), CrowdMove style.

Every robot of every world is one slot of a ``VecEnv`` (``vec_env.RecognitionVecEnv``, split
over ``env_processes`` processes by ``vec_env.ProcessVecEnv`` during PPO), so all robots share
the policy's parameters, as in CrowdMove.
A curriculum widens the scenario families as training progresses (family 1 first, then 1-2,
1-3, 1-4). Progress shows with tqdm (the warm start's rounds, then PPO's steps); SB3's logger
writes ``progress.csv`` and this module writes ``episodes.csv`` (one row per finished robot
episode); checkpoints (SB3 zip, for
``--resume``) every ``checkpoint_every`` steps; the final policy is exported as a state dict
and a JSON card (``network.save_policy``) with a learning-curve PNG.

Usage: ``seeknet train-policy --config config/policy.yaml --out runs/policy``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger, configure
from stable_baselines3.common.vec_env import VecEnv
from tqdm import tqdm

from seeknet_core.config import (
    ConfigError,
    errors_naming,
    from_dict,
    help_field,
    load_yaml,
    non_negative_int,
    positive_float,
    to_dict,
)
from seeknet_core.errors import UserError, check_output_file
from seeknet_core.policy.env import EmbodiedRecognitionEnv, EnvConfig, GroundTruthView
from seeknet_core.policy.network import PolicyConfig, SeekNetPolicy, policy_kwargs, save_policy
from seeknet_core.policy.surrogate import ConfidenceSurrogate, provisional_surrogate
from seeknet_core.policy.vec_env import ProcessVecEnv, RecognitionVecEnv
from seeknet_core.rewards import RewardConfig

CHECKPOINT_DIR = Path(__file__).resolve().parents[1] / "checkpoints"
DEFAULT_POLICY = CHECKPOINT_DIR / "policy_default.pt"
DEFAULT_SURROGATE = CHECKPOINT_DIR / "policy_surrogate.json"

# Training-size network: 32x32 masks and narrower f_human (README/docs: throughput on 2 cores).
TRAINING_POLICY = PolicyConfig(mask_size=32, human_channels=(8, 16, 16, 16))


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """PPO training settings (defaults: the committed default policy's run)."""

    env: EnvConfig = help_field(
        EnvConfig(
            policy=TRAINING_POLICY,
            rewards=RewardConfig(confidence_reference="best", min_rise=0.02),
        ),
        "the environment (its policy field shapes the network)",
    )
    n_worlds: int = help_field(8, "worlds stepped in the vectorised env (slots = worlds x robots)")
    total_steps: int = help_field(200_000, "environment steps (robot transitions) to train")
    n_steps: int = help_field(128, "steps per slot per PPO rollout")
    batch_size: int = help_field(256, "PPO minibatch size")
    n_epochs: int = help_field(3, "PPO epochs per rollout")
    learning_rate: float = help_field(4e-5, "RMSProp learning rate (paper: 0.00004)")
    rmsprop_eps: float = help_field(5e-5, "RMSProp epsilon (paper: 0.00005)")
    gamma: float = help_field(0.99, "discount factor")
    gae_lambda: float = help_field(0.95, "GAE lambda")
    clip_range: float = help_field(0.2, "PPO clip range")
    ent_coef: float = help_field(0.01, "entropy bonus coefficient")
    vf_coef: float = help_field(0.5, "value loss coefficient")
    max_grad_norm: float = help_field(0.5, "gradient norm clip")
    curriculum: tuple[float, ...] = help_field(
        (0.0, 0.15, 0.3, 0.5),
        "training progress (0-1) at which families 1, 2, 3, 4 join the pool",
    )
    checkpoint_every: int = help_field(20_000, "steps between resumable checkpoints")
    surrogate: str = help_field(
        "", "surrogate JSON; empty = the packaged fit if present, else the provisional one"
    )
    seed: int = help_field(0, "seed of PPO and of the worlds")
    threads: int = help_field(
        1, "torch CPU threads (the PPO update; rollouts use 1 while env workers run)"
    )
    env_processes: int = help_field(
        1,
        "processes stepping the worlds during PPO rollouts: this one plus env_processes - 1"
        " spawned workers, each with its share of the n_worlds worlds (the warm start steps"
        " them in this process)",
    )
    time_budget_s: float = help_field(
        0.0,
        "stop PPO after this many wall-clock seconds of it this session (0 = no limit);"
        " resumable; the warm start before it is not counted",
    )
    pretrain_samples: int = help_field(
        0,
        "warm start: robot transitions of the pretrain_expert baseline imitated (behaviour"
        " cloning of its actions, value regression on its returns) before PPO; 0 = none",
    )
    pretrain_expert: Literal["ShortestPath", "Greedy"] = help_field(
        "Greedy",
        "the teacher of the warm start: Greedy looks at the weak targets (from privileged"
        " positions; the student sees only masks, LiDAR and the subgoal), then goes to the"
        " goal; ShortestPath only navigates",
    )
    pretrain_look_budget: float = help_field(
        8.0,
        "seconds per episode the Greedy teacher looks at weak targets before it drives to the"
        " goal (GreedyView.look_budget; the evaluated Greedy baseline keeps its 8 s)",
    )
    pretrain_rounds: int = help_field(
        1,
        "DAgger rounds of the warm start (Ross et al. 2011): round 0 rolls the teacher; each"
        " later round rolls the student (the teacher's command with probability 0.5**round),"
        " labels every visited state with the teacher's command, and retrains on all samples so"
        " far; each round adds pretrain_samples; 1 = plain behaviour cloning",
    )
    pretrain_epochs: int = help_field(4, "passes over the warm-start samples per round")
    pretrain_learning_rate: float = help_field(1e-3, "Adam learning rate of the warm start")
    pretrain_value_weight: float = help_field(
        0.02, "weight of the value regression against the imitation loss in the warm start"
    )

    def __post_init__(self) -> None:
        if self.total_steps < 1 or self.n_worlds < 1 or self.n_steps < 1:
            raise ConfigError("total_steps, n_worlds and n_steps must be >= 1")
        if len(self.curriculum) != len(self.env.families):
            raise ConfigError(
                f"curriculum: one start fraction per family in env.families {self.env.families}"
            )
        if list(self.curriculum) != sorted(self.curriculum) or self.curriculum[0] != 0.0:
            raise ConfigError("curriculum: increasing fractions starting at 0.0")
        if self.pretrain_look_budget < 0.0:
            raise ConfigError("pretrain_look_budget must be >= 0 seconds")
        if self.env_processes < 1:
            raise ConfigError(f"env_processes must be >= 1, got {self.env_processes}")
        if self.pretrain_rounds < 1:
            raise ConfigError("pretrain_rounds must be >= 1 (1 = behaviour cloning only)")
        if self.pretrain_expert not in ("ShortestPath", "Greedy"):
            raise ConfigError(
                f"pretrain_expert: 'ShortestPath' or 'Greedy', got {self.pretrain_expert!r}"
            )


def curriculum_families(config: TrainConfig, progress: float) -> tuple[int, ...]:
    """Families in the pool at ``progress`` in [0, 1]."""
    return tuple(
        f
        for f, start in zip(config.env.families, config.curriculum, strict=True)
        if progress >= start
    )


def load_surrogate(path: str) -> ConfidenceSurrogate:
    """The surrogate at ``path``; empty: the packaged fit if present, else the provisional."""
    if path:
        return ConfidenceSurrogate.load(path)
    if DEFAULT_SURROGATE.is_file():
        return ConfidenceSurrogate.load(DEFAULT_SURROGATE)
    return provisional_surrogate()


def make_vec_env(config: TrainConfig, surrogate: ConfidenceSurrogate, make_spec=None):
    """The training ``VecEnv``: ``n_worlds`` worlds seeded ``seed * 1000 + k``."""
    view = GroundTruthView(surrogate)
    worlds = [
        EmbodiedRecognitionEnv(config.env, view, seed=config.seed * 1000 + k, make_spec=make_spec)
        for k in range(config.n_worlds)
    ]
    return RecognitionVecEnv(worlds)


class UpdateThreads(BaseCallback):
    """``threads`` torch threads for the PPO update, one during rollouts.

    During a rollout the env workers (``env_processes > 1``) need the other cores; the
    update runs while they wait.
    """

    def __init__(self, threads: int) -> None:
        super().__init__()
        self.threads = threads

    def _on_rollout_start(self) -> None:
        torch.set_num_threads(1)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        torch.set_num_threads(self.threads)


def split_rollouts(model: PPO, config: TrainConfig) -> list[BaseCallback]:
    """Step ``model``'s env over ``config.env_processes`` processes from now on (1: as is).

    Returns the callbacks ``model.learn`` needs with it (:class:`UpdateThreads`); close
    ``model.get_env()`` after learning to stop the workers.
    """
    if config.env_processes <= 1:
        return []
    model.set_env(ProcessVecEnv(model.get_env(), config.env_processes))
    return [UpdateThreads(config.threads)]


class TrainingCallback(BaseCallback):
    """Curriculum, tqdm progress, per-episode CSV and periodic resumable checkpoints."""

    def __init__(self, config: TrainConfig, out: Path, total: int, start: int) -> None:
        super().__init__()
        self.config = config
        self.out = out
        self.total = total
        self.bar = tqdm(total=total, initial=start, unit="step", smoothing=0.05, mininterval=5)
        self._last_checkpoint = start
        self._last_count = start
        new = not (out / "episodes.csv").is_file()
        self._file = (out / "episodes.csv").open("a", newline="")
        self._csv = csv.writer(self._file)
        if new:
            self._csv.writerow(
                ["step", "wall_s", "family", "episode_return", "length", "arrived", "collided"]
            )
        self._t0 = time.monotonic()
        self._wall_before = 0.0

    def _on_training_start(self) -> None:
        self._update_curriculum()

    def _update_curriculum(self) -> None:
        progress = self.num_timesteps / max(1, self.total)
        self.training_env.set_families(curriculum_families(self.config, progress))

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            episode = info.get("episode")
            if episode is not None:
                self._csv.writerow(
                    [
                        self.num_timesteps,
                        round(time.monotonic() - self._t0, 1),
                        episode["family"],
                        round(episode["r"], 3),
                        episode["l"],
                        int(episode["arrived"]),
                        int(episode["collided"]),
                    ]
                )
        self.bar.update(self.num_timesteps - self._last_count)
        self._last_count = self.num_timesteps
        if self.num_timesteps - self._last_checkpoint >= self.config.checkpoint_every:
            self._last_checkpoint = self.num_timesteps
            self.model.save(self.out / "checkpoint.zip")
            self._file.flush()
        budget = self.config.time_budget_s
        return not (budget > 0.0 and time.monotonic() - self._t0 >= budget)

    def _on_rollout_end(self) -> None:
        self._update_curriculum()
        self._file.flush()

    def _on_training_end(self) -> None:
        self.bar.close()
        self._file.close()


def make_expert(config: TrainConfig, surrogate: ConfidenceSurrogate):
    """The warm start's teacher (``config.pretrain_expert``)."""
    from seeknet_core.policy.baselines import GreedyView, ShortestPath

    if config.pretrain_expert == "Greedy":
        return GreedyView(config.env.policy, surrogate, look_budget=config.pretrain_look_budget)
    return ShortestPath()


def expert_samples(
    config: TrainConfig,
    env: RecognitionVecEnv,
    samples: int,
    seed: int,
    student=None,
    beta: float = 1.0,
):
    """Roll ``env`` and label every visited state with the teacher's command on the grid.

    Args:
        config: training settings (the teacher, gamma).
        env: the training env (its worlds are reset here).
        samples: robot transitions to collect (rounded up to whole env steps).
        seed: seed of the teachers' state and of the student/teacher coin.
        student: an SB3 policy; ``None`` = the teacher drives (behaviour cloning).
        beta: per world and step, the probability that the teacher's command is executed
            instead of the student's deterministic action (DAgger's mixture).

    Returns:
        ``(observations dict of (N, ...) arrays, (N,) teacher grid action indices, (N,)
        discounted returns of the executed actions, outcomes)``; a return is cut
        (bootstrapped with 0) where a world's episode ended; ``outcomes`` counts the robot
        episodes that ended (``episodes``, ``arrived``, ``collided``).
    """
    from seeknet_core.policy.baselines import context_from_env

    grid_actions = env.policy_config.action_grid()
    surrogate = env.worlds[0].view.surrogate
    coin = np.random.default_rng(seed)
    experts = []
    obs = env.reset()
    for k, world in enumerate(env.worlds):
        experts.append(make_expert(config, surrogate))
        experts[-1].reset(world.config.n_robots, seed + k)
    observations, actions, rewards, dones = [], [], [], []
    outcomes = {"episodes": 0, "arrived": 0, "collided": 0}
    r = env.n_robots
    while len(actions) * env.num_envs < samples:
        commands = np.concatenate(
            [
                experts[k].act(None, context_from_env(world, world.grid))
                for k, world in enumerate(env.worlds)
            ]
        )
        scale = np.array([1.0, 0.5])  # a w step of the grid is about twice a v step
        labels = np.argmin(
            np.linalg.norm((commands[:, None] - grid_actions[None]) * scale, axis=-1), axis=1
        )
        executed = labels
        if student is not None:
            own, _ = student.predict(obs, deterministic=True)
            teacher_drives = np.repeat(coin.random(len(env.worlds)) < beta, r)
            executed = np.where(teacher_drives, labels, np.asarray(own).reshape(-1))
        observations.append({key: value.copy() for key, value in obs.items()})
        obs, reward, done, infos = env.step(executed)
        for info in infos:
            if "episode" in info:
                outcomes["episodes"] += 1
                outcomes["arrived"] += int(info["episode"]["arrived"])
                outcomes["collided"] += int(info["episode"]["collided"])
        actions.append(labels)
        rewards.append(reward)
        dones.append(done)
        for k, world in enumerate(env.worlds):
            if done[k * r]:  # the world was reset: new map, fresh expert state
                experts[k].reset(world.config.n_robots, seed + k)
    rewards_arr, dones_arr = np.array(rewards), np.array(dones)
    returns = np.zeros_like(rewards_arr, dtype=np.float64)
    running = np.zeros(env.num_envs)
    for t in range(len(rewards_arr) - 1, -1, -1):
        running = rewards_arr[t] + config.gamma * running * (~dones_arr[t])
        returns[t] = running
    stacked = {key: np.concatenate([o[key] for o in observations]) for key in observations[0]}
    return stacked, np.concatenate(actions), returns.reshape(-1), outcomes


def fit_to_teacher(policy, config: TrainConfig, observations, actions, returns, rng) -> list:
    """``pretrain_epochs`` of cross-entropy to the teacher's actions plus value regression."""
    policy.set_training_mode(True)
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.pretrain_learning_rate)
    n = len(actions)
    history = []
    for _ in range(config.pretrain_epochs):
        order = rng.permutation(n)
        losses, agree = [], []
        for start in range(0, n, config.batch_size):
            batch = order[start : start + config.batch_size]
            obs = {k: torch.as_tensor(v[batch]) for k, v in observations.items()}
            target = torch.as_tensor(actions[batch])
            values, log_prob, _ = policy.evaluate_actions(obs, target)
            value_loss = torch.nn.functional.mse_loss(
                values.flatten(), torch.as_tensor(returns[batch], dtype=torch.float32)
            )
            loss = -log_prob.mean() + config.pretrain_value_weight * value_loss
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), config.max_grad_norm)
            optimizer.step()
            losses.append(loss.item())
            with torch.no_grad():
                best = policy.get_distribution(obs).distribution.probs.argmax(1)
            agree.append(float((best == target).float().mean()))
        history.append({"loss": float(np.mean(losses)), "expert_agreement": float(np.mean(agree))})
    policy.set_training_mode(False)
    return history


def pretrain(model: PPO, config: TrainConfig, env: RecognitionVecEnv, out: Path) -> dict:
    """Warm start: DAgger rounds (round 0 = behaviour cloning) imitating the teacher.

    Writes ``out/pretrain.json``: per round the samples so far, the probability that the
    teacher's command was executed, the finished episodes' arrival and collision counts, and
    the loss and agreement with the teacher per epoch.
    """
    started = time.monotonic()
    rng = np.random.default_rng(config.seed)
    data: list[tuple] = []
    rounds = []
    for round_index in tqdm(range(config.pretrain_rounds), desc="warm start", unit="round"):
        student = None if round_index == 0 else model.policy
        beta = 0.5**round_index
        *samples, outcomes = expert_samples(
            config, env, config.pretrain_samples, config.seed + 7919 * round_index,
            student=student, beta=beta,
        )  # fmt: skip
        data.append(samples)
        observations = {k: np.concatenate([d[0][k] for d in data]) for k in data[0][0]}
        actions = np.concatenate([d[1] for d in data])
        returns = np.concatenate([d[2] for d in data])
        history = fit_to_teacher(model.policy, config, observations, actions, returns, rng)
        rounds.append(
            {
                "round": round_index,
                "teacher_probability": beta,  # 1.0 in round 0: the teacher drives
                "samples": len(actions),
                **outcomes,
                "epochs": history,
            }
        )
        tqdm.write(json.dumps({k: v for k, v in rounds[-1].items() if k != "epochs"}))
        sys.stdout.flush()
    summary = {
        "expert": config.pretrain_expert,
        "wall_s": round(time.monotonic() - started, 1),
        "rounds": rounds,
    }
    (out / "pretrain.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def build_model(config: TrainConfig, env: VecEnv, out: Path | None) -> PPO:
    """A fresh PPO with the SeekNet policy and the paper's RMSProp settings."""
    kwargs = policy_kwargs(config.env.policy)
    kwargs["optimizer_kwargs"] = {"eps": config.rmsprop_eps}
    model = PPO(
        SeekNetPolicy,
        env,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        vf_coef=config.vf_coef,
        max_grad_norm=config.max_grad_norm,
        policy_kwargs=kwargs,
        seed=config.seed,
        device="cpu",
        verbose=0,
    )
    model.set_logger(run_logger(out))
    return model


def run_logger(out: Path | None) -> Logger:
    """SB3's CSV logger into ``out``, or a silent one: without a logger of its own, SB3 makes
    an empty ``SB3-<time>`` folder in the system temp directory on every ``learn``."""
    return configure(str(out), ["csv"]) if out is not None else Logger(None, [])


def git_revision() -> str:
    """Short git revision of the source tree ('unknown' outside a checkout)."""
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def train(
    config: TrainConfig,
    out: Path,
    resume: bool = False,
    make_spec=None,
    progress_csv: bool = True,
) -> tuple[PPO, dict]:
    """Train (or resume) and return the model and a summary.

    Args:
        config: training settings.
        out: run directory (``checkpoint.zip``, ``progress.csv``, ``episodes.csv``,
            ``train_config.yaml``).
        resume: continue from ``out/checkpoint.zip`` up to ``config.total_steps``.
        make_spec: optional ``seed -> WorldSpec`` (tiny worlds for tests) instead of families.
        progress_csv: write SB3's ``progress.csv`` logger output.
    """
    torch.set_num_threads(config.threads)
    out.mkdir(parents=True, exist_ok=True)
    surrogate = load_surrogate(config.surrogate)
    env = make_vec_env(config, surrogate, make_spec)
    checkpoint = out / "checkpoint.zip"
    if resume:
        if not checkpoint.is_file():
            raise UserError(f"{checkpoint}: nothing to resume from")
        model = PPO.load(checkpoint, env=env, device="cpu")
        model.set_logger(run_logger(out if progress_csv else None))
    else:
        model = build_model(config, env, out if progress_csv else None)
        if config.pretrain_samples > 0:
            pretrain(model, config, env, out)
            env.reset()
    start = int(model.num_timesteps)
    remaining = max(0, config.total_steps - start)
    callbacks = [TrainingCallback(config, out, config.total_steps, start)]
    callbacks += split_rollouts(model, config)
    t0 = time.monotonic()
    try:
        model.learn(remaining, callback=callbacks, reset_num_timesteps=not resume)
    finally:
        model.get_env().close()
    wall = time.monotonic() - t0
    model.save(checkpoint)
    sessions_path = out / "sessions.json"
    sessions = json.loads(sessions_path.read_text()) if resume and sessions_path.is_file() else []
    sessions.append(
        {"start_step": start, "end_step": int(model.num_timesteps), "wall_s": round(wall, 1)}
    )
    sessions_path.write_text(json.dumps(sessions, indent=2) + "\n")
    steps = int(model.num_timesteps) - start
    summary = {
        "steps": int(model.num_timesteps),
        "wall_s": round(sum(s["wall_s"] for s in sessions), 1),
        "sessions": sessions,
        "steps_per_s_last_session": round(steps / max(wall, 1e-9), 1),
        "surrogate": {"source": surrogate.source, **surrogate.fit},
    }
    warm_start = out / "pretrain.json"
    if warm_start.is_file():
        rounds = json.loads(warm_start.read_text())
        for entry in rounds["rounds"]:
            entry["final_epoch"] = entry.pop("epochs")[-1]
        summary["warm_start"] = rounds
    return model, summary


def episode_table(path: Path) -> np.ndarray:
    """``episodes.csv`` as a structured array (step, return, arrived, collided, ...)."""
    return np.genfromtxt(path, delimiter=",", names=True)


def plot_learning_curve(episodes_csv: Path, png: Path, window: int = 50) -> None:
    """Rolling mean episode return, success and collision rates against env steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = np.atleast_1d(episode_table(episodes_csv))
    if table.size == 0:
        raise UserError(f"{episodes_csv}: no finished episodes to plot")
    k = max(1, min(window, table.size))
    kernel = np.ones(k) / k

    def smooth(values):
        return np.convolve(values, kernel, mode="valid")

    steps = table["step"][k - 1 :]
    fig, (ax_r, ax_s) = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    ax_r.plot(steps, smooth(table["episode_return"]))
    ax_r.set_ylabel(f"episode return ({k}-episode mean)")
    ax_s.plot(steps, smooth(table["arrived"]), label="reached goal")
    ax_s.plot(steps, smooth(table["collided"]), label="collided")
    ax_s.set_ylabel("rate")
    ax_s.set_xlabel("environment steps (robot transitions)")
    ax_s.legend(loc="upper left")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=80)
    plt.close(fig)


def export(
    model: PPO, config: TrainConfig, out: Path, target: Path, summary: dict, command: str
) -> None:
    """Save the policy state dict and its card to ``target`` and the curve beside it."""
    png = target.with_name(target.stem + "_learning_curve.png")
    plot_learning_curve(out / "episodes.csv", png)
    table = np.atleast_1d(episode_table(out / "episodes.csv"))
    last = table[-min(200, table.size) :]
    card = {
        "command": command,
        "seed": config.seed,
        "train_config": to_dict(config),
        "git_revision": git_revision(),
        "learning_curve": png.name,
        "episodes": int(table.size),
        "last_episodes": {
            "n": int(last.size),
            "mean_return": float(np.mean(last["episode_return"])),
            "arrived": float(np.mean(last["arrived"])),
            "collided": float(np.mean(last["collided"])),
        },
        **summary,
    }
    save_policy(model.policy, config.env.policy, target, card)


# ---------------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, help="YAML with a 'train' mapping (TrainConfig)")
    parser.add_argument("--out", type=Path, default=Path("runs/policy"), help="run directory")
    parser.add_argument("--steps", type=int, help="override total_steps")
    parser.add_argument("--seed", type=non_negative_int, help="override seed")
    parser.add_argument("--resume", action="store_true", help="continue out/checkpoint.zip")
    parser.add_argument(
        "--time-budget", type=positive_float,
        help="override time_budget_s: seconds of PPO only; the DAgger warm start runs "
        "before it, uncounted (config/policy_train.yaml's: 10-16 min on 2 cores)",
    )  # fmt: skip
    parser.add_argument(
        "--fit-surrogate",
        type=int,
        metavar="FRAMES",
        help="instead of training: fit the confidence surrogate to the perception network on "
        "FRAMES simulator frames of families 1-4 and write it to --surrogate-out",
    )
    parser.add_argument("--perception", default="", help="segmenter checkpoint for the fit")
    parser.add_argument(
        "--surrogate-out",
        type=Path,
        default=DEFAULT_SURROGATE,
        help=f"where --fit-surrogate writes the surrogate JSON (default {DEFAULT_SURROGATE}; "
        "train with another through the config's surrogate field)",
    )
    parser.add_argument(
        "--export",
        type=Path,
        default=DEFAULT_POLICY,
        help=f"where to write the trained policy (default {DEFAULT_POLICY})",
    )


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    data = load_yaml(args.config) if args.config else {"train": {}}
    if set(data) != {"train"} or not isinstance(data["train"], dict):
        raise ConfigError(
            f"{args.config}: expected one top-level key, train (a mapping of TrainConfig "
            f"fields, as in config/policy_train.yaml), got {sorted(data)}"
        )
    with errors_naming(args.config):
        config = from_dict(TrainConfig, data["train"])
    overrides = {}
    if args.steps is not None:
        overrides["total_steps"] = args.steps
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.time_budget is not None:
        overrides["time_budget_s"] = args.time_budget
    return dataclasses.replace(config, **overrides) if overrides else config


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    if args.fit_surrogate is not None:
        from seeknet_core.policy.surrogate import fit_to_perception

        check_output_file(args.surrogate_out)  # before the fit, not after it
        surrogate = fit_to_perception(args.perception, args.fit_surrogate, seed=config.seed)
        surrogate.save(args.surrogate_out)
        print(json.dumps({"surrogate": str(args.surrogate_out), **surrogate.fit}))
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    import yaml

    (args.out / "train_config.yaml").write_text(yaml.safe_dump({"train": to_dict(config)}))
    model, summary = train(config, args.out, resume=args.resume)
    command = "seeknet train-policy " + shlex.join(sys.argv[2:] if len(sys.argv) > 2 else [])
    export(model, config, args.out, args.export, summary, command)
    print(
        f"trained {summary['steps']} steps in {summary['wall_s']} s "
        f"({summary['steps_per_s_last_session']} steps/s last session); policy -> {args.export}"
    )
    return 0
