"""Shared by the hardware tests: the small-house scenario on the ros world, and the
simulator stand-in of rosbridge started as a process of its own (a robot's place)."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TWO_ROOMS = REPO / "clue_drake" / "data" / "houses" / "two_rooms.json"
LABEL_TOPIC = "/camera/label/image_raw"


def write_scenario(path: Path, *, safety: str = "", extra: str = "") -> Path:
    """The two-room house, target toilet, a 160x120 camera, the simulated perception
    backend on the stand-in's label image (test-only), lockstep (no pacing), and the
    command limits at the simulated base's own, so the bridge changes no command."""
    path.write_text(f"""
method: clue
house: {{file: {TWO_ROOMS}}}
target: toilet
seed: 0
max_steps: 200
camera: {{width: 160, height: 120}}
perception: {{backend: simulated}}
{extra}
world:
  kind: ros
  ros:
    host: 127.0.0.1
    connect_timeout: 60
    topics: {{label_image: {LABEL_TOPIC}}}
    depth_encoding: 32FC1
    depth_range: [0.5, 5.0]
    realtime_rate: 0.0
    safety: {{max_speed: 2.0, max_yaw_rate: 4.0, max_accel: 100, max_yaw_accel: 100, {safety}}}
""")
    return path


class StandIn:
    """``python -m clue_drake.hardware.standin`` on a free port; ``log`` holds the
    commands it received, one JSON line each."""

    def __init__(self, scenario: Path, log: Path, *options: str):
        self.log, self.stderr = log, log.with_suffix(".stderr")
        with open(self.stderr, "w") as stderr:  # a file: a full pipe would block the stand-in
            self.process = subprocess.Popen(
                [sys.executable, "-m", "clue_drake.hardware.standin", "--scenario", str(scenario),
                 "--port", "0", "--log", str(log), *options],
                stdout=subprocess.PIPE, stderr=stderr, text=True)
        line = self.process.stdout.readline()
        if not line.startswith("listening on"):
            self.process.kill()
            raise RuntimeError(f"stand-in did not start: {line!r} {self.stderr.read_text()}")
        self.port = int(line.rsplit(":", 1)[1])

    def commands(self) -> list[dict]:
        import json

        return [json.loads(line) for line in self.log.read_text().splitlines()] if self.log.exists() else []

    def wait_until(self, logged, timeout: float = 20.0) -> None:
        """Until ``logged(commands)`` holds (a stop sent on the way out may still be in
        flight when the client returns); AssertionError after ``timeout`` seconds,
        naming how many commands the stand-in logged by then."""
        import time

        deadline = time.monotonic() + timeout
        while not logged(self.commands()):
            if time.monotonic() >= deadline:
                raise AssertionError(f"stand-in robot: the commands awaited were not logged within {timeout} s "
                                     f"({len(self.commands())} logged, the last {self.commands()[-1:]})")
            time.sleep(0.05)

    def close(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
