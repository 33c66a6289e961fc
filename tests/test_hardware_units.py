"""The hardware side's pure parts, by hand: ROS messages in and out, frames from
streams, the command limits, the watchdog's rule and thread, the scenario's world
fields (docs/hardware.md)."""

import math
import time
from pathlib import Path

import numpy as np
import pytest

from clue_drake.hardware import messages
from clue_drake.hardware.bridge import RosBridgeTransport
from clue_drake.hardware.config import RosSafety, RosWorldParams
from clue_drake.hardware.diagram import required_images
from clue_drake.hardware.frames import FrameAssembler, LiveFrames, SensorTimeout, interpolate_pose
from clue_drake.hardware.safety import CommandLimiter, watchdog_verdict
from clue_drake.hardware.systems import camera_mount_transform
from clue_drake.perception.types import CameraIntrinsics
from clue_drake.sim.diagram import build_clue_diagram
from clue_drake.sim.scenario import load_scenario
from clue_drake.world.scene import RgbdCameraParams, camera_mount_pose


def test_images_decode_from_rosbridge_json_and_ros1_spellings():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    msg = messages.image_message(rgb[:, :, ::-1], "bgr8", 12.25, "cam")
    assert messages.stamp_of(msg) == 12.25
    np.testing.assert_array_equal(messages.image_array(msg), rgb)
    # ROS 1 stamp spelling, padded rows (step > width * 2), millimetres in and out of range.
    mm = np.array([[0, 250, 1500, 6000]], dtype=np.uint16)
    padded = np.zeros((1, 12), np.uint8)
    padded[0, :8] = np.frombuffer(mm.tobytes(), np.uint8)
    ros1 = {"header": {"stamp": {"secs": 3, "nsecs": 500_000_000}}, "height": 1, "width": 4,
            "encoding": "16UC1", "is_bigendian": 0, "step": 12, "data": list(padded[0])}
    assert messages.stamp_of(ros1) == 3.5
    depth = messages.depth_metres(ros1, "16UC1", [0.3, 5.0])
    np.testing.assert_array_equal(depth, np.array([[0.0, 0.0, 1.5, np.inf]], np.float32))
    with pytest.raises(ValueError, match="depth_encoding says '32FC1'"):
        messages.depth_metres(ros1, "32FC1", [0.3, 5.0])
    with pytest.raises(ValueError, match="unsupported image encoding 'yuv422'"):
        messages.image_array({**msg, "encoding": "yuv422"})


def test_odometry_camera_info_and_twist():
    odom = messages.odometry_message([1.0, -2.0, 3.0], 5.0, "odom", "base_link")
    np.testing.assert_allclose(messages.odometry_pose(odom), [1.0, -2.0, 3.0], atol=1e-12)
    K = CameraIntrinsics(640, 480, 600.0, 610.0, 320.5, 241.0)
    info = messages.camera_info_message(K, 0.0, "cam")
    assert messages.camera_intrinsics(info) == K
    assert messages.camera_intrinsics({**{k: v for k, v in info.items() if k != "k"}, "K": info["k"]}) == K
    assert messages.twist_command(messages.twist(0.3, -0.5)) == (0.3, -0.5)
    assert messages.twist_command({"twist": messages.twist(0.1, 0.2)}) == (0.1, 0.2)


def test_pose_interpolation_is_exact_at_the_samples_and_turns_the_short_way():
    p0, p1 = [0.0, 0.0, math.pi - 0.1], [1.0, 2.0, -math.pi + 0.1]
    np.testing.assert_array_equal(interpolate_pose(1.0, p0, 2.0, p1, 1.0), p0)
    np.testing.assert_array_equal(interpolate_pose(1.0, p0, 2.0, p1, 2.0), p1)
    mid = interpolate_pose(1.0, p0, 2.0, p1, 1.5)
    np.testing.assert_allclose(mid[:2], [0.5, 1.0])
    assert abs(abs(mid[2]) - math.pi) < 1e-12  # through pi, not through 0


