"""Mapping LeafSystems through their ports, and a short Simulator run with a rendered
RgbdSensor (clue_drake.systems.mapping)."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    GeometryInstance,
    PerceptionProperties,
    RenderCameraCore,
    RenderLabel,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, RgbdSensor

from clue_drake.core.depth_projection import FrameProjection, MappingParams
from clue_drake.core.fusion import FusionParams, fuse
from clue_drake.core.grid import FREE, OCCUPIED, UNKNOWN, GridLayer
from clue_drake.core.object_cues import ObjectCueParams
from clue_drake.knowledge.schema import TargetKnowledge
from clue_drake.perception.types import CameraIntrinsics, Detection
from clue_drake.systems.mapping import (
    AddMappingSystems,
    DepthProjection,
    ObjectCueLayer,
    SemanticFusion,
    ValueMapIntegrator,
)

# VTK through the project's factory: GLX where GL runs, so it can share pytest's process.
from clue_drake.world.scene import make_render_engine

INTR = CameraIntrinsics.from_hfov(64, 48, np.pi / 2)  # f = 32 px
PARAMS = MappingParams(size_m=10.0)
SPEC = PARAMS.grid_spec()  # origin (-5, -5), 200 x 200
# Level optical frame looking along +x: x_C = -y_W (right), y_C = -z_W (down), z_C = +x_W.
R_WC = RotationMatrix(np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]]))
X_WC = RigidTransform(R_WC, [0.0, 0.0, 0.88])
KNOWLEDGE = TargetKnowledge("toilet", {"bathroom": 1.0}, "bathroom", {"sink": 0.5})


def cell(xy):
    r, c = SPEC.world_to_cell(np.asarray(xy))
    return int(r), int(c)


def wall_image(distance):
    """ImageDepth32F of a level camera 0.88 m above a floor facing a tall wall."""
    yn = (np.arange(48) - INTR.cy) / INTR.fy
    floor = np.where(yn > 0, 0.88 / np.where(yn > 0, yn, 1), np.inf)
    img = ImageDepth32F(64, 48)
    img.mutable_data[:, :, 0] = np.minimum(floor, distance)[:, None]
    return img


def tick(system, context, t):
    """Run the system's periodic tick(s) up to just past time t."""
    sim = Simulator(system, context)
    sim.AdvanceTo(t + 1e-3)


def test_depth_projection_ports_and_narrow_prerequisites():
    dp = DepthProjection(intrinsics=INTR, params=PARAMS)
    ctx = dp.CreateDefaultContext()
    dp.GetInputPort("depth_image").FixValue(ctx, wall_image(3.0))
    dp.GetInputPort("camera_pose").FixValue(ctx, X_WC)
    proj = dp.GetOutputPort("projection").Eval(ctx)
    assert proj.full(proj.visible)[cell((2.0, 0.0))]
    assert not dp.GetOutputPort("explored").Eval(ctx).data.any()  # no tick yet

    tick(dp, ctx, 0.0)
    codes = dp.GetOutputPort("geometric_map").Eval(ctx).data
    assert codes[cell((2.0, 0.0))] == FREE
    assert codes[cell((3.0, 0.0))] == OCCUPIED
    assert codes[cell((3.5, 0.0))] == UNKNOWN and codes[cell((-1.0, 0.0))] == UNKNOWN
    np.testing.assert_array_equal(dp.GetOutputPort("explored").Eval(ctx).data, codes != UNKNOWN)
    fr = dp.GetOutputPort("frontiers").Eval(ctx)
    sizes = dp.GetOutputPort("frontier_sizes").Eval(ctx)
    assert fr.shape == (len(sizes), 2) and len(sizes) >= 1 and np.all(sizes >= PARAMS.min_frontier_size)
    assert not codes.flags.writeable

    # New depth: the projection follows the input at once, the map waits for the tick
    # and is not even recomputed (its only prerequisite is the state).
    dp.GetInputPort("depth_image").FixValue(ctx, wall_image(np.nan))
    assert not dp.GetOutputPort("projection").Eval(ctx).visible.any()
    assert dp.GetOutputPort("geometric_map").Eval(ctx).data is codes


