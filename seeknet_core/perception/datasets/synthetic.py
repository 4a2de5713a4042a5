"""Synthetic amodal person data from the simulator's camera, written to and read from disk.

Generation (``generate``): for each episode, a world of scenario family ``families[e % n]`` is
built with seed ``seed * 100003 + e``; people get random clothing, skin and hair colours, and
the camera a random brightness (``lighting``) and pixel noise. How the robot moves while recording
is the ``motion`` option (a :class:`RobotMotion`). By default (:class:`RandomAimMotion`, what
``seeknet make-perception-data`` writes) it moves with random velocity commands and, before each
rendered frame, is turned with probability ``aim_probability`` towards a random person (plus
Gaussian jitter), so that most frames contain people, seen whole, cut by the image border, or
hidden behind others and obstacles. Another motion (for example a navigation controller
driving the robot along its path, ``seeknet_core.evaluation.training_views``) gives the same
appearance, lighting and noise randomisation along other views.

On-disk format (``format = "seeknet-perception-synthetic"``, ``version = 1``), one folder:

- ``meta.json``: format, version, families, frame count, seed, generator and camera settings,
  the list of shard files, the command that made it, and ``motion`` (the motion's
  ``describe()``) when it is not the default.
- ``shard_NNNNN.npz`` (numpy ``savez_compressed``), with N frames and M person rows:

  ============== ======================= ==================================================
  key            shape, dtype            meaning
  ============== ======================= ==================================================
  rgb            (N, H, W, 3) uint8      the camera image, RGB
  instance_labels (N, H, W) uint16       person_id + 1 on visible pixels, 0 elsewhere
  people         (M,) GT_PERSON_DTYPE    people with at least one amodal pixel in the image
  people_frame   (M,) int32              frame (0..N-1) of each people row
  amodal_bits    (M, H, ceil(W/8)) uint8 ``np.packbits(amodal_mask, axis=-1)`` of each row
  family         (N,) int32              scenario family of each frame
  episode_seed   (N,) int64              seed of the episode (``build_scenario`` seed)
  step           (N,) int32              simulation step of the frame in its episode
  ============== ======================= ==================================================

Boxes in ``people`` are the simulator's: amodal and visible boxes as pixel edges clipped to
the image, ``visible_fraction`` = visible / amodal pixels in the image.
"""

from __future__ import annotations

import json
import math
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from seeknet_core.config import (
    help_field,
    load_json_object,
    non_negative_int,
    positive_int,
    to_dict,
)
from seeknet_core.errors import UserError
from seeknet_core.perception.datasets.common import Sample
from seeknet_core.records import GT_PERSON_DTYPE

FORMAT = "seeknet-perception-synthetic"
VERSION = 1

# Colour palettes for appearance randomisation (RGB). Skin tones span light to dark
# (roughly the Fitzpatrick range); hair is black, browns, blond, grey.
SKIN_TONES = ((255, 220, 190), (234, 192, 160), (224, 172, 140), (198, 134, 100),
              (160, 100, 70), (120, 74, 50), (88, 56, 40))  # fmt: skip
HAIR_TONES = ((20, 18, 16), (50, 35, 25), (96, 64, 40), (170, 130, 80), (200, 180, 130),
              (150, 150, 150))  # fmt: skip


