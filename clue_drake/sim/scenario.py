"""Scenarios: everything one runnable diagram needs, as a dataclass loaded from YAML.

A scenario file names a method preset (``method: clue``); the preset fills in the
parameters that define the method (fusion weights, exploration rule, verification,
value-map update variant) and the file's own keys override them. Drake's typed YAML
loader is strict: an unknown key anywhere is an error naming it.

Presets (the paper's Tables I–III, runnable):

=====================  ==============  ===============================  ============
preset                 fusion          exploration                      verification
=====================  ==============  ===============================  ============
clue                   adaptive (1-H,  CLUE §IV-B: TSP until a frontier  multi-view
                       H)              scores > tau_s, then greedy best
clue_apexnav_switch    adaptive        ApexNav's mode switch            multi-view
clue_adaptive          adaptive, from  CLUE §IV-B                       multi-view
                       P(room|target)
                       adapted online
target_only            target only     CLUE §IV-B                       multi-view
rooms_only             (1, 0)          CLUE §IV-B                       multi-view
objects_only           (0, 1)          CLUE §IV-B                       multi-view
fixed_05_05            (0.5, 0.5)      CLUE §IV-B                       multi-view
vlfm                   target only     greedy best frontier (VLFM)      single view
apexnav                target only     ApexNav's mode switch            single view
=====================  ==============  ===============================  ============

Table III's fixed (1.0, 0.0) and (0.0, 1.0) are exactly ``rooms_only`` and
``objects_only``; ``vlfm`` also uses VLFM's value-map update (confidence floor 0.25,
weak views never overwrite).
"""

import copy
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed

from clue_drake.core.depth_projection import MappingParams
from clue_drake.core.fusion import FusionParams
from clue_drake.core.knowledge_adaptation import KnowledgeAdaptationParams
from clue_drake.core.object_cues import ObjectCueParams
from clue_drake.core.planning import PlanningParams
from clue_drake.core.value_map import ValueMapParams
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
        planning=PlanningParams(safety_margin=0.10)))
    """The closed loop's margin is 0.10 m, not PlanningParams' 0.05: with 0.05 the agent
    grazed objects it had seen, whose mapped edge lies up to a cell short of the real
    one; 0.10 cut contacts per episode 2.4 -> 0.4 (clue), 1.3 -> 0.2 (vlfm), 1.3 -> 0
    (apexnav) on the tuning set (docs/verification.md, "Contacts")."""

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
        for part in (self.schedule, self.camera, self.base, self.perception, self.mapping, self.value_map,
                     self.object_cues, self.fusion, self.adaptation, self.exploration):
            part.validate()


def _preset(fusion: FusionParams, strategy: str = "clue", verify: bool = True,
            semantic_threshold: float | None = None,
            value_map: ValueMapParams | None = None, adapt: bool = False):
    def apply(s: Scenario) -> None:
        s.fusion = fusion
        s.adaptation.enabled = adapt
        s.exploration.exploration.strategy = strategy
        if semantic_threshold is not None:
            s.exploration.exploration.semantic_threshold = semantic_threshold
        s.exploration.navigation.verification.enabled = verify
        s.value_map = value_map or ValueMapParams()
    return apply


PRESETS = {
    "clue": _preset(FusionParams("adaptive")),
    "clue_apexnav_switch": _preset(FusionParams("adaptive"), strategy="apexnav"),
    "clue_adaptive": _preset(FusionParams("adaptive"), adapt=True),
    "target_only": _preset(FusionParams("target_only")),
    "rooms_only": _preset(FusionParams("rooms_only")),
    "objects_only": _preset(FusionParams("objects_only")),
    "fixed_05_05": _preset(FusionParams("fixed", 0.5, 0.5)),
    # VLFM: always the best-valued frontier (a threshold every score exceeds).
    "vlfm": _preset(FusionParams("target_only"), verify=False, semantic_threshold=-1e9,
                    value_map=ValueMapParams.vlfm()),
    "apexnav": _preset(FusionParams("target_only"), strategy="apexnav", verify=False),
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
