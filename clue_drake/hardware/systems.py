"""The world side of the hardware diagram: the LeafSystems that take the place of the
house, the renderer and the simulated base (docs/hardware.md).

- :class:`RobotSensors` holds one tick's frame (images, the camera's pose when it took
  them, the robot's newest pose) in state and offers ``RgbdSensor``'s port accessors,
  so ``AddPerception`` and the mapping systems wire to it as to the simulated camera.
- :class:`RobotCommand` sends the follower's command, limited, to the base once a tick
  (only with ``--enable-motion``); it records every command it would have sent.

Time. The frame of tick k+1 is taken at the end of tick k (the schedule's
"end_of_tick" phase), after the command of tick k went out at its "visualizer"
phase, so perception at (k+1) T − 1 ms, the map at (k+1) T and the planner and follower
after it all read the same frame, as in simulation one render feeds them all.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera, RenderCameraCore
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageLabel16I, ImageRgba8U

from clue_drake.hardware.config import CameraMount, RosSafety
from clue_drake.hardware.frames import FrameSnapshot
from clue_drake.hardware.safety import CommandLimiter
from clue_drake.perception.types import CameraIntrinsics
from clue_drake.systems.schedule import TickSchedule


def camera_mount_transform(mount: CameraMount) -> RigidTransform:
    """X_BC of the scenario's camera mount."""
    from pydrake.common.eigen_geometry import Quaternion

    x, y, z, w = mount.quaternion_xyzw
    return RigidTransform(RotationMatrix(Quaternion(w, x, y, z)), np.asarray(mount.xyz, dtype=float))


def base_transform(pose) -> RigidTransform:
    """X_WB of a planar base pose [x, y, yaw] (the odometry frame is the world)."""
    return RigidTransform(RollPitchYaw(0.0, 0.0, float(pose[2])), [float(pose[0]), float(pose[1]), 0.0])


