"""Scenarios: everything one runnable diagram needs, as a dataclass loaded from YAML.

A scenario file names a method preset (``method: clue``); the preset fills in the
parameters that define the method (fusion weights, exploration rule, verification,
value-map update variant) and the file's own keys override them. Drake's typed YAML
loader is strict: an unknown key anywhere is an error naming it.

Presets (the paper's Tables I–III, runnable):

=======================  ============  ================================  ===============
preset                   fusion        exploration                       verification
=======================  ============  ================================  ===============
clue                     adaptive      CLUE §IV-B: TSP until a frontier  multi-view
                         (1-H, H)      scores > tau_s, then greedy best
clue_apexnav_switch      adaptive      ApexNav's mode switch             multi-view
clue_adaptive            adaptive,     CLUE §IV-B                        multi-view
                         from P(room|
                         target)
                         adapted
                         online
target_only              target only   CLUE §IV-B                        multi-view
rooms_only               (1, 0)        CLUE §IV-B                        multi-view
objects_only             (0, 1)        CLUE §IV-B                        multi-view
fixed_05_05              (0.5, 0.5)    CLUE §IV-B                        multi-view
vlfm                     target only   VLFM: greedy best frontier by     VLFM's target
                                       median of non-zero value cells,   cloud, stop
                                       on VLFM's frontier map            within 0.9 m
apexnav                  (1, 0)        ApexNav's mode switch             ApexNav's
                                                                         target fusion
vlfm_first_detection     target only   greedy best frontier (max)        first detection
apexnav_first_detection  target only   ApexNav's mode switch             first detection
=======================  ============  ================================  ===============

Table III's fixed (1.0, 0.0) and (0.0, 1.0) are exactly ``rooms_only`` and
``objects_only``; ``vlfm`` and ``vlfm_first_detection`` also use VLFM's value-map update
(confidence floor 0.25, weak views never overwrite). ``vlfm`` and ``apexnav`` follow the
peers' released code field by field (docs/peers.md: each behaviour, the peer's file, our
field and value, and what we could not reproduce); the ``*_first_detection`` presets are
what they were before, CLUE's maps with the first detection at tau_c accepted, kept as
ablations.
"""

import copy
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed

from clue_drake.core.depth_projection import MappingParams
from clue_drake.core.exploration import ExplorationParams
from clue_drake.core.fusion import FusionParams
from clue_drake.core.knowledge_adaptation import KnowledgeAdaptationParams
from clue_drake.core.object_cues import ObjectCueParams
from clue_drake.core.peer_stopping import PeerStoppingParams
from clue_drake.core.planning import PlanningParams
from clue_drake.core.value_map import ValueMapParams
from clue_drake.core.verification import NavigationParams
from clue_drake.hardware.config import WorldConfig
from clue_drake.perception.factory import PerceptionConfig
from clue_drake.systems.diff_drive import DiffDriveBaseParams
from clue_drake.systems.exploration import ExplorationSystemsConfig
from clue_drake.systems.schedule import TickSchedule
from clue_drake.world.counterfactual import check_rule
from clue_drake.world.scene import RgbdCameraParams


@dataclass
class HouseSource:
    """Which house: a house file when ``file`` is set, else the generator's ``seed``."""

    seed: int = 0
    file: str = ""
    size: str = "small"  # the generator's size preset for ``seed`` (docs/houses.md)
    counterfactual: str = ""  # the generator's counterfactual rule for ``seed`` ("" = none; docs/houses.md)
    small_objects: bool = True
    """The generator's small objects on surfaces for ``seed`` (docs/houses.md); false: the
    house as generated before they existed, furniture identical."""


