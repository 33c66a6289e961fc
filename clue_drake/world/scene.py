"""The Drake scene: a house in a SceneGraph, the Jackal, and its RGB-D camera.

This is the simulator side of the paper's observation: an egocentric camera (§III-A)
giving 640x480 RGB-D with depth 0.5–5.0 m from 0.88 m above the floor (§V-D). It
mirrors Habitat ObjectNav's sensor (HFOV 79°, docs/architecture.md, "Evaluation") with
one of Drake's renderers, and gives every visual geometry a ``RenderLabel`` so the label image tells
which object instance, floor, wall or ceiling of which room a pixel shows.

Render engines (``RgbdCameraParams.render_engine``): ``"gl"``, Drake's RenderEngineGl,
is the default, about 3.5x faster than RenderEngineVtk for depth + labels; it needs an
X display (``scripts/run.sh`` and ``scripts/test.sh`` start Xvfb when there is none).
Where GL cannot start, ``"gl"`` falls back to ``"vtk"`` with a one-line notice. Both get
the same lights, so their images agree (tests/test_render_engines.py): labels but for a
few silhouette-edge pixels, depth to ~2e-7 m (median), colour to within 1/255 on
average. VTK's default EGL back-end and GL cannot share a process (an X ``BadAccess``
error kills it, or VTK silently returns stale images), so wherever GL can start VTK is
made on its GLX back-end, which can; whether GL can start is found once per process
(:func:`gl_unavailable`). A VTK engine made outside :func:`make_render_engine` with
default parameters is on EGL: keep it out of any process that renders with GL.

What Drake's depth image (``ImageDepth32F``, metres along the optical axis) holds:
``0`` where the nearest surface is closer than ``depth_range[0]``, ``+inf`` where it is
beyond ``depth_range[1]`` or there is no geometry at all; never NaN.
Label images show ``RenderLabel.kEmpty`` (32766) where no geometry is drawn (outside
the house, past the far clipping plane).

Pieces:

- :class:`RgbdCameraParams`, :func:`camera_config`, :func:`intrinsics`,
  :func:`camera_mount_pose`, :func:`resolve_render_engine`, :func:`make_render_engine`,
  :func:`add_renderer`;
- :func:`add_house` registers floors, walls, ceilings and furniture as anchored
  geometry and returns the :class:`LabelLookup` of everything it labelled;
- :func:`AddJackalWithCamera` adds the Jackal (kinematic: its planar pose comes in on a
  port, e.g. from ``DiffDriveBase``'s "robot_state") and an ``RgbdSensor`` on its mast;
- :class:`HouseRenderer` is a standalone house + movable camera for benchmarks and
  perception/mapping tests.
"""

import functools
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    Cylinder,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    LightParameter,
    MakePhongIllustrationProperties,
    MakeRenderEngineGl,
    MakeRenderEngineVtk,
    PerceptionProperties,
    ProximityProperties,
    RenderEngineGlParams,
    RenderEngineVtkParams,
    RenderLabel,
    Rgba,
    Role,
    SceneGraph,
    Sphere,
    kHasRenderEngineGl,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import PlanarJoint
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import MatrixGain
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.systems.sensors import CameraConfig, RgbdSensor

from clue_drake.perception.types import CameraIntrinsics, Frame
from clue_drake.world.furniture import BOX, CYLINDER, SPHERE, Part, primitive_parts
from clue_drake.world.house import House
from clue_drake.world.labels import LabelInfo, LabelLookup

JACKAL_SDF = Path(__file__).resolve().parent.parent / "models" / "jackal.sdf"

# The robot's own geometry always carries this label, so a LabelLookup from
# add_house covers it whether or not a robot is in the scene.
ROBOT_LABEL = 1
_FIRST_HOUSE_LABEL = 2
_MAX_LABEL = 32000  # well below Drake's reserved values (kMaxUnreserved = 32763)

