"""The closed-loop CLUE diagram, built from a :class:`~clue_drake.sim.scenario.Scenario`.

::

    RgbdSensor(rgb, depth, label, X_WB) ──> perception ──(scores, detections)───┐
                                 depth_image │                                  │
                                             └─> depth_projection (M_geo, frontiers)
    value_map_integrator (v_target, v_room)  object_cue_layer (v_object) <──────┘
          │      └─> [knowledge_adaptation] (adapted P(room|target), cor) ─┐
          └──────────> semantic_fusion (v_sem) <──────────────────────────┘
    frontier_planner (path) <── navigation_verifier (explore/verify/approach/stop)
    path_follower (v, ω) ──> diff_drive_base (x, y, θ) ──> Jackal geometry ──> scene_graph
         ^ contact_count (bumper)  │    └──> pose_logger
                                   └──> [odometry] (drifted pose the agent reads)

Brackets: only when the scenario asks for it (``clue_adaptive``; odometry drift rates).
The object cues also read M_geo (their geodesic spread). Perception, mapping and
exploration are :func:`AddNavigationStack`, which the robot's diagram calls too
(clue_drake/hardware/diagram.py).

Every system is named and acts on the scenario's one :class:`TickSchedule`; the loop is
broken by discrete/abstract state updated on the tick, so there is no algebraic loop.
LCM is never created; Meshcat only when given.
"""

import math
from dataclasses import dataclass, replace

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort, TriggerType
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from clue_drake.core.grid import GridLayer
from clue_drake.core.knowledge_adaptation import room_models
from clue_drake.knowledge.loader import KnowledgeBase
from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.knowledge.schema import TargetKnowledge
from clue_drake.sim.scenario import Scenario
from clue_drake.systems.diff_drive import AddDiffDriveBase, DiffDriveBase
from clue_drake.systems.exploration import AddExplorationSystems, ExplorationHandles
from clue_drake.systems.mapping import AddMappingSystems, MappingSystems
from clue_drake.systems.odometry import OdometryDrift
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
    config = replace(house_config(scenario.house.size, scenario.house.counterfactual),
                     small_objects=scenario.house.small_objects)
    return generate_house(scenario.house.seed, config)


def prompted_rooms(knowledge: TargetKnowledge, adapt: bool) -> list[str]:
    """The room types whose prompts perception scores, channel 1 on: the contextual room,
    then, when the knowledge adapts, every other room type (the adapted contextual room
    may be any of them, and each object's room is read from them)."""
    return [knowledge.contextual_room] + ([r for r in ROOM_TYPES if r != knowledge.contextual_room] if adapt else [])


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
    if scenario.world.kind != "simulation":
        raise ValueError(f"Scenario.world.kind: {scenario.world.kind!r} runs on a robot or a bag: "
                         "`clue-drake robot run` or `clue-drake replay BAG` (docs/hardware.md), "
                         "not in the simulator")
    house = house or scenario_house(scenario)
    kb = knowledge_base or KnowledgeBase.load(scenario.knowledge_file or None)
    knowledge = kb.target(scenario.target)
    category = knowledge.category
    if not house.objects_of(category):
        raise ValueError(f"Scenario.target: the house has no {category!r} "
                         f"(categories present: {sorted({o.category for o in house.objects})})")
    gt = ground_truth or scenario_ground_truth(scenario, house)
    start = episode_start(scenario, gt, category)

    schedule, timer = scenario.schedule, StageTimer()
    builder = DiagramBuilder()
    scene_graph, lookup, jackal, base = AddSimulatedWorld(builder=builder, scenario=scenario, house=house,
                                                          ground_truth=gt, start=start)
    robot_state, camera_pose = base.GetOutputPort("robot_state"), jackal.X_WC
    if scenario.perception.odometry.enabled:  # the agent reads the drifting pose, evaluation the true one
        odometry = builder.AddNamedSystem("odometry", OdometryDrift(
            scenario.perception.odometry, seed=scenario.seed, schedule=schedule))
        builder.Connect(robot_state, odometry.GetInputPort("robot_state"))
        builder.Connect(camera_pose, odometry.GetInputPort("camera_pose"))
        robot_state, camera_pose = odometry.GetOutputPort("robot_state"), odometry.GetOutputPort("camera_pose")
    stack = AddNavigationStack(
        builder=builder, scenario=scenario, knowledge=knowledge, camera=jackal.sensor,
        knowledge_base=kb, intrinsics=jackal.intrinsics, camera_pose=camera_pose, lookup=lookup,
        center_xy=(float(start[0]), float(start[1])),  # the map is centred on the start
        robot_state=robot_state, command=base.GetInputPort("command"),
        contact_count=base.GetOutputPort("contact_count"), timer=timer)
    perception, mapping, exploration = stack.perception, stack.mapping, stack.exploration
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
        if mapping.knowledge_adaptation is not None:
            from clue_drake.viz.meshcat_views import AddKnowledgeView

            # Beside the house, past its +x edge, so the bars stand next to the map layers.
            x_max = gt.spec.origin[0] + gt.spec.cols * gt.spec.resolution
            AddKnowledgeView(builder=builder, meshcat=meshcat, prior=knowledge, schedule=schedule,
                             knowledge=mapping.knowledge_adaptation.GetOutputPort("knowledge"),
                             origin=(x_max + 0.5, gt.spec.origin[1] + 1.0))
    else:
        visualizer = None

    diagram = builder.Build()
    diagram.set_name(f"clue_{scenario.method}")
    return ClueDiagram(diagram, scenario, house, gt, knowledge, lookup, start, jackal, base,
                       perception, mapping, exploration, pose_logger, timer, meshcat, visualizer)


