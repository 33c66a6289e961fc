"""ROS messages in and out, as the rosbridge JSON (dicts) or as ``rosbags`` objects.

Only what the diagram needs: images, camera info, odometry in; a twist out. Both
forms are read through one accessor (a dict's key or an object's attribute), and both
ROS 1 and ROS 2 spellings are accepted (``secs``/``nsecs`` or ``sec``/``nanosec``,
``K`` or ``k``). rosbridge sends ``uint8[]`` as base64 text; ``rosbags`` as a numpy array.
No pydrake, no roslibpy: tested on hand-made messages.
"""

from __future__ import annotations

import base64
import math

import numpy as np

from clue_drake.perception.types import CameraIntrinsics

COLOR_ENCODINGS = {"rgb8": (3, False), "bgr8": (3, True), "rgba8": (4, False), "bgra8": (4, True)}
DEPTH_DTYPES = {"32FC1": np.float32, "16UC1": np.uint16, "mono16": np.uint16}


def field_of(msg, name: str, *aliases: str):
    """``msg[name]`` of a dict or ``msg.name`` of an object; the first alias present."""
    for key in (name, *aliases):
        if isinstance(msg, dict):
            if key in msg:
                return msg[key]
        elif hasattr(msg, key):
            return getattr(msg, key)
    raise ValueError(f"ROS message: no field {' or '.join((name, *aliases))!r} "
                     f"(has {sorted(msg) if isinstance(msg, dict) else type(msg).__name__})")


def stamp_of(msg) -> float:
    """The header stamp (s) of a message with a header."""
    stamp = field_of(field_of(msg, "header"), "stamp")
    return float(field_of(stamp, "sec", "secs")) + 1e-9 * float(field_of(stamp, "nanosec", "nsecs"))


def _bytes(data) -> bytes:
    if isinstance(data, str):
        return base64.b64decode(data)
    if isinstance(data, np.ndarray):
        return data.astype(np.uint8, copy=False).tobytes()
    return bytes(bytearray(data))


def image_array(msg, topic: str = "image") -> np.ndarray:
    """A sensor_msgs/Image as an array: (H, W, 3) uint8 RGB for colour encodings, else
    (H, W) of the encoding's type (32FC1 float32, 16UC1/mono16 uint16)."""
    encoding = str(field_of(msg, "encoding"))
    h, w, step = (int(field_of(msg, k)) for k in ("height", "width", "step"))
    raw = _bytes(field_of(msg, "data"))
    if len(raw) < h * step:
        raise ValueError(f"{topic}: image data has {len(raw)} bytes, height x step is {h * step}")
    rows = np.frombuffer(raw, np.uint8, count=h * step).reshape(h, step)
    if encoding in COLOR_ENCODINGS:
        channels, bgr = COLOR_ENCODINGS[encoding]
        pixels = rows[:, :w * channels].reshape(h, w, channels)[:, :, :3]
        return np.ascontiguousarray(pixels[:, :, ::-1] if bgr else pixels)
    if encoding in DEPTH_DTYPES:
        dtype = np.dtype(DEPTH_DTYPES[encoding]).newbyteorder(">" if int(field_of(msg, "is_bigendian")) else "<")
        return rows[:, :w * dtype.itemsize].copy().view(dtype).reshape(h, w).astype(dtype.newbyteorder("="))
    raise ValueError(f"{topic}: unsupported image encoding {encoding!r}; expected one of "
                     f"{sorted(COLOR_ENCODINGS) + sorted(DEPTH_DTYPES)}")


def depth_metres(msg, expected_encoding: str, depth_range, topic: str = "depth") -> np.ndarray:
    """A depth image in metres (float32) in Drake's convention: 0 where there is no
    return or it is nearer than ``depth_range[0]``, +inf beyond ``depth_range[1]``."""
    encoding = str(field_of(msg, "encoding"))
    if encoding != expected_encoding and not (expected_encoding == "16UC1" and encoding == "mono16"):
        raise ValueError(f"{topic}: depth encoding is {encoding!r}, the scenario's "
                         f"world.ros.depth_encoding says {expected_encoding!r}")
    depth = image_array(msg, topic).astype(np.float32)
    if encoding != "32FC1":
        depth /= np.float32(1000.0)  # millimetres (a division: 1500 mm is exactly 1.5 m)
    depth[~np.isfinite(depth) & ~np.isposinf(depth)] = 0.0  # NaN: no return
    depth[depth < depth_range[0]] = 0.0
    depth[depth > depth_range[1]] = np.inf
    return depth


