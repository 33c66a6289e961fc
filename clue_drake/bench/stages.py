"""``clue-drake bench stages``: per-tick cost of each mapping stage (paper §III-B to
§III-F) beside the render time of the same frame, measured in the same run.

A generated house (``--house-size``: small or hm3d, docs/houses.md) is rendered at
640x480 from the room-centre view that sees the most map cells; the frame then goes
through the core of each stage on a 30 m x 30 m map at 0.05 m (600 x 600 cells),
``--repeats`` times, keeping the maps between repeats as a running episode would:

- depth_projection: depth -> world points, obstacle band, visible polygon, theta;
- geometric_map: M_geo update + frontier extraction on the whole map;
- value_map_integrator: eqs. (1)-(3) for the target and contextual-room channels;
- object_cue_layer: association of the frame's detections (one per visible object instance,
  placed at the object's centre, every class correlated: the worst case) + v_object;
- semantic_fusion: eq. (8) over the whole map.

(each named as the LeafSystem that runs it in the loop, and as its ``stage_ms`` key)

``diagram_tick`` is one tick of the four LeafSystems in a Diagram (AddMappingSystems)
with the frame fixed on the inputs, including Drake's copies of the map state, and
evaluating v_sem and the frontiers as consumers do. Goal: the stages' total below half
a render, so mapping never dominates the loop.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from clue_drake.core.depth_projection import MappingParams, project_depth, valid_depth
from clue_drake.core.fusion import fuse
from clue_drake.core.geometric_map import GeometricMap
from clue_drake.core.object_cues import ObjectCueMap
from clue_drake.core.value_map import ValueMap
from clue_drake.perception.types import Detection
from clue_drake.util.args import float_at_least, int_at_least
from clue_drake.world.house import HOUSE_SIZES

STAGES = ("depth_projection", "geometric_map", "value_map_integrator", "object_cue_layer",
          "semantic_fusion")


def add_arguments(parser) -> None:
    parser.add_argument("--seed", type=int_at_least(0), default=0, help="house generator seed")
    parser.add_argument("--house-size", choices=HOUSE_SIZES, default="small",
                        help="house size preset (docs/houses.md)")
    parser.add_argument("--repeats", type=int_at_least(1), default=20, help="ticks timed per stage")
    parser.add_argument("--size", type=float_at_least(0.0, inclusive=False), default=30.0, help="map side [m]")
    parser.add_argument("--resolution", type=float_at_least(0.0, inclusive=False), default=0.05, help="map cell [m]")


def run(args) -> dict:
    # Imported here so `clue-drake --help` does not build the Drake scene modules.
    from clue_drake.world.generator import generate_house, house_config
    from clue_drake.world.scene import HouseRenderer

    house = generate_house(args.seed, house_config(args.house_size))
    renderer = HouseRenderer(house)
    xmin, ymin, xmax, ymax = house.bounds
    params = MappingParams(resolution=args.resolution, size_m=args.size)
    center = ((xmin + xmax) / 2, (ymin + ymax) / 2)
    spec = params.grid_spec(center)
    x, y, yaw = _best_view(house, renderer, spec, params)
    render_ms = _median_ms(lambda: renderer.render(x, y, yaw), args.repeats)
    frame = renderer.render(x, y, yaw)

    detections = _detections(house, renderer, frame)
    correlations = {d.category: 0.5 for d in detections}
    scores = np.array([0.25, 0.3], np.float32)

    geo, values, cues = GeometricMap(spec, params), ValueMap(spec, 2), ObjectCueMap(spec)
    times = {s: [] for s in STAGES}
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        proj = project_depth(frame.depth, frame.X_WC, frame.intrinsics, spec, params)
        t1 = time.perf_counter()
        geo.update(proj)
        geo.frontiers()
        t2 = time.perf_counter()
        values.update(proj, scores)
        t3 = time.perf_counter()
        cues.update(detections, frame.X_WC)
        v_object = cues.value_map(correlations)
        t4 = time.perf_counter()
        fuse(values.values[..., 0], values.values[..., 1], v_object, 0.7, 0.3)
        t5 = time.perf_counter()
        for stage, (a, b) in zip(STAGES, [(t0, t1), (t1, t2), (t2, t3), (t3, t4), (t4, t5)]):
            times[stage].append((b - a) * 1e3)
        times.setdefault("total", []).append((t5 - t0) * 1e3)

    figures = {f"{s}_ms": round(statistics.median(v), 3) for s, v in times.items()}
    figures["stages_total_ms"] = figures.pop("total_ms")
    figures["diagram_tick_ms"] = round(
        _diagram_tick_ms(frame, params, center, scores, detections, args.repeats), 3)
    figures["render_ms"] = round(render_ms, 3)
    figures["render_engine"] = renderer.render_engine
    figures["stages_over_render"] = round(figures["stages_total_ms"] / render_ms, 3)
    figures["goal_below_half_render"] = figures["stages_total_ms"] < 0.5 * render_ms
    figures.update({
        "seed": args.seed, "house_size": args.house_size,
        "pose_xy_yaw": [round(x, 3), round(y, 3), round(yaw, 3)],
        "image": [frame.intrinsics.width, frame.intrinsics.height],
        "map_cells": list(spec.shape),
        "valid_depth_fraction": round(float(valid_depth(
            frame.depth, params.min_depth, params.max_depth).mean()), 3),
        "visible_cells": int(proj.visible.sum()), "detections": len(detections),
        "repeats": args.repeats,
    })
    return figures


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up (first render, caches)
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t) * 1e3)
    return statistics.median(ts)


def _best_view(house, renderer, spec, params) -> tuple[float, float, float]:
    """The room-centre pose (every room, four headings) that sees the most map cells:
    the heaviest realistic frame for the stages."""
    best, best_cells = None, -1
    for room in house.rooms:
        b = room.bounds
        xy = ((b[0] + b[2]) / 2, (b[1] + b[3]) / 2)
        if not room.contains(xy):
            continue
        for yaw in (0.0, np.pi / 2, np.pi, 3 * np.pi / 2):
            f = renderer.render(*xy, yaw, channels=("depth",))
            cells = int(project_depth(f.depth, f.X_WC, f.intrinsics, spec, params).visible.sum())
            if cells > best_cells:
                best, best_cells = (xy[0], xy[1], yaw), cells
    if best is None:
        raise ValueError(f"house seed {house.seed}: no room contains its bounding-box centre")
    return best


def _detections(house, renderer, frame) -> list[Detection]:
    """One localised detection per object instance visible in the label image."""
    objects = {o.id: o for o in house.objects}
    out = []
    for label in np.unique(frame.label):
        info = renderer.lookup.get(int(label))
        if info is None or info.kind != "object" or info.instance_id not in objects:
            continue
        o = objects[info.instance_id]
        centre = np.array([o.position[0], o.position[1], o.position[2] + o.size[2] / 2])
        out.append(Detection(o.category, 0.8, (0, 0, 1, 1), position_W=centre))
    return out


def _diagram_tick_ms(frame, params, center, scores, detections, repeats: int) -> float:
    from pydrake.common.value import AbstractValue
    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.sensors import ImageDepth32F

    from clue_drake.knowledge.rooms import ROOM_TYPES
    from clue_drake.knowledge.schema import TargetKnowledge
    from clue_drake.systems.mapping import AddMappingSystems
    from clue_drake.systems.schedule import TickSchedule

    schedule = TickSchedule()
    builder = DiagramBuilder()
    knowledge = TargetKnowledge("bench", {r: 1 / len(ROOM_TYPES) for r in ROOM_TYPES},
                                ROOM_TYPES[0], {d.category: 0.5 for d in detections})
    ms = AddMappingSystems(builder=builder, intrinsics=frame.intrinsics,
                           mapping_params=params, center_xy=center, knowledge=knowledge,
                           schedule=schedule)
    inputs = {name: builder.ExportInput(port, name) for name, port in (
        ("depth", ms.depth_projection.GetInputPort("depth_image")),
        ("pose", ms.depth_projection.GetInputPort("camera_pose")),
        ("object_pose", ms.object_cue_layer.GetInputPort("camera_pose")),
        ("scores", ms.value_map_integrator.GetInputPort("scores")),
        ("detections", ms.object_cue_layer.GetInputPort("detections")))}
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    image = ImageDepth32F(frame.intrinsics.width, frame.intrinsics.height)
    image.mutable_data[:, :, 0] = frame.depth
    pose = RigidTransform(frame.X_WC)
    diagram.get_input_port(inputs["pose"]).FixValue(context, pose)
    diagram.get_input_port(inputs["object_pose"]).FixValue(context, pose)
    diagram.get_input_port(inputs["scores"]).FixValue(context, scores)
    diagram.get_input_port(inputs["detections"]).FixValue(context, AbstractValue.Make(detections))
    simulator = Simulator(diagram, context)
    fusion_ctx = ms.semantic_fusion.GetMyContextFromRoot(context)
    dp_ctx = ms.depth_projection.GetMyContextFromRoot(context)

    def one_tick():
        # A fresh image value each tick, as a camera gives: the projection recomputes.
        diagram.get_input_port(inputs["depth"]).FixValue(context, image)
        simulator.AdvanceTo(context.get_time() + schedule.period)
        ms.semantic_fusion.GetOutputPort("v_sem").Eval(fusion_ctx)
        ms.depth_projection.GetOutputPort("frontiers").Eval(dp_ctx)

    return _median_ms(one_tick, repeats)
