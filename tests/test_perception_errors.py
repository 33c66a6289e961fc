"""The simulated backend's error model (issue 12): scale 0 is today's backend exactly,
scale 1 measures the configured rates, and errors repeat for one instance and viewpoint."""

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from perception_frames import CLASSES, LOOKUP, H, K, W, camera_pose, frame, snapshot

from clue_drake.perception.errors import PerceptionErrorParams, boundary_error, iou, mask_box, partial, split
from clue_drake.perception.simulated import SimulatedDetector, SimulatedPerceptionParams, SimulatedScorer
from clue_drake.perception.types import Frame

FIXTURE = json.loads((Path(__file__).parent / "data" / "perception_scale0.json").read_text())
# Parameter sets of the fixture, recorded with the backend as it was before the error model.
FIXTURE_PARAMS = {"default": {}, "busy": {"false_positive_rate": 0.5, "score_noise": 0.05,
                                          "miss_rate": 0.3}}
CHAIR, PICTURE, FLOOR_BED, WALL_BED = 100, 103, 1, 2
# Draws fresh for every frame, so that frame counts are binomial (correlation is tested apart).
UNCORRELATED = PerceptionErrorParams(viewpoint_correlation=0.0)


def binomial_ok(hits, n, p, sigmas=3.5):
    return abs(hits - n * p) <= sigmas * math.sqrt(n * p * (1 - p)) + 1


@pytest.mark.parametrize("name", sorted(FIXTURE_PARAMS))
def test_scale_zero_is_todays_backend_exactly(name):
    params = SimulatedPerceptionParams(**FIXTURE_PARAMS[name])
    got = snapshot(SimulatedScorer(LOOKUP, params, seed=5, noise_scale=0.0),
                   SimulatedDetector(LOOKUP, params, seed=5, noise_scale=0.0), range(40))
    assert_same_up_to_rounding(json.loads(json.dumps(got)), FIXTURE[name])
    # ... and scale 1 is not (the fixture does exercise the error sources).
    noisy = snapshot(SimulatedScorer(LOOKUP, params, seed=5, noise_scale=1.0),
                     SimulatedDetector(LOOKUP, params, seed=5, noise_scale=1.0), range(40))
    assert json.loads(json.dumps(noisy)) != FIXTURE[name]


def assert_same_up_to_rounding(got, want, where="fixture"):
    """Equal, floats but for their last bits: numpy's sums round differently on CPUs
    with and without AVX-512 (seen: 0.23746485330031603 against ...597), so a
    fixture recorded on one machine is compared to 1e-12 relative on another;
    everything else (counts, boxes, labels, seeds) exactly."""
    if isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-12, abs=1e-15), where
    elif isinstance(want, (list, dict)):
        assert type(got) is type(want) and len(got) == len(want), where
        pairs = zip(got.items(), want.items()) if isinstance(want, dict) else zip(enumerate(got), enumerate(want))
        for (kg, g), (kw, w) in pairs:
            assert kg == kw, where
            assert_same_up_to_rounding(g, w, f"{where}[{kw!r}]")
    else:
        assert got == want and type(got) is type(want), where


def test_scaled_multiplies_rates_and_keeps_bins():
    e = PerceptionErrorParams()
    zero, two = e.scaled(0.0), e.scaled(2.0)
    assert zero.split_rate == 0 and zero.itc_view_noise == 0 and zero.viewpoint_correlation == 0
    assert zero.room_confusions["bedroom"]["living room"] == 0
    assert two.bleed_rate == pytest.approx(2 * e.bleed_rate)
    assert two.class_confidence_offsets["chair"] == pytest.approx(2 * e.class_confidence_offsets["chair"])
    assert two.room_confusions["kitchen"]["dining room"] == pytest.approx(0.24)
    assert two.viewpoint_correlation == 1.0  # capped
    assert two.viewpoint_sector_deg == e.viewpoint_sector_deg and two.bleed_px == e.bleed_px
    with pytest.raises(ValueError, match="sum past 1"):
        SimulatedDetector(LOOKUP, noise_scale=40.0)


