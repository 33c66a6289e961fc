"""Object nodes and v_object, eqs. (4)-(6) (clue_drake.core.object_cues)."""

import numpy as np
import pytest

from clue_drake.core.grid import FREE, OCCUPIED, GridLayer, GridSpec
from clue_drake.core.object_cues import ObjectCueMap, ObjectCueParams, amplitude_and_sigma
from clue_drake.perception.types import Detection

SPEC = GridSpec((0.0, 0.0), 0.05, (80, 80))  # 4 m x 4 m
PARAMS = ObjectCueParams(A0=1.0, sigma0=0.2, association_radius=0.5)
COR = {"sink": 0.3, "bathtub": 0.8}


def det(category, xy, confidence=0.9, z=0.5):
    return Detection(category, confidence, (0, 0, 1, 1), position_W=np.array([*xy, z]))


def test_amplitude_and_sigma_eqs_5_6():
    assert amplitude_and_sigma(0.8, ObjectCueParams(A0=0.3, sigma0=0.5)) == pytest.approx((0.24, 1.3))


def test_gaussian_peak_and_one_sigma():
    cues = ObjectCueMap(SPEC, PARAMS)
    cues.update([det("sink", (1.025, 1.025))])  # a cell centre
    v = GridLayer(SPEC, cues.value_map(COR))
    # A = 1.0 * 0.3, sigma = 0.2 + 0.3 = 0.5 m.
    assert v.value_at([1.025, 1.025]) == pytest.approx(0.3, rel=1e-6)
    assert v.value_at([1.525, 1.025]) == pytest.approx(0.3 * np.exp(-0.5), rel=1e-6)
    assert v.value_at([1.025, 2.025]) == pytest.approx(0.3 * np.exp(-2.0), rel=1e-5)  # 2 sigma


def test_several_nodes_combine_by_max():
    cues = ObjectCueMap(SPEC, PARAMS)
    cues.update([det("sink", (1.025, 1.025)), det("bathtub", (2.025, 1.025))])
    v = GridLayer(SPEC, cues.value_map(COR))
    # Midpoint (1.525, 1.025): sink gives 0.3 e^-0.5 = 0.182; bathtub A = 0.8, sigma = 1.0,
    # d = 0.5: 0.8 e^-0.125 = 0.706. Max, not the sum 0.888.
    assert v.value_at([1.525, 1.025]) == pytest.approx(0.8 * np.exp(-0.125), rel=1e-6)
    assert v.data.max() == pytest.approx(0.8, rel=1e-6)


def test_uncorrelated_classes_add_nothing():
    cues = ObjectCueMap(SPEC, PARAMS)
    cues.update([det("floor lamp", (2.0, 2.0))])
    assert len(cues.nodes) == 1
    assert not cues.value_map(COR).any()


def test_association_one_node_per_object():
    cues = ObjectCueMap(SPEC, PARAMS)
    pose1, pose2 = np.eye(4), 2 * np.eye(4)
    cues.update([det("sink", (1.0, 1.0), 0.6)], pose1)
    cues.update([det("sink", (1.3, 1.0), 0.9),  # 0.3 m away: same sink
                 det("sink", (2.5, 1.0), 0.7),  # 1.2 m away: another sink
                 det("bathtub", (1.0, 1.0), 0.8)], pose2)  # same place, other class
    assert len(cues.nodes) == 3
    sink = cues.nodes[0]
    np.testing.assert_allclose(sink.position_W, [1.15, 1.0, 0.5])  # mean of the two centres
    assert sink.confidence == 0.9 and sink.n_observations == 2
    assert sink.image_poses[0] is pose1 and sink.image_poses[1] is pose2
    assert sorted(n.category for n in cues.nodes) == ["bathtub", "sink", "sink"]


def test_unlocalised_detections_are_ignored():
    cues = ObjectCueMap(SPEC, PARAMS)
    changed = cues.update([Detection("sink", 0.9, (0, 0, 1, 1)),
                           Detection("sink", 0.9, (0, 0, 1, 1), position_W=np.array([np.nan, 0, 0]))])
    assert not changed and cues.nodes == []
    assert not cues.value_map(COR).any()


