"""People motion: a vectorised social-force model with reciprocal avoidance.

Walking people follow waypoint loops; standing people (alone or in conversation groups) keep
their place and are obstacles to the walkers. Each walker's acceleration is the social-force sum
of Helbing & Molnar (1995), "Social force model for pedestrian dynamics", Phys. Rev. E 51:

    a_i = (v0_i * e_i - v_i) / tau                                  (drive toward the waypoint)
        + sum_j  A_j * exp((r_i + r_j - d*_ij) / B_j) * n*_ij * w(phi_ij)  (discs)
        + sum_k  A_o * exp((r_i - d_ik) / B_o) * n_ik                (walls, box edges)

where the discs j are other people and robots (A, B = agent_strength, agent_range) and round
obstacles (A_o, B_o = obstacle_strength, obstacle_range), d*_ij and n*_ij are the distance and
direction between i and j at their predicted time of closest approach (Zanlungo, Ikeda &
Kanda 2011, see the code), and the anisotropy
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
from sim_bridge.geometry import as_complex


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
    # 2D vectors as complex numbers x + iy: one numpy call per vector operation.
    p = as_complex(positions)
    v = as_complex(velocities)

    # Drive: relax toward the preferred velocity, pointing at the waypoint.
    to_target = as_complex(targets) - p
    target_dist = np.abs(to_target) + 1e-9
    accel = (to_target * (preferred_speeds / target_dist) - v) / config.relaxation_time
    # Heading used for the anisotropy: the walking velocity, else the way to the waypoint.
    speed = np.abs(v) + 1e-9
    heading = np.where(speed > 1e-3, v / speed, to_target / target_dist)

    # Discs pushing each walker: people, robots (moving) and round obstacles (still), each
    # evaluated at the predicted time of closest approach (Zanlungo, Ikeda & Kanda 2011,
    # "Social force model with explicit collision prediction", EPL 93): two people walking
    # head on push each other sideways long before contact instead of stopping nose to nose.
    n_moving = n_people + len(robot_positions)
    n_discs = n_moving + len(circle_radii)
    others = np.concatenate([p, as_complex(robot_positions), as_complex(circle_centers)])
    other_v = np.zeros(n_discs, dtype=complex)
    other_v[:n_people] = v
    other_v[n_people:n_moving] = as_complex(robot_velocities)
    disc_radii = np.concatenate([radii, robot_radii, circle_radii])
    strength = np.full(n_discs, config.agent_strength)
    strength[n_moving:] = config.obstacle_strength
    inv_range = np.full(n_discs, 1.0 / config.agent_range)
    inv_range[n_moving:] = 1.0 / config.obstacle_range

    rel = p[:, None] - others  # (P, D), from the other to me
    rel_v = v[:, None] - other_v
    closing = rel_v.real**2 + rel_v.imag**2 + 1e-9
    t_star = -(rel * np.conj(rel_v)).real / closing
    np.clip(t_star, 0.0, config.prediction_horizon, out=t_star)
    # Ties (exactly head on) break to each walker's right: a tiny offset along -i * u.
    predicted = rel + rel_v * (t_star - 1e-3j / np.sqrt(closing))
    predicted_dist = np.abs(predicted) + 1e-9
    now_dist = np.abs(rel) + 1e-9
    magnitude = strength * np.exp((radii[:, None] + disc_radii - predicted_dist) * inv_range)
    cos_phi = -(rel * np.conj(heading)[:, None]).real / now_dist  # 1 when the other is ahead
    magnitude *= config.anisotropy + (1.0 - config.anisotropy) * 0.5 * (1.0 + cos_phi)
    magnitude[now_dist - disc_radii > cutoff] = 0.0
    magnitude[np.arange(n_people), np.arange(n_people)] = 0.0  # no self-force
    accel += (predicted * (magnitude / predicted_dist)).sum(axis=1)

    # Walls and obstacle edges: repulsion from the nearest point of each segment.
    if len(seg_start):
        start = as_complex(seg_start)
        edge = as_complex(seg_end) - start
        to_point = p[:, None] - start  # (P, S)
        u = (to_point * np.conj(edge)).real / np.maximum(np.abs(edge) ** 2, 1e-12)
        np.clip(u, 0.0, 1.0, out=u)
        away = to_point - u * edge
        dist = np.abs(away) + 1e-9
        push = config.obstacle_strength * np.exp((radii[:, None] - dist) / config.obstacle_range)
        push[dist > cutoff] = 0.0
        accel += (away * (push / dist)).sum(axis=1)

    new_v = v + accel * dt
    scale = np.minimum(1.0, config.max_speed_factor * preferred_speeds / (np.abs(new_v) + 1e-9))
    new_v *= scale * walking
    new_velocities = new_v.view(np.float64).reshape(-1, 2)
    return positions + new_velocities * dt, new_velocities
