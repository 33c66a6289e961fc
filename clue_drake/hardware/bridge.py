"""The robot over rosbridge: ``roslibpy`` subscriptions feed :class:`LiveFrames`, the
loop's commands go out on ``cmd_vel``, and a watchdog thread stops the base when the
sensors or the loop are late (docs/hardware.md).

rosbridge_server speaks one JSON protocol for ROS 1 and ROS 2, so one client serves
both and the robot needs nothing of ours installed. roslibpy's default transport
(Twisted) runs its event loop in a background thread, where the subscription callbacks
decode the messages; the watchdog is a thread of its own, so a tick that computes too
long is still caught.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from clue_drake.hardware import messages
from clue_drake.hardware.config import RosWorldParams
from clue_drake.hardware.frames import FrameAssembler, LiveFrames
from clue_drake.hardware.safety import watchdog_verdict


def _roslibpy():
    try:
        import roslibpy
    except ImportError as e:
        raise ImportError("the robot transport needs roslibpy: pip install 'clue_drake[robot]'") from e
    return roslibpy


class RosBridgeTransport:
    """A rosbridge connection: sensor topics in, ``cmd_vel`` out when ``enable_motion``.

    ``send(v, ω)`` publishes a tick's command (already limited) and re-sends it at
    ``safety.command_rate`` while the watchdog allows; ``stop(reason)`` sends zero at
    once and keeps sending zero until the next ``send``. With ``enable_motion`` False
    ``cmd_vel`` is never advertised and ``send`` refuses. ``published`` logs every
    command sent as (monotonic time, v, ω); ``stops`` every stop with its reason."""

    def __init__(self, params: RosWorldParams, *, required=("depth",), enable_motion: bool = False):
        params.validate()
        self.params, self.enable_motion = params, bool(enable_motion)
        self.frames = LiveFrames(FrameAssembler(required, stamp_tolerance=params.stamp_tolerance))
        self.published: list[tuple[float, float, float]] = []
        self.stops: list[str] = []
        self._lock = threading.Lock()
        self._latest = np.zeros(2)
        self._last_send: float | None = None
        self._last_publish = -np.inf
        self._stopped = False
        self._closed = threading.Event()
        self._ros = self._cmd = None
        self._topics = []
        self._watchdog = threading.Thread(target=self._watch, name="clue-drake-watchdog", daemon=True)

    # --- connection ---

    def connect(self) -> RosBridgeTransport:
        roslibpy = _roslibpy()
        p = self.params
        self._ros = roslibpy.Ros(host=p.host, port=p.port)
        try:
            self._ros.run(timeout=p.connect_timeout)
        except Exception as e:
            stop_trying = getattr(self._ros.factory, "stopTrying", None)  # Twisted's reconnecting factory
            if stop_trying is not None:
                stop_trying()
            raise ConnectionError(f"rosbridge at ws://{p.host}:{p.port}: cannot connect within "
                                  f"{p.connect_timeout:g} s ({e}); is rosbridge_server running? "
                                  f"(world.ros.host, world.ros.port)") from e
        t = p.topics
        streams = [(t.depth_image, t.depth_type, self._on_depth), (t.odometry, t.odometry_type, self._on_odom)]
        if t.camera_info:
            streams.append((t.camera_info, t.camera_info_type, self._on_info))
        if "color" in self.frames._assembler.required:
            streams.append((t.color_image, t.color_type, self._image_handler("color", t.color_image)))
        if "label" in self.frames._assembler.required:
            streams.append((t.label_image, t.label_type, self._image_handler("label", t.label_image)))
        for name, msg_type, callback in streams:
            topic = roslibpy.Topic(self._ros, name, msg_type, queue_length=1)
            topic.subscribe(callback)
            self._topics.append(topic)
        if self.enable_motion:
            self._cmd = roslibpy.Topic(self._ros, t.cmd_vel, t.cmd_vel_type, queue_size=1)
            self._cmd.advertise()
        self._watchdog.start()
        return self

    def close(self) -> None:
        """Stops the base (when motion is enabled), then the watchdog and the connection."""
        if self._closed.is_set():
            return
        if self._cmd is not None:
            self.stop("shutdown")
        self._closed.set()
        if self._watchdog.is_alive():
            self._watchdog.join(timeout=2.0)
        if self._ros is not None:
            for topic in self._topics:
                topic.unsubscribe()
            if self._cmd is not None:
                self._cmd.unadvertise()
            try:
                self._ros.close()
            except Exception:  # noqa: BLE001 - a connection that died is closed already
                pass

    # --- sensors (roslibpy's thread) ---

    def _on_depth(self, msg) -> None:
        p = self.params
        self.frames.add_image("depth", messages.stamp_of(msg),
                              messages.depth_metres(msg, p.depth_encoding, p.depth_range, p.topics.depth_image))

    def _image_handler(self, kind: str, topic: str):
        def on_image(msg) -> None:
            self.frames.add_image(kind, messages.stamp_of(msg), messages.image_array(msg, topic))
        return on_image

    def _on_odom(self, msg) -> None:
        self.frames.add_odometry(messages.stamp_of(msg), messages.odometry_pose(msg))

    def _on_info(self, msg) -> None:
        if self.frames.intrinsics is None:
            self.frames.set_intrinsics(messages.camera_intrinsics(msg))

    # --- commands ---

    def send(self, v: float, omega: float) -> None:
        """Publishes one tick's command; a heartbeat for the loop watchdog."""
        if not self.enable_motion:
            raise RuntimeError("RosBridgeTransport.send: motion is not enabled (--enable-motion)")
        now = time.monotonic()
        with self._lock:
            verdict = watchdog_verdict(now, self.frames.last_frame_time, None, self.params.safety)
            self._last_send = now
            if verdict.stop:  # sensors late: the command is not sent, the base stays stopped
                self._stop_locked(verdict.reason, now)
                return
            self._stopped = False
            self._latest = np.array([v, omega], dtype=float)
            self._publish_locked(now)

    def stop(self, reason: str) -> None:
        if not self.enable_motion:
            return
        with self._lock:
            self._stop_locked(reason, time.monotonic(), force=True)

    @property
    def stopped(self) -> bool:
        return self._stopped

    def _stop_locked(self, reason: str, now: float, force: bool = False) -> None:
        if not self._stopped or force:
            self.stops.append(reason)
        self._stopped = True
        self._latest = np.zeros(2)
        self._publish_locked(now)

    def _publish_locked(self, now: float) -> None:
        v, omega = (float(x) for x in self._latest)
        self._cmd.publish(messages.twist(v, omega))
        self.published.append((now, v, omega))
        self._last_publish = now

    def _watch(self) -> None:
        safety = self.params.safety
        while not self._closed.wait(1.0 / safety.watchdog_rate):
            if not self.enable_motion:
                continue
            now = time.monotonic()
            with self._lock:
                verdict = watchdog_verdict(now, self.frames.last_frame_time, self._last_send, safety)
                if verdict.stop and not self._stopped:
                    self._stop_locked(verdict.reason, now)
                elif safety.command_rate > 0 and now - self._last_publish >= 1.0 / safety.command_rate:
                    self._publish_locked(now)  # the latest command, or zero once stopped
