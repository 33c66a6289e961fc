"""The world side of a scenario: the simulator (the default) or a robot over ROS.

``Scenario.world.kind`` picks it. ``"ros"`` builds the hardware variant of the diagram
(:mod:`clue_drake.hardware.diagram`): the house, renderer and simulated base give way
to interface systems fed by a rosbridge connection (``clue-drake robot run``) or a bag
(``clue-drake replay``). Every field is loadable with Drake's typed YAML loader and
checked by ``validate`` with the name of the bad field (docs/hardware.md).
"""

import math
from dataclasses import dataclass, field

WORLD_KINDS = ("simulation", "ros")
DEPTH_ENCODINGS = ("32FC1", "16UC1")


@dataclass
class RosTopics:
    """Topic names and message types. An empty name leaves that stream out (the label
    image is test-only: only the simulator stand-in publishes one; docs/hardware.md)."""

    color_image: str = "/camera/color/image_raw"
    color_type: str = "sensor_msgs/Image"
    depth_image: str = "/camera/aligned_depth_to_color/image_raw"
    depth_type: str = "sensor_msgs/Image"
    camera_info: str = "/camera/color/camera_info"
    camera_info_type: str = "sensor_msgs/CameraInfo"
    label_image: str = ""
    label_type: str = "sensor_msgs/Image"
    odometry: str = "/odometry/filtered"
    odometry_type: str = "nav_msgs/Odometry"
    cmd_vel: str = "/cmd_vel"
    cmd_vel_type: str = "geometry_msgs/Twist"


@dataclass
class CameraMount:
    """X_BC: the camera's optical frame (x right, y down, z forward) in the base frame
    ``base_frame`` (x forward, z up), as ``tf2_echo base_link <optical frame>`` prints it
    on the robot. The default is the simulated Jackal's: level, 0.88 m above the floor
    straight over the base origin (world/scene.py's camera_mount_pose)."""

    xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.88])
    quaternion_xyzw: list[float] = field(default_factory=lambda: [-0.5, 0.5, -0.5, 0.5])
    """The optical frame's rotation in the base frame, as tf prints it (x, y, z, w)."""


@dataclass
class RosSafety:
    """What the robot may be commanded, and when the watchdog stops it."""

    max_speed: float = 0.5
    """(m/s) |v| sent; the Jackal's navigation default (docs/architecture.md, "The robot")."""
    max_yaw_rate: float = 1.57
    """(rad/s) |ω| sent; the Jackal's navigation default."""
    max_accel: float = 1.0
    """(m/s²) |Δv| between two ticks' commands, over the tick period."""
    max_yaw_accel: float = 3.0
    """(rad/s²) |Δω| between two ticks' commands, over the tick period."""
    sensor_timeout: float = 0.5
    """(s) the base is stopped when no complete new frame (images and odometry after
    them) has come for this long; the loop then ends with an error."""
    loop_timeout: float = 1.0
    """(s) the base is stopped when the loop has sent no command for this long (a tick
    that computes too long); the loop's next command moves it again."""
    command_rate: float = 10.0
    """(Hz) the latest command is re-sent at this rate while it is fresh (a Jackal's
    controller stops on its own after 0.5 s without one); 0 sends each tick's command
    once."""
    watchdog_rate: float = 20.0
    """(Hz) how often the watchdog checks the two ages above."""


@dataclass
class RosWorldParams:
    """A robot over rosbridge: where it is, what it publishes, how it is kept safe."""

    host: str = "localhost"
    port: int = 9090
    """rosbridge_server's websocket port (its default)."""
    connect_timeout: float = 10.0
    """(s) to connect and to receive the first camera_info and frame."""
    topics: RosTopics = field(default_factory=RosTopics)
    odom_frame: str = "odom"
    """The odometry's fixed frame: the maps live in it, centred where the robot starts."""
    base_frame: str = "base_link"
    camera: CameraMount = field(default_factory=CameraMount)
    depth_encoding: str = "16UC1"
    """What the depth image carries: "16UC1" millimetres (RealSense) or "32FC1" metres;
    a message's own encoding field must agree."""
    depth_range: list[float] = field(default_factory=lambda: [0.3, 5.0])
    """[min, max] (m): returns outside read as no return (Drake's convention: 0 nearer,
    +inf farther)."""
    stamp_tolerance: float = 0.02
    """(s) colour and depth (and label) images belong to one frame when their stamps
    differ by at most this."""
    realtime_rate: float = 1.0
    """Drake's Simulator paces the tick to wall time at this rate (0: as fast as the
    data comes, for the stand-in's lockstep and for replay)."""
    safety: RosSafety = field(default_factory=RosSafety)

    def validate(self) -> None:
        if not 0 < self.port < 65536:
            raise ValueError(f"RosWorldParams.port: expected 1..65535, got {self.port}")
        if self.depth_encoding not in DEPTH_ENCODINGS:
            raise ValueError(f"RosWorldParams.depth_encoding: expected one of {DEPTH_ENCODINGS}, "
                             f"got {self.depth_encoding!r}")
        if len(self.depth_range) != 2 or not 0 <= self.depth_range[0] < self.depth_range[1]:
            raise ValueError(f"RosWorldParams.depth_range: expected [min, max] with 0 <= min < max, "
                             f"got {self.depth_range}")
        if len(self.camera.xyz) != 3 or len(self.camera.quaternion_xyzw) != 4:
            raise ValueError(f"RosWorldParams.camera: expected xyz [x, y, z] and quaternion_xyzw "
                             f"[x, y, z, w], got {self.camera.xyz}, {self.camera.quaternion_xyzw}")
        if not math.isclose(math.hypot(*self.camera.quaternion_xyzw), 1.0, abs_tol=1e-3):
            raise ValueError(f"RosWorldParams.camera.quaternion_xyzw: not a unit quaternion: "
                             f"{self.camera.quaternion_xyzw}")
        for name in ("depth_image", "odometry", "cmd_vel"):
            if not getattr(self.topics, name):
                raise ValueError(f"RosWorldParams.topics.{name}: a topic name is required")
        checks = {"connect_timeout": self.connect_timeout, "stamp_tolerance": self.stamp_tolerance,
                  **{f"safety.{n}": getattr(self.safety, n) for n in (
                      "max_speed", "max_yaw_rate", "max_accel", "max_yaw_accel", "sensor_timeout",
                      "loop_timeout", "watchdog_rate")}}
        for name, value in checks.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"RosWorldParams.{name}: expected a positive number, got {value!r}")
        for name, value in (("realtime_rate", self.realtime_rate), ("safety.command_rate",
                                                                     self.safety.command_rate)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"RosWorldParams.{name}: expected a number >= 0, got {value!r}")


@dataclass
class WorldConfig:
    """Which world the navigation systems run in."""

    kind: str = "simulation"
    """"simulation" (the house, renderer and simulated base) or "ros" (a robot, or a bag
    of one, through the systems of clue_drake.hardware)."""
    ros: RosWorldParams = field(default_factory=RosWorldParams)
    """Used when ``kind`` is "ros"."""

    def validate(self) -> None:
        if self.kind not in WORLD_KINDS:
            raise ValueError(f"WorldConfig.kind: expected one of {WORLD_KINDS}, got {self.kind!r}")
        if self.kind == "ros":
            self.ros.validate()
