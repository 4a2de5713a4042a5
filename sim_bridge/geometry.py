"""Vectorised 2D geometry: rays against segments and circles, points against segments.

Everything the simulator sees or bumps into is one of two primitives: a line segment (walls,
the edges of square and rectangular obstacles, map borders) or a circle (round obstacles,
people, robots). The LiDAR, the collision checks and the crowd repulsions all use the functions
here, so what a robot's scan shows is exactly what it can collide with.

All functions work on whole arrays at once (numpy broadcasting, no Python loops over beams).
Units are metres; directions are unit vectors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.entities import Obstacle, Wall

# Static-geometry owner kinds, as stored in StaticGeometry.segment_kind / circle_kind.
KIND_WALL, KIND_OBSTACLE = 0, 1


@dataclass(frozen=True)
class StaticGeometry:
    """Walls and obstacles flattened into arrays, built once per world.

    Attributes:
        seg_start: (S, 2) segment start points, metres.
        seg_end: (S, 2) segment end points, metres.
        segment_kind: (S,) int, KIND_WALL or KIND_OBSTACLE.
        segment_owner: (S,) int, index into ``World.walls`` or ``World.obstacles``.
        circle_center: (C, 2) centres of round obstacles, metres.
        circle_radius: (C,) radii, metres.
        circle_owner: (C,) int, index into ``World.obstacles``.
    """

    seg_start: np.ndarray
    seg_end: np.ndarray
    segment_kind: np.ndarray
    segment_owner: np.ndarray
    circle_center: np.ndarray
    circle_radius: np.ndarray
    circle_owner: np.ndarray

    @classmethod
    def build(cls, walls: list[Wall], obstacles: list[Obstacle]) -> StaticGeometry:
        """Flatten walls (one segment each) and obstacles (4 edges, or one circle if round)."""
        starts, ends, kinds, owners = [], [], [], []
        for index, wall in enumerate(walls):
            starts.append(wall.start)
            ends.append(wall.end)
            kinds.append(KIND_WALL)
            owners.append(index)
        centers, radii, circle_owners = [], [], []
        for index, obstacle in enumerate(obstacles):
            if obstacle.shape == "round":
                centers.append(obstacle.center)
                radii.append(obstacle.radius)
                circle_owners.append(index)
                continue
            corners = obstacle.corners()
            for k in range(4):
                starts.append(corners[k])
                ends.append(corners[(k + 1) % 4])
                kinds.append(KIND_OBSTACLE)
                owners.append(index)
        return cls(
            seg_start=np.asarray(starts, dtype=float).reshape(-1, 2),
            seg_end=np.asarray(ends, dtype=float).reshape(-1, 2),
            segment_kind=np.asarray(kinds, dtype=int),
            segment_owner=np.asarray(owners, dtype=int),
            circle_center=np.asarray(centers, dtype=float).reshape(-1, 2),
            circle_radius=np.asarray(radii, dtype=float),
            circle_owner=np.asarray(circle_owners, dtype=int),
        )


def as_complex(points: np.ndarray) -> np.ndarray:
    """(K, 2) float points as (K,) complex ``x + iy`` (a view when already float64, C order)."""
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    return points.view(np.complex128)[:, 0]


def point_segment_vectors(
    points: np.ndarray, seg_start: np.ndarray, seg_end: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Vectors from the nearest point of each segment to each point.

    Args:
        points: (P, 2) query points, metres.
        seg_start: (S, 2) segment start points.
        seg_end: (S, 2) segment end points.

    Returns:
        ``(offset, distance)``: (P, S, 2) vectors nearest-point -> point and (P, S) their
        lengths in metres.
    """
    edge = seg_end - seg_start  # (S, 2)
    length_sq = np.maximum((edge**2).sum(axis=1), 1e-12)
    rel = points[:, None, :] - seg_start[None, :, :]  # (P, S, 2)
    u = np.clip((rel[..., 0] * edge[:, 0] + rel[..., 1] * edge[:, 1]) / length_sq, 0.0, 1.0)
    offset = rel - u[..., None] * edge[None, :, :]
    return offset, np.sqrt((offset**2).sum(axis=2))


def segments_from_polygon(vertices: np.ndarray, closed: bool = True) -> np.ndarray:
    """Consecutive vertex pairs of a polyline/polygon.

    Args:
        vertices: (K, 2) vertices in order, metres.
        closed: join the last vertex back to the first.

    Returns:
        (K or K-1, 2, 2) segments as (start, end) pairs.
    """
    vertices = np.asarray(vertices, dtype=float)
    ends = np.roll(vertices, -1, axis=0)
    segments = np.stack([vertices, ends], axis=1)
    return segments if closed else segments[:-1]


def point_in_obstacle(points: np.ndarray, obstacle: Obstacle, margin: float = 0.0) -> np.ndarray:
    """(P,) bool: points inside ``obstacle`` grown by ``margin`` metres (its footprint)."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    rel = points - np.asarray(obstacle.center, dtype=float)
    if obstacle.shape == "round":
        return np.hypot(rel[:, 0], rel[:, 1]) < obstacle.radius + margin
    c, s = np.cos(obstacle.yaw), np.sin(obstacle.yaw)
    local_x = c * rel[:, 0] + s * rel[:, 1]
    local_y = -s * rel[:, 0] + c * rel[:, 1]
    return (np.abs(local_x) < 0.5 * obstacle.size[0] + margin) & (
        np.abs(local_y) < 0.5 * obstacle.size[1] + margin
    )