def projection(theta):
    vis = np.zeros((4, 4), bool)
    vis[1, 1] = True  # full-grid cell (11, 21)
    return FrameProjection(SPEC, 10, 20, vis, np.full((4, 4), theta, np.float32),
                           np.zeros((4, 4), bool), np.zeros(2), 0.0, INTR.hfov)


def test_value_map_integrator_two_ticks():
    vm = ValueMapIntegrator(spec=SPEC)
    ctx = vm.CreateDefaultContext()
    vm.GetInputPort("projection").FixValue(ctx, AbstractValue.Make(projection(INTR.hfov / 4)))
    vm.GetInputPort("scores").FixValue(ctx, [0.2, 0.0])
    sim = Simulator(vm, ctx)
    sim.AdvanceTo(0.1)  # tick at t = 0: new cell, c = cos^2(pi/4) = 0.5
    first = vm.GetOutputPort("v_target").Eval(ctx)
    assert first.data[11, 21] == pytest.approx(0.2)
    assert vm.GetOutputPort("confidence").Eval(ctx).data[11, 21] == pytest.approx(0.5)
    vm.GetInputPort("projection").FixValue(ctx, AbstractValue.Make(projection(0.0)))
    vm.GetInputPort("scores").FixValue(ctx, [0.6, 0.3])
    sim.AdvanceTo(0.5)  # tick at t = 0.4, c = 1
    assert vm.GetOutputPort("v_target").Eval(ctx).data[11, 21] == pytest.approx(0.7 / 1.5)
    assert vm.GetOutputPort("v_room").Eval(ctx).data[11, 21] == pytest.approx(0.3 / 1.5)
    assert vm.GetOutputPort("confidence").Eval(ctx).data[11, 21] == pytest.approx(1.25 / 1.5)
    # What an output handed out is a snapshot: the next tick's update never writes into it.
    assert first.data[11, 21] == pytest.approx(0.2)
    assert vm.GetOutputPort("value_maps").Eval(ctx).data.shape == (200, 200, 2)
    with pytest.raises(ValueError, match="n_channels"):
        ValueMapIntegrator(spec=SPEC, n_channels=1)


def test_object_cue_layer_ports():
    oc = ObjectCueLayer(spec=SPEC, knowledge=KNOWLEDGE, params=ObjectCueParams(A0=1.0, sigma0=0.5))
    ctx = oc.CreateDefaultContext()
    dets = [Detection("sink", 0.8, (0, 0, 1, 1), position_W=np.array([1.025, 0.025, 0.8])),
            Detection("sink", 0.9, (0, 0, 1, 1))]  # not localised: ignored
    oc.GetInputPort("detections").FixValue(ctx, AbstractValue.Make(dets))
    oc.GetInputPort("camera_pose").FixValue(ctx, X_WC)
    tick(oc, ctx, 0.0)
    v = oc.GetOutputPort("v_object").Eval(ctx)
    assert v.value_at([1.025, 0.025]) == pytest.approx(0.5)  # A = A0 * cor
    assert v.value_at([2.025, 0.025]) == pytest.approx(0.5 * np.exp(-0.5))  # sigma = 0.5 + 0.5
    nodes = oc.GetOutputPort("object_nodes").Eval(ctx)
    assert len(nodes) == 1 and np.allclose(nodes[0].image_poses[0], X_WC.GetAsMatrix4())
    # A target whose knowledge does not relate sinks: the same sink gives no v_object.
    other = ObjectCueLayer(spec=SPEC, knowledge=TargetKnowledge("bed", {"bedroom": 1.0}, "bedroom",
                                                                {"nightstand": 0.9}),
                           params=ObjectCueParams(A0=1.0, sigma0=0.5))
    other_ctx = other.CreateDefaultContext()
    other.GetInputPort("detections").FixValue(other_ctx, AbstractValue.Make(dets))
    tick(other, other_ctx, 0.0)
    assert len(other.GetOutputPort("object_nodes").Eval(other_ctx)) == 1
    assert not other.GetOutputPort("v_object").Eval(other_ctx).data.any()


