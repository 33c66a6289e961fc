"""Hand-made, seeded RGB-D + label frames for the simulated-perception tests: a
room split into wall and floor, a second room through a doorway, and a few boxes of
objects at their own depths, seen from a camera pose drawn with the frame."""

import math

import numpy as np

from clue_drake.perception.types import CameraIntrinsics, Frame
from clue_drake.world.labels import LabelInfo, LabelLookup

H, W = 120, 160
ROOMS = [("r0", "bedroom"), ("r1", "living room"), ("r2", "kitchen"), ("r3", "dining room")]
OBJECTS = ["chair", "couch", "tv", "picture", "shelving unit", "bed", "stool", "potted plant",
           "toilet", "vase"]


def _lookup() -> LabelLookup:
    infos, value = [], 1
    for room_id, room_type in ROOMS:
        for kind in ("floor", "wall"):
            infos.append(LabelInfo(value, kind, kind, room_id, room_type))
            value += 1
    for k, category in enumerate(OBJECTS):
        room_id, room_type = ROOMS[k % len(ROOMS)]
        infos.append(LabelInfo(100 + k, "object", category, room_id, room_type,
                               f"{category.replace(' ', '_')}_{k}"))
    return LabelLookup(infos)


LOOKUP = _lookup()
K = CameraIntrinsics.from_hfov(W, H, math.radians(79))


def camera_pose(x: float, y: float, yaw: float) -> np.ndarray:
    """X_WC of a camera 0.88 m up looking along ``yaw`` (optical +z forward, +y down)."""
    c, s = math.cos(yaw), math.sin(yaw)
    X = np.eye(4)
    X[:3, 0] = [s, -c, 0]  # image right
    X[:3, 1] = [0, 0, -1]  # image down
    X[:3, 2] = [c, s, 0]  # forward
    X[:3, 3] = [x, y, 0.88]
    return X


def frame(seed: int) -> Frame:
    rng = np.random.default_rng(seed)
    main, other = rng.choice(len(ROOMS), 2, replace=False)
    label = np.full((H, W), 2 * main + 2, np.int32)  # main room's wall
    depth = np.full((H, W), 4.0, np.float32)
    horizon = int(rng.integers(50, 70))
    label[horizon:] = 2 * main + 1  # its floor
    depth[horizon:] = np.linspace(4.0, 0.9, H - horizon, dtype=np.float32)[:, None]
    x0 = int(rng.integers(0, W - 40))  # a doorway onto another room
    label[10:horizon, x0:x0 + 40] = 2 * other + 2
    depth[10:horizon, x0:x0 + 40] = np.inf
    for _ in range(int(rng.integers(1, 5))):
        k = int(rng.integers(len(OBJECTS)))
        bh, bw = int(rng.integers(6, 60)), int(rng.integers(6, 80))
        y, x = int(rng.integers(0, H - bh // 2)), int(rng.integers(-bw // 2, W - bw // 2))
        ys, xs = slice(max(y, 0), y + bh), slice(max(x, 0), x + bw)
        label[ys, xs] = 100 + k
        depth[ys, xs] = rng.uniform(1.2, 3.8)
    return Frame(rgb=None, depth=depth, X_WC=camera_pose(*rng.uniform(-3, 3, 2), rng.uniform(-3, 3)),
                 intrinsics=K, label=label)


PROMPTS = ["Seems like there is a chair ahead.", "Seems like there is a bedroom ahead.",
           "Seems like there is a kitchen ahead.", "tv"]
CLASSES = ["chair", "couch", "tv", "bed", "toilet", "potted plant", "vase", "picture"]


def snapshot(scorer, detector, seeds) -> list[dict]:
    """What the scorer and detector return on ``frame(s)`` for each seed, as JSON-able
    values (floats exact through repr; masks by their pixel count and CRC)."""
    import zlib

    out = []
    for s in seeds:
        f = frame(s)
        dets = detector.detect(f, CLASSES)
        out.append({"scores": [float(v) for v in scorer.score(f, PROMPTS)],
                    "detections": [[d.category, float(d.confidence), [float(b) for b in d.box],
                                    int(d.mask.sum()), zlib.crc32(np.packbits(d.mask).tobytes()),
                                    d.extras["instance_id"]] for d in dets]})
    return out