def chair_frame(seed, **box):
    """One chair box on a bedroom wall/floor, at a seeded size, depth and camera pose."""
    rng = np.random.default_rng(seed)
    label = np.full((H, W), WALL_BED, np.int32)
    label[60:] = FLOOR_BED
    depth = np.full((H, W), 4.0, np.float32)
    bh, bw = box.get("size", (int(rng.integers(30, 60)), int(rng.integers(30, 60))))
    y, x = box.get("at", (int(rng.integers(10, H - bh - 5)), int(rng.integers(10, W - bw - 10))))
    label[y:y + bh, x:x + bw] = box.get("value", CHAIR)
    depth[y:y + bh, x:x + bw] = box.get("depth", rng.uniform(1.0, 2.0))
    pose = box.get("pose", camera_pose(*rng.uniform(-50, 50, 2), rng.uniform(-math.pi, math.pi)))
    return Frame(rgb=None, depth=depth, X_WC=pose, intrinsics=K, label=label)


def test_detector_rates_at_scale_one():
    params = SimulatedPerceptionParams(miss_rate=0.0, false_positive_rate=0.0)
    detector = SimulatedDetector(LOOKUP, params, seed=3, errors=UNCORRELATED, noise_scale=1.0)
    n, reported, errors, split_frames, eligible, shifts = 1500, Counter(), Counter(), 0, 0, []
    for s in range(n):
        f = chair_frame(s)
        dets = [d for d in detector.detect(f, ["chair", "couch", "stool"]) if d.extras["instance_id"]]
        if not dets:
            continue
        reported[dets[0].category] += 1
        errors.update(set(e for d in dets for e in d.extras["mask_errors"]))
        split_frames += len(dets) == 2
        true = mask_box(f.label == CHAIR)
        eligible += (true[2] - true[0]) * (true[3] - true[1]) >= 0.05 * H * W
        if len(dets) == 1:  # the box is the true one, jittered
            shifts += [(dets[0].box[k] - true[k]) / (true[2 + k] - true[k])
                       for k in (0, 1)]
    found = sum(reported.values())
    assert found > n * (1 - math.exp(-900 / 300)) - 30  # >= 900 px, untruncated, 1-2 m
    assert binomial_ok(reported["couch"], found, 0.08)  # today's pair
    assert binomial_ok(reported["stool"], found, 0.03)  # an added look-alike
    assert binomial_ok(split_frames, found, 0.05)
    assert binomial_ok(errors["bleed"], found, 0.10)
    # |round(N(0, 2 px))| >= 1 px: P(|z| >= 0.25) = 0.803.
    assert binomial_ok(errors["boundary"], found, 0.803)
    assert errors["merge"] == 0  # nothing touches the chair here
    assert binomial_ok(errors["partial"], eligible, 0.2)  # only chairs >= 5 % of the image
    assert np.std(shifts) == pytest.approx(0.05, rel=0.1)  # box edges move 5 % of the side


def test_distance_lowers_recall_linearly_past_two_metres():
    detector = SimulatedDetector(LOOKUP, noise_scale=1.0)
    inst = type("I", (), {"area_px": 10_000, "truncation": 0.0})()
    base = detector.detection_probability(inst)
    assert detector.detection_probability(inst, 1.0) == base
    assert detector.detection_probability(inst, 3.5) == pytest.approx(0.85 * base)
    assert detector.detection_probability(inst, 9.0) == pytest.approx(0.70 * base)
    assert SimulatedDetector(LOOKUP, noise_scale=2.0).detection_probability(inst, 9.0) == pytest.approx(0.4 * base)


