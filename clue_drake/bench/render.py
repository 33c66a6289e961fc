"""``clue-drake bench render``: what one observation (paper §V-D, an RGB-D frame per
step) costs to render at 640x480 in a generated house.

Median wall time per frame, over ``--frames`` poses sampled in open floor of the house
(after ``--warmup`` untimed frames, which pay the one-off pipeline set-up), for the
full RGB + depth + label frame and for depth + label only (what mapping and the
simulated perception read), for both of Drake's render engines side by side: VTK and
GL (when GL can start here), timed pose by pose in turn in one process, so that load
from elsewhere on the machine falls on both alike. Other benchmarks call
:func:`render_times` to measure the reference render time in their own run, on their
own machine.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time
from importlib.metadata import version

import numpy as np

from clue_drake.util.args import int_at_least
from clue_drake.world.house import House

# Keep sampled camera poses this far from walls and furniture footprints (m), so
# views look into rooms rather than at a surface inside the near clipping range.
CLEARANCE = 0.3


def add_arguments(parser) -> None:
    parser.add_argument("--seed", type=int_at_least(0), default=0, help="house generator seed (and pose seed)")
    parser.add_argument("--frames", type=int_at_least(1), default=20, help="timed frames per channel set")
    parser.add_argument("--warmup", type=int_at_least(0), default=3, help="untimed frames first")


def sample_poses(house: House, n: int, seed: int) -> np.ndarray:
    """``n`` poses (x, y, yaw) on open floor: inside a room, ``CLEARANCE`` from its
    boundary and from every floor-standing object's footprint; rooms by area."""
    rng = np.random.default_rng(seed)
    areas = np.array([r.area for r in house.rooms])
    floor_objects = [o for o in house.objects if o.position[2] < 0.5]
    poses = []
    for _ in range(1000 * n):
        if len(poses) == n:
            break
        room = house.rooms[rng.choice(len(house.rooms), p=areas / areas.sum())]
        x0, y0, x1, y1 = room.bounds
        xy = rng.uniform((x0, y0), (x1, y1))
        yaw = rng.uniform(-math.pi, math.pi)
        ring = xy + CLEARANCE * np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [0, 0]])
        if not all(room.contains(p) for p in ring):
            continue
        if any(_near_footprint(o, xy) for o in floor_objects):
            continue
        poses.append((float(xy[0]), float(xy[1]), float(yaw)))
    if len(poses) < n:
        raise RuntimeError(f"sample_poses: found only {len(poses)} of {n} open poses in house "
                           f"seed={house.seed}")
    return np.array(poses)


def _near_footprint(obj, xy) -> bool:
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    dx, dy = xy[0] - obj.position[0], xy[1] - obj.position[1]
    local = (c * dx + s * dy, -s * dx + c * dy)
    return (abs(local[0]) < obj.size[0] / 2 + CLEARANCE
            and abs(local[1]) < obj.size[1] / 2 + CLEARANCE)


def render_times(house: House, *, frames: int = 20, seed: int = 0, warmup: int = 3,
                 params=None, engines=None) -> dict:
    """For each of ``engines`` ("gl", "vtk"; default: ``params``' engine), under
    ``"engines"`` keyed by the engine that rendered (see ``resolve_render_engine``):
    median (and max) ms per frame for RGB+depth+label and for depth+label, over
    ``frames`` poses from :func:`sample_poses`, and the renderer's set-up time. The
    engines take turns pose by pose."""
    from dataclasses import replace

    from clue_drake.world.scene import HouseRenderer, RgbdCameraParams, render_engine_params

    if frames < 1 or warmup < 0:
        raise ValueError(f"render_times: need frames >= 1 and warmup >= 0, got {frames}, {warmup}")
    params = params or RgbdCameraParams()
    renderers, results = {}, {}
    for requested in engines or (params.render_engine,):
        t0 = time.perf_counter()
        renderer = HouseRenderer(house, replace(params, render_engine=requested))
        if renderer.render_engine in renderers:
            raise ValueError(f"render_times: {requested!r} renders with "
                             f"{renderer.render_engine!r}, which is timed already")
        renderers[renderer.render_engine] = renderer
        results[renderer.render_engine] = {"build_ms": round(1e3 * (time.perf_counter() - t0), 1)}
    poses = sample_poses(house, frames + warmup, seed)
    for pose in poses[:warmup]:
        for renderer in renderers.values():
            renderer.render(*pose)
    for key, channels in (("rgb_depth_label", ("rgb", "depth", "label")),
                          ("depth_label", ("depth", "label"))):
        times = {engine: [] for engine in renderers}
        for pose in poses[warmup:]:
            for engine, renderer in renderers.items():
                t = time.perf_counter()
                renderer.render(*pose, channels=channels)
                times[engine].append(1e3 * (time.perf_counter() - t))
        for engine, ts in times.items():
            results[engine][f"{key}_median_ms"] = round(statistics.median(ts), 2)
            results[engine][f"{key}_max_ms"] = round(max(ts), 2)
    for engine, figures in results.items():
        backend = render_engine_params(engine).backend if engine == "vtk" else ""
        figures["renderer"] = ("RenderEngineGl" if engine == "gl" else
                               f"RenderEngineVtk, backend {backend or 'default (EGL on Linux)'}")
    return {
        "engines": results,
        "frames": frames,
        "image": f"{params.width}x{params.height}",
        "drake": version("drake"),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
    }


def run(args) -> dict:
    # Imported here so `clue-drake --help` does not load the generator's data.
    from clue_drake.world.generator import generate_house
    from clue_drake.world.scene import gl_unavailable

    house = generate_house(args.seed)
    figures = {"house_seed": args.seed, "furnishing_source": house.furnishing_source,
               "rooms": len(house.rooms), "objects": len(house.objects)}
    why = gl_unavailable()
    figures.update(render_times(house, frames=args.frames, seed=args.seed, warmup=args.warmup,
                                engines=("vtk",) if why else ("vtk", "gl")))
    if why:
        figures["engines"]["gl"] = {"unavailable": why}
    else:
        vtk, gl = figures["engines"]["vtk"], figures["engines"]["gl"]
        figures["gl_speedup"] = {k: round(vtk[f"{k}_median_ms"] / gl[f"{k}_median_ms"], 2)
                                 for k in ("depth_label", "rgb_depth_label")}
    return figures