FLOOR_THICKNESS = 0.02  # m; floors' top faces are at z = 0
CEILING_THICKNESS = 0.02
# The optical frame (x right, y down, z forward) in a body frame (x forward, z up).
R_BODY_OPTICAL = RotationMatrix(np.array([[0.0, 0.0, 1.0],
                                          [-1.0, 0.0, 0.0],
                                          [0.0, -1.0, 0.0]]))


@dataclass
class RgbdCameraParams:
    """The RGB-D camera, matching Habitat ObjectNav's sensor (docs/architecture.md, "Evaluation")."""

    width: int = 640
    height: int = 480
    hfov_deg: float = 79.0  # horizontal field of view θ_FoV of eq. 1, degrees
    # [min, max] in m; nearer reads 0, farther +inf. Lists, not tuples, so that
    # pydrake.common.yaml can load them.
    depth_range: list[float] = field(default_factory=lambda: [0.5, 5.0])
    clipping: list[float] = field(default_factory=lambda: [0.1, 10.0])  # m; RGB/label near, far
    mount_height: float = 0.88  # m, optical centre above the floor
    renderer_name: str = "rgbd"
    render_engine: str = "gl"
    """"gl" (RenderEngineGl; "vtk" where it cannot start, see the module docstring) or
    "vtk" (RenderEngineVtk)."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field (also for values loaded from YAML, which
        pydrake.common.yaml sets after construction)."""
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"RgbdCameraParams: image size must be positive, got "
                             f"{self.width}x{self.height}")
        if self.render_engine not in RENDER_ENGINES:
            raise ValueError(f"RgbdCameraParams.render_engine must be one of {RENDER_ENGINES}, "
                             f"got {self.render_engine!r}")
        if not 0 < self.hfov_deg < 180:
            raise ValueError(f"RgbdCameraParams.hfov_deg must be in (0, 180), got {self.hfov_deg}")
        for name in ("depth_range", "clipping"):
            if len(getattr(self, name)) != 2:
                raise ValueError(f"RgbdCameraParams.{name} must be [min, max], got {getattr(self, name)}")
        lo, hi = self.depth_range
        if not 0 < lo < hi:
            raise ValueError(f"RgbdCameraParams.depth_range must be 0 < min < max, got {self.depth_range}")
        near, far = self.clipping
        if not (0 < near <= lo and hi <= far):
            raise ValueError(f"RgbdCameraParams.clipping {self.clipping} must contain "
                             f"depth_range {self.depth_range}")


def camera_config(params: RgbdCameraParams, *, name: str = "rgbd") -> CameraConfig:
    """Drake's ``CameraConfig`` for ``params`` (RGB, depth and label, the renderer of
    :func:`resolve_render_engine`, no LCM bus), e.g. for ``ApplyCameraConfig`` or, as
    here, ``MakeCameras()``. Its poses are identity: the sensor is placed by whoever
    adds it."""
    params.validate()
    return CameraConfig(
        name=name,
        width=params.width,
        height=params.height,
        focal=CameraConfig.FovDegrees(x=params.hfov_deg),
        # Drake's renderers, VTK and GL alike, draw pixel (u, v) along the ray through
        # (u + 1/2, v + 1/2) relative to the principal point they are given (measured in
        # tests/test_render_engines.py), so (W/2, H/2) gives a frustum symmetric about the
        # image centre: (W/2 - 1/2, H/2 - 1/2) in pixel-centre coordinates, which is what
        # intrinsics() reports.
        center_x=params.width / 2,
        center_y=params.height / 2,
        clipping_near=params.clipping[0],
        clipping_far=params.clipping[1],
        z_near=params.depth_range[0],
        z_far=params.depth_range[1],
        renderer_name=params.renderer_name,
        renderer_class=render_engine_params(resolve_render_engine(params.render_engine)),
        rgb=True,
        depth=True,
        label=True,
        # For ApplyCameraConfig pass lcm_buses built from {"default": None} (docs/
        # architecture.md, "Environment"); otherwise it opens a real LCM (UDP multicast) socket for this bus.
        lcm_bus="default",
    )


