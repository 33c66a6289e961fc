"""Recorded robot data: read a ROS 1 or ROS 2 bag into frames for ``clue-drake replay``,
and write one (what the tests and the stand-in produce), with ``rosbags`` (pure Python,
no ROS installation).

The messages are read with the bag's own message definitions where it has them (ROS 1
bags, ROS 2 bags of Iron and later) and the Humble definitions otherwise; they are
decoded by :mod:`clue_drake.hardware.messages` as rosbridge's JSON is, so a bag and a
live robot go through the same code."""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np

from clue_drake.hardware import messages
from clue_drake.hardware.config import RosWorldParams
from clue_drake.hardware.frames import BagFrames, FrameAssembler


def _rosbags(store: str = "ROS2_HUMBLE"):
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as e:
        raise ImportError("reading bags needs rosbags: pip install 'clue_drake[robot]'") from e
    return AnyReader, get_typestore(getattr(Stores, store))


def read_bag(path, params: RosWorldParams, *, required=("depth",), period: float = 0.4) -> BagFrames:
    """The frames of bag ``path`` (a ROS 1 ``.bag`` file or a ROS 2 bag folder) on the
    topics of ``params``, one per tick of ``period`` s of bag time."""
    AnyReader, typestore = _rosbags()
    path, t = Path(path), params.topics
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such bag (a ROS 1 .bag file or a ROS 2 bag folder)")
    kinds = {t.depth_image: "depth", t.odometry: "odometry", t.color_image: "color", t.label_image: "label",
             t.camera_info: "camera_info"}
    wanted = {name: kind for name, kind in kinds.items()
              if name and (kind in required or kind in ("odometry", "camera_info"))}
    assembler = FrameAssembler(required, stamp_tolerance=params.stamp_tolerance, history=None,
                               odometry_history=None)
    intrinsics = None
    try:
        with AnyReader([path], default_typestore=typestore) as reader:
            present = {c.topic for c in reader.connections}
            missing = sorted(name for name, kind in wanted.items() if name not in present and kind != "camera_info")
            if missing:
                raise ValueError(f"{path}: the bag has no topic {missing} (world.ros.topics); it has "
                                 f"{sorted(present)}")
            connections = [c for c in reader.connections if c.topic in wanted]
            images = [c for c in connections if wanted[c.topic] in ("depth", "color", "label")]
            # Pass 1, stamps only: which images make the frames kept (one per tick at
            # most), so a long bag's images are not all held in memory.
            stamps = {kind: [] for kind in required}
            for connection, _, raw in reader.messages(connections=images):
                stamps[wanted[connection.topic]].append(messages.stamp_of(reader.deserialize(raw, connection.msgtype)))
            keep = _frame_stamps(stamps, period, params.stamp_tolerance)
            for connection, _, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, connection.msgtype)
                kind = wanted[connection.topic]
                if kind == "camera_info":
                    intrinsics = intrinsics or messages.camera_intrinsics(msg)
                elif kind == "odometry":
                    assembler.add_odometry(messages.stamp_of(msg), messages.odometry_pose(msg))
                elif messages.stamp_of(msg) not in keep[kind]:
                    continue
                elif kind == "depth":
                    assembler.add_image("depth", messages.stamp_of(msg), messages.depth_metres(
                        msg, params.depth_encoding, params.depth_range, connection.topic))
                else:
                    assembler.add_image(kind, messages.stamp_of(msg), messages.image_array(msg, connection.topic))
    except (ValueError, FileNotFoundError):
        raise
    except Exception as e:  # rosbags' own errors: a damaged or foreign file
        raise ValueError(f"{path}: cannot read the bag: {type(e).__name__}: {e}") from e
    return BagFrames(assembler, intrinsics, period)


def _frame_stamps(stamps: dict[str, list[float]], period: float, tolerance: float) -> dict[str, set[float]]:
    """The image stamps to keep, by kind: a depth image at most every ``period`` s
    (less the tolerance) that has an image of every other kind within ``tolerance``,
    and those images."""
    others = {kind: np.sort(np.asarray(v, dtype=float)) for kind, v in stamps.items() if kind != "depth"}
    keep = {kind: set() for kind in stamps}
    last = -np.inf
    for t in sorted(stamps["depth"]):
        if t < last + period - tolerance:
            continue
        matches = {}
        for kind, sorted_stamps in others.items():
            i = int(np.searchsorted(sorted_stamps, t))
            near = [sorted_stamps[j] for j in (i - 1, i) if 0 <= j < len(sorted_stamps)
                    and abs(sorted_stamps[j] - t) <= tolerance]
            if not near:
                break
            matches[kind] = min(near, key=lambda s: abs(s - t))
        else:
            last = t
            keep["depth"].add(t)
            for kind, s in matches.items():
                keep[kind].add(s)
    return keep


def _rosbags_value(typestore, msgtype: str, value):
    """A rosbags message object of ``msgtype`` from rosbridge-style dict ``value``
    (missing fields zero; uint8[] as base64 or bytes)."""
    from rosbags.typesys.store import Nodetype

    _, fields = typestore.fielddefs[msgtype]
    kwargs = {}
    for name, (node, desc) in fields:
        # ROS 1 spells some fields in capitals (CameraInfo's K, D, R, P).
        v = value.get(name, value.get(name.lower())) if isinstance(value, dict) else None
        if node == Nodetype.NAME:
            kwargs[name] = _rosbags_value(typestore, desc, v or {})
        elif node == Nodetype.BASE:
            kind = desc[0]
            kwargs[name] = (v or "") if kind == "string" else np.dtype(kind).type(v or 0)
        else:
            (inner_node, inner_desc), size = desc
            if inner_node != Nodetype.BASE or inner_desc[0] == "string":
                kwargs[name] = [] if v is None else list(v)
                continue
            dtype = np.dtype(inner_desc[0])
            if isinstance(v, str):
                array = np.frombuffer(base64.b64decode(v), dtype=dtype)
            else:
                array = np.asarray(v if v is not None else np.zeros(size or 0), dtype=dtype)
            kwargs[name] = array
    return typestore.types[msgtype](**kwargs)


def write_bag(path, records, *, ros: int = 2) -> Path:
    """Writes ``records``, (topic, msgtype, message dict as :mod:`messages` makes them),
    in order, as a ROS 2 bag folder (sqlite3, version 8) or, with ``ros=1``, a ROS 1
    ``.bag`` file; a record's receive time is its header's stamp (else the previous
    record's)."""
    if ros not in (1, 2):
        raise ValueError(f"write_bag: ros must be 1 or 2, got {ros!r}")
    if ros == 1:
        from rosbags.rosbag1 import Writer

        _, typestore = _rosbags("ROS1_NOETIC")
        writer, serialize = Writer(Path(path)), typestore.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        _, typestore = _rosbags()
        writer, serialize = Writer(Path(path), version=8), typestore.serialize_cdr
    connections = {}
    last = 0
    with writer:
        for topic, msgtype, msg in records:
            msgtype = msgtype if "/msg/" in msgtype else msgtype.replace("/", "/msg/", 1)
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
            obj = _rosbags_value(typestore, msgtype, msg)
            last = int(round(messages.stamp_of(msg) * 1e9)) if "header" in msg else last
            writer.write(connections[topic], last, serialize(obj, msgtype))
    return Path(path)