def scenario_ground_truth(scenario: Scenario, house: House) -> GroundTruth:
    """The house's ground truth for the scenario's footprint: with the box, ground truth
    and planner keep the chassis' circumscribed disc clear, so it can turn anywhere on
    a path; the base collides as the box (docs/houses.md)."""
    box = scenario.base.collision == "box"
    return GroundTruth(house, GroundTruthConfig(agent_radius=scenario.base.circumscribed_radius) if box
                       else GroundTruthConfig())


def AddSimulatedWorld(*, builder: DiagramBuilder, scenario: Scenario, house: House, ground_truth: GroundTruth,
                      start) -> tuple[SceneGraph, LabelLookup, JackalHandles, DiffDriveBase]:
    """The simulated world side: the house in a scene graph, the Jackal with its RGB-D
    camera, and the base at ``start`` kept in the free cells of ``ground_truth``."""
    gt, box = ground_truth, scenario.base.collision == "box"
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    lookup = add_house(scene_graph, house)
    jackal = AddJackalWithCamera(builder=builder, scene_graph=scene_graph, params=scenario.camera)
    base = AddDiffDriveBase(builder=builder, params=scenario.base, schedule=scenario.schedule,
                            collision_free=GridLayer(gt.spec, gt.clearance > 0 if box else gt.navigable),
                            initial_pose=tuple(start), pose_input=jackal.pose_input,
                            name="diff_drive_base")
    return scene_graph, lookup, jackal, base


@dataclass
class NavigationStack:
    """What :func:`AddNavigationStack` added: every system that is the same in
    simulation and on a robot."""

    perception: Perception
    mapping: MappingSystems
    exploration: ExplorationHandles


def exploration_config(scenario: Scenario):
    """The scenario's exploration settings. The peers' stopping rules get the camera's
    range and FoV from the scenario (whatever the file or text set them to); with the
    box footprint the planner keeps the chassis' circumscribed disc clear, so the base
    can turn anywhere on a path."""
    config = scenario.exploration
    stopping = replace(config.navigation.stopping, max_depth=scenario.mapping.max_depth,
                       camera_hfov=math.radians(scenario.camera.hfov_deg))
    config = replace(config, navigation=replace(config.navigation, stopping=stopping))
    if scenario.base.collision != "box":
        return config
    radius = max(config.planning.agent_radius, scenario.base.circumscribed_radius)
    return replace(config, planning=replace(config.planning, agent_radius=radius))


def AddNavigationStack(*, builder: DiagramBuilder, scenario: Scenario, knowledge: TargetKnowledge,
                       knowledge_base: KnowledgeBase, camera, intrinsics, camera_pose: OutputPort,
                       robot_state: OutputPort, command: InputPort, center_xy, lookup: LabelLookup | None,
                       timer: StageTimer, contact_count: OutputPort | None = None) -> NavigationStack:
    """Adds perception, the mapping systems and the exploration systems of ``scenario``
    and wires them between the world side's ports: ``camera`` (an ``RgbdSensor``, or
    anything with its port accessors and default render cameras, as the hardware
    interface in clue_drake/hardware/systems.py), its ``camera_pose`` (X_W of the optical
    frame) and ``intrinsics``, the base's ``robot_state`` [x, y, θ], its ``command``
    input [v, ω] and, where it has a bumper, its ``contact_count``. ``knowledge_base``
    gives each detected category's own P(room | c), which its sightings are read
    against when the knowledge adapts online. ``lookup`` is the label lookup the simulated perception
    backend reads; the maps are centred on ``center_xy``. The simulator and the robot
    call this one function, so they run the same systems (docs/hardware.md)."""
    schedule = scenario.schedule
    category = knowledge.category
    # ApexNav's fusion also needs detections of the target's look-alikes.
    look_alikes = scenario.exploration.navigation.stopping.similar_objects.get(category, [])
    classes = list(dict.fromkeys([category, *knowledge.contextual_objects, *look_alikes]))
    rooms = prompted_rooms(knowledge, scenario.adaptation.enabled)
    perception = AddPerception(
        builder=builder, camera=camera, config=scenario.perception,
        prompts=[target_prompt(category)] + [room_prompt(r) for r in rooms],
        classes=classes, lookup=lookup, schedule=schedule, timer=timer, seed=scenario.seed,
        camera_pose=camera_pose)
    known = [knowledge_base.entry(c) for c in classes if c != category and c in knowledge_base]
    mapping = AddMappingSystems(
        builder=builder, intrinsics=intrinsics, mapping_params=scenario.mapping,
        center_xy=center_xy, value_map_params=scenario.value_map, object_cue_params=scenario.object_cues,
        fusion_params=scenario.fusion, schedule=schedule, timer=timer,
        adaptation_params=scenario.adaptation, room_channels={r: 1 + i for i, r in enumerate(rooms)},
        n_channels=1 + len(rooms), room_models=room_models(knowledge, known),
        # Perception's frame, not the camera: one render per tick (docs/architecture.md).
        depth_image=perception.GetOutputPort("depth_image"), camera_pose=camera_pose,
        scores=perception.GetOutputPort("scores"),
        detections=perception.GetOutputPort("detections"), knowledge=knowledge)
    exploration = AddExplorationSystems(
        builder=builder, target=category, max_ticks=scenario.max_steps,  # the episode's budget
        config=exploration_config(scenario), schedule=schedule, timer=timer,
        geometric_map=mapping.depth_projection.GetOutputPort("geometric_map"),
        frontiers=mapping.depth_projection.GetOutputPort("frontiers"),
        v_sem=mapping.semantic_fusion.GetOutputPort("v_sem"),
        detections=perception.GetOutputPort("detections"),
        robot_state=robot_state, command=command, contact_count=contact_count)
    return NavigationStack(perception, mapping, exploration)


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
