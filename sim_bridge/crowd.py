"""People motion: a vectorised social-force model with reciprocal avoidance.

Walking people follow waypoint loops; standing people (alone or in conversation groups) keep
their place and are obstacles to the walkers. Each walker's acceleration is the social-force sum
of Helbing & Molnar (1995), "Social force model for pedestrian dynamics", Phys. Rev. E 51:

    a_i = (v0_i * e_i - v_i) / tau                                  (drive toward the waypoint)
        + sum_j  A * exp((r_i + r_j - d*_ij) / B) * n*_ij * w(phi_ij)  (people and robots)
        + sum_k  A_o * exp((r_i - d_ik) / B_o) * n_ik                (walls and obstacles)

where d*_ij and n*_ij are the distance and direction between i and j at their predicted time
of closest approach (Zanlungo, Ikeda & Kanda 2011, see the code), and the anisotropy
``w(phi) = lambda + (1 - lambda) * (1 + cos phi) / 2`` of Helbing et al. (2000), "Simulating
dynamical features of escape panic", Nature 407, makes what is ahead matter more than what is
behind. Every pair of walkers pushes both ways (reciprocal); robots push people but people do
not push robots (robots follow their commands). The model is chosen over ORCA because all its
terms are elementwise over (people x agents) and (people x segments) arrays: one numpy pass per
step, no per-agent linear programs.
"""

from __future__ import annotations

import numpy as np

from sim_bridge.config import CrowdConfig
from sim_bridge.geometry import point_segment_vectors


def social_force_step(
    positions: np.ndarray,
    velocities: np.ndarray,
    targets: np.ndarray,
    preferred_speeds: np.ndarray,
    walking: np.ndarray,
    radii: np.ndarray,
    robot_positions: np.ndarray,
    robot_velocities: np.ndarray,
    robot_radii: np.ndarray,
    seg_start: np.ndarray,
    seg_end: np.ndarray,
    circle_centers: np.ndarray,
    circle_radii: np.ndarray,
    config: CrowdConfig,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Advance all people by one step; standing people do not move.

    Args:
        positions: (P, 2) person positions, metres.
        velocities: (P, 2) person velocities, m/s.
        targets: (P, 2) each walker's current waypoint (ignored for standing people).
        preferred_speeds: (P,) walking speeds, m/s.
        walking: (P,) bool, True for walkers.
        radii: (P,) person radii, metres.
        robot_positions: (R, 2) robot positions, metres.
        robot_velocities: (R, 2) robot velocities in the world frame, m/s.
        robot_radii: (R,) robot radii, metres.
        seg_start: (S, 2) wall and obstacle-edge segment starts.
        seg_end: (S, 2) segment ends.
        circle_centers: (C, 2) round obstacle centres.
        circle_radii: (C,) round obstacle radii.
        config: force constants.
        dt: step, seconds.

    Returns:
        ``(positions, velocities)`` after the step, (P, 2) each (new arrays).
    """
    n_people = len(positions)
    if n_people == 0 or not walking.any():
        return positions.copy(), np.zeros_like(velocities)
    cutoff = config.interaction_cutoff

    to_target = targets - positions
    target_dist = np.maximum(np.hypot(to_target[:, 0], to_target[:, 1]), 1e-9)
    desired = to_target * (preferred_speeds / target_dist)[:, None]
    accel = (desired - velocities) / config.relaxation_time

    # Heading used for the anisotropy: the walking velocity, else the way to the waypoint.
    speed = np.hypot(velocities[:, 0], velocities[:, 1])
    heading = np.where(
        (speed > 1e-3)[:, None],
        velocities / np.maximum(speed, 1e-9)[:, None],
        to_target / target_dist[:, None],
    )

    # People and robots as discs pushing each walker, evaluated at the predicted time of
    # closest approach (Zanlungo, Ikeda & Kanda 2011, "Social force model with explicit
    # collision prediction", EPL 93): two people walking head on push each other sideways
    # long before contact instead of stopping nose to nose.
    agents = np.concatenate([positions, robot_positions])
    agent_vel = np.concatenate([velocities, robot_velocities])
    agent_radii = np.concatenate([radii, robot_radii])
    rel = positions[:, None, :] - agents[None, :, :]  # (P, P + R, 2), from the other to me
    rel_vel = velocities[:, None, :] - agent_vel[None, :, :]
    closing_sq = np.maximum((rel_vel**2).sum(axis=2), 1e-9)
    t_star = np.clip(-(rel * rel_vel).sum(axis=2) / closing_sq, 0.0, config.prediction_horizon)
    predicted = rel + rel_vel * t_star[..., None]
    # Ties (exactly head on) break to each walker's right: a tiny offset along -perp(u).
    predicted[..., 0] += 1e-3 * rel_vel[..., 1] / np.sqrt(closing_sq)
    predicted[..., 1] -= 1e-3 * rel_vel[..., 0] / np.sqrt(closing_sq)
    dist = np.maximum(np.hypot(predicted[..., 0], predicted[..., 1]), 1e-9)
    normal = predicted / dist[..., None]
    now_dist = np.hypot(rel[..., 0], rel[..., 1])
    magnitude = config.agent_strength * np.exp(
        (radii[:, None] + agent_radii[None, :] - dist) / config.agent_range
    )
    cos_phi = -(rel * heading[:, None, :]).sum(axis=2) / np.maximum(now_dist, 1e-9)
    magnitude *= config.anisotropy + (1.0 - config.anisotropy) * 0.5 * (1.0 + cos_phi)
    magnitude[now_dist > cutoff] = 0.0
    magnitude[np.arange(n_people), np.arange(n_people)] = 0.0  # no self-force
    accel += (magnitude[..., None] * normal).sum(axis=1)

    # Walls, obstacle edges and round obstacles.
    if len(seg_start):
        offset, seg_dist = point_segment_vectors(positions, seg_start, seg_end)
        seg_dist = np.maximum(seg_dist, 1e-9)
        push = config.obstacle_strength * np.exp(
            (radii[:, None] - seg_dist) / config.obstacle_range
        )
        push[seg_dist > cutoff] = 0.0
        accel += ((push / seg_dist)[..., None] * offset).sum(axis=1)
    if len(circle_centers):
        rel_c = positions[:, None, :] - circle_centers[None, :, :]
        centre_dist = np.maximum(np.hypot(rel_c[..., 0], rel_c[..., 1]), 1e-9)
        surface_dist = centre_dist - circle_radii[None, :]
        push = config.obstacle_strength * np.exp(
            (radii[:, None] - surface_dist) / config.obstacle_range
        )
        push[surface_dist > cutoff] = 0.0
        accel += ((push / centre_dist)[..., None] * rel_c).sum(axis=1)

    new_velocities = velocities + accel * dt
    new_speed = np.hypot(new_velocities[:, 0], new_velocities[:, 1])
    cap = config.max_speed_factor * preferred_speeds
    scale = np.minimum(1.0, cap / np.maximum(new_speed, 1e-9))
    new_velocities *= scale[:, None]
    new_velocities[~walking] = 0.0
    return positions + new_velocities * dt, new_velocities
