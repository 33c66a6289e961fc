"""``clue-drake bench perception``: what perception (paper §III-B/C scores, §III-E/F
detections) costs per frame, and how wrong the simulated detector is.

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
  each look-alike confusion rate, false positives per frame and class, and the share of
  true detections localisation keeps;
- the reference render time measured in the same run (``render.render_times``).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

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


def _median_ms(times: list[float]) -> float:
    return round(1e3 * statistics.median(times), 3)


def _timed(fn, *args):
    t = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t


def detector_rates(frames, lookup, params: SimulatedPerceptionParams, *, seed: int) -> dict:
    """Measured vs configured error rates of :class:`SimulatedDetector` over ``frames``."""
    detector = SimulatedDetector(lookup, params, seed=seed)
    large = large_missed = visible = missed = true_dets = kept = fp = 0
    expected_missed = 0.0
    pairs = {(t, r): [0, 0] for t, row in params.confusions.items() for r in row}  # [confused, n]
    for frame in frames:
        dets = detector.detect(frame, CLASSES)
        reported = {d.extras["instance_id"]: d.category for d in dets if d.extras["instance_id"]}
        fp += sum(1 for d in dets if not d.extras["instance_id"])
        located = localize_detections([d for d in dets if d.extras["instance_id"]], frame)
        true_dets += len(located)
        kept += sum(d.position_W is not None for d in located)
        for inst in visible_instances(frame.label, lookup, params.min_pixels):
            if inst.category not in CLASSES:
                continue
            hit = inst.instance_id in reported
            visible += 1
            missed += not hit
            expected_missed += 1 - detector.detection_probability(inst)
            if inst.area_px >= 10 * params.size_scale_px and inst.truncation == 0:
                large += 1
                large_missed += not hit
            if hit:
                for (t, r), counts in pairs.items():
                    if t == inst.category:
                        counts[0] += reported[inst.instance_id] == r
                        counts[1] += 1

    def rate(k, n):
        return round(k / n, 4) if n else None

    return {
        "miss_rate_configured": params.miss_rate,
        "miss_rate_large_untruncated": rate(large_missed, large),
        "large_untruncated_instances": large,
        "miss_rate_all_visible": rate(missed, visible),
        "miss_rate_all_visible_expected": rate(expected_missed, visible),
        "visible_instances": visible,
        "confusions": {f"{t}->{r}": {"measured": rate(k, n), "configured": params.confusions[t][r],
                                     "detections": n}
                       for (t, r), (k, n) in pairs.items()},
        "false_positives_per_frame_and_class": rate(fp, len(frames) * len(CLASSES)),
        "false_positives_configured": params.false_positive_rate,
        "localised_fraction_of_true_detections": rate(kept, true_dets),
    }


def _simulated_times(frames, lookup, params, seed) -> dict:
    scorer = SimulatedScorer(lookup, params, seed=seed)
    detector = SimulatedDetector(lookup, params, seed=seed)
    t_score, t_detect, t_localize = [], [], []
    for frame in frames:
        t_score.append(_timed(scorer.score, frame, PROMPTS)[1])
        dets, dt = _timed(detector.detect, frame, CLASSES)
        t_detect.append(dt)
        t_localize.append(_timed(localize_detections, dets, frame)[1])
    return {"simulated_scorer_ms": _median_ms(t_score),
            "simulated_detector_ms": _median_ms(t_detect),
            "localisation_ms": _median_ms(t_localize)}


def _real_tiny_times(frames) -> dict:
    try:
        from clue_drake.perception.real import (Blip2Scorer, GroundingDinoDetector, SamSegmenter,
                                                default_device)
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

    if args.frames < 1 or args.timing_frames < 1:
        raise ValueError(f"bench perception: --frames and --timing-frames must be >= 1, "
                         f"got {args.frames}, {args.timing_frames}")
    house = generate_house(args.seed)
    renderer = HouseRenderer(house)
    poses = sample_poses(house, args.frames, args.seed)
    frames = [renderer.render(*pose) for pose in poses]
    params = SimulatedPerceptionParams()
    K = renderer.intrinsics
    figures = {"house_seed": args.seed, "furnishing_source": house.furnishing_source,
               "frames": args.frames, "image": f"{K.width}x{K.height}",
               "prompts": list(PROMPTS), "classes": list(CLASSES)}
    figures.update(_simulated_times(frames, renderer.lookup, params, args.seed))
    figures["real_backends"] = _real_tiny_times(frames[:args.timing_frames])
    figures["simulated_detector"] = detector_rates(frames, renderer.lookup, params, seed=args.seed)
    figures["render_reference"] = render_times(house, frames=args.timing_frames, seed=args.seed)
    return figures