def test_textured_surface_false_positives_lie_on_the_surface_at_the_configured_rate():
    params = SimulatedPerceptionParams(false_positive_rate=0.0)
    detector = SimulatedDetector(LOOKUP, params, seed=1, errors=UNCORRELATED, noise_scale=1.0)
    n, hits = 1500, 0
    for s in range(n):
        f = chair_frame(s, value=PICTURE)
        for d in detector.detect(f, ["tv", "toilet"]):
            if d.extras.get("surface_instance"):
                hits += 1
                assert not (d.mask & (f.label != PICTURE)).any()
    assert binomial_ok(hits, 2 * n, 0.02)


def test_room_classifier_confuses_similar_rooms_at_the_configured_rates():
    scorer = SimulatedScorer(LOOKUP, seed=2, noise_scale=1.0,
                             errors=PerceptionErrorParams(viewpoint_correlation=0.0, room_object_pull=0.0))
    seen = Counter()
    for s in range(1500):
        for true, predicted, share, _ in scorer.classify_rooms(frame(s)).values():
            assert share > 0
            seen[true, predicted] += 1
    for true, row in PerceptionErrorParams().room_confusions.items():
        n = sum(v for (t, _), v in seen.items() if t == true)
        if n == 0:
            continue
        for predicted, rate in row.items():
            assert binomial_ok(seen[true, predicted], n, rate), (true, predicted, seen)
        assert binomial_ok(seen[true, true], n, 1 - sum(row.values()))
    assert seen["bedroom", "living room"] > 100