@dataclass
class Scenario:
    name: str = "clue"
    method: str = "clue"
    """A key of :data:`PRESETS`; the preset's settings apply before the file's own."""
    house: HouseSource = field(default_factory=HouseSource)
    target: str = "toilet"
    """Object category in text; open-vocabulary names resolve through the knowledge."""
    start: list[float] = field(default_factory=list)
    """[x, y, yaw]; empty: drawn from ``seed`` on the navigable grid, at least
    ``min_start_distance`` (geodesic) from the target's view points."""
    min_start_distance: float = 2.0
    seed: int = 0
    """The one seed: the start draw and every random choice of perception."""
    schedule: TickSchedule = field(default_factory=TickSchedule)
    """The tick every stage acts on, and their order inside it."""
    max_steps: int = 500
    """T: step budget."""
    success_distance: float = 0.2
    """d_s (m): STOP counts as success within this geodesic distance of a goal view
    point (navigable points within 1.0 m of an instance that see it)."""
    knowledge_file: str = ""
    """Knowledge JSON; empty: the shipped ``clue_drake/data/knowledge.json``."""
    camera: RgbdCameraParams = field(default_factory=RgbdCameraParams)
    base: DiffDriveBaseParams = field(default_factory=DiffDriveBaseParams)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    mapping: MappingParams = field(default_factory=MappingParams)
    value_map: ValueMapParams = field(default_factory=ValueMapParams)
    object_cues: ObjectCueParams = field(default_factory=ObjectCueParams)
    fusion: FusionParams = field(default_factory=FusionParams)
    adaptation: KnowledgeAdaptationParams = field(default_factory=KnowledgeAdaptationParams)
    """Online adaptation of P(room | target) and the contextual objects (preset
    ``clue_adaptive``; docs/knowledge.md, "Online adaptation")."""
    exploration: ExplorationSystemsConfig = field(default_factory=lambda: ExplorationSystemsConfig(
        planning=PlanningParams(safety_margin=0.10, preferred_clearance=0.40)))
    """The closed loop's margin is 0.10 m, not PlanningParams' 0.05: with 0.05 the agent
    grazed objects it had seen, whose mapped edge lies up to a cell short of the real
    one; 0.10 cut contacts per episode 2.4 -> 0.4 (clue), 1.3 -> 0.2 (vlfm), 1.3 -> 0
    (apexnav) on the tuning set. Its paths stand off obstacles by 0.40 m where the map
    leaves room (PlanningParams' own default: 0): with the base's stop on contact, on
    the hm3d tuning set 1100-1159, against the stop alone, contacts per episode 0.52 ->
    0.18 (clue), 0.15 -> 0.02 (vlfm), 0.47 -> 0.12 (apexnav), at a cost to vlfm's SR (32
    -> 25 of 60) from earlier false-positive stops (docs/verification.md, "The bumper's
    stop and standing off")."""
    world: WorldConfig = field(default_factory=WorldConfig)
    """The world side: the simulator (default) or a robot over ROS (docs/hardware.md)."""

    def validate(self) -> None:
        """Raises ValueError naming the bad field (YAML loading skips __post_init__)."""
        if self.method not in PRESETS:
            raise ValueError(f"Scenario.method: unknown preset {self.method!r}; "
                             f"known: {sorted(PRESETS)}")
        if not isinstance(self.target, str) or not self.target.strip():
            raise ValueError(f"Scenario.target: expected an object name, got {self.target!r}")
        for name, seed in (("seed", self.seed), ("house.seed", self.house.seed)):
            if seed < 0:
                raise ValueError(f"Scenario.{name}: expected an integer >= 0, got {seed}")
        if self.start and len(self.start) != 3:
            raise ValueError(f"Scenario.start: expected [x, y, yaw] or [], got {self.start}")
        if self.max_steps < 1 or not self.success_distance > 0:
            raise ValueError("Scenario: success_distance must be > 0 and max_steps >= 1, "
                             f"got {self.success_distance}, {self.max_steps}")
        if self.house.counterfactual and self.house.file:
            raise ValueError(f"Scenario.house.counterfactual: {self.house.counterfactual!r} applies to a "
                             f"generated house, not to the house file {self.house.file!r}")
        check_rule(self.house.counterfactual)
        if not isinstance(self.house.small_objects, bool):
            raise ValueError(f"Scenario.house.small_objects: expected true or false, got {self.house.small_objects!r}")
        if not self.house.small_objects and self.house.file:
            raise ValueError("Scenario.house.small_objects: false applies to a generated house, not to the "
                             f"house file {self.house.file!r} (it holds what it holds)")
        if self.world.kind != "simulation" and self.perception.odometry.enabled:
            raise ValueError(f"Scenario.perception.odometry: drift is simulated; on world.kind "
                             f"{self.world.kind!r} the robot's own odometry drifts (set its rates to 0)")
        for part in (self.schedule, self.camera, self.base, self.perception, self.mapping, self.value_map,
                     self.object_cues, self.fusion, self.adaptation, self.exploration, self.world):
            part.validate()


