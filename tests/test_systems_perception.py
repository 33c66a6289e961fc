"""The Perception LeafSystem through its ports: fixed images on a context, a Simulator
for the tick timing, tiny real models, and AddPerception on a rendered RgbdSensor."""

import math

import numpy as np
import pytest
from pydrake.geometry import Box, GeometryInstance, PerceptionProperties, RenderLabel, Rgba, SceneGraph
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraConfig, ImageDepth32F, ImageLabel16I, ImageRgba8U, RgbdSensor

from clue_drake.perception.factory import PerceptionConfig
from clue_drake.perception.real import Blip2Scorer, GroundingDinoDetector, ModelNotFoundError
from clue_drake.perception.simulated import SimulatedDetector, SimulatedPerceptionParams, SimulatedScorer
from clue_drake.perception.types import CameraIntrinsics
from clue_drake.systems.perception import AddPerception, Perception, camera_intrinsics
from clue_drake.systems.schedule import TickSchedule
from clue_drake.world.labels import LabelInfo, LabelLookup

# VTK through the project's factory: GLX where GL runs, so it can share pytest's process.
from clue_drake.world.scene import make_render_engine

H, W = 120, 160
K = CameraIntrinsics.from_hfov(W, H, math.radians(79))
FLOOR, CHAIR = 1, 10
LOOKUP = LabelLookup([LabelInfo(FLOOR, "floor", "floor", "r0", "bedroom"),
                      LabelInfo(CHAIR, "object", "chair", "r0", "bedroom", "chair_0")])
PROMPTS = ["Seems like there is a chair ahead.", "Seems like there is a bedroom ahead."]
CLASSES = ["chair", "tv"]
SCHEDULE = TickSchedule()
# Optical frame looking along world +x from (1, 2, 0.88): z_C = +x, x_C = -y, y_C = -z.
R_WC = RotationMatrix(np.array([[0, 0, 1.0], [-1, 0, 0], [0, -1, 0]]))
X_WB = RigidTransform(R_WC, [1.0, 2.0, 0.88])
EXACT = SimulatedPerceptionParams(score_noise=0.0, miss_rate=0.0, false_positive_rate=0.0,
                                  confusions={})


def images(chair=True):
    """A wall 4.5 m ahead; a chair face 2 m ahead in rows 40..80, cols 60..100."""
    rgb, depth, label = ImageRgba8U(W, H), ImageDepth32F(W, H), ImageLabel16I(W, H)
    depth.mutable_data[:] = 4.5
    label.mutable_data[:] = FLOOR
    if chair:
        depth.mutable_data[40:80, 60:100] = 2.0
        label.mutable_data[40:80, 60:100] = CHAIR
    return rgb, depth, label


def simulated_system(**kw):
    return Perception(scorer=SimulatedScorer(LOOKUP, EXACT), detector=SimulatedDetector(LOOKUP, EXACT),
                      intrinsics=K, prompts=PROMPTS, classes=CLASSES, **kw)


def fix(system, context, chair=True, label=True, pose=X_WB):
    rgb, depth, lab = images(chair)
    system.GetInputPort("color_image").FixValue(context, rgb)
    system.GetInputPort("depth_image").FixValue(context, depth)
    if label:
        system.GetInputPort("label_image").FixValue(context, lab)
    system.GetInputPort("camera_pose").FixValue(context, pose)


def test_ports_with_fixed_inputs():
    system = simulated_system()
    context = system.CreateDefaultContext()
    fix(system, context)
    assert np.all(np.isnan(system.GetOutputPort("scores").Eval(context)))  # no frame seen yet
    system.ExecuteInitializationEvents(context)
    scores = system.GetOutputPort("scores").Eval(context)
    frame = system.frame(context)
    f_chair = SimulatedScorer(LOOKUP, EXACT).view_shares(frame, PROMPTS[:1])[0]
    assert 0.1 < f_chair < 0.5  # centre-weighted share of a 1/12 pixel share
    np.testing.assert_allclose(scores, [0.12 + 0.30 * (1 - math.exp(-f_chair / 0.1)),
                                        0.12 + 0.30 * (1 - math.exp(-1 / 0.4))], atol=1e-12)
    (det,) = system.GetOutputPort("detections").Eval(context)
    assert det.category == "chair" and det.extras["instance_id"] == "chair_0"
    np.testing.assert_allclose(det.position_W, [3.0, 2.0, 0.88], atol=0.05)


