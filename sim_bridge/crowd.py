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


class SocialForceCrowd:
    """The social-force model for one episode: per-episode constants are computed once.

    Args:
        config: force constants.
        radii: (P,) person radii, metres.
        preferred_speeds: (P,) walking speeds, m/s.
        walking: (P,) bool, True for walkers (standing people never move).
        robot_radii: (R,) robot radii, metres.
        seg_start: (S, 2) wall and obstacle-edge segment starts; seg_end: (S, 2) ends.
        circle_centers: (C, 2) round obstacle centres; circle_radii: (C,) radii.
    """

    def __init__(
        self,
        config: CrowdConfig,
        radii: np.ndarray,
        preferred_speeds: np.ndarray,
        walking: np.ndarray,
        robot_radii: np.ndarray,
        seg_start: np.ndarray,
        seg_end: np.ndarray,
        circle_centers: np.ndarray,
        circle_radii: np.ndarray,
    ) -> None:
        self.config = config
        n_people, n_robots = len(radii), len(robot_radii)
        self._n_people = n_people
        self._n_moving = n_people + n_robots
        self._walking = np.asarray(walking, dtype=bool)
        self._speed_cap = config.max_speed_factor * np.asarray(preferred_speeds, dtype=float)
        self._pref = np.asarray(preferred_speeds, dtype=float)
        self._radii = np.asarray(radii, dtype=float)[:, None]
        self._circles = as_complex(circle_centers)
        disc_radii = np.concatenate([radii, robot_radii, circle_radii])
        n_discs = len(disc_radii)
        strength = np.full(n_discs, config.agent_strength)
        strength[self._n_moving :] = config.obstacle_strength
        inv_range = np.full(n_discs, 1.0 / config.agent_range)
        inv_range[self._n_moving :] = 1.0 / config.obstacle_range
        # exp((r_i + r_j - d) / B) = exp((r_i + r_j) / B) * exp(-d / B): fold the constant part.
        self._disc_gain = strength * np.exp((self._radii + disc_radii) * inv_range)  # (P, D)
        self._disc_gain[np.arange(n_people), np.arange(n_people)] = 0.0  # no self-force
        self._neg_inv_range = -inv_range
        self._disc_reach = disc_radii + config.interaction_cutoff  # centre distance cut-off
        self._other_v = np.zeros(n_discs, dtype=complex)
        self._aniso_half = 0.5 * (1.0 - config.anisotropy)
        self._aniso_mean = config.anisotropy + self._aniso_half
        self._contact_reach = self._radii + disc_radii  # (P, D) centre distance at contact
        self._contact_reach[np.arange(n_people), np.arange(n_people)] = -np.inf  # not oneself
        # Share of an overlap a walker resolves: half against another walker, all otherwise.
        self._contact_share = np.ones((n_people, n_discs))
        self._contact_share[:, :n_people][:, self._walking] = 0.5
        self._max_step = float(self._speed_cap.max(initial=0.0))
        self._seg_start = as_complex(seg_start)
        self._seg_edge = as_complex(seg_end) - self._seg_start
        self._seg_inv_len_sq = 1.0 / np.maximum(np.abs(self._seg_edge) ** 2, 1e-12)
        self._wall_gain = config.obstacle_strength * np.exp(self._radii / config.obstacle_range)

    def step(
        self,
        positions: np.ndarray,
        velocities: np.ndarray,
        targets: np.ndarray,
        robot_positions: np.ndarray,
        robot_velocities: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance all people by ``dt`` seconds.

        Args:
            positions: (P, 2) person positions, metres.
            velocities: (P, 2) person velocities, m/s.
            targets: (P, 2) each walker's current waypoint (ignored for standing people).
            robot_positions: (R, 2) robot positions, metres.
            robot_velocities: (R, 2) robot velocities in the world frame, m/s.
            dt: step, seconds.

        Returns:
            ``(positions, velocities)`` after the step, (P, 2) each (new arrays).
        """
        config = self.config
        n_people = self._n_people
        if n_people == 0 or not self._walking.any():
            return positions.copy(), np.zeros_like(velocities)
        # 2D vectors as complex numbers x + iy: one numpy call per vector operation.
        p = as_complex(positions)
        v = as_complex(velocities)

        # Drive: relax toward the preferred velocity, pointing at the waypoint.
        to_target = as_complex(targets) - p
        target_dist = np.abs(to_target) + 1e-9
        accel = (to_target * (self._pref / target_dist) - v) / config.relaxation_time
        # Heading used for the anisotropy: the walking velocity, else the way to the waypoint.
        speed = np.abs(v) + 1e-9
        heading = np.where(speed > 1e-3, v / speed, to_target / target_dist)

        # Discs pushing each walker: people, robots (moving) and round obstacles (still), each
        # evaluated at the predicted time of closest approach (Zanlungo, Ikeda & Kanda 2011,
        # "Social force model with explicit collision prediction", EPL 93): two people walking
        # head on push each other sideways long before contact instead of stopping nose to nose.
        others = np.concatenate([p, as_complex(robot_positions), self._circles])
        other_v = self._other_v
        other_v[:n_people] = v
        other_v[n_people : self._n_moving] = as_complex(robot_velocities)
        rel = p[:, None] - others  # (P, D), from the other to me
        rel_v = v[:, None] - other_v
        closing = (rel_v * np.conj(rel_v)).real + 1e-9  # |u|^2
        t_star = -(rel * np.conj(rel_v)).real / closing
        np.clip(t_star, 0.0, config.prediction_horizon, out=t_star)
        # Ties (exactly head on) break to each walker's right: a tiny offset along -i * u.
        predicted = rel + rel_v * (t_star - 1e-3j / np.sqrt(closing))
        predicted_dist = np.abs(predicted) + 1e-9
        now_dist = np.abs(rel) + 1e-9
        magnitude = self._disc_gain * np.exp(predicted_dist * self._neg_inv_range)
        # w(phi) = lambda + (1 - lambda)(1 + cos phi) / 2, cos phi = -rel . heading / |rel|.
        ahead = (rel * np.conj(heading)[:, None]).real
        magnitude *= self._aniso_mean - ahead * (self._aniso_half / now_dist)
        magnitude[now_dist > self._disc_reach] = 0.0
        accel += (predicted * (magnitude / predicted_dist)).sum(axis=1)

        # Walls and obstacle edges: repulsion from the nearest point of each segment.
        if len(self._seg_start):
            to_point = p[:, None] - self._seg_start  # (P, S)
            u = (to_point * np.conj(self._seg_edge)).real * self._seg_inv_len_sq
            np.clip(u, 0.0, 1.0, out=u)
            away = to_point - u * self._seg_edge
            dist_to_walls = np.abs(away) + 1e-9
            push = self._wall_gain * np.exp(dist_to_walls * (-1.0 / config.obstacle_range))
            push[dist_to_walls > config.interaction_cutoff] = 0.0
            accel += (away * (push / dist_to_walls)).sum(axis=1)

        new_v = v + accel * dt
        new_v *= np.minimum(1.0, self._speed_cap / (np.abs(new_v) + 1e-9)) * self._walking
        new_p = p + new_v * dt
        # Bodies do not interpenetrate: a walker that ends the step overlapping someone or
        # something is moved back out along the contact normal (half each between two
        # walkers). Only near contacts, judged from the start-of-step distances.
        step_reach = self._max_step * dt
        if (now_dist < self._contact_reach + step_reach).any():
            others[:n_people] = new_p
            rel = new_p[:, None] - others
            dist = np.abs(rel) + 1e-9
            overlap = np.maximum(self._contact_reach - dist, 0.0) * self._contact_share
            new_p += (rel * (overlap / dist)).sum(axis=1) * self._walking
        if len(self._seg_start) and (dist_to_walls < self._radii + step_reach).any():
            to_point = new_p[:, None] - self._seg_start
            u = (to_point * np.conj(self._seg_edge)).real * self._seg_inv_len_sq
            np.clip(u, 0.0, 1.0, out=u)
            away = to_point - u * self._seg_edge
            dist = np.abs(away) + 1e-9
            overlap = np.maximum(self._radii - dist, 0.0)
            new_p += (away * (overlap / dist)).sum(axis=1) * self._walking
        new_velocities = new_v.view(np.float64).reshape(-1, 2)
        return new_p.view(np.float64).reshape(-1, 2), new_velocities
