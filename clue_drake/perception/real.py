"""Real foundation-model backends through Hugging Face transformers (paper §IV-A: BLIP-2
scores the target and the contextual room, §III-B/§III-C; GroundingDINO detects
objects and a SAM-family model segments them, §III-E/§III-F).

- :class:`Blip2Scorer`: BLIP-2's image-text contrastive (ITC) cosine similarity, the
  max over the Q-Former's query tokens (``Blip2ForImageTextRetrieval`` with
  ``use_image_text_matching_head=False``, what LAVIS's ``match_head="itc"`` that VLFM
  uses computes). One image encoding per frame, all prompts as one text batch.
- :class:`GroundingDinoDetector`: open-vocabulary boxes for the prompt "c1. c2. c3.";
  each box takes the class whose tokens score highest, masks come from a
  :class:`SamSegmenter` when one is given (else None: localisation then uses the box).
  The paper uses YOLOv7 for COCO classes; GroundingDINO covers those too, so one
  detector serves every class.
- :class:`SamSegmenter`: box-prompted masks from ``SamModel`` (any SAM checkpoint in
  that format: facebook/sam-vit-base, or the pruned SlimSAM, the nearest transformers
  has to the paper's MobileSAM).

Weights are never downloaded at run time: ``from_pretrained`` takes a local folder
(or a hub id already in the local cache) and loads with ``local_files_only=True``; a
missing model raises :class:`ModelNotFoundError` saying how to provide it. The device
is CUDA when present (float16 there), else CPU. ``tiny_random`` builds each backend from
a tiny randomly initialised config and an offline tokenizer, so tests and the
benchmark run the real pre-processing, forward and post-processing path on CPU in
seconds (tiny random models, not real weights: their outputs are meaningless).
"""

from __future__ import annotations

import string
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from transformers import (
    AutoProcessor,
    BertConfig,
    BertTokenizer,
    Blip2Config,
    Blip2ForImageTextRetrieval,
    Blip2Processor,
    Blip2QFormerConfig,
    Blip2VisionConfig,
    BlipImageProcessorPil,
    GroundingDinoConfig,
    GroundingDinoForObjectDetection,
    GroundingDinoImageProcessorPil,
    GroundingDinoProcessor,
    SamConfig,
    SamImageProcessorPil,
    SamMaskDecoderConfig,
    SamModel,
    SamProcessor,
    SamPromptEncoderConfig,
    SamVisionConfig,
    SwinConfig,
)

from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.perception.types import Detection, Frame
from clue_drake.world.categories import CATEGORIES


class ModelNotFoundError(FileNotFoundError):
    """A real backend's weights are not on this machine."""


def default_device() -> str:
    return "cuda" if torch.cuda.is_available() else "cpu"


def _rgb(frame: Frame) -> np.ndarray:
    """(H, W, 3) uint8 from an RGB or RGBA frame (Drake renders RGBA)."""
    rgb = np.asarray(frame.rgb)
    if rgb.ndim != 3 or rgb.shape[2] not in (3, 4):
        raise ValueError(f"expected an (H, W, 3|4) RGB image, got shape {rgb.shape}")
    return np.ascontiguousarray(rgb[..., :3], dtype=np.uint8)


def _load(loader, path: str | Path, *, what: str, hub_id: str, config_field: str, **kwargs):
    """``loader.from_pretrained(path, local_files_only=True)`` or a clear error."""
    try:
        return loader.from_pretrained(str(path), local_files_only=True, **kwargs)
    except OSError as e:
        reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ModelNotFoundError(
            f"{what}: no model found at {str(path)!r} ({reason}). Weights are never "
            f"downloaded at run time. On a machine with network, run "
            f"`hf download {hub_id} --local-dir <folder>`, copy <folder> here "
            f"and set PerceptionConfig.{config_field} to it (a hub id already in the local "
            f"Hugging Face cache works too).") from None


