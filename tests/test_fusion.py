"""Entropy weights and v_sem, eqs. (7)-(9), and the ablation modes (clue_drake.core.fusion)."""

import numpy as np
import pytest

from clue_drake.core.entropy import normalized_entropy
from clue_drake.core.fusion import FusionMode, FusionParams, fuse, fusion_weights, room_distribution
from clue_drake.knowledge.rooms import ROOM_TYPES

V_T, V_R, V_O = (np.full((2, 3), v, np.float32) for v in (0.3, 0.5, 0.2))


def test_entropy_uniform_one_hot_and_peaked():
    uniform = {r: 1 / len(ROOM_TYPES) for r in ROOM_TYPES}
    assert fusion_weights(FusionParams(), uniform) == pytest.approx((0.0, 1.0))
    assert fusion_weights(FusionParams(), {"bathroom": 1.0}) == pytest.approx((1.0, 0.0))
    # 0.99 bathroom, 0.01/9 each other room: H = -(0.99 ln 0.99 + 0.01 ln(0.01/9)) / ln 10
    #   = (0.0099498 + 0.0680239) / 2.3025851 = 0.0338636.
    peaked = {r: (0.99 if r == "bathroom" else 0.01 / 9) for r in ROOM_TYPES}
    assert normalized_entropy(room_distribution(peaked)) == pytest.approx(0.0338636, abs=1e-6)
    assert fusion_weights(FusionParams(), peaked) == pytest.approx((0.9661364, 0.0338636), abs=1e-6)


@pytest.mark.parametrize("H, expected", [
    (0.043, 0.3 + 0.957 * 0.5 + 0.043 * 0.2),  # toilet, Table III: 0.7871
    (0.883, 0.3 + 0.117 * 0.5 + 0.883 * 0.2),  # chair: 0.5351
])
def test_v_sem_with_table_iii_entropies(H, expected):
    v = fuse(V_T, V_R, V_O, 1 - H, H)
    assert v.dtype == np.float32
    np.testing.assert_allclose(v, expected, rtol=1e-6)
    assert expected == pytest.approx({0.043: 0.7871, 0.883: 0.5351}[H])


@pytest.mark.parametrize("params, weights, v_sem", [
    (FusionParams(mode="target_only"), (0.0, 0.0), 0.3),
    (FusionParams(mode="rooms_only"), (1.0, 0.0), 0.8),
    (FusionParams(mode="objects_only"), (0.0, 1.0), 0.5),
    (FusionParams(mode="fixed", w_room=1.0, w_object=0.0), (1.0, 0.0), 0.8),
    (FusionParams(mode="fixed", w_room=0.5, w_object=0.5), (0.5, 0.5), 0.65),
    (FusionParams(mode="fixed", w_room=0.0, w_object=1.0), (0.0, 1.0), 0.5),
])
def test_ablation_modes(params, weights, v_sem):
    w = fusion_weights(params, {"bathroom": 1.0})
    assert w == pytest.approx(weights)
    np.testing.assert_allclose(fuse(V_T, V_R, V_O, *w), v_sem, rtol=1e-6)


def test_modes_and_bad_inputs():
    assert {m.value for m in FusionMode} == {"adaptive", "target_only", "rooms_only",
                                             "objects_only", "fixed"}
    with pytest.raises(ValueError, match="FusionParams.mode"):
        FusionParams(mode="entropy")
    with pytest.raises(ValueError, match="attic"):
        room_distribution({"attic": 1.0})
    with pytest.raises(ValueError, match="sum"):
        fusion_weights(FusionParams(), {"bathroom": 0.5})
    with pytest.raises(ValueError, match="shapes differ"):
        fuse(V_T, V_R, np.zeros((3, 3), np.float32), 0.5, 0.5)


def test_fuse_on_a_window_equals_the_whole_map():
    """Maps that are 0 outside a window fuse there only, to the same bits, negative
    fixed weights included (0 * w = -0.0 must still give +0 outside)."""
    rng = np.random.default_rng(3)
    maps = [np.zeros((30, 40), np.float32) for _ in range(3)]
    window = (slice(5, 17), slice(9, 31))
    for m in maps:
        m[window] = rng.random((12, 22), dtype=np.float32)
    for w_room, w_object in ((0.3, 0.7), (-0.5, 1.5)):
        full = fuse(*maps, w_room, w_object)
        part = fuse(*maps, w_room, w_object, window)
        np.testing.assert_array_equal(part, full)
        np.testing.assert_array_equal(np.signbit(part), np.signbit(full))
        assert part.dtype == np.float32 and full[10, 10] == pytest.approx(
            maps[0][10, 10] + w_room * maps[1][10, 10] + w_object * maps[2][10, 10], rel=1e-6)