def test_semantic_fusion_ports():
    fu = SemanticFusion(spec=SPEC, knowledge=KNOWLEDGE,
                        params=FusionParams(mode="fixed", w_room=0.5, w_object=0.5))
    ctx = fu.CreateDefaultContext()
    for name, v in (("v_target", 0.3), ("v_room", 0.5), ("v_object", 0.2)):
        fu.GetInputPort(name).FixValue(ctx, AbstractValue.Make(
            GridLayer(SPEC, np.full(SPEC.shape, v, np.float32))))
    np.testing.assert_allclose(fu.GetOutputPort("v_sem").Eval(ctx).data, 0.65, rtol=1e-6)
    np.testing.assert_allclose(fu.GetOutputPort("weights").Eval(ctx), [0.5, 0.5])
    adaptive = SemanticFusion(spec=SPEC, knowledge=KNOWLEDGE)
    ctx2 = adaptive.CreateDefaultContext()
    np.testing.assert_allclose(adaptive.GetOutputPort("weights").Eval(ctx2), [1.0, 0.0])


def test_simulator_run_with_rendered_depth():
    """RgbdSensor (VTK) -> the four systems: a 2 m x 0.2 m slab 2 m ahead of the camera."""
    builder = DiagramBuilder()
    sg = builder.AddNamedSystem("scene_graph", SceneGraph())
    sg.AddRenderer("vtk", make_render_engine("vtk"))
    source = sg.RegisterSource("walls")
    props = PerceptionProperties()
    props.AddProperty("label", "id", RenderLabel(1))
    for name, size, centre in (("slab", (0.2, 2.0, 2.0), (2.1, 0.0, 1.0)),
                               ("floor", (10.0, 10.0, 0.1), (0.0, 0.0, -0.05))):
        gid = sg.RegisterAnchoredGeometry(source, GeometryInstance(
            RigidTransform(centre), Box(*size), name))
        sg.AssignRole(source, gid, props)
    core = RenderCameraCore("vtk", CameraInfo(64, 48, INTR.vfov), ClippingRange(0.05, 10.0),
                            RigidTransform())
    sensor = builder.AddNamedSystem("camera", RgbdSensor(
        sg.world_frame_id(), X_WC, DepthRenderCamera(core, DepthRange(0.1, 6.0))))
    builder.Connect(sg.get_query_output_port(), sensor.query_object_input_port())
    scores = builder.AddNamedSystem("scores", ConstantVectorSource([0.25, 0.5]))
    dets = builder.AddNamedSystem("detections", ConstantValueSource(AbstractValue.Make(
        [Detection("sink", 0.9, (0, 0, 1, 1), position_W=np.array([1.0, 0.0, 0.8]))])))
    ms = AddMappingSystems(
        builder=builder, intrinsics=INTR, mapping_params=PARAMS,
        object_cue_params=ObjectCueParams(A0=0.4, sigma0=0.5),
        depth_image=sensor.depth_image_32F_output_port(),
        camera_pose=sensor.body_pose_in_world_output_port(),
        scores=scores.get_output_port(), detections=dets.get_output_port(),
        knowledge=TargetKnowledge("toilet", {"bathroom": 0.5, "bedroom": 0.5}, "bathroom",
                                  {"sink": 0.5}))
    diagram = builder.Build()
    assert diagram.GetSubsystemByName("semantic_fusion") is ms.semantic_fusion
    ctx = diagram.CreateDefaultContext()
    Simulator(diagram, ctx).AdvanceTo(0.5)  # ticks at 0 and 0.4

    def out(system, port):
        return system.GetOutputPort(port).Eval(system.GetMyContextFromRoot(ctx))

    codes = out(ms.depth_projection, "geometric_map").data
    assert codes[cell((1.0, 0.0))] == FREE
    # The slab's near face (depth 2.0, rendered as 1.9999998) occupies the cells at x = 2.
    row = codes[cell((0.0, 0.0))[0]]
    occupied_x = SPEC.origin[0] + (np.flatnonzero(row == OCCUPIED) + 0.5) * SPEC.resolution
    assert len(occupied_x) and np.all(np.abs(occupied_x - 2.0) < 0.05)
    assert codes[cell((2.5, 0.0))] == UNKNOWN  # behind it
    assert out(ms.depth_projection, "frontiers").shape[1] == 2
    v_target = out(ms.value_map_integrator, "v_target")
    assert v_target.value_at([1.0, 0.0]) == pytest.approx(0.25)
    assert v_target.value_at([2.5, 0.0]) == 0.0
    # H of (0.5, 0.5, 0, ...) over 10 rooms = ln 2 / ln 10 = 0.30103.
    H = np.log(2) / np.log(10)
    np.testing.assert_allclose(out(ms.semantic_fusion, "weights"), [1 - H, H], rtol=1e-6)
    # At the sink (1.0, 0.0), its cell centre (1.025, 0.025) is 0.0354 m away: sigma = 1.0.
    v_obj = 0.4 * 0.5 * np.exp(-(0.025 ** 2 * 2) / 2)
    assert out(ms.semantic_fusion, "v_sem").value_at([1.0, 0.0]) == pytest.approx(
        0.25 + (1 - H) * 0.5 + H * v_obj, rel=1e-5)


