"""Soft-robot behaviour (thesis §4.2.2): rotation invariance, Eq. 4.1 distance, fitness normaliser, feature maps,
and the NSGA-II pieces used by NS-SS."""

from __future__ import annotations

import numpy as np
import pytest

from ss_taichi.evo import nsga2
from ss_taichi.evo.novelty import ArchiveParams, NoveltyArchive, knn_mean, pairwise_distance, trajectory_distance
from ss_taichi.softbody.analysis import rotate_to_x_axis, trajectory_behaviour
from ss_taichi.softbody.evaluate import body_lengths
from ss_taichi.softbody.search import explored_bins, feature_bins


def _com(xy, z=0.001):
    xy = np.asarray(xy, float)
    return np.concatenate([xy, np.full((len(xy), 1), z)], axis=1)


def test_behaviour_is_rotation_and_translation_invariant(rng):
    pts = np.cumsum(rng.normal(size=(41, 2)), axis=0) * 1e-3
    pts -= pts[0]
    behaviours = []
    for angle in (0.0, 0.7, 2.5, -1.9):
        c, s = np.cos(angle), np.sin(angle)
        rotated = pts @ np.array([[c, s], [-s, c]]) + np.array([0.3, -0.2])  # rotate about the start, then move
        behaviours.append(trajectory_behaviour(_com(rotated)[None], [0.005])[0])
    for b in behaviours[1:]:
        assert np.allclose(b, behaviours[0], atol=1e-9)
    traj = behaviours[0].reshape(41, 2)
    assert np.allclose(traj[0], 0.0)                                       # starts at the origin
    assert abs(traj[:, 1].mean()) < 1e-12 and traj[:, 0].mean() > 0          # mean on the +x axis
    # units: body lengths
    assert np.isclose(np.linalg.norm(traj[-1]), np.linalg.norm(pts[-1]) / 0.005)


def test_rotation_of_known_points():
    out = rotate_to_x_axis(np.array([[0.0, 0.0], [0.0, 2.0]]))   # mean (0, 1) -> rotated onto (1, 0)
    assert np.allclose(out, [[0, 0], [2, 0]])
    still = rotate_to_x_axis(np.zeros((3, 2)))
    assert np.allclose(still, 0)


def test_eq_4_1_distance_on_hand_computed_trajectories():
    a = np.array([[0, 0, 3, 4, 6, 8]], float)          # (0,0), (3,4), (6,8)
    b = np.array([[0, 0, 0, 0, 0, 0],                  # distances 0 + 5 + 10 = 15
                  [1, 0, 3, 5, 6, 8]], float)          # distances 1 + 1 + 0 = 2
    assert np.allclose(trajectory_distance(a, b), [[15.0, 2.0]])
    assert np.allclose(pairwise_distance(a, b, "trajectory"), [[15.0, 2.0]])
    assert np.allclose(knn_mean(a, b, 1, "trajectory"), [2.0])
    assert np.allclose(knn_mean(a, b, 2, "trajectory"), [8.5])
    with pytest.raises(ValueError):
        trajectory_distance(a, np.zeros((1, 4)))


def test_archive_holds_trajectories_of_any_length():
    archive = NoveltyArchive(ArchiveParams(threshold=1.0, metric="trajectory"))
    pts = np.array([[0, 0, 1, 0], [0, 0, 1.2, 0], [0, 0, 5, 0]], float)
    assert archive.admission_pass(pts) == 2 and archive.points.shape == (2, 4)


def test_body_lengths_lattice_and_bbox():
    robot = np.zeros((5, 5, 5), np.int8)
    robot[0:2, 0, 0] = 1
    assert np.allclose(body_lengths([robot], 1e-3, "lattice"), [5e-3])
    assert np.allclose(body_lengths([robot], 1e-3, "bbox"), [2e-3])


def test_feature_bins_and_explored_count():
    filled = np.array([0.0, 1.0, 0.5, 0.5, 1 / 27])
    stiff = np.array([0.0, 1.0, 0.1, 0.1, 0.0])
    idx = feature_bins(filled, stiff, 27)
    assert idx.tolist() == [[0, 0], [26, 26], [2, 13], [2, 13], [0, 1]]
    assert explored_bins(filled, stiff, bins=27) == 4
    assert explored_bins(filled, stiff, valid=[False, True, True, True, True], bins=27) == 3


def test_nsga2_ranks_crowding_and_survival(rng):
    # maximised objectives: three on the first front, one dominated
    f = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.2, 0.2]])
    rank, crowd = nsga2.rank_and_crowding(f)
    assert rank.tolist() == [0, 0, 0, 1]
    # pymoo's oracle [inf, 1, inf] on one front (here written as maximised objectives)
    _, cd = nsga2.rank_and_crowding(np.array([[0.0, 100.0], [0.5, 50.0], [1.0, 0.0]]))
    assert np.isinf(cd[0]) and np.isinf(cd[2]) and np.isclose(cd[1], 1.0)
    keep = nsga2.survival(f, 3, rng)
    assert sorted(keep.tolist()) == [0, 1, 2]
    # truncating a front keeps its extremes (infinite crowding)
    line = np.array([[0.0, 4.0], [1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [4.0, 0.0]])
    keep = nsga2.survival(line, 2, rng)
    assert sorted(keep.tolist()) == [0, 4]
    winners = nsga2.tournament(np.array([0, 1]), np.array([1.0, 1.0]), 200, rng)
    assert (winners == 0).mean() > 0.6          # the lower rank wins every mixed pairing