def intrinsics(params: RgbdCameraParams) -> CameraIntrinsics:
    """Pinhole intrinsics of the images Drake renders for ``params``, with pixel centres
    at integer coordinates (OpenCV's and :class:`CameraIntrinsics`' convention): the
    sensor's ``CameraInfo`` less the half pixel both renderers add (see camera_config)."""
    color, _ = camera_config(params).MakeCameras()
    info = color.core().intrinsics()
    return CameraIntrinsics(info.width(), info.height(), info.focal_x(), info.focal_y(),
                            info.center_x() - 0.5, info.center_y() - 0.5)


def camera_mount_pose(params: RgbdCameraParams) -> RigidTransform:
    """X_BC: the optical frame C in a robot base frame B on the floor (x forward,
    z up); the camera is straight above the base origin and looks level along +x."""
    return RigidTransform(R_BODY_OPTICAL, [0.0, 0.0, params.mount_height])


# The default headlight (VTK's and GL's) leaves floors and ceilings (seen edge-on) black:
# add light from above and a weak bounce from below as a room's lamps and walls would give.
LIGHTS = (
    LightParameter(type="directional", frame="camera", direction=[0.0, 0.0, 1.0], intensity=0.7),
    LightParameter(type="directional", frame="world", direction=[0.3, 0.2, -1.0], intensity=0.6),
    LightParameter(type="directional", frame="world", direction=[-0.2, -0.3, 1.0], intensity=0.3),
)


RENDER_ENGINES = ("gl", "vtk")


@functools.cache
def gl_unavailable() -> str:
    """Why RenderEngineGl cannot start in this process, or "" when it can. Found once,
    by making one, and kept: every engine made here then agrees with the answer."""
    if not kHasRenderEngineGl:
        return "this Drake build has no RenderEngineGl"
    if not os.environ.get("DISPLAY"):
        return "no X display: DISPLAY is unset"
    try:
        MakeRenderEngineGl(RenderEngineGlParams())
    except RuntimeError as e:
        return str(e).splitlines()[0]
    return ""


@functools.cache
def _fallback_notice(why: str) -> None:
    print(f"clue-drake: RenderEngineGl cannot start ({why}); rendering with RenderEngineVtk",
          file=sys.stderr)


def resolve_render_engine(requested: str) -> str:
    """The engine that renders for ``requested`` ("gl" or "vtk"): "gl" becomes "vtk"
    where GL cannot start, with a one-line notice on stderr (once per process)."""
    if requested not in RENDER_ENGINES:
        raise ValueError(f"render engine must be one of {RENDER_ENGINES}, got {requested!r}")
    if requested == "gl" and gl_unavailable():
        _fallback_notice(gl_unavailable())
        return "vtk"
    return requested


def render_engine_params(engine: str) -> RenderEngineGlParams | RenderEngineVtkParams:
    """The settings of ``engine`` ("gl" or "vtk", as resolved) for every camera here:
    the same lights for both; VTK on GLX wherever GL runs, so the two can share the
    process (VTK's default EGL cannot, see the module docstring)."""
    if engine == "gl":
        return RenderEngineGlParams(lights=list(LIGHTS))
    return RenderEngineVtkParams(lights=list(LIGHTS), backend="" if gl_unavailable() else "GLX")


def make_render_engine(engine: str):
    """A new render engine for ``engine`` ("gl" or "vtk", as resolved)."""
    make = MakeRenderEngineGl if engine == "gl" else MakeRenderEngineVtk
    return make(render_engine_params(engine))


def add_renderer(scene_graph: SceneGraph, params: RgbdCameraParams) -> str:
    """Adds the render engine of ``params`` named ``params.renderer_name`` once; returns
    which engine renders under that name ("gl" or "vtk")."""
    if not scene_graph.HasRenderer(params.renderer_name):
        scene_graph.AddRenderer(params.renderer_name,
                                make_render_engine(resolve_render_engine(params.render_engine)))
    return "gl" if "render_gl" in scene_graph.GetRendererTypeName(params.renderer_name) else "vtk"


def _rgba(c) -> Rgba:
    return Rgba(*(float(v) for v in c))