def test_objects_in_view_pull_the_room_classifier():
    """A bedroom view with a couch filling a quarter of it: "living room" gains
    pull x share on top of the bedroom's own confusion rate."""
    couch = 101  # in r1 (living room), seen through the bedroom
    label = np.full((H, W), FLOOR_BED, np.int32)
    label[:, : W // 2] = couch
    f = Frame(None, np.full((H, W), 2.0, np.float32), camera_pose(0, 0, 0), K, label)
    weights = SimulatedScorer(LOOKUP)._weighted_sums(f)
    couch_share = weights[0][couch] / weights[1]
    for pull in (0.0, 0.5):
        scorer = SimulatedScorer(LOOKUP, seed=0, noise_scale=1.0,
                                 errors=PerceptionErrorParams(room_object_pull=pull))
        row = scorer.classify_rooms(f)["r0"].confusions
        assert row["living room"] == pytest.approx(0.12 + pull * couch_share)
    hits, n = 0, 1500
    uncorrelated = PerceptionErrorParams(viewpoint_correlation=0.0)
    for seed in range(n):
        sighting = SimulatedScorer(LOOKUP, seed=seed, errors=uncorrelated, noise_scale=1.0).classify_rooms(f)["r0"]
        hits += sighting.predicted == "living room"
    assert binomial_ok(hits, n, 0.12 + 0.5 * couch_share)


def test_itc_view_noise_and_fixed_bias():
    prompts = ["chair", "tv"]  # object prompts: the room classifier plays no part
    s0 = SimulatedScorer(LOOKUP, seed=4, noise_scale=0.0)
    s1 = SimulatedScorer(LOOKUP, seed=4, errors=PerceptionErrorParams(itc_bias=0.0), noise_scale=1.0)
    r = np.array([s1.score(frame(s), prompts) - s0.score(frame(s), prompts) for s in range(800)])
    # Same per-view draw z, σ from 0.01 to hypot(0.01, 0.02): r = 0.01236 z.
    assert r.std() == pytest.approx(math.hypot(0.01, 0.02) - 0.01, rel=0.1)
    # The bias is fixed per (instance, prompt): a frame that differs only by its hash
    # (one background pixel) scores the same, another seed's bias differs, spread 0.015.
    biased = [SimulatedScorer(LOOKUP, seed=s, noise_scale=1.0,
                              errors=PerceptionErrorParams(itc_view_noise=0.0))
              for s in range(400)]
    params0 = SimulatedPerceptionParams(score_noise=0.0)
    for sc in biased:
        sc.params = params0
    full = np.full((H, W), CHAIR, np.int32)
    other = full.copy()
    other[0, 0] = FLOOR_BED
    a = Frame(None, np.full((H, W), 2.0, np.float32), camera_pose(0, 0, 0), K, full)
    b = Frame(None, a.depth, a.X_WC, K, other)
    sa = np.array([sc.score(a, ["chair"])[0] for sc in biased])
    sb = np.array([sc.score(b, ["chair"])[0] for sc in biased])
    np.testing.assert_allclose(sa, sb, atol=2e-4)  # one pixel of floor is all that differs
    assert sa.std() == pytest.approx(0.015, rel=0.15)


def test_errors_repeat_for_one_instance_and_viewpoint():
    """Frames that differ only by their hash (one floor pixel): with correlation 0.8 the
    same instance seen from the same side gets its viewpoint's draws in ~80 % of them."""
    params = SimulatedPerceptionParams(false_positive_rate=0.0)
    box = dict(size=(40, 40), at=(30, 60), depth=1.5, pose=camera_pose(0.0, 0.0, 0.3))
    modal_shares, differs_behind = [], 0
    for seed in range(8):
        detector = SimulatedDetector(LOOKUP, params, seed=seed, noise_scale=1.0)

        def outcome(f):
            return tuple((d.category, d.confidence, d.box, tuple(d.extras["mask_errors"]))
                         for d in detector.detect(f, CLASSES))

        outcomes = []
        for k in range(60):
            f = chair_frame(0, **box)
            f.label[H - 1, k] = 3  # one pixel of r1's floor: another hash, the chair unchanged
            outcomes.append(outcome(f))
        modal, count = Counter(outcomes).most_common(1)[0]
        modal_shares.append(count / len(outcomes))
        # From the far side of the chair (camera turned round, 3 m past it) the draws differ.
        behind = camera_pose(1.43 + 1.5 * math.cos(0.3), 0.44 + 1.5 * math.sin(0.3), 0.3 + math.pi)
        differs_behind += outcome(chair_frame(0, **{**box, "pose": behind})) != modal
    assert 0.74 < np.mean(modal_shares) < 0.9
    assert differs_behind >= 6
    # Without correlation every frame draws afresh: no outcome repeats exactly.
    fresh = SimulatedDetector(LOOKUP, params, seed=0, noise_scale=1.0, errors=UNCORRELATED)
    confidences = []
    for k in range(60):
        f = chair_frame(0, **box)
        f.label[H - 1, k] = 3
        confidences += [d.confidence for d in fresh.detect(f, CLASSES)][:1]  # splits share one
    assert len(set(confidences)) == len(confidences) > 40


def test_mask_operations():
    mask = np.zeros((40, 60), bool)
    mask[10:30, 10:50] = True
    assert boundary_error(mask, 2).sum() > mask.sum() > boundary_error(mask, -2).sum()
    tiny = np.zeros((10, 10), bool)
    tiny[5, 5] = True
    assert boundary_error(tiny, -2).sum() == 1  # never erased to nothing
    half = partial(mask, 0.0, 0.5)
    assert half.sum() == pytest.approx(400, abs=20) and not (half & ~mask).any()
    a, b = split(mask)
    assert a.sum() + b.sum() == mask.sum() and not (a & b).any()
    assert iou(mask, half) == pytest.approx(0.5, abs=0.03)


def test_depth_noise_scale_zero_one_and_rates():
    from clue_drake.perception.depth_noise import DepthNoiseParams, add_depth_noise, depth_edges

    p = DepthNoiseParams()
    depth = np.full((200, 300), 3.0, np.float32)
    depth[50:150, 50:150] = 1.0  # a near box: its outline is a depth edge
    depth[180:] = np.inf  # beyond range: no return either way
    assert add_depth_noise(depth, p, 0.0, seed=1) is depth
    shiny = np.zeros(depth.shape, bool)
    shiny[:40, 200:] = True
    noisy = add_depth_noise(depth, p, 1.0, seed=1, shiny=shiny)
    np.testing.assert_array_equal(noisy, add_depth_noise(depth, p, 1.0, seed=1, shiny=shiny))
    assert np.isinf(noisy[180:]).all()
    edges = depth_edges(depth, p.edge_jump)
    # Both sides of the box outline (396 + 404 px) and the row above the no-return band.
    assert edges.sum() == 396 + 404 + 300
    dropped = noisy == 0
    assert binomial_ok(dropped[edges].sum(), edges.sum(), 0.5)
    assert binomial_ok(dropped[shiny].sum(), shiny.sum(), 0.3)
    plain = ~edges & ~shiny & np.isfinite(depth)
    assert binomial_ok(dropped[plain].sum(), plain.sum(), 0.002)
    for z, region in ((1.0, (slice(55, 145), slice(55, 145))), (3.0, (slice(60, 170), slice(160, 290)))):
        err = noisy[region][noisy[region] > 0] - z
        assert err.std() == pytest.approx(0.0012 + 0.0019 * (z - 0.4) ** 2, rel=0.05)  # Kinect v1
    harsh = add_depth_noise(depth, p, 2.0, seed=1)
    assert (harsh == 0)[edges].all()  # scale 2: edge dropout 2 x 0.5, every edge pixel


def test_error_fields_load_from_yaml():
    from pydrake.common.yaml import yaml_load_typed

    from clue_drake.perception.factory import PerceptionConfig

    config = yaml_load_typed(schema=PerceptionConfig, data="""
noise_scale: 2.0
errors: {split_rate: 0.1, textured_categories: [picture], room_confusions: {bedroom: {living room: 0.2}}}
depth_noise: {edge_dropout: 0.4}
""", defaults=PerceptionConfig())
    config.validate()
    assert (config.noise_scale, config.errors.split_rate, config.depth_noise.edge_dropout) == (2.0, 0.1, 0.4)
    assert config.errors.textured_categories == ["picture"]
    assert config.errors.room_confusions["bedroom"] == {"living room": 0.2}
    assert config.errors.room_confusions["kitchen"] == {"dining room": 0.12}  # rows merge into defaults
    assert PerceptionConfig().noise_scale == 1.0  # the documented default is the default
    with pytest.raises(ValueError, match="noise_scale"):
        PerceptionConfig(noise_scale=-1.0)


def test_spurious_detections_show_only_what_the_rendered_frame_shows():
    """Issue 12's through-wall report, checked on rendered views of a generated house:
    every textured-surface false positive's pixels show its surface in that frame (the
    label image there is the surface's), and where it localises, the point lies on the
    surface's footprint: nothing is read from behind a wall."""
    import shapely.geometry as sg

    from clue_drake.bench.render import sample_poses
    from clue_drake.perception.localize import localize_detections
    from clue_drake.world.categories import HM3D_TARGETS
    from clue_drake.world.generator import generate_house
    from clue_drake.world.scene import HouseRenderer

    house = generate_house(3)
    renderer = HouseRenderer(house)
    footprints = {o.id: sg.Polygon(o.footprint()) for o in house.objects}
    detector = SimulatedDetector(renderer.lookup, seed=3, noise_scale=2.0)  # harsh: more of them
    spurious = located = 0
    for pose in sample_poses(house, 40, 3):
        frame = renderer.render(*pose, channels=("depth", "label"))
        for det in localize_detections(detector.detect(frame, HM3D_TARGETS), frame):
            surface = det.extras.get("surface_instance")
            if not surface:
                continue
            spurious += 1
            shown = {renderer.lookup.get(int(v)).instance_id for v in np.unique(frame.label[det.mask])}
            assert shown == {surface}
            if det.position_W is not None:
                located += 1
                assert footprints[surface].distance(sg.Point(*det.position_W[:2])) < 0.05
    assert spurious >= 6 and located >= 5  # 8 and 7 with these seeds: the checks above ran