class RobotSensors(LeafSystem):
    """One tick's frame from a robot (or a bag), as the simulated camera and base give it.

    .. pydrake_system::

        name: RobotSensors
        output_ports:
        - color_image
        - depth_image
        - label_image
        - camera_pose
        - robot_state
        - frame_stamp

    - color_image: ImageRgba8U (alpha 255); blank when no colour topic is read.
    - depth_image: ImageDepth32F, metres, Drake's convention (0 no return, +inf too far).
    - label_image: ImageLabel16I, test-only (the simulator stand-in's), blank otherwise.
    - camera_pose: RigidTransform X_WC of the optical frame when the images were taken
      (odometry at their stamp, times the mount X_BC); C is the sensor body, as
      ``RgbdSensor.body_pose_in_world`` is in simulation.
    - robot_state: [x, y, θ], the newest odometry (``DiffDriveBase``'s robot_state).
    - frame_stamp: the images' stamp (s), for logs.

    ``source.frame_for_tick(k, previous, timeout)`` gives tick k's frame
    (:class:`~clue_drake.hardware.frames.LiveFrames` or ``BagFrames``); None ends the run
    (a bag's end); a :class:`~clue_drake.hardware.frames.SensorTimeout` propagates out of
    the simulator. ``first`` is tick 0's frame, taken before the diagram is built (the
    maps are centred on its pose and sized by its intrinsics).

    The ``*_output_port()`` and ``default_*_render_camera()`` accessors are
    ``RgbdSensor``'s: :func:`~clue_drake.systems.perception.camera_intrinsics` reads the
    intrinsics back through them. Drake's renderers put pixel centres half a pixel off
    CameraInfo's principal point and that function takes the half pixel off again, so
    the CameraInfo here is the camera's (ROS K's) principal point plus half a pixel.
    """

    def __init__(self, *, source, first: FrameSnapshot, intrinsics: CameraIntrinsics,
                 X_BC: RigidTransform, depth_range, schedule: TickSchedule | None = None,
                 timeout: float = 0.5):
        super().__init__()
        schedule = schedule or TickSchedule()
        self._source, self._schedule, self._timeout = source, schedule, float(timeout)
        self._K, self._X_BC = intrinsics, X_BC
        shape = (intrinsics.height, intrinsics.width)
        if first.depth.shape != shape:
            raise ValueError(f"RobotSensors: the depth image is {first.depth.shape[1]}x{first.depth.shape[0]}, "
                             f"the camera info says {intrinsics.width}x{intrinsics.height}")
        info = CameraInfo(intrinsics.width, intrinsics.height, intrinsics.fx, intrinsics.fy,
                          intrinsics.cx + 0.5, intrinsics.cy + 0.5)
        lo, hi = float(depth_range[0]), float(depth_range[1])
        core = RenderCameraCore("robot", info, ClippingRange(max(lo, 1e-3), hi * 2), RigidTransform())
        self._color_camera = ColorRenderCamera(core)
        self._depth_camera = DepthRenderCamera(core, DepthRange(max(lo, 1e-3), hi))

        self._frame = self.DeclareAbstractState(AbstractValue.Make(first))
        deps = {self.abstract_state_ticket(self._frame)}
        self._color = self.DeclareAbstractOutputPort(
            "color_image", lambda: AbstractValue.Make(ImageRgba8U()), self._calc_color, prerequisites_of_calc=deps)
        self._depth = self.DeclareAbstractOutputPort(
            "depth_image", lambda: AbstractValue.Make(ImageDepth32F()), self._calc_depth, prerequisites_of_calc=deps)
        self._label = self.DeclareAbstractOutputPort(
            "label_image", lambda: AbstractValue.Make(ImageLabel16I()), self._calc_label, prerequisites_of_calc=deps)
        self._camera_pose = self.DeclareAbstractOutputPort(
            "camera_pose", lambda: AbstractValue.Make(RigidTransform()), self._calc_camera_pose,
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("robot_state", 3, self._calc_robot_state, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("frame_stamp", 1, self._calc_stamp, prerequisites_of_calc=deps)
        self.DeclarePeriodicUnrestrictedUpdateEvent(schedule.period, schedule.offset("end_of_tick"),
                                                    self._next_frame)

    def _snapshot(self, context) -> FrameSnapshot:
        return context.get_abstract_state(self._frame).get_value()

    def _next_frame(self, context, state):
        tick = self._schedule.tick_at(context.get_time()) + 1
        frame = self._source.frame_for_tick(tick, self._snapshot(context), self._timeout)
        if frame is None:
            return EventStatus.ReachedTermination(self, f"no frame for tick {tick}: the recording ended")
        if frame.depth.shape != (self._K.height, self._K.width):
            return EventStatus.Failed(self, f"tick {tick}: the depth image is {frame.depth.shape[1]}x"
                                            f"{frame.depth.shape[0]}, the camera info said "
                                            f"{self._K.width}x{self._K.height}")
        state.get_mutable_abstract_state(self._frame).set_value(frame)
        return EventStatus.Succeeded()

    def _image(self, output, image, data) -> None:
        if data is not None:
            image.mutable_data[:, :, :data.shape[2]] = data
        output.set_value(image)

    def _calc_color(self, context, output) -> None:
        frame, K = self._snapshot(context), self._K
        image = ImageRgba8U(K.width, K.height)
        image.mutable_data[:, :, 3] = 255
        self._image(output, image, None if frame.color is None else frame.color)

    def _calc_depth(self, context, output) -> None:
        image = ImageDepth32F(self._K.width, self._K.height)
        self._image(output, image, self._snapshot(context).depth[:, :, None])

    def _calc_label(self, context, output) -> None:
        frame = self._snapshot(context)
        image = ImageLabel16I(self._K.width, self._K.height)
        self._image(output, image, None if frame.label is None else frame.label.astype(np.int16)[:, :, None])

    def _calc_camera_pose(self, context, output) -> None:
        output.set_value(base_transform(self._snapshot(context).camera_base_pose) @ self._X_BC)

    def _calc_robot_state(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._snapshot(context).robot_pose)

    def _calc_stamp(self, context, output: BasicVector) -> None:
        output.SetFromVector([self._snapshot(context).stamp])

    # RgbdSensor's accessors, for AddPerception.
    def color_image_output_port(self):
        return self._color

    def depth_image_32F_output_port(self):
        return self._depth

    def label_image_output_port(self):
        return self._label

    def body_pose_in_world_output_port(self):
        return self._camera_pose

    def default_color_render_camera(self) -> ColorRenderCamera:
        return self._color_camera

    def default_depth_render_camera(self) -> DepthRenderCamera:
        return self._depth_camera


class RobotCommand(LeafSystem):
    """The follower's command to the base, once a tick, within the speed and
    acceleration limits.

    .. pydrake_system::

        name: RobotCommand
        input_ports:
        - command

    - command: [v (m/s), ω (rad/s)], the path follower's.

    At the schedule's "visualizer" phase (the tick's command is final) the command is
    limited (:class:`~clue_drake.hardware.safety.CommandLimiter`), appended to
    ``commands`` as (tick, v, ω) and, when ``transport`` is given (``--enable-motion``),
    sent with ``transport.send(v, ω)``. Without a transport nothing leaves the process:
    what would have been sent is still recorded (replay, a dry run). Like Drake's
    visualizers it keeps what it sent as members: one context at a time.
    """

    def __init__(self, *, safety: RosSafety, schedule: TickSchedule | None = None, transport=None):
        super().__init__()
        schedule = schedule or TickSchedule()
        self._schedule, self._transport = schedule, transport
        self._limiter = CommandLimiter(safety, schedule.period)
        self.commands: list[tuple[int, float, float]] = []
        self._command = self.DeclareVectorInputPort("command", 2)
        self.DeclarePeriodicPublishEvent(schedule.period, schedule.offset("visualizer"), self._send)

    def _send(self, context) -> None:
        if self._transport is not None and self._transport.stopped:
            self._limiter.reset()  # the watchdog stopped the base: ramp up from rest again
        v, omega = self._limiter(self._command.Eval(context))
        self.commands.append((self._schedule.tick_at(context.get_time()), float(v), float(omega)))
        if self._transport is not None:
            self._transport.send(v, omega)