def _register(scene_graph, source_id, name, X_WG, shape, rgba, label, *, illustrate=True,
              collide=False):
    instance = GeometryInstance(X_WG, shape, name)
    if illustrate:
        instance.set_illustration_properties(MakePhongIllustrationProperties(rgba))
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", _rgba(rgba))
    perception.AddProperty("label", "id", RenderLabel(label))
    instance.set_perception_properties(perception)
    if collide:
        instance.set_proximity_properties(ProximityProperties())
    scene_graph.RegisterAnchoredGeometry(source_id, instance)


def _shape(part: Part):
    if part.kind == BOX:
        return Box(*part.size)
    if part.kind == CYLINDER:
        return Cylinder(*part.size)
    if part.kind == SPHERE:
        return Sphere(*part.size)
    raise ValueError(f"unknown primitive kind {part.kind!r}")


def rectilinear_boxes(polygon, where: str) -> list[tuple[float, float, float, float]]:
    """Splits an axis-aligned (rectilinear) polygon into rectangles (x0, y0, x1, y1):
    one per maximal run of inside cells in each horizontal strip between vertex ys.
    ``where`` names the polygon in the error raised for a slanted edge."""
    p = np.asarray(polygon, dtype=float)
    for a, b in zip(p, np.roll(p, -1, axis=0)):
        if abs(a[0] - b[0]) > 1e-9 and abs(a[1] - b[1]) > 1e-9:
            raise ValueError(f"{where}: edge {a.tolist()} -> {b.tolist()} is not axis-aligned; "
                             "only rectilinear room polygons are supported")
    from matplotlib.path import Path as MplPath

    path = MplPath(p)
    xs, ys = np.unique(p[:, 0]), np.unique(p[:, 1])
    boxes = []
    for y0, y1 in zip(ys[:-1], ys[1:]):
        inside = [path.contains_point(((x0 + x1) / 2, (y0 + y1) / 2))
                  for x0, x1 in zip(xs[:-1], xs[1:])]
        k = 0
        while k < len(inside):
            if not inside[k]:
                k += 1
                continue
            start = k
            while k < len(inside) and inside[k]:
                k += 1
            boxes.append((float(xs[start]), float(y0), float(xs[k]), float(y1)))
    return boxes


def _wall_pieces(length, height, openings):
    """(s0, s1, z0, z1) solid pieces of a wall of ``length`` x ``height`` with door
    ``openings`` (s0, s1, door_height) cut from the floor up."""
    pieces, s = [], 0.0
    for a, b, h_door in sorted(openings):
        if a > s + 1e-9:
            pieces.append((s, a, 0.0, height))
        if h_door < height - 1e-9:
            pieces.append((max(a, s), b, h_door, height))  # lintel over the door
        s = max(s, b)
    if s < length - 1e-9:
        pieces.append((s, length, 0.0, height))
    return pieces


@dataclass(frozen=True)
class WallSlab:
    """One half-thickness box of a wall, facing one room: ``center`` (x, y, z) in the
    world, ``size`` (along the wall, across it, height), ``room_id`` "" outside."""

    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    room_id: str


