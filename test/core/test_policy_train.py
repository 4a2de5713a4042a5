"""A 2,000-step PPO smoke run on a tiny world improves the return; the VecEnv contract holds,
split over processes too."""

import dataclasses
import tempfile

import numpy as np
import pytest
import torch

from seeknet_core.config import ConfigError
from seeknet_core.errors import UserError
from seeknet_core.policy.env import EmbodiedRecognitionEnv, EnvConfig, GroundTruthView
from seeknet_core.policy.network import PolicyConfig
from seeknet_core.policy.surrogate import provisional_surrogate
from seeknet_core.policy.train import (
    TrainConfig,
    curriculum_families,
    make_vec_env,
    plot_learning_curve,
    train,
)
from seeknet_core.policy.vec_env import ProcessVecEnv
from sim_bridge.entities import Obstacle, Person, Robot, Wall, WorldSpec

TINY_POLICY = PolicyConfig(
    mask_size=16,
    human_channels=(4, 4, 4, 4),
    z_img_dim=16,
    scan_beams=32,
    z_lidar_dim=32,
    hidden=32,
    v_bins=3,
    w_bins=3,
)


def tiny_world(seed: int) -> WorldSpec:
    """A 6 x 4 m room: goal 3 m straight ahead, one person half hidden behind a low box."""
    rng = np.random.default_rng(seed)
    corners = [(0, 0), (6, 0), (6, 4), (0, 4)]
    walls = [Wall(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    box = Obstacle("square", (3.0, 3.0), (0.6, 0.6), 0.9)
    person = Person(0, np.array([3.6, 3.2]), np.pi)
    robot = Robot(
        0, np.array([1.0, 2.0, rng.uniform(-0.3, 0.3)]), start=(1.0, 2.0), goal=(4.0, 2.0)
    )
    return WorldSpec("tiny", walls, [box], [person], [robot], (0, 0, 6, 4), seed=seed)


def small_config(**changes) -> TrainConfig:
    env = EnvConfig(
        families=(1,), max_steps=60, camera_width=32, camera_height=24, policy=TINY_POLICY
    )
    base = TrainConfig(
        env=env,
        n_worlds=4,
        n_steps=64,
        batch_size=64,
        n_epochs=4,
        total_steps=2000,
        learning_rate=1e-3,
        checkpoint_every=1000,
        curriculum=(0.0,),
        seed=0,
    )
    return dataclasses.replace(base, **changes)


def mean_return(policy, config: TrainConfig, episodes: int = 4) -> float:
    """Deterministic return of ``policy`` on fixed tiny-world seeds."""
    env = EmbodiedRecognitionEnv(
        config.env, GroundTruthView(provisional_surrogate()), make_spec=tiny_world
    )
    returns = []
    policy.set_training_mode(False)
    for episode in range(episodes):
        obs, total = env.reset(seed=100 + episode), 0.0
        while not env.done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, reward, *_ = env.step(config.env.policy.action_to_velocity(action))
            total += float(reward[0])
        returns.append(total)
    return float(np.mean(returns))


def test_ppo_smoke_run_improves_the_return(tmp_path):
    torch.manual_seed(0)
    # Train against the same surrogate the returns are measured with, not the packaged fit.
    surrogate_path = tmp_path / "surrogate.json"
    provisional_surrogate().save(surrogate_path)
    # The paper's goal input and straight-line progress: this tests the PPO loop, and in
    # 2,000 steps the subgoal input improved the return for two of three seeds only (seeds
    # 0, 1, 2: -3.2 -> -20.2, -17.5 -> -10.1, -11.6 -> 27.0; the goal input, seed 0: -15.1 ->
    # 30.5), too noisy for a test.
    paper = dataclasses.replace(TINY_POLICY, goal_input="goal")
    env = dataclasses.replace(small_config().env, policy=paper, progress="euclidean")
    config = small_config(surrogate=str(surrogate_path), env=env)
    from seeknet_core.policy.train import build_model

    untrained = build_model(
        config, make_vec_env(config, provisional_surrogate(), tiny_world), None
    )
    before = mean_return(untrained.policy, config)
    model, summary = train(config, tmp_path, make_spec=tiny_world)
    after = mean_return(model.policy, config)
    assert summary["steps"] >= 2000
    # Driving 3 m to the goal earns 2.5 * 2.5 m of progress + 15 on arrival.
    assert after > before + 5.0, (before, after)
    assert (tmp_path / "checkpoint.zip").is_file()
    rows = np.genfromtxt(tmp_path / "episodes.csv", delimiter=",", names=True)
    assert rows.size > 10
    plot_learning_curve(tmp_path / "episodes.csv", tmp_path / "curve.png")
    assert (tmp_path / "curve.png").stat().st_size > 1000


def test_resume_continues_to_the_new_total(tmp_path):
    config = small_config(total_steps=256, checkpoint_every=10**6)
    train(config, tmp_path, make_spec=tiny_world)
    more = dataclasses.replace(config, total_steps=512, env_processes=2)  # resumes split too
    model, summary = train(more, tmp_path, resume=True, make_spec=tiny_world)
    assert model.num_timesteps == 512
    assert [s["end_step"] for s in summary["sessions"]] == [256, 512]


def test_training_without_a_progress_log_leaves_no_sb3_folder_in_the_temp_directory(
    tmp_path, monkeypatch
):
    scratch = tmp_path / "system_tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))  # where SB3 would make SB3-<time>
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    config = small_config(total_steps=256, checkpoint_every=10**6)
    train(config, tmp_path / "run", make_spec=tiny_world, progress_csv=False)
    train(
        dataclasses.replace(config, total_steps=512),
        tmp_path / "run",
        resume=True,
        make_spec=tiny_world,
        progress_csv=False,
    )
    assert not list(scratch.glob("SB3-*"))
    assert not (tmp_path / "run" / "progress.csv").exists()


def test_vec_env_marks_every_slot_of_a_finished_world_done():
    config = small_config(env=dataclasses.replace(small_config().env, max_steps=5), n_worlds=2)
    vec = make_vec_env(config, provisional_surrogate(), tiny_world)
    obs = vec.reset()
    assert obs["masks"].shape == (2, TINY_POLICY.mask_channels, 16, 16)
    for _ in range(4):
        _, _, dones, _ = vec.step(np.zeros(2, dtype=np.int64))
        assert not dones.any()
    _, rewards, dones, infos = vec.step(np.zeros(2, dtype=np.int64))
    assert dones.all() and rewards.shape == (2,)
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert all("terminal_observation" in info and info["episode"]["l"] == 5 for info in infos)


def test_curriculum_widens_the_families():
    config = TrainConfig()
    assert curriculum_families(config, 0.0) == (1,)
    assert curriculum_families(config, 0.2) == (1, 2)
    assert curriculum_families(config, 1.0) == (1, 2, 3, 4)


def test_curriculum_must_match_the_families():
    with pytest.raises(ValueError, match="curriculum"):
        TrainConfig(curriculum=(0.0, 0.5))


def test_warm_start_imitates_the_shortest_path_expert(tmp_path):
    import json

    from seeknet_core.policy.train import build_model, pretrain

    torch.manual_seed(0)
    config = small_config(pretrain_samples=512, pretrain_epochs=3, pretrain_expert="ShortestPath")
    env = make_vec_env(config, provisional_surrogate(), tiny_world)
    model = build_model(config, env, None)
    summary = pretrain(model, config, env, tmp_path)
    (cloning,) = summary["rounds"]
    assert cloning["samples"] >= 512 and cloning["teacher_probability"] == 1.0
    assert cloning["epochs"][-1]["expert_agreement"] > 0.7
    assert cloning["epochs"][-1]["loss"] < cloning["epochs"][0]["loss"]
    assert json.loads((tmp_path / "pretrain.json").read_text())["expert"] == "ShortestPath"


def test_dagger_rounds_aggregate_student_visited_states(tmp_path):
    from seeknet_core.policy.train import build_model, pretrain

    torch.manual_seed(0)
    config = small_config(
        pretrain_samples=256, pretrain_epochs=2, pretrain_rounds=2, pretrain_expert="ShortestPath"
    )
    env = make_vec_env(config, provisional_surrogate(), tiny_world)
    model = build_model(config, env, None)
    first, second = pretrain(model, config, env, tmp_path)["rounds"]
    assert first["samples"] >= 256 and second["samples"] >= first["samples"] + 256
    assert second["teacher_probability"] == 0.5


class StandingStudent:
    """A student that always sends the grid action closest to (0, 0)."""

    def __init__(self, config):
        grid = config.env.policy.action_grid()
        self.index = int(np.argmin(np.abs(grid).sum(axis=1)))

    def predict(self, obs, deterministic=True):
        return np.full(len(obs["state"]), self.index), None


def test_dagger_executes_the_student_but_records_the_teacher():
    from seeknet_core.policy.train import expert_samples

    config = small_config(pretrain_expert="ShortestPath")
    env = make_vec_env(config, provisional_surrogate(), tiny_world)
    student = StandingStudent(config)
    observations, labels, _, outcomes = expert_samples(
        config, env, 64, seed=0, student=student, beta=0.0
    )
    # state[:, :2] is v_{t-1}: the standing student drove, not the teacher
    assert np.abs(observations["state"][:, :2]).max() < 1e-6
    assert np.mean(labels != student.index) > 0.5  # the labels are the teacher's moves
    assert outcomes["episodes"] == 0


def test_the_default_teacher_is_greedy():
    from seeknet_core.policy.baselines import GreedyView, ShortestPath
    from seeknet_core.policy.train import make_expert

    assert TrainConfig().pretrain_expert == "Greedy"
    assert isinstance(make_expert(TrainConfig(), provisional_surrogate()), GreedyView)
    brief = make_expert(TrainConfig(pretrain_look_budget=3.0), provisional_surrogate())
    assert brief.look_budget == 3.0
    shortest = make_expert(small_config(pretrain_expert="ShortestPath"), provisional_surrogate())
    assert type(shortest) is ShortestPath
    with pytest.raises(ConfigError, match="pretrain_expert"):
        small_config(pretrain_expert="Oracle")


def test_the_process_split_env_steps_exactly_like_the_serial_one():
    config = small_config(env=dataclasses.replace(small_config().env, max_steps=20))
    serial = make_vec_env(config, provisional_surrogate(), tiny_world)
    split = ProcessVecEnv(make_vec_env(config, provisional_surrogate(), tiny_world), 3)
    try:
        serial.seed(7)
        split.seed(7)
        first = serial.reset(), split.reset()
        assert all(np.array_equal(first[0][k], first[1][k]) for k in first[0])
        rng = np.random.default_rng(0)
        episodes = 0
        for _ in range(50):  # 2 resets per world at max_steps 20
            actions = rng.integers(serial.action_space.n, size=serial.num_envs)
            (obs_a, rew_a, done_a, info_a), (obs_b, rew_b, done_b, info_b) = (
                serial.step(actions),
                split.step(actions),
            )
            assert all(np.array_equal(obs_a[k], obs_b[k]) for k in obs_a)
            assert np.array_equal(rew_a, rew_b) and np.array_equal(done_a, done_b)
            assert [i.get("episode") for i in info_a] == [i.get("episode") for i in info_b]
            episodes += int(done_a.sum())
        assert episodes >= 8
    finally:
        split.close()


def test_the_process_split_env_routes_attributes_by_slot():
    config = small_config()
    split = ProcessVecEnv(make_vec_env(config, provisional_surrogate(), tiny_world), 2)
    try:
        assert len(split.worker_pids) == 1
        split.reset()
        split.set_attr("steps", 5, indices=[3])
        split.set_attr("steps", 2, indices=[0])
        assert split.get_attr("steps", indices=[3, 0, 1]) == [5, 2, 0]
        assert split.env_method("goal_distance", indices=[2])[0].shape == (1,)
        with pytest.raises(RuntimeError, match="AttributeError"):  # raised in the worker
            split.env_method("no_such_method", indices=[3])
        split.set_families((1,))
        assert split.get_attr("families") == [(1,)] * 4
    finally:
        split.close()
    with pytest.raises(UserError, match="processes"):
        ProcessVecEnv(make_vec_env(config, provisional_surrogate(), tiny_world), 0)


def test_training_with_env_processes_gives_the_serial_policy(tmp_path):
    config = small_config(total_steps=512, checkpoint_every=10**6)
    models = []
    for processes in (1, 2):
        torch.manual_seed(0)
        out = tmp_path / f"p{processes}"
        model, summary = train(
            dataclasses.replace(config, env_processes=processes), out, make_spec=tiny_world
        )
        assert summary["steps"] == 512
        models.append(model.policy.state_dict())
    assert all(torch.equal(models[0][k], models[1][k]) for k in models[0])
    with pytest.raises(ConfigError, match="env_processes"):
        small_config(env_processes=0)
