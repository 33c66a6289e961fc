"""NavigationVisualizer through its ports, and episode recordings as HTML
(clue_drake/viz/meshcat_views.py, clue_drake/viz/recording.py). Meshcat on localhost."""

import base64
import re

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from clue_drake.core.grid import FREE, OCCUPIED, GridLayer, GridSpec
from clue_drake.core.planning import PlannedPath
from clue_drake.core.verification import GoalKind, NavGoal, NavMode
from clue_drake.perception.types import Detection
from clue_drake.viz.meshcat_views import (
    MAP_LAYERS,
    AddNavigationVisualizer,
    NavigationVisualizer,
    NavigationVisualizerParams,
)
from clue_drake.viz.recording import CameraFrames, camera_panel_html, external_resources, save_recording_html

SPEC = GridSpec((-1.0, -1.0), 0.05, (40, 40))  # 2 m x 2 m


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost", port=None))


@pytest.fixture
def fresh(meshcat):
    meshcat.Delete()
    meshcat.DeleteAddedControls()
    meshcat.DeleteRecording()
    return meshcat


def _value_map(upto_col: int, value: float = 0.3) -> GridLayer:
    data = np.zeros(SPEC.shape, np.float32)
    data[:, :upto_col] = value
    data[:, :upto_col] += np.linspace(0, 0.1, upto_col, dtype=np.float32)  # a gradient
    return GridLayer(SPEC, data)


def _geometric_map() -> GridLayer:
    codes = np.zeros(SPEC.shape, np.uint8)
    codes[:20, :] = FREE
    codes[19, :] = OCCUPIED
    return GridLayer(SPEC, codes)


def _unpack(data: bytes, i: int = 0):
    """(value, next offset) of the msgpack item at ``data[i]``: the subset Meshcat's
    scene commands use (no msgpack package is installed)."""
    b = data[i]
    i += 1

    def take(n):
        return data[i:i + n], i + n

    def sequence(n, pairs):
        nonlocal i
        items = []
        for _ in range(n * (2 if pairs else 1)):
            item, i = _unpack(data, i)
            items.append(item)
        return (dict(zip(items[::2], items[1::2])) if pairs else items), i

    if b <= 0x7f:
        return b, i
    if b >= 0xe0:
        return b - 0x100, i
    if 0x80 <= b <= 0x8f:
        return sequence(b & 0x0f, True)
    if 0x90 <= b <= 0x9f:
        return sequence(b & 0x0f, False)
    if 0xa0 <= b <= 0xbf:
        raw, i = take(b & 0x1f)
        return raw.decode(), i
    if b in (0xc0, 0xc2, 0xc3):
        return {0xc0: None, 0xc2: False, 0xc3: True}[b], i
    sizes = {0xc4: 1, 0xc5: 2, 0xc6: 4, 0xd9: 1, 0xda: 2, 0xdb: 4, 0xc7: 1, 0xc8: 2, 0xc9: 4}
    if b in sizes:  # bin, str, ext with a length
        raw, i = take(sizes[b])
        n = int.from_bytes(raw, "big") + (1 if b in (0xc7, 0xc8, 0xc9) else 0)
        raw, i = take(n)
        return (raw.decode() if b in (0xd9, 0xda, 0xdb) else raw), i
    if 0xd4 <= b <= 0xd8:  # fixext
        return take(1 + (1 << (b - 0xd4)))
    if b in (0xca, 0xcb):
        raw, i = take(4 if b == 0xca else 8)
        return float(np.frombuffer(raw, ">f4" if b == 0xca else ">f8")[0]), i
    if 0xcc <= b <= 0xd3:
        n = 1 << ((b - 0xcc) % 4)
        raw, i = take(n)
        return int.from_bytes(raw, "big", signed=b >= 0xd0), i
    if b in (0xdc, 0xdd, 0xde, 0xdf):
        raw, i = take(2 if b in (0xdc, 0xde) else 4)
        return sequence(int.from_bytes(raw, "big"), b >= 0xde)
    raise AssertionError(f"msgpack byte {b:#x} not handled")


def _commands(html: str) -> list[dict]:
    """The scene commands StaticHtml embeds as base64 msgpack data: URLs (msgpack maps
    start with 0x80-0x8f; other data: URLs are images)."""
    blobs = [base64.b64decode(b) for b in re.findall(r'base64,([A-Za-z0-9+/=]+)"', html)]
    return [_unpack(b)[0] for b in blobs if b and 0x80 <= b[0] <= 0x8f]


