"""A rosbridge server stand-in fed by the simulator: a robot for tests and for trying
``clue-drake robot run`` without one (docs/hardware.md, "Trying it without a robot").

It speaks the part of the rosbridge v2 protocol a client of ours uses (``subscribe``,
``unsubscribe``, ``advertise``, ``unadvertise``, ``publish``; JSON over a websocket on
127.0.0.1) and plays the robot with the simulator's world side (``AddSimulatedWorld``:
the house, the Jackal's camera, the kinematic base). Once the client has subscribed it
sends camera_info, the first frame (odometry, images, odometry) and then, *lockstep*,
one frame per command received: the view at the current pose, the base moved one tick
by the command, its new odometry. That is the order in which the in-process simulation
hands a tick its data (the view the map projects is one tick behind the pose the
planner starts from), so the agent's trajectory through the bridge is the simulation's
(tests/test_hardware_bridge.py). It also publishes a label image (16UC1): test-only,
for the simulated perception backend.

``--rate HZ`` re-sends the newest frame with fresh stamps between commands, as a live
camera streams (a command equal to the one before is then taken for the client's
re-send and does not move the base: the stand-in has no clock of its own);
``--stop-after N`` goes silent after N commands (the watchdog's test); ``--log FILE``
appends every command received as a JSON line.

    python -m clue_drake.hardware.standin --scenario diagrams/jackal_ros.yaml --port 9090
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from clue_drake.hardware import messages


class SimulatedRobot:
    """The world side of ``scenario`` (its house, start and camera) stepped one tick per
    command, rendering the views a robot's camera would publish."""

    def __init__(self, scenario):
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.framework import DiagramBuilder

        from clue_drake.knowledge.loader import KnowledgeBase
        from clue_drake.sim.diagram import AddSimulatedWorld, episode_start, scenario_ground_truth, scenario_house

        house = scenario_house(scenario)
        gt = scenario_ground_truth(scenario, house)
        category = KnowledgeBase.load(scenario.knowledge_file or None).target(scenario.target).category
        self.start = episode_start(scenario, gt, category)  # the simulation's start, drawn alike
        builder = DiagramBuilder()
        _, self.lookup, self.jackal, self.base = AddSimulatedWorld(
            builder=builder, scenario=scenario, house=house, ground_truth=gt, start=self.start)
        self.diagram = builder.Build()
        self.period = scenario.schedule.period
        self.intrinsics = self.jackal.intrinsics
        self._simulator = Simulator(self.diagram)
        self._context = self._simulator.get_mutable_context()
        self._base_context = self.base.GetMyContextFromRoot(self._context)
        self._sensor_context = self.jackal.sensor.GetMyContextFromRoot(self._context)
        self._command = self.base.GetInputPort("command")
        self._command.FixValue(self._base_context, np.zeros(2))
        self._simulator.Initialize()
        self._ticks = 0
        self._advance()  # the base's update at t = 0 (zero command), as in simulation

    def _advance(self) -> None:
        # Just past the tick: AdvanceTo(k T) leaves the update at exactly k T undone.
        self._simulator.AdvanceTo(self._ticks * self.period + 0.0005)
        self._ticks += 1

    def pose(self) -> np.ndarray:
        return self.base.GetOutputPort("robot_state").Eval(self._base_context).copy()

    def render(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb, depth metres, label) at the current pose."""
        s, c = self.jackal.sensor, self._sensor_context
        return (s.color_image_output_port().Eval(c).data[:, :, :3].copy(),
                s.depth_image_32F_output_port().Eval(c).data[:, :, 0].copy(),
                s.label_image_output_port().Eval(c).data[:, :, 0].copy())

    def step(self, v: float, omega: float) -> None:
        """One tick of the base under the command (v, ω)."""
        self._command.FixValue(self._base_context, np.array([v, omega]))
        self._advance()

    def view_and_step(self, v: float, omega: float):
        """(the view at the current pose, that pose, the pose after one tick under (v, ω))."""
        images, before = self.render(), self.pose()
        self.step(v, omega)
        return images, before, self.pose()


class BridgeStandIn:
    """The server: one client at a time, the newest (an earlier client's messages are
    dropped); see the module docstring."""

    def __init__(self, scenario, *, port: int = 0, rate: float = 0.0, stop_after: int = 0, log=None):
        from websockets.sync.server import serve

        self.scenario, self.ros = scenario, scenario.world.ros
        self._greeted = False
        # Every client has a handler thread of its own, but the robot renders on one: a
        # render engine's context belongs to the thread that made it (EGL refuses another,
        # and VTK then reads back a blank buffer as a view).
        self._robot_thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="standin-robot")
        self.robot = self._on_robot_thread(SimulatedRobot, scenario)
        self._rate, self._stop_after, self._log = float(rate), int(stop_after), log
        self._lock = threading.Lock()
        self._subscribed: set[str] = set()
        self._socket = None
        self._frame: list[tuple[str, dict]] = []
        self._commands = 0
        self.silent = False
        self._server = serve(self._handle, "127.0.0.1", port, max_size=None, compression=None)
        self.port = self._server.socket.getsockname()[1]

    def serve_forever(self) -> None:
        if self._rate > 0:
            threading.Thread(target=self._stream, daemon=True).start()
        self._server.serve_forever()

    def shutdown(self) -> None:
        self._server.shutdown()
        self._robot_thread.shutdown()

    def _on_robot_thread(self, call, *args):
        return self._robot_thread.submit(call, *args).result()

    # --- protocol ---

    def _handle(self, socket) -> None:
        with self._lock:  # a new client: it gets camera info and the current frame anew
            self._socket, self._subscribed, self._greeted = socket, set(), False
        from websockets.exceptions import ConnectionClosed

        try:
            for raw in socket:
                op = json.loads(raw)
                kind, topic = op.get("op"), op.get("topic", "")
                if socket is not self._socket:
                    # A former client's late message (its unsubscribes on the way out can
                    # arrive after the next client subscribed): not the current client's.
                    continue
                if kind == "subscribe":
                    with self._lock:
                        self._subscribed.add(topic)
                    self._maybe_start()
                elif kind == "unsubscribe":
                    with self._lock:
                        self._subscribed.discard(topic)
                elif kind == "publish" and topic == self.ros.topics.cmd_vel:
                    self._on_command(*messages.twist_command(op["msg"]))
        except ConnectionClosed:
            pass  # the client left without a close frame (as roslibpy's close does)
        finally:
            with self._lock:
                if socket is self._socket:
                    self._socket, self._subscribed = None, set()

    def _send(self, topic: str, msg: dict) -> None:
        from websockets.exceptions import ConnectionClosed

        if topic and topic in self._subscribed and self._socket is not None:
            try:
                self._socket.send(json.dumps({"op": "publish", "topic": topic, "msg": msg}))
            except ConnectionClosed:  # the client left; the next one gets a frame on arrival
                self._socket, self._subscribed = None, set()

    def _maybe_start(self) -> None:
        """Once the client has subscribed to every stream the scenario's diagram reads:
        camera info and the current frame, once per client (as latched topics would
        give them). Only then: a frame sent earlier, short of a stream, could pair with
        the next one's images and put the client a frame out of step."""
        from clue_drake.hardware.diagram import required_images

        t = self.ros.topics
        topics = {"depth": t.depth_image, "color": t.color_image, "label": t.label_image}
        needed = {t.odometry, t.camera_info} - {""} | {topics[k] for k in required_images(self.scenario)}
        with self._lock:
            if self._greeted or not needed <= self._subscribed:
                return
            self._greeted = True
            self._send(t.camera_info, messages.camera_info_message(self.robot.intrinsics, time.time(),
                                                                    "camera_optical_frame"))
            if not self._frame:
                pose = self._on_robot_thread(self.robot.pose)
                self._publish_frame(self._on_robot_thread(self.robot.render), pose, pose)
            else:
                self._resend_frame()

    def _publish_frame(self, images, camera_pose, pose_after) -> None:
        """Odometry at the view, the images, odometry after them (at ``pose_after``)."""
        t, r = self.ros.topics, self.ros
        stamp = time.time()
        rgb, depth, label = images
        encoded = depth.astype(np.float32) if r.depth_encoding == "32FC1" else \
            np.nan_to_num(depth * 1000.0, posinf=0.0).astype(np.uint16)
        self._frame = [
            (t.odometry, messages.odometry_message(camera_pose, stamp, r.odom_frame, r.base_frame)),
            (t.color_image, messages.image_message(rgb, "rgb8", stamp, "camera_optical_frame")),
            (t.depth_image, messages.image_message(encoded, r.depth_encoding, stamp, "camera_optical_frame")),
            (t.label_image, messages.image_message(label.astype(np.uint16), "16UC1", stamp, "camera_optical_frame")),
            (t.odometry, messages.odometry_message(pose_after, stamp + 1e-4, r.odom_frame, r.base_frame)),
        ]
        for topic, msg in self._frame:
            self._send(topic, msg)

    def _on_command(self, v: float, omega: float) -> None:
        with self._lock:
            self._commands += 1
            if self._log is not None:
                self._log.write(json.dumps({"time": time.monotonic(), "v": v, "omega": omega,
                                            "silent": self.silent}) + "\n")
                self._log.flush()
            if self.silent:
                return
            if self._rate > 0 and (v, omega) == self._last_command():
                return  # a re-send of the same command, not a new tick
            self._last = (v, omega)
            self._publish_frame(*self._on_robot_thread(self.robot.view_and_step, v, omega))
            if self._stop_after and self._commands >= self._stop_after:
                self.silent = True

    def _last_command(self):
        return getattr(self, "_last", None)

    def _resend_frame(self) -> None:
        """The newest frame again, with fresh stamps (the robot has not moved)."""
        stamp = time.time()
        for i, (topic, msg) in enumerate(self._frame):
            msg["header"] = messages.header(stamp + (1e-4 if i == len(self._frame) - 1 else 0.0),
                                            msg["header"]["frame_id"])
            self._send(topic, msg)

    def _stream(self) -> None:
        while True:
            time.sleep(1.0 / self._rate)
            with self._lock:
                if not self.silent and self._frame:
                    self._resend_frame()


def main(argv=None) -> int:
    from clue_drake.sim.scenario import load_scenario

    parser = argparse.ArgumentParser(prog="python -m clue_drake.hardware.standin", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", required=True, help="scenario YAML (its house, start, camera, world.ros topics)")
    parser.add_argument("--scenario-text", default="", metavar="YAML", help="YAML over the file's keys")
    parser.add_argument("--port", type=int, default=9090, help="0: any free port (printed)")
    parser.add_argument("--rate", type=float, default=0.0, help="re-send the newest frame at this rate (Hz)")
    parser.add_argument("--stop-after", type=int, default=0, help="go silent after this many commands")
    parser.add_argument("--log", help="append every command received to this file, one JSON line each")
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario, text=args.scenario_text)
    log = open(args.log, "a", encoding="utf-8") if args.log else None  # noqa: SIM115 - open while serving
    server = BridgeStandIn(scenario, port=args.port, rate=args.rate, stop_after=args.stop_after, log=log)
    print(f"listening on 127.0.0.1:{server.port}", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