def test_bad_parameters_and_correlations_raise():
    with pytest.raises(ValueError, match="sigma0"):
        ObjectCueParams(sigma0=0.0)
    with pytest.raises(ValueError, match="'sink'"):
        ObjectCueMap(SPEC, PARAMS).value_map({"sink": 1.5})


def test_geodesic_spread_stays_behind_walls_and_goes_round_through_doors():
    # A wall along x = 2.0-2.05 m (column 40) splits the 4 m room; the bathtub at
    # (1.025, 1.025) stands on an OCCUPIED cell (its seen surface). A = 0.8, sigma = 1 m.
    codes = np.full(SPEC.shape, FREE, np.uint8)
    codes[:, 40] = OCCUPIED
    codes[20, 20] = OCCUPIED
    cues = ObjectCueMap(SPEC, ObjectCueParams(A0=1.0, sigma0=0.2, association_radius=0.5, spread="geodesic"))
    cues.update([det("bathtub", (1.025, 1.025))])
    v = GridLayer(SPEC, cues.value_map(COR, codes))
    # On its side of the wall, open floor: the straight line is the path (fast marching
    # is within a few % of it).
    assert v.value_at([1.525, 1.025]) == pytest.approx(0.8 * np.exp(-0.125), rel=0.02)
    # 1.1 m away behind the wall: nothing (the Euclidean rule gives 0.8 e^-0.605 = 0.44).
    assert v.value_at([2.125, 1.025]) == 0.0
    # A door at y = 2.0-2.5 m (rows 40-49): the far side is reached round through it,
    # (2.125, 1.025) round the door's corner (2.0, 2.0): 1.38 + 0.98 = 2.36 m away, not 1.1 m.
    codes[40:50, 40] = FREE
    v = GridLayer(SPEC, cues.value_map(COR, codes))
    d = np.sqrt(-2 * np.log(v.value_at([2.125, 1.025]) / 0.8))
    assert 2.36 <= d <= 2.36 * 1.07  # fast marching runs a few % long round a corner
    # In the doorway's line of sight the path is the straight line again.
    assert v.value_at([2.125, 2.225]) == pytest.approx(0.8 * np.exp(-(1.1 ** 2 + 1.2 ** 2) / 2), rel=0.03)
    with pytest.raises(ValueError, match="geodesic"):
        cues.value_map(COR)
    with pytest.raises(ValueError, match="spread"):
        ObjectCueParams(spread="manhattan")


def test_geodesic_spread_from_start_cells_walled_in_stays_there():
    # The one free cell next to the node is closed in by occupied cells: no front to
    # march, so that cell alone gets the cue.
    codes = np.full(SPEC.shape, OCCUPIED, np.uint8)
    codes[20, 21] = FREE
    cues = ObjectCueMap(SPEC, ObjectCueParams(A0=1.0, sigma0=0.2, association_radius=0.5, spread="geodesic"))
    cues.update([det("bathtub", (1.025, 1.025))])
    v = cues.value_map(COR, codes)
    assert np.count_nonzero(v) == 1 and v[20, 21] == pytest.approx(0.8 * np.exp(-0.05 ** 2 / 2), rel=1e-6)


