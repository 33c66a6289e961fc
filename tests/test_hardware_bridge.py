"""The hardware diagram on a robot over rosbridge, with the simulator's stand-in for
the robot (a process of its own speaking the rosbridge protocol on 127.0.0.1): the
agent finds the target through the bridge along the simulation's own trajectory, the
watchdog stops the base when the robot goes silent, and nothing is commanded without
motion enabled (docs/hardware.md, "What was tested")."""

import json
import time
from contextlib import contextmanager

import numpy as np
import pytest
from hardware_support import LABEL_TOPIC, StandIn, write_scenario

from clue_drake.cli import main
from clue_drake.hardware import messages
from clue_drake.hardware.bridge import RosBridgeTransport
from clue_drake.hardware.diagram import build_hardware_diagram, required_images, run_hardware
from clue_drake.hardware.frames import SensorTimeout
from clue_drake.sim.diagram import build_clue_diagram
from clue_drake.sim.episode import simulate
from clue_drake.sim.scenario import load_scenario

pytestmark = pytest.mark.slow


def _connect(scenario, port: int, *, enable_motion: bool) -> RosBridgeTransport:
    scenario.world.ros.port = port
    return RosBridgeTransport(scenario.world.ros, required=required_images(scenario),
                              enable_motion=enable_motion).connect()


def test_the_agent_finds_the_toilet_through_the_bridge_along_the_simulated_trajectory(tmp_path):
    # Lockstep, no re-sends, no watchdog in the way (this machine may be slow).
    path = write_scenario(tmp_path / "s.yaml", safety="command_rate: 0, sensor_timeout: 120, loop_timeout: 120")
    stand_in = StandIn(path, tmp_path / "commands.jsonl")
    try:
        scenario = load_scenario(path)
        transport = _connect(scenario, stand_in.port, enable_motion=True)
        try:
            hw = build_hardware_diagram(scenario, transport.frames, transport=transport)
            bridge = run_hardware(hw)
        finally:
            transport.close()
        stand_in.wait_until(lambda logged: len(logged) >= len(bridge["commands"]))
    finally:
        stand_in.close()
    sim = simulate(build_clue_diagram(load_scenario(path, text="{world: {kind: simulation}}")))
    assert bridge["stop_reason"] == sim["stop_reason"] == "success"
    assert bridge["steps"] == sim["steps"] and 10 < bridge["steps"] < 200
    # The simulation logs the pose before the base moves at k T (the view's pose),
    # the bridge the odometry the planner starts from at tick k: sample k + 1 there.
    # Poses cross the bridge as JSON (exact) and yaw as a quaternion (~1e-16 rad).
    n = len(sim["trajectory"]) - 1
    assert len(bridge["trajectory"]) == n + 1
    np.testing.assert_allclose(bridge["trajectory"][:n], sim["trajectory"][1:], atol=1e-6)
    assert np.hypot(*(bridge["trajectory"][-1][:2] - bridge["trajectory"][0][:2])) > 1.0
    # Every tick's command reached the robot once, and the last one was a stop.
    received = stand_in.commands()
    assert len(received) >= bridge["steps"]
    assert [(c["v"], c["omega"]) for c in received[:len(bridge["commands"])]] == \
        [(v, w) for _, v, w in bridge["commands"]]
    assert (received[-1]["v"], received[-1]["omega"]) == (0.0, 0.0)


