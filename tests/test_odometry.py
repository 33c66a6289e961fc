"""Odometry drift (perception/odometry.py, systems/odometry.py): exact when off, errors
that grow with the motion as configured, seeded, and wired between the base and the
agent's readers of pose."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from test_sim_episode import small_scenario

from clue_drake.perception.odometry import OdometryDriftParams, odometry_step
from clue_drake.sim.diagram import build_clue_diagram
from clue_drake.sim.episode import simulate
from clue_drake.systems.diff_drive import AddDiffDriveBase
from clue_drake.systems.odometry import OdometryDrift
from clue_drake.systems.schedule import TickSchedule


def drive(params, steps, step, seed):
    """The estimate after ``steps`` moves by ``step`` (dx forward in the robot frame, dθ)
    from the pose (1, 2, 0.3), and the true pose."""
    true = np.array([1.0, 2.0, 0.3])
    estimate, rng = true.copy(), np.random.default_rng(seed)
    for _ in range(steps):
        forward, turn = step
        new = true + [forward * math.cos(true[2]), forward * math.sin(true[2]), turn]
        estimate = odometry_step(estimate, true, new, params, rng)
        true = new
    return estimate, true


def errors(params, steps, step, seeds=400):
    """(along-track, cross-track, heading) errors of the estimate, one row per seed."""
    out = []
    for seed in range(seeds):
        est, true = drive(params, steps, step, seed)
        d = est[:2] - true[:2]
        c, s = math.cos(true[2]), math.sin(true[2])
        out.append([d[0] * c + d[1] * s, -d[0] * s + d[1] * c, est[2] - true[2]])
    return np.array(out)


def test_no_drift_is_the_exact_pose():
    est, true = drive(OdometryDriftParams(), 50, (0.2, 0.05), seed=0)
    np.testing.assert_array_equal(est, true)


def test_translation_error_grows_per_metre_as_configured():
    # 50 steps of 0.2 m: σ = 0.02 x 0.2 m x √50 = 28.3 mm along the track, none across.
    e = errors(OdometryDriftParams(translation_per_m=0.02), 50, (0.2, 0.0))
    assert np.std(e[:, 0]) == pytest.approx(0.02 * 0.2 * math.sqrt(50), rel=0.1)
    np.testing.assert_allclose(e[:, 1:], 0.0, atol=1e-9)
    # Four times the distance: twice the error.
    e4 = errors(OdometryDriftParams(translation_per_m=0.02), 200, (0.2, 0.0))
    assert np.std(e4[:, 0]) / np.std(e[:, 0]) == pytest.approx(2.0, rel=0.15)


def test_heading_error_grows_per_radian_turned_and_per_metre_driven():
    # Turning in place, 60 x 0.1 rad: σ = 0.05 x 0.1 x √60 = 38.7 mrad, and no position error.
    e = errors(OdometryDriftParams(heading_per_rad=0.05), 60, (0.0, 0.1))
    assert np.std(e[:, 2]) == pytest.approx(0.05 * 0.1 * math.sqrt(60), rel=0.1)
    np.testing.assert_allclose(e[:, :2], 0.0, atol=1e-12)
    # Driving straight, 50 x 0.2 m: two heading draws per step of σ 0.01 x 0.2 rad.
    e = errors(OdometryDriftParams(heading_per_m=0.01), 50, (0.2, 0.0))
    assert np.std(e[:, 2]) == pytest.approx(0.01 * 0.2 * math.sqrt(2 * 50), rel=0.1)
    assert np.std(e[:, 1]) > 0.01  # a heading error bends the track sideways


def test_standing_still_adds_no_drift_and_reversing_is_not_a_half_turn():
    p = OdometryDriftParams(translation_per_m=0.1, heading_per_rad=0.1, heading_per_m=0.1)
    rng = np.random.default_rng(0)
    pose = np.array([0.5, -0.5, 1.0])
    np.testing.assert_array_equal(odometry_step(pose, pose, pose, p, rng), pose)
    back = pose - [0.2 * math.cos(1.0), 0.2 * math.sin(1.0), 0.0]
    est = odometry_step(pose, pose, back, p, rng)
    assert abs(est[2] - 1.0) < 0.1 and np.linalg.norm(est[:2] - back[:2]) < 0.1


def test_bad_rates_are_named():
    with pytest.raises(ValueError, match="heading_per_m"):
        OdometryDriftParams(heading_per_m=-0.1)


def run_system(params, seed, ticks=20):
    """A base driving straight at 0.5 m/s through OdometryDrift; (estimate, true, camera
    output for the camera input fixed at the true planar pose)."""
    schedule = TickSchedule()
    builder = DiagramBuilder()
    base = AddDiffDriveBase(builder=builder, schedule=schedule, initial_pose=(1.0, 2.0, 0.3))
    command = builder.AddSystem(ConstantVectorSource([0.5, 0.0]))
    builder.Connect(command.get_output_port(), base.GetInputPort("command"))
    odometry = builder.AddNamedSystem("odometry", OdometryDrift(params, seed=seed, schedule=schedule))
    builder.Connect(base.GetOutputPort("robot_state"), odometry.GetInputPort("robot_state"))
    builder.ExportInput(odometry.GetInputPort("camera_pose"), "camera_pose")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.get_input_port(0).FixValue(context, RigidTransform())
    simulator.AdvanceTo(ticks * schedule.period - 1e-6)
    true = base.GetOutputPort("robot_state").Eval(base.GetMyContextFromRoot(context)).copy()
    odo_context = odometry.GetMyContextFromRoot(context)
    X_WB = RigidTransform(RotationMatrix.MakeZRotation(true[2]), [true[0], true[1], 0.5])
    diagram.get_input_port(0).FixValue(context, X_WB)
    camera = odometry.GetOutputPort("camera_pose").Eval(odo_context)
    return odometry.GetOutputPort("robot_state").Eval(odo_context).copy(), true, camera


def test_odometry_system_passes_the_pose_exactly_without_drift():
    est, true, camera = run_system(OdometryDriftParams(), seed=0)
    assert true[0] > 4.0  # it drove
    np.testing.assert_array_equal(est, true)
    np.testing.assert_allclose(camera.translation(), [*true[:2], 0.5], atol=1e-12)


def test_odometry_system_drifts_seeded_and_moves_the_camera_with_the_estimate():
    params = OdometryDriftParams(translation_per_m=0.05, heading_per_m=0.02)
    est, true, camera = run_system(params, seed=3)
    again, _, _ = run_system(params, seed=3)
    other, _, _ = run_system(params, seed=4)
    np.testing.assert_array_equal(est, again)
    assert not np.array_equal(est, other)
    assert 1e-4 < np.linalg.norm(est[:2] - true[:2]) < 0.5
    # The camera output is the estimate's planar pose at the camera's height.
    np.testing.assert_allclose(camera.translation(), [*est[:2], 0.5], atol=1e-9)
    np.testing.assert_allclose(camera.rotation().ToRollPitchYaw().yaw_angle(),
                               (est[2] + math.pi) % (2 * math.pi) - math.pi, atol=1e-9)


def test_the_episode_reads_the_drifting_pose_and_scores_the_true_one():
    names = {s.get_name() for s in build_clue_diagram(small_scenario(max_steps=3)).diagram.GetSystems()}
    assert "odometry" not in names  # off by default: the diagram is unchanged
    scenario = small_scenario(max_steps=8)
    scenario.perception.odometry = OdometryDriftParams(heading_per_rad=0.2)
    clue = build_clue_diagram(scenario)
    odometry = clue.diagram.GetSubsystemByName("odometry")
    sources = {(dst.get_name(), clue.diagram.GetSubsystemByName(dst.get_name()).get_input_port(i).get_name()):
               src.get_name() for (dst, i), (src, _) in clue.diagram.connection_map().items()}
    for reader in ("frontier_planner", "navigation_verifier", "path_follower"):
        assert sources[reader, "robot_state"] == "odometry"
    for reader in ("perception", "depth_projection", "object_cue_layer"):
        assert sources[reader, "camera_pose"] == "odometry"
    assert sources["pose_logger", "data"] == "diff_drive_base"
    heading_errors = []

    def on_tick(k, context):
        true = clue.base.GetOutputPort("robot_state").Eval(clue.base.GetMyContextFromRoot(context))
        est = odometry.GetOutputPort("robot_state").Eval(odometry.GetMyContextFromRoot(context))
        heading_errors.append(abs(est[2] - true[2]))

    out = simulate(clue, on_tick=on_tick)
    assert out["steps"] == 8
    # The initial spin turns in place: only the heading drifts, and it does.
    assert heading_errors[-1] > 1e-3
    np.testing.assert_allclose(out["trajectory"][:, :2], [clue.start[:2]] * len(out["trajectory"]), atol=1e-9)


def test_drift_is_refused_on_a_robot_whose_odometry_drifts_by_itself():
    from pathlib import Path

    from clue_drake.sim.scenario import load_scenario

    robot = Path(__file__).resolve().parents[1] / "diagrams" / "jackal_ros.yaml"
    with pytest.raises(ValueError, match=r"perception.odometry: drift is simulated; on world.kind 'ros'"):
        load_scenario(robot, text="{perception: {odometry: {translation_per_m: 0.02}}}")