def test_a_frame_needs_matching_images_and_odometry_after_them():
    a = FrameAssembler(("depth", "color"), stamp_tolerance=0.02)
    depth, color = np.ones((2, 2), np.float32), np.zeros((2, 2, 3), np.uint8)
    a.add_odometry(9.9, [0.0, 0.0, 0.0])
    a.add_image("depth", 10.0, depth)
    a.add_image("color", 10.05, color)  # 50 ms off: not the same frame
    a.add_odometry(10.1, [1.0, 0.0, 0.0])
    assert a.newest_frame() is None
    a.add_image("color", 10.01, color)
    frame = a.newest_frame()
    np.testing.assert_allclose(frame.camera_base_pose, [0.5, 0.0, 0.0])  # odometry at 10.0 s
    np.testing.assert_array_equal(frame.robot_pose, [1.0, 0.0, 0.0])
    a.add_image("depth", 10.2, depth)
    a.add_image("color", 10.2, color)
    assert a.newest_frame().stamp == 10.0  # 10.2 waits for odometry after it
    a.add_odometry(10.3, [2.0, 0.0, 0.0])
    assert a.newest_frame().stamp == 10.2 and a.newest_frame(after=10.2) is None
    with pytest.raises(ValueError, match="must include 'depth'"):
        FrameAssembler(("color",))


def test_a_bag_keeps_one_pairable_frame_per_tick_at_most():
    from clue_drake.hardware.bag import _frame_stamps

    depth = [round(0.1 * i, 3) for i in range(11)]  # 10 Hz
    color = [t + 0.005 for t in depth if t != 0.4]  # the colour image of 0.4 s is lost
    keep = _frame_stamps({"depth": depth, "color": color}, period=0.4, tolerance=0.02)
    # 0.0; 0.4 has no colour, so 0.5; then the first at least 0.38 s later: 0.9.
    assert sorted(keep["depth"]) == [0.0, 0.5, 0.9]
    assert sorted(keep["color"]) == pytest.approx([0.005, 0.505, 0.905])


def test_live_frames_never_reuse_a_frame_and_time_out_with_the_limit_named():
    live = LiveFrames(FrameAssembler())
    live.add_odometry(0.0, [0, 0, 0])
    live.add_image("depth", 0.5, np.ones((1, 1), np.float32))
    live.add_odometry(0.6, [0, 0, 0])
    first = live.frame_for_tick(0, None, 1.0)
    assert first.stamp == 0.5 and live.last_frame_time is not None
    with pytest.raises(SensorTimeout, match="tick 1: no new camera frame .* for 0.05 s"):
        live.frame_for_tick(1, first, 0.05)


def test_command_limiter_clamps_speed_then_acceleration_per_tick():
    limiter = CommandLimiter(RosSafety(max_speed=0.5, max_yaw_rate=1.0, max_accel=1.0, max_yaw_accel=2.0),
                             period=0.4)
    np.testing.assert_allclose(limiter([2.0, -3.0]), [0.4, -0.8])  # 1.0 * 0.4, 2.0 * 0.4 per tick
    np.testing.assert_allclose(limiter([2.0, -3.0]), [0.5, -1.0])  # then the speed limits
    np.testing.assert_allclose(limiter([0.0, float("nan")]), [0.1, -0.2])  # NaN is no command
    limiter.reset()
    np.testing.assert_allclose(limiter([0.1, 0.1]), [0.1, 0.1])


def test_watchdog_rule():
    s = RosSafety(sensor_timeout=0.5, loop_timeout=1.0)
    assert not watchdog_verdict(10.0, None, None, s).stop  # nothing started, nothing moves
    assert not watchdog_verdict(10.0, 9.6, 9.1, s).stop
    late = watchdog_verdict(10.0, 9.4, 9.9, s)
    assert late.stop and late.reason == "no new camera frame for 0.60 s (limit 0.5 s)"
    stuck = watchdog_verdict(10.0, 9.9, 8.5, s)
    assert stuck.stop and stuck.reason == "no command from the loop for 1.50 s (limit 1 s)"