def test_no_command_without_enable_motion_and_the_watchdog_stops_a_silent_robot(tmp_path, capsys):
    # The stand-in streams its view at 10 Hz and goes silent after 10 commands (the loop
    # re-sends its latest at 20 Hz: a few ticks in, well before the agent could stop).
    # The sensor timeout is 20 frame periods: on a loaded machine a stand-in starved for
    # half a second would otherwise look silent before it is.
    path = write_scenario(tmp_path / "s.yaml", safety="command_rate: 20, sensor_timeout: 2.0, loop_timeout: 30")
    stand_in = StandIn(path, tmp_path / "commands.jsonl", "--rate", "10", "--stop-after", "10")
    try:
        # Motion off (the command line without --enable-motion): the loop runs and
        # decides, but cmd_vel is never even advertised.
        assert main(["robot", "run", "--scenario", str(path), "--max-steps", "3", "--json",
                     "--scenario-text", f"{{world: {{ros: {{port: {stand_in.port}}}}}}}"]) == 0
        dry = json.loads(capsys.readouterr().out)
        assert (dry["stop_reason"], dry["steps"], dry["sent"]) == ("budget", 3, False)
        assert dry["commands"] == 4 and stand_in.commands() == []  # ticks 0-3, none sent

        # Motion on: after 10 commands the robot goes silent; the watchdog stops the base
        # and the loop ends on the late frame.
        scenario = load_scenario(path)
        transport = _connect(scenario, stand_in.port, enable_motion=True)
        try:
            hw = build_hardware_diagram(scenario, transport.frames, transport=transport)
            with pytest.raises(SensorTimeout, match="no new camera frame"):
                out = run_hardware(hw)
                pytest.fail(f"the run ended by itself: {out['stop_reason']} after {out['steps']} ticks")
        finally:
            transport.close()
        stand_in.wait_until(lambda logged: any(c["silent"] and (c["v"], c["omega"]) == (0.0, 0.0) for c in logged))
    finally:
        stand_in.close()
    # Whichever saw the late frame first, the watchdog thread or the loop's own wait
    # (both hold sensor_timeout), stopped the base for it.
    assert any("no new camera frame" in reason for reason in transport.stops), transport.stops
    received = stand_in.commands()
    silent = [(c["v"], c["omega"]) for c in received if c["silent"]]
    assert any((c["v"], c["omega"]) != (0.0, 0.0) for c in received if not c["silent"])  # it moved
    # Once the first stop reached the silent robot, only stops followed.
    first_stop = silent.index((0.0, 0.0))
    assert set(silent[first_stop:]) == {(0.0, 0.0)}


def test_two_clients_in_turn_the_second_keeps_its_subscriptions_and_its_views_render(tmp_path):
    # As in the test above: the CLI run, then a run of our own, on one stand-in. The
    # first client's unsubscribes on its way out can reach the stand-in after the second
    # subscribed (they used to empty its subscriptions: no frame for 60 s), and the
    # second's commands are handled on another thread than the first's (the robot
    # rendered there, on a context EGL does not make current: blank views, label -1).
    from websockets.sync.client import connect

    path = write_scenario(tmp_path / "s.yaml")
    topics = load_scenario(path).world.ros.topics
    streams = [topics.odometry, topics.camera_info, topics.depth_image, LABEL_TOPIC]
    stand_in = StandIn(path, tmp_path / "commands.jsonl")
    url = f"ws://127.0.0.1:{stand_in.port}"

    @contextmanager
    def subscribed_client():
        with connect(url, max_size=None) as client:
            for topic in streams:
                client.send(json.dumps({"op": "subscribe", "topic": topic}))
            assert json.loads(client.recv(timeout=60))["topic"] == topics.camera_info  # greeted
            yield client

    try:
        with subscribed_client() as first, subscribed_client() as second:
            for topic in streams:
                first.send(json.dumps({"op": "unsubscribe", "topic": topic}))
            first.close()
            time.sleep(0.5)  # the first client's messages handled, as they used to empty the second's
            # The rest of the second's greeting, the current frame once: counted, not drained,
            # as a slow server could leave part of it for the loop below.
            greeting = [json.loads(second.recv(timeout=30))["topic"] for _ in range(4)]
            assert greeting == [topics.odometry, topics.depth_image, LABEL_TOPIC, topics.odometry]
            frames = []
            for k in range(5):
                second.send(json.dumps({"op": "publish", "topic": topics.cmd_vel,
                                        "msg": messages.twist(0.1 * (k + 1), 0.2)}))
                frames.append([json.loads(second.recv(timeout=30)) for _ in range(4)])
    finally:
        stand_in.close()
    for frame in frames:
        assert [m["topic"] for m in frame] == [topics.odometry, topics.depth_image, LABEL_TOPIC, topics.odometry]
        label = messages.image_array(frame[2]["msg"], LABEL_TOPIC)
        assert label.any() and label.max() < 2**15, np.unique(label)  # RenderLabels, not a blank buffer