def _visible(html: str, path: str):
    """The 'visible' property last set on ``path`` in the page (None: never set)."""
    value = None
    for c in _commands(html):
        if c.get("type") == "set_property" and c["path"] == path and c["property"] == "visible":
            value = c["value"]
    return value


def _visibility_tracks(html: str) -> dict[str, list[tuple[int, bool]]]:
    """Path -> [(frame, visible), ...] of the page's animation."""
    animations = [c for c in _commands(html) if c.get("type") == "set_animation"]
    assert len(animations) == 1
    return {a["path"]: [(k["time"], k["value"]) for t in a["clip"]["tracks"]
                        if t["name"] == ".visible" for k in t["keys"]]
            for a in animations[0]["animations"]}


def test_every_input_draws_under_its_own_path(fresh):
    viz = NavigationVisualizer(meshcat=fresh)
    context = viz.CreateDefaultContext()
    viz.GetInputPort("v_sem").FixValue(context, _value_map(20))
    viz.GetInputPort("geometric_map").FixValue(context, _geometric_map())
    viz.GetInputPort("frontiers").FixValue(context, np.array([[0.5, 0.5], [-0.5, 0.2]]))
    viz.GetInputPort("goal").FixValue(context, NavGoal(NavMode.VERIFY, GoalKind.POINT, np.array([0.3, 0.4])))
    viz.GetInputPort("path").FixValue(context, PlannedPath(np.array([[0.0, 0.0], [0.2, 0.2], [0.3, 0.4]]),
                                                           np.array([0.3, 0.4]), 0.5, "viewpoint"))
    viz.GetInputPort("detections").FixValue(context, [
        Detection("toilet", 0.9, (0, 0, 1, 1), position_W=np.array([0.8, 0.1, 0.4])),
        Detection("chair", 0.6, (0, 0, 1, 1))])  # not localised: skipped
    viz.GetInputPort("viewpoints").FixValue(context, np.array([[1.0, 0.0], [0.0, 1.0]]))
    viz.ForcedPublish(context)
    for path in ("/clue/maps/v_sem/0", "/clue/maps/geometric_map/0", "/clue/frontiers/0",
                 "/clue/goal/0", "/clue/path/0", "/clue/detections/0", "/clue/viewpoints/0"):
        assert fresh.HasPath(path), path
    for name in ("v_target", "v_room", "v_object"):  # unconnected: nothing drawn
        assert not fresh.HasPath(f"/clue/maps/{name}/0")
    # The slider starts on v_sem (index 3): only its layer is visible.
    html = fresh.StaticHtml()
    assert [_visible(html, f"/clue/maps/{n}") for n in MAP_LAYERS] == [False, False, False, True, False]


def test_slider_switches_the_visible_layer(fresh):
    params = NavigationVisualizerParams()
    viz = NavigationVisualizer(meshcat=fresh, params=params)
    context = viz.CreateDefaultContext()
    viz.GetInputPort("geometric_map").FixValue(context, _geometric_map())
    fresh.SetSliderValue(params.slider, MAP_LAYERS.index("geometric_map"))
    viz.ForcedPublish(context)
    html = fresh.StaticHtml()
    assert _visible(html, "/clue/maps/geometric_map") is True
    assert _visible(html, "/clue/maps/v_sem") is False


def test_unchanged_maps_are_not_resent_and_changed_ones_replace_the_old(fresh):
    viz = NavigationVisualizer(meshcat=fresh, params=NavigationVisualizerParams(slider=""))
    context = viz.CreateDefaultContext()
    viz.GetInputPort("v_target").FixValue(context, _value_map(10))
    viz.GetInputPort("frontiers").FixValue(context, np.array([[0.5, 0.5]]))
    viz.ForcedPublish(context)
    viz.ForcedPublish(context)
    assert fresh.HasPath("/clue/maps/v_target/0") and not fresh.HasPath("/clue/maps/v_target/1")
    viz.GetInputPort("v_target").FixValue(context, _value_map(30))
    viz.GetInputPort("frontiers").FixValue(context, np.zeros((0, 2)))  # none left: nothing drawn
    viz.ForcedPublish(context)
    assert fresh.HasPath("/clue/maps/v_target/1") and not fresh.HasPath("/clue/maps/v_target/0")
    assert not fresh.HasPath("/clue/frontiers/0") and not fresh.HasPath("/clue/frontiers/1")


