"""Choose the perception backends (paper §IV-A's BLIP-2 + detector, or their simulated
stand-ins) from one config; nothing outside clue_drake/perception names a model.

YAML (``pydrake.common.yaml.yaml_load_typed``, strict about unknown keys; a
``simulated.confusions`` entry merges into the defaults, so set a rate to 0 to drop
a default pair)::

    backend: real
    seed: 0
    noise_scale: 1.0   # simulated error model and depth noise; docs/perception.md
    blip2_path: /models/blip2-itm-vit-g
    grounding_dino_path: /models/grounding-dino-tiny
    sam_path: /models/slimsam-77   # "" for box masks
"""


from dataclasses import dataclass, field

from clue_drake.perception.depth_noise import DepthNoiseParams
from clue_drake.perception.errors import PerceptionErrorParams
from clue_drake.perception.localize import LocalizeParams
from clue_drake.perception.odometry import OdometryDriftParams
from clue_drake.perception.simulated import (
    SimulatedDetector,
    SimulatedPerceptionParams,
    SimulatedScorer,
)
from clue_drake.perception.types import ImageTextScorer, ObjectDetector
from clue_drake.world.labels import LabelLookup

BACKENDS = ("simulated", "real")


@dataclass
class PerceptionConfig:
    backend: str = "simulated"
    """"simulated" (label image + error model, no GPU) or "real" (transformers models)."""
    simulated: SimulatedPerceptionParams = field(default_factory=SimulatedPerceptionParams)
    """Error rates of the simulated scorer and detector."""
    noise_scale: float = 1.0
    """Scales every source of ``errors`` (and the depth noise) at once: 0 = the
    near-oracle model of ``simulated`` alone, 1 = the documented defaults
    (docs/perception.md), 2 = harsh."""
    errors: PerceptionErrorParams = field(default_factory=PerceptionErrorParams)
    """Error sources of the simulated backend at noise_scale 1."""
    depth_noise: DepthNoiseParams = field(default_factory=DepthNoiseParams)
    """The depth camera's noise at noise_scale 1 (either backend: it models the sensor)."""
    blip2_path: str = ""
    """Folder (or cached hub id) of a Blip2ForImageTextRetrieval checkpoint."""
    grounding_dino_path: str = ""
    """Folder (or cached hub id) of a GroundingDINO checkpoint."""
    sam_path: str = ""
    """Folder (or cached hub id) of a SamModel checkpoint; "" leaves masks to the boxes."""
    box_threshold: float = 0.35
    """GroundingDINO's box confidence threshold."""
    device: str = ""
    """torch device for the real backend; "" picks CUDA when present, else CPU."""
    localize: LocalizeParams = field(default_factory=LocalizeParams)
    """Mask -> 3D centre clustering and rejection thresholds."""
    odometry: OdometryDriftParams = field(default_factory=OdometryDriftParams)
    """Wheel-odometry drift of the pose the agent reads; off (all 0) by default, as
    Habitat's GPS + compass is exact. Not scaled by ``noise_scale``."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad field (YAML loading skips __post_init__)."""
        if self.backend not in BACKENDS:
            raise ValueError(f"PerceptionConfig.backend: expected one of {BACKENDS}, "
                             f"got {self.backend!r}")
        self.simulated.validate()
        if not 0 <= self.noise_scale <= 4:
            raise ValueError(f"PerceptionConfig.noise_scale: expected 0..4, got {self.noise_scale!r}")
        self.errors.validate()
        self.depth_noise.validate()
        self.localize.validate()
        self.odometry.validate()


def make_perception(config: PerceptionConfig, lookup: LabelLookup | None = None, *,
                    seed: int = 0) -> tuple[ImageTextScorer, ObjectDetector]:
    """(scorer, detector) for ``config``. The simulated backend needs the scene's
    ``lookup`` (label value -> instance, category, room) and draws every random choice
    from ``seed`` (the scenario's one seed); the real one ignores both."""
    config.validate()
    if config.backend == "simulated":
        if lookup is None:
            raise ValueError("make_perception: backend 'simulated' needs the scene's LabelLookup "
                             "(pass lookup=HouseRenderer(...).lookup or the scene's lookup)")
        kw = {"seed": seed, "errors": config.errors, "noise_scale": config.noise_scale}
        return (SimulatedScorer(lookup, config.simulated, **kw),
                SimulatedDetector(lookup, config.simulated, **kw))
    # Imported here so the simulated path never needs torch or transformers.
    from clue_drake.perception.real import Blip2Scorer, GroundingDinoDetector, SamSegmenter

    device = config.device or None
    segmenter = SamSegmenter.from_pretrained(config.sam_path, device=device) if config.sam_path else None
    return (Blip2Scorer.from_pretrained(config.blip2_path, device=device),
            GroundingDinoDetector.from_pretrained(config.grounding_dino_path, segmenter=segmenter,
                                                  box_threshold=config.box_threshold, device=device))