@dataclass(frozen=True)
class SyntheticConfig:
    """Settings of the synthetic data generator."""

    families: tuple[int, ...] = help_field((1, 2, 3, 4), "scenario families to draw from")
    frames: int = help_field(3000, "number of frames to write")
    frames_per_episode: int = help_field(4, "frames rendered per episode (world layout)")
    steps_between_frames: int = help_field(4, "simulation steps between two rendered frames")
    aim_probability: float = help_field(
        0.8, "probability the robot is turned towards a random person before a frame"
    )
    aim_jitter: float = help_field(0.35, "standard deviation of the aiming error, radians")
    lighting_range: tuple[float, float] = help_field(
        (0.6, 1.3), "range of the camera brightness factor (uniform, 0.1 steps)"
    )
    noise_levels: tuple[float, ...] = help_field(
        (0.0, 2.0, 5.0), "camera pixel noise levels to draw from, 0-255 units"
    )
    randomise_appearance: bool = help_field(True, "random clothing, skin and hair colours")
    shard_size: int = help_field(250, "frames per shard file")

    def __post_init__(self) -> None:
        if not self.families or any(not 1 <= f <= 6 for f in self.families):
            raise ValueError(f"families must be a non-empty list of 1..6, got {self.families}")
        if self.frames < 1 or self.frames_per_episode < 1 or self.shard_size < 1:
            raise ValueError("frames, frames_per_episode and shard_size must be >= 1")
        if not 0.0 <= self.aim_probability <= 1.0:
            raise ValueError(f"aim_probability must be in [0, 1], got {self.aim_probability}")
        low, high = self.lighting_range
        if not 0.0 < low <= high:
            raise ValueError(f"lighting_range must be (low, high) with 0 < low <= high, got "
                             f"{self.lighting_range}")  # fmt: skip
        if not self.noise_levels or min(self.noise_levels) < 0.0:
            raise ValueError(f"noise_levels must be one or more values >= 0, got "
                             f"{self.noise_levels}")  # fmt: skip


def _randomise_people(people: list, rng: np.random.Generator) -> None:
    for person in people:
        look = person.appearance
        person.appearance = replace(
            look,
            shirt=tuple(int(c) for c in rng.integers(20, 236, 3)),
            trousers=tuple(int(c) for c in rng.integers(15, 200, 3)),
            skin=SKIN_TONES[int(rng.integers(len(SKIN_TONES)))],
            hair=HAIR_TONES[int(rng.integers(len(HAIR_TONES)))],
        )


class RobotMotion(Protocol):
    """How the robot moves while recording: the generator's ``motion`` option.

    The generator calls ``start`` once per episode, then re-colours the people (with
    ``randomise_appearance``), then ``advance`` once per recorded frame.
    """

    def start(self, family: int, episode_seed: int, camera: Any) -> Any:
        """Build the episode's world (robot 0 at its start) and return it.

        Args:
            family: scenario family.
            episode_seed: ``build_scenario`` seed of the episode.
            camera: the episode's ``sim_bridge.config.CameraConfig`` (randomised lighting and
                noise); the world must render with it.
        """
        ...

    def advance(self, world: Any, steps: int, rng: np.random.Generator) -> Any:
        """Move robot 0 ``steps`` simulation steps and return the frame to record.

        Args:
            world: the world ``start`` returned.
            steps: ``steps_between_frames``.
            rng: the generator's seeded Generator (for random motions).

        Returns:
            The ``sim_bridge.camera.CameraFrame`` of robot 0 after the steps.
        """
        ...

    def describe(self) -> dict:
        """JSON-able description written to ``meta.json``."""
        ...


@dataclass(frozen=True)
class RandomAimMotion:
    """The default motion: random velocity commands (v ~ U[0, 0.6] m/s, w ~ U[-1, 1] rad/s per
    step), then, with probability ``aim_probability``, the robot is turned towards a random
    person with Gaussian heading jitter ``aim_jitter`` (radians) before the frame."""

    aim_probability: float
    aim_jitter: float

    def start(self, family: int, episode_seed: int, camera: Any) -> Any:
        from sim_bridge.config import SimConfig
        from sim_bridge.world import World

        return World.from_scenario(family, episode_seed, SimConfig(camera=camera))

    def advance(self, world: Any, steps: int, rng: np.random.Generator) -> Any:
        from sim_bridge.camera import render

        robot = world.robots[0]
        for _ in range(steps):
            world.step(np.array([[rng.uniform(0.0, 0.6), rng.uniform(-1.0, 1.0)]]))
        if world.people and rng.random() < self.aim_probability:
            target = world.people[int(rng.integers(len(world.people)))].position
            dx, dy = np.asarray(target, float) - robot.pose[:2]
            pose = robot.pose.copy()
            pose[2] = math.atan2(dy, dx) + rng.normal(0.0, self.aim_jitter)
            robot.pose = pose
        return render(world, 0, world.config.camera, world.rng)

    def describe(self) -> dict:
        return {"name": "random-aim", **to_dict(self)}


