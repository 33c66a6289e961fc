"""``clue-drake replay``: a bag written here with rosbags (ROS 1 and ROS 2) runs open
loop through the hardware diagram and leaves the map its frames make, by hand: a wall
2 m ahead of the robot, then 2 m to its left after a quarter turn."""

import json
import math

import numpy as np
import pytest
from hardware_support import LABEL_TOPIC, write_scenario

from clue_drake.cli import main
from clue_drake.core.grid import FREE, OCCUPIED, UNKNOWN
from clue_drake.hardware import messages
from clue_drake.hardware.bag import read_bag, write_bag
from clue_drake.hardware.diagram import build_hardware_diagram, required_images, run_hardware, stand_in_lookup
from clue_drake.perception.types import CameraIntrinsics
from clue_drake.sim.scenario import load_scenario
from clue_drake.viz.recording import external_resources

K = CameraIntrinsics.from_hfov(160, 120, math.radians(79.0))
WALL = 2.0  # m: every pixel sees a wall facing the camera at this depth


def _records(scenario) -> list:
    """Two frames 0.4 s apart at the origin, heading 0 then pi/2, odometry around each."""
    t, wall = scenario.world.ros.topics, int(stand_in_lookup(scenario).labels_where(kind="wall")[0])
    records = []

    def odometry(yaw, stamp):
        return t.odometry, "nav_msgs/Odometry", messages.odometry_message([0, 0, yaw], stamp, "odom", "base_link")

    for i, yaw in enumerate((0.0, math.pi / 2)):
        stamp = 100.0 + 0.4 * i
        records += [
            odometry(yaw, stamp - 0.01),
            (t.camera_info, "sensor_msgs/CameraInfo", messages.camera_info_message(K, stamp, "camera")),
            (t.depth_image, "sensor_msgs/Image",
             messages.image_message(np.full((K.height, K.width), WALL, np.float32), "32FC1", stamp, "camera")),
            (LABEL_TOPIC, "sensor_msgs/Image",
             messages.image_message(np.full((K.height, K.width), wall, np.uint16), "16UC1", stamp, "camera")),
            odometry(yaw, stamp + 0.01),
        ]
    return records


@pytest.fixture(scope="module")
def scenario_path(tmp_path_factory):
    # No depth noise, so the map is exactly the wall's.
    return write_scenario(tmp_path_factory.mktemp("replay") / "s.yaml", extra="perception: {backend: simulated, "
                          "noise_scale: 0.0}").resolve()


@pytest.mark.parametrize("ros", [1, 2])
def test_a_bag_replays_with_the_map_its_frames_make(tmp_path, scenario_path, ros):
    scenario = load_scenario(scenario_path)
    bag = write_bag(tmp_path / ("run.bag" if ros == 1 else "run"), _records(scenario), ros=ros)
    frames = read_bag(bag, scenario.world.ros, required=required_images(scenario), period=scenario.schedule.period)
    assert frames.intrinsics == K
    hw = build_hardware_diagram(scenario, frames)
    maps = {}
    dp = hw.stack.mapping.depth_projection
    out = run_hardware(hw, on_tick=lambda k, c: maps.__setitem__(
        k, dp.GetOutputPort("geometric_map").Eval(dp.GetMyContextFromRoot(c))))
    assert out["stop_reason"] == "recording_ended" and out["steps"] == 1  # ticks 0 and 1
    np.testing.assert_allclose(out["trajectory"][:2], [[0, 0, 0], [0, 0, math.pi / 2]], atol=1e-12)
    half_width = WALL * math.tan(math.radians(79.0) / 2)  # 1.65 m: the wall's edge in view

    def code(k, x, y):
        return int(maps[k].value_at(np.array([[x, y]]))[0])

    # Tick 0: the wall ahead (x = 2 m) across the view, free floor before it, nothing behind.
    assert [code(0, WALL, y) for y in (0.0, 1.0, -1.0, half_width - 0.1)] == [OCCUPIED] * 4
    assert code(0, WALL, half_width + 0.3) != OCCUPIED
    assert (code(0, 1.0, 0.0), code(0, 3.0, 0.0), code(0, 0.0, WALL)) == (FREE, UNKNOWN, UNKNOWN)
    # Tick 1, turned to +y: the second wall at y = 2 m; the first stays mapped.
    assert (code(1, 0.0, WALL), code(1, 1.0, WALL), code(1, WALL, 0.0), code(1, 0.0, 1.0)) == \
        (OCCUPIED, OCCUPIED, OCCUPIED, FREE)
    assert out["commands"] and all(abs(v) <= 2.0 for _, v, _ in out["commands"])


def test_replay_command_writes_a_self_contained_recording(tmp_path, scenario_path, capsys):
    scenario = load_scenario(scenario_path)
    bag = write_bag(tmp_path / "run", _records(scenario))
    html = tmp_path / "replay.html"
    assert main(["replay", str(bag), "--scenario", str(scenario_path), "--record", str(html), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["stop_reason"], summary["steps"], summary["sent"]) == ("recording_ended", 1, False)
    text = html.read_text()
    assert "replay of run" in text and external_resources(text) == []
    # A scenario of the simulated world is refused with the field named.
    assert main(["replay", str(bag), "--scenario", str(scenario_path),
                 "--scenario-text", "{world: {kind: simulation}}"]) == 2
    assert "world.kind" in capsys.readouterr().err


class _Transport:
    stopped = False

    def __init__(self):
        self.sent, self.stops = [], []

    def send(self, v, omega):
        self.sent.append((v, omega))

    def stop(self, reason):
        self.stops.append(reason)


@pytest.mark.parametrize("error", [KeyboardInterrupt, ValueError])
def test_ctrl_c_and_any_error_stop_the_base(tmp_path, scenario_path, error):
    scenario = load_scenario(scenario_path)
    frames = read_bag(write_bag(tmp_path / "run", _records(scenario)), scenario.world.ros,
                      required=required_images(scenario))
    transport = _Transport()
    hw = build_hardware_diagram(scenario, frames, transport=transport)

    def fail(k, context):
        raise error("stop here")

    with pytest.raises(error):
        run_hardware(hw, on_tick=fail)
    assert len(transport.sent) == 1  # tick 0's command went out, then the tick failed
    reason = "interrupted (Ctrl-C)" if error is KeyboardInterrupt else "error: stop here"
    assert transport.stops == [f"loop ended: {reason}"]