def test_occluded_cells_keep_their_values_across_ticks():
    """Tick 1 sees 4 m ahead with score 0.2; tick 2 a panel 1.5 m ahead with score 0.9:
    cells behind the panel keep 0.2 and their confidence, cells in front fuse."""
    builder = DiagramBuilder()
    ms = AddMappingSystems(builder=builder, intrinsics=INTR, mapping_params=PARAMS,
                           knowledge=KNOWLEDGE)
    depth = builder.ExportInput(ms.depth_projection.GetInputPort("depth_image"), "depth")
    builder.ExportInput(ms.depth_projection.GetInputPort("camera_pose"), "pose")
    scores = builder.ExportInput(ms.value_map_integrator.GetInputPort("scores"), "scores")
    builder.ExportInput(ms.object_cue_layer.GetInputPort("detections"), "detections")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    diagram.GetInputPort("pose").FixValue(ctx, X_WC)
    diagram.GetInputPort("detections").FixValue(ctx, AbstractValue.Make([]))
    diagram.get_input_port(depth).FixValue(ctx, wall_image(4.0))
    diagram.get_input_port(scores).FixValue(ctx, [0.2, 0.2])
    sim = Simulator(diagram, ctx)
    sim.AdvanceTo(0.2)
    vm_ctx = ms.value_map_integrator.GetMyContextFromRoot(ctx)
    behind, front = cell((2.5, 0.0)), cell((1.0, 0.0))
    c_behind = ms.value_map_integrator.GetOutputPort("confidence").Eval(vm_ctx).data[behind]
    assert ms.value_map_integrator.GetOutputPort("v_target").Eval(vm_ctx).data[behind] == pytest.approx(0.2)

    diagram.get_input_port(depth).FixValue(ctx, wall_image(1.5))
    diagram.get_input_port(scores).FixValue(ctx, [0.9, 0.9])
    sim.AdvanceTo(0.6)
    v = ms.value_map_integrator.GetOutputPort("v_target").Eval(vm_ctx).data
    assert v[behind] == pytest.approx(0.2)
    assert ms.value_map_integrator.GetOutputPort("confidence").Eval(vm_ctx).data[behind] == c_behind
    assert v[front] == pytest.approx((0.9 + 0.2) / 2, rel=1e-3)  # same theta twice: equal weights
    codes = ms.depth_projection.GetOutputPort("geometric_map").Eval(
        ms.depth_projection.GetMyContextFromRoot(ctx)).data
    assert codes[behind] == FREE  # seen on the first tick; the panel does not un-see it


