"""Target selection: confidence below lambda, Hungarian assignment without duplicates."""

import numpy as np
import pytest

from seeknet_core.policy.targets import (
    TargetConfig,
    assign_targets,
    candidate_targets,
    social_distance_violations,
    viewpoint_distance,
)

CONFIG = TargetConfig(confidence_threshold=0.5, social_distance=1.0, max_range=8.0)


def test_candidates_are_below_lambda_and_unseen_counts_as_zero():
    np.testing.assert_array_equal(candidate_targets([0.9, 0.49, 0.5, np.nan], 0.5), [1, 3])


def test_viewpoint_distance_is_to_the_social_ring():
    np.testing.assert_allclose(viewpoint_distance([[0.0, 0.0]], [[3.0, 0.0]], 1.0), [[2.0]])


def test_two_robots_never_chase_the_same_person():
    robots = np.array([[0.0, 0.0], [0.5, 0.0]])
    people = np.array([[3.0, 0.0], [0.0, 4.0], [6.0, 6.0]])
    confidence = np.array([0.1, 0.2, 0.9])  # the third person is already well detected
    assigned = assign_targets(robots, people, confidence, CONFIG)
    assert assigned.shape == (2, 1)
    assert sorted(assigned[:, 0].tolist()) == [0, 1]
    # Greedy nearest would send both robots to person 0; the Hungarian total is lower:
    # robot 0 -> person 1 (3.0 m) and robot 1 -> person 0 (1.5 m).
    np.testing.assert_array_equal(assigned[:, 0], [1, 0])


def test_more_robots_than_candidates_leaves_slots_empty():
    assigned = assign_targets([[0, 0], [1, 0], [2, 0]], [[4, 0]], [0.1], CONFIG)
    assert sorted(assigned[:, 0].tolist()) == [-1, -1, 0]
    assert assigned[2, 0] == 0  # the closest robot gets the person


def test_people_out_of_range_are_not_assigned():
    assigned = assign_targets([[0, 0]], [[20, 0]], [0.1], CONFIG)
    assert assigned[0, 0] == -1


def test_several_slots_per_robot_are_ordered_by_cost():
    assigned = assign_targets([[0, 0]], [[5, 0], [2, 0], [3, 0]], [0.1, 0.1, 0.1], CONFIG, 2)
    np.testing.assert_array_equal(assigned, [[1, 2]])


def test_social_distance_violations():
    np.testing.assert_array_equal(
        social_distance_violations([[0, 0], [5, 5]], [[0.5, 0.0]], 1.0), [True, False]
    )


def test_bad_lambda_is_rejected():
    with pytest.raises(ValueError, match="confidence_threshold"):
        TargetConfig(confidence_threshold=1.5)