def test_bad_inputs_name_the_port(fresh):
    viz = NavigationVisualizer(meshcat=fresh, params=NavigationVisualizerParams(slider=""))
    context = viz.CreateDefaultContext()
    viz.GetInputPort("frontiers").FixValue(context, np.zeros((3, 4)))
    with pytest.raises(ValueError, match="'frontiers'.*shape \\(3, 4\\)"):
        viz.ForcedPublish(context)
    context = viz.CreateDefaultContext()
    viz.GetInputPort("v_sem").FixValue(context, np.zeros((4, 4)))
    with pytest.raises(ValueError, match="'v_sem' must be a GridLayer"):
        viz.ForcedPublish(context)
    with pytest.raises(ValueError, match="initial_layer"):
        NavigationVisualizer(meshcat=fresh, params=NavigationVisualizerParams(initial_layer="v_x"))
    with pytest.raises(ValueError, match="unknown port name.*'v_semantic'"):
        AddNavigationVisualizer(builder=DiagramBuilder(), meshcat=fresh, ports={"v_semantic": None})


class _GrowingMap(LeafSystem):
    """A value map that sees one more 0.2 m column of cells every tick (0.4 s)."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort(
            "v_sem", lambda: AbstractValue.Make(_value_map(1)),
            lambda c, out: out.set_value(_value_map(4 * (1 + int(c.get_time() / 0.4)))))


def _growing_diagram(meshcat, params):
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("growing_map", _GrowingMap())
    goal = builder.AddNamedSystem("goal", ConstantVectorSource([0.5, -0.5, 0.0]))
    viz = AddNavigationVisualizer(builder=builder, meshcat=meshcat, params=params, ports={
        "v_sem": source.GetOutputPort("v_sem"), "goal": goal.get_output_port()})
    return builder.Build(), viz


def test_ticks_redraw_maps_every_k_ticks(fresh):
    diagram, viz = _growing_diagram(fresh, NavigationVisualizerParams(map_period_ticks=2, slider=""))
    assert viz.get_name() == "navigation_visualizer"
    assert viz.GetInputPort("goal").size() == 3  # a vector goal port got a vector input
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.41)  # ticks at 0.004 (drawn) and 0.404 (skipped: k = 2)
    assert fresh.HasPath("/clue/maps/v_sem/0") and not fresh.HasPath("/clue/maps/v_sem/1")
    assert fresh.HasPath("/clue/goal/0")
    simulator.AdvanceTo(0.81)  # tick 2 at 0.804: the map has grown, drawn anew
    assert fresh.HasPath("/clue/maps/v_sem/1") and not fresh.HasPath("/clue/maps/v_sem/0")
    simulator.Initialize()  # a new episode clears the drawing
    assert not fresh.HasPath("/clue/maps/v_sem/1")


def test_recording_keeps_keyframes_and_saves_a_self_contained_html(fresh, tmp_path):
    diagram, viz = _growing_diagram(fresh, NavigationVisualizerParams(keyframe_period_ticks=1))
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.2)  # tick at 0.004: snapshot 0, drawn before the recording
    viz.StartRecording()
    assert viz.is_recording
    simulator.AdvanceTo(1.0)  # ticks at 0.404, 0.804
    viz.StopRecording()
    for k in range(3):  # every snapshot kept in the scene for the replay
        assert fresh.HasPath(f"/clue/maps/v_sem/{k}")
    out = save_recording_html(fresh, tmp_path / "episode.html")
    html = out.read_text()
    assert external_resources(html) == []
    empty = Meshcat(MeshcatParams(host="localhost", port=None)).StaticHtml()
    assert len(html) > len(empty) + 10_000  # the JS plus three map meshes and markers
    tracks = _visibility_tracks(html)
    # 64 frames/s: ticks at 0.404, 0.804 s fall in frames 25, 51. Each snapshot is hidden
    # at first, shown at its tick and hidden when the next one appears; snapshot 0 came
    # before the recording, so it is shown from the start.
    assert tracks["/clue/maps/v_sem/0"] == [(0, True), (25, False)]
    assert tracks["/clue/maps/v_sem/1"] == [(0, False), (25, True), (51, False)]
    assert tracks["/clue/maps/v_sem/2"] == [(0, False), (51, True)]
    # The constant goal, drawn once before the recording, has no keyframes: always shown.
    assert "/clue/goal/0" not in tracks and fresh.HasPath("/clue/goal/0")
    with pytest.raises(ValueError, match="must end in .html"):
        save_recording_html(fresh, tmp_path / "episode.txt")


def test_external_resources_finds_what_a_page_would_load():
    page = ('<script src="https://cdn.example/a.js"></script>'
            '<link rel=stylesheet href=//f.example/x.css><a href="https://help.example/">help</a>'
            '<style>b{background:url(http://i.example/b.png)}</style><script>'
            'fetch("data:application/octet-binary;base64,AAAA"); import("https://m.example/y.js")</script>')
    assert external_resources(page) == ["//f.example/x.css", "http://i.example/b.png",
                                        "https://cdn.example/a.js", "https://m.example/y.js"]


def test_params_load_from_yaml():
    from pydrake.common.yaml import yaml_load_typed

    params = yaml_load_typed(schema=NavigationVisualizerParams, data=(
        "{map_period_ticks: 3, slider: '', coloring: {cell_size: 0.1, vmax: 0.5}, goal_rgb: [0, 1, 0]}"))
    params.validate()
    assert (params.map_period_ticks, params.coloring.cell_size, params.coloring.vmax) == (3, 0.1, 0.5)
    with pytest.raises(ValueError, match="keyframe_period_ticks"):
        NavigationVisualizerParams(keyframe_period_ticks=0).validate()


def test_maps_are_drawn_only_inside_the_area(fresh):
    """A house's footprint as ``area``: no map cell outside it reaches Meshcat."""
    area = np.zeros(SPEC.shape, bool)
    area[:, :12] = True  # x < -0.4 m, on an edge of the 0.2 m overlay cells
    viz = NavigationVisualizer(meshcat=fresh, area=GridLayer(SPEC, area))
    meshes = []
    viz._mesh_sender = lambda mesh: meshes.append(mesh) or (lambda path: None)
    context = viz.CreateDefaultContext()
    viz.GetInputPort("v_sem").FixValue(context, _value_map(30))  # observed to x = 0.5 m
    viz.GetInputPort("geometric_map").FixValue(context, _geometric_map())
    viz.ForcedPublish(context)
    assert len(meshes) == 2
    for mesh in meshes:
        assert mesh.vertices[0].min() == pytest.approx(-1.0)
        assert mesh.vertices[0].max() == pytest.approx(-0.4)  # the area's edge, not 0.6 or 1