def test_camera_offset_X_BC_composes_with_the_pose():
    X_BC = RigidTransform([0.0, 0.0, 0.5])  # optical centre 0.5 m ahead along z_B = +x
    system = simulated_system(X_BC=X_BC)
    context = system.CreateDefaultContext()
    fix(system, context)
    np.testing.assert_allclose(system.frame(context).X_WC, (X_WB @ X_BC).GetAsMatrix4())
    system.ExecuteInitializationEvents(context)
    (det,) = system.GetOutputPort("detections").Eval(context)
    np.testing.assert_allclose(det.position_W, [3.5, 2.0, 0.88], atol=0.05)


class Counting:
    def __init__(self, inner):
        self.inner, self.calls = inner, 0

    def score(self, frame, prompts):
        self.calls += 1
        return self.inner.score(frame, prompts)


def test_updates_once_per_tick_just_before_it():
    scorer = Counting(SimulatedScorer(LOOKUP, EXACT))
    system = Perception(scorer=scorer, detector=SimulatedDetector(LOOKUP, EXACT), intrinsics=K,
                        prompts=PROMPTS, classes=CLASSES, schedule=SCHEDULE)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    fix(system, context)
    simulator.Initialize()
    assert scorer.calls == 1  # the initialization event
    with_chair = system.GetOutputPort("scores").Eval(context).copy()
    first = SCHEDULE.offset("perception")
    assert first == pytest.approx(0.399)  # the tick at 0.4 is served by the update at 0.399
    simulator.AdvanceTo(first - 5e-4)
    assert scorer.calls == 1
    simulator.AdvanceTo(first + 5e-4)
    assert scorer.calls == 2
    for _ in range(5):  # reading outputs never re-runs the models
        system.GetOutputPort("scores").Eval(context)
        system.GetOutputPort("detections").Eval(context)
    assert scorer.calls == 2
    fix(system, context, chair=False)
    np.testing.assert_array_equal(system.GetOutputPort("scores").Eval(context), with_chair)
    simulator.AdvanceTo(first + 2 * SCHEDULE.period + 5e-4)  # updates at 0.799 and 1.199
    assert scorer.calls == 4
    scores = system.GetOutputPort("scores").Eval(context)
    assert scores[0] == pytest.approx(0.12) and scores[1] == pytest.approx(with_chair[1])
    assert system.GetOutputPort("detections").Eval(context) == []


def test_real_tiny_models_through_ports():
    system = Perception(scorer=Blip2Scorer.tiny_random(seed=0, device="cpu"),
                        detector=GroundingDinoDetector.tiny_random(seed=0, box_threshold=0.0,
                                                                   device="cpu"),
                        intrinsics=K, prompts=PROMPTS, classes=CLASSES)
    context = system.CreateDefaultContext()
    rgb, depth, _ = images(chair=False)
    rgb.mutable_data[:] = np.random.default_rng(0).integers(0, 256, (H, W, 4), dtype=np.uint8)
    depth.mutable_data[:] = 3.0  # a flat wall: every kept detection lies on it
    system.GetInputPort("color_image").FixValue(context, rgb)
    system.GetInputPort("depth_image").FixValue(context, depth)
    system.GetInputPort("camera_pose").FixValue(context, X_WB)  # label left unconnected
    system.ExecuteInitializationEvents(context)
    scores = system.GetOutputPort("scores").Eval(context)
    assert scores.shape == (2,) and np.all(np.abs(scores) <= 1)
    dets = system.GetOutputPort("detections").Eval(context)
    assert 1 <= len(dets) <= 10
    for d in dets:
        assert d.category in CLASSES and d.extras["localize"] == "ok"
        assert d.position_W[0] == pytest.approx(4.0)  # 3 m ahead of x = 1


def rendered_scene(label_value=CHAIR):
    """A 0.5 m cube centred at (2.5, 0, 0.88), seen from (0, 0, 0.88) looking along +x
    by a camera whose principal point is 2 px right of the image centre."""
    builder = DiagramBuilder()
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    scene_graph.AddRenderer("vtk", make_render_engine("vtk"))
    source = scene_graph.RegisterSource("test")
    cube = GeometryInstance(RigidTransform([2.5, 0.0, 0.88]), Box(0.5, 0.5, 0.5), "cube")
    props = PerceptionProperties()
    props.AddProperty("label", "id", RenderLabel(label_value))
    props.AddProperty("phong", "diffuse", Rgba(0.8, 0.3, 0.2, 1.0))
    cube.set_perception_properties(props)
    scene_graph.RegisterAnchoredGeometry(source, cube)
    color, depth = CameraConfig(width=W, height=H, focal=CameraConfig.FovDegrees(x=79),
                                center_x=W / 2 + 2, center_y=H / 2, renderer_name="vtk",
                                z_near=0.5, z_far=5.0).MakeCameras()
    camera = builder.AddNamedSystem("camera", RgbdSensor(
        scene_graph.world_frame_id(), RigidTransform(R_WC, [0.0, 0.0, 0.88]), color, depth))
    builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    return builder, camera