def render_frames(
    config: SyntheticConfig, seed: int, motion: RobotMotion | None = None
) -> Iterator[tuple[object, int, int, int]]:
    """Yield ``(CameraFrame, family, episode_seed, step)`` for ``config.frames`` frames.

    Args:
        config: generator settings.
        seed: master seed.
        motion: how the robot moves while recording (None = :class:`RandomAimMotion` with
            ``config.aim_probability`` and ``config.aim_jitter``).
    """
    from sim_bridge.config import CameraConfig

    if motion is None:
        motion = RandomAimMotion(config.aim_probability, config.aim_jitter)
    rng = np.random.default_rng(seed)
    produced, episode = 0, 0
    while produced < config.frames:
        family = config.families[episode % len(config.families)]
        episode_seed = seed * 100003 + episode
        episode += 1
        low, high = config.lighting_range
        lighting = round(float(rng.uniform(low, high)), 1)
        noise = float(rng.choice(config.noise_levels))
        world = motion.start(
            family, episode_seed, CameraConfig(lighting=lighting, noise_std=noise)
        )
        if config.randomise_appearance:
            _randomise_people(world.people, rng)
        for _ in range(config.frames_per_episode):
            frame = motion.advance(world, config.steps_between_frames, rng)
            yield frame, family, episode_seed, world.step_count
            produced += 1
            if produced >= config.frames:
                return