def test_camera_frames_draw_the_boxes_and_depth_side_by_side():
    import cv2

    frames = CameraFrames.__new__(CameraFrames)  # no diagram: frames given by hand
    frames.times, frames.jpegs = [], []
    rgb = np.full((480, 640, 3), 200, np.uint8)
    depth = np.full((480, 640), 2.5, np.float32)
    depth[:, :320] = np.inf  # no return on the left half
    chair = Detection("chair", 0.8, (320, 240, 480, 400), position_W=np.zeros(3))
    frames.add(0.4, rgb, depth, [chair])
    assert frames.times == [0.4] and len(frames.jpegs) == 1
    image = cv2.imdecode(np.frombuffer(frames.jpegs[0], np.uint8), cv2.IMREAD_COLOR)  # BGR
    assert image.shape == (144, 384, 3)
    # The box, scaled by 192/640 = 0.3: its left edge at column 96, rows 72..120, in red.
    b, g, r = (int(v) for v in image[100, 96])
    assert r > 150 and r - g > 50 and r - b > 50  # a 1 px line, softened by JPEG
    assert abs(int(image[100, 60, 2]) - 200) < 20  # grey away from it
    # Depth (right image): black where there is no return, magma's 2.5 / 5 m colour elsewhere.
    assert image[72, 192 + 40].max() < 30
    expected = cv2.applyColorMap(np.array([[127]], np.uint8), cv2.COLORMAP_MAGMA)[0, 0]
    assert np.abs(image[72, 192 + 150].astype(int) - expected).max() < 25
    html = camera_panel_html(frames)
    assert html.count("data:image/jpeg;base64,") == 1 and "const times=[0.4]" in html
    assert external_resources(html) == []
    empty = CameraFrames.__new__(CameraFrames)
    empty.times, empty.jpegs = [], []
    assert camera_panel_html(empty) == ""