def _prepare(model: torch.nn.Module, device: str | None) -> tuple[torch.nn.Module, torch.device]:
    dev = torch.device(device or default_device())
    return model.to(dev).eval(), dev


def _dtype_for(device: str) -> torch.dtype:
    return torch.float16 if device.startswith("cuda") else torch.float32


def offline_tokenizer(extra_words: Sequence[str] = ()) -> BertTokenizer:
    """A BERT WordPiece tokenizer built in memory: special tokens, every category and
    room word, prompt words, and single letters (with ``##`` continuations) so that
    any lower-case word still tokenizes. For tiny test models only."""
    words = ["seems", "like", "there", "is", "a", "an", "the", "ahead", "photo", "of"]
    for name in (*CATEGORIES, *ROOM_TYPES, *extra_words):
        words.extend(name.lower().split())
    pieces = [*string.ascii_lowercase, *("##" + c for c in string.ascii_lowercase),
              *string.digits, *string.punctuation]
    tokens = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]"]
    for t in (*words, *pieces):
        if t not in tokens:
            tokens.append(t)
    return BertTokenizer(vocab={t: i for i, t in enumerate(tokens)})


def _seeded(build, seed: int):
    """Build a randomly initialised model from ``seed`` without touching torch's global RNG."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return build()


class Blip2Scorer:
    """:class:`~clue_drake.perception.types.ImageTextScorer`: BLIP-2 ITC cosine per prompt."""

    HUB_ID = "Salesforce/blip2-itm-vit-g"

    def __init__(self, model: Blip2ForImageTextRetrieval, processor, *, device: str | None = None):
        self.model, self.device = _prepare(model, device)
        self.processor = processor
        self._dtype = next(self.model.vision_model.parameters()).dtype

    @classmethod
    def from_pretrained(cls, path: str | Path, *, device: str | None = None) -> Blip2Scorer:
        device = device or default_device()
        kw = dict(what="BLIP-2 image-text retrieval", hub_id=cls.HUB_ID, config_field="blip2_path")
        model = _load(Blip2ForImageTextRetrieval, path, dtype=_dtype_for(device), **kw)
        return cls(model, _load(AutoProcessor, path, **kw), device=device)

    @classmethod
    def tiny_random(cls, *, seed: int = 0, device: str | None = None) -> Blip2Scorer:
        tokenizer = offline_tokenizer()
        vision = Blip2VisionConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=1,
                                   num_attention_heads=2, image_size=32, patch_size=8)
        qformer = Blip2QFormerConfig(vocab_size=len(tokenizer) + 1, hidden_size=32,
                                     num_hidden_layers=1, num_attention_heads=2,
                                     intermediate_size=64, encoder_hidden_size=32,
                                     max_position_embeddings=64, cross_attention_frequency=1,
                                     use_qformer_text_input=True)
        config = Blip2Config(vision_config=vision.to_dict(), qformer_config=qformer.to_dict(),
                             num_query_tokens=4, image_text_hidden_size=16)
        processor = Blip2Processor(BlipImageProcessorPil(size={"height": 32, "width": 32}), tokenizer)
        return cls(_seeded(lambda: Blip2ForImageTextRetrieval(config), seed), processor, device=device)

    @torch.inference_mode()
    def score(self, frame: Frame, prompts: Sequence[str]) -> np.ndarray:
        if not prompts:
            return np.zeros(0)
        inputs = self.processor(images=_rgb(frame), text=list(prompts), padding=True,
                                return_tensors="pt").to(self.device)
        inputs["pixel_values"] = inputs["pixel_values"].to(self._dtype)
        out = self.model(**inputs, use_image_text_matching_head=False)
        return out.logits_per_image[0].float().cpu().numpy().astype(np.float64)


class SamSegmenter:
    """Box-prompted segmentation with a ``SamModel``: one image encoding per frame,
    one mask per box (the single-mask output)."""

    HUB_ID = "facebook/sam-vit-base"

    def __init__(self, model: SamModel, processor: SamProcessor, *, device: str | None = None):
        self.model, self.device = _prepare(model, device)
        self.processor = processor
        self._dtype = next(self.model.parameters()).dtype

    @classmethod
    def from_pretrained(cls, path: str | Path, *, device: str | None = None) -> SamSegmenter:
        device = device or default_device()
        kw = dict(what="SAM segmenter", hub_id=cls.HUB_ID, config_field="sam_path")
        model = _load(SamModel, path, dtype=_dtype_for(device), **kw)
        return cls(model, _load(SamProcessor, path, **kw), device=device)

    @classmethod
    def tiny_random(cls, *, seed: int = 0, device: str | None = None) -> SamSegmenter:
        config = SamConfig(
            vision_config=SamVisionConfig(hidden_size=32, num_hidden_layers=2, num_attention_heads=2,
                                          image_size=64, patch_size=8, output_channels=16,
                                          window_size=4, global_attn_indexes=[1], mlp_dim=64,
                                          num_pos_feats=8),
            prompt_encoder_config=SamPromptEncoderConfig(hidden_size=16, image_size=64, patch_size=8,
                                                         mask_input_channels=4),
            mask_decoder_config=SamMaskDecoderConfig(hidden_size=16, num_hidden_layers=2,
                                                     num_attention_heads=2, mlp_dim=32,
                                                     iou_head_hidden_dim=16))
        processor = SamProcessor(SamImageProcessorPil(size={"longest_edge": 64},
                                                      pad_size={"height": 64, "width": 64}))
        return cls(_seeded(lambda: SamModel(config), seed), processor, device=device)

    @torch.inference_mode()
    def segment(self, rgb: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """(N, H, W) bool masks for (N, 4) boxes (x0, y0, x1, y1) in pixels."""
        h, w = rgb.shape[:2]
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        if len(boxes) == 0:
            return np.zeros((0, h, w), bool)
        inputs = self.processor(images=rgb, input_boxes=[boxes.tolist()], return_tensors="pt")
        embeddings = self.model.get_image_embeddings(
            inputs["pixel_values"].to(self.device, self._dtype))
        out = self.model(image_embeddings=embeddings,
                         input_boxes=inputs["input_boxes"].to(self.device, self._dtype),
                         multimask_output=False)
        masks = self.processor.image_processor.post_process_masks(
            out.pred_masks.float().cpu(), inputs["original_sizes"], inputs["reshaped_input_sizes"])
        return masks[0][:, 0].numpy().astype(bool)


class GroundingDinoDetector:
    """:class:`~clue_drake.perception.types.ObjectDetector`: GroundingDINO boxes, SAM masks.

    ``box_threshold`` is GroundingDINO's usual 0.35 on the best class-token sigmoid."""

    HUB_ID = "IDEA-Research/grounding-dino-tiny"

    def __init__(self, model: GroundingDinoForObjectDetection, processor: GroundingDinoProcessor,
                 *, segmenter: SamSegmenter | None = None, box_threshold: float = 0.35,
                 device: str | None = None):
        if not 0.0 <= box_threshold <= 1.0:
            raise ValueError(f"GroundingDinoDetector.box_threshold: must be in [0, 1], "
                             f"got {box_threshold!r}")
        self.model, self.device = _prepare(model, device)
        self.processor = processor
        self.segmenter = segmenter
        self.box_threshold = box_threshold

    @classmethod
    def from_pretrained(cls, path: str | Path, *, segmenter: SamSegmenter | None = None,
                        box_threshold: float = 0.35, device: str | None = None
                        ) -> GroundingDinoDetector:
        kw = dict(what="GroundingDINO detector", hub_id=cls.HUB_ID, config_field="grounding_dino_path")
        # float32 everywhere: its deformable attention is not reliable in half precision.
        model = _load(GroundingDinoForObjectDetection, path, **kw)
        return cls(model, _load(AutoProcessor, path, **kw), segmenter=segmenter,
                   box_threshold=box_threshold, device=device)

    @classmethod
    def tiny_random(cls, *, seed: int = 0, segmenter: SamSegmenter | None = None,
                    box_threshold: float = 0.35, device: str | None = None
                    ) -> GroundingDinoDetector:
        tokenizer = offline_tokenizer()
        config = GroundingDinoConfig(
            backbone_config=SwinConfig(embed_dim=8, depths=[1, 1, 1], num_heads=[1, 1, 1],
                                       window_size=4, image_size=64,
                                       out_features=["stage2", "stage3"]),
            text_config=BertConfig(vocab_size=len(tokenizer), hidden_size=16, num_hidden_layers=1,
                                   num_attention_heads=2, intermediate_size=32,
                                   max_position_embeddings=64),
            d_model=32, encoder_layers=1, decoder_layers=2, encoder_ffn_dim=32, decoder_ffn_dim=32,
            encoder_attention_heads=2, decoder_attention_heads=2, num_queries=10,
            num_feature_levels=2, encoder_n_points=2, decoder_n_points=2, max_text_len=32)
        processor = GroundingDinoProcessor(
            GroundingDinoImageProcessorPil(size={"shortest_edge": 64, "longest_edge": 96}), tokenizer)
        return cls(_seeded(lambda: GroundingDinoForObjectDetection(config), seed), processor,
                   segmenter=segmenter, box_threshold=box_threshold, device=device)

    def _class_token_spans(self, names: list[str], text: str, input_ids: list[int]) -> list[list[int]]:
        """Token positions of each class name in the tokenized prompt ``text``."""
        enc = self.processor.tokenizer(text, return_offsets_mapping=True)
        if enc["input_ids"] != input_ids:
            raise RuntimeError("GroundingDinoDetector: tokenizer and processor disagree on the prompt")
        spans, start = [], 0
        for name in names:
            lo, hi = start, start + len(name)
            spans.append([i for i, (a, b) in enumerate(enc["offset_mapping"])
                          if b > a and a >= lo and b <= hi])
            start = hi + 2  # ". "
        return spans

    @torch.inference_mode()
    def detect(self, frame: Frame, classes: Sequence[str]) -> list[Detection]:
        if not classes:
            return []
        rgb = _rgb(frame)
        h, w = rgb.shape[:2]
        names = [c.strip().lower() for c in classes]
        text = ". ".join(names) + "."
        inputs = self.processor(images=rgb, text=text, return_tensors="pt").to(self.device)
        out = self.model(**inputs)
        spans = self._class_token_spans(names, text, inputs["input_ids"][0].tolist())
        probs = out.logits[0].float().sigmoid().cpu()  # (queries, max_text_len)
        per_class = torch.stack([probs[:, s].max(dim=1).values if s else torch.zeros(len(probs))
                                 for s in spans], dim=1)
        score, best = per_class.max(dim=1)
        keep = torch.nonzero(score > self.box_threshold).flatten()
        if len(keep) == 0:
            return []
        cxcywh = out.pred_boxes[0, keep].float().cpu().numpy()
        boxes = np.stack([cxcywh[:, 0] - cxcywh[:, 2] / 2, cxcywh[:, 1] - cxcywh[:, 3] / 2,
                          cxcywh[:, 0] + cxcywh[:, 2] / 2, cxcywh[:, 1] + cxcywh[:, 3] / 2], axis=1)
        boxes = np.clip(boxes * [w, h, w, h], 0, [w, h, w, h])
        # Without a segmenter the mask stays None and localisation uses the box.
        masks = self.segmenter.segment(rgb, boxes) if self.segmenter else [None] * len(boxes)
        return [Detection(classes[int(best[q])], float(score[q]), tuple(float(v) for v in box), mask,
                          extras={"model": "grounding-dino"})
                for q, box, mask in zip(keep.tolist(), boxes, masks)]