def camera_intrinsics(msg) -> CameraIntrinsics:
    """Pinhole intrinsics of a sensor_msgs/CameraInfo (pixel centres at integer
    coordinates, as ROS's K and :class:`CameraIntrinsics` both have them)."""
    K = np.asarray(field_of(msg, "k", "K"), dtype=float).reshape(-1)
    if K.size != 9 or K[0] <= 0 or K[4] <= 0:
        raise ValueError(f"camera_info: K must be 9 numbers with fx, fy > 0, got {K.tolist()}")
    return CameraIntrinsics(int(field_of(msg, "width")), int(field_of(msg, "height")),
                            float(K[0]), float(K[4]), float(K[2]), float(K[5]))


def odometry_pose(msg) -> np.ndarray:
    """[x, y, yaw] of a nav_msgs/Odometry's pose (its planar part)."""
    pose = field_of(field_of(msg, "pose"), "pose")
    p, q = field_of(pose, "position"), field_of(pose, "orientation")
    qx, qy, qz, qw = (float(field_of(q, k)) for k in ("x", "y", "z", "w"))
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return np.array([float(field_of(p, "x")), float(field_of(p, "y")), yaw])


# --- messages out (the command; and what a robot stand-in or a test bag publishes) ---


def twist(v: float, omega: float) -> dict:
    """geometry_msgs/Twist for (v, ω) in the base frame."""
    return {"linear": {"x": float(v), "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": float(omega)}}


def twist_command(msg) -> tuple[float, float]:
    """(v, ω) of a geometry_msgs/Twist (or the twist of a TwistStamped)."""
    if (isinstance(msg, dict) and "twist" in msg) or hasattr(msg, "twist"):
        msg = field_of(msg, "twist")
    return float(field_of(field_of(msg, "linear"), "x")), float(field_of(field_of(msg, "angular"), "z"))


def header(stamp: float, frame_id: str) -> dict:
    sec = math.floor(stamp)
    return {"stamp": {"sec": int(sec), "nanosec": int(round((stamp - sec) * 1e9)) % 1_000_000_000},
            "frame_id": frame_id}


def image_message(array: np.ndarray, encoding: str, stamp: float, frame_id: str) -> dict:
    """A sensor_msgs/Image dict (rosbridge's form: data as base64) of ``array``."""
    array = np.ascontiguousarray(array)
    h, w = array.shape[:2]
    return {"header": header(stamp, frame_id), "height": h, "width": w, "encoding": encoding,
            "is_bigendian": 0, "step": array.nbytes // h,
            "data": base64.b64encode(array.tobytes()).decode("ascii")}


def camera_info_message(K: CameraIntrinsics, stamp: float, frame_id: str) -> dict:
    return {"header": header(stamp, frame_id), "height": K.height, "width": K.width,
            "distortion_model": "plumb_bob", "d": [0.0] * 5,
            "k": [K.fx, 0.0, K.cx, 0.0, K.fy, K.cy, 0.0, 0.0, 1.0],
            "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "p": [K.fx, 0.0, K.cx, 0.0, 0.0, K.fy, K.cy, 0.0, 0.0, 0.0, 1.0, 0.0]}


def odometry_message(pose, stamp: float, frame_id: str, child_frame_id: str) -> dict:
    x, y, yaw = (float(v) for v in pose)
    return {"header": header(stamp, frame_id), "child_frame_id": child_frame_id,
            "pose": {"pose": {"position": {"x": x, "y": y, "z": 0.0},
                              "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}},
                     "covariance": [0.0] * 36},
            "twist": {"twist": twist(0.0, 0.0), "covariance": [0.0] * 36}}