def test_configs_load_from_yaml_and_are_checked_by_their_consumers():
    from pydrake.common.yaml import yaml_load_typed

    params = yaml_load_typed(schema=MappingParams, data=(
        "{size_m: 12.0, obstacle_height_band: [0.1, 1.2], min_frontier_size: 0.5}"))
    assert params.grid_spec().shape == (240, 240) and params.obstacle_height_band == [0.1, 1.2]
    fusion = yaml_load_typed(schema=FusionParams, data="{mode: fixed, w_room: 1.0, w_object: 0.0}")
    assert fusion.mode == "fixed"
    with pytest.raises(ValueError, match="obstacle_height_band"):
        DepthProjection(intrinsics=INTR, params=yaml_load_typed(
            schema=MappingParams, data="obstacle_height_band: [2.0, 1.0]"))
    with pytest.raises(ValueError, match="FusionParams.mode"):
        SemanticFusion(spec=SPEC, knowledge=KNOWLEDGE,
                       params=yaml_load_typed(schema=FusionParams, data="mode: both"))
    with pytest.raises(RuntimeError, match="typo"):  # strict about unknown keys
        yaml_load_typed(schema=MappingParams, data="typo: 1")


def test_bench_stages_reports_every_stage():
    from argparse import Namespace

    from clue_drake.bench import stages
    from clue_drake.world.generator import generate_house, house_config

    fig = stages.run(Namespace(seed=0, house_size="hm3d", repeats=1, size=30.0, resolution=0.05))
    assert fig["map_cells"] == [600, 600] and fig["image"] == [640, 480]
    # The frame is seen from a room centre of the HM3D-size house of that seed.
    assert fig["house_size"] == "hm3d"
    assert any(r.contains(fig["pose_xy_yaw"][:2]) for r in generate_house(0, house_config("hm3d")).rooms)
    parts = [fig[f"{s}_ms"] for s in stages.STAGES]
    assert all(t > 0 for t in parts) and fig["render_ms"] > 0 and fig["visible_cells"] > 0
    assert fig["stages_total_ms"] == pytest.approx(sum(parts), rel=0.05)
    assert fig["stages_over_render"] == pytest.approx(fig["stages_total_ms"] / fig["render_ms"],
                                                      abs=1e-3)


def test_semantic_fusion_on_the_inputs_supports():
    """Inputs that say where they are non-zero are fused on the union of those windows:
    the same v_sem as the whole-map eq. (8), and v_sem carries the union."""
    fu = SemanticFusion(spec=SPEC, knowledge=KNOWLEDGE,
                        params=FusionParams(mode="fixed", w_room=0.5, w_object=0.25))
    ctx = fu.CreateDefaultContext()
    windows = {"v_target": (slice(10, 30), slice(5, 20)), "v_room": (slice(12, 40), slice(8, 12)),
               "v_object": (slice(0, 0), slice(0, 0))}
    maps = {}
    for k, (name, window) in enumerate(windows.items()):
        maps[name] = np.zeros(SPEC.shape, np.float32)
        maps[name][window] = 0.1 * (k + 1)
        fu.GetInputPort(name).FixValue(ctx, AbstractValue.Make(GridLayer(SPEC, maps[name], window)))
    v_sem = fu.GetOutputPort("v_sem").Eval(ctx)
    assert v_sem.support == (slice(10, 40), slice(5, 20))
    np.testing.assert_array_equal(v_sem.data, fuse(maps["v_target"], maps["v_room"], maps["v_object"], 0.5, 0.25))
    assert v_sem.data[15, 10] == pytest.approx(0.1 + 0.5 * 0.2) and v_sem.data[35, 10] == pytest.approx(0.1)