def test_geodesic_map_is_recomputed_only_where_an_obstacle_within_reach_changed():
    # Two sinks 7 m apart on a 10 m x 4 m map, each reaching 4 sigma = 2 m: an obstacle
    # between their reaches changes nothing (the same map is handed out), one within the
    # second's reach changes its bump only; every map equals one made without a memo.
    spec = GridSpec((0.0, 0.0), 0.05, (80, 200))
    params = ObjectCueParams(A0=1.0, sigma0=0.2, association_radius=0.5, spread="geodesic")
    codes = np.full(spec.shape, FREE, np.uint8)

    def fresh(codes):
        other = ObjectCueMap(spec, params)
        other.update([det("sink", (1.025, 1.025)), det("sink", (8.025, 1.025))])
        return other.value_map(COR, codes)

    cues = ObjectCueMap(spec, params)
    cues.update([det("sink", (1.025, 1.025)), det("sink", (8.025, 1.025))])
    first = cues.value_map(COR, codes)
    np.testing.assert_array_equal(first, fresh(codes))
    codes[20:40, 100] = OCCUPIED  # x = 5.0 m: 2 m past the first's reach, 1 m short of the second's
    assert cues.value_map(COR, codes) is first
    codes[:, 170] = OCCUPIED  # a wall at x = 8.5 m, beside the second sink
    second = cues.value_map(COR, codes)
    np.testing.assert_array_equal(second, fresh(codes))
    assert not np.array_equal(second[:, 130:], first[:, 130:])
    np.testing.assert_array_equal(second[:, :70], first[:, :70])
    assert second[20, 175] == 0.0  # behind the new wall: 0.5 m away, cut off
    with pytest.raises(ValueError, match="read-only"):
        second[0, 0] = 1.0


def test_memoised_map_follows_every_node_change_and_copies_stay_apart():
    """value_map reuses each node's bump until the node, its cor or the params change:
    every map equals one computed by a map with no memo, and a deep copy (Drake's state
    clone) shares the memo but not the nodes."""
    import copy

    cues = ObjectCueMap(SPEC, ObjectCueParams(A0=1.0, sigma0=0.2, association_radius=0.5))
    frames = [[det("sink", (1.0, 1.0))], [det("sink", (1.2, 1.0)), det("bathtub", (3.0, 2.0))], [],
              [det("bathtub", (3.1, 2.2))], [det("sink", (0.2, 3.9))]]
    for frame in frames:
        cues.update(frame)
        for cor in (COR, {"sink": 0.6}, COR):
            v = cues.value_map(cor)
            assert not v.flags.writeable
            np.testing.assert_array_equal(v, _unmemoised(cues.nodes, cor))
    # The sink moved from 1.0 to 1.1 (the mean of two sightings): its peak moved with it
    # (the nearest cell centre is 0.035 m off: 0.3 exp(-0.035^2 / 0.5) = 0.2993).
    assert GridLayer(SPEC, cues.value_map(COR)).value_at([1.1, 1.0]) == pytest.approx(0.2993, abs=1e-4)
    clone = copy.deepcopy(cues)
    assert clone._bumps is cues._bumps
    clone.update([det("sink", (1.5, 1.0))])
    assert cues.nodes[0].n_observations == 2 and clone.nodes[0].n_observations == 3
    np.testing.assert_array_equal(clone.value_map(COR), _unmemoised(clone.nodes, COR))
    np.testing.assert_array_equal(cues.value_map(COR), _unmemoised(cues.nodes, COR))
    cues.params.sigma0 = 0.4  # params changed in place: the bumps are recomputed
    np.testing.assert_array_equal(cues.value_map(COR), _unmemoised(cues.nodes, COR, cues.params))


def _unmemoised(nodes, cor, params=PARAMS):
    fresh = ObjectCueMap(SPEC, params)
    fresh.nodes = nodes
    return fresh.value_map(cor)


def test_support_holds_every_bump():
    cues = ObjectCueMap(SPEC, PARAMS)
    assert cues.support(COR) == (slice(0, 0), slice(0, 0))
    cues.update([det("sink", (1.0, 1.0)), det("floor lamp", (3.5, 3.5))])
    # sink: sigma = 0.5, reach 4 sigma = 2 m: cells floor(-1 / 0.05) .. ceil(3 / 0.05) + 1,
    # clipped to the 80-cell grid; the lamp has no cor and adds nothing.
    assert cues.support(COR) == (slice(0, 61), slice(0, 61))
    v = cues.value_map(COR)
    assert v[:61, :61].any() and not v[61:].any() and not v[:, 61:].any()
