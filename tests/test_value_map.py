"""Value maps, eqs. (1)-(3) (clue_drake.core.value_map)."""

import numpy as np
import pytest

from clue_drake.core.depth_projection import FrameProjection
from clue_drake.core.grid import GridSpec
from clue_drake.core.value_map import ValueMap, ValueMapParams, confidence

HFOV = np.deg2rad(79.0)
SPEC = GridSpec((0.0, 0.0), 0.05, (20, 20))


def view(theta, cells=((5, 5),)):
    """A projection seeing ``cells`` (full-grid (row, col)) at angle ``theta``, on a
    window that starts at (2, 3) so the window offset is exercised."""
    vis = np.zeros((10, 10), bool)
    th = np.zeros((10, 10), np.float32)
    for r, c in cells:
        vis[r - 2, c - 3] = True
        th[r - 2, c - 3] = theta
    return FrameProjection(SPEC, 2, 3, vis, th, np.zeros_like(vis), np.zeros(2), 0.0, HFOV)


def test_confidence_eq1_axis_edge_quarter():
    assert confidence(0.0, HFOV) == pytest.approx(1.0)
    assert confidence(HFOV / 2, HFOV) == pytest.approx(0.0, abs=1e-7)  # cos^2(pi/2)
    assert confidence(HFOV / 4, HFOV) == pytest.approx(0.5)  # cos^2(pi/4)
    assert confidence(-HFOV / 4, HFOV) == pytest.approx(0.5)
    assert confidence(HFOV, HFOV) == pytest.approx(0.0, abs=1e-7)  # beyond the edge = edge


def test_confidence_floor_vlfm():
    assert confidence(HFOV / 2, HFOV, floor=0.25) == pytest.approx(0.25)
    assert confidence(HFOV / 4, HFOV, floor=0.25) == pytest.approx(0.25 + 0.75 * 0.5)


def test_new_cell_takes_current_value_and_confidence_then_eqs_2_3():
    vm = ValueMap(SPEC, 2)
    vm.update(view(HFOV / 4), [0.2, 0.0])  # c = 0.5
    assert vm.values[5, 5].tolist() == pytest.approx([0.2, 0.0])
    assert vm.confidence[5, 5] == pytest.approx(0.5)
    vm.update(view(0.0), [0.6, 0.3])  # c = 1
    # v = (1.0*0.6 + 0.5*0.2)/1.5, c = (1 + 0.25)/1.5; channel 1: (1.0*0.3 + 0.5*0)/1.5
    assert vm.values[5, 5].tolist() == pytest.approx([0.7 / 1.5, 0.2], rel=1e-6)
    assert vm.confidence[5, 5] == pytest.approx(1.25 / 1.5)
    assert vm.values[5, 5, 0] == pytest.approx(0.4667, abs=1e-4)
    assert vm.confidence[5, 5] == pytest.approx(0.8333, abs=1e-4)


def test_cells_not_visible_keep_their_values():
    vm = ValueMap(SPEC, 2)
    vm.update(view(0.0, cells=[(5, 5), (6, 6)]), [0.2, 0.1])
    vm.update(view(0.0, cells=[(5, 5)]), [0.8, 0.9])  # (6, 6) occluded this time
    assert vm.values[6, 6].tolist() == pytest.approx([0.2, 0.1])
    assert vm.confidence[6, 6] == pytest.approx(1.0)
    assert vm.values[5, 5].tolist() == pytest.approx([0.5, 0.5])  # equal weights
    assert vm.observed.sum() == 2 and vm.values[0, 0].tolist() == [0.0, 0.0]


def test_edge_on_views_never_divide_by_zero():
    vm = ValueMap(SPEC, 2)
    vm.update(view(HFOV / 2), [0.3, 0.3])  # new: v = 0.3, c = 0
    vm.update(view(HFOV / 2), [0.9, 0.9])  # c_cur + c_prev = 0: keep v_prev
    assert vm.values[5, 5].tolist() == pytest.approx([0.3, 0.3])
    assert vm.confidence[5, 5] == 0.0


def test_weak_view_paper_vs_vlfm():
    theta = 0.9 * HFOV / 2  # cos^2(0.45 pi) = 0.0244717
    c = np.cos(0.45 * np.pi) ** 2
    paper, vlfm = ValueMap(SPEC, 2), ValueMap(SPEC, 2, ValueMapParams.vlfm())
    for vm in (paper, vlfm):
        vm.update(view(0.0), [0.6, 0.6])
        vm.update(view(theta), [0.2, 0.2])
    # Paper: v = (c*0.2 + 1*0.6)/(c + 1) = 0.590445, c = (c^2 + 1)/(c + 1) = 0.976697.
    assert paper.values[5, 5, 0] == pytest.approx((c * 0.2 + 0.6) / (c + 1), rel=1e-6)
    assert paper.values[5, 5, 0] == pytest.approx(0.590445, abs=1e-6)
    assert paper.confidence[5, 5] == pytest.approx(0.976697, abs=1e-6)
    # VLFM: c = 0.25 + 0.75*0.02447 = 0.268 < 0.35 and below the stored 1.0: ignored.
    assert vlfm.values[5, 5, 0] == pytest.approx(0.6)
    assert vlfm.confidence[5, 5] == pytest.approx(1.0)


def test_reset_and_bad_scores():
    vm = ValueMap(SPEC, 2)
    vm.update(view(0.0), [0.2, 0.1])
    vm.reset()
    assert not vm.observed.any() and not vm.values.any() and not vm.confidence.any()
    with pytest.raises(ValueError, match="3 scores for 2 channels"):
        vm.update(view(0.0), [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="finite"):
        vm.update(view(0.0), [np.nan, 0.2])
    assert ValueMap(SPEC, 3).layer(2).data.shape == (20, 20)


def test_window_bounds_the_observed_cells():
    vm = ValueMap(SPEC, 2)
    assert vm.window == (slice(0, 0), slice(0, 0))
    vm.update(view(0.0, cells=[(5, 5), (6, 8)]), [0.2, 0.1])
    vm.update(view(0.0, cells=[(4, 7)]), [0.3, 0.1])
    assert vm.window == (slice(4, 7), slice(5, 9))
    outside = np.ones(SPEC.shape, bool)
    outside[vm.window] = False
    assert not vm.values[outside].any() and not vm.confidence[outside].any()
    assert vm.layer(0).support == vm.window
    vm.reset()
    assert vm.window == (slice(0, 0), slice(0, 0))


def test_deep_copies_share_arrays_until_one_writes():
    """Drake's state clone: a copy costs no array copy, and neither map sees the other's
    later updates (nor an array handed out before them)."""
    import copy

    vm = ValueMap(SPEC, 2)
    vm.update(view(0.0, cells=[(5, 5)]), [0.2, 0.1])
    clone = copy.deepcopy(vm)
    assert clone.values is vm.values
    handed_out = vm.values
    clone.update(view(0.0, cells=[(5, 5), (6, 6)]), [0.8, 0.9])
    vm.update(view(0.0, cells=[(7, 7)]), [0.4, 0.4])
    assert clone.values[5, 5].tolist() == pytest.approx([0.5, 0.5]) and clone.values[7, 7, 0] == 0
    assert vm.values[5, 5].tolist() == pytest.approx([0.2, 0.1]) and vm.values[6, 6, 0] == 0
    assert vm.values[7, 7, 0] == pytest.approx(0.4) and not clone.observed[7, 7]
    assert handed_out[5, 5].tolist() == pytest.approx([0.2, 0.1]) and handed_out[7, 7, 0] == 0
    clone.reset()
    assert vm.observed.sum() == 2 and not clone.observed.any()