def wall_slabs(house: House, wall) -> list[WallSlab]:
    """The boxes that draw ``wall``: its solid pieces around door openings, each split
    into a left and a right half-thickness slab, and each slab cut where the room on
    its side changes (at room corners on the wall line), so every slab faces one room.
    """
    start = np.asarray(wall.start, dtype=float)
    u = (np.asarray(wall.end, dtype=float) - start) / wall.length
    normal = np.array([-u[1], u[0]])  # towards the wall's left side
    openings = [(d.offset - d.width / 2, d.offset + d.width / 2, d.height)
                for d in house.doors if d.wall == wall.id]
    # Room corners on (or within a thickness of) the wall's line are where rooms change.
    corners = np.array([v for r in house.rooms for v in r.polygon], dtype=float) - start
    along, across = corners @ u, corners @ normal
    cuts = sorted(set(along[np.abs(across) <= wall.thickness + 1e-6].round(9)))
    slabs = []
    for k, (s0, s1, z0, z1) in enumerate(_wall_pieces(wall.length, wall.height, openings)):
        edges = [s0, *(c for c in cuts if s0 + 1e-6 < c < s1 - 1e-6), s1]
        for side, side_name in ((1.0, "left"), (-1.0, "right")):
            runs = []  # [a, b, room_id]: consecutive stretches facing the same room
            for a, b in zip(edges[:-1], edges[1:]):
                # The room a point just off this face lies in names the slab's label.
                room = house.room_at(start + u * (a + b) / 2
                                     + normal * side * (wall.thickness / 2 + 0.05))
                room_id = room.id if room else ""
                if runs and runs[-1][2] == room_id:
                    runs[-1][1] = b
                else:
                    runs.append([a, b, room_id])
            for j, (a, b, room_id) in enumerate(runs):
                c = start + u * (a + b) / 2 + normal * side * wall.thickness / 4
                slabs.append(WallSlab(f"wall/{wall.id}/{k}/{side_name}/{j}",
                                      (float(c[0]), float(c[1]), (z0 + z1) / 2),
                                      (b - a, wall.thickness / 2, z1 - z0), room_id))
    return slabs


class _Labels:
    """Hands out label values and remembers what each one means."""

    def __init__(self):
        self.infos = [LabelInfo(ROBOT_LABEL, "robot", "robot", "", "")]
        self._by_key = {}

    def get(self, key, make_info) -> int:
        if key not in self._by_key:
            value = _FIRST_HOUSE_LABEL + len(self.infos) - 1
            if value >= _MAX_LABEL:
                raise ValueError(f"house needs more than {_MAX_LABEL} labels")
            self.infos.append(make_info(value))
            self._by_key[key] = value
        return self._by_key[key]


def add_house(scene_graph: SceneGraph, house: House, *, source_name: str = "house") -> LabelLookup:
    """Registers ``house`` as anchored geometry in ``scene_graph`` (before any context
    is made) and returns the lookup of every label it drew, plus the robot's.

    - floors: one label per room (kind "floor"), top face at z = 0;
    - walls: each wall is two half-thickness slabs, one per side, each labelled with
      the room on its side (kind "wall"; room_id "" for the outside), split around
      door openings with a lintel above each door (a door's jambs show the slab of
      the side they belong to);
    - ceilings: one per room at the tallest wall height (kind "ceiling"), perception
      only so Meshcat still looks in from above; they stop the camera seeing over the
      walls into other rooms, as in a real house;
    - objects: :func:`primitive_parts` of each, one label per instance (kind "object").

    Walls and objects get a proximity role (for distance queries); nothing collides.
    """
    source_id = scene_graph.RegisterSource(source_name)
    labels = _Labels()
    rooms = {r.id: r for r in house.rooms}

    def room_label(kind, room_id):
        r = rooms.get(room_id)
        return labels.get((kind, room_id), lambda v: LabelInfo(
            v, kind, kind, room_id, r.type if r else ""))

    ceiling_z = max((w.height for w in house.walls), default=2.5)
    for room in house.rooms:
        rgba_floor = (0.72, 0.66, 0.56, 1.0)
        boxes = rectilinear_boxes(room.polygon, f"house room {room.id!r} polygon")
        for k, (x0, y0, x1, y1) in enumerate(boxes):
            size = (x1 - x0, y1 - y0)
            centre = ((x0 + x1) / 2, (y0 + y1) / 2)
            _register(scene_graph, source_id, f"floor/{room.id}/{k}",
                      RigidTransform([*centre, -FLOOR_THICKNESS / 2]),
                      Box(*size, FLOOR_THICKNESS), rgba_floor, room_label("floor", room.id))
            _register(scene_graph, source_id, f"ceiling/{room.id}/{k}",
                      RigidTransform([*centre, ceiling_z + CEILING_THICKNESS / 2]),
                      Box(*size, CEILING_THICKNESS), (0.95, 0.95, 0.95, 1.0),
                      room_label("ceiling", room.id), illustrate=False)

    for wall in house.walls:
        R = RotationMatrix.MakeZRotation(math.atan2(wall.end[1] - wall.start[1],
                                                    wall.end[0] - wall.start[0]))
        for slab in wall_slabs(house, wall):
            _register(scene_graph, source_id, slab.name, RigidTransform(R, slab.center),
                      Box(*slab.size), (0.88, 0.86, 0.80, 1.0),
                      room_label("wall", slab.room_id), collide=True)

    for obj in house.objects:
        room_type = house.room(obj.room).type
        label = labels.get(("object", obj.id), lambda v, o=obj: LabelInfo(
            v, "object", o.category, o.room, room_type, o.id))
        X_WO = RigidTransform(RotationMatrix.MakeZRotation(obj.yaw), obj.position)
        for k, part in enumerate(primitive_parts(obj)):
            _register(scene_graph, source_id, f"object/{obj.id}/{k}",
                      X_WO @ RigidTransform(part.center), _shape(part), part.rgba, label,
                      collide=True)
    return LabelLookup(labels.infos)


