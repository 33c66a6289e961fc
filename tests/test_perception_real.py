"""Real transformers backends, run end to end on tiny randomly initialised models
(real pre-processing, batching, forward and post-processing; meaningless weights)."""

import math

import numpy as np
import pytest

from clue_drake.perception.real import (
    Blip2Scorer,
    GroundingDinoDetector,
    ModelNotFoundError,
    SamSegmenter,
    offline_tokenizer,
)
from clue_drake.perception.types import CameraIntrinsics, Frame

H, W = 120, 160
PROMPTS = ["Seems like there is a toilet ahead.", "Seems like there is a bathroom ahead.", "tv"]
CLASSES = ["chair", "potted plant", "tv"]


@pytest.fixture(scope="module")
def frame():
    rng = np.random.default_rng(0)
    return Frame(rgb=rng.integers(0, 256, (H, W, 4), dtype=np.uint8),  # RGBA, as Drake renders
                 depth=np.full((H, W), 2.0, np.float32), X_WC=np.eye(4),
                 intrinsics=CameraIntrinsics.from_hfov(W, H, math.radians(79)))


@pytest.fixture(scope="module")
def sam():
    return SamSegmenter.tiny_random(seed=0, device="cpu")


def test_offline_tokenizer_covers_prompts():
    tok = offline_tokenizer()
    ids = tok("Seems like there is a potted plant ahead. xylophone")["input_ids"]
    assert tok.unk_token_id not in ids  # unknown words fall back to letters
    assert tok.convert_ids_to_tokens(ids)[1:4] == ["seems", "like", "there"]


def test_blip2_scores_one_cosine_per_prompt(frame, tmp_path):
    scorer = Blip2Scorer.tiny_random(seed=0, device="cpu")
    s = scorer.score(frame, PROMPTS)
    assert s.shape == (3,) and s.dtype == np.float64
    assert np.all(np.abs(s) <= 1.0 + 1e-6)  # cosine similarities
    assert len(set(s.round(8))) == 3  # each prompt has its own text embedding
    np.testing.assert_array_equal(scorer.score(frame, PROMPTS), s)
    # Batching does not change a prompt's score.
    np.testing.assert_allclose(scorer.score(frame, PROMPTS[1:2]), s[1:2], atol=1e-5)
    assert scorer.score(frame, []).shape == (0,)
    # Same seed, same weights; saved and loaded through from_pretrained, same scores.
    np.testing.assert_array_equal(Blip2Scorer.tiny_random(seed=0, device="cpu").score(frame, PROMPTS), s)
    scorer.model.save_pretrained(tmp_path)
    scorer.processor.save_pretrained(tmp_path)
    np.testing.assert_allclose(Blip2Scorer.from_pretrained(tmp_path, device="cpu").score(frame, PROMPTS),
                               s, atol=1e-6)


def test_sam_one_mask_per_box(frame, sam):
    boxes = np.array([[10, 20, 60, 90], [80, 10, 150, 100]], float)
    masks = sam.segment(frame.rgb[..., :3], boxes)
    assert masks.shape == (2, H, W) and masks.dtype == bool
    assert sam.segment(frame.rgb[..., :3], np.zeros((0, 4))).shape == (0, H, W)


def test_grounding_dino_detections_shapes_and_ranges(frame, sam, tmp_path):
    det = GroundingDinoDetector.tiny_random(seed=0, box_threshold=0.0, segmenter=sam, device="cpu")
    dets = det.detect(frame, CLASSES)
    assert len(dets) == 10  # threshold 0: one detection per query of the tiny model
    for d in dets:
        assert d.category in CLASSES
        assert 0.0 < d.confidence < 1.0
        x0, y0, x1, y1 = d.box
        assert 0 <= x0 <= x1 <= W and 0 <= y0 <= y1 <= H
        assert d.mask.shape == (H, W) and d.mask.dtype == bool
    assert det.detect(frame, []) == []
    det.box_threshold = 1.0
    assert det.detect(frame, CLASSES) == []
    # Without a segmenter the mask is left to localisation (the box); load path round trip.
    det.model.save_pretrained(tmp_path)
    det.processor.save_pretrained(tmp_path)
    loaded = GroundingDinoDetector.from_pretrained(tmp_path, box_threshold=0.0, device="cpu")
    again = loaded.detect(frame, CLASSES)
    assert [d.category for d in again] == [d.category for d in dets]
    np.testing.assert_allclose([d.box for d in again], [d.box for d in dets], atol=1e-3)
    assert all(d.mask is None for d in again)


def test_grounding_dino_class_token_spans(frame):
    det = GroundingDinoDetector.tiny_random(seed=1, device="cpu")
    names = ["chair", "potted plant", "tv"]
    text = "chair. potted plant. tv."
    ids = det.processor.tokenizer(text)["input_ids"]
    spans = det._class_token_spans(names, text, ids)
    tokens = det.processor.tokenizer.convert_ids_to_tokens(ids)
    assert [[tokens[i] for i in s] for s in spans] == [["chair"], ["potted", "plant"], ["tv"]]


@pytest.mark.parametrize("load", [Blip2Scorer.from_pretrained, SamSegmenter.from_pretrained,
                                  GroundingDinoDetector.from_pretrained])
def test_missing_model_says_how_to_provide_it(load, tmp_path):
    missing = tmp_path / "no-such-model"
    with pytest.raises(ModelNotFoundError) as e:
        load(missing, device="cpu")
    msg = str(e.value)
    assert str(missing) in msg and "hf download" in msg and "PerceptionConfig." in msg