def _preset(fusion: FusionParams, strategy: str = "clue", verify: bool = True,
            semantic_threshold: float | None = None,
            value_map: ValueMapParams | None = None, adapt: bool = False):
    def apply(s: Scenario) -> None:
        _reset_peer_settings(s)
        s.fusion = fusion
        s.adaptation.enabled = adapt
        s.exploration.exploration.strategy = strategy
        if semantic_threshold is not None:
            s.exploration.exploration.semantic_threshold = semantic_threshold
        s.exploration.navigation.verification.enabled = verify
        s.value_map = value_map or ValueMapParams()
    return apply


def _reset_peer_settings(s: Scenario) -> None:
    """The fields the peer presets set, back to their defaults, so that a scenario
    re-run under another method (``load_scenario(method=...)``) drops them."""
    mapping, navigation = MappingParams(), NavigationParams()
    for name in ("frontier_rule", "inflation_square_cells", "min_unexplored_area", "value_cone", "column_angles"):
        setattr(s.mapping, name, getattr(mapping, name))
    exploration = ExplorationParams()
    for name in ("score_reduction", "score_radius", "semantic_threshold", "sigma_threshold",
                 "max_to_mean_threshold", "max_to_mean_percentage"):
        setattr(s.exploration.exploration, name, getattr(exploration, name))
    s.exploration.navigation.stopping = navigation.stopping
    s.exploration.navigation.stop_distance = navigation.stop_distance


# ApexNav's LLM answers for HM3D (llm/answers/llm_answer_hm3d.txt): look-alikes and the
# fused confidence that accepts each target, in our category names (docs/peers.md).
APEXNAV_SIMILAR_OBJECTS = {
    "couch": ["chair", "bed", "dining table"],
    "tv": ["laptop", "picture"],
    "chair": ["couch", "toilet", "potted plant"],
    "toilet": ["chair", "potted plant", "sink"],
    "bed": ["couch", "dining table"],
    "potted plant": ["floor lamp", "toilet"],
}
APEXNAV_CLASS_THRESHOLDS = {"couch": 0.6, "tv": 0.45, "chair": 0.5, "toilet": 0.45, "bed": 0.65,
                            "potted plant": 0.4}


def _vlfm(s: Scenario) -> None:
    """VLFM as its code runs in Habitat (docs/peers.md has each field's source)."""
    _preset(FusionParams("target_only"), verify=False, semantic_threshold=-1e9, value_map=ValueMapParams.vlfm())(s)
    s.exploration.exploration.score_reduction = "median_nonzero"
    s.exploration.exploration.score_radius = 0.5
    s.mapping.frontier_rule = "vlfm"
    s.mapping.inflation_square_cells = 7
    s.mapping.min_unexplored_area = 1.5
    s.mapping.value_cone = "max_depth"
    s.mapping.column_angles = "linspace"
    s.exploration.navigation.stop_distance = 0.9  # pointnav_stop_radius
    # Its camera range and FoV come from the scenario's when the diagram is built.
    s.exploration.navigation.stopping = PeerStoppingParams(rule="vlfm", detection_confidence=0.4)


def _apexnav(s: Scenario) -> None:
    """ApexNav as its code runs in Habitat (docs/peers.md has each field's source)."""
    # One prompt names the LLM's room and the target: the two channels, summed.
    _preset(FusionParams("rooms_only"), strategy="apexnav", verify=False)(s)
    s.exploration.exploration.sigma_threshold = 0.015
    s.exploration.exploration.max_to_mean_threshold = 1.10
    s.exploration.exploration.max_to_mean_percentage = 0.90
    s.exploration.navigation.stopping = PeerStoppingParams(
        rule="apexnav", detection_confidence=0.4, min_observations=2,
        similar_objects=copy.deepcopy(APEXNAV_SIMILAR_OBJECTS), class_thresholds=dict(APEXNAV_CLASS_THRESHOLDS))