@dataclass
class JackalHandles:
    """What :func:`AddJackalWithCamera` added. ``pose_input`` takes the planar pose
    [x, y, θ] (connect ``DiffDriveBase``'s "robot_state"); ``X_WC`` is the camera optical
    frame's pose in the world (a RigidTransform), the images are Drake's."""

    plant: MultibodyPlant  # kinematic model only: never simulated
    sensor: RgbdSensor
    pose_input: InputPort
    color_image: OutputPort
    depth_image: OutputPort
    label_image: OutputPort
    X_WC: OutputPort
    intrinsics: CameraIntrinsics
    render_engine: str  # "gl" or "vtk": the engine that renders its images


def AddJackalWithCamera(*, builder: DiagramBuilder, scene_graph: SceneGraph,
                        params: RgbdCameraParams | None = None,
                        name: str = "jackal") -> JackalHandles:
    """Adds the Jackal model (``models/jackal.sdf``) and its RGB-D camera to ``builder``.

    The Jackal lives in its own MultibodyPlant, used as a kinematic model: it is not
    added to the diagram (nothing is integrated). Its base rides a PlanarJoint whose
    [x, y, θ] come in on ``pose_input`` and reach ``scene_graph`` through
    ``MultibodyPositionToGeometryPose``; the wheels stay at angle 0. Every robot visual
    is labelled ``ROBOT_LABEL`` (kind "robot"). The ``RgbdSensor`` is attached at the
    model's ``camera_optical_frame``, which must agree with ``params.mount_height``.
    """
    params = params or RgbdCameraParams()
    render_engine = add_renderer(scene_graph, params)
    plant = MultibodyPlant(time_step=0.0)
    plant.set_name(f"{name}_kinematics")
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    model = Parser(plant).AddModels(str(JACKAL_SDF))[0]
    base = plant.GetBodyByName("base_link", model)
    planar = plant.AddJoint(PlanarJoint(f"{name}_planar", plant.world_frame(), base.body_frame()))
    plant.Finalize()

    X_BC = plant.GetFrameByName("camera_optical_frame", model).GetFixedPoseInBodyFrame()
    if not X_BC.IsNearlyEqualTo(camera_mount_pose(params), 1e-9):
        raise ValueError(f"{JACKAL_SDF}: camera_optical_frame is at {X_BC.translation()} in "
                         f"base_link, but RgbdCameraParams.mount_height={params.mount_height}")

    inspector = scene_graph.model_inspector()
    for body_index in plant.GetBodyIndices(model):
        for gid in plant.GetVisualGeometriesForBody(plant.get_body(body_index)):
            props = PerceptionProperties()
            props.AddProperty("phong", "diffuse", inspector.GetIllustrationProperties(gid)
                              .GetProperty("phong", "diffuse"))
            props.AddProperty("label", "id", RenderLabel(ROBOT_LABEL))
            # Perception roles cannot be replaced in place: drop the plant's, add ours.
            scene_graph.RemoveRole(plant.get_source_id(), gid, Role.kPerception)
            scene_graph.AssignRole(plant.get_source_id(), gid, props)

    # [x, y, θ] -> the plant's full position vector (wheel angles 0).
    D = np.zeros((plant.num_positions(), 3))
    D[planar.position_start():planar.position_start() + 3, :] = np.eye(3)
    to_q = builder.AddNamedSystem(f"{name}_planar_to_positions", MatrixGain(D))
    to_pose = builder.AddNamedSystem(f"{name}_geometry_pose", MultibodyPositionToGeometryPose(plant))
    builder.Connect(to_q.get_output_port(), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))

    color, depth = camera_config(params, name=f"{name}_camera").MakeCameras()
    sensor = builder.AddNamedSystem(f"{name}_camera", RgbdSensor(
        plant.GetBodyFrameIdOrThrow(base.index()), X_BC, color, depth))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return JackalHandles(plant, sensor, to_q.get_input_port(), sensor.color_image_output_port(),
                         sensor.depth_image_32F_output_port(), sensor.label_image_output_port(),
                         sensor.body_pose_in_world_output_port(), intrinsics(params),
                         render_engine)


