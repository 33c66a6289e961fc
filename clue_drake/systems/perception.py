"""The Perception LeafSystem: per tick, the image-text scores of the paper's target and
contextual-room prompts (§III-B, §III-C: v_target, v_room before projection) and the
localised detections (§III-E contextual objects, §III-F target candidates), from
whichever backend :class:`~clue_drake.perception.factory.PerceptionConfig` picks.

Timing. The render and the model inference are expensive, so they run in one periodic
unrestricted update whose results live in state; the output ports only read state.
The update runs at the schedule's "perception" phase, 1 ms *before* each tick k·T
(:mod:`clue_drake.systems.schedule`), plus once at initialization, and keeps the depth
image it read in state: the mapping stages update at k·T and project that image (the
robot's pose only changes at ticks, so it is the view at k·T), so at every tick the
mapping reads the scores and detections of the very image it projects, and the frame is
rendered once (with the update at k·T it would pair this image's visibility with the
previous image's scores; with the map reading the camera it would render again).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U, RgbdSensor

from clue_drake.perception.factory import PerceptionConfig, make_perception
from clue_drake.perception.localize import LocalizeParams, localize_detections
from clue_drake.perception.types import CameraIntrinsics, Frame, ImageTextScorer, ObjectDetector
from clue_drake.systems.depth_noise import DepthNoise
from clue_drake.systems.schedule import TickSchedule
from clue_drake.util.timing import StageTimer, timed_stage
from clue_drake.world.labels import LabelLookup


class Perception(LeafSystem):
    """Camera images + pose -> one score per prompt and localised detections, per tick.

    .. pydrake_system::

        name: Perception
        input_ports:
        - color_image
        - depth_image
        - label_image
        - camera_pose
        output_ports:
        - scores
        - detections
        - depth_image

    - color_image: ImageRgba8U colour image. Only the real backend reads it; leave it
      unconnected for the simulated one (the colour image is then never rendered).
    - depth_image: ImageDepth32F, metres along the optical axis (0 / NaN / inf = no return),
      pixel-aligned with color_image.
    - label_image: ImageLabel16I. Only the simulated backend reads it; leave it unconnected
      for real models (the image is then never rendered).
    - camera_pose: RigidTransform X_WB of the sensor body
      (``RgbdSensor.body_pose_in_world_output_port``); the optical frame is X_WC = X_WB X_BC.
    - scores: BasicVector, one image-text similarity per prompt, in ``prompts`` order
      (by convention the target prompt first, the contextual-room prompt second).
    - detections: list[Detection] of ``classes`` whose localisation succeeded
      (``position_W`` set, the cluster's points in ``extras["points_xy"]``); rejected ones
      (too near, too far, too little valid depth) are dropped.
    - depth_image: the ImageDepth32F these scores and detections came from, held in state:
      the map projects it, so the frame is rendered once per tick and the map, the scores
      and the detections all come from the same image.

    Prompts and classes are fixed at construction: a new target means a new diagram
    build, which the episode runner does anyway (knowledge changes with the target).
    """

    def __init__(self, *, scorer: ImageTextScorer, detector: ObjectDetector,
                 intrinsics: CameraIntrinsics, prompts: Sequence[str], classes: Sequence[str],
                 X_BC: RigidTransform | None = None, localize: LocalizeParams | None = None,
                 schedule: TickSchedule | None = None, timer: StageTimer | None = None):
        super().__init__()
        schedule = schedule or TickSchedule()
        self._timer = timer
        self._scorer, self._detector = scorer, detector
        self._intrinsics = intrinsics
        self._prompts, self._classes = list(prompts), list(classes)
        self._X_BC = (X_BC or RigidTransform()).GetAsMatrix4()
        self._localize = localize or LocalizeParams()
        self._localize.validate()

        self._rgb = self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U()))
        self._depth = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F()))
        self._label = self.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I()))
        self._pose = self.DeclareAbstractInputPort(
            "camera_pose", AbstractValue.Make(RigidTransform()))

        self._scores = self.DeclareDiscreteState(np.full(len(self._prompts), np.nan))
        self._detections = self.DeclareAbstractState(AbstractValue.Make([]))
        self._frame_depth = self.DeclareAbstractState(AbstractValue.Make(ImageDepth32F()))
        self.DeclareStateOutputPort("scores", self._scores)
        self.DeclareStateOutputPort("detections", self._detections)
        self.DeclareStateOutputPort("depth_image", self._frame_depth)

        self.DeclareInitializationUnrestrictedUpdateEvent(self._update)
        self.DeclarePeriodicUnrestrictedUpdateEvent(schedule.period, schedule.offset("perception"),
                                                    self._update)

    @property
    def prompts(self) -> list[str]:
        return list(self._prompts)

    @property
    def classes(self) -> list[str]:
        return list(self._classes)

    @timed_stage("render")
    def frame(self, context) -> Frame:
        """The current inputs as a :class:`Frame`: rgb (H, W, 3) uint8, depth (H, W)
        float32, label (H, W) int32; rgb and label are None when their port is
        unconnected (and then never rendered)."""
        K = self._intrinsics
        rgb = self._rgb.Eval(context).data[:, :, :3] if self._rgb.HasValue(context) else None
        depth = self._depth.Eval(context).data[:, :, 0]
        label = (self._label.Eval(context).data[:, :, 0].astype(np.int32)
                 if self._label.HasValue(context) else None)
        for name, image in (("color_image", rgb), ("depth_image", depth), ("label_image", label)):
            if image is not None and image.shape[:2] != (K.height, K.width):
                raise ValueError(f"Perception: input {name} is {image.shape[1]}x{image.shape[0]}, "
                                 f"the intrinsics say {K.width}x{K.height}")
        X_WC = self._pose.Eval(context).GetAsMatrix4() @ self._X_BC
        return Frame(rgb=None if rgb is None else rgb.copy(), depth=depth.copy(), X_WC=X_WC,
                     intrinsics=K, label=label,
                     time=context.get_time())

    @timed_stage("perception")
    def _update(self, context, state) -> None:
        frame = self.frame(context)
        scores = np.asarray(self._scorer.score(frame, self._prompts), dtype=float)
        detections = localize_detections(self._detector.detect(frame, self._classes), frame,
                                         self._localize)
        state.get_mutable_discrete_state(self._scores).set_value(scores)
        state.get_mutable_abstract_state(self._detections).set_value(
            [d for d in detections if d.position_W is not None])
        # The image value already evaluated by frame(): a copy, no second render.
        state.get_mutable_abstract_state(self._frame_depth).set_value(self._depth.Eval(context))


def camera_intrinsics(camera: RgbdSensor) -> CameraIntrinsics:
    """Intrinsics of ``camera``'s depth camera, checked to match its colour camera
    (pixel-aligned images are what the label lookup and localisation assume), with
    pixel centres at integer coordinates: Drake's renderers (VTK and GL) draw pixel (u, v)
    through (u + 1/2, v + 1/2), so the principal point is CameraInfo's less half a
    pixel (as :func:`clue_drake.world.scene.intrinsics` reports it)."""
    color = camera.default_color_render_camera().core()
    depth = camera.default_depth_render_camera().core()
    ci, di = color.intrinsics(), depth.intrinsics()
    c = (ci.width(), ci.height(), ci.focal_x(), ci.focal_y(), ci.center_x(), ci.center_y())
    d = (di.width(), di.height(), di.focal_x(), di.focal_y(), di.center_x(), di.center_y())
    X_BC, X_BD = color.sensor_pose_in_camera_body(), depth.sensor_pose_in_camera_body()
    if not np.allclose(c, d) or not X_BC.IsNearlyEqualTo(X_BD, 1e-9):
        raise ValueError(f"Perception: camera {camera.get_name()!r} has colour and depth "
                         f"cameras that differ (intrinsics {c} vs {d}, or pose); they must be "
                         "pixel-aligned")
    return CameraIntrinsics(d[0], d[1], d[2], d[3], d[4] - 0.5, d[5] - 0.5)


def AddPerception(*, builder: DiagramBuilder, camera: RgbdSensor, config: PerceptionConfig,
                  prompts: Sequence[str], classes: Sequence[str],
                  lookup: LabelLookup | None = None, schedule: TickSchedule | None = None,
                  timer: StageTimer | None = None, seed: int = 0,
                  camera_pose: OutputPort | None = None,
                  name: str = "perception") -> Perception:
    """Adds a :class:`Perception` named ``name`` with the backends of ``config`` and
    connects ``camera``'s colour, depth, pose and (simulated backend only) label ports.
    ``lookup`` is the scene's label lookup, needed by the simulated backend.
    ``camera_pose``: where the pose comes from instead of the camera's true pose (the
    odometry's, :class:`~clue_drake.systems.odometry.OdometryDrift`).

    The depth goes through a :class:`~clue_drake.systems.depth_noise.DepthNoise` named
    ``name + "_depth_noise"`` (``config.depth_noise`` at ``config.noise_scale``); other
    readers of depth take perception's ``depth_image`` output (that noisy image, as
    perception scored it)."""
    scorer, detector = make_perception(config, lookup, seed=seed)
    simulated = config.backend == "simulated"
    depth_noise = builder.AddNamedSystem(f"{name}_depth_noise", DepthNoise(
        config.depth_noise, noise_scale=config.noise_scale, seed=seed,
        lookup=lookup if simulated else None, timer=timer))
    builder.Connect(camera.depth_image_32F_output_port(), depth_noise.GetInputPort("depth_image"))
    perception = builder.AddNamedSystem(name, Perception(
        scorer=scorer, detector=detector, intrinsics=camera_intrinsics(camera),
        prompts=prompts, classes=classes,
        X_BC=camera.default_depth_render_camera().core().sensor_pose_in_camera_body(),
        localize=config.localize, schedule=schedule, timer=timer))
    builder.Connect(depth_noise.GetOutputPort("depth_image"), perception.GetInputPort("depth_image"))
    builder.Connect(camera_pose or camera.body_pose_in_world_output_port(),
                    perception.GetInputPort("camera_pose"))
    # Each backend gets only the image it reads, so the other is never rendered.
    if simulated:
        builder.Connect(camera.label_image_output_port(), perception.GetInputPort("label_image"))
        builder.Connect(camera.label_image_output_port(), depth_noise.GetInputPort("label_image"))
    else:
        builder.Connect(camera.color_image_output_port(), perception.GetInputPort("color_image"))
    return perception
