"""Simulated scorer and detector on hand-made label images (no rendering)."""

import math

import numpy as np
import pytest

from clue_drake.perception.simulated import (
    SimulatedDetector,
    SimulatedPerceptionParams,
    SimulatedScorer,
    resolve_prompt,
    visible_instances,
)
from clue_drake.perception.types import CameraIntrinsics, Frame
from clue_drake.world.labels import LabelInfo, LabelLookup

H, W = 120, 160
FLOOR_BED, WALL_BED, FLOOR_BATH = 1, 2, 3
CHAIR, COUCH, TOILET, TV, TV_STAND = 10, 11, 12, 13, 14

LOOKUP = LabelLookup([
    LabelInfo(FLOOR_BED, "floor", "floor", "r0", "bedroom"),
    LabelInfo(WALL_BED, "wall", "wall", "r0", "bedroom"),
    LabelInfo(FLOOR_BATH, "floor", "floor", "r1", "bathroom"),
    LabelInfo(CHAIR, "object", "chair", "r0", "bedroom", "chair_0"),
    LabelInfo(COUCH, "object", "couch", "r0", "bedroom", "couch_0"),
    LabelInfo(TOILET, "object", "toilet", "r1", "bathroom", "toilet_0"),
    LabelInfo(TV, "object", "tv", "r0", "bedroom", "tv_0"),
    LabelInfo(TV_STAND, "object", "tv stand", "r0", "bedroom", "tv_stand_0"),
])


def frame_of(label):
    return Frame(rgb=np.zeros((H, W, 3), np.uint8), depth=np.full((H, W), 2.0, np.float32),
                 X_WC=np.eye(4), intrinsics=CameraIntrinsics.from_hfov(W, H, math.radians(79)),
                 label=label.astype(np.int32))


def box_label(y0, y1, x0, x1, value=CHAIR, background=FLOOR_BED):
    label = np.full((H, W), background, np.int32)
    label[y0:y1, x0:x1] = value
    return label


def quiet(**kw):
    return SimulatedPerceptionParams(score_noise=0.0, **kw)


# ----------------------------------------------------------------------------- prompts

@pytest.mark.parametrize("prompt, meaning", [
    ("Seems like there is a toilet ahead.", ("object", "toilet")),
    ("toilet", ("object", "toilet")),
    ("a tv stand", ("object", "tv stand")),  # longest name wins over "tv"
    ("Seems like there is a bedroom ahead.", ("room", "bedroom")),  # not "bed"
    ("living room", ("room", "living room")),
    ("two chairs", ("object", "chair")),
    ("a sofa", ("object", "couch")),
    ("a unicorn", None),
])
def test_resolve_prompt(prompt, meaning):
    assert resolve_prompt(prompt, LOOKUP) == meaning


# ----------------------------------------------------------------------------- scorer