def _write_shard(path: Path, frames: list[tuple[object, int, int, int]]) -> None:
    rgb = np.stack([f.rgb for f, *_ in frames])
    labels = np.stack([f.instance_labels for f, *_ in frames])
    rows, row_frame, bits = [], [], []
    for i, (frame, *_) in enumerate(frames):
        for record in frame.people:
            if record["x_max"] <= record["x_min"]:
                continue  # no amodal pixel in the image
            rows.append(record)
            row_frame.append(i)
            bits.append(np.packbits(frame.amodal_masks[int(record["person_id"])], axis=-1))
    h, w = labels.shape[1:]
    np.savez_compressed(
        path,
        rgb=rgb,
        instance_labels=labels,
        people=np.array(rows, dtype=GT_PERSON_DTYPE),
        people_frame=np.asarray(row_frame, np.int32),
        amodal_bits=(np.stack(bits) if bits else np.zeros((0, h, (w + 7) // 8), np.uint8)),
        family=np.asarray([f for _, f, _, _ in frames], np.int32),
        episode_seed=np.asarray([s for _, _, s, _ in frames], np.int64),
        step=np.asarray([k for *_, k in frames], np.int32),
    )


def generate(
    config: SyntheticConfig,
    out_dir: str | Path,
    seed: int,
    command: str = "",
    progress=None,
    motion: RobotMotion | None = None,
) -> dict:
    """Render ``config.frames`` frames and write them to ``out_dir`` in the format above.

    Args:
        config: generator settings.
        out_dir: destination folder (created; must not already hold a dataset).
        seed: master seed; the same seed and config give the same files.
        command: the command line, recorded in ``meta.json``.
        progress: optional callable ``progress(n)`` called after every frame.
        motion: how the robot moves while recording (None = the default
            :class:`RandomAimMotion` of ``config``).

    Returns:
        The ``meta.json`` contents.
    """
    out = Path(out_dir)
    if (out / "meta.json").exists():
        raise UserError(f"{out}: already holds a dataset (meta.json); choose another folder")
    out.mkdir(parents=True, exist_ok=True)
    shards: list[str] = []
    buffer: list[tuple[object, int, int, int]] = []
    camera = None
    for item in render_frames(config, seed, motion):
        buffer.append(item)
        camera = item[0].rgb.shape
        if progress is not None:
            progress(1)
        if len(buffer) == config.shard_size:
            shards.append(f"shard_{len(shards):05d}.npz")
            _write_shard(out / shards[-1], buffer)
            buffer = []
    if buffer:
        shards.append(f"shard_{len(shards):05d}.npz")
        _write_shard(out / shards[-1], buffer)
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "families": list(config.families),
        "frames": config.frames,
        "seed": seed,
        "image_size": [camera[1], camera[0]] if camera else None,
        "generator": to_dict(config),
        "shards": shards,
        "command": command,
    }
    if motion is not None:
        meta["motion"] = motion.describe()
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    return meta


@dataclass
class SyntheticFrame:
    """One frame read back: the sample plus the simulator's ground-truth rows."""

    sample: Sample
    people: np.ndarray  # (G,) GT_PERSON_DTYPE, same order as sample.boxes
    family: int


def sample_from_arrays(
    rgb: np.ndarray, instance_labels: np.ndarray, people: np.ndarray, amodal: np.ndarray
) -> Sample:
    """A training sample from a frame's image, label image (id + 1), GT rows and amodal masks.

    Args:
        rgb: ``(H, W, 3)`` uint8.
        instance_labels: ``(H, W)`` uint16, person_id + 1 (simulator convention).
        people: ``(G,)`` GT_PERSON_DTYPE rows of the people with amodal pixels in the image.
        amodal: ``(G, H, W)`` bool amodal masks of those rows.

    Labels are renumbered to row index + 1; fully hidden people (visible fraction 0) are
    ignored.
    """
    ids = people["person_id"].astype(np.int64)
    lut = np.zeros(int(max(ids.max(initial=0), instance_labels.max(initial=0))) + 2, np.uint16)
    lut[ids + 1] = np.arange(1, len(ids) + 1, dtype=np.uint16)
    boxes = np.stack([people[k] for k in ("x_min", "y_min", "x_max", "y_max")], 1)
    return Sample(
        image=rgb,
        boxes=boxes.astype(np.float32).reshape(-1, 4),
        instance_labels=lut[instance_labels],
        amodal_masks=amodal,
        visible_fraction=people["visible_fraction"].astype(np.float32),
        ignore=people["visible_fraction"] <= 0.0,
    )


def sample_from_camera_frame(frame) -> tuple[Sample, np.ndarray]:
    """A sample and its GT rows from a ``sim_bridge.camera.CameraFrame`` (people in view only)."""
    rows = frame.people[frame.people["x_max"] > frame.people["x_min"]]
    h, w = frame.instance_labels.shape
    amodal = (
        np.stack([frame.amodal_masks[int(i)] for i in rows["person_id"]])
        if len(rows)
        else (np.zeros((0, h, w), bool))
    )
    return sample_from_arrays(frame.rgb, frame.instance_labels, rows, amodal), rows


class SyntheticDataset:
    """Frames of a dataset folder written by :func:`generate`, read shard by shard.

    Args:
        path: the dataset folder.
        families: keep only frames of these families (None = all).
    """

    def __init__(self, path: str | Path, families: tuple[int, ...] | None = None) -> None:
        self.path = Path(path)
        meta_path = self.path / "meta.json"
        if not meta_path.is_file():
            raise UserError(f"{self.path}: no meta.json (not a synthetic dataset folder)")
        self.meta = load_json_object(meta_path, "a synthetic dataset's meta.json")
        if self.meta.get("format") != FORMAT or self.meta.get("version") != VERSION:
            raise UserError(
                f"{self.path}: format {self.meta.get('format')!r} v{self.meta.get('version')}, "
                f"expected {FORMAT!r} v{VERSION}"
            )
        shards = self.meta.get("shards")
        if not (isinstance(shards, list) and all(isinstance(name, str) for name in shards)):
            raise UserError(f"{meta_path}: shards must be a list of shard file names")
        if families is not None and not set(families) & set(self.meta.get("families", [])):
            raise UserError(
                f"{self.path}: no frames of families {list(families)} (it has families "
                f"{self.meta.get('families')}); pass --families"
            )
        self.families = families

    def describe(self) -> dict:
        """How the dataset was made (format, families, frames, seed, command), for cards."""
        keys = ("format", "version", "families", "frames", "seed", "command")
        return {k: self.meta.get(k) for k in keys}

    def __iter__(self) -> Iterator[SyntheticFrame]:
        for name in self.meta["shards"]:
            shard_path = self.path / name
            if not shard_path.is_file():
                raise UserError(f"{shard_path}: shard listed in meta.json is missing")
            try:
                with np.load(shard_path) as shard:
                    rgb, labels = shard["rgb"], shard["instance_labels"]
                    people, frame_of = shard["people"], shard["people_frame"]
                    bits, family = shard["amodal_bits"], shard["family"]
            except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as exc:
                raise UserError(f"{shard_path}: not a dataset shard ({exc})") from exc
            _check_shard(shard_path, rgb, labels, people, frame_of, bits, family)
            width = rgb.shape[2]
            for i in range(len(rgb)):
                if self.families is not None and int(family[i]) not in self.families:
                    continue
                rows = np.flatnonzero(frame_of == i)
                amodal = np.unpackbits(bits[rows], axis=-1, count=width).astype(bool)
                sample = sample_from_arrays(rgb[i], labels[i], people[rows], amodal)
                sample.source = f"{name}:{i}"
                yield SyntheticFrame(sample, people[rows], int(family[i]))


def _check_shard(path: Path, rgb, labels, people, frame_of, bits, family) -> None:
    """A UserError unless a shard's arrays agree in shape, so that no compiled kernel reads
    past an array (a shard edited or written by another tool)."""
    frames = len(rgb)
    consistent = (
        rgb.ndim == 4 and rgb.shape[3] == 3 and rgb.dtype == np.uint8
        and labels.shape == rgb.shape[:3] and labels.dtype == np.uint16
        and family.shape == (frames,) and frame_of.shape == (len(people),)
        and bits.ndim == 3 and bits.shape[:2] == (len(people), rgb.shape[1])
        and bits.shape[2] * 8 >= rgb.shape[2]
        and (not len(frame_of) or (frame_of.min() >= 0 and frame_of.max() < frames))
    )  # fmt: skip
    if not consistent:
        raise UserError(f"{path}: the shard's arrays do not agree in shape or type")


def add_arguments(parser) -> None:
    parser.add_argument("--out", required=True, help="destination folder (must be new)")
    parser.add_argument(
        "--families", type=int, nargs="+", default=None,
        help="scenario families (default: the config's, else 1 2 3 4; 5 and 6 are held out)",
    )  # fmt: skip
    parser.add_argument(
        "--frames", type=positive_int, default=None,
        help="frames in all (default: the config's, else 3000)",
    )  # fmt: skip
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of worlds and views (default: 0)"
    )
    parser.add_argument("--config", default="", help="YAML file of SyntheticConfig fields")


def run(args) -> int:
    import shlex
    import sys

    from tqdm import tqdm

    from seeknet_core.config import errors_naming, from_dict, load_yaml

    data = load_yaml(args.config) if args.config else {}
    if args.families is not None:  # a flag given overrides the config file
        data["families"] = list(args.families)
    if args.frames is not None:
        data["frames"] = args.frames
    with errors_naming(args.config):
        config = from_dict(SyntheticConfig, data)
    command = "seeknet make-perception-data " + shlex.join(sys.argv[2:])
    with tqdm(total=config.frames, desc="render", unit="frame") as bar:
        meta = generate(config, args.out, args.seed, command, bar.update)
    print(
        json.dumps({"out": str(args.out), "frames": meta["frames"], "shards": len(meta["shards"])})
    )
    return 0
