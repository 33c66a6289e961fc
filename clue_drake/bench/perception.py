"""``clue-drake bench perception``: what perception (paper §III-B/C scores, §III-E/F
detections) costs per frame, and how wrong the simulated backend is at
``--noise-scale`` (``perception.noise_scale``, default that of PerceptionConfig).

In a generated house, over ``--frames`` views sampled on open floor (``render.sample_poses``):

- per-frame median time of the simulated scorer (target + contextual-room prompt), the
  simulated detector (the six HM3D targets and their look-alikes) and the localisation
  of its detections (DBSCAN), on 640x480 frames;
- the same for the real transformers backends built as **tiny random models** (not real
  weights): the figure covers their pre-/post-processing of a 640x480 frame and a toy
  forward pass, not what BLIP-2 / GroundingDINO / SAM weights cost;
- the simulated detector's measured error rates beside the configured ones: the miss
  rate of large (area >= 10 a_s), untruncated instances (should match ``miss_rate``),
  the miss rate over all visible instances beside the error model's own expectation,
  each look-alike confusion rate, precision and recall, false positives per frame (and
  those on textured surfaces), the masks' IoU against the true instance masks and the
  rate of each mask error, and the share of true detections localisation keeps;
- the room classifier's accuracy and confusions, and the target score's spread about
  the noiseless score, beside the configured figures;
- the depth noise's measured std at 1-4 m and missing-return shares (the depth images
  of the sampled views, each with its own seed);
- the reference render time measured in the same run (``render.render_times``).
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import time

import numpy as np

from clue_drake.perception.depth_noise import add_depth_noise, depth_edges
from clue_drake.perception.errors import PerceptionErrorParams, iou, mask_point_W
from clue_drake.perception.factory import PerceptionConfig, make_perception
from clue_drake.perception.localize import localize_detections
from clue_drake.perception.simulated import (
    SimulatedDetector,
    SimulatedPerceptionParams,
    SimulatedScorer,
    visible_instances,
)
from clue_drake.util.args import int_at_least
from clue_drake.world.categories import HM3D_TARGETS

PROMPTS = ("Seems like there is a toilet ahead.", "Seems like there is a bathroom ahead.")
CLASSES = (*HM3D_TARGETS, "picture", "vase")


def add_arguments(parser) -> None:
    parser.add_argument("--seed", type=int_at_least(0), default=0, help="house generator seed (and pose seed)")
    parser.add_argument("--frames", type=int_at_least(1), default=150,
                        help="views for the simulated detector's error rates")
    parser.add_argument("--timing-frames", type=int_at_least(1), default=10,
                        help="views timed for the real (tiny random) backends and the render")
    parser.add_argument("--noise-scale", type=float, default=PerceptionConfig().noise_scale,
                        help="perception.noise_scale of the error model (0 today's near-oracle, "
                             "1 the documented default, 2 harsh)")


def _views(frames, desc: str):
    """``frames`` with a progress bar on stderr (``desc``, one step per view), as the
    other long commands show."""
    from tqdm import tqdm

    return tqdm(frames, desc=desc, unit="view", leave=False)


def _median_ms(times: list[float]) -> float:
    return round(1e3 * statistics.median(times), 3)


def _timed(fn, *args):
    t = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t


def detector_rates(frames, lookup, params: SimulatedPerceptionParams, *, seed: int,
                   errors: PerceptionErrorParams | None = None, noise_scale: float = 0.0) -> dict:
    """Measured vs configured error rates of :class:`SimulatedDetector` over ``frames``."""
    detector = SimulatedDetector(lookup, params, seed=seed, errors=errors, noise_scale=noise_scale)
    e = detector.errors
    large = large_missed = visible = missed = true_dets = kept = fp = texture_fp = 0
    correct = reported_n = found_correct = textured = 0
    expected_missed = 0.0
    confusions = {(t, r): rate for t, row in detector.confusions.items() for r, rate in row.items()}
    pairs = {pair: [0, 0] for pair in confusions}  # [confused, n]
    ious, mask_errors, detected = [], {k: 0 for k in MASK_ERRORS}, 0
    partial_eligible = partial_n = 0
    for frame in _views(frames, "detector error rates"):
        dets = detector.detect(frame, CLASSES)
        true = [d for d in dets if d.extras["instance_id"]]
        reported = {d.extras["instance_id"]: d for d in true}
        fp += len(dets) - len(true)
        texture_fp += sum(1 for d in dets if d.extras.get("surface_instance"))
        reported_n += len(dets)
        correct += sum(d.category == d.extras["true_category"] for d in true)
        located = localize_detections(true, frame)
        true_dets += len(located)
        kept += sum(d.position_W is not None for d in located)
        h, w = frame.label.shape
        for inst in visible_instances(frame.label, lookup, params.min_pixels):
            textured += inst.category in e.textured_categories
            if inst.category not in CLASSES:
                continue
            hit = inst.instance_id in reported
            visible += 1
            missed += not hit
            point = mask_point_W(inst.mask, frame.depth, frame.intrinsics, frame.X_WC)
            distance = None if point is None else float(np.linalg.norm(point - frame.X_WC[:3, 3]))
            expected_missed += 1 - detector.detection_probability(
                inst, distance if noise_scale > 0 else None)
            if inst.area_px >= 10 * params.size_scale_px and inst.truncation == 0:
                large += 1
                large_missed += not hit
            if not hit:
                continue
            det = reported[inst.instance_id]
            found_correct += det.category == inst.category
            for (t, r), counts in pairs.items():
                if t == inst.category:
                    counts[0] += det.category == r
                    counts[1] += 1
            detected += 1
            ious.append(iou(det.mask, inst.mask))
            errs = det.extras.get("mask_errors", [])
            for k in MASK_ERRORS:
                mask_errors[k] += k in errs
            if inst.area_px >= e.partial_mask_min_share * h * w or inst.truncation > 0:
                partial_eligible += 1
                partial_n += "partial" in errs

    def rate(k, n):
        return round(k / n, 4) if n else None

    def q(values, p):
        return round(float(np.quantile(values, p)), 4) if values else None

    return {
        "precision": rate(correct, reported_n),
        "recall": rate(found_correct, visible),
        "miss_rate_configured": params.miss_rate,
        "miss_rate_large_untruncated": rate(large_missed, large),
        "large_untruncated_instances": large,
        "miss_rate_all_visible": rate(missed, visible),
        "miss_rate_all_visible_expected": rate(expected_missed, visible),
        "visible_instances": visible,
        "confusions": {f"{t}->{r}": {"measured": rate(k, n), "configured": round(confusions[t, r], 4),
                                     "detections": n}
                       for (t, r), (k, n) in pairs.items() if n},
        "false_positives_per_frame": rate(fp, len(frames)),
        "false_positives_per_frame_and_class": rate(fp - texture_fp, len(frames) * len(CLASSES)),
        "false_positives_configured": params.false_positive_rate,
        "texture_false_positives_per_frame": rate(texture_fp, len(frames)),
        "texture_false_positives_per_frame_configured": rate(
            textured * len(CLASSES) * e.texture_false_positive_rate, len(frames)),
        "mask_iou_vs_true": {"mean": round(float(np.mean(ious)), 4) if ious else None,
                             "p10": q(ious, 0.1), "median": q(ious, 0.5)},
        "mask_errors": {
            "partial": {"measured": rate(partial_n, partial_eligible),
                        "configured": e.partial_mask_rate, "of": "large or border-cut detections"},
            "bleed": {"measured": rate(mask_errors["bleed"], detected), "configured": e.bleed_rate},
            "split": {"measured": rate(mask_errors["split"], detected), "configured": e.split_rate},
            "merge": {"measured": rate(mask_errors["merge"], detected), "configured": e.merge_rate,
                      "note": "only where a neighbour touches"},
            "boundary": {"measured": rate(mask_errors["boundary"], detected),
                         "configured": round(_nonzero_radius_share(e.mask_boundary_px), 4),
                         "of": "P(|round(N(0, σ_b))| >= 1)"},
        },
        "localised_fraction_of_true_detections": rate(kept, true_dets),
    }


MASK_ERRORS = ("partial", "bleed", "split", "merge", "boundary")


def _nonzero_radius_share(sigma: float) -> float:
    return math.erfc(0.5 / (sigma * math.sqrt(2))) if sigma > 0 else 0.0


def scorer_rates(frames, lookup, params: SimulatedPerceptionParams, *, seed: int,
                 errors: PerceptionErrorParams | None = None, noise_scale: float = 0.0) -> dict:
    """The room classifier's accuracy and confusions (one sample per room in view and
    frame, and per frame for the room filling most of it) and the ITC score's spread
    about the noiseless score, beside the configured figures."""
    scorer = SimulatedScorer(lookup, params, seed=seed, errors=errors, noise_scale=noise_scale)
    clean = SimulatedScorer(lookup, dataclasses.replace(params, score_noise=0.0), seed=seed)
    e = scorer.errors
    seen, dominant, residuals, expected_correct = {}, [0, 0], [], 0.0
    expected = {}  # (true, predicted) -> sum over sightings of that view's rate
    for frame in _views(frames, "room classifier and scores"):
        rooms = scorer.classify_rooms(frame)
        for r in rooms.values():
            seen[r.true_type, r.predicted] = seen.get((r.true_type, r.predicted), 0) + 1
            expected_correct += 1 - sum(r.confusions.values())
            for predicted, p in r.confusions.items():
                expected[r.true_type, predicted] = expected.get((r.true_type, predicted), 0.0) + p
        if rooms:
            r = max(rooms.values(), key=lambda r: r.share)
            dominant[0] += r.true_type == r.predicted
            dominant[1] += 1
        residuals.append(scorer.score(frame, PROMPTS[:1]) - clean.score(frame, PROMPTS[:1]))
    n = sum(seen.values())
    by_type = {}
    for (true, predicted), k in seen.items():
        by_type.setdefault(true, {})[predicted] = k
    configured_accuracy = {t: round(1 - sum(e.room_confusions.get(t, {}).values()), 4) for t in by_type}
    return {
        "room_classifier": {
            "accuracy": round(sum(k for (t, p), k in seen.items() if t == p) / n, 4) if n else None,
            "accuracy_expected": round(expected_correct / n, 4) if n else None,
            "accuracy_configured_without_object_cues": configured_accuracy,
            "accuracy_of_dominant_room": round(dominant[0] / dominant[1], 4) if dominant[1] else None,
            "confusions": {f"{t}->{p}": {
                "measured": round(seen.get((t, p), 0) / sum(by_type[t].values()), 4),
                "configured": round(e.room_confusions.get(t, {}).get(p, 0.0), 4),
                "expected_with_object_cues": round(rate / sum(by_type[t].values()), 4),
                "rooms_seen": sum(by_type[t].values())}
                for (t, p), rate in sorted(expected.items())},
            "rooms_seen": n,
        },
        "target_score_std_about_noiseless": round(float(np.std(residuals)), 4),
        "target_score_std_configured": {
            "per_view": round(math.hypot(params.score_noise, e.itc_view_noise), 4),
            "bias_per_instance_or_room": e.itc_bias, "note": "the bias is weighted by view share"},
    }


def depth_rates(frames, config: PerceptionConfig) -> dict:
    """Measured depth error (std at 1, 2, 3, 4 m, ±0.25 m) and missing-return shares."""
    p, scale = config.depth_noise, config.noise_scale
    err = {z: [] for z in (1.0, 2.0, 3.0, 4.0)}
    edges = edge_drop = valid = dropped = 0
    for k, frame in enumerate(_views(frames, "depth noise")):
        d = frame.depth
        noisy = add_depth_noise(d, p, scale, seed=k)
        ok = np.isfinite(d) & (d > 0)
        valid += int(ok.sum())
        dropped += int((ok & (noisy == 0)).sum())
        e_mask = depth_edges(d, p.edge_jump)
        edges += int(e_mask.sum())
        edge_drop += int((e_mask & (noisy == 0)).sum())
        for z in err:
            sel = ok & (np.abs(d - z) < 0.25) & (noisy > 0)
            err[z].append((noisy[sel] - d[sel])[::50])
    out = {f"std_at_{z:g}m": {"measured": round(float(np.std(np.concatenate(v))), 5) if v else None,
                               "configured": round(float(p.axial_sigma(z, scale)), 5)}
           for z, v in err.items()}
    out["missing_share_of_valid"] = round(dropped / valid, 4) if valid else None
    out["edge_missing_share"] = {"measured": round(edge_drop / edges, 4) if edges else None,
                                 "configured": min(1.0, scale * p.edge_dropout)}
    return out


def _simulated_times(frames, lookup, config: PerceptionConfig, seed: int) -> dict:
    scorer, detector = make_perception(config, lookup, seed=seed)  # as the closed loop builds them
    t_score, t_detect, t_localize, t_depth = [], [], [], []
    for frame in _views(frames, "timing the simulated backend"):
        t_depth.append(_timed(add_depth_noise, frame.depth, config.depth_noise,
                              config.noise_scale, seed)[1])
        t_score.append(_timed(scorer.score, frame, PROMPTS)[1])
        dets, dt = _timed(detector.detect, frame, CLASSES)
        t_detect.append(dt)
        t_localize.append(_timed(localize_detections, dets, frame)[1])
    return {"simulated_scorer_ms": _median_ms(t_score),
            "simulated_detector_ms": _median_ms(t_detect),
            "depth_noise_ms": _median_ms(t_depth),
            "localisation_ms": _median_ms(t_localize)}


def _real_tiny_times(frames) -> dict:
    try:
        from clue_drake.perception.real import Blip2Scorer, GroundingDinoDetector, SamSegmenter, default_device
    except ImportError as e:  # the optional "models" extra is not installed
        return {"unavailable": f"{type(e).__name__}: {e}"}
    device = default_device()
    scorer = Blip2Scorer.tiny_random(seed=0, device=device)
    sam = SamSegmenter.tiny_random(seed=0, device=device)
    detector = GroundingDinoDetector.tiny_random(seed=0, box_threshold=0.0, device=device)
    for frame in frames[:1]:  # untimed warm-up: lazy initialisation in torch
        scorer.score(frame, PROMPTS)
        sam.segment(frame.rgb, np.array([[10.0, 10.0, 100.0, 100.0]]))
        detector.detect(frame, CLASSES)
    t_score, t_detect, t_sam = [], [], []
    for frame in frames:
        t_score.append(_timed(scorer.score, frame, PROMPTS)[1])
        dets, dt = _timed(detector.detect, frame, CLASSES)
        t_detect.append(dt)
        boxes = np.array([d.box for d in dets]).reshape(-1, 4)
        t_sam.append(_timed(sam.segment, frame.rgb, boxes)[1])
    return {"note": "tiny randomly initialised models, not real weights",
            "device": device,
            "blip2_itc_score_ms": _median_ms(t_score),
            "grounding_dino_detect_ms": _median_ms(t_detect),
            "sam_segment_ms": _median_ms(t_sam),
            "sam_boxes_per_frame": 10}


def run(args) -> dict:
    # Imported here so `clue-drake --help` does not load the generator or the renderer.
    from clue_drake.bench.render import render_times, sample_poses
    from clue_drake.world.generator import generate_house
    from clue_drake.world.scene import HouseRenderer

    house = generate_house(args.seed)
    renderer = HouseRenderer(house)
    poses = sample_poses(house, args.frames, args.seed)
    frames = [renderer.render(*pose) for pose in _views(poses, "rendering views")]
    config = PerceptionConfig(noise_scale=args.noise_scale)
    config.validate()
    K = renderer.intrinsics
    figures = {"house_seed": args.seed, "furnishing_source": house.furnishing_source,
               "noise_scale": config.noise_scale,
               "frames": args.frames, "image": f"{K.width}x{K.height}",
               "prompts": list(PROMPTS), "classes": list(CLASSES)}
    figures.update(_simulated_times(frames, renderer.lookup, config, args.seed))
    figures["real_backends"] = _real_tiny_times(frames[:args.timing_frames])
    kw = {"seed": args.seed, "errors": config.errors, "noise_scale": config.noise_scale}
    figures["simulated_detector"] = detector_rates(frames, renderer.lookup, config.simulated, **kw)
    figures["simulated_scorer"] = scorer_rates(frames, renderer.lookup, config.simulated, **kw)
    figures["depth"] = depth_rates(frames, config)
    figures["render_reference"] = render_times(house, frames=args.timing_frames, seed=args.seed)
    return figures
