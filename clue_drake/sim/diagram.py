"""The closed-loop CLUE diagram, built from a :class:`~clue_drake.sim.scenario.Scenario`.

::

    RgbdSensor(rgb, depth, label, X_WB) ──> perception ──(scores, detections)───┐
                                 depth_image │                                  │
                                             └─> depth_projection (M_geo, frontiers)
    value_map_integrator (v_target, v_room)  object_cue_layer (v_object) <──────┘
                   └──────────> semantic_fusion (v_sem)
    frontier_planner (path) <── navigation_verifier (explore/verify/approach/stop)
    path_follower (v, ω) ──> diff_drive_base (x, y, θ) ──> Jackal geometry ──> scene_graph
                                               └──> pose_logger

Every system is named and acts on the scenario's one :class:`TickSchedule`; the loop is
broken by discrete/abstract state updated on the tick, so there is no algebraic loop.
LCM is never created; Meshcat only when given.
"""

from dataclasses import dataclass, replace

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from clue_drake.core.grid import GridLayer
from clue_drake.knowledge.loader import KnowledgeBase
from clue_drake.knowledge.schema import TargetKnowledge
from clue_drake.sim.scenario import Scenario
from clue_drake.systems.diff_drive import AddDiffDriveBase, DiffDriveBase
from clue_drake.systems.exploration import AddExplorationSystems, ExplorationHandles
from clue_drake.systems.mapping import AddMappingSystems, MappingSystems
from clue_drake.systems.perception import AddPerception, Perception
from clue_drake.util.timing import StageTimer
from clue_drake.world.generator import generate_house, house_config
from clue_drake.world.ground_truth import GroundTruth, GroundTruthConfig
from clue_drake.world.house import House, load_house
from clue_drake.world.labels import LabelLookup
from clue_drake.world.scene import AddJackalWithCamera, JackalHandles, add_house


def target_prompt(category: str) -> str:
    """VLFM's BLIP-2 prompt for the target object."""
    return f"Seems like there is a {category} ahead."


def room_prompt(room: str) -> str:
    """The same sentence for the contextual room (paper §III-D)."""
    return f"Seems like there is a {room} ahead."


@dataclass
class ClueDiagram:
    """The built diagram and handles to its parts."""

    diagram: Diagram
    scenario: Scenario
    house: House
    ground_truth: GroundTruth
    knowledge: TargetKnowledge
    lookup: LabelLookup
    start: np.ndarray  # [x, y, yaw]
    jackal: JackalHandles
    base: DiffDriveBase
    perception: Perception
    mapping: MappingSystems
    exploration: ExplorationHandles
    pose_logger: VectorLogSink
    """Logs the base's [x, y, θ] once a tick, at t = k T: the pose that tick's stages
    see (a publish precedes the base's move at the same instant)."""
    timer: StageTimer
    """Every stage's wall times."""
    meshcat: Meshcat | None = None
    visualizer: object | None = None  # viz.meshcat_views.NavigationVisualizer with meshcat

    @property
    def target_category(self) -> str:
        return self.knowledge.category


def scenario_house(scenario: Scenario) -> House:
    if scenario.house.file:
        return load_house(scenario.house.file)
    return generate_house(scenario.house.seed, house_config(scenario.house.size))


def episode_start(scenario: Scenario, ground_truth: GroundTruth, category: str) -> np.ndarray:
    """The scenario's start, or one drawn from its seed on the navigable grid."""
    if scenario.start:
        start = np.asarray(scenario.start, dtype=float)
        if not ground_truth.is_navigable(start[:2]):
            raise ValueError(f"Scenario.start: {scenario.start[:2]} is not navigable in the house")
        return start
    rng = np.random.default_rng(scenario.seed)
    xy = ground_truth.sample_start(rng, category=category, min_distance=scenario.min_start_distance)
    return np.array([xy[0], xy[1], rng.uniform(-np.pi, np.pi)])


