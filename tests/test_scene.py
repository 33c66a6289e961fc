"""The Jackal model, furniture primitives, house geometry and labels, and the Jackal +
camera + diff-drive base wired in one diagram."""

import math

import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder, RenderLabel, SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from clue_drake.systems.diff_drive import AddDiffDriveBase
from clue_drake.world.categories import CATEGORIES
from clue_drake.world.furniture import BOX, CYLINDER, SPHERE, primitive_parts
from clue_drake.world.house import Door, House, HouseObject, Room, Wall
from clue_drake.world.scene import (
    JACKAL_SDF,
    ROBOT_LABEL,
    AddJackalWithCamera,
    RgbdCameraParams,
    add_house,
    rectilinear_boxes,
    wall_slabs,
)


def _rect(room_id, room_type, x0, y0, x1, y1):
    return Room(room_id, room_type, [[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def small_house(objects=()) -> House:
    """Living room [0, 4] x [0, 4] and office [4, 8] x [0, 4]; one north wall spans
    both rooms; a door in the shared wall at y = 1.0 .. 2.0."""
    return House(
        rooms=[_rect("a", "living room", 0, 0, 4, 4), _rect("b", "office", 4, 0, 8, 4)],
        walls=[
            Wall("s", [0, 0], [8, 0]), Wall("e", [8, 0], [8, 4]), Wall("n", [8, 4], [0, 4]),
            Wall("w", [0, 4], [0, 0]), Wall("mid", [4, 0], [4, 4], height=2.5),
        ],
        doors=[Door("d", "mid", offset=1.5, width=1.0, height=2.1)],
        objects=list(objects),
    )


# --- the Jackal model ---------------------------------------------------------------

def test_jackal_model_masses_and_dimensions():
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    Parser(plant).AddModels(str(JACKAL_SDF))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    assert plant.CalcTotalMass(context) == pytest.approx(16.5 + 4 * 0.477, abs=1e-12)
    assert plant.GetBodyByName("base_link").default_mass() == 16.5
    inspector = scene_graph.model_inspector()

    base = plant.GetBodyByName("base_link")
    (chassis,) = plant.GetCollisionGeometriesForBody(base)
    shape = inspector.GetShape(chassis)
    assert isinstance(shape, Box)
    np.testing.assert_allclose(shape.size(), [0.420, 0.310, 0.184])
    # The chassis floats 0.0635 m above the floor, as in jackal_description.
    assert inspector.GetPoseInFrame(chassis).translation()[2] - 0.092 == pytest.approx(0.0635)

    centres = {}
    for side in ("front_left", "front_right", "rear_left", "rear_right"):
        wheel = plant.GetBodyByName(f"{side}_wheel_link")
        assert wheel.default_mass() == 0.477
        (visual,) = plant.GetVisualGeometriesForBody(wheel)
        cyl = inspector.GetShape(visual)
        assert isinstance(cyl, Cylinder)
        assert (cyl.radius(), cyl.length()) == (0.098, 0.040)
        centres[side] = plant.EvalBodyPoseInWorld(context, wheel).translation()
    assert centres["front_left"][0] - centres["rear_left"][0] == pytest.approx(0.262)  # wheelbase
    assert centres["front_left"][1] - centres["front_right"][1] == pytest.approx(0.3756)  # track
    assert centres["rear_right"][2] == pytest.approx(0.098)  # axle at wheel radius

    camera = plant.GetFrameByName("camera_link").CalcPoseInWorld(context)
    np.testing.assert_allclose(camera.translation(), [0.0, 0.0, 0.88])


# --- furniture ------------------------------------------------------------------------

def _extent(part):
    """(min, max) corners of a part's axis-aligned bounds in the object frame."""
    c = np.asarray(part.center)
    if part.kind == BOX:
        half = np.asarray(part.size) / 2
    elif part.kind == CYLINDER:
        half = np.array([part.size[0], part.size[0], part.size[1] / 2])
    else:
        half = np.full(3, part.size[0])
    return c - half, c + half


@pytest.mark.parametrize("category", [*CATEGORIES, "unheard-of thing"])
def test_parts_fill_the_bounding_box(category):
    w, d, h = 1.2, 0.8, 0.9
    parts = primitive_parts(HouseObject("o", category, "a", [0, 0, 0], 0.0, [w, d, h]))
    lo = np.min([_extent(p)[0] for p in parts], axis=0)
    hi = np.max([_extent(p)[1] for p in parts], axis=0)
    assert (lo >= [-w / 2 - 1e-9, -d / 2 - 1e-9, -1e-9]).all()
    assert (hi <= [w / 2 + 1e-9, d / 2 + 1e-9, h + 1e-9]).all()
    assert hi[2] == pytest.approx(h)  # something reaches the top
    assert lo[2] == pytest.approx(0.0)  # and stands on the floor


def _obj(category, size):
    return HouseObject("o", category, "a", [0, 0, 0], 0.0, list(size))


def test_furniture_is_shaped_like_itself():
    bed = primitive_parts(_obj("bed", (1.6, 2.0, 1.0)))
    headboard = max(bed, key=lambda p: p.center[2] + p.size[2] / 2)
    assert headboard.center[1] < -0.9 and headboard.size[2] == 1.0  # full height at the back

    chair = primitive_parts(_obj("chair", (0.5, 0.5, 0.9)))
    legs = [p for p in chair if p.center[2] + p.size[2] / 2 <= 0.45 - 0.054 + 1e-9]
    assert len(chair) == 6 and len(legs) == 4
    back = max(chair, key=lambda p: p.center[2])
    assert back.center[1] < 0 and back.center[2] + back.size[2] / 2 == pytest.approx(0.9)

    couch = primitive_parts(_obj("couch", (2.0, 0.9, 0.85)))
    tallest = max(couch, key=lambda p: p.size[2])
    assert tallest.center[1] == pytest.approx(-0.45 + 0.225 / 2)  # the back, a quarter deep

    tv = primitive_parts(_obj("tv", (1.2, 0.2, 0.7)))
    screen = max(tv, key=lambda p: p.size[0] * p.size[2])
    assert screen.size[0] == 1.2 and screen.size[1] <= 0.05

    toilet = primitive_parts(_obj("toilet", (0.4, 0.7, 0.8)))
    assert {p.kind for p in toilet} == {BOX, CYLINDER}
    tank = max((p for p in toilet if p.kind == BOX), key=lambda p: p.size[2])
    assert tank.center[1] < 0

    plant = primitive_parts(_obj("potted plant", (0.4, 0.4, 1.2)))
    assert [p.kind for p in plant] == [CYLINDER, CYLINDER, SPHERE]  # pot, stem, leaves

    (safe,) = primitive_parts(_obj("safe", (0.5, 0.5, 0.6)))
    assert safe.kind == BOX and safe.size == (0.5, 0.5, 0.6) and safe.center == (0, 0, 0.3)


# --- house geometry ------------------------------------------------------------------

def test_floor_polygon_to_boxes():
    L = [[0, 0], [4, 0], [4, 2], [2, 2], [2, 4], [0, 4]]
    assert rectilinear_boxes(L, "room L") == [(0, 0, 4, 2), (0, 2, 2, 4)]
    with pytest.raises(ValueError, match="room T.*not axis-aligned"):
        rectilinear_boxes([[0, 0], [4, 0], [0, 3]], "room T")


def test_walls_split_at_doors_and_rooms():
    house = small_house()
    mid = {s.name: s for s in wall_slabs(house, house.wall("mid"))}
    # Shared wall x = 4 from y = 0 to 4, door y in [1, 2] up to 2.1 m, wall 2.5 m:
    # below the door, the lintel, above the door; left (-x side) faces room a.
    below, lintel, above = (mid[f"wall/mid/{k}/left/0"] for k in range(3))
    assert below.size == pytest.approx((1.0, 0.05, 2.5)) and below.center[1] == 0.5
    assert lintel.size == pytest.approx((1.0, 0.05, 0.4)) and lintel.center[2] == pytest.approx(2.3)
    assert above.size == pytest.approx((2.0, 0.05, 2.5)) and above.center[1] == 3.0
    assert below.center[0] == pytest.approx(4 - 0.025) and below.room_id == "a"
    assert mid["wall/mid/0/right/0"].room_id == "b"
    assert len(mid) == 6
    # The north wall runs from x = 8 to 0 across both rooms: its inner face splits at
    # x = 4 into an office part then a living-room part; the outer face is exterior.
    north = wall_slabs(house, house.wall("n"))
    inner = [(s.center[0], s.size[0], s.room_id) for s in north if "/left/" in s.name]
    assert inner == [(6.0, 4.0, "b"), (2.0, 4.0, "a")]
    assert [s.room_id for s in north if "/right/" in s.name] == [""]


def test_house_labels():
    objects = [HouseObject("sofa1", "couch", "a", [2, 3, 0], math.pi, [2.0, 0.9, 0.85]),
               HouseObject("desk1", "desk", "b", [6, 3, 0], 0.0, [1.2, 0.6, 0.75])]
    lookup = add_house(SceneGraph(), small_house(objects))
    values = sorted(i.label for i in lookup)
    assert len(set(values)) == len(values) and 0 < values[0] and values[-1] < 32000
    assert lookup[ROBOT_LABEL].kind == "robot"
    kinds = [(i.kind, i.room_id) for i in lookup]
    for kind in ("floor", "ceiling"):
        assert sorted(r for k, r in kinds if k == kind) == ["a", "b"]
    assert sorted(r for k, r in kinds if k == "wall") == ["", "a", "b"]
    sofa = lookup[int(lookup.labels_where(instance_id="sofa1")[0])]
    assert (sofa.category, sofa.room_id, sofa.room_type) == ("couch", "a", "living room")


def test_a_small_object_on_a_desk_is_rendered_with_its_own_label():
    """A 0.2 m table lamp on a 0.75 m desk spans the camera's 0.88 m: the centre ray, just
    above the desk top, meets the lamp's near face 1.1 m ahead."""
    from clue_drake.world.categories import SMALL_OBJECT_CATEGORIES
    from clue_drake.world.scene import HouseRenderer

    objects = [HouseObject("desk_0", "desk", "b", [6.0, 2.0, 0.0], 0.0, [1.2, 0.6, 0.75]),
               HouseObject("table_lamp_0", "table lamp", "b", [6.0, 2.0, 0.75], 0.0, [0.2, 0.2, 0.4])]
    assert "table lamp" in SMALL_OBJECT_CATEGORIES
    renderer = HouseRenderer(small_house(objects))
    frame = renderer.render(4.8, 2.0, 0.0)
    info = renderer.lookup[int(frame.label[240, 320])]
    assert (info.kind, info.category, info.instance_id) == ("object", "table lamp", "table_lamp_0")
    assert frame.depth[240, 320] == pytest.approx(1.1, abs=1e-3)
    # 60 px lower the ray falls 60.5 / 388 = 0.156 m per metre: it reaches the desk top
    # (0.13 m below the camera) 0.83 m ahead, over the desk, before the lamp at 1.1 m.
    assert renderer.lookup[int(frame.label[300, 320])].instance_id == "desk_0"


# --- Jackal + camera + base in one diagram ------------------------------------------

@pytest.fixture(scope="module")
def robot_diagram():
    builder = DiagramBuilder()
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    lookup = add_house(scene_graph, small_house())
    jackal = AddJackalWithCamera(builder=builder, scene_graph=scene_graph)
    # West wall's inner face is x = 0.05: start 3.0 m from it, looking at it.
    base = AddDiffDriveBase(builder=builder, initial_pose=(3.05, 1.0, math.pi),
                            pose_input=jackal.pose_input)
    command = builder.AddNamedSystem("command", ConstantVectorSource([0.5, 0.0]))
    builder.Connect(command.get_output_port(), base.command_input)
    diagram = builder.Build()
    return diagram, scene_graph, jackal, base, lookup


def test_camera_rides_the_base(robot_diagram):
    diagram, _, jackal, base, lookup = robot_diagram
    sim = Simulator(diagram)
    sensor_ctx = jackal.sensor.GetMyContextFromRoot(sim.get_context())
    X_WC = jackal.X_WC.Eval(sensor_ctx)
    np.testing.assert_allclose(X_WC.translation(), [3.05, 1.0, 0.88], atol=1e-12)
    np.testing.assert_allclose(X_WC.rotation().col(2), [-1.0, 0.0, 0.0], atol=1e-12)
    assert jackal.depth_image.Eval(sensor_ctx).data[240, 320, 0] == pytest.approx(3.0, abs=1e-3)
    # 4 s at 0.5 m/s with the 1 m/s² ramp drives 1.8875 m (tests/test_diff_drive.py).
    sim.AdvanceTo(4.0)
    sensor_ctx = jackal.sensor.GetMyContextFromRoot(sim.get_context())
    np.testing.assert_allclose(jackal.X_WC.Eval(sensor_ctx).translation(),
                               [3.05 - 1.8875, 1.0, 0.88], atol=1e-9)
    depth = jackal.depth_image.Eval(sensor_ctx).data[:, :, 0]
    assert depth[240, 320] == pytest.approx(3.0 - 1.8875, abs=1e-3)
    label = jackal.label_image.Eval(sensor_ctx).data[:, :, 0]
    assert not (label == ROBOT_LABEL).any()  # the mast camera never sees the robot
    assert lookup[int(label[240, 320])].kind == "wall"
    assert jackal.intrinsics.fx == pytest.approx(320 / math.tan(math.radians(39.5)))


def test_robot_geometry_is_labelled_robot(robot_diagram):
    _, scene_graph, jackal, _, _ = robot_diagram
    inspector = scene_graph.model_inspector()
    plant = jackal.plant
    visuals = [g for b in plant.GetBodyIndices(plant.GetModelInstanceByName("jackal"))
               for g in plant.GetVisualGeometriesForBody(plant.get_body(b))]
    assert len(visuals) == 10  # chassis, top plate, 2 bumpers, mast, camera head, 4 wheels
    for g in visuals:
        props = inspector.GetPerceptionProperties(g)
        assert props.GetProperty("label", "id") == RenderLabel(ROBOT_LABEL)


def test_mount_height_must_match_the_model():
    builder = DiagramBuilder()
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    with pytest.raises(ValueError, match="mount_height=1.2"):
        AddJackalWithCamera(builder=builder, scene_graph=scene_graph,
                            params=RgbdCameraParams(mount_height=1.2))


def test_show_house_serves_on_localhost():
    from clue_drake.viz.house_view import show_house

    url = show_house(small_house([HouseObject("b1", "bed", "b", [6, 2, 0], 0.0, [1.6, 2.0, 1.0])]))
    assert url.startswith("http://localhost:")