PRESETS = {
    "clue": _preset(FusionParams("adaptive")),
    "clue_apexnav_switch": _preset(FusionParams("adaptive"), strategy="apexnav"),
    "clue_adaptive": _preset(FusionParams("adaptive"), adapt=True),
    "target_only": _preset(FusionParams("target_only")),
    "rooms_only": _preset(FusionParams("rooms_only")),
    "objects_only": _preset(FusionParams("objects_only")),
    "fixed_05_05": _preset(FusionParams("fixed", 0.5, 0.5)),
    "vlfm": _vlfm,
    "apexnav": _apexnav,
    # The presets before the faithful ones, as ablations: CLUE's map and frontiers, the
    # first detection at tau_c accepted. VLFM's: always the best-valued frontier (a
    # threshold every score exceeds), max over the disc.
    "vlfm_first_detection": _preset(FusionParams("target_only"), verify=False, semantic_threshold=-1e9,
                                    value_map=ValueMapParams.vlfm()),
    "apexnav_first_detection": _preset(FusionParams("target_only"), strategy="apexnav", verify=False),
}


def preset_scenario(method: str, base: Scenario | None = None) -> Scenario:
    """``base`` (default: all defaults) with ``method``'s preset applied."""
    if method not in PRESETS:
        raise ValueError(f"unknown method {method!r}; known: {sorted(PRESETS)}")
    s = copy.deepcopy(base) if base is not None else Scenario()
    s.method = method
    PRESETS[method](s)
    return s


def load_scenario(path, *, method: str | None = None, text: str = "") -> Scenario:
    """Reads a scenario file: its ``method`` preset first, then the file's keys, then
    the keys of the YAML ``text`` (as hardware_sim's ``--scenario_text``: any field,
    e.g. ``"{target: bed, max_steps: 100, fusion: {mode: rooms_only}}"``).
    ``method`` overrides the file's preset (a benchmark runs one file under many)."""
    path = Path(path)
    try:
        file_text = path.read_text(encoding="utf-8")
        raw = yaml.safe_load(file_text)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ValueError(f"{path}: cannot read scenario: {e}") from e
    if raw is None:
        raise ValueError(f"{path}: empty scenario file; expected at least 'method: PRESET' "
                         f"(one of {sorted(PRESETS)})")
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: a scenario is a mapping of keys, got {type(raw).__name__}")
    file_method = raw.get("method", "clue")
    if not isinstance(file_method, str) or file_method not in PRESETS:
        raise ValueError(f"{path}: method: unknown preset {file_method!r}; known: {sorted(PRESETS)}")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=file_text,
                                   defaults=preset_scenario(file_method))
    except RuntimeError as e:
        raise ValueError(f"{path}: {e}") from e
    if method is not None and method != scenario.method:
        # Re-apply: the file's explicit method-defining keys give way to the preset.
        scenario = preset_scenario(method, scenario)
    # The file's paths are relative to the file; the text's to the working directory.
    if scenario.house.file and not Path(scenario.house.file).is_absolute():
        scenario.house.file = str((path.parent / scenario.house.file).resolve())
    if text:
        try:
            text_method = (yaml.safe_load(text) or {}).get("method", scenario.method)
            if text_method != scenario.method:
                scenario = preset_scenario(text_method, scenario)  # as a file's method key
            scenario = yaml_load_typed(schema=Scenario, data=text, defaults=scenario)
        except (yaml.YAMLError, AttributeError, RuntimeError, ValueError) as e:
            raise ValueError(f"scenario text {text!r}: {e}") from e
    try:
        scenario.validate()
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e
    return scenario


def revalidate(scenario: Scenario, path) -> Scenario:
    """``scenario`` from file ``path`` checked again after command-line overrides, whose
    values bypassed :func:`load_scenario`'s checks."""
    try:
        scenario.validate()
    except ValueError as e:
        raise ValueError(f"{path} with the command-line options: {e}") from e
    return scenario