def build_clue_diagram(scenario: Scenario, *, house: House | None = None,
                       ground_truth: GroundTruth | None = None,
                       knowledge_base: KnowledgeBase | None = None,
                       meshcat: Meshcat | None = None) -> ClueDiagram:
    """Builds the whole closed loop for ``scenario`` (house, target and start included).
    ``house``/``ground_truth``/``knowledge_base`` may be passed in to reuse them."""
    scenario.validate()
    house = house or scenario_house(scenario)
    kb = knowledge_base or KnowledgeBase.load(scenario.knowledge_file or None)
    knowledge = kb.target(scenario.target)
    category = knowledge.category
    if not house.objects_of(category):
        raise ValueError(f"Scenario.target: the house has no {category!r} "
                         f"(categories present: {sorted({o.category for o in house.objects})})")
    # The box footprint: ground truth and planner keep the chassis' circumscribed disc
    # clear, so it can turn anywhere on a path; the base collides as the box (docs/houses.md).
    box = scenario.base.collision == "box"
    r_box = scenario.base.circumscribed_radius
    gt_config = GroundTruthConfig(agent_radius=r_box) if box else GroundTruthConfig()
    gt = ground_truth or GroundTruth(house, gt_config)
    start = episode_start(scenario, gt, category)
    planning = scenario.exploration.planning
    exploration_config = scenario.exploration if not box else replace(
        scenario.exploration, planning=replace(planning, agent_radius=max(planning.agent_radius, r_box)))

    schedule, timer = scenario.schedule, StageTimer()
    builder = DiagramBuilder()
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    lookup = add_house(scene_graph, house)
    jackal = AddJackalWithCamera(builder=builder, scene_graph=scene_graph, params=scenario.camera)
    base = AddDiffDriveBase(builder=builder, params=scenario.base, schedule=schedule,
                            collision_free=GridLayer(gt.spec, gt.clearance > 0 if box else gt.navigable),
                            initial_pose=tuple(start), pose_input=jackal.pose_input,
                            name="diff_drive_base")
    classes = [category] + [c for c in knowledge.contextual_objects if c != category]
    perception = AddPerception(
        builder=builder, camera=jackal.sensor, config=scenario.perception,
        prompts=[target_prompt(category), room_prompt(knowledge.contextual_room)],
        classes=classes, lookup=lookup, schedule=schedule, timer=timer, seed=scenario.seed)
    mapping = AddMappingSystems(
        builder=builder, intrinsics=jackal.intrinsics, mapping_params=scenario.mapping,
        center_xy=(float(start[0]), float(start[1])),  # the map is centred on the start
        value_map_params=scenario.value_map, object_cue_params=scenario.object_cues,
        fusion_params=scenario.fusion, schedule=schedule, timer=timer,
        # Perception's frame, not the camera: one render per tick (docs/architecture.md).
        depth_image=perception.GetOutputPort("depth_image"), camera_pose=jackal.X_WC,
        scores=perception.GetOutputPort("scores"),
        detections=perception.GetOutputPort("detections"), knowledge=knowledge)
    exploration = AddExplorationSystems(
        builder=builder, target=category, max_ticks=scenario.max_steps,  # the episode's budget
        config=exploration_config, schedule=schedule, timer=timer,
        geometric_map=mapping.depth_projection.GetOutputPort("geometric_map"),
        frontiers=mapping.depth_projection.GetOutputPort("frontiers"),
        v_sem=mapping.semantic_fusion.GetOutputPort("v_sem"),
        detections=perception.GetOutputPort("detections"),
        robot_state=base.GetOutputPort("robot_state"), command=base.GetInputPort("command"),
        contact_count=base.GetOutputPort("contact_count"))
    pose_logger = LogVectorOutput(base.GetOutputPort("robot_state"), builder,
                                  publish_triggers={TriggerType.kPeriodic},
                                  publish_period=schedule.period)
    pose_logger.set_name("pose_logger")

    if meshcat is not None:
        from clue_drake.viz.house_view import look_at_house

        look_at_house(meshcat, house)
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(
            role=Role.kIllustration, publish_period=schedule.period))
        from clue_drake.viz.meshcat_views import AddNavigationVisualizer

        visualizer = AddNavigationVisualizer(
            builder=builder, meshcat=meshcat, ports=navigation_ports(mapping, exploration, perception),
            schedule=schedule, area=GridLayer(gt.spec, gt.footprint))
    else:
        visualizer = None

    diagram = builder.Build()
    diagram.set_name(f"clue_{scenario.method}")
    return ClueDiagram(diagram, scenario, house, gt, knowledge, lookup, start, jackal, base,
                       perception, mapping, exploration, pose_logger, timer, meshcat, visualizer)


def navigation_ports(mapping: MappingSystems, exploration: ExplorationHandles,
                     perception: Perception) -> dict:
    """The output ports the Meshcat navigation view draws, by the names it expects."""
    return {
        "v_target": mapping.value_map_integrator.GetOutputPort("v_target"),
        "v_room": mapping.value_map_integrator.GetOutputPort("v_room"),
        "v_object": mapping.object_cue_layer.GetOutputPort("v_object"),
        "v_sem": mapping.semantic_fusion.GetOutputPort("v_sem"),
        "geometric_map": mapping.depth_projection.GetOutputPort("geometric_map"),
        "frontiers": mapping.depth_projection.GetOutputPort("frontiers"),
        "path": exploration.frontier_planner.GetOutputPort("path"),
        "goal": exploration.frontier_planner.GetOutputPort("path"),
        "viewpoints": exploration.navigation_verifier.GetOutputPort("navigator"),
        "detections": perception.GetOutputPort("detections"),
    }
