"""Figures of the evaluation: curves over time with CI bands, the scenario gallery, trajectories.

Matplotlib ``Figure`` objects (no pyplot, no GUI backend, no global state); every function
writes one PNG and returns its path. Curves come as rows ``{label, time, mean, lo, hi}``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure


def plot_curves(
    path: Path,
    curves: Sequence[Mapping[str, Any]],
    title: str,
    ylabel: str,
    xlabel: str = "time since the first frame (s)",
    marks: Sequence[float] = (),
) -> Path:
    """One line per ``label`` with its confidence band; vertical dotted lines at ``marks``.

    Args:
        path: PNG to write.
        curves: rows with keys ``label``, ``time`` (s), ``mean``, ``lo``, ``hi``.
        title: figure title.
        ylabel: y axis label.
        xlabel: x axis label.
        marks: x positions to mark (the table's horizons).
    """
    by_label: dict[str, list[Mapping[str, Any]]] = {}
    for row in curves:
        by_label.setdefault(str(row["label"]), []).append(row)
    figure = Figure(figsize=(7.0, 4.2), dpi=110)
    axes = figure.subplots()
    for label, rows in by_label.items():
        rows = sorted(rows, key=lambda r: float(r["time"]))
        time = np.array([float(r["time"]) for r in rows])
        mean = np.array([float(r["mean"]) for r in rows])
        lo = np.array([float(r["lo"]) for r in rows])
        hi = np.array([float(r["hi"]) for r in rows])
        (line,) = axes.plot(time, mean, label=label, linewidth=1.6)
        band = np.isfinite(lo) & np.isfinite(hi)
        axes.fill_between(time[band], lo[band], hi[band], color=line.get_color(), alpha=0.18)
    for mark in marks:
        axes.axvline(mark, color="0.6", linestyle=":", linewidth=0.8)
    axes.set_title(title)
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=7, loc="best")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    return path


def plot_gallery(path: Path, images: Sequence[tuple[str, np.ndarray]], columns: int = 3) -> Path:
    """A grid of titled RGB images (e.g. one top-down picture per scenario family)."""
    rows = int(np.ceil(len(images) / columns))
    figure = Figure(figsize=(3.6 * columns, 3.4 * rows), dpi=100)
    axes = figure.subplots(rows, columns)
    for index, axis in enumerate(np.atleast_1d(axes).ravel()):
        axis.axis("off")
        if index < len(images):
            title, image = images[index]
            axis.imshow(image)
            axis.set_title(title, fontsize=9)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    return path


def plot_scenario_gallery(path: Path, seed: int = 0, scale: float = 30.0) -> Path:
    """The six scenario families (seed ``seed`` of each) as top-down pictures in one PNG."""
    from sim_bridge.scenarios import FAMILY_NAMES, HELD_OUT_FAMILIES
    from sim_bridge.topdown import render_topdown
    from sim_bridge.world import World

    images = []
    for family, name in sorted(FAMILY_NAMES.items()):
        world = World.from_scenario(family, seed)
        held_out = " (held out)" if family in HELD_OUT_FAMILIES else ""
        images.append((f"{family}: {name}{held_out}", render_topdown(world, scale=scale)))
    return plot_gallery(path, images)


def map_extent(bounds: Sequence[float], image_shape: Sequence[int], scale: float):
    """``imshow`` extent (left, right, bottom, top) in metres of a ``render_topdown`` picture.

    The picture covers ``bounds`` plus a margin on every side; the margin is read back from the
    picture's size so that map coordinates can be plotted on it directly.
    """
    x_min, y_min, x_max, y_max = bounds
    margin_x = 0.5 * (image_shape[1] / scale - (x_max - x_min))
    margin_y = 0.5 * (image_shape[0] / scale - (y_max - y_min))
    return (x_min - margin_x, x_max + margin_x, y_min - margin_y, y_max + margin_y)


ROBOT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")  # the paper: blue, orange


def plot_trajectories(
    path: Path, runs: Sequence[Mapping[str, Any]], scale: float = 30.0, columns: int = 3
) -> Path:
    """Each run's robot paths on its world's top-down picture, with viewpoints and confidences.

    Like the paper's result figure: each robot's trajectory in its colour (robot 1 blue, robot
    2 orange), viewpoints as yellow dots, each labelled with the confidence seen from there.

    Args:
        path: PNG to write.
        runs: mappings with ``label``; ``family``, ``seed`` and optionally ``layout_robots``
            (the world, drawn at its start as ``World.from_scenario(family, seed,
            n_robots=layout_robots)``); per robot, lists of ``trajectories`` (T, 2) metres,
            ``viewpoints`` (V, 2) metres and ``confidences`` (V,) in [0, 1] (NaN: none).
        scale: pixels per metre of the background.
        columns: subplots per row.
    """
    from sim_bridge.topdown import render_topdown
    from sim_bridge.world import World

    rows = int(np.ceil(len(runs) / columns))
    figure = Figure(figsize=(4.2 * columns, 3.8 * rows), dpi=100)
    axes = np.atleast_1d(figure.subplots(rows, columns)).ravel()
    for axis in axes:
        axis.axis("off")
    for axis, run in zip(axes, runs, strict=False):
        world = World.from_scenario(
            int(run["family"]), int(run["seed"]), n_robots=int(run.get("layout_robots", 1))
        )
        image = render_topdown(world, scale=scale)
        axis.imshow(image, extent=map_extent(world.spec.bounds, image.shape, scale))
        paths = zip(run["trajectories"], run["viewpoints"], run["confidences"], strict=True)
        for robot, (trajectory, viewpoints, confidences) in enumerate(paths):
            trajectory = np.asarray(trajectory, float).reshape(-1, 2)
            colour = ROBOT_COLOURS[robot % len(ROBOT_COLOURS)]
            axis.plot(trajectory[:, 0], trajectory[:, 1], color=colour, linewidth=2.0)
            points = np.asarray(viewpoints, float).reshape(-1, 2)
            axis.scatter(points[:, 0], points[:, 1], s=28, color="gold", edgecolor="black",
                         zorder=3)  # fmt: skip
            for (x, y), confidence in zip(points, confidences, strict=True):
                if np.isfinite(confidence):
                    axis.annotate(f"{confidence:.2f}", (x, y), textcoords="offset points",
                                  xytext=(4, 4), fontsize=7, color=colour)  # fmt: skip
        axis.set_title(str(run["label"]), fontsize=9)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    return path