CHANNELS = ("rgb", "depth", "label")


class HouseRenderer:
    """A house and a camera on a movable rig: render a view from any planar pose.

    ``render(x, y, yaw)`` puts the rig's base frame (on the floor, x forward) at that
    pose and returns a :class:`Frame` from the camera ``params.mount_height`` above it:
    ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres (0 nearer than the depth
    range, +inf beyond it or where nothing is drawn), ``label`` (H, W) int32; channels
    not asked for are None. ``lookup`` reads the label image; ``intrinsics`` matches
    the images; ``render_engine`` says which engine draws them ("gl" or "vtk").
    """

    def __init__(self, house: House, params: RgbdCameraParams | None = None):
        self.params = params or RgbdCameraParams()
        builder = DiagramBuilder()
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
        self.render_engine = add_renderer(scene_graph, self.params)
        self.lookup = add_house(scene_graph, house)
        source = scene_graph.RegisterSource("camera_rig")
        self._rig_frame = scene_graph.RegisterFrame(source, GeometryFrame("camera_rig"))
        self._X_BC = camera_mount_pose(self.params)
        color, depth = camera_config(self.params).MakeCameras()
        self._sensor = builder.AddNamedSystem(
            "camera", RgbdSensor(self._rig_frame, self._X_BC, color, depth))
        builder.Connect(scene_graph.get_query_output_port(), self._sensor.query_object_input_port())
        builder.ExportInput(scene_graph.get_source_pose_port(source), "rig_pose")
        self._diagram = builder.Build()
        self._diagram.set_name("house_renderer")
        self._rig_pose_input = self._diagram.GetInputPort("rig_pose")
        self._context = self._diagram.CreateDefaultContext()
        self._sensor_context = self._sensor.GetMyContextFromRoot(self._context)
        self.intrinsics = intrinsics(self.params)

    def render(self, x: float, y: float, yaw: float, *, channels=CHANNELS) -> Frame:
        unknown = set(channels) - set(CHANNELS)
        if unknown:
            raise ValueError(f"HouseRenderer.render: unknown channel(s) {sorted(unknown)}; "
                             f"choose from {CHANNELS}")
        X_WB = RigidTransform(RotationMatrix.MakeZRotation(yaw), [x, y, 0.0])
        poses = FramePoseVector()
        poses.set_value(self._rig_frame, X_WB)
        self._rig_pose_input.FixValue(self._context, poses)
        ctx = self._sensor_context
        rgb = depth = label = None
        if "rgb" in channels:
            rgb = self._sensor.color_image_output_port().Eval(ctx).data[:, :, :3].copy()
        if "depth" in channels:
            depth = self._sensor.depth_image_32F_output_port().Eval(ctx).data[:, :, 0].copy()
        if "label" in channels:
            label = self._sensor.label_image_output_port().Eval(ctx).data[:, :, 0].astype(np.int32)
        return Frame(rgb=rgb, depth=depth, X_WC=(X_WB @ self._X_BC).GetAsMatrix4(),
                     intrinsics=self.intrinsics, label=label)