def test_scorer_hand_computed_values():
    scorer = SimulatedScorer(LOOKUP, quiet())
    prompts = ["Seems like there is a chair ahead.", "Seems like there is a bedroom ahead."]
    # Nothing of either: the background level exactly.
    s = scorer.score(frame_of(np.full((H, W), FLOOR_BATH)), prompts)
    np.testing.assert_allclose(s, [0.12, 0.12], atol=1e-12)
    # All chair (in a bedroom): f = 1 for both, f_sat 0.1 and 0.4.
    s = scorer.score(frame_of(np.full((H, W), CHAIR)), prompts)
    np.testing.assert_allclose(s, [0.12 + 0.30 * (1 - math.exp(-10)),
                                   0.12 + 0.30 * (1 - math.exp(-2.5))], atol=1e-12)
    # Flat weights (huge σ_c): f is the plain pixel share, 1/2 here.
    flat = SimulatedScorer(LOOKUP, quiet(center_sigma=1e6))
    s = flat.score(frame_of(box_label(0, H, 0, W // 2, background=FLOOR_BATH)), prompts[:1])
    np.testing.assert_allclose(s, [0.12 + 0.30 * (1 - math.exp(-5))], atol=1e-9)


def test_scorer_monotone_in_pixel_share():
    scorer = SimulatedScorer(LOOKUP, quiet())
    scores = [scorer.score(frame_of(box_label(60 - r, 60 + r, 80 - r, 80 + r)), ["chair"])[0]
              for r in range(0, 60, 5)]
    assert np.all(np.diff(scores) > 0)
    assert scores[0] == pytest.approx(0.12)


def test_scorer_weights_the_centre():
    scorer = SimulatedScorer(LOOKUP, quiet())
    centre = scorer.score(frame_of(box_label(45, 75, 65, 95)), ["chair"])[0]
    corner = scorer.score(frame_of(box_label(0, 30, 0, 30)), ["chair"])[0]
    assert centre > corner + 0.05


def test_scorer_noise_range_and_seeding():
    rng = np.random.default_rng(0)
    params = SimulatedPerceptionParams(score_noise=0.05)
    a, b, c = (SimulatedScorer(LOOKUP, params, seed=s) for s in (7, 7, 8))
    prompts = ["chair", "bedroom", "bathroom", "toilet"]
    all_scores = []
    for _ in range(20):
        label = rng.choice([FLOOR_BED, FLOOR_BATH, CHAIR, TOILET, WALL_BED], size=(H, W))
        frame = frame_of(label)
        sa, sb, sc = a.score(frame, prompts), b.score(frame, prompts), c.score(frame, prompts)
        np.testing.assert_array_equal(sa, sb)  # same seed, same frame: same scores
        assert not np.array_equal(sa, sc)
        all_scores.append(sa)
    all_scores = np.array(all_scores)
    assert all_scores.min() >= 0.0 and all_scores.max() <= 0.5


def test_scorer_needs_a_label_image():
    frame = frame_of(np.zeros((H, W)))
    frame.label = None
    with pytest.raises(ValueError, match="label image"):
        SimulatedScorer(LOOKUP).score(frame, ["chair"])


# ----------------------------------------------------------------------------- detector

def binomial_ok(hits, n, p, sigmas=3.5):
    return abs(hits - n * p) <= sigmas * math.sqrt(n * p * (1 - p)) + 1


def detection_rate(label, n=400, classes=("chair", "couch"), **kw):
    """Share of seeds in which the chair instance is reported (any label)."""
    params = SimulatedPerceptionParams(false_positive_rate=0.0, **kw)
    hits = 0
    frame = frame_of(label)
    for seed in range(n):
        dets = SimulatedDetector(LOOKUP, params, seed=seed).detect(frame, classes)
        hits += any(d.extras["instance_id"] == "chair_0" for d in dets)
    return hits


def test_large_central_object_detected_at_one_minus_miss_rate():
    hits = detection_rate(box_label(30, 90, 50, 110), miss_rate=0.1)
    p = 0.9 * (1 - math.exp(-3600 / 300))
    assert binomial_ok(hits, 400, p), hits


def test_tiny_object_rarely_detected_and_below_min_pixels_never():
    hits = detection_rate(box_label(58, 63, 78, 83))  # 25 px
    assert binomial_ok(hits, 400, 0.9 * (1 - math.exp(-25 / 300))), hits
    assert hits < 60
    assert detection_rate(box_label(58, 62, 78, 82), n=100) == 0  # 16 px < min_pixels 20


def test_truncated_object_detected_less():
    # 40x40 box cut along the left edge: t = 40 / (2 (40 + 40)) = 0.25.
    label = box_label(40, 80, 0, 40)
    (inst,) = visible_instances(label, LOOKUP)
    assert inst.truncation == pytest.approx(0.25)
    hits = detection_rate(label)
    assert binomial_ok(hits, 400, 0.9 * math.exp(-2.0 * 0.25)), hits
    assert hits < detection_rate(box_label(40, 80, 60, 100)) - 60


def test_chair_couch_confusion_at_configured_rate():
    params = SimulatedPerceptionParams(false_positive_rate=0.0, miss_rate=0.0,
                                       confusions={"chair": {"couch": 0.2}})
    frame = frame_of(box_label(30, 90, 50, 110))
    labels = [d.category for seed in range(500)
              for d in SimulatedDetector(LOOKUP, params, seed=seed).detect(frame, ["chair", "couch"])]
    assert len(labels) == 500
    assert binomial_ok(labels.count("couch"), 500, 0.2), labels.count("couch")
    # Asked only for couches, the confused chairs are all that comes back.
    only_couch = [d for seed in range(500)
                  for d in SimulatedDetector(LOOKUP, params, seed=seed).detect(frame, ["couch"])]
    assert len(only_couch) == labels.count("couch")


def test_false_positives_at_configured_rate():
    params = SimulatedPerceptionParams(false_positive_rate=0.5)
    frame = frame_of(np.full((H, W), FLOOR_BED))
    counts = {"chair": 0, "toilet": 0}
    n = 400
    for seed in range(n):
        for d in SimulatedDetector(LOOKUP, params, seed=seed).detect(frame, list(counts)):
            assert d.extras["instance_id"] == ""
            assert 0.01 <= d.confidence <= 0.99
            x0, y0, x1, y1 = d.box
            assert 1 <= x0 < x1 <= W - 1 and 1 <= y0 < y1 <= H - 1
            assert d.mask.sum() == (x1 - x0) * (y1 - y0)
            counts[d.category] += 1
    for c in counts.values():  # Poisson: mean 0.5 per frame and class
        assert abs(c / n - 0.5) < 3.5 * math.sqrt(0.5 / n), counts


def test_detections_only_report_instances_in_view():
    params = SimulatedPerceptionParams(false_positive_rate=0.3, miss_rate=0.0,
                                       confusions={"chair": {"couch": 0.5}, "tv": {"chair": 0.5}})
    label = box_label(10, 50, 10, 50, CHAIR)
    label[60:100, 90:140] = TV  # the couch and toilet are in the house but not in view
    frame = frame_of(label)
    classes = ["chair", "couch", "toilet", "tv"]
    for seed in range(60):
        for d in SimulatedDetector(LOOKUP, params, seed=seed).detect(frame, classes):
            assert d.category in classes
            iid = d.extras["instance_id"]
            assert iid in ("", "chair_0", "tv_0")
            if iid:
                value = CHAIR if iid == "chair_0" else TV
                assert np.all(label[d.mask] == value)


def test_detector_deterministic_and_independent_of_other_classes():
    label = box_label(10, 50, 10, 50, CHAIR)
    label[60:100, 90:140] = TV
    frame = frame_of(label)
    params = SimulatedPerceptionParams(false_positive_rate=0.5)

    def summary(dets):
        return [(d.category, d.confidence, d.box, d.extras["instance_id"]) for d in dets]

    both = SimulatedDetector(LOOKUP, params, seed=3).detect(frame, ["chair", "tv"])
    again = SimulatedDetector(LOOKUP, params, seed=3).detect(frame, ["chair", "tv"])
    assert summary(both) == summary(again)
    chairs = SimulatedDetector(LOOKUP, params, seed=3).detect(frame, ["chair"])
    assert summary(chairs) == summary([d for d in both if d.category == "chair"])


def test_params_name_the_bad_field():
    with pytest.raises(ValueError, match="miss_rate"):
        SimulatedPerceptionParams(miss_rate=1.5)
    with pytest.raises(ValueError, match=r"confusions\['chair'\]"):
        SimulatedPerceptionParams(confusions={"chair": {"couch": 0.7, "bed": 0.6}})


def test_config_from_yaml_is_validated_when_used():
    from pydrake.common.yaml import yaml_load_typed

    from clue_drake.perception.factory import PerceptionConfig, make_perception

    config = yaml_load_typed(schema=PerceptionConfig, data="""
simulated: {miss_rate: 0.3, confusions: {chair: {couch: 0.2}}}
localize: {min_distance: 1.0}
""")
    scorer, detector = make_perception(config, LOOKUP, seed=5)
    assert isinstance(detector, SimulatedDetector) and detector.seed == 5 and scorer.seed == 5
    assert detector.params.miss_rate == 0.3 and detector.params.confusions["chair"] == {"couch": 0.2}
    assert isinstance(scorer, SimulatedScorer) and config.localize.min_distance == 1.0
    # yaml_load_typed skips __post_init__, so bad values are caught on use.
    bad = yaml_load_typed(schema=PerceptionConfig, data="simulated: {miss_rate: 2.0}")
    with pytest.raises(ValueError, match="miss_rate"):
        make_perception(bad, LOOKUP)
    with pytest.raises(ValueError, match="backend"):
        make_perception(yaml_load_typed(schema=PerceptionConfig, data="backend: gpu"), LOOKUP)
    with pytest.raises(RuntimeError, match="miss"):
        yaml_load_typed(schema=PerceptionConfig, data="simulated: {miss: 0.3}")


def test_on_a_rendered_house_frame():
    """The simulated backends and localisation on a frame Drake renders."""
    from clue_drake.perception.localize import localize_detections
    from clue_drake.world.house import House, HouseObject, Room, Wall
    from clue_drake.world.scene import HouseRenderer

    poly = [[0, 0], [6, 0], [6, 4], [0, 4]]
    walls = [Wall(f"w{i}", poly[i], poly[(i + 1) % 4], rooms=["r0", "exterior"]) for i in range(4)]
    objects = [HouseObject("chair_0", "chair", "r0", [3.0, 2.0, 0.0], math.pi / 2, [0.5, 0.5, 0.9]),
               HouseObject("tv_0", "tv", "r0", [4.0, 3.0, 0.8], -math.pi / 2, [1.0, 0.05, 0.6]),
               HouseObject("toilet_0", "toilet", "r0", [0.5, 0.5, 0.0], 0.0, [0.4, 0.6, 0.8])]
    house = House([Room("r0", "bedroom", poly)], walls, [], objects)
    renderer = HouseRenderer(house)
    frame = renderer.render(1.0, 2.0, 0.0)  # looking along +x; the toilet is behind
    scores = SimulatedScorer(renderer.lookup, quiet()).score(
        frame, ["chair", "Seems like there is a bedroom ahead.", "toilet"])
    assert scores[0] > 0.2 and scores[2] == 0.12
    assert scores[1] == pytest.approx(0.12 + 0.30 * (1 - math.exp(-1 / 0.4)))  # all bedroom
    exact = SimulatedPerceptionParams(miss_rate=0.0, false_positive_rate=0.0, confusions={})
    dets = localize_detections(SimulatedDetector(renderer.lookup, exact).detect(
        frame, ["chair", "tv", "toilet"]), frame)
    found = {d.extras["instance_id"]: d.position_W for d in dets}
    assert set(found) == {"chair_0", "tv_0"}
    # Centres of the visible surfaces: inside each footprint, at a plausible height.
    x, y, z = found["chair_0"]
    assert 2.75 <= x <= 3.25 and abs(y - 2.0) < 0.1 and 0.2 < z < 0.9
    x, y, z = found["tv_0"]
    assert 3.9 <= x <= 4.05 and abs(y - 3.0) < 0.1 and 0.8 < z < 1.4


def test_label_tallies_share_one_count_and_keep_the_pixel_order_sums():
    # The scorer's centre-weighted sums and the detector's pixel counts come from one
    # bincount per frame; the weighted sums are bit for bit the pixel-order running
    # sums (what makes a tally's floats the same whichever way it is computed).
    from clue_drake.perception.simulated import _label_sums, center_weights

    values = np.array([FLOOR_BED, WALL_BED, FLOOR_BATH, CHAIR, COUCH, TOILET, TV])
    label = np.random.default_rng(3).choice(values, size=(H, W))
    frame = frame_of(label)
    SimulatedScorer(LOOKUP, quiet()).score(frame, ["chair", "bedroom"])
    counted = frame._derived["label_bincount"]
    SimulatedDetector(LOOKUP, quiet()).detect(frame, ["chair", "toilet"])
    assert frame._derived["label_bincount"] is counted
    uniq, n = np.unique(label, return_counts=True)
    assert frame._derived["label_counts"] == dict(zip(uniq.tolist(), n.tolist()))
    w = center_weights(H, W, quiet().center_sigma)
    running = dict.fromkeys(uniq.tolist(), 0.0)
    for v, wv in zip(label.ravel().tolist(), w.ravel().tolist()):
        running[v] += wv
    weighted, total = frame._derived["center_weighted_sums", quiet().center_sigma]
    assert weighted == running and total == float(w.sum())
    assert _label_sums(label.astype(np.int32), w) == running  # without the frame's count
