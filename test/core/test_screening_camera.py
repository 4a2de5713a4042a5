"""Screening views from the simulator's rendered frames: area, bearing and occlusion count."""

import math

import numpy as np
import pytest

from seeknet_core.screening.ensemble import (
    ScreeningConfig,
    ScreeningState,
    ensemble_quality,
    frame_views,
    marker_truth,
)

world_module = pytest.importorskip("sim_bridge.world")
entities = pytest.importorskip("sim_bridge.entities")


def world_with(people, obstacles=()):
    spec = entities.WorldSpec(
        name="screening",
        walls=[],
        obstacles=list(obstacles),
        people=people,
        robots=[entities.Robot(id=0, pose=np.array([0.0, 0.0, 0.0]))],
        bounds=(-1.0, -4.0, 8.0, 4.0),
    )
    return world_module.World.from_spec(spec, seed=0)


def person(pid, x, y, heading, **markers):
    return entities.Person(
        id=pid,
        position=np.array([x, y]),
        heading=heading,
        markers=entities.Markers(**markers),
    )


def test_facing_person_is_screenable_and_back_turned_is_not():
    config = ScreeningConfig()
    world = world_with([person(0, 2.5, 0.0, math.pi), person(1, 2.5, 1.0, 0.0)])
    quality = ensemble_quality(config, frame_views(config, world.camera(0), world.people))
    assert np.all(quality[0] > 0.5)  # facing the camera at 2.5 m: every screener sees
    assert np.all(quality[1] == 0.0)  # back turned: no screener sees the face


def test_distance_lowers_quality():
    config = ScreeningConfig()
    near = world_with([person(0, 2.0, 0.0, math.pi)])
    far = world_with([person(0, 5.5, 0.0, math.pi)])
    q_near = ensemble_quality(config, frame_views(config, near.camera(0), near.people))
    q_far = ensemble_quality(config, frame_views(config, far.camera(0), far.people))
    assert np.all(q_far <= q_near) and q_far.sum() < 0.5 * q_near.sum()


def test_a_shelf_hiding_the_face_blocks_face_screeners():
    config = ScreeningConfig()
    shelf = entities.Obstacle(shape="rectangle", center=(1.5, 0.0), size=(0.3, 1.0), height=2.2)
    world = world_with([person(0, 3.0, 0.0, math.pi)], obstacles=[shelf])
    quality = ensemble_quality(config, frame_views(config, world.camera(0), world.people))
    assert np.all(quality == 0.0)


def test_state_reads_markers_from_people():
    config = ScreeningConfig()
    away = person(1, 2.0, 1.5, math.atan2(1.5, 2.0))  # back turned squarely to the camera
    people = [person(0, 2.0, 0.0, math.pi, cough=True, mask_worn=True), away]
    world = world_with(people)
    truth = marker_truth(world.people)
    np.testing.assert_array_equal(truth, [[True, False, True], [False, False, False]])
    state = ScreeningState(config, np.array([p.id for p in world.people]), truth)
    rng = np.random.default_rng(0)
    for _ in range(10):
        state.observe_frame(frame_views(config, world.camera(0), world.people), rng)
    # Person 0 is screened within the 10 frames, then frozen; person 1 is never seen.
    assert state.screened().tolist() == [True, False]
    assert 1 <= state.frames_observed[0].max() < 10 and state.frames_observed[1].max() == 0
    probability = state.probability()
    assert probability[0, 0] > 0.8 and probability[0, 2] > 0.8 and probability[0, 1] < 0.2
    np.testing.assert_array_equal(state.correct(), [True, False])