class _Topic:
    def __init__(self):
        self.sent = []

    def publish(self, msg):
        self.sent.append(messages.twist_command(msg))


def _wait_for(condition, seconds=10.0):
    deadline = time.monotonic() + seconds
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()


def test_the_watchdog_thread_stops_the_base_when_the_loop_hangs_and_when_frames_stop():
    params = RosWorldParams()
    params.safety = RosSafety(sensor_timeout=0.3, loop_timeout=0.3, command_rate=0.0, watchdog_rate=50.0)
    transport = RosBridgeTransport(params, enable_motion=True)
    transport._cmd = topic = _Topic()  # no rosbridge: the publisher stand-in
    transport.frames.last_frame_time = time.monotonic() + 3600  # fresh frames, for now
    transport._watchdog.start()
    try:
        transport.send(0.4, 0.2)
        assert topic.sent == [(0.4, 0.2)]
        # The loop sends nothing more: after loop_timeout the watchdog sends a stop.
        assert _wait_for(lambda: transport.stops)
        assert transport.stops[0].startswith("no command from the loop") and topic.sent[-1] == (0.0, 0.0)
        # The last frame, then silence; the loop is back just after it, so the frames are
        # the first to be late (when both are, the watchdog names the frames).
        transport.frames.last_frame_time = time.monotonic()
        transport.send(0.3, 0.0)  # the base moves again
        assert topic.sent[-1] == (0.3, 0.0) and not transport.stopped
        assert _wait_for(lambda: len(transport.stops) == 2)
        assert transport.stops[1].startswith("no new camera frame") and topic.sent[-1] == (0.0, 0.0)
        transport.send(0.3, 0.0)  # refused while the frames are late
        assert topic.sent[-1] == (0.0, 0.0)
    finally:
        transport.close()
    assert transport.stops[-1] == "shutdown" and topic.sent[-1] == (0.0, 0.0)


def test_without_enable_motion_nothing_is_advertised_or_sent():
    transport = RosBridgeTransport(RosWorldParams(), enable_motion=False)
    with pytest.raises(RuntimeError, match="motion is not enabled"):
        transport.send(0.1, 0.0)
    transport.stop("any")  # nothing to stop: no publisher exists
    assert transport._cmd is None and transport.published == [] and transport.stops == []


def test_the_default_mount_is_the_simulated_camera_and_bad_world_fields_are_named(tmp_path):
    assert camera_mount_transform(RosWorldParams().camera).IsNearlyEqualTo(
        camera_mount_pose(RgbdCameraParams()), 1e-12)
    f = tmp_path / "s.yaml"
    f.write_text("method: clue\nworld: {kind: ros, ros: {depth_encoding: 8UC1}}\n")
    with pytest.raises(ValueError, match="s.yaml: RosWorldParams.depth_encoding"):
        load_scenario(f)
    f.write_text("method: clue\nworld: {kind: ros, ros: {safety: {sensor_timeout: 0}}}\n")
    with pytest.raises(ValueError, match="RosWorldParams.safety.sensor_timeout"):
        load_scenario(f)
    f.write_text("method: clue\nworld: {kind: moon}\n")
    with pytest.raises(ValueError, match="WorldConfig.kind"):
        load_scenario(f)
    f.write_text("method: clue\nworld: {kind: ros}\n")
    with pytest.raises(ValueError, match="world.kind: 'ros' runs on a robot or a bag"):
        build_clue_diagram(load_scenario(f))
    with pytest.raises(ValueError, match="only the simulator stand-in publishes"):
        required_images(load_scenario(f))  # the simulated backend without a label topic
    shipped = load_scenario(Path(__file__).resolve().parents[1] / "diagrams" / "jackal_ros.yaml")
    assert (shipped.world.kind, shipped.perception.backend, shipped.perception.noise_scale) == ("ros", "real", 0.0)
    assert required_images(shipped) == ("depth", "color")