def test_add_perception_on_a_rendered_camera():
    builder, camera = rendered_scene()
    config = PerceptionConfig(simulated=EXACT, noise_scale=0.0)
    perception = AddPerception(builder=builder, camera=camera, config=config, lookup=LOOKUP,
                               prompts=PROMPTS, classes=CLASSES)
    diagram = builder.Build()
    assert diagram.GetSubsystemByName("perception") is perception
    simulator = Simulator(diagram)
    simulator.Initialize()
    context = perception.GetMyContextFromRoot(simulator.get_context())
    scores = perception.GetOutputPort("scores").Eval(context)
    # The chair is in a bedroom, so both prompts see the same share f of the view.
    f = -0.1 * math.log(1 - (scores[0] - 0.12) / 0.30)
    assert 0.05 < f < 0.3
    assert scores[1] == pytest.approx(0.12 + 0.30 * (1 - math.exp(-f / 0.4)))
    (det,) = perception.GetOutputPort("detections").Eval(context)
    # The visible face of the cube: x = 2.25, centred on the optical axis.
    np.testing.assert_allclose(det.position_W, [2.25, 0.0, 0.88], atol=0.05)


def test_add_perception_checks_its_config():
    builder, camera = rendered_scene()
    with pytest.raises(ValueError, match="LabelLookup"):
        AddPerception(builder=builder, camera=camera, config=PerceptionConfig(),
                      prompts=PROMPTS, classes=CLASSES)
    with pytest.raises(ModelNotFoundError, match="blip2_path"):
        AddPerception(builder=builder, camera=camera, config=PerceptionConfig(backend="real"),
                      prompts=PROMPTS, classes=CLASSES)
    # The cube is centred on the optical axis, so its image is symmetric about (cx, cy).
    K_cam = camera_intrinsics(camera)
    assert (K_cam.cx, K_cam.cy) == (W / 2 + 1.5, H / 2 - 0.5)
    diagram = builder.Build()
    label = camera.label_image_output_port().Eval(
        camera.GetMyContextFromRoot(diagram.CreateDefaultContext())).data[:, :, 0]
    rows, cols = np.nonzero(label == CHAIR)
    assert (cols.min() + cols.max()) / 2 == K_cam.cx and (rows.min() + rows.max()) / 2 == K_cam.cy


@pytest.mark.parametrize("scale", [0.0, 1.0])
def test_add_perception_puts_depth_noise_between_camera_and_every_depth_reader(scale):
    builder, camera = rendered_scene()
    config = PerceptionConfig(simulated=EXACT, noise_scale=scale)
    perception = AddPerception(builder=builder, camera=camera, config=config, lookup=LOOKUP,
                               prompts=PROMPTS, classes=CLASSES)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()  # perception's update stores the frame it scored
    context = simulator.get_context()
    clean = camera.depth_image_32F_output_port().Eval(camera.GetMyContextFromRoot(context)).data[:, :, 0]
    noisy = diagram.GetSubsystemByName("perception_depth_noise").GetOutputPort("depth_image").Eval(
        diagram.GetSubsystemByName("perception_depth_noise").GetMyContextFromRoot(context)).data[:, :, 0]
    p_context = perception.GetMyContextFromRoot(context)
    seen = perception.frame(p_context).depth
    np.testing.assert_array_equal(seen, noisy)
    # The map reads perception's stored frame: the noisy image perception scored.
    np.testing.assert_array_equal(perception.GetOutputPort("depth_image").Eval(p_context).data[:, :, 0], noisy)
    valid = np.isfinite(clean) & (clean > 0)
    if scale == 0:
        np.testing.assert_array_equal(noisy, clean)
    else:
        kept = valid & (noisy > 0)
        assert 0 < (valid & (noisy == 0)).sum() < 0.2 * valid.sum()  # the cube's outline drops out
        assert 0.001 < np.abs(noisy[kept] - clean[kept]).mean() < 0.02  # mm-level at 2-4.5 m
