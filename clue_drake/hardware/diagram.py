"""The hardware variant of the CLUE diagram: the same perception, mapping, fusion,
exploration and verification systems as in simulation (``AddNavigationStack``), with
the world side swapped, as Drake's hardware_sim swaps a simulated station for drivers::

    RobotSensors (frame of the tick: rgb, depth, [label], X_WC, robot_state)
        ──> perception ──> mapping ──> fusion ──> planner / verifier / follower
    path_follower (v, ω) ──> RobotCommand (limits; cmd_vel only with --enable-motion)

The loop is Drake's ``Simulator`` on the same tick schedule: paced to wall time at
``world.ros.realtime_rate`` on a robot, as fast as the data allows for a bag. The frame
for each tick is taken at the end of the tick before, so a tick never starts before
its data and the loop follows the sensors as Drake's LcmDrivenLoop follows messages
(docs/hardware.md, "Time").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Meshcat, Rgba, SceneGraph
from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus, LeafSystem, TriggerType
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from clue_drake.hardware.frames import FrameSnapshot
from clue_drake.hardware.systems import RobotCommand, RobotSensors, base_transform, camera_mount_transform
from clue_drake.knowledge.loader import KnowledgeBase
from clue_drake.knowledge.schema import TargetKnowledge
from clue_drake.sim.diagram import AddNavigationStack, NavigationStack, navigation_ports, scenario_house
from clue_drake.sim.scenario import Scenario
from clue_drake.systems.schedule import TickSchedule
from clue_drake.util.timing import StageTimer
from clue_drake.world.labels import LabelLookup
from clue_drake.world.scene import add_house, intrinsics


def required_images(scenario: Scenario) -> tuple[str, ...]:
    """The image streams perception needs: colour for the real models; the label image
    for the simulated backend, which only the simulator stand-in publishes (test-only)."""
    if scenario.perception.backend != "simulated":
        return ("depth", "color")
    if not scenario.world.ros.topics.label_image:
        raise ValueError("perception.backend 'simulated' on the ros world reads a label image, which "
                         "only the simulator stand-in publishes (world.ros.topics.label_image is empty); "
                         "on a robot use perception.backend: real (docs/hardware.md, 'Perception')")
    return ("depth", "label")


def stand_in_lookup(scenario: Scenario) -> LabelLookup:
    """The label lookup of the scenario's house, as the stand-in's scene assigns it
    (``add_house`` numbers labels in the house's order): test-only."""
    return add_house(SceneGraph(), scenario_house(scenario))


class RobotMarker(LeafSystem):
    """Draws the robot's chassis in Meshcat at ``robot_state`` once a tick (and into a
    recording): without a scene graph there is no MeshcatVisualizer to do it."""

    def __init__(self, meshcat: Meshcat, schedule: TickSchedule, path: str = "robot"):
        super().__init__()
        self._meshcat, self._path = meshcat, path
        meshcat.SetObject(path, Box(0.420, 0.310, 0.184), Rgba(0.9, 0.6, 0.1, 1.0))
        self._state = self.DeclareVectorInputPort("robot_state", 3)
        self.DeclarePeriodicPublishEvent(schedule.period, schedule.offset("visualizer"), self._draw)

    def _draw(self, context) -> None:
        X = base_transform(self._state.Eval(context))
        X.set_translation(X.translation() + [0.0, 0.0, 0.092])
        self._meshcat.SetTransform(self._path, X, context.get_time())


@dataclass
class HardwareDiagram:
    """The built hardware diagram and handles to its parts."""

    diagram: Diagram
    scenario: Scenario
    knowledge: TargetKnowledge
    source: object
    """Where frames come from: ``LiveFrames`` (a robot) or ``BagFrames`` (a bag)."""
    first: FrameSnapshot
    """Tick 0's frame; the maps are centred on its robot pose."""
    sensors: RobotSensors
    command: RobotCommand
    stack: NavigationStack
    pose_logger: VectorLogSink
    """The robot's [x, y, θ] at each tick, as the navigation saw it."""
    timer: StageTimer
    transport: object | None = None
    meshcat: Meshcat | None = None
    visualizer: object | None = None

    @property
    def target_category(self) -> str:
        return self.knowledge.category


def build_hardware_diagram(scenario: Scenario, source, *, transport=None, meshcat: Meshcat | None = None,
                           knowledge_base: KnowledgeBase | None = None) -> HardwareDiagram:
    """Builds ``scenario``'s navigation on frames from ``source`` (waits for the first
    one). ``transport`` (a connected ``RosBridgeTransport`` with motion enabled) gets
    the commands; None: they are only recorded."""
    scenario.validate()
    if scenario.world.kind != "ros":
        raise ValueError(f"Scenario.world.kind: the hardware diagram needs 'ros', got {scenario.world.kind!r}")
    ros, schedule, timer = scenario.world.ros, scenario.schedule, StageTimer()
    required_images(scenario)
    kb = knowledge_base or KnowledgeBase.load(scenario.knowledge_file or None)
    knowledge = kb.target(scenario.target)
    lookup = stand_in_lookup(scenario) if scenario.perception.backend == "simulated" else None
    first = source.frame_for_tick(0, None, ros.connect_timeout)
    if first is None:
        raise ValueError("no frame to start from")
    K = source.intrinsics or intrinsics(scenario.camera)

    builder = DiagramBuilder()
    sensors = builder.AddNamedSystem("robot_sensors", RobotSensors(
        source=source, first=first, intrinsics=K, X_BC=camera_mount_transform(ros.camera),
        depth_range=ros.depth_range, schedule=schedule, timeout=ros.safety.sensor_timeout))
    command = builder.AddNamedSystem("robot_command", RobotCommand(
        safety=ros.safety, schedule=schedule, transport=transport))
    robot_state = sensors.GetOutputPort("robot_state")
    stack = AddNavigationStack(
        builder=builder, scenario=scenario, knowledge=knowledge, knowledge_base=kb, camera=sensors, intrinsics=K,
        camera_pose=sensors.GetOutputPort("camera_pose"), robot_state=robot_state,
        command=command.GetInputPort("command"), lookup=lookup,
        center_xy=(float(first.robot_pose[0]), float(first.robot_pose[1])), timer=timer)
    pose_logger = LogVectorOutput(robot_state, builder, publish_triggers={TriggerType.kPeriodic},
                                  publish_period=schedule.period)
    pose_logger.set_name("pose_logger")
    visualizer = None
    if meshcat is not None:
        from clue_drake.viz.meshcat_views import AddNavigationVisualizer

        x, y = first.robot_pose[:2]
        meshcat.SetCameraPose(camera_in_world=[x, y - 6.0, 9.0], target_in_world=[x, y, 0.0])
        marker = builder.AddNamedSystem("robot_marker", RobotMarker(meshcat, schedule))
        builder.Connect(robot_state, marker.GetInputPort("robot_state"))
        visualizer = AddNavigationVisualizer(
            builder=builder, meshcat=meshcat, schedule=schedule,
            ports=navigation_ports(stack.mapping, stack.exploration, stack.perception))
    diagram = builder.Build()
    diagram.set_name(f"clue_{scenario.method}_robot")
    return HardwareDiagram(diagram, scenario, knowledge, source, first, sensors, command, stack,
                           pose_logger, timer, transport, meshcat, visualizer)


def run_hardware(hw: HardwareDiagram, *, on_tick=None) -> dict:
    """Runs the loop until the agent stops, the budget or the recording ends, or an
    error (a late sensor included) ends it; the base is stopped on every way out,
    Ctrl-C too. Returns the outcome: why it ended, the ticks, the poses the navigation
    saw, the commands (sent, or with motion off, what would have been)."""
    scenario, schedule = hw.scenario, hw.scenario.schedule
    simulator = Simulator(hw.diagram)
    simulator.set_target_realtime_rate(scenario.world.ros.realtime_rate)
    context = simulator.get_mutable_context()
    verifier = hw.stack.exploration.navigation_verifier
    ticks = [0]

    def monitor(root_context):
        if root_context.get_time() >= schedule.end_of_tick(ticks[0]):
            if on_tick is not None:
                on_tick(ticks[0], root_context)
            ticks[0] += 1
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    reason = "error"
    try:
        simulator.Initialize()
        status = simulator.AdvanceTo(schedule.end_of_tick(scenario.max_steps + 2))
        if status.reason() != SimulatorStatus.ReturnReason.kReachedTerminationCondition:
            reason = "budget"
        elif status.system() is hw.sensors:
            reason = "recording_ended"
        else:
            reason = verifier.GetOutputPort("stop_reason").Eval(verifier.GetMyContextFromRoot(context)) or "budget"
    except KeyboardInterrupt:
        reason = "interrupted (Ctrl-C)"
        raise
    except Exception as e:
        reason = f"error: {e}"
        raise
    finally:
        if hw.transport is not None:
            hw.transport.stop(f"loop ended: {reason}")
    steps = schedule.tick_at(context.get_time())
    return {
        "stop_reason": reason,
        "steps": min(steps, scenario.max_steps),
        "trajectory": hw.pose_logger.FindLog(context).data().T.copy(),
        "commands": list(hw.command.commands),
        "navigator": verifier.GetOutputPort("navigator").Eval(verifier.GetMyContextFromRoot(context)),
        "stage_ms": hw.timer.per_tick_ms(max(steps, 1)),
        "start": np.asarray(hw.first.robot_pose, dtype=float).tolist(),
    }
